"""A short seeded run learns: it beats the uniform random policy by a clear margin."""

import numpy as np

from ddpg_trl.envs import make_gym_env
from ddpg_trl.metrics import read_metrics
from tests.conftest import run_module


def _random_policy_return(episodes: int = 10) -> float:
    env = make_gym_env("Pendulum-v1", seed=123)
    return float(np.mean([env.rollout(1000)["next", "reward"].sum().item() for _ in range(episodes)]))


def test_ddpg_beats_the_random_policy_on_pendulum(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=pendulum", "experiment=modern", "seed=0",
                      "total_frames=6000", "init_random_frames=1000", "eval_every=6000", "eval_episodes=5",
                      "logger=none", "progress=false", f"hydra.run.dir={run_dir}", cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    evals = [r["eval/return_mean"] for r in read_metrics(run_dir) if "eval/return_mean" in r]
    random_return = _random_policy_return()
    assert random_return < -900  # Pendulum-v1: a random policy keeps the pole down
    assert evals[-1] > random_return + 500, (evals, random_return)
    assert evals[-1] > evals[0] + 300  # and it is learning, not a lucky initialisation


def test_the_paper_preset_leaves_the_action_bounds_and_beats_a_constant_action(tmp_path):
    # A constant action at either bound scores 75 on cartpole_swingup and the random policy 27. Before the
    # preset's target-pass, weight-decay and OU choices (docs/paper_preset.md) every seed sat at 75 from its
    # first evaluation on; with them every seed of the benchmark passed 100 by its first, at 10k frames
    # (106-149 over seeds 0-4, benchmarks/README.md#the-paper-preset), 5000 updates after the warm-up.
    # The benchmark's sweep ran one torch thread per job, as this test does (tests/conftest.py): on two threads
    # seed 0 took another path and still sat near 0 at 10k frames.
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", "seed=0", "total_frames=10000",
                      "eval_every=10000", "eval_episodes=2", "logger=none", "progress=false",
                      f"hydra.run.dir={run_dir}", cwd=tmp_path, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    final = [r for r in read_metrics(run_dir) if "eval/return_mean" in r][-1]
    assert final["frames"] == 10000
    assert final["eval/return_mean"] > 100, final
    assert 0 <= final["eval/q_mean"] <= 100  # the critic within what rewards in [0, 1] allow
