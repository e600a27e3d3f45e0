"""Bytes per stored pixel transition: the frame-once storage against storing transitions as they come.

Fills replay buffers with the same real cartpole_swingup pixel transitions (64x64 RGB, 3-frame stacks,
random actions, 100-step episodes) and measures the bytes of what each storage actually holds: its
tensors for in-memory storages, the blocks its files occupy on disk for memory-mapped ones.

- ``compact``: ``FrameStackStorage`` (ddpg_trl/frame_storage.py), agent stacking mode (one new frame per
  transition) and paper mode (three new frames per transition: the renderings inside one action);
- ``naive``: TorchRL's ``LazyTensorStorage`` of the transitions as the env produces them (float32
  observation and next-observation stacks);
- ``naive_uint8``: the same, with the stacks cast to uint8.

    python benchmarks/replay_memory.py [--transitions 3000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result

import ddpg_trl  # noqa: F401  (chooses MUJOCO_GL before dm_control imports)

FRAME_BYTES = 64 * 64 * 3


def rollout(mode: str, transitions: int):
    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env

    env = make_dmcontrol_pixel_env("cartpole", "swingup", stack_mode=mode, action_repeat=3 if mode == "paper" else 2,
                                   seed=0, max_episode_steps=100)
    return env.rollout(transitions, break_when_any_done=False)


def tensor_bytes(storage) -> int:
    return sum(t.numel() * t.element_size() for t in storage._storage.values(True, True))


def disk_bytes(directory: Path) -> int:
    return sum(p.stat().st_blocks * 512 for p in directory.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=3000)
    args = parser.parse_args()
    import torch
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from ddpg_trl.frame_storage import (
        FrameStackMemmapStorage,
        FrameStackSampler,
        FrameStackStorage,
    )

    torch.set_num_threads(1)
    n = args.transitions
    figures = {}
    for mode in ("agent", "paper"):
        data = rollout(mode, n)
        compact = TensorDictReplayBuffer(storage=FrameStackStorage(n, frame_stack=3, stack_mode=mode),
                                         sampler=FrameStackSampler(), batch_size=16)
        compact.extend(data)
        exact = torch.equal(compact.storage.get(torch.arange(n))["next", "pixels"], data["next", "pixels"])
        with tempfile.TemporaryDirectory() as tmp:
            memmap = TensorDictReplayBuffer(storage=FrameStackMemmapStorage(n, scratch_dir=tmp, frame_stack=3,
                                                                            stack_mode=mode),
                                            sampler=FrameStackSampler(), batch_size=16)
            memmap.extend(data)
            on_disk = disk_bytes(Path(tmp))
        naive = LazyTensorStorage(n)
        naive.set(torch.arange(n), data)
        uint8 = LazyTensorStorage(n)
        cast = data.clone()
        for key in ("pixels", ("next", "pixels")):
            cast[key] = (cast[key] * 255).round().to(torch.uint8)
        uint8.set(torch.arange(n), cast)
        figures[mode] = {
            "bytes_per_transition": round(compact.storage.bytes_allocated() / n, 1),
            "bytes_per_transition_memmap_on_disk": round(on_disk / n, 1),
            "bytes_per_transition_naive": round(tensor_bytes(naive) / n, 1),
            "bytes_per_transition_naive_uint8": round(tensor_bytes(uint8) / n, 1),
            "new_frames_per_transition": compact.storage.new_frames,
            "frames_stored": compact.storage._frames_written, "episodes": int(data["is_init"].sum()),
            "rebuilt_stacks_equal_env_stacks": exact,
        }
        figures[mode]["compact_over_frame"] = round(figures[mode]["bytes_per_transition"] / FRAME_BYTES, 3)
        figures[mode]["naive_over_compact"] = round(figures[mode]["bytes_per_transition_naive"]
                                                    / figures[mode]["bytes_per_transition"], 1)
    agent = figures["agent"]
    write_result("replay_memory", {
        "frame_bytes": FRAME_BYTES,
        "bytes_per_transition": agent["bytes_per_transition"],
        "bytes_per_transition_naive": agent["bytes_per_transition_naive"],
        "goal_bytes_per_transition": round(1.1 * FRAME_BYTES, 1),
        "transitions": n, "task": "cartpole_swingup", "observation": "64x64 RGB, 3-frame stacks",
        "modes": figures,
        "note": ("headline fields: agent stacking mode. Capacity equals the transitions written, so the "
                 "frame ring's 5% margin for episode starts is counted. Paper mode renders three new frames "
                 "per transition (the renderings inside one repeated action), so it cannot go below three "
                 "frames per transition."),
    })


if __name__ == "__main__":
    main()
