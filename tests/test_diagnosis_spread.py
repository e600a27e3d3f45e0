"""`benchmarks/diagnosis_spread.py`: two draws of the baseline pooled, and the variants compared with the pool."""

import json
import subprocess
import sys

import pytest

from tests.conftest import REPO, load_benchmark


def _curve(values):
    """An eval curve at 0, 10k, ..., 100k frames: 0 at 0 frames, then ``values``."""
    return [[0, 0.0]] + [[10_000 * (i + 1), v] for i, v in enumerate(values)]


def _seeds(finals, level=100.0):
    """Five seeds whose curves sit at ``level`` until their last evaluation, ``finals[s]`` at 100k."""
    return {f"seed{s}": {"curve": _curve([level] * 9 + [final])} for s, final in enumerate(finals)}


def _inputs(tmp_path):
    preset = {"tasks": {"cartpole_swingup": {"impls": {
        "reference_100k_earlier": {"seeds": _seeds([100, 200, 300, 400, 500])},
        "reference": {"seeds": _seeds([150, 250, 350, 450, 550])}}}}}
    variant = {f"cartpole_swingup_seed{s}_100k": {"curve": _curve([900.0] * 10)} for s in range(5)}
    partial = {"cartpole_swingup_seed0_100k": {"curve": _curve([900.0] * 10)}}
    diagnosis = {"runs": {"better": {"results": variant}, "two_seeds": {"results": partial}}}
    paths = tmp_path / "preset.json", tmp_path / "diagnosis.json"
    for path, data in zip(paths, (preset, diagnosis)):
        path.write_text(json.dumps(data))
    return preset, diagnosis, paths


def test_the_two_draws_are_pooled_and_only_complete_variants_are_compared(tmp_path):
    spread = load_benchmark("diagnosis_spread")
    preset, diagnosis, _ = _inputs(tmp_path)
    out = spread.spread(preset, diagnosis, "cartpole_swingup", 100_000)
    assert out["baseline_draws"]["earlier_release"]["final"]["median"] == 300
    assert out["baseline_draws"]["current_release"]["final"]["median"] == 350
    # The mean over 10k-100k: nine evaluations at 100 and the last one.
    assert out["baseline_draws"]["earlier_release"]["curve_mean"]["runs"] == [100.0, 110.0, 120.0, 130.0, 140.0]
    pooled = out["pooled_baseline"]["final"]
    assert len(pooled["runs"]) == 10 and pooled["median"] == 325
    assert list(out["variants"]) == ["better"]  # two seeds are too few to set against ten
    # Every run of the variant above all ten baseline runs: exact p = 2 / C(15, 5).
    assert out["variants"]["better"]["p_against_pooled"]["final"] == pytest.approx(2 / 3003, abs=1e-3)
    assert out["p_between_draws"]["final"] > 0.5  # interleaved draws are not told apart


def test_a_curve_short_of_the_budget_and_a_task_without_draws_are_refused(tmp_path):
    spread = load_benchmark("diagnosis_spread")
    with pytest.raises(ValueError, match="stops at 100000 frames, before 200000"):
        spread.run_figures(_curve([1.0] * 10), 200_000)
    _, _, (preset, diagnosis) = _inputs(tmp_path)
    script = str(REPO / "benchmarks" / "diagnosis_spread.py")
    committed = REPO / "benchmarks" / "results" / "diagnosis_spread.json"
    before = committed.read_bytes() if committed.exists() else None
    bad = subprocess.run([sys.executable, script, "--preset", str(preset), "--diagnosis", str(diagnosis),
                          "--task", "walker_run"], capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode != 0 and "walker_run" in bad.stderr and "cartpole_swingup" in bad.stderr
    assert (committed.read_bytes() if committed.exists() else None) == before  # the committed figures stay
