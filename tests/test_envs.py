"""Environment factories: the specs and bookkeeping every DDPG component relies on."""

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from torchrl.collectors import Collector
from torchrl.envs.utils import step_mdp

from ddpg_trl.config import available_tasks
from ddpg_trl.envs import make_dmcontrol_env, make_gym_env
from tests.conftest import build, compose_config


@pytest.mark.parametrize(
    "make, obs_dim, action_dim",
    [
        (lambda: make_dmcontrol_env("cartpole", "swingup", seed=0), 5, 1),
        (lambda: make_dmcontrol_env("cheetah", "run", seed=0), 17, 6),
        (lambda: make_gym_env("Pendulum-v1", seed=0), 3, 1),
        (lambda: make_gym_env("HalfCheetah-v5", seed=0), 17, 6),
    ],
)
def test_observation_is_one_float32_vector(make, obs_dim, action_dim):
    env = make()
    td = env.rand_step(env.reset())
    assert td["observation"].shape == (obs_dim,)
    assert td["observation"].dtype == torch.float32
    assert td["next", "observation"].dtype == torch.float32
    assert env.action_spec.shape == (action_dim,)
    assert td["is_init"].item()  # the OU noise resets on this key


def test_dmcontrol_time_limit_is_a_truncation_not_a_termination(cartpole_env):
    # A terminal flag at the time limit would stop bootstrapping in the TD target.
    rollout = cartpole_env.rollout(2000, break_when_any_done=True)
    assert rollout.shape == (1000,)
    assert rollout["next", "truncated"][-1].item()
    assert not rollout["next", "terminated"].any()
    assert rollout["next", "episode_reward"][-1].item() == pytest.approx(rollout["next", "reward"].sum().item(),
                                                                      rel=1e-4)


def test_max_episode_steps_caps_episodes():
    env = make_dmcontrol_env("cartpole", "balance", max_episode_steps=50, seed=0)
    assert env.rollout(1000, break_when_any_done=True).shape == (50,)


def test_seed_makes_episodes_repeatable():
    a = make_gym_env("Pendulum-v1", seed=3).reset()["observation"]
    b = make_gym_env("Pendulum-v1", seed=3).reset()["observation"]
    c = make_gym_env("Pendulum-v1", seed=4).reset()["observation"]
    assert torch.equal(a, b) and not torch.equal(a, c)


def _diverge(env):
    """Make the next step of a ``make_dmcontrol_env`` env raise a real dm_control ``PhysicsError``."""
    env.base_env._env.physics.data.qvel[:] = np.nan  # MuJoCo flags mjWARN_BADQVEL, dm_control raises


def test_physics_error_ends_the_episode_as_a_truncation():
    env = make_dmcontrol_env("cartpole", "swingup", seed=0)
    td = step_mdp(env.rand_step(env.reset()))
    last_obs = td["observation"].clone()
    _diverge(env)
    td = env.rand_step(td)  # does not raise
    nxt = td["next"]
    assert nxt["done"].item() and nxt["truncated"].item() and nxt["physics_error"].item()
    assert not nxt["terminated"].item()  # not a true terminal state: the TD target keeps bootstrapping
    assert nxt["reward"].item() == 0
    assert torch.equal(nxt["observation"], last_obs)  # the last valid observation, not the diverged one
    assert torch.isfinite(nxt["observation"]).all()

    td = env.reset()
    assert not td["physics_error"].item() and td["is_init"].item()
    rollout = env.rollout(20, break_when_any_done=False, tensordict=td)
    assert not rollout["next", "physics_error"].any() and not rollout["next", "done"].any()
    assert torch.isfinite(rollout["next", "observation"]).all()


def test_ordinary_steps_report_no_physics_error(cartpole_env):
    rollout = cartpole_env.rollout(50)
    assert rollout["physics_error"].shape == rollout["next", "done"].shape
    assert not rollout["physics_error"].any() and not rollout["next", "physics_error"].any()
    assert cartpole_env.observation_spec["observation"].shape == (5,)  # the flag is not concatenated in


def test_collector_batches_carry_physics_error():
    env = make_dmcontrol_env("cartpole", "swingup", seed=0)
    collector = Collector(env, policy=None, frames_per_batch=8, total_frames=24)
    batches = []
    for i, batch in enumerate(collector):
        batches.append(batch)
        if i == 0:
            _diverge(env)  # the second batch starts on diverged physics
    collector.shutdown()
    first, second, third = batches
    assert not first["next", "physics_error"].any()
    assert second["next", "physics_error"][0].item() and second["next", "truncated"][0].item()
    assert not second["next", "terminated"].any()
    # The collector reset the env: the rest of the batch is a clean episode.
    assert not second["next", "physics_error"][1:].any() and second["is_init"][1].item()
    assert not third["next", "physics_error"].any()


@pytest.mark.parametrize("task", available_tasks())
def test_rewards_lie_in_the_task_files_reward_range(task):
    cfg = compose_config([f"+task={task}"])
    if cfg.env._target_.endswith("make_dmcontrol_env"):
        assert list(cfg.reward_range) == [0.0, 1.0]
    if cfg.reward_range is None:
        pytest.skip(f"{task}: rewards are unbounded")
    env = instantiate(cfg.env)(seed=0)
    rewards = env.rollout(300, break_when_any_done=False)["next", "reward"]  # random actions, over resets
    low, high = cfg.reward_range
    assert low <= rewards.min().item() and rewards.max().item() <= high


@pytest.mark.parametrize("overrides", [["env.frame_skip=4"],
                                       ["obs=pixels", "env.action_repeat=4", "env.frame_stack=4"]])
def test_a_repeated_action_is_paid_its_repeats_rewards_and_the_guard_knows(tmp_path, overrides):
    # An action repeated 4 times sums 4 rewards: the divergence guard and modern_plus's target clamp must
    # allow 4 / (1 - gamma), or a critic that has learnt the truth is flagged and clamped.
    cfg = compose_config(["+task=cartpole_balance", *overrides])
    assert list(cfg.step_reward_range) == [0.0, 4.0]
    env = instantiate(cfg.env)(seed=0)
    rewards = env.rollout(20)["next", "reward"]  # balance starts upright: nearly 1 per simulator step
    assert 1.0 < rewards.max().item() <= 4.0
    trainer = build(tmp_path, "experiment=modern_plus", *overrides, task="cartpole_balance")
    assert trainer.q_guard.bounds == pytest.approx((0.0, 400.0))
    assert list(trainer.learner.loss.value_estimator.target_bounds) == pytest.approx([0.0, 400.0])
