"""A replay storage for pixel transitions that keeps every rendered frame once, as uint8.

A pixel transition holds two stacks of frames (observation and next observation, float32). Stored as they
come, that is ``2 * frame_stack`` float frames per transition; consecutive transitions share all but the
newest frames of their stacks. :class:`FrameStackStorage` stores:

- a ring of single uint8 frames (``[C, H, W]``), each written once: per transition only the frames new in
  its next observation (1 in the ``agent`` stacking mode, ``frame_stack`` in the ``paper`` mode), plus
  the first frame of each episode;
- one row per transition with everything else (action, reward, done flags, low-dimensional features)
  and two frame numbers: where its next observation's newest frame ends, and where its episode starts.

Sampling rebuilds both stacks from the ring; frames before an episode's start are replaced by its first
frame, exactly as TorchRL's ``CatFrames`` pads at reset. A transition whose frames have been overwritten
by newer ones is never sampled (:class:`FrameStackSampler`). TorchRL's own
``CatFrames.make_rb_transform_and_sampler`` stores each step's frame and next frame (twice this size) and
samples whole slices, hence this storage.

Example:
    >>> from torchrl.data import TensorDictReplayBuffer
    >>> buffer = TensorDictReplayBuffer(storage=FrameStackStorage(100_000, frame_stack=3, stack_mode="agent"),
    ...                                 sampler=FrameStackSampler(), batch_size=32)
    >>> buffer.extend(collected)                    # doctest: +SKIP
    >>> buffer.sample()["pixels"].shape             # doctest: +SKIP
    torch.Size([32, 9, 64, 64])
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, RandomSampler

FRAME_END, EPISODE_START = "_frame_end", "_episode_start"


class _FrameStack:
    """The frame ring and stack bookkeeping shared by the in-memory and memory-mapped storages."""

    # Declared for start-up checks (ddpg_trl.config): a stored row is one frame, not a whole transition, so
    # n-step returns cannot be written into it.
    stores_whole_transitions = False

    def _setup(self, frame_stack: int, stack_mode: str, pixel_key: str, frame_capacity: int,
               frame_storage) -> None:
        if stack_mode not in ("paper", "agent"):
            raise ValueError(f"stack_mode must be 'paper' or 'agent', got {stack_mode!r}")
        self.frame_stack, self.pixel_key = frame_stack, pixel_key
        # Frames new in each next observation: a whole stack in the paper's mode, one otherwise.
        self.new_frames = frame_stack if stack_mode == "paper" else 1
        self.frame_capacity = frame_capacity
        self.frames = frame_storage
        self._frames_written = 0  # frame numbers are absolute; frame n lives at n % frame_capacity
        self._episode_start: int | None = None  # first frame of the episode being written

    @staticmethod
    def default_frame_capacity(max_size: int, new_frames: int) -> int:
        """Frames for ``max_size`` transitions plus 5% for episode starts (one per episode of >= 20 steps)."""
        return max_size * new_frames + max(max_size // 20, 1)

    # -- writing ---------------------------------------------------------------------------------------
    def set(self, cursor, data: TensorDictBase, *, set_cursor: bool = True):
        if not isinstance(data, TensorDictBase) or data.ndim != 1:
            raise TypeError("FrameStackStorage stores flat batches of transitions (a 1-d TensorDict)")
        data = data.to(self.device)  # the storage's device (the host for frames), wherever the env put its tensors
        obs = _to_uint8(data.get(self.pixel_key))
        nxt = _to_uint8(data.get(("next", self.pixel_key)))
        obs, nxt = (x.unflatten(-3, (self.frame_stack, -1)) for x in (obs, nxt))  # [B, S, C, H, W]
        starts = data.get("is_init", torch.zeros(data.shape, dtype=torch.bool)).reshape(-1)
        frame_end, episode_start = torch.empty(len(data), dtype=torch.long), torch.empty(len(data), dtype=torch.long)
        for i in range(len(data)):
            if starts[i] or not self._continues(obs[i]):
                # A new sequence: its first stack repeats the episode's first frame (CatFrames' padding),
                # unless it does not (a batch that starts mid-episode), then the whole stack is written.
                padded = bool((obs[i] == obs[i, -1:]).all())
                self._episode_start = self._frames_written
                self._write_frames(obs[i, -1:] if padded else obs[i])
            self._write_frames(nxt[i, -self.new_frames:])
            frame_end[i], episode_start[i] = self._frames_written, self._episode_start
        rows = data.exclude(self.pixel_key, ("next", self.pixel_key))
        rows.set(FRAME_END, frame_end)
        rows.set(EPISODE_START, episode_start)
        return super().set(cursor, rows, set_cursor=set_cursor)

    def _write_frames(self, frames: torch.Tensor) -> None:
        positions = torch.arange(self._frames_written, self._frames_written + len(frames)) % self.frame_capacity
        self.frames.set(positions, TensorDict({"frame": frames}, batch_size=[len(frames)]))
        self._frames_written += len(frames)

    def _continues(self, stack: torch.Tensor) -> bool:
        """Whether ``stack`` is the stack that the frames written so far end with."""
        if self._episode_start is None:
            return False
        end = torch.tensor([self._frames_written])
        return torch.equal(self._gather(end, torch.tensor([self._episode_start]))[0], stack)

    # -- reading ---------------------------------------------------------------------------------------
    def _gather(self, end: torch.Tensor, start: torch.Tensor) -> torch.Tensor:
        """The uint8 stacks ``[B, S, C, H, W]`` ending before frame numbers ``end``, clamped to ``start``."""
        positions = end[:, None] + torch.arange(-self.frame_stack, 0)
        positions = torch.maximum(positions, start[:, None]) % self.frame_capacity
        return self.frames.get(positions.reshape(-1))["frame"].unflatten(0, positions.shape)

    def get(self, index):
        rows = super().get(index)
        end, start = rows.get(FRAME_END), rows.get(EPISODE_START)
        out = rows.exclude(FRAME_END, EPISODE_START)
        out.set(self.pixel_key, _to_float(self._gather(end - self.new_frames, start)))
        out.set(("next", self.pixel_key), _to_float(self._gather(end, start)))
        return out

    def _oldest_frame(self, rows: TensorDictBase) -> torch.Tensor:
        """The first frame number each row's observation stack reads."""
        return torch.maximum(rows.get(FRAME_END) - self.new_frames - self.frame_stack, rows.get(EPISODE_START))

    def valid(self, index: torch.Tensor) -> torch.Tensor:
        """Which stored transitions at ``index`` still have all their frames in the ring."""
        return self._oldest_frame(super().get(index)) >= self._frames_written - self.frame_capacity

    # -- the replay journal (ddpg_trl.replay_journal) and checkpoints ----------------------------------
    def export_rows(self, positions: torch.Tensor) -> dict:
        """The stored rows at ``positions`` and the frames they use, compactly, for the replay journal."""
        rows = super().get(positions)
        # Frames already overwritten belong to rows that are never sampled; they cannot be saved anyway.
        first = max(int(self._oldest_frame(rows).min()), self._frames_written - self.frame_capacity)
        last = int(rows.get(FRAME_END).max())
        frames = self.frames.get(torch.arange(first, last) % self.frame_capacity)["frame"]
        return {"rows": rows.to_dict(), "frames": frames, "first_frame": first}

    def import_rows(self, positions: torch.Tensor, chunk: dict) -> None:
        """Write back what :meth:`export_rows` returned, at the same ring positions."""
        rows = TensorDict(chunk["rows"], batch_size=[len(positions)])
        first, frames = chunk["first_frame"], chunk["frames"]
        self.frames.set(torch.arange(first, first + len(frames)) % self.frame_capacity,
                        TensorDict({"frame": frames}, batch_size=[len(frames)]))
        self._frames_written = max(self._frames_written, first + len(frames))
        self._episode_start = int(rows.get(EPISODE_START)[-1])
        super().set(positions, rows)

    def bytes_allocated(self) -> int:
        """Bytes of every tensor this storage holds: rows and frames, measured from the tensors."""
        stores = [store._storage for store in (self, self.frames) if store.initialized]
        return sum(t.numel() * t.element_size() for store in stores for t in store.values(True, True))


