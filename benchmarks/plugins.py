"""The plug-ins' learning curves from states: TD3 (`experiment=td3`) and TD3 with prioritized replay beside
`modern_plus`, several seeds.

    python benchmarks/plugins.py [--tasks cartpole_swingup cheetah_run] [--variants td3 td3_prioritized modern_plus]
                                 [--seeds 0 1 2 3 4] [--frames 100000] [--jobs 2] [--collect]

Each run is `python -m ddpg_trl.train +task=TASK OVERRIDES seed=S resume=auto` in
`benchmarks/runs/plugins/VARIANT/TASK_seedS`, so a run stopped by the end of a session continues where its
last checkpoint left it when the command is given again; runs that have reached `--frames` are not started.
`--collect` summarises the runs as they stand; a seed whose run directory is missing or behind (a run made on
another machine) keeps its entry from the committed `results/plugins.json`, and `from_committed_results` lists
those seeds. Writes `benchmarks/results/plugins.json` (every seed's curve, the median curve, the finals, the
medians' ratios, and the goal: a TD3 median of 850 on cartpole_swingup at 100k steps, about what published TD3
reaches on the DeepMind Control Suite from states, read for TD3 with prioritized replay too) and prints it as
its last line. Prioritized replay's cost in steps/s is `benchmarks/prioritized_cost.py`'s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import train_until, write_result  # noqa: E402
from paper_preset import curve_summary, seed_summaries  # noqa: E402

REPO = HERE.parent
RUNS = HERE / "runs" / "plugins"
EVAL_EVERY = 10_000
GOAL = {"cartpole_swingup": 850.0}
VARIANTS = {"td3": ["experiment=td3"], "td3_prioritized": ["experiment=td3", "buffer=prioritized"],
            "modern_plus": ["experiment=modern_plus"]}


def command(variant: str, task: str, seed: int, frames: int, run_dir: Path) -> list[str]:
    return [sys.executable, "-m", "ddpg_trl.train", f"+task={task}", *VARIANTS[variant], f"seed={seed}",
            f"total_frames={frames}", f"eval_every={EVAL_EVERY}", "eval_episodes=5", "checkpoint_every=25000",
            "logger=none", "progress=false", "threads=1", "resume=auto", f"hydra.run.dir={run_dir}"]


def run(variant: str, task: str, seed: int, frames: int) -> None:
    run_dir = RUNS / variant / f"{task}_seed{seed}"
    train_until(run_dir, command(variant, task, seed, frames, run_dir), frames, f"{variant} {task} seed {seed}", REPO)


def summary(task: str, variants: list[str], seeds: list[int], frames: int, committed: dict) -> dict:
    out: dict = {"frames": frames, "seeds": seeds, "variants": {}}
    for variant in variants:
        committed_seeds = committed.get("tasks", {}).get(task, {}).get("variants", {}).get(variant, {}).get("seeds", {})
        per_seed, kept = seed_summaries(RUNS / variant, task, seeds, frames, committed_seeds)
        if kept:
            out.setdefault("from_committed_results", {})[variant] = kept
        out["variants"][variant] = {**curve_summary(per_seed, seeds, frames),
                                    "final_returns": [s["final_return"] for s in per_seed.values()]}
    finals = {p: {s: x["final_return"] for s, x in v["seeds"].items() if x["frames"] >= frames}
              for p, v in out["variants"].items()}
    reference = HERE / "results" / "cartpole_swingup.json"  # modern_plus on the same seeds, same budget
    if task == "cartpole_swingup" and not finals.get("modern_plus") and reference.is_file():
        committed = json.loads(reference.read_text())
        if committed.get("frames") == frames:
            finals["modern_plus"] = dict(zip((f"seed{s}" for s in committed["seeds"]),
                                             committed["presets"]["modern_plus"]["final_returns"]))
            out["modern_plus_from"] = "results/cartpole_swingup.json"
            out["modern_plus_final_returns"] = finals["modern_plus"]
    # Ratios of medians over the seeds both variants have finished, so that a partial variant compares fairly.
    for name, (a, b) in {"td3_over_modern_plus": ("td3", "modern_plus"),
                         "prioritized_over_uniform": ("td3_prioritized", "td3")}.items():
        common = sorted(set(finals.get(a, {})) & set(finals.get(b, {})))
        if common:
            out[name] = {"seeds": common, "ratio": round(statistics.median(finals[a][s] for s in common)
                                                         / statistics.median(finals[b][s] for s in common), 3)}
    td3 = out["variants"].get("td3", {}).get("median_final_return")
    if task in GOAL and td3 is not None:
        out["goal"] = {"median_final_return_at_least": GOAL[task], "met": td3 >= GOAL[task],
                       "complete": out["variants"]["td3"]["complete"]}
        # TD3 with prioritized replay is reported beside plain TD3, which the goal is about.
        if (prioritized := out["variants"].get("td3_prioritized", {})).get("median_final_return") is not None:
            out["goal"]["td3_prioritized"] = {"met": prioritized["median_final_return"] >= GOAL[task],
                                              "complete": prioritized["complete"]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["cartpole_swingup", "cheetah_run"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--collect", action="store_true", help="summarise the runs as they stand; train nothing")
    args = parser.parse_args()
    if not args.collect:
        jobs = [(v, t, s) for t in args.tasks for s in args.seeds for v in args.variants]
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(lambda j: run(*j, args.frames), jobs))
    results = HERE / "results" / "plugins.json"
    committed = json.loads(results.read_text()) if results.is_file() else {}
    write_result("plugins", {"eval_every": EVAL_EVERY, "variants": {v: VARIANTS[v] for v in args.variants},
                             "tasks": {t: summary(t, args.variants, args.seeds, args.frames, committed)
                                       for t in args.tasks}})


if __name__ == "__main__":
    main()
