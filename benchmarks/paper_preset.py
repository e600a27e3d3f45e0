"""The `paper` preset beside the plain-PyTorch reference (`reference_ddpg.py`): same tasks, seeds and budget.

Preset runs are `python -m ddpg_trl.train +task=TASK seed=S resume=auto` in fixed run directories and reference
runs keep a checkpoint, so a stopped benchmark continues where it stopped when run again, and a larger
`--frames` trains the same runs further. The preset's variants are in `PRESET_OVERRIDES` (e.g. `preset_fpb1`:
one frame per collector batch). Runs go in parallel, one torch thread each, to
`benchmarks/runs/paper_preset/IMPL/TASK_seedS`. Results accumulate per task in
`benchmarks/results/paper_preset.json`, one entry per implementation of a task, each with the budget (`frames`)
and seeds (`seeds_asked`) of the call that wrote it: eval-return curves, their median and seed-to-seed spread,
the critic's largest train-mode mean Q, the random policy's return, the goals of each task, and `curve_means`
(each run's mean eval return over 10k-150k, -200k and -300k, with exact Mann-Whitney p between implementations).
A seed whose run directory is missing or behind (a run made on another machine) keeps its entry from the
committed results, and `from_committed_results` lists those seeds. Each seed collected from its run directory
carries the run's `versions.json` (the software of each stretch it was trained in; the file's own `machine` is
the collecting one's).

    python benchmarks/paper_preset.py --tasks cartpole_swingup --seeds 0 1 2 3 4 --frames 300000 [--jobs 2]
    python benchmarks/paper_preset.py --tasks cheetah_run --frames 100000 --impls preset   # one side only
    python benchmarks/paper_preset.py --tasks cartpole_swingup --frames 300000 --collect   # no training
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, mann_whitney_p, rows_of, train_until, write_result  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RUNS = HERE / "runs" / "paper_preset"
EVAL_EVERY = 10_000
Q_LIMIT = 110.0  # the goal's bound on the train-mode mean Q (rewards in [0, 1] allow 100 at gamma 0.99)
# The reference with the choices the preset makes where the paper is silent (docs/paper_preset.md).
REFERENCE_FLAGS = ["--target-mode", "train", "--wd-form", "decoupled", "--ou-dt", "1.0"]


# The preset as shipped, and with its update in one pass (the actor's gradient through the critic before the
# critic's step: the order of the preset's runs before the sequential update became its default).
PRESET_OVERRIDES = {"preset": [], "preset_joint": ["learner.update_order=joint"],
                    # batch norm on the actor's output layer too (network.actor_output_norm)
                    "preset_output_norm": ["network.actor_output_norm=true"],
                    # one frame, then one update, as the reference and the paper's Algorithm 1 alternate them
                    "preset_fpb1": ["collector.frames_per_batch=1"],
                    # the actor's running statistics averaged over ~200 minibatches, not ~20 (less noise in acting)
                    "preset_bn_momentum_0.01": ["network.bn_momentum=0.01"],
                    # four times the uniform-random warm-up: more of the replay covers the whole action range
                    "preset_warmup_20k": ["init_random_frames=20000"],
                    # each hidden layer's batch norm after its ReLU, on the next layer's input
                    "preset_bn_after_relu": ["network.bn_after_relu=true"],
                    # the preset as shipped, trained on to the 500k frames of a default run
                    "preset_500k": []}
IMPLS = [*PRESET_OVERRIDES, "reference"]


def command(impl: str, task: str, seed: int, frames: int, run_dir: Path) -> list[str]:
    if impl in PRESET_OVERRIDES:
        return [sys.executable, "-m", "ddpg_trl.train", f"+task={task}", "experiment=paper", f"seed={seed}",
                f"total_frames={frames}", f"eval_every={EVAL_EVERY}", "eval_episodes=5", "checkpoint_every=50000",
                "logger=none", "progress=false", "threads=1", "resume=auto", f"hydra.run.dir={run_dir}",
                *PRESET_OVERRIDES[impl]]
    return [sys.executable, str(HERE / "reference_ddpg.py"), "--task", task, "--seed", str(seed), "--frames",
            str(frames), "--eval-every", str(EVAL_EVERY), "--out", str(run_dir), *REFERENCE_FLAGS]


def run(impl: str, task: str, seed: int, frames: int) -> None:
    run_dir = RUNS / impl / f"{task}_seed{seed}"
    train_until(run_dir, command(impl, task, seed, frames, run_dir), frames, f"{impl} {task} seed {seed}", REPO)


def seed_summary(run_dir: Path, frames: int) -> dict | None:
    rows = [r for r in rows_of(run_dir) if r["frames"] <= frames]
    evals = [r for r in rows if "eval/return_mean" in r]
    if not evals:
        return None
    return {
        "curve": [[r["frames"], round(r["eval/return_mean"], 1)] for r in evals],
        "eval_q": [[r["frames"], round(r["eval/q_mean"], 2)] for r in evals],
        "observed": [[r["frames"], round(r["eval/observed_return_mean"], 2)] for r in evals],
        "frames": evals[-1]["frames"],
        "final_return": round(evals[-1]["eval/return_mean"], 1),
        "max_train_q": round(max((r["train/q_mean"] for r in rows if "train/q_mean" in r), default=0.0), 2),
        # the software of each stretch the run was trained in (the result file's own machine is the collector's)
        **({"versions": json.loads(versions.read_text())} if (versions := run_dir / "versions.json").is_file() else {}),
    }


def seed_result(run_dir: Path, kept: dict | None, frames: int) -> tuple[dict | None, bool]:
    """One seed's summary from its run directory, or ``kept`` (its committed summary) where that went further:
    runs made on another machine leave only their JSON. The flag says which of the two it is."""
    local = seed_summary(run_dir, frames)
    if kept and kept["frames"] <= frames and (local is None or kept["frames"] > local["frames"]):
        return kept, True
    return local, False


def seed_summaries(runs: Path, task: str, seeds: list[int], frames: int, committed: dict) -> tuple[dict, list[str]]:
    """Each seed's summary (:func:`seed_result`) from ``runs/TASK_seedS`` or ``committed`` (the committed
    summaries by seed name), and the names of the seeds that came from ``committed``."""
    found = {f"seed{s}": seed_result(runs / f"{task}_seed{s}", committed.get(f"seed{s}"), frames) for s in seeds}
    return {s: x for s, (x, _) in found.items() if x}, [s for s, (x, old) in found.items() if x and old]


def spread(seeds: dict[str, dict]) -> dict[int, tuple[float, float, float]]:
    """(median, min, max) over seeds of the eval return at every frame all seeds have reached."""
    curves = [dict(map(tuple, s["curve"])) for s in seeds.values()]
    common = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
    return {f: (statistics.median(c[f] for c in curves), min(c[f] for c in curves), max(c[f] for c in curves))
            for f in common}


def curve_summary(per_seed: dict[str, dict], seeds: list[int], frames: int) -> dict:
    """The budget and seeds asked for, the seeds' summaries with their median, min and max curves over seeds,
    the median final return, and whether every seed asked for has reached ``frames``. The budget belongs to the
    implementation: implementations of one task kept from earlier calls were run to budgets of their own."""
    stats = spread(per_seed)
    finals = [s["final_return"] for s in per_seed.values()]
    return {
        "frames": frames,
        "seeds_asked": seeds,
        "seeds": per_seed,
        "median_curve": [[f, m] for f, (m, _, _) in stats.items()],
        "min_curve": [[f, lo] for f, (_, lo, _) in stats.items()],
        "max_curve": [[f, hi] for f, (_, _, hi) in stats.items()],
        "median_final_return": statistics.median(finals) if finals else None,
        "complete": len(per_seed) == len(seeds) and all(s["frames"] >= frames for s in per_seed.values()),
    }


def task_summary(task: str, seeds: list[int], frames: int, impls: list[str], committed: dict) -> dict:
    """``committed``: the task's entry in the committed results, whose seeds stand in for missing run directories."""
    random_return = json.loads((REPO / "ddpg_trl" / "baselines" / "random_returns.json").read_text())["tasks"][task][
        "return_mean"]
    out: dict = {"random_return": round(random_return, 1), "impls": {}}
    for impl in impls:
        per_seed, old = seed_summaries(RUNS / impl, task, seeds, frames,
                                       committed.get("impls", {}).get(impl, {}).get("seeds", {}))
        if old:
            out.setdefault("from_committed_results", {})[impl] = old
        out["impls"][impl] = {**curve_summary(per_seed, seeds, frames),
                              "max_train_q": max((s["max_train_q"] for s in per_seed.values()), default=None)}
    out["goals"] = goals(task, out)
    return out


