"""The DDPG training loop: collect, store, sample, update, evaluate, log, checkpoint.

The update itself is the learner's (``learner.py``), the test episodes the evaluator's (``evaluation.py``), and
what a checkpoint holds the run state's (``run_state.py``); this module strings them together.
"""

from __future__ import annotations

import logging
import signal
import time
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from tensordict import TensorDictBase
from torchrl.data import PrioritizedSampler
from tqdm import tqdm

from ddpg_trl.divergence import QRangeGuard
from ddpg_trl.learner import NonFiniteError
from ddpg_trl.metrics import MetricsWriter

__all__ = ["DDPGTrainer", "NonFiniteError", "TrainingInterrupted"]

log = logging.getLogger(__name__)

# The signal a job system sends before preempting a job (submitit's default; SLURM's --signal=USR2@90).
PREEMPT_SIGNAL = signal.SIGUSR2


class TrainingInterrupted(RuntimeError):
    """SIGINT or SIGTERM arrived; the trainer finished its step and wrote a checkpoint."""

    def __init__(self, signum: int, frames: int, checkpoint: Path) -> None:
        self.signum, self.frames, self.checkpoint = signum, frames, checkpoint
        super().__init__(f"{signal.Signals(signum).name} received: stopped at frame {frames} and saved "
                         f"{checkpoint}")


