"""The DDPG training loop: collect, store, sample, update, soft-update, anneal, evaluate, log, checkpoint."""

from __future__ import annotations

import logging
import math
import signal
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from tqdm import tqdm

from ddpg_trl.checkpoint import save_checkpoint
from ddpg_trl.divergence import QRangeGuard
from ddpg_trl.evaluation import q_calibration, run_test_episodes
from ddpg_trl.loss import module_mode
from ddpg_trl.metrics import MetricsWriter
from ddpg_trl.replay_journal import ReplayJournal, pending_state, set_pending_state
from ddpg_trl.state import env_state, rng_state, set_env_state, set_rng_state
from ddpg_trl.video import frame_recorder, write_mp4

log = logging.getLogger(__name__)

# The signal a job system sends before preempting a job (submitit's default; SLURM's --signal=USR2@90).
PREEMPT_SIGNAL = signal.SIGUSR2

UPDATE_ORDERS = ("sequential", "joint")


class TrainingInterrupted(RuntimeError):
    """SIGINT or SIGTERM arrived; the trainer finished its step and wrote a checkpoint."""

    def __init__(self, signum: int, frames: int, checkpoint: Path) -> None:
        self.signum, self.frames, self.checkpoint = signum, frames, checkpoint
        super().__init__(f"{signal.Signals(signum).name} received: stopped at frame {frames} and saved "
                         f"{checkpoint}")


class NonFiniteError(RuntimeError):
    """A loss or parameter became NaN or infinite; no checkpoint was written from that state."""