def goals(task: str, summary: dict) -> dict:
    """The issue's goals for this task, from the runs as far as they have got."""
    result = {}
    for impl, data in summary["impls"].items():
        seeds = data["seeds"].values()
        median = data["median_curve"]
        mine = {"every_seed_above_random": bool(seeds) and all(s["final_return"] > summary["random_return"]
                                                               for s in seeds),
                "median_rises": len(median) > 2 and median[-1][1] > median[1][1]}
        if task == "cartpole_swingup":
            mine["max_train_q_below_110"] = data["max_train_q"] is not None and data["max_train_q"] <= Q_LIMIT
            mine["median_700_by_300k"] = any(f <= 300_000 and m >= 700 for f, m in median)
        result[impl] = mine
    if {"preset", "reference"} <= set(summary["impls"]):
        result["agreement"] = agreement(*(summary["impls"][k] for k in ("preset", "reference")))
    return result


def curve_means(summary: dict, ends=(150_000, 200_000, 300_000)) -> dict:
    """Each run's mean eval return over 10k-END, their median per implementation, and the exact Mann-Whitney p
    of every pair of implementations whose seeds all reached END (whole curves compare where finals are noisy)."""
    out = {}
    for end in ends:
        means = {impl: [statistics.mean(r for f, r in s["curve"] if EVAL_EVERY <= f <= end)
                        for s in data["seeds"].values()]
                 for impl, data in summary["impls"].items()
                 if data["seeds"] and all(s["frames"] >= end for s in data["seeds"].values())}
        if len(means) < 2:
            continue
        out[f"10k-{end // 1000}k"] = {
            "medians": {impl: round(statistics.median(m), 1) for impl, m in means.items()},
            "p": {f"{a}/{b}": round(mann_whitney_p(means[a], means[b]), 3) for a, b in itertools.combinations(means, 2)}}
    return out


