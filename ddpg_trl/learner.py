"""DDPG's learner: the gradient update of the critic and the actor, their learning-rate schedule and the target
update, and nothing of the loop around it (collection, evaluation, logging, checkpoints)."""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import nn

from ddpg_trl.loss import ModeSwitch

UPDATE_ORDERS = ("sequential", "joint")


class NonFiniteError(RuntimeError):
    """A loss or parameter became NaN or infinite; no checkpoint was written from that state."""


class DDPGLearner:
    """One ``update(batch)`` of DDPG: the critic's step, the actor's step and the soft target update.

    Networks stay in eval mode (running batch-norm statistics) outside :meth:`update` and switch to train mode
    (batch statistics) only inside it.

    Args:
        actor: the deterministic policy mu(s).
        critic: the action-value network Q(s, a).
        loss: a ``DDPGLoss`` (or a loss with the same outputs) over ``actor`` and ``critic``.
        target_update: a TorchRL target updater (``SoftUpdate``) over ``loss``, or ``None`` when the loss has
            no target networks.
        actor_optimizer: optimiser of the actor's parameters.
        critic_optimizer: optimiser of the critic's parameters.
        update_order: ``"sequential"``: the critic steps, then the actor's loss goes through the updated critic
            (the paper's Algorithm 1, and Stable-Baselines3's order); ``"joint"``: both losses from one pass of
            ``loss`` through the critic as it was before the update (TorchRL's DDPG example).
        final_lr_scale: both learning rates fall linearly, from their configured values when learning starts
            (``init_random_frames``) to this fraction of them at ``total_frames`` (1.0: constant, paper).
        total_frames: the frame count at which the schedule ends.
        init_random_frames: the frame count at which it starts.
        compile: compile the loss's forward and backward passes with ``torch.compile`` (the first updates
            then take the compilation's time; the results are those of the eager update up to float rounding).

    Example:
        >>> learner = build_trainer(cfg).learner                  # doctest: +SKIP
        >>> learner.update(buffer.sample())                        # doctest: +SKIP
        {'loss/critic': 0.012, 'loss/actor': -1.3, 'train/q_mean': 1.4}
    """

    def __init__(self, *, actor: nn.Module, critic: nn.Module, loss, target_update, actor_optimizer,
                 critic_optimizer, update_order: str = "sequential", final_lr_scale: float = 1.0,
                 total_frames: int = 1, init_random_frames: int = 0, compile: bool = False) -> None:
        if update_order not in UPDATE_ORDERS:
            raise ValueError(f"learner.update_order must be one of {', '.join(UPDATE_ORDERS)}, got {update_order!r}")
        self.actor, self.critic, self.loss, self.target_update = actor, critic, loss, target_update
        self.actor_optimizer, self.critic_optimizer = actor_optimizer, critic_optimizer
        self.update_order, self.final_lr_scale = update_order, final_lr_scale
        self.total_frames, self.init_random_frames = total_frames, init_random_frames
        self.updates = 0
        self._frames = 0  # where the learning-rate schedule stands (set_frames)
        self._modes = ModeSwitch(actor, critic)
        # The two halves (sequential) or the whole (joint) loss, compiled or not.
        wrap = torch.compile if compile else (lambda f: f)
        if update_order == "joint":
            self._joint = wrap(loss)
        else:
            self._critic_loss, self._actor_loss = wrap(loss.loss_value), wrap(loss.loss_actor)

    def set_frames(self, frames: int) -> None:
        """Tell the learning-rate schedule how many frames the run has collected (a function of the frame count
        alone, so a resumed run continues the same schedule)."""
        self._frames = frames

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """One gradient step of critic and actor on ``batch``, then a soft target update.

        Returns:
            ``loss/critic``, ``loss/actor`` and ``train/q_mean`` (the critic's mean estimate on the batch).

        Raises:
            NonFiniteError: if a loss is NaN or infinite (the network it belongs to is not updated).
        """
        with self._modes.mode(True):
            if self.update_order == "joint":
                out = self._joint(batch)
                values = {"loss/critic": self._finite("loss/critic", out["loss_value"]),
                          "loss/actor": self._finite("loss/actor", out["loss_actor"])}
                # The actor loss sees the critic through detached parameters, so one backward pass gives
                # each network only its own loss's gradient.
                self._step(out["loss_value"] + out["loss_actor"], self.critic_optimizer, self.actor_optimizer)
                pred_value = out["pred_value"]
            else:
                loss_value, metadata = self._critic_loss(batch)
                values = {"loss/critic": self._finite("loss/critic", loss_value)}
                self._step(loss_value, self.critic_optimizer)
                # The loss reads the critic through a detached view of its parameters: it sees the new ones.
                loss_actor, _ = self._actor_loss(batch)
                values["loss/actor"] = self._finite("loss/actor", loss_actor)
                self._step(loss_actor, self.actor_optimizer)
                pred_value = metadata["pred_value"]
        if self.target_update is not None:  # None: no target networks (an ablation)
            self.target_update.step()
        self.updates += 1
        return {**values, "train/q_mean": pred_value.mean().item()}

    def check_parameters(self, frames: int) -> None:
        """Raise :class:`NonFiniteError` (naming ``frames``) if a parameter of the actor or the critic is NaN
        or infinite."""
        for module in (self.actor, self.critic):
            for name, param in module.named_parameters():
                if not torch.isfinite(param).all():
                    raise NonFiniteError(f"parameter {name} is not finite at frame {frames}")

    def state_dict(self) -> dict[str, Any]:
        """Networks (``loss`` carries the targets), optimisers and the update count."""
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "loss": self.loss.state_dict(), "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in ("actor", "critic", "loss", "actor_optimizer", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        self.updates = state["updates"]

    def _finite(self, name: str, loss: torch.Tensor) -> float:
        value = loss.item()
        if not math.isfinite(value):
            raise NonFiniteError(f"{name} is {value} at update {self.updates + 1} (frame {self._frames})")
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
        # The configured rate is kept in each group's "initial_lr" (torch's own schedulers use that key too).
        span = max(self.total_frames - self.init_random_frames, 1)
        progress = min(max(self._frames - self.init_random_frames, 0) / span, 1.0)
        scale = 1.0 - (1.0 - self.final_lr_scale) * progress
        for optimizer in optimizers:
            for group in optimizer.param_groups:
                group["lr"] = group.setdefault("initial_lr", group["lr"]) * scale
