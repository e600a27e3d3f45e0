"""Training throughput (frames/s, one gradient step per frame) on cartpole_swingup, by preset and
torch thread count, each measured by a real `python -m ddpg_trl.train` run, one run at a time.

    python benchmarks/throughput.py [--frames 6000] [--threads 1 2]

Writes benchmarks/results/throughput.json: per preset and thread count the median `time/fps` after the
random warm-up, the ratio of each thread count's frames/s to one thread's, and each preset's frames/s as a
ratio to the modern preset's at the same thread count, all measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def measure(preset: str, threads: int, frames: int, warmup: int) -> float:
    from ddpg_trl.metrics import read_metrics

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", f"experiment={preset}",
               f"threads={threads}", f"total_frames={frames}", f"init_random_frames={warmup}",
               f"eval_every={10 * frames}", "eval_episodes=1", f"checkpoint_every={10 * frames}",
               "logger=none", "progress=false", f"hydra.run.dir={tmp}/run"]
        subprocess.run(cmd, cwd=REPO, check=True, capture_output=True)
        rows = read_metrics(Path(tmp) / "run")
    # skip the warm-up and the first learning interval; the final interval includes the last evaluation
    fps = [r["time/fps"] for r in rows if "time/fps" in r and warmup + 1000 < r["frames"] < frames]
    return statistics.median(fps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--presets", nargs="+", default=["paper", "modern", "modern_ln", "modern_plus"])
    args = parser.parse_args()
    results = {}
    for preset in args.presets:
        fps = {t: measure(preset, t, args.frames, args.warmup) for t in args.threads}
        results[preset] = {
            "fps": {str(t): round(v, 1) for t, v in fps.items()},
            "ratio_to_1_thread": {str(t): round(v / fps[args.threads[0]], 3) for t, v in fps.items()},
        }
    if "modern" in results:  # what a preset's changes cost, against the preset it is built on
        base = results["modern"]["fps"]
        for preset in results:
            results[preset]["ratio_to_modern"] = {t: round(v / base[t], 3) for t, v in results[preset]["fps"].items()}
    write_result("throughput", {"task": "cartpole_swingup", "frames": args.frames, "presets": results,
                                "note": "frames/s with one gradient step per frame, learning included"})


if __name__ == "__main__":
    main()
