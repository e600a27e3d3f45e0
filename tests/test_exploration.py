"""Exploration noise as the collector applies it: correlated OU noise reset at episode starts, Gaussian
noise, annealing by collected frames, and no noise in deterministic (test) mode."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ddpg_trl.loss import module_mode
from tests.conftest import build, load_benchmark

SMALL = ["network.hidden_sizes=[32,32]", "init_random_frames=0", "collector.frames_per_batch=1500",
         "env.max_episode_steps=50"]


def _collected_noise(trainer):
    """One collector batch, and the noise in it: the action taken minus mu(s)."""
    batch = next(iter(trainer.collector))
    with torch.no_grad(), module_mode(False, trainer.learner.actor), set_exploration_type(ExplorationType.DETERMINISTIC):
        mu = trainer.learner.actor(batch.select("observation").clone())["action"]
    return batch, (batch["action"] - mu).squeeze(-1).numpy()


def _lag1_autocorrelation(x):
    return float(np.corrcoef(x[:-1], x[1:])[0, 1])


def test_ou_noise_is_temporally_correlated_and_resets_at_episode_start(tmp_path):
    # A slow process (TorchRL's time step 0.01) makes the restart at each episode start stand out.
    trainer = build(tmp_path, *SMALL, "exploration.sigma=0.6", "exploration.dt=0.01")
    batch, noise = _collected_noise(trainer)
    starts = batch["is_init"].squeeze(-1).numpy()
    assert starts.sum() == 30  # 1500 frames of 50-step episodes
    inside = ~starts & ~np.roll(starts, -1)
    assert _lag1_autocorrelation(noise[inside]) > 0.9
    # At an episode start the process begins again from mu = 0: far smaller than where it had wandered.
    before_reset = np.roll(starts, -1) & ~starts
    assert np.abs(noise[starts]).mean() < 0.3 * np.abs(noise[before_reset]).mean()


def test_a_compiled_policy_draws_its_own_noise_after_another_trainer_compiled_in_the_process(tmp_path):
    # Compiled graphs are cached per function and, warmed up, run with few guards: a second trainer in one process
    # (a sweep's next job in a reused worker) must not run the first one's graph, whose OU constants differ.
    first = build(tmp_path / "first", *SMALL, "compile=true")
    _collected_noise(first)
    slow = [*SMALL, "exploration.sigma=0.6", "exploration.dt=0.01"]
    _, compiled = _collected_noise(build(tmp_path / "compiled", *slow, "compile=true"))
    _, eager = _collected_noise(build(tmp_path / "eager", *slow, "compile=false"))
    np.testing.assert_allclose(compiled, eager, atol=1e-5)


def test_gaussian_noise_is_uncorrelated_with_the_configured_scale(tmp_path):
    trainer = build(tmp_path, *SMALL, "exploration=gaussian", "exploration.std=0.1")
    _, noise = _collected_noise(trainer)
    assert abs(_lag1_autocorrelation(noise)) < 0.15
    assert noise.std() == pytest.approx(0.1, rel=0.15)


@pytest.mark.parametrize("exploration", ["ou", "gaussian"])
def test_deterministic_mode_adds_no_noise(tmp_path, exploration):
    trainer = build(tmp_path, f"exploration={exploration}")
    policy = trainer.collector.policy
    td = trainer.evaluator.env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(policy(td.clone())["action"], trainer.learner.actor(td.clone())["action"])
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        assert not torch.equal(policy(td.clone())["action"], trainer.learner.actor(td.clone())["action"])


def test_noise_anneals_by_collected_frames(tmp_path):
    trainer = build(tmp_path, "exploration.eps_end=0.0", "exploration.annealing_num_steps=600",
                    "total_frames=300", "init_random_frames=300", "eval_episodes=1", "eval_every=1000",
                    task="pendulum")
    trainer.train()
    assert trainer.frames == 300
    assert trainer.exploration.eps.item() == pytest.approx(0.5, abs=1e-4)


def test_ou_noise_of_the_paper_preset_has_the_stationary_variance_and_autocorrelation_of_its_time_step():
    # The discretised process x' = x + theta * (mu - x) * dt + sigma * sqrt(dt) * N(0, 1) has lag-1
    # autocorrelation 1 - theta * dt and stationary std sigma / sqrt(theta * (2 - theta * dt)). The preset's own
    # OU module drives 512 independent chains for 8 correlation times 1 / (theta * dt), then is measured
    # across chains.
    from hydra.utils import instantiate
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from tests.conftest import compose_config

    cfg = compose_config(["+task=cartpole_swingup"]).exploration
    theta, sigma, dt = cfg.theta, cfg.sigma, cfg.dt
    chains = 512
    ou = instantiate(cfg)(spec=Bounded(-100.0, 100.0, shape=(chains, 1)), safe=False)  # no clipping
    td = TensorDict({"action": torch.zeros(chains, 1), "is_init": torch.ones(chains, 1, dtype=torch.bool)},
                    [chains])
    states = []
    for _ in range(int(8 / (theta * dt)) + 1):
        td["action"] = torch.zeros(chains, 1)
        td = ou(td)
        td["is_init"] = torch.zeros(chains, 1, dtype=torch.bool)
        states = [*states[-1:], td["action"].squeeze(-1).numpy().copy()]
    previous, x = states
    assert x.std() == pytest.approx(sigma / np.sqrt(theta * (2 - theta * dt)), rel=0.15)
    assert float(np.corrcoef(previous, x)[0, 1]) == pytest.approx(1 - theta * dt, abs=0.05)


def test_the_pendulum_reach_benchmark_tells_a_swing_up_from_noise():
    """``benchmarks/exploration_reach.py`` measures how high a policy gets the pendulum once a start near upright
    has fallen: the pumping yardstick gets it upright, the preset's OU noise on a zero action does not get it
    past horizontal, from the same start."""
    from hydra.utils import instantiate

    reach = load_benchmark("exploration_reach")
    env = instantiate(reach.compose_preset().env)()
    settings = reach.make_settings(env, [1.0])
    results = {}
    for name in ("pumping (full torque along the angular velocity)", "zero action + OU noise, dt=1"):
        env.set_seed(3)
        with torch.no_grad():
            results[name] = reach.episode(env, settings[name])
    pumped, noise = results.values()
    assert pumped["highest_after_settling"] > 0.99 and pumped["rewarded_steps"] > 0
    assert noise["highest_after_settling"] < 0 and noise["rewarded_steps"] == 0
