"""Incremental replay-buffer snapshots: each checkpoint stores only the transitions written since the last.

A replay buffer of a million transitions is too big to rewrite at every checkpoint. The journal appends one
chunk file per checkpoint, ``{first:012d}_{end:012d}.pt``, holding the transitions with write numbers
``first .. end-1``. Restoring replays the chunks into an empty buffer at their original positions, which
rebuilds the buffer exactly as it was, including after the ring has wrapped. Chunks whose transitions
have all been overwritten are deleted, so the journal never holds much more than one buffer's worth.

Example:
    >>> journal = ReplayJournal(run_dir / "replay")        # doctest: +SKIP
    >>> journal.save(buffer)                               # at each checkpoint
    >>> journal.restore(new_buffer, written=100_000)       # on resume
"""

from __future__ import annotations

import os
from itertools import pairwise
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import ReplayBuffer
from torchrl.envs import MultiStepTransform


class ReplayJournal:
    """Chunked, append-only copy of a round-robin replay buffer's contents.

    Args:
        directory: where the chunk files go (created when the first one is written).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def save(self, buffer: ReplayBuffer) -> None:
        """Write the transitions added to ``buffer`` since the last saved chunk, and prune dead chunks."""
        written, capacity = buffer.write_count, buffer.storage.max_size
        chunks = self.chunks()
        first = chunks[-1][1] if chunks else 0
        if written > first:
            if written - first > capacity:
                raise ValueError(f"{written - first} transitions since the last checkpoint exceed the buffer "
                                 f"capacity {capacity}: checkpoint at least once per buffer length")
            positions = torch.arange(first, written) % capacity
            self.directory.mkdir(parents=True, exist_ok=True)
            path = self.directory / f"{first:012d}_{written:012d}.pt"
            tmp = path.with_name(path.name + ".tmp")
            storage = buffer.storage
            # A storage with its own compact form (FrameStackStorage) saves that, not rebuilt transitions.
            chunk = storage.export_rows(positions) if hasattr(storage, "export_rows") else storage.get(positions).to_dict()
            torch.save(chunk, tmp)
            os.replace(tmp, path)  # a kill mid-write leaves only a .tmp file, which restore ignores
        for _, end, path in chunks:  # the chunk just written is never among the dead
            if end <= written - capacity:
                path.unlink()

    def restore(self, buffer: ReplayBuffer, written: int) -> None:
        """Refill the empty ``buffer`` as it was when ``written`` transitions had been added.

        Chunks beyond ``written`` (from a run killed after its last checkpoint) are deleted first.

        Raises:
            ValueError: if the chunks do not cover the transitions still in the buffer at ``written``.
        """
        capacity = buffer.storage.max_size
        chunks = []
        for start, end, path in self.chunks():
            if end > written:
                path.unlink()
            elif end > written - capacity:
                chunks.append((start, end, path))
        contiguous = all(a[1] == b[0] for a, b in pairwise(chunks))
        if written and not (chunks and chunks[0][0] <= max(0, written - capacity) and contiguous
                            and chunks[-1][1] == written):
            raise ValueError(f"the replay journal in {str(self.directory)!r} does not hold the transitions "
                             f"the buffer had after {written} writes")
        if not chunks:
            return
        buffer.writer.load_state_dict({"_cursor": chunks[0][0] % capacity, "_write_count": chunks[0][0]})
        for start, end, path in chunks:
            # On the CPU whatever device wrote it: the storage puts the rows where it keeps them.
            chunk = torch.load(path, map_location="cpu", weights_only=True)
            positions = torch.arange(start, end) % capacity
            # Straight into the storage: the rows were saved as stored, after the buffer's extend-time
            # transforms (n-step returns), which must not run on them twice.
            if hasattr(buffer.storage, "import_rows"):
                buffer.storage.import_rows(positions, chunk)
            else:
                buffer.storage.set(positions, TensorDict(chunk, batch_size=[end - start]))
            buffer.writer.load_state_dict({"_cursor": end % capacity, "_write_count": end})

    def chunks(self) -> list[tuple[int, int, Path]]:
        """The chunk files as ``(first, end, path)``, in write order: rows ``first`` to ``end - 1`` of the
        buffer's write count. Only lists them (a probe may read a run's replay this way without changing it)."""
        if not self.directory.is_dir():
            return []
        found = []
        for path in self.directory.glob("*_*.pt"):
            first, end = path.stem.split("_")
            found.append((int(first), int(end), path))
        return sorted(found)


def _multi_step(buffer: ReplayBuffer) -> MultiStepTransform | None:
    for t in buffer.transform:
        if isinstance(t, MultiStepTransform):
            return t
    return None


def pending_state(buffer: ReplayBuffer) -> dict | None:
    """The last transitions an n-step transform holds back until their returns are complete (or None).

    They belong in a checkpoint next to the journal: without them a resumed run would join the returns
    across the restart differently.
    """
    multi_step = _multi_step(buffer)
    # MultiStepTransform keeps them in a private field (TorchRL has no accessor and leaves them out of its
    # state_dict); this module and nstep.py are the only places that read it.
    held = None if multi_step is None else multi_step._buffer
    return None if held is None else {"rows": held.to_dict(), "batch_size": list(held.batch_size)}


def set_pending_state(buffer: ReplayBuffer, state: dict | None) -> None:
    """Give ``buffer``'s n-step transform back the transitions :func:`pending_state` saved."""
    multi_step = _multi_step(buffer)
    if multi_step is not None:
        multi_step._buffer = None if state is None else TensorDict(state["rows"], batch_size=state["batch_size"])
