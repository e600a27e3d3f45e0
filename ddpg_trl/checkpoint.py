"""Checkpoints: ``state_dict``s, counters and the resolved config, written atomically.

Files land in ``RUN_DIR/checkpoints/``: ``frames_000100000.pt`` for each checkpoint and ``latest.pt``, a
hard link to the newest one. Each file is written under a temporary name and renamed into place, so a kill
during a write leaves the previous checkpoint intact. ``checkpoint_keep=N`` keeps the newest ``N`` of them.

TorchRL's ``torchrl.checkpoint`` writes a directory per checkpoint and saves a replay buffer whole each time;
this module keeps one file per checkpoint beside the incremental replay journal (``replay_journal.py``), names
the file it cannot read instead of skipping it, and finds a run directory's latest checkpoint. The random
generators' state comes from TorchRL's ``GlobalRNGState`` (``run_state.py``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch


FORMAT = 2  # 1: the trainer's flat layout before the learner and the run state were split off


class CheckpointError(RuntimeError):
    """A checkpoint that does not exist or cannot be read."""


def save_checkpoint(state: dict[str, Any], directory: str | Path, frames: int) -> Path:
    """Write ``state`` as ``frames_<N>.pt`` and point ``latest.pt`` at it.

    Args:
        state: tensors, ``state_dict``s, plain Python values (loadable with ``weights_only=True``).
        directory: the checkpoint directory (created if needed).
        frames: frame counter, used in the file name.

    Returns:
        The path of the new checkpoint.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"frames_{frames:09d}.pt"
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    latest_tmp = directory / "latest.pt.tmp"
    latest_tmp.unlink(missing_ok=True)
    os.link(path, latest_tmp)
    os.replace(latest_tmp, directory / "latest.pt")
    return path


def prune_checkpoints(directory: str | Path, keep: int) -> list[Path]:
    """Delete all but the newest ``keep`` ``frames_*.pt`` files of ``directory`` (``latest.pt`` is a link to
    the newest, so it stays valid). Returns the deleted paths."""
    files = sorted(Path(directory).glob("frames_*.pt"))
    doomed = files[:-keep] if keep > 0 else []
    for path in doomed:
        path.unlink()
    return doomed


def find_checkpoint(path: str | Path) -> Path:
    """Resolve a checkpoint file, a ``checkpoints/`` directory, or a run directory to a file."""
    path = Path(path)
    for candidate in (path, path / "latest.pt", path / "checkpoints" / "latest.pt"):
        if candidate.is_file():
            return candidate
    raise CheckpointError(f"no checkpoint found at {str(path)!r}")


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint safely (``weights_only=True``).

    Args:
        path: a checkpoint file, or a run directory / ``checkpoints/`` directory holding ``latest.pt``.

    Raises:
        CheckpointError: if nothing is there, or the file is truncated, corrupt or not a ddpg_trl checkpoint.
    """
    file = find_checkpoint(path)
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise CheckpointError(f"checkpoint {str(file)!r} is corrupt or unreadable ({err.__class__.__name__})") from err
    if not isinstance(state, dict) or "config" not in state or not ({"actor", "learner"} & set(state)):
        raise CheckpointError(f"{str(file)!r} is not a ddpg_trl checkpoint")
    return upgrade(state)


def upgrade(state: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint of an older format in today's layout (a current one is returned as it is)."""
    if state.get("format", 1) >= FORMAT:
        return state
    state = dict(state)
    learner = {k: state.pop(k) for k in ("actor", "critic", "loss", "actor_optimizer", "critic_optimizer")}
    counters = state["counters"]
    learner["updates"] = counters["updates"]
    state["learner"] = learner
    state["loop"] = {**state["loop"], "frames": counters["frames"], "physics_errors": counters["physics_errors"]}
    collector = dict(state["collector"])
    collector["current_step"] = collector.pop("carrier")
    state["collector"] = collector
    rng = state["rng"]
    numpy = rng["numpy"]
    state["rng"] = {"python": _as_tuples(rng["python"]), "torch_cpu": rng["torch"],
                    "numpy": (numpy["name"], numpy["keys"], numpy["pos"], numpy["has_gauss"], numpy["cached"])}
    state["format"] = FORMAT
    return state


def _as_tuples(value):
    return tuple(_as_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value