def agreement(a: dict, b: dict) -> dict:
    """Whether each median curve lies within the other's seed-to-seed spread, frame by frame."""
    lo_a, hi_a = dict(map(tuple, a["min_curve"])), dict(map(tuple, a["max_curve"]))
    lo_b, hi_b = dict(map(tuple, b["min_curve"])), dict(map(tuple, b["max_curve"]))
    med_a, med_b = dict(map(tuple, a["median_curve"])), dict(map(tuple, b["median_curve"]))
    frames = sorted(set(med_a) & set(med_b))
    inside = [f for f in frames if lo_b[f] <= med_a[f] <= hi_b[f] and lo_a[f] <= med_b[f] <= hi_a[f]]
    return {"frames_compared": len(frames), "frames_within_spread": len(inside),
            "outside_at": [f for f in frames if f not in inside], "agree": bool(frames) and len(inside) == len(frames)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["cartpole_swingup"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--frames", type=int, default=300_000)
    parser.add_argument("--impls", nargs="+", default=["preset", "reference"], choices=IMPLS)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--collect", action="store_true", help="summarise the runs as they stand; train nothing")
    args = parser.parse_args()

    if not args.collect:
        jobs = [(impl, task, seed) for task in args.tasks for seed in args.seeds for impl in args.impls]
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(lambda j: run(*j, args.frames), jobs))

    previous = RESULTS / "paper_preset.json"
    tasks = json.loads(previous.read_text())["tasks"] if previous.is_file() else {}
    for task in args.tasks:
        # Implementations not run this time keep their entries (and their own budget) from earlier runs.
        kept = {k: v for k, v in tasks.get(task, {}).get("impls", {}).items() if k not in args.impls}
        summary = task_summary(task, args.seeds, args.frames, args.impls, tasks.get(task, {}))
        if kept:
            summary["impls"] = {**kept, **summary["impls"]}
            summary["kept_from_earlier"] = sorted(kept)
            summary["goals"] = goals(task, summary)
        summary["curve_means"] = curve_means(summary)
        tasks[task] = summary
    write_result("paper_preset", {"reference_flags": REFERENCE_FLAGS, "tasks": tasks})


if __name__ == "__main__":
    main()
