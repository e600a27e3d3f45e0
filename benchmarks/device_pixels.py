"""GPU check for pixel training: cartpole_swingup from pixels for a fixed wall-clock budget.

Meant for a machine with a CUDA GPU, in one short call (default 4 minutes of training): trains
`experiment=modern obs=pixels` (`--preset modern_pixels`) with `device=cuda`, stops the run with SIGTERM when the budget is spent (the
run writes a checkpoint and exits 143, as any interrupted run does), and reports agent steps/s,
environment frames/s (times the action repeat) and the evaluation returns reached.

    MUJOCO_GL=egl python benchmarks/device_pixels.py [--seconds 240] [--preset modern_pixels] [--device cuda]
                                                     [--threads 1]

Writes benchmarks/results/device_pixels.json and prints it as its last line. With `--device cpu` (a
longer CPU run of the same kind, e.g. `--device cpu --preset paper_pixels --threads 2 --seconds 2400`)
it writes benchmarks/results/device_pixels-cpu.json instead, leaving the GPU figures alone.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import PIXEL_SETTINGS, write_result
from omegaconf import OmegaConf

from ddpg_trl.metrics import read_metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=240)
    parser.add_argument("--preset", default="modern_pixels", choices=list(PIXEL_SETTINGS))
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--eval-every", type=int, default=5000, help="agent steps between evaluations")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the training run")
    args = parser.parse_args()
    import torch

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        sys.exit("error: --device cuda, but torch sees no CUDA device")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", *PIXEL_SETTINGS[args.preset],
               "total_frames=1000000", "init_random_frames=1000", f"eval_every={args.eval_every}",
               "eval_episodes=5", "checkpoint_every=1000000", "trainer.log_every=500", "progress=false",
               "logger=none", f"device={args.device}", "buffer.storage.max_size=500000", f"threads={args.threads}",
               f"hydra.run.dir={run_dir}"]
        proc = subprocess.Popen(cmd, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            proc.wait(args.seconds)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=120)
        if proc.returncode not in (0, 128 + signal.SIGTERM):
            sys.exit(f"error: the training run failed (exit {proc.returncode}):\n{stderr[-3000:]}")
        rows = read_metrics(run_dir)
        repeat = OmegaConf.load(run_dir / "config.yaml").env.action_repeat
    fps = [r["time/fps"] for r in rows if "time/fps" in r and r["frames"] > 1500]
    evals = [(r["frames"], round(r["eval/return_mean"], 1)) for r in rows if "eval/return_mean" in r]
    steps = max(r["frames"] for r in rows)
    name = "device_pixels" if args.device.startswith("cuda") else f"device_pixels-{args.device}"
    write_result(name, {
        "task": "cartpole_swingup", "preset": args.preset, "device": args.device, "threads": args.threads,
        "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "wall_budget_s": args.seconds, "agent_steps": steps, "env_frames": steps * repeat, "action_repeat": repeat,
        "agent_steps_per_s": round(statistics.median(fps), 1) if fps else None,
        "env_frames_per_s": round(statistics.median(fps) * repeat, 1) if fps else None,
        "eval_returns": evals, "last_eval_return": evals[-1][1] if evals else None,
        "train_command": " ".join(cmd[1:-1]),
    }, script="device_pixels.py")


if __name__ == "__main__":
    main()
