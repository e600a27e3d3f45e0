"""DDPG's learner: the gradient update of the critic and the actor, their learning-rate schedule and the target
update, and nothing of the loop around it (collection, evaluation, logging, checkpoints)."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from functools import partial
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import CudaGraphModule
from torch import nn

from ddpg_trl.loss import ModeSwitch

UPDATE_ORDERS = ("sequential", "joint")
# Eager calls before a CUDA graph is recorded (TorchRL's own examples use 5): the optimisers' state and
# torch.compile's graphs must exist before the capture.
CUDAGRAPH_WARMUP = 5
PRIORITY_KEY = "td_error"  # TorchRL's default priority key, which its losses and buffers share
# torch.compile's settings for the update and the acting policy: random ops (exploration noise, TD3's target
# noise) fall back to torch's own, so a compiled run draws the same random numbers as an eager one.
COMPILE_KWARGS = {"options": {"fallback_random": True}}
# Calls of a compiled function, on one layout of its input, that check torch.compile's guards before
# SkipGuardsAfterWarmup stops evaluating them.
GUARDED_CALLS = 10


class SkipGuardsAfterWarmup:
    """A compiled function that stops checking torch.compile's guards once warmed up on its input's layout.

    Before each call of a compiled function torch.compile checks its guards: the structure, flags and tensors
    of every module and input the graph read. For DDPG's losses that is some 2000 checks, 0.5-0.9 ms a call
    on a 2-core CPU. In a training loop nothing they check changes from call to call (the same modules, in the
    same modes, on inputs of one size and set of entries), so after the first ``warmup`` calls on an input
    layout (its batch size and entries, compared on every call) the function runs with only the guards that
    tell its compiled variants apart (``skip_guard_eval_unsafe``). An input of a layout not seen ``warmup``
    times runs with every guard, and recompiles if it must; so does a call that torch refuses to run without
    them (it then warms up again).

    What it cannot see is a Python attribute the graph read changing after the warm-up (a float on a module,
    say): the graph would go on with the old value. DDPG's losses and policies keep such values fixed for the
    whole run; what changes (noise scales, learning rates) lives in tensors or outside the graph. Nor can it
    tell this run's graph from another compiled earlier in the process from the same function:
    :func:`~ddpg_trl.builder.build_trainer` clears torch.compile's caches before it builds a compiled trainer.

    Args:
        fn: the compiled function, taking a tensordict first.
        warmup: guarded calls per input layout.

    Example:
        >>> step = SkipGuardsAfterWarmup(torch.compile(policy))   # doctest: +SKIP
        >>> out = [step(td) for _ in range(20)]  # the last 10 without the guards   # doctest: +SKIP
    """

    def __init__(self, fn, warmup: int = GUARDED_CALLS) -> None:
        self.fn, self.warmup = fn, warmup
        self.guarded_calls: dict = {}  # input layout -> calls made with the guards checked

    def __call__(self, td: TensorDictBase, *args, **kwargs):
        layout = (td.batch_size, frozenset(td.keys(True, True)))
        calls = self.guarded_calls.get(layout, 0)
        if calls >= self.warmup:
            try:
                with torch.compiler.set_stance("default", skip_guard_eval_unsafe=True):
                    return self.fn(td, *args, **kwargs)
            except RuntimeError as err:  # raised before the graph runs: nothing was computed
                if "skip_guard_eval_unsafe" not in str(err):
                    raise
                calls = 0
        self.guarded_calls[layout] = calls + 1
        return self.fn(td, *args, **kwargs)


def loss_halves(loss):
    """A TorchRL loss's critic and actor halves, each ``batch -> (loss, metadata)``, under the names TorchRL
    gives them: ``loss_value``/``loss_actor`` (``DDPGLoss``) or ``value_loss``/``actor_loss`` (``TD3Loss``).

    Raises:
        TypeError: when ``loss`` has neither pair.
    """
    for critic_name, actor_name in (("loss_value", "loss_actor"), ("value_loss", "actor_loss")):
        if callable(getattr(loss, critic_name, None)) and callable(getattr(loss, actor_name, None)):
            return getattr(loss, critic_name), getattr(loss, actor_name)
    raise TypeError(f"learner.update_order=sequential needs a loss with loss_value/loss_actor or value_loss/actor_loss "
                    f"methods; {type(loss).__name__} has neither (use learner.update_order=joint)")


def _value_key(out) -> str:
    # The critic's loss in a loss's output: "loss_value" (DDPGLoss) or "loss_qvalue" (TD3Loss).
    return "loss_value" if "loss_value" in out.keys() else "loss_qvalue"


class NonFiniteError(RuntimeError):
    """A loss or parameter became NaN or infinite; no checkpoint was written from that state."""


class DDPGLearner:
    """One ``update(batch)`` of DDPG: the critic's step, the actor's step and the soft target update.

    Networks stay in eval mode (running batch-norm statistics) outside :meth:`update` and switch to train mode
    (batch statistics) only inside it.

    Args:
        actor: the deterministic policy mu(s).
        critic: the action-value network Q(s, a).
        loss: a ``DDPGLoss`` or ``TD3Loss`` (or a loss with the same outputs) over ``actor`` and ``critic``. If
            it has an ``actor_delay`` attribute (``make_td3_loss`` sets one), the actor and the targets step
            once every that many updates, on the first of each run of them; the critic steps every time.
        target_update: a TorchRL target updater (``SoftUpdate``) over ``loss``, or ``None`` when the loss has
            no target networks; it steps with the actor.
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
            then take the compilation's time; the results are those of the eager update up to float rounding,
            and random ops draw what they would draw eagerly: ``COMPILE_KWARGS``).
        skip_guards: with ``compile``, check torch.compile's guards only on the first ``GUARDED_CALLS`` updates
            of each batch layout in this process (:class:`SkipGuardsAfterWarmup`); false: on every update.
        cudagraphs: record the whole update (losses, both optimiser steps, target update) as one CUDA graph
            after ``CUDAGRAPH_WARMUP`` eager updates and replay it (``tensordict.nn.CudaGraphModule``); the
            learning rates become device tensors, so the schedule still reaches the replayed steps. Needs the
            networks on a CUDA device; without one the update runs eagerly (with TorchRL's warning).

    Example:
        >>> learner = build_trainer(cfg).learner                  # doctest: +SKIP
        >>> stats = [learner.update(buffer.sample()) for _ in range(10)]   # doctest: +SKIP
        >>> learner.read(stats)["loss/critic"][:2]               # doctest: +SKIP
        [0.012, 0.011]
    """

    def __init__(self, *, actor: nn.Module, critic: nn.Module, loss, target_update, actor_optimizer,
                 critic_optimizer, update_order: str = "sequential", final_lr_scale: float = 1.0,
                 total_frames: int = 1, init_random_frames: int = 0, compile: bool = False,
                 cudagraphs: bool = False, skip_guards: bool = True) -> None:
        if update_order not in UPDATE_ORDERS:
            raise ValueError(f"learner.update_order must be one of {', '.join(UPDATE_ORDERS)}, got {update_order!r}")
        self.actor, self.critic, self.loss, self.target_update = actor, critic, loss, target_update
        self.actor_optimizer, self.critic_optimizer = actor_optimizer, critic_optimizer
        self.update_order, self.final_lr_scale = update_order, final_lr_scale
        self.total_frames, self.init_random_frames = total_frames, init_random_frames
        self.updates, self.cudagraphs, self.compiled = 0, cudagraphs, compile
        self._frames = 0  # where the learning-rate schedule stands (set_frames)
        self._modes = ModeSwitch(actor, critic)
        # A loss may declare that its actor (and the targets) step once every few critic steps (TD3's delay).
        self.actor_delay = int(getattr(loss, "actor_delay", 1))
        # The two halves (sequential) or the whole (joint) loss, compiled or not.
        def wrap(fn):
            if not compile:
                return fn
            compiled = torch.compile(fn, **COMPILE_KWARGS)
            return SkipGuardsAfterWarmup(compiled) if skip_guards and not cudagraphs else compiled

        if update_order == "joint":
            self._joint = wrap(loss)
        else:
            critic_half, actor_half = loss_halves(loss)
            self._critic_loss, self._actor_loss = wrap(critic_half), wrap(actor_half)
        # One function per kind of step (with or without the actor's), so that a recorded graph replays one path.
        self._updates = {True: partial(self._update_step, with_actor=True),
                         False: partial(self._update_step, with_actor=False)}
        if cudagraphs:
            self._make_capturable()
            self._updates = {k: CudaGraphModule(f, in_keys=[], out_keys=[], warmup=CUDAGRAPH_WARMUP)
                             for k, f in self._updates.items()}

    def set_frames(self, frames: int) -> None:
        """Tell the learning-rate schedule how many frames the run has collected and set the rates it gives
        (a function of the frame count alone, so a resumed run continues the same schedule)."""
        self._frames = frames
        if self.final_lr_scale != 1.0:
            self._anneal_learning_rates()

    def update(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One gradient step of the critic on ``batch`` and, unless a delayed actor waits this time, one of the
        actor followed by the soft target update.

        Nothing waits for the device: the figures come back as tensors, and :meth:`read` brings a run of them
        to the host at once (checking that the losses stayed finite). Each transition's |TD error| (the larger
        of the twins' where there are several) is written into ``batch`` under ``"td_error"``, where a
        prioritized buffer's ``update_tensordict_priority`` reads it.

        Returns:
            0-dim tensors ``loss/critic``, ``loss/actor`` (on updates that step the actor) and ``train/q_mean``
            (the critic's mean estimate on the batch, over the twins of a loss that has several).
        """
        stats, td_error = self._updates[self.updates % self.actor_delay == 0](batch)
        self.updates += 1
        # Where a prioritized buffer reads each transition's new priority (update_tensordict_priority).
        batch.set(PRIORITY_KEY, td_error)
        return stats

    def read(self, stats: Sequence[dict[str, torch.Tensor]]) -> dict[str, list[float]]:
        """The values of the last ``len(stats)`` updates' outputs, in one transfer from the device.

        Raises:
            NonFiniteError: naming the first update whose loss or Q estimate is NaN or infinite.
        """
        if not stats:
            return {}
        values = iter(torch.stack([v for s in stats for v in s.values()]).tolist())
        first, out = self.updates - len(stats) + 1, defaultdict(list)
        for i, step in enumerate(stats):  # a delayed actor's loss is in every actor_delay-th update only
            for name in step:
                value = next(values)
                if not math.isfinite(value):
                    raise NonFiniteError(f"{name} is {value} at update {first + i} (frame {self._frames})")
                out[name].append(value)
        return dict(out)

    def _update_step(self, batch: TensorDictBase,
                     with_actor: bool = True) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The update proper: tensors in, tensors out, no host synchronisation (what a CUDA graph records).
        Without ``with_actor`` (the critic stepping alone, between a delayed actor's steps) neither the actor
        nor the targets move, and there is no ``loss/actor`` to report. Returns the figures and each
        transition's |TD error|."""
        with self._modes.mode(True):
            if self.update_order == "joint":
                out = self._joint(batch)
                loss_value, loss_actor, pred_value = out[_value_key(out)], out["loss_actor"], out["pred_value"]
                # DDPGLoss returns the squared errors; TD3Loss writes their maximum over the twins into the batch.
                squared = out["td_error"] if "td_error" in out.keys() else batch.get(PRIORITY_KEY)
                if with_actor:
                    # The actor loss sees the critic through detached parameters, so one backward pass gives
                    # each network only its own loss's gradient.
                    self._step(loss_value + loss_actor, self.critic_optimizer, self.actor_optimizer)
                else:
                    self._step(loss_value, self.critic_optimizer)
            else:
                loss_value, metadata = self._critic_loss(batch)
                self._step(loss_value, self.critic_optimizer)
                pred_value, squared = metadata["pred_value"], metadata["td_error"]
                if with_actor:
                    # The loss reads the critic through a detached view of its parameters: it sees the new ones.
                    loss_actor, _ = self._actor_loss(batch)
                    self._step(loss_actor, self.actor_optimizer)
        stats = {"loss/critic": loss_value.detach(), "train/q_mean": pred_value.detach().mean()}
        if with_actor:
            stats["loss/actor"] = loss_actor.detach()
            if self.target_update is not None:  # None: no target networks (an ablation)
                self.target_update.step()
        squared = squared.detach()
        if squared.dim() > 1:  # one row per twin critic: the larger error, as TD3Loss's own priority
            squared = squared.max(0).values
        return stats, squared.sqrt()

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
        if self.cudagraphs:  # the checkpoint's rates replaced the tensors the graph is to read
            self._make_capturable()

    def _step(self, loss: torch.Tensor, *optimizers) -> None:
        for optimizer in optimizers:
            optimizer.zero_grad(set_to_none=True)
        loss.backward()
        for optimizer in optimizers:
            optimizer.step()

    def _groups(self):
        return [group for opt in (self.actor_optimizer, self.critic_optimizer) for group in opt.param_groups]

    def _anneal_learning_rates(self) -> None:
        # The configured rate is kept in each group's "initial_lr" (torch's own schedulers use that key too).
        span = max(self.total_frames - self.init_random_frames, 1)
        progress = min(max(self._frames - self.init_random_frames, 0) / span, 1.0)
        scale = 1.0 - (1.0 - self.final_lr_scale) * progress
        for group in self._groups():
            initial = float(group.setdefault("initial_lr", float(group["lr"])))
            if isinstance(group["lr"], torch.Tensor):  # a recorded graph reads this memory: write into it
                group["lr"].fill_(initial * scale)
            else:
                group["lr"] = initial * scale

    def _make_capturable(self) -> None:
        """Optimiser steps a CUDA graph can record: step counts on the device (``capturable``) and learning
        rates as device tensors (a float would be frozen into the graph)."""
        for group in self._groups():
            device = group["params"][0].device
            group["capturable"] = device.type == "cuda"
            group["lr"] = torch.tensor(float(group["lr"]), device=device)
