"""`benchmarks/critic_probe.py`'s greedy policy acts as its critic says, in a real TorchRL rollout."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.modules import ValueOperator

from ddpg_trl.envs import make_dmcontrol_env
from tests.conftest import load_benchmark


class _PeakedQ(nn.Module):
    """Q(s, a) = -(a - peak)^2 + 0 * s: the best action is ``peak`` in every state."""

    def __init__(self, peak: float):
        super().__init__()
        self.peak = peak

    def forward(self, observation, action):
        return -(action - self.peak).pow(2) + 0.0 * observation.sum(-1, keepdim=True)


def test_greedy_policy_takes_the_action_its_critic_scores_highest():
    probe = load_benchmark("critic_probe")
    env = make_dmcontrol_env("cartpole", "swingup", seed=0)
    critic = ValueOperator(_PeakedQ(0.3), in_keys=["observation", "action"])
    greedy = probe.GreedyInCritic(critic, -1.0, 1.0, grid=41)
    rollout = env.rollout(20, policy=greedy)
    assert torch.allclose(rollout["action"], torch.full((20, 1), 0.3), atol=1e-6)
    q = greedy.q_over_grid(rollout[:5])
    assert q.shape == (5, 41) and torch.equal(q.argmax(-1), torch.full((5,), 26))  # -1 + 26 * 0.05 = 0.3


def test_target_actor_state_is_the_target_network_under_the_actors_keys(tmp_path):
    """The probe's mu' is the loss's target actor: loaded into a fresh actor, it acts as the target network does,
    and differs from the online actor once an update has moved the two apart."""
    from omegaconf import OmegaConf

    from ddpg_trl.builder import build_networks
    from tests.conftest import build, fill

    probe = load_benchmark("critic_probe")
    trainer = build(tmp_path)
    batch = fill(trainer)
    for _ in range(3):
        trainer.learner.update(batch)
    state = probe.target_actor_state(trainer.learner.loss.state_dict())
    assert set(state) == set(trainer.learner.actor.state_dict())
    mu_target, _ = build_networks(OmegaConf.create(trainer.run_state.config), trainer.evaluator.env)
    mu_target.load_state_dict(state)
    target_params = trainer.learner.loss.target_actor_network_params
    for key, value in mu_target.state_dict().items():
        assert torch.equal(value, target_params.get(tuple(key.split(".")))), key
    online = trainer.learner.actor.state_dict()
    assert any(not torch.equal(value, online[key]) for key, value in state.items() if value.is_floating_point())
    # a loss without target networks (the no_target_net ablation keeps none in its state) gives None
    assert probe.target_actor_state({"actor_network_params.module.0.weight": torch.zeros(1)}) is None
