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
