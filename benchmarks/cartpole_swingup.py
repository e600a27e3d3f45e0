"""Learning benchmark: cartpole_swingup from states, presets paper, modern, modern_ln and modern_plus, several seeds.

Each run is a real `python -m ddpg_trl.train` process; runs go in parallel (one torch thread each).
Writes benchmarks/results/cartpole_swingup.json with eval-return curves, final returns, the median final
return per preset, frames/s, and whether the goal (median final return >= 850 with the best preset) is met.

    python benchmarks/cartpole_swingup.py [--frames 100000] [--seeds 0 1 2] [--jobs 2] [--reuse]
    python benchmarks/cartpole_swingup.py --presets modern --label NAME --overrides KEY=VALUE ...

With ``--label``, the overrides are a variant under trial: its runs go to benchmarks/runs/cartpole_swingup-NAME
and its figures to benchmarks/results/cartpole_swingup-NAME.json, leaving the preset baseline alone.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
GOAL = 850.0


def _finished(run_dir: Path, frames: int) -> bool:
    from ddpg_trl.metrics import read_metrics

    path = run_dir / "metrics.jsonl"
    return path.is_file() and any(r.get("frames") == frames and "eval/return_mean" in r for r in read_metrics(path))


def run_one(preset: str, seed: int, frames: int, eval_every: int, run_root: Path, reuse: bool,
            overrides: list[str]) -> dict:
    run_dir = run_root / f"{preset}_seed{seed}"
    cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", f"experiment={preset}",
           f"seed={seed}", f"total_frames={frames}", f"eval_every={eval_every}", "eval_episodes=5",
           f"checkpoint_every={frames}", "logger=none", "progress=false", "threads=1", *overrides,
           f"hydra.run.dir={run_dir}"]
    start = time.perf_counter()
    reused = reuse and _finished(run_dir, frames)
    if not reused:
        shutil.rmtree(run_dir, ignore_errors=True)
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{preset} seed {seed} failed:\n{proc.stderr[-3000:]}")
    wall = time.perf_counter() - start
    from ddpg_trl.metrics import read_metrics

    rows = read_metrics(run_dir)
    curve = [(r["frames"], r["eval/return_mean"]) for r in rows if "eval/return_mean" in r]
    fps = [r["time/fps"] for r in rows if "time/fps" in r and r["frames"] > 10_000]
    return {"preset": preset, "seed": seed, "curve": curve, "final_return": curve[-1][1],
            "fps_median": statistics.median(fps), "wall_s": None if reused else wall, "reused": reused}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--presets", nargs="+", default=["paper", "modern", "modern_ln", "modern_plus"])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--reuse", action="store_true",
                        help="keep finished runs already in benchmarks/runs/ instead of training them again")
    parser.add_argument("--overrides", nargs="*", default=[], help="extra training overrides (a variant)")
    parser.add_argument("--label", default=None, help="name of the variant; required with --overrides")
    args = parser.parse_args()
    if args.overrides and not args.label:
        parser.error("--overrides needs --label, so that the variant does not overwrite the baseline results")
    name = f"cartpole_swingup-{args.label}" if args.label else "cartpole_swingup"
    run_root = REPO / "benchmarks" / "runs" / name

    jobs = [(p, s) for s in args.seeds for p in args.presets]
    with ThreadPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(lambda ps: run_one(*ps, args.frames, args.eval_every, run_root, args.reuse,
                                                args.overrides), jobs))

    presets = {}
    for preset in args.presets:
        mine = [r for r in runs if r["preset"] == preset]
        finals = [r["final_return"] for r in mine]
        presets[preset] = {
            "final_returns": finals,
            "median_final_return": statistics.median(finals),
            "fps_median": statistics.median(r["fps_median"] for r in mine),
            "curves": {str(r["seed"]): r["curve"] for r in mine},
            "wall_s": [r["wall_s"] and round(r["wall_s"], 1) for r in mine],
        }
    best = max(presets, key=lambda p: presets[p]["median_final_return"])
    write_result(name, {
        "task": "cartpole_swingup", "frames": args.frames, "seeds": args.seeds, "parallel_jobs": args.jobs,
        "overrides": args.overrides,
        "presets": presets, "better_preset": best,
        "median_final_return_best": presets[best]["median_final_return"],
        "goal": f"median final eval return >= {GOAL} with the better preset",
        "goal_met": presets[best]["median_final_return"] >= GOAL,
    }, script="cartpole_swingup.py")


if __name__ == "__main__":
    main()
