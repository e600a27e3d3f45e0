"""The run state: what a checkpoint holds, and how a run is restored from one.

A checkpoint gathers the ``state_dict`` of every component that has one (the learner, the exploration
module, the collector, the replay's sampler, the loop's own counters) and, through adapters, what has none: the replay buffer
(its contents go to the incremental journal under ``run_dir/replay``; the checkpoint keeps the write count
and the n-step transitions still pending), the environments' simulator states (``ddpg_trl.state``), and
the process's random generators (TorchRL's ``GlobalRNGState``: Python, NumPy, torch and, on a GPU, CUDA).

Example:
    >>> state = RunState(run_dir=..., config=..., learner=..., ...)   # doctest: +SKIP
    >>> path = state.save(frames=100_000)                             # doctest: +SKIP
    >>> notes = state.load_state_dict(load_checkpoint(path))          # doctest: +SKIP
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import torch
from torchrl.checkpoint import GlobalRNGState

from ddpg_trl.checkpoint import FORMAT, prune_checkpoints, save_checkpoint
from ddpg_trl.replay_journal import ReplayJournal, pending_state, set_pending_state
from ddpg_trl.state import env_state, set_env_state


class RunState:
    """Saves and restores everything a run needs to continue exactly where it stopped.

    Args:
        run_dir: the run directory (checkpoints in ``run_dir/checkpoints``, the replay journal in
            ``run_dir/replay``).
        config: the run's config (interpolations kept), stored in every checkpoint.
        learner: a :class:`~ddpg_trl.learner.DDPGLearner` (networks, targets, optimisers).
        exploration: the exploration module.
        loop: the training loop (its counters, with ``state_dict``/``load_state_dict``).
        buffer: the replay buffer.
        collector: any TorchRL collector (its public ``state_dict``/``load_state_dict``).
        train_env: the environment the collector steps, as the builder made it.
        eval_env: the environment of the test episodes.
        keep: how many checkpoint files to keep, newest first (0: all).
    """

    def __init__(self, *, run_dir: str | Path, config: dict[str, Any], learner, exploration, loop, buffer,
                 collector, train_env, eval_env, keep: int = 0) -> None:
        self.run_dir, self.config, self.keep = Path(run_dir), config, keep
        self.learner, self.exploration, self.loop = learner, exploration, loop
        self.buffer, self.collector = buffer, collector
        self.train_env, self.eval_env = train_env, eval_env
        self.journal = ReplayJournal(self.run_dir / "replay")

    def state_dict(self) -> dict[str, Any]:
        """The checkpoint's contents (the replay buffer's transitions excepted: those are in the journal)."""
        return {
            "format": FORMAT,
            "learner": self.learner.state_dict(),
            "exploration": self.exploration.state_dict(),
            "loop": self.loop.state_dict(),
            "counters": {"frames": self.loop.frames, "replay_written": self.buffer.write_count},
            "replay_pending": pending_state(self.buffer),  # n-step returns not yet complete
            "replay_sampler": self.buffer.sampler.state_dict(),  # prioritized replay's priorities ({} if uniform)
            "collector": self._collector_state(),
            "envs": {"train": env_state(self.train_env) if self._steps_own_env() else None,
                     "eval": env_state(self.eval_env)},
            "rng": GlobalRNGState().state_dict(),
            "config": self.config,
        }

    def _collector_state(self) -> Any:
        try:
            return self.collector.state_dict()
        except NotImplementedError:  # TorchRL's torch.distributed collectors keep none
            return None

    def load_state_dict(self, state: dict[str, Any]) -> list[str]:
        """Restore a checkpoint written by :meth:`state_dict` (and the replay journal beside it).

        Returns:
            Notes for the user about state that could not be restored exactly (empty when all was).
        """
        notes = []
        self.learner.load_state_dict(state["learner"])
        self.exploration.load_state_dict(state["exploration"])
        self.loop.load_state_dict(state["loop"])
        self.journal.restore(self.buffer, state["counters"]["replay_written"])
        set_pending_state(self.buffer, state["replay_pending"])
        if state.get("replay_sampler"):  # after the refill, which gave every restored transition a fresh priority
            self.buffer.sampler.load_state_dict(state["replay_sampler"])
        collector = state["collector"]
        if collector is not None:
            # Collectors that take options (TorchRL's single-process one) are told that the policy's weights may
            # be absent (checkpoints from before this format left them out: the learner holds them).
            params = inspect.signature(self.collector.load_state_dict).parameters.values()
            takes_strict = any(p.name == "strict" or p.kind is p.VAR_KEYWORD for p in params)
            kwargs = {"strict": False} if takes_strict and "policy_state_dict" not in collector else {}
            self.collector.load_state_dict(collector, **kwargs)
        exact = state["envs"]["train"] is not None and getattr(self.collector, "resumes_mid_episode", False)
        if exact and self._steps_own_env():
            set_env_state(self.train_env, state["envs"]["train"])
        else:
            if hasattr(self.collector, "reset"):  # not in every collector's API: Ray's workers start afresh
                self.collector.reset()
            notes.append("this collector or environment cannot be restored mid-episode: a new episode starts")
        if state["envs"]["eval"] is not None:
            set_env_state(self.eval_env, state["envs"]["eval"])
        rng = dict(state["rng"])
        if "torch_cuda" in rng and not torch.cuda.is_available():
            del rng["torch_cuda"]
            notes.append("the checkpoint holds a GPU's random state and this machine has no GPU: the run goes on "
                         "with different random numbers from here")
        GlobalRNGState().load_state_dict(rng)  # last: restoring the components above draws nothing after it
        return notes

    def save(self, frames: int) -> Path:
        """Write the new transitions to the journal and a checkpoint for ``frames``, then drop the oldest
        checkpoint files beyond ``keep``. Returns the checkpoint's path."""
        self.journal.save(self.buffer)
        path = save_checkpoint(self.state_dict(), self.run_dir / "checkpoints", frames)
        if self.keep:
            prune_checkpoints(self.run_dir / "checkpoints", self.keep)
        return path

    def _steps_own_env(self) -> bool:
        # A multi-process collector steps copies of the env in its workers: their state is out of reach.
        return getattr(self.collector, "env", None) is self.train_env and self.train_env is not None
