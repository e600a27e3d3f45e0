"""Pixel training frames/s on this machine: cartpole_swingup from pixels, learning included.

Runs `python -m ddpg_trl.train` for each preset on a short budget and reads `time/fps` (agent steps per
second, one gradient step per step) from the part of the run after the random warm-up. Environment
frames/s are agent steps/s times the action repeat, the unit pixel-based papers count frames in.

    python benchmarks/pixel_training.py [--frames N] [--presets paper_pixels modern_pixels] [--device cpu]

The default budget is 1500 agent steps for paper_pixels and 300 for modern_pixels, whose batch-256 84x84
updates take seconds each on a CPU: that preset is sized for a GPU.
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
from _common import write_result  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from ddpg_trl.metrics import read_metrics  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEFAULT_FRAMES = {"paper_pixels": 1500, "modern_pixels": 300}


def run(preset: str, frames: int, device: str) -> dict:
    warmup = frames // 3
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", f"experiment={preset}",
               f"total_frames={frames}", f"init_random_frames={warmup}", f"eval_every={frames}", "eval_episodes=1",
               f"checkpoint_every={frames}", "trainer.log_every=100", "progress=false", "logger=none",
               f"device={device}", "buffer.storage.max_size=100000", f"hydra.run.dir={run_dir}"]
        start = time.perf_counter()
        subprocess.run(cmd, cwd=tmp, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        rows = read_metrics(run_dir)
        repeat = OmegaConf.load(run_dir / "config.yaml").env.action_repeat
    learning = [r["time/fps"] for r in rows if "time/fps" in r and r["frames"] > warmup + 100]
    fps = statistics.median(learning)
    return {"agent_steps_per_s": round(fps, 1), "env_frames_per_s": round(fps * repeat, 1), "action_repeat": repeat,
            "frames": frames, "warmup_frames": warmup, "wall_s": round(wall, 1),
            "command": " ".join(cmd[1:-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None, help="agent steps per run (default per preset)")
    parser.add_argument("--presets", nargs="+", default=["paper_pixels", "modern_pixels"])
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    results = {preset: run(preset, args.frames or DEFAULT_FRAMES.get(preset, 1500), args.device)
               for preset in args.presets}
    write_result("pixel_training", {
        "task": "cartpole_swingup", "device": args.device, "presets": results,
        "note": "median time/fps over log intervals after the warm-up; one gradient step per agent step"})


if __name__ == "__main__":
    main()
