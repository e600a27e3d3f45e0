"""TD3 as a plug-in (``loss=td3``): its three mechanisms on fixed batches, and real runs with it (exact resume:
tests/test_resume.py)."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ddpg_trl.loss import make_td3_loss
from tests.conftest import TINY, build, fill, run_module, update


def _twin_target_by_hand(loss, critic, batch, gamma):
    """r + gamma * (1 - terminated) * min_k Q'_k(s', mu'(s')), each twin's target parameters put in by hand."""
    nxt = batch["next"].select("observation").clone()
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(loss.actor_network):
            nxt = loss.actor_network(nxt)
        values = []
        for k in range(loss.num_qvalue_nets):
            with loss.target_qvalue_network_params[k].to_module(critic):
                values.append(critic(nxt.clone())["state_action_value"])
    q_min = torch.stack(values).min(0).values
    done = batch["next", "terminated"].float()
    return batch["next", "reward"] + gamma * (1 - done) * q_min, values


def test_the_critics_regress_on_the_smaller_of_the_twin_targets(tmp_path):
    trainer = build(tmp_path, "loss=td3", "loss.policy_noise=0.0", "network.batch_norm=false")
    loss, critic = trainer.learner.loss, trainer.learner.critic
    batch = fill(trainer)
    expected, twins = _twin_target_by_hand(loss, critic, batch, gamma=0.99)
    assert not torch.allclose(twins[0], twins[1])  # two critics, drawn apart: the minimum picks between them
    _, metadata = loss.value_loss(batch)
    torch.testing.assert_close(metadata["target_value"], expected.squeeze(-1))
    assert metadata["pred_value"].shape == (2, batch.shape[0])  # both twins regress on it


def test_the_actor_and_the_targets_step_every_second_update_only(tmp_path):
    # Without batch norm: with it, the target pass also records its batch statistics in the targets' buffers.
    trainer = build(tmp_path, "loss=td3", "network.batch_norm=false")
    learner, batch = trainer.learner, fill(trainer)
    assert learner.actor_delay == 2

    def snapshot():
        return ([p.detach().clone() for p in learner.actor.parameters()],
                [p.detach().clone() for p in learner.critic_optimizer.param_groups[0]["params"]],
                learner.loss.target_actor_network_params.clone(), learner.loss.target_qvalue_network_params.clone())

    moved = []
    for _ in range(4):
        actor, critic, target_actor, target_critic = snapshot()
        stats = update(learner, batch)
        now = snapshot()
        moved.append({
            "actor": any(not torch.equal(a, b) for a, b in zip(actor, now[0])),
            "critic": any(not torch.equal(a, b) for a, b in zip(critic, now[1])),
            "targets": not (target_actor == now[2]).all() and not (target_critic == now[3]).all(),
            "actor loss logged": "loss/actor" in stats,
        })
    assert [m["critic"] for m in moved] == [True] * 4
    for key in ("actor", "targets", "actor loss logged"):
        assert [m[key] for m in moved] == [True, False, True, False], key


class _SumOfActions(nn.Module):
    """Q(s, a) = a_1 + ... + a_n: its estimate of a target action is the action itself."""

    def __init__(self, action_dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(action_dim, 1)
        nn.init.ones_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, observation, action):
        return self.linear(action)


def test_the_target_action_noise_is_clipped(cartpole_env):
    """With the target actor at 0 and Q(s', a) = a, the target is r + gamma * clip(noise): noise of std 10
    clipped at 0.3 puts every target within 0.3 * gamma of the reward, most of them on that bound."""
    obs_dim, act_dim = cartpole_env.observation_spec["observation"].shape[-1], cartpole_env.action_spec.shape[-1]
    zero = nn.Linear(obs_dim, act_dim)
    nn.init.zeros_(zero.weight)
    nn.init.zeros_(zero.bias)
    actor = TensorDictModule(zero, in_keys=["observation"], out_keys=["action"])
    critic = TensorDictModule(_SumOfActions(act_dim), in_keys=["observation", "action"],
                              out_keys=["state_action_value"])
    gamma, clip = 0.9, 0.3
    batch = cartpole_env.rollout(200, break_when_any_done=False)
    targets = {}
    for noise in (0.0, 10.0):
        loss = make_td3_loss(actor_network=actor, value_network=critic, action_spec=cartpole_env.action_spec,
                             gamma=gamma, policy_noise=noise, noise_clip=clip)
        _, metadata = loss.value_loss(batch)
        bootstrap = (metadata["target_value"] - batch["next", "reward"].squeeze(-1)) / gamma
        targets[noise] = bootstrap
    assert torch.allclose(targets[0.0], torch.zeros(200), atol=1e-6)  # no noise: the target action is mu'(s') = 0
    noisy = targets[10.0].abs()
    assert noisy.max() <= clip + 1e-5
    assert (noisy > clip - 1e-5).float().mean() > 0.9  # std 10 lands beyond the clip almost every time


def test_the_critic_module_the_evaluator_reads_is_the_first_twin_as_trained(tmp_path):
    trainer = build(tmp_path, "loss=td3")
    learner, batch = trainer.learner, fill(trainer)
    for _ in range(3):
        update(learner, batch)
    loss, critic = learner.loss, learner.critic
    td = batch.select("observation", "action").clone()
    with torch.no_grad():
        direct = critic(td.clone())["state_action_value"]  # eval mode: the running statistics
        with loss.qvalue_network_params[0].to_module(critic):
            first = critic(td.clone())["state_action_value"]
    torch.testing.assert_close(direct, first)
    # The optimiser steps the loss's stacked twins, both of them, not a copy the evaluator never sees.
    stepped = {id(p) for g in learner.critic_optimizer.param_groups for p in g["params"]}
    assert stepped == {id(p) for p in loss.qvalue_network_params.values(True, True) if isinstance(p, nn.Parameter)}


@pytest.mark.parametrize("overrides", [["experiment=td3"], ["loss=td3", "experiment=modern"],
                                       ["loss=td3", "obs=pixels"]],
                         ids=["experiment=td3", "modern+td3 (joint update)", "pixels+td3"])
def test_td3_trains_from_the_command_line(tmp_path, overrides):
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *overrides, *TINY, "logger=none",
                      f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "final eval/return_mean" in proc.stdout
