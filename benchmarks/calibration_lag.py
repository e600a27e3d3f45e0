"""Does the critic's overestimation come before the policy's falls, or after them?

Reads the per-seed learning curves of ``results/paper_preset.json`` (each evaluation's mean return, the
critic's eval-mode mean Q over the test episodes' states, and the discounted return those episodes observed)
and, for each implementation of a task and each window of frames (``--windows``), pairs every evaluation in
the window with the next one there:

- ``r_ratio_next_change``: the correlation between the ratio Q / observed at one evaluation and the change in
  eval return to the next. Negative if overestimation comes before a fall.
- ``r_ratio_return``: the correlation between that ratio and the return at the same evaluation. Negative if the
  ratio is high because the current policy does worse than the replay the critic learnt from.
- the mean change to the next evaluation after a ratio above ``--high`` and after one at or below 1.

Evaluations whose observed discounted return is below 1 are left out: the ratio is meaningless there.

    python benchmarks/calibration_lag.py [--task cartpole_swingup] [--windows 100000:200000 200000:300000]

Writes ``benchmarks/results/calibration_lag.json`` and prints it as its last line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, write_result  # noqa: E402

MIN_OBSERVED = 1.0  # below this discounted return, Q / observed says nothing


def pearson(x: list[float], y: list[float]) -> float:
    """Pearson's correlation of two equally long samples (``nan`` when either is constant)."""
    try:
        return statistics.correlation(x, y)
    except statistics.StatisticsError:  # a constant sample
        return float("nan")


def pairs(seed: dict, start: int, end: int | None = None) -> list[tuple[float, float, float]]:
    """``(ratio, return, next return - return)`` for each evaluation from ``start`` to ``end`` frames that has a
    next one there, from one seed's ``curve``, ``eval_q`` and ``observed`` lists of ``[frames, value]``."""
    curve, q, observed = (dict(map(tuple, seed[k])) for k in ("curve", "eval_q", "observed"))
    frames = sorted(f for f in curve if start <= f <= (end or f) and f in q and f in observed)
    return [(q[a] / observed[a], curve[a], curve[b] - curve[a])
            for a, b in zip(frames, frames[1:]) if observed[a] >= MIN_OBSERVED]


def lag_figures(seeds: dict[str, dict], start: int, end: int | None, high: float) -> dict:
    """The figures of one implementation: its seeds' pairs pooled."""
    rows = [row for seed in seeds.values() for row in pairs(seed, start, end)]
    if len(rows) < 3:
        return {"pairs": len(rows)}
    ratio, ret, change = (list(col) for col in zip(*rows))
    after_high = [c for r, _, c in rows if r > high]
    after_low = [c for r, _, c in rows if r <= 1.0]
    mean = lambda v: round(statistics.fmean(v), 1) if v else None  # noqa: E731
    return {"pairs": len(rows), "seeds": len(seeds),
            "r_ratio_next_change": round(pearson(ratio, change), 3),
            "r_ratio_return": round(pearson(ratio, ret), 3),
            "median_ratio": round(statistics.median(ratio), 3),
            f"mean_next_change_ratio_above_{high}": mean(after_high), f"n_ratio_above_{high}": len(after_high),
            "mean_next_change_ratio_at_most_1": mean(after_low), "n_ratio_at_most_1": len(after_low)}


def window(text: str) -> tuple[int, int]:
    """``"100000:200000"`` -> ``(100000, 200000)``: the first and last evaluations paired."""
    start, _, end = text.partition(":")
    return int(start), int(end)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole_swingup")
    parser.add_argument("--windows", type=window, nargs="+", default=[(100_000, 200_000), (200_000, 300_000)],
                        help="START:END frames of the evaluations paired with their next, one figure set each")
    parser.add_argument("--high", type=float, default=1.2, help="a ratio Q / observed counted as overestimation")
    parser.add_argument("--source", type=Path, default=RESULTS / "paper_preset.json")
    args = parser.parse_args()
    tasks = json.loads(args.source.read_text())["tasks"]
    if args.task not in tasks:
        sys.exit(f"error: no task {args.task!r} in {args.source} (it has: {', '.join(tasks)})")
    impls = {name: impl["seeds"] for name, impl in tasks[args.task]["impls"].items() if impl.get("seeds")}
    windows = {f"{start // 1000}k-{end // 1000}k": {name: lag_figures(seeds, start, end, args.high)
                                                    for name, seeds in impls.items()}
               for start, end in args.windows}
    repo = RESULTS.parent.parent
    write_result("calibration_lag", {
        "source": str(args.source.relative_to(repo)) if args.source.is_relative_to(repo) else str(args.source),
        "task": args.task, "high": args.high, "min_observed": MIN_OBSERVED, "windows": windows})


if __name__ == "__main__":
    main()
