"""The divergence warning: the critic's mean estimate leaving the returns the task's rewards allow."""

from __future__ import annotations

import json
import math

from ddpg_trl.divergence import QRangeGuard
from tests.conftest import run_module


def test_the_range_is_the_discounted_reward_range_with_its_slack():
    guard = QRangeGuard([0.0, 1.0], gamma=0.99, tolerance=0.05)
    low, high = guard.bounds
    assert math.isclose(low, 0.0) and math.isclose(high, 100.0)
    assert guard.check({"train/q_mean": 104.9, "eval/q_mean": -4.9}, frames=1) is None
    message = guard.check({"train/q_mean": 105.2}, frames=2000)
    assert "train/q_mean is 105.2 at frame 2000" in message and "[0, 100]" in message
    assert guard.check({"train/q_mean": 1e6}, frames=3000) is None  # once only
    assert guard.warning == message


def test_a_negative_range_and_a_nan_estimate():
    guard = QRangeGuard([-16.27, 0.0], gamma=0.99)  # Gymnasium's Pendulum
    assert guard.check({"eval/q_mean": -1200.0}, frames=1) is None
    assert guard.check({"eval/q_mean": 30.0}, frames=2) is None  # within the 5% slack above 0
    assert "eval/q_mean is nan" in guard.check({"eval/q_mean": float("nan")}, frames=3)


def test_unbounded_rewards_never_warn():
    guard = QRangeGuard(None, gamma=0.99)
    assert guard.check({"train/q_mean": 1e9}, frames=1) is None and guard.bounds is None


def test_a_run_whose_rewards_pass_the_bound_warns_once_in_the_log_and_the_metrics(tmp_path):
    # cartpole_balance pays about 0.8 a step from the start; scaled by 1000 the critic's first fits already
    # pass the [0, 100] that the task's declared reward_range allows.
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_balance", "env._target_=tests.components.make_scaled_reward_env",
                      "+env.scale=1000", "total_frames=3000", "init_random_frames=1000", "eval_every=3000",
                      "eval_episodes=1", "logger=none", "progress=false", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    log = (run_dir / "train.log").read_text()
    assert log.count("critic diverging") == 1, log
    assert "outside [0, 100]" in log
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    flagged = [r for r in rows if "warning/q_out_of_range" in r]
    assert len(flagged) == 1 and flagged[0]["warning/q_out_of_range"] > 105


def test_a_run_within_the_bound_does_not_warn(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_balance", "total_frames=3000", "init_random_frames=1000",
                      "eval_every=3000", "eval_episodes=1", "logger=none", "progress=false",
                      f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "critic diverging" not in (run_dir / "train.log").read_text()
    assert "warning/q_out_of_range" not in (run_dir / "metrics.jsonl").read_text()
