"""How far apart two runs of the same recipe land, and which diagnosis variants stand out from that spread.

The reference with the preset's three choices has been run on cartpole_swingup seeds 0-4 twice: by an earlier
release (``reference_100k_earlier`` in ``results/paper_preset.json``) and by the current one (the first 100k
frames of the ``reference`` runs there). The two releases compute the same update, but not bit for bit, so the
same seeds took other paths: the two sets of five runs are two draws of one recipe. This script puts them side
by side, pools them into one baseline of ten runs, and compares every variant of
``results/paper_diagnosis.json`` that has all five seeds with it, on two figures per run:

- ``final``: the eval return at ``--frames`` (one evaluation: it swings by hundreds from one to the next);
- ``curve_mean``: the mean eval return over the evaluations from 10k frames to ``--frames``.

Each comparison gives both medians and the exact two-sided Mann-Whitney p (``_common.mann_whitney_p``).

    python benchmarks/diagnosis_spread.py [--task cartpole_swingup] [--frames 100000]
        [--preset results/paper_preset.json] [--diagnosis results/paper_diagnosis.json]

Writes ``benchmarks/results/diagnosis_spread.json`` and prints it as its last line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, mann_whitney_p, write_result  # noqa: E402

SEEDS = range(5)
FIGURES = ("final", "curve_mean")
BASELINE_DRAWS = {"earlier_release": "reference_100k_earlier", "current_release": "reference"}


def run_figures(curve: list[list[float]], frames: int) -> dict[str, float]:
    """``final`` (the eval return at ``frames``) and ``curve_mean`` (the mean from 10k frames to ``frames``)."""
    points = {int(f): r for f, r in curve}
    if frames not in points:
        raise ValueError(f"the curve stops at {max(points)} frames, before {frames}")
    window = [r for f, r in points.items() if 10_000 <= f <= frames]
    return {"final": round(points[frames], 1), "curve_mean": round(statistics.fmean(window), 1)}


def summary(runs: list[dict[str, float]]) -> dict:
    """The runs' figures and their medians."""
    return {key: {"runs": (values := [r[key] for r in runs]), "median": round(statistics.median(values), 1)}
            for key in FIGURES}


def compare(variant: dict, baseline: dict) -> dict[str, float]:
    """Exact two-sided rank-test p of each figure, a variant's runs against the baseline's."""
    return {key: round(mann_whitney_p(variant[key]["runs"], baseline[key]["runs"]), 3) for key in FIGURES}


def spread(preset: dict, diagnosis: dict, task: str, frames: int) -> dict:
    """The two draws of the baseline, their pool, and every complete variant against the pool."""
    impls = preset["tasks"][task]["impls"]
    draw_runs = {name: [run_figures(impls[impl]["seeds"][f"seed{s}"]["curve"], frames) for s in SEEDS]
                 for name, impl in BASELINE_DRAWS.items()}
    draws = {name: summary(runs) for name, runs in draw_runs.items()}
    pooled = summary([run for runs in draw_runs.values() for run in runs])
    variants = {}
    for name, entry in diagnosis["runs"].items():
        results = entry.get("results", {})
        keys = [f"{task}_seed{s}_{frames // 1000}k" for s in SEEDS]
        if not all(k in results for k in keys):
            continue  # fewer than five seeds: too few for a rank test against ten
        figures = summary([run_figures(results[k]["curve"], frames) for k in keys])
        variants[name] = {**figures, "p_against_pooled": compare(figures, pooled)}
    return {"task": task, "frames": frames, "seeds": list(SEEDS), "baseline_draws": draws,
            "p_between_draws": compare(draws["earlier_release"], draws["current_release"]),
            "pooled_baseline": pooled, "variants": variants}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole_swingup")
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--preset", type=Path, default=RESULTS / "paper_preset.json")
    parser.add_argument("--diagnosis", type=Path, default=RESULTS / "paper_diagnosis.json")
    args = parser.parse_args()
    preset, diagnosis = (json.loads(path.read_text()) for path in (args.preset, args.diagnosis))
    with_draws = [task for task, entry in preset["tasks"].items()
                  if all(impl in entry["impls"] for impl in BASELINE_DRAWS.values())]
    if args.task not in with_draws:
        sys.exit(f"{args.preset.name} has both reference draws ({', '.join(BASELINE_DRAWS.values())}) only for "
                 f"{', '.join(with_draws) or 'no task'}, not {args.task!r}")
    write_result("diagnosis_spread", spread(preset, diagnosis, args.task, args.frames))


if __name__ == "__main__":
    main()