class FrameStackStorage(_FrameStack, LazyTensorStorage):
    """Pixel transitions with each frame stored once, in memory. See the module docstring.

    Args:
        max_size: transitions kept.
        frame_stack: frames per observation (the env's ``frame_stack``).
        stack_mode: the env's ``stack_mode``: ``"paper"`` (a whole new stack per step) or ``"agent"``.
        pixel_key: the pixel entry. Default ``"pixels"``.
        frame_capacity: frames kept; default enough for ``max_size`` transitions and an episode start
            per 20 transitions.
        device: where the tensors live.

    Example:
        >>> storage = FrameStackStorage(1000, frame_stack=3, stack_mode="agent")
    """

    def __init__(self, max_size: int, *, frame_stack: int = 3, stack_mode: str = "paper",
                 pixel_key: str = "pixels", frame_capacity: int | None = None, device: str = "cpu") -> None:
        super().__init__(max_size, device=device)
        new_frames = frame_stack if stack_mode == "paper" else 1
        capacity = frame_capacity or self.default_frame_capacity(max_size, new_frames)
        self._setup(frame_stack, stack_mode, pixel_key, capacity, LazyTensorStorage(capacity, device=device))


class FrameStackMemmapStorage(_FrameStack, LazyMemmapStorage):
    """:class:`FrameStackStorage` on memory-mapped files, for buffers larger than RAM.

    Args:
        max_size: transitions kept.
        scratch_dir: directory of the files (``rows/`` and ``frames/`` inside).
        frame_stack: frames per observation.
        stack_mode: ``"paper"`` or ``"agent"``.
        pixel_key: the pixel entry.
        frame_capacity: frames kept (see :class:`FrameStackStorage`).
        existsok: reuse files left in ``scratch_dir`` (a resumed run refills them).
    """

    def __init__(self, max_size: int, *, scratch_dir: str, frame_stack: int = 3, stack_mode: str = "paper",
                 pixel_key: str = "pixels", frame_capacity: int | None = None, existsok: bool = True) -> None:
        super().__init__(max_size, scratch_dir=str(Path(scratch_dir) / "rows"), existsok=existsok)
        new_frames = frame_stack if stack_mode == "paper" else 1
        capacity = frame_capacity or self.default_frame_capacity(max_size, new_frames)
        frames = LazyMemmapStorage(capacity, scratch_dir=str(Path(scratch_dir) / "frames"), existsok=existsok)
        self._setup(frame_stack, stack_mode, pixel_key, capacity, frames)


class FrameStackSampler(RandomSampler):
    """Uniform sampling over the transitions of a frame-stack storage whose frames are all still stored.

    Example:
        >>> sampler = FrameStackSampler()
    """

    def sample(self, storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        index, info = super().sample(storage, batch_size)
        invalid = ~storage.valid(index)
        while invalid.any():  # only after the frame ring wrapped inside very short episodes
            index[invalid] = super().sample(storage, int(invalid.sum()))[0]
            invalid = ~storage.valid(index)
        return index, info


def _to_uint8(pixels: torch.Tensor) -> torch.Tensor:
    # ToTensorImage divides uint8 frames by 255; multiplying back and rounding recovers them exactly.
    return pixels if pixels.dtype == torch.uint8 else (pixels * 255).round_().to(torch.uint8)


def _to_float(frames: torch.Tensor) -> torch.Tensor:
    """``[B, S, C, H, W]`` uint8 to ``[B, S * C, H, W]`` float in [0, 1], as the env produced them."""
    return frames.flatten(-4, -3).float().div_(255)
