"""Run metrics: one JSON object per log event in ``metrics.jsonl``, mirrored to a TorchRL logger."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import torch
from torchrl.record.loggers import Logger
from torchrl.record.loggers.wandb import WandbLogger


class MetricsWriter:
    """Write namespaced scalar metrics (``train/...``, ``eval/...``, ``loss/...``, ``time/...``).

    Every call appends one line ``{"frames": N, "<name>": value, ...}`` to ``metrics.jsonl`` in the run
    directory, whatever the backend, and forwards each scalar to the TorchRL logger if there is one.

    Args:
        run_dir: the run directory; ``metrics.jsonl`` is created there.
        logger: a TorchRL logger (CSV, wandb, TensorBoard), or ``None``.

    Example:
        >>> writer = MetricsWriter(tmp_path, logger=None)                 # doctest: +SKIP
        >>> writer.log({"eval/return_mean": 812.0}, frames=100_000)       # doctest: +SKIP
    """

    def __init__(self, run_dir: str | Path, logger: Logger | None = None) -> None:
        self.path = Path(run_dir) / "metrics.jsonl"
        self.calibration_path = Path(run_dir) / "q_calibration.jsonl"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.logger = logger
        self._file = self.path.open("a", buffering=1)

    def log(self, metrics: dict[str, Any], frames: int) -> None:
        values = {k: float(v) for k, v in metrics.items()}
        self._file.write(json.dumps({"frames": int(frames), **values}) + "\n")
        if self.logger is not None:
            for name, value in values.items():
                if math.isfinite(value):
                    self.logger.log_scalar(name, value, step=int(frames))

    def truncate(self, frames: int) -> int:
        """Drop the rows of both files logged after ``frames`` (see :func:`truncate_metrics`); return how
        many metric rows went."""
        self._file.close()
        dropped = truncate_metrics(self.path.parent, frames)
        truncate_metrics(self.path.parent, frames, self.calibration_path.name)
        self._file = self.path.open("a", buffering=1)
        return dropped

    def log_calibration(self, q: torch.Tensor, observed: torch.Tensor, frames: int, points: int = 1000) -> None:
        """Append one evaluation's (Q estimate, observed discounted return) pairs to ``q_calibration.jsonl``,
        thinned evenly to at most ``points`` pairs."""
        keep = torch.linspace(0, len(q) - 1, min(points, len(q))).long()
        row = {"frames": int(frames), "q": [round(v, 4) for v in q[keep].tolist()],
               "return": [round(v, 4) for v in observed[keep].tolist()]}
        with self.calibration_path.open("a") as file:
            file.write(json.dumps(row) + "\n")

    def log_video(self, path: Path, frames: int) -> None:
        """Send a recorded mp4 to the logger: wandb uploads the file; TensorBoard and CSV keep it local."""
        if isinstance(self.logger, WandbLogger):
            import wandb

            self.logger.experiment.log({"eval/video": wandb.Video(str(path), format="mp4")}, step=int(frames))

    def close(self) -> None:
        self._file.close()


def truncate_metrics(run_dir: str | Path, frames: int, name: str = "metrics.jsonl") -> int:
    """Drop the rows of ``name`` logged after ``frames`` (by a run killed after its last checkpoint);
    return how many.

    The file is rewritten under a temporary name and renamed, so a kill here loses nothing.
    """
    path = Path(run_dir) / name
    if not path.is_file():
        return 0
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    kept = [line for line in lines if json.loads(line)["frames"] <= frames]
    if len(kept) < len(lines):
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text("".join(line + "\n" for line in kept))
        os.replace(tmp, path)
    return len(lines) - len(kept)


def read_metrics(path: str | Path) -> list[dict[str, float]]:
    """Load ``metrics.jsonl`` (a path to the file or to its run directory) as a list of dicts."""
    path = Path(path)
    if path.is_dir():
        path = path / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
