"""`benchmarks/calibration_lag.py`: the critic's overestimation paired with the next evaluation's change."""

import json
import subprocess
import sys

import numpy as np

from tests.conftest import REPO, load_benchmark

# One seed's evaluations (frames, value): returns, the critic's eval-mode Q, the observed discounted return.
FRAMES = [100_000, 110_000, 120_000, 130_000, 140_000]
RETURNS = [100.0, 300.0, 200.0, 400.0, 50.0]
Q = [20.0, 10.0, 30.0, 10.0, 5.0]
OBSERVED = [10.0, 20.0, 10.0, 0.5, 5.0]  # at 130k below MIN_OBSERVED: that evaluation is not paired


def _seed():
    return {"curve": [list(p) for p in zip(FRAMES, RETURNS)], "eval_q": [list(p) for p in zip(FRAMES, Q)],
            "observed": [list(p) for p in zip(FRAMES, OBSERVED)]}


def test_pairs_each_evaluation_with_the_next_and_pools_the_seeds():
    lag = load_benchmark("calibration_lag")
    # ratios 2, 0.5, 3 at 100k-120k, each followed by a change of +200, -100, +200; 130k is left out
    assert lag.pairs(_seed(), 100_000) == [(2.0, 100.0, 200.0), (0.5, 300.0, -100.0), (3.0, 200.0, 200.0)]
    assert lag.pairs(_seed(), 110_000, 120_000) == [(0.5, 300.0, -100.0)]
    figures = lag.lag_figures({"seed0": _seed(), "seed1": _seed()}, 100_000, None, 1.2)
    assert figures["pairs"] == 6 and figures["seeds"] == 2
    assert figures["n_ratio_above_1.2"] == 4 and figures["mean_next_change_ratio_above_1.2"] == 200.0
    assert figures["n_ratio_at_most_1"] == 2 and figures["mean_next_change_ratio_at_most_1"] == -100.0
    expected = np.corrcoef([2, 0.5, 3], [200, -100, 200])[0, 1]  # pooling copies changes nothing
    assert abs(figures["r_ratio_next_change"] - round(expected, 3)) < 1e-9
    assert figures["median_ratio"] == 2.0


def test_an_unknown_task_is_refused_naming_the_tasks_there(tmp_path):
    source = tmp_path / "paper_preset.json"
    source.write_text(json.dumps({"tasks": {"cartpole_swingup": {"impls": {"preset": {"seeds": {"seed0": _seed()}},
                                                                            "empty": {"seeds": {}}}}}}))
    script = str(REPO / "benchmarks" / "calibration_lag.py")
    bad = subprocess.run([sys.executable, script, "--source", str(source), "--task", "walker_run"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode != 0 and "walker_run" in bad.stderr and "cartpole_swingup" in bad.stderr
