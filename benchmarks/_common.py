"""Helpers shared by the benchmark scripts: machine description and the JSON result file."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
# The pixel settings the pixel benchmarks name (their committed results use these names), as overrides.
PIXEL_SETTINGS = {"paper_pixels": ["obs=pixels"], "modern_pixels": ["experiment=modern", "obs=pixels"]}


def machine() -> dict:
    """The machine and the software versions (``ddpg_trl.versions``) a result came from."""
    import torch

    from ddpg_trl.versions import machine_fingerprint, software_versions

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "versions": software_versions(),
        **machine_fingerprint(),
    }


def provenance(script: str) -> dict:
    """Where a result comes from: the command that ran ``benchmarks/SCRIPT``, the date, the machine."""
    return {
        "command": "python " + " ".join(shlex.quote(a) for a in [f"benchmarks/{script}", *sys.argv[1:]]),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(),
    }


def write_result(name: str, figures: dict, script: str | None = None) -> dict:
    """Write ``benchmarks/results/NAME.json`` and print the same object as the last line.

    ``script`` names the benchmark script when it is not ``NAME.py`` (a variant's results).
    """
    result = {"benchmark": name, **provenance(script or f"{name}.py"), **figures}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return result


def complete_lines(path: Path) -> list[str]:
    """The lines of a JSON-lines file that parse (none if it is missing; a run being written can end in half a
    line)."""
    lines = []
    for line in path.read_text().splitlines() if path.is_file() else []:
        try:
            json.loads(line)
        except ValueError:
            continue
        lines.append(line)
    return lines


def rows_of(run_dir: Path) -> list[dict]:
    """The rows of a run's ``metrics.jsonl`` (none if it has not started)."""
    return [json.loads(line) for line in complete_lines(run_dir / "metrics.jsonl")]


def reached(run_dir: Path) -> int:
    """The frames of a run's last evaluation (-1 before its first)."""
    return max((r["frames"] for r in rows_of(run_dir) if "eval/return_mean" in r), default=-1)


def train_until(run_dir: Path, command: list[str], frames: int, label: str, cwd: Path) -> None:
    """Run ``command`` (a resumable training run in ``run_dir``) unless the run has been evaluated at
    ``frames`` already; a failure is reported on stderr, and the other runs go on."""
    if reached(run_dir) >= frames:
        return
    proc = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"{label} failed:\n{proc.stderr[-3000:]}", file=sys.stderr)


def mann_whitney_p(a: list[float], b: list[float]) -> float:
    """Exact two-sided Mann-Whitney p of samples ``a`` and ``b`` (``ddpg_trl.report.rank_test_p``; imported
    here on first use, so that a benchmark sets up its environment before ddpg_trl loads)."""
    from ddpg_trl.report import rank_test_p

    return rank_test_p(a, b)


def rebuild_from_checkpoint(checkpoint: Path, seed: int):
    """A checkpoint's run on the CPU, for probing: its state, its config, a fresh env seeded with ``seed`` and
    the actor and critic with the checkpoint's weights (ddpg_trl imported on first use, as above)."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from ddpg_trl.builder import build_networks, seed_everything
    from ddpg_trl.checkpoint import load_checkpoint

    state = load_checkpoint(checkpoint)
    cfg = OmegaConf.create(state["config"])
    cfg.device = "cpu"
    seed_everything(seed)
    env = instantiate(cfg.env)(seed=seed)
    actor, critic = build_networks(cfg, env)
    actor.load_state_dict(state["learner"]["actor"])
    critic.load_state_dict(state["learner"]["critic"])
    return state, cfg, env, actor, critic
