"""The DDPG training loop: collect, store, sample, update, soft-update, anneal, evaluate, log, checkpoint."""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from tensordict import TensorDictBase
from torch import nn
from tqdm import tqdm

from ddpg_trl.checkpoint import save_checkpoint
from ddpg_trl.evaluation import evaluate_policy
from ddpg_trl.loss import module_mode
from ddpg_trl.metrics import MetricsWriter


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
        target_update: a TorchRL target updater (``SoftUpdate``) over ``loss``.
        actor_optimizer: optimiser of the actor's parameters.
        critic_optimizer: optimiser of the critic's parameters.
        eval_env: environment for test episodes.
        metrics: where metrics go.
        run_dir: the run directory (checkpoints go to ``run_dir/checkpoints``).
        config: the resolved config, stored in checkpoints.
        total_frames: frames to collect in total.
        init_random_frames: frames of uniform random actions before learning starts.
        eval_every: frames between evaluations.
        eval_episodes: episodes per evaluation.
        checkpoint_every: frames between checkpoints.
        utd_ratio: gradient updates per collected frame (1.0: one update per environment step, paper).
        log_every: frames between logged loss averages.
        progress: show a tqdm progress bar.

    Example:
        >>> trainer = build_trainer(cfg)  # see ddpg_trl.builder   # doctest: +SKIP
        >>> trainer.train()                                         # doctest: +SKIP
    """

    def __init__(self, *, collector, buffer, actor: nn.Module, critic: nn.Module, exploration: nn.Module,
                 loss, target_update, actor_optimizer, critic_optimizer, eval_env, metrics: MetricsWriter,
                 run_dir: str | Path, config: dict[str, Any], total_frames: int, init_random_frames: int,
                 eval_every: int, eval_episodes: int, checkpoint_every: int, utd_ratio: float = 1.0,
                 log_every: int = 1000, progress: bool = True) -> None:
        self.collector, self.buffer = collector, buffer
        self.actor, self.critic, self.exploration = actor, critic, exploration
        self.loss, self.target_update = loss, target_update
        self.actor_optimizer, self.critic_optimizer = actor_optimizer, critic_optimizer
        self.eval_env, self.metrics = eval_env, metrics
        self.run_dir, self.config = Path(run_dir), config
        self.total_frames, self.init_random_frames = total_frames, init_random_frames
        self.eval_every, self.eval_episodes = eval_every, eval_episodes
        self.checkpoint_every, self.utd_ratio, self.log_every = checkpoint_every, utd_ratio, log_every
        self.progress = progress
        self.frames = 0
        self.updates = 0
        self.last_eval_return = float("nan")
        self.actor.eval()
        self.critic.eval()

    def train(self) -> dict[str, float]:
        """Run to ``total_frames``; return the last evaluation's metrics."""
        bar = tqdm(total=self.total_frames, disable=not self.progress, unit="frame", dynamic_ncols=True)
        next_eval, next_ckpt, next_log = self.eval_every, self.checkpoint_every, self.log_every
        losses: dict[str, list[float]] = defaultdict(list)
        owed_updates = 0.0
        last_time, last_frames = time.perf_counter(), 0
        result = self.evaluate()  # the untrained policy: frame 0 of every learning curve
        for batch in self.collector:
            # Store what was collected; the noise anneals by the frames actually collected.
            frames = batch.numel()
            self.frames += frames
            self.buffer.extend(batch.reshape(-1))
            self.exploration.step(frames)
            self._log_finished_episodes(batch)

            # Learn: utd_ratio gradient steps per collected frame, once the random warm-up is over.
            if self.frames >= self.init_random_frames and len(self.buffer) >= self.buffer.batch_size:
                owed_updates += frames * self.utd_ratio
                while owed_updates >= 1:
                    for name, value in self.update(self.buffer.sample()).items():
                        losses[name].append(value)
                    owed_updates -= 1

            if self.frames >= next_log:
                now = time.perf_counter()
                fps = (self.frames - last_frames) / (now - last_time)
                last_time, last_frames = now, self.frames
                self.metrics.log({**{k: np.mean(v) for k, v in losses.items()}, "time/fps": fps,
                                  "train/updates": self.updates}, self.frames)
                losses.clear()
                next_log += self.log_every
                bar.set_postfix(fps=f"{fps:.0f}", eval_return=f"{self.last_eval_return:.1f}")
            if self.frames >= next_eval:
                result = self.evaluate()
                next_eval += self.eval_every
            if self.frames >= next_ckpt:
                self.save()
                next_ckpt += self.checkpoint_every
            bar.update(frames)
        bar.close()
        self.collector.shutdown()
        if self.frames != self._last_eval_frames:
            result = self.evaluate()
        self.save()
        return result

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step of critic and actor on ``batch``, then a soft target update."""
        with module_mode(True, self.actor, self.critic):
            out = self.loss(batch)
        # The actor loss sees the critic through detached parameters, so one backward pass gives each
        # network only its own loss's gradient.
        self.actor_optimizer.zero_grad(set_to_none=True)
        self.critic_optimizer.zero_grad(set_to_none=True)
        (out["loss_value"] + out["loss_actor"]).backward()
        self.critic_optimizer.step()
        self.actor_optimizer.step()
        self.target_update.step()
        self.updates += 1
        return {"loss/critic": out["loss_value"].item(), "loss/actor": out["loss_actor"].item(),
                "train/q_mean": out["pred_value"].mean().item()}

    def evaluate(self) -> dict[str, float]:
        """Run the test episodes now and log ``eval/return_mean`` and ``eval/return_std``."""
        returns = evaluate_policy(self.eval_env, self.actor, self.eval_episodes)
        result = {"eval/return_mean": float(np.mean(returns)), "eval/return_std": float(np.std(returns))}
        self.metrics.log(result, self.frames)
        self.last_eval_return = result["eval/return_mean"]
        self._last_eval_frames = self.frames
        return result

    def state_dict(self) -> dict[str, Any]:
        """Everything a checkpoint holds (the ``loss`` entry carries the target networks)."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "loss": self.loss.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "counters": {"frames": self.frames, "updates": self.updates},
            "config": self.config,
        }

    def save(self) -> Path:
        """Write a checkpoint under ``run_dir/checkpoints``."""
        return save_checkpoint(self.state_dict(), self.run_dir / "checkpoints", self.frames)

    def _log_finished_episodes(self, batch: TensorDictBase) -> None:
        done = batch["next", "done"].squeeze(-1)
        if done.any():
            for value in batch["next", "episode_reward"][done].flatten().tolist():
                self.metrics.log({"train/episode_return": value}, self.frames)
