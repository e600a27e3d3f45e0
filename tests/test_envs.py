"""Environment factories: the specs and bookkeeping every DDPG component relies on."""

import pytest
import torch

from ddpg_trl.envs import make_dmcontrol_env, make_gym_env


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
