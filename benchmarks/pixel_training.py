"""Pixel training frames/s on this machine: cartpole_swingup from pixels, learning included.

Runs `python -m ddpg_trl.train` for each preset on a short budget and reads `time/fps` (agent steps per
second, one gradient step per step) from the part of the run after the random warm-up. Environment
frames/s are agent steps/s times the action repeat, the unit pixel-based papers count frames in.

    python benchmarks/pixel_training.py [--frames N] [--presets paper_pixels modern_pixels] [--threads 1 2]
                                        [--device cpu]

Each preset runs once per torch thread count (`threads=N`): 1, the default, suits sweeps whose jobs
share the cores; 2 shows what a run alone on this 2-core machine gains.

`paper_pixels` is `obs=pixels` (the paper's), `modern_pixels` is `experiment=modern obs=pixels` (DrQ-v2's
conventions). The default budget is 1500 agent steps for paper_pixels and 300 for modern_pixels, whose
batch-256 84x84 updates take seconds each on a CPU: that setting is sized for a GPU.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import PIXEL_SETTINGS, write_result  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from ddpg_trl.metrics import read_metrics  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEFAULT_FRAMES = {"paper_pixels": 1500, "modern_pixels": 300}


def run(preset: str, frames: int, device: str, threads: int) -> dict:
    warmup = frames // 3
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", *PIXEL_SETTINGS[preset],
               f"total_frames={frames}", f"init_random_frames={warmup}", f"eval_every={frames}", "eval_episodes=1",
               f"checkpoint_every={frames}", "trainer.log_every=100", "progress=false", "logger=none",
               f"device={device}", "buffer.storage.max_size=100000", f"threads={threads}", f"hydra.run.dir={run_dir}"]
        start = time.perf_counter()
        subprocess.run(cmd, cwd=tmp, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        rows = read_metrics(run_dir)
        repeat = OmegaConf.load(run_dir / "config.yaml").env.action_repeat
    learning = [r["time/fps"] for r in rows if "time/fps" in r and r["frames"] > warmup + 100]
    fps = statistics.median(learning)
    return {"agent_steps_per_s": round(fps, 1), "env_frames_per_s": round(fps * repeat, 1), "action_repeat": repeat,
            "threads": threads, "frames": frames, "warmup_frames": warmup, "wall_s": round(wall, 1),
            "command": " ".join(cmd[1:-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None, help="agent steps per run (default per preset)")
    parser.add_argument("--presets", nargs="+", default=list(PIXEL_SETTINGS), choices=list(PIXEL_SETTINGS))
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to run")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    results, gains = {}, {}
    for preset in args.presets:
        for threads in args.threads:
            key = preset if threads == args.threads[0] else f"{preset} threads={threads}"
            results[key] = run(preset, args.frames or DEFAULT_FRAMES.get(preset, 1500), args.device, threads)
            if key != preset:
                gains[key] = round(results[key]["agent_steps_per_s"] / results[preset]["agent_steps_per_s"], 2)
    write_result("pixel_training", {
        "task": "cartpole_swingup", "device": args.device, "presets": results,
        f"speedup_over_threads={args.threads[0]}": gains,
        "note": "median time/fps over log intervals after the warm-up; one gradient step per agent step"})


if __name__ == "__main__":
    main()