class DDPGTrainer:
    """The loop of a run: it collects with any TorchRL collector, stores in the replay buffer, has the learner
    update, evaluates, logs and checkpoints, each on its own schedule of collected frames.

    Args:
        collector: a TorchRL collector whose policy is the actor followed by ``exploration``; used through its
            public API only (iteration, ``shutdown``, ``state_dict``, ``load_state_dict``, ``reset``).
        buffer: replay buffer with its ``batch_size`` set.
        learner: the update (:class:`~ddpg_trl.learner.DDPGLearner`).
        exploration: the noise module after the actor (must have ``step(frames)``).
        evaluator: the test episodes (:class:`~ddpg_trl.evaluation.Evaluator`).
        run_state: what checkpoints hold (:class:`~ddpg_trl.run_state.RunState`); the trainer registers
            itself as its loop.
        metrics: where metrics go.
        total_frames: frames to collect in total.
        init_random_frames: frames of uniform random actions before learning starts.
        eval_every: frames between evaluations.
        checkpoint_every: frames between checkpoints.
        utd_ratio: gradient updates per collected frame (1.0: one update per environment step, paper).
        log_every: frames between logged loss averages.
        policy_sync_every: updates between sending the policy's weights to the collector
            (``collector.update_policy_weights_()``): a collector in another process acts with a copy of the
            policy, which learns nothing until it is sent; an in-process collector acts with the trainer's own
            (0: never sent).
        sample_ahead: at most this many of a batch's minibatches are drawn from the replay in one call. A
            uniform sampler then makes the same draws as one call per update, for a fraction of the cost
            (0.3 ms of a paper-preset update on a CPU); a random augmentation of the batch then draws its
            shifts in another order. 1 draws one per update. With a ``PrioritizedSampler`` every minibatch is
            drawn on its own, after the previous update's priorities are written back
            (``buffer.update_tensordict_priority``), whatever this says.
        progress: show a tqdm progress bar.
        device: where sampled batches are moved to (the learner's networks live there).
        reward_range: ``[low, high]`` of the task's every reward (``None``: unbounded). When the critic's mean
            estimate (``train/q_mean`` or ``eval/q_mean``) leaves the discounted returns such rewards allow, a
            warning goes to the log and the progress bar, once (see :class:`~ddpg_trl.divergence.QRangeGuard`).
        q_range_tolerance: slack of that check, as a fraction of the range's width.
        gamma: the discount of that range.

    Example:
        >>> trainer = build_trainer(cfg)  # see ddpg_trl.builder   # doctest: +SKIP
        >>> trainer.train()                                         # doctest: +SKIP
    """

    def __init__(self, *, collector, buffer, learner, exploration, evaluator, run_state, metrics: MetricsWriter,
                 total_frames: int, init_random_frames: int, eval_every: int, checkpoint_every: int,
                 utd_ratio: float = 1.0, log_every: int = 1000, policy_sync_every: int = 0,
                 sample_ahead: int = 16, progress: bool = True, device: str = "cpu",
                 reward_range: list[float] | None = None, q_range_tolerance: float = 0.05,
                 gamma: float = 0.99) -> None:
        self.collector, self.buffer, self.learner = collector, buffer, learner
        self.exploration, self.evaluator, self.metrics = exploration, evaluator, metrics
        self.run_state = run_state
        run_state.loop = self
        self.total_frames, self.init_random_frames = total_frames, init_random_frames
        self.eval_every, self.checkpoint_every = eval_every, checkpoint_every
        self.utd_ratio, self.log_every, self.progress, self.device = utd_ratio, log_every, progress, device
        self.policy_sync_every, self._synced_at = policy_sync_every, 0  # the learner's update count then
        self.sample_ahead = sample_ahead
        self._prioritized = isinstance(getattr(buffer, "sampler", None), PrioritizedSampler)
        self.q_guard = QRangeGuard(reward_range, gamma, q_range_tolerance)
        self.frames = self.physics_errors = 0
        self.last_eval_return, self._last_eval_frames, self._fps = float("nan"), None, float("nan")
        self._owed_updates = 0.0  # fractional updates carried between batches (utd_ratio not an integer)
        self._losses: dict[str, list[float]] = defaultdict(list)  # since the last log event
        self._stop_signal: int | None = None
        self._saved: tuple[int, Path] | None = None  # (frames, path) of the checkpoint written last

    @property
    def run_dir(self) -> Path:
        return self.run_state.run_dir

    def train(self) -> dict[str, float]:
        """Run to ``total_frames`` (continuing from ``frames`` after a resume); return the last evaluation.

        Raises:
            TrainingInterrupted: on SIGINT/SIGTERM, after writing a checkpoint.
            NonFiniteError: when a loss or parameter stops being finite.
        """
        bar = tqdm(total=self.total_frames, initial=self.frames, disable=not self.progress, unit="frame",
                   dynamic_ncols=True)
        next_eval, next_ckpt, next_log = (self._after(n) for n in
                                          (self.eval_every, self.checkpoint_every, self.log_every))
        self._clock = (time.perf_counter(), self.frames)
        result = self.evaluate() if self.frames == 0 else {}  # frame 0 of every learning curve
        previous_handlers = self._catch_signals()
        if self.policy_sync_every:  # a worker's copy of the policy holds the weights it was built with
            self.collector.update_policy_weights_()
            self._synced_at = self.learner.updates
        try:
            for batch in self.collector:
                frames = self._store(batch)
                self._learn(frames)
                if self.frames >= next_log:
                    self._log(bar)
                    next_log = self._after(self.log_every)
                if self.frames >= next_eval:
                    result = self.evaluate()
                    self._show(bar)
                    next_eval = self._after(self.eval_every)
                if self.frames >= next_ckpt:
                    self.save()
                    next_ckpt = self._after(self.checkpoint_every)
                bar.update(frames)
                if self._stop_signal is not None:
                    self._stop(previous_handlers)
                if self.frames >= self.total_frames:
                    break  # not asking for one more batch: a finished Ray collector shuts its workers down,
                           # and the final checkpoint still reads their state
            if self.frames != self._last_eval_frames:
                result = self.evaluate()
                self._show(bar)
            self.save()  # a no-op when the last batch ended on a checkpoint boundary
        finally:
            bar.close()
            self.collector.shutdown()
            for signum, handler in previous_handlers.items():
                signal.signal(signum, handler)
        return result

    def _store(self, batch: TensorDictBase) -> int:
        """Add a collected batch to the replay buffer; the noise anneals by the frames actually collected."""
        frames = batch.numel()
        self.frames += frames
        self.buffer.extend(batch.reshape(-1))
        self.exploration.step(frames)
        self._log_finished_episodes(batch)
        return frames

    def _learn(self, frames: int) -> None:
        """``utd_ratio`` gradient steps per collected frame, once the random warm-up is over."""
        if self.frames < self.init_random_frames or len(self.buffer) < self.buffer.batch_size:
            return
        self._owed_updates += frames * self.utd_ratio
        self.learner.set_frames(self.frames)
        if hasattr(self.buffer.sampler, "set_frames"):  # a schedule of the sampler's own (prioritized replay's beta)
            self.buffer.sampler.set_frames(self.frames)
        stats = []
        while self._owed_updates >= 1:
            # Priorities change with every update: then each minibatch is drawn after the last one's are written.
            n = 1 if self._prioritized else min(int(self._owed_updates), self.sample_ahead)
            for batch in self.sample_minibatches(n):
                stats.append(self.learner.update(batch))
                if self._prioritized:  # the update wrote each transition's |TD error| into the batch
                    self.buffer.update_tensordict_priority(batch)
            self._owed_updates -= n
        # One transfer from the device for the batch's updates, not three per update.
        for name, values in self.learner.read(stats).items():
            self._losses[name] += values
        if self.policy_sync_every and self.learner.updates - self._synced_at >= self.policy_sync_every:
            self.collector.update_policy_weights_()
            self._synced_at = self.learner.updates

    def sample_minibatches(self, n: int) -> tuple[TensorDictBase, ...]:
        """``n`` minibatches of ``buffer.batch_size`` from one draw of ``n`` times that size."""
        size = self.buffer.batch_size
        with warnings.catch_warnings():  # the buffer warns that the size differs from its batch_size
            warnings.filterwarnings("ignore", message="Got conflicting batch_sizes", category=UserWarning)
            batch = self.buffer.sample(n * size) if n > 1 else self.buffer.sample()
        # Replay lives on the host (pixel frames would not fit a GPU); batches go to the device.
        return batch.to(self.device, non_blocking=True).split(size)

    def _log(self, bar) -> None:
        """Log the losses' means since the last log, frames/s and counters; check the critic's range."""
        now, (then, frames_then) = time.perf_counter(), self._clock
        fps = (self.frames - frames_then) / (now - then)
        self._clock = (now, self.frames)
        means = {k: np.mean(v) for k, v in self._losses.items()}
        self.metrics.log({**means, "time/fps": fps, "train/updates": self.learner.updates,
                          "train/physics_errors": self.physics_errors}, self.frames)
        self._losses.clear()
        if "train/q_mean" in means:
            self._check_q_range({"train/q_mean": float(means["train/q_mean"])})
        self._fps = fps
        self._show(bar)

    def _show(self, bar) -> None:
        """The progress bar's figures: the latest frames/s and evaluation, and the critic's warning."""
        flag = {"critic": "DIVERGING"} if self.q_guard.warning else {}
        bar.set_postfix(fps=f"{self._fps:.0f}", eval_return=f"{self.last_eval_return:.1f}", **flag)

    def _stop(self, previous_handlers: dict) -> None:
        """Checkpoint and stop after a signal (handing a preemption over to the job system)."""
        checkpoint = self.save()
        if self._stop_signal == PREEMPT_SIGNAL:  # the job system requeues
            print(f"preempted at frame {self.frames}; saved {checkpoint}", flush=True)
            previous_handlers[PREEMPT_SIGNAL](self._stop_signal, None)
        raise TrainingInterrupted(self._stop_signal, self.frames, checkpoint)

    def evaluate(self) -> dict[str, float]:
        """Run the test episodes now (see :class:`~ddpg_trl.evaluation.Evaluator`) and check the critic's
        estimates on them against the task's range."""
        result = self.evaluator(self.frames)
        self._check_q_range({"eval/q_mean": result["eval/q_mean"]})
        self.last_eval_return = result["eval/return_mean"]
        self._last_eval_frames = self.frames
        return result

    def _check_q_range(self, estimates: dict[str, float]) -> None:
        message = self.q_guard.check(estimates, self.frames)
        if message is not None:
            log.warning(message)
            self.metrics.log({"warning/q_out_of_range": next(iter(estimates.values()))}, self.frames)

    def state_dict(self) -> dict[str, Any]:
        """The loop's own counters (the rest of a checkpoint is the run state's)."""
        return {"frames": self.frames, "physics_errors": self.physics_errors, "owed_updates": self._owed_updates,
                "losses": dict(self._losses), "last_eval_frames": self._last_eval_frames,
                "last_eval_return": self.last_eval_return, "evaluations": self.evaluator.evaluations,
                "q_warning": self.q_guard.warning}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.frames, self.physics_errors = state["frames"], state["physics_errors"]
        self._owed_updates, self._last_eval_frames = state["owed_updates"], state["last_eval_frames"]
        self.last_eval_return = state["last_eval_return"]
        self.evaluator.load_state_dict({"evaluations": state["evaluations"]})
        self.q_guard.warning = state.get("q_warning")  # a resumed run does not warn twice
        self._losses = defaultdict(list, state["losses"])

    def save(self) -> Path:
        """Write a checkpoint (see :class:`~ddpg_trl.run_state.RunState`) and return its path; nothing is
        written when the checkpoint of this frame count exists.

        Raises:
            NonFiniteError: if a parameter is NaN or infinite; the last good checkpoint stays the latest.
        """
        if self._saved is not None and self._saved[0] == self.frames:
            return self._saved[1]
        self.learner.check_parameters(self.frames)
        path = self.run_state.save(self.frames)
        self._saved = (self.frames, path)
        return path

    def _after(self, every: int) -> int:
        """The first multiple of ``every`` past the current frame count."""
        return (self.frames // every + 1) * every

    def _catch_signals(self) -> dict:
        """Turn SIGINT/SIGTERM, and the preemption signal when a job system handles it, into a clean stop
        at the end of the current step (main thread only)."""
        def stop(signum, frame):
            self._stop_signal = signum

        signums = [signal.SIGINT, signal.SIGTERM]
        if callable(signal.getsignal(PREEMPT_SIGNAL)):  # e.g. submitit's checkpoint-and-requeue handler
            signums.append(PREEMPT_SIGNAL)
        previous = {}
        for signum in signums:
            try:
                previous[signum] = signal.signal(signum, stop)
            except ValueError:  # not the main thread: leave signals to whoever owns it
                pass
        return previous

    def _log_finished_episodes(self, batch: TensorDictBase) -> None:
        if ("next", "physics_error") in batch.keys(True):
            self.physics_errors += int(batch["next", "physics_error"].sum())
        done = batch["next", "done"].squeeze(-1)
        if done.any():
            for value in batch["next", "episode_reward"][done].flatten().tolist():
                self.metrics.log({"train/episode_return": value}, self.frames)