class DDPGTrainer:
    """Owns the components of a run and its loop.

    Networks stay in eval mode (running batch-norm statistics) while acting; they switch to train mode
    (batch statistics) only inside :meth:`update`.

    Args:
        collector: a TorchRL collector whose policy is ``exploration_policy``.
        buffer: replay buffer with its ``batch_size`` set.
        actor: the deterministic policy mu(s).
        critic: the action-value network Q(s, a).
        exploration: the noise module after the actor (must have ``step(frames)``).
        loss: a ``DDPGLoss`` over ``actor`` and ``critic``.
        target_update: a TorchRL target updater (``SoftUpdate``) over ``loss``, or ``None`` when the loss
            has no target networks.
        actor_optimizer: optimiser of the actor's parameters.
        critic_optimizer: optimiser of the critic's parameters.
        eval_env: environment for test episodes.
        metrics: where metrics go.
        run_dir: the run directory (checkpoints go to ``run_dir/checkpoints``).
        config: the run's config (interpolations kept), stored in checkpoints.
        total_frames: frames to collect in total.
        init_random_frames: frames of uniform random actions before learning starts.
        eval_every: frames between evaluations.
        eval_episodes: episodes per evaluation.
        checkpoint_every: frames between checkpoints.
        utd_ratio: gradient updates per collected frame (1.0: one update per environment step, paper).
        final_lr_scale: both learning rates fall linearly, from their configured values at the first
            update to this fraction of them at ``total_frames`` (1.0: constant, paper).
        log_every: frames between logged loss averages.
        progress: show a tqdm progress bar.
        gamma: discount of the observed returns that the critic's estimates are compared with.
        video_every: record the first test episode of every ``video_every``-th evaluation (the first one
            included) to ``run_dir/videos/eval_<frames>.mp4`` and the logger; ``0`` records none.
        video_size: height and width of dm_control video frames.
        device: where the networks live and sampled batches are moved to.
        reward_range: ``[low, high]`` of the task's every reward (``None``: unbounded). When the critic's mean
            estimate (``train/q_mean`` or ``eval/q_mean``) leaves the discounted returns such rewards allow, a
            warning goes to the log and the progress bar, once (see :class:`~ddpg_trl.divergence.QRangeGuard`).
        q_range_tolerance: slack of that check, as a fraction of the range's width.
        update_order: ``"sequential"``: the critic steps, then the actor's loss goes through the updated critic
            (the paper's Algorithm 1, and Stable-Baselines3's order); ``"joint"``: both losses from one pass of
            ``loss`` through the critic as it was before the update (TorchRL's DDPG example).

    Example:
        >>> trainer = build_trainer(cfg)  # see ddpg_trl.builder   # doctest: +SKIP
        >>> trainer.train()                                         # doctest: +SKIP
    """

    def __init__(self, *, collector, buffer, actor: nn.Module, critic: nn.Module, exploration: nn.Module,
                 loss, target_update, actor_optimizer, critic_optimizer, eval_env, metrics: MetricsWriter,
                 run_dir: str | Path, config: dict[str, Any], total_frames: int, init_random_frames: int,
                 eval_every: int, eval_episodes: int, checkpoint_every: int, utd_ratio: float = 1.0,
                 final_lr_scale: float = 1.0, log_every: int = 1000, progress: bool = True, gamma: float = 0.99,
                 video_every: int = 0, video_size: int = 128, device: str = "cpu",
                 reward_range: list[float] | None = None, q_range_tolerance: float = 0.05,
                 update_order: str = "sequential") -> None:
        if update_order not in UPDATE_ORDERS:
            raise ValueError(f"trainer.update_order must be one of {', '.join(UPDATE_ORDERS)}, got {update_order!r}")
        self.collector, self.buffer = collector, buffer
        self.actor, self.critic, self.exploration = actor, critic, exploration
        self.loss, self.target_update = loss, target_update
        self.actor_optimizer, self.critic_optimizer = actor_optimizer, critic_optimizer
        self.eval_env, self.metrics = eval_env, metrics
        self.run_dir, self.config = Path(run_dir), config
        self.total_frames, self.init_random_frames = total_frames, init_random_frames
        self.eval_every, self.eval_episodes = eval_every, eval_episodes
        self.checkpoint_every, self.utd_ratio, self.log_every = checkpoint_every, utd_ratio, log_every
        self.final_lr_scale, self.update_order = final_lr_scale, update_order
        self.progress, self.gamma = progress, gamma
        self.video_every, self.video_size = video_every, video_size
        self.device = torch.device(device)
        self.evaluations = 0
        self.q_guard = QRangeGuard(reward_range, gamma, q_range_tolerance)
        self.journal = ReplayJournal(self.run_dir / "replay")
        self.frames = self.updates = self.physics_errors = 0
        self.last_eval_return, self._last_eval_frames = float("nan"), None
        self._owed_updates = 0.0  # fractional updates carried between batches (utd_ratio not an integer)
        self._losses: dict[str, list[float]] = defaultdict(list)  # since the last log event
        self._stop_signal: int | None = None
        self._saved: tuple[int, Path] | None = None  # (frames, path) of the checkpoint written last
        self.actor.eval()
        self.critic.eval()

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
        last_time, last_frames = time.perf_counter(), self.frames
        result = self.evaluate() if self.frames == 0 else {}  # frame 0 of every learning curve
        previous_handlers = self._catch_signals()
        try:
            for batch in self.collector:
                # Store what was collected; the noise anneals by the frames actually collected.
                frames = batch.numel()
                self.frames += frames
                self.buffer.extend(batch.reshape(-1))
                self.exploration.step(frames)
                self._log_finished_episodes(batch)

                # Learn: utd_ratio gradient steps per collected frame, once the random warm-up is over.
                if self.frames >= self.init_random_frames and len(self.buffer) >= self.buffer.batch_size:
                    self._owed_updates += frames * self.utd_ratio
                    while self._owed_updates >= 1:
                        # Replay lives on the host (pixel frames would not fit a GPU); batches go to the device.
                        batch = self.buffer.sample().to(self.device, non_blocking=True)
                        for name, value in self.update(batch).items():
                            self._losses[name].append(value)
                        self._owed_updates -= 1

                if self.frames >= next_log:
                    now = time.perf_counter()
                    fps = (self.frames - last_frames) / (now - last_time)
                    last_time, last_frames = now, self.frames
                    means = {k: np.mean(v) for k, v in self._losses.items()}
                    self.metrics.log({**means, "time/fps": fps, "train/updates": self.updates,
                                      "train/physics_errors": self.physics_errors}, self.frames)
                    self._losses.clear()
                    next_log = self._after(self.log_every)
                    if "train/q_mean" in means:
                        self._check_q_range({"train/q_mean": float(means["train/q_mean"])})
                    flag = {"critic": "DIVERGING"} if self.q_guard.warning else {}
                    bar.set_postfix(fps=f"{fps:.0f}", eval_return=f"{self.last_eval_return:.1f}", **flag)
                if self.frames >= next_eval:
                    result = self.evaluate()
                    next_eval = self._after(self.eval_every)
                if self.frames >= next_ckpt:
                    self.save()
                    next_ckpt = self._after(self.checkpoint_every)
                bar.update(frames)
                if self._stop_signal is not None:
                    checkpoint = self.save()
                    if self._stop_signal == PREEMPT_SIGNAL:  # hand over to the job system, which requeues
                        print(f"preempted at frame {self.frames}; saved {checkpoint}", flush=True)
                        previous_handlers[PREEMPT_SIGNAL](self._stop_signal, None)
                    raise TrainingInterrupted(self._stop_signal, self.frames, checkpoint)
            if self.frames != self._last_eval_frames:
                result = self.evaluate()
            self.save()  # a no-op when the last batch ended on a checkpoint boundary
        finally:
            bar.close()
            self.collector.shutdown()
            for signum, handler in previous_handlers.items():
                signal.signal(signum, handler)
        return result

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step of critic and actor on ``batch``, then a soft target update.

        With ``update_order="sequential"`` the critic steps first and the actor's loss is then taken through
        the critic just updated (the paper's Algorithm 1); with ``"joint"`` both losses come from one pass of
        the loss module, the actor's through the critic as it was before this update.

        Raises:
            NonFiniteError: if a loss is NaN or infinite (the network it belongs to is not updated).
        """
        with module_mode(True, self.actor, self.critic):
            if self.update_order == "joint":
                out = self.loss(batch)
                values = {"loss/critic": self._finite("loss/critic", out["loss_value"]),
                          "loss/actor": self._finite("loss/actor", out["loss_actor"])}
                # The actor loss sees the critic through detached parameters, so one backward pass gives
                # each network only its own loss's gradient.
                self._step(out["loss_value"] + out["loss_actor"], self.critic_optimizer, self.actor_optimizer)
                pred_value = out["pred_value"]
            else:
                loss_value, metadata = self.loss.loss_value(batch)
                values = {"loss/critic": self._finite("loss/critic", loss_value)}
                self._step(loss_value, self.critic_optimizer)
                # The loss reads the critic through a detached view of its parameters: it sees the new ones.
                loss_actor, _ = self.loss.loss_actor(batch)
                values["loss/actor"] = self._finite("loss/actor", loss_actor)
                self._step(loss_actor, self.actor_optimizer)
                pred_value = metadata["pred_value"]
        if self.target_update is not None:  # None: no target networks (an ablation)
            self.target_update.step()
        self.updates += 1
        return {**values, "train/q_mean": pred_value.mean().item()}

    def _finite(self, name: str, loss: torch.Tensor) -> float:
        value = loss.item()
        if not math.isfinite(value):
            raise NonFiniteError(f"{name} is {value} at update {self.updates + 1} (frame {self.frames})")
        return value

    def _step(self, loss: torch.Tensor, *optimizers) -> None:
        for optimizer in optimizers:
            optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.final_lr_scale != 1.0:
            self._anneal_learning_rates(optimizers)
        for optimizer in optimizers:
            optimizer.step()

    def _anneal_learning_rates(self, optimizers) -> None:
        # A function of the frame count alone, so a resumed run continues the same schedule. The configured
        # rate is kept in each group's "initial_lr" (torch's own schedulers use that key too).
        span = max(self.total_frames - self.init_random_frames, 1)
        progress = min(max(self.frames - self.init_random_frames, 0) / span, 1.0)
        scale = 1.0 - (1.0 - self.final_lr_scale) * progress
        for optimizer in optimizers:
            for group in optimizer.param_groups:
                group["lr"] = group.setdefault("initial_lr", group["lr"]) * scale

    def evaluate(self) -> dict[str, float]:
        """Run the test episodes now; log ``eval/return_mean``, ``eval/return_std`` and the critic's
        calibration (``eval/q_mean`` beside ``eval/observed_return_mean``, and the per-step pairs in
        ``q_calibration.jsonl``)."""
        frames: list = []  # the first episode's pictures, on evaluations that record a video
        video = self.video_every > 0 and self.evaluations % self.video_every == 0
        on_step = frame_recorder(self.eval_env, frames, self.video_size) if video else None
        rollouts = run_test_episodes(self.eval_env, self.actor, self.eval_episodes, on_step=on_step)
        self.evaluations += 1
        if frames:
            self.metrics.log_video(write_mp4(self.run_dir / "videos" / f"eval_{self.frames:09d}.mp4", frames),
                                   self.frames)
        returns = [r["next", "reward"].sum().item() for r in rollouts]
        q, observed = q_calibration(rollouts, self.critic, self.gamma)
        result = {"eval/return_mean": float(np.mean(returns)), "eval/return_std": float(np.std(returns)),
                  "eval/q_mean": q.mean().item(), "eval/observed_return_mean": observed.mean().item()}
        self.metrics.log(result, self.frames)
        self.metrics.log_calibration(q, observed, self.frames)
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
        """Everything a checkpoint holds: networks (``loss`` carries the targets), optimisers, noise,
        counters, the collector's position, the environments' simulator states and every RNG.

        The replay buffer's contents go to the journal under ``run_dir/replay``, not in here.
        """
        collector = dict(self.collector.state_dict())
        collector.pop("policy_state_dict", None)  # the same weights as "actor" and "exploration"
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "loss": self.loss.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "counters": {"frames": self.frames, "updates": self.updates, "physics_errors": self.physics_errors,
                         "replay_written": self.buffer.write_count},
            "replay_pending": pending_state(self.buffer),  # n-step returns not yet complete
            "loop": {"owed_updates": self._owed_updates, "losses": dict(self._losses),
                     "last_eval_frames": self._last_eval_frames, "last_eval_return": self.last_eval_return,
                     "evaluations": self.evaluations, "q_warning": self.q_guard.warning},
            # The collector's current step (observation, noise state) lives in its carrier tensordict.
            "collector": {**collector, "carrier": self.collector._carrier.to_dict()},
            "envs": {"train": env_state(self.collector.env), "eval": env_state(self.eval_env)},
            "rng": rng_state(),
            "config": self.config,
        }

    def load_state_dict(self, state: dict[str, Any]) -> list[str]:
        """Continue from a checkpoint written by :meth:`state_dict` (and the replay journal beside it).

        Returns:
            Notes for the user about state that could not be restored exactly (empty when all was).
        """
        notes = []
        for name in ("actor", "critic", "loss", "actor_optimizer", "critic_optimizer", "exploration"):
            getattr(self, name).load_state_dict(state[name])
        counters, loop = state["counters"], state["loop"]
        self.frames, self.updates, self.physics_errors = (counters[k] for k in ("frames", "updates",
                                                                                "physics_errors"))
        self.journal.restore(self.buffer, counters["replay_written"])
        set_pending_state(self.buffer, state.get("replay_pending"))
        self._owed_updates, self._last_eval_frames = loop["owed_updates"], loop["last_eval_frames"]
        self.last_eval_return, self.evaluations = loop["last_eval_return"], loop["evaluations"]
        self.q_guard.warning = loop.get("q_warning")  # a resumed run does not warn twice
        self._losses = defaultdict(list, loop["losses"])
        collector = dict(state["collector"])
        carrier = collector.pop("carrier")
        self.collector.load_state_dict(collector, strict=False)
        if state["envs"]["train"] is not None:
            set_env_state(self.collector.env, state["envs"]["train"])
            self.collector._carrier.update(TensorDict(carrier, batch_size=self.collector._carrier.batch_size))
        else:
            self.collector.reset()
            notes.append("this environment's simulator state cannot be saved: a new episode starts")
        if state["envs"]["eval"] is not None:
            set_env_state(self.eval_env, state["envs"]["eval"])
        set_rng_state(state["rng"])
        return notes

    def save(self) -> Path:
        """Write a checkpoint under ``run_dir/checkpoints`` (and the new transitions to the journal).

        Returns the checkpoint's path; nothing is written when the checkpoint of this frame count exists.

        Raises:
            NonFiniteError: if a parameter is NaN or infinite; the last good checkpoint stays the latest.
        """
        if self._saved is not None and self._saved[0] == self.frames:
            return self._saved[1]
        for module in (self.actor, self.critic):
            for name, param in module.named_parameters():
                if not torch.isfinite(param).all():
                    raise NonFiniteError(f"parameter {name} is not finite at frame {self.frames}")
        self.journal.save(self.buffer)
        path = save_checkpoint(self.state_dict(), self.run_dir / "checkpoints", self.frames)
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
