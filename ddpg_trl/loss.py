"""DDPG's loss: TorchRL's ``DDPGLoss`` with target networks that never touch batch-norm statistics.

``DDPGLoss`` evaluates the target networks through the shared module structure with the target
parameters and buffers swapped in. If the networks are in plain train mode at that moment, batch norm both
uses the batch's statistics and writes them into the target's running buffers. Here the target pass
normalises either with the next states' batch statistics (``target_statistics="batch"``, the way the
online critic it is compared with is trained) or with the targets' own softly updated running statistics
(``"running"``, eval mode); either way it leaves every running buffer untouched.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm
from torchrl.objectives import DDPGLoss
from torchrl.objectives.value import TD0Estimator


class ModeSwitch:
    """Train/eval mode and batch statistics for a fixed set of modules, gathered once.

    The update switches modes several times per step; walking the module trees each time cost about 0.2 ms
    an update on a CPU. :func:`module_mode` and :func:`batch_statistics` are the one-off forms.

    Args:
        *modules: the root modules (all their children are switched too).

    Example:
        >>> net = nn.BatchNorm1d(3).eval()
        >>> modes = ModeSwitch(net)
        >>> with modes.mode(True):
        ...     assert net.training
        >>> net.training
        False
    """

    def __init__(self, *modules: nn.Module) -> None:
        self.modules = [m for root in modules for m in root.modules()]
        self.norms = [m for m in self.modules if isinstance(m, _BatchNorm)]

    @contextlib.contextmanager
    def mode(self, training: bool) -> Iterator[None]:
        """Every module in train (``True``: batch statistics) or eval mode; each one's mode restored after."""
        saved = [m.training for m in self.modules]
        for m in self.modules:
            m.training = training  # what nn.Module.train sets (none of these modules overrides train)
        try:
            yield
        finally:
            for m, was_training in zip(self.modules, saved):
                m.training = was_training

    @contextlib.contextmanager
    def batch_statistics(self) -> Iterator[None]:
        """Every batch-norm layer normalises with the batch's own statistics and records nothing."""
        saved = [(m.training, m.track_running_stats) for m in self.norms]
        for m in self.norms:
            # Train mode without tracking: torch passes no running buffers, so it uses and records nothing.
            m.training, m.track_running_stats = True, False
        try:
            yield
        finally:
            for m, (training, track) in zip(self.norms, saved):
                m.training, m.track_running_stats = training, track


def module_mode(training: bool, *modules: nn.Module) -> contextlib.AbstractContextManager[None]:
    """Put ``modules`` (and all their children) in train or eval mode, then restore each one's mode.

    Args:
        training: ``True`` for train mode (batch statistics), ``False`` for eval mode (running statistics).
        *modules: the modules to switch.

    Example:
        >>> net = nn.BatchNorm1d(3).eval()
        >>> with module_mode(True, net):
        ...     assert net.training
        >>> net.training
        False
    """
    return ModeSwitch(*modules).mode(training)


def batch_statistics(*modules: nn.Module) -> contextlib.AbstractContextManager[None]:
    """Normalise with each batch's own statistics without recording them: every batch-norm layer of
    ``modules`` runs in train mode with its running buffers (and their counter) left as they are.

    Example:
        >>> import torch
        >>> net = nn.BatchNorm1d(3).eval()
        >>> with batch_statistics(net):
        ...     out = net(torch.randn(8, 3) + 5.0)
        >>> net.running_mean.abs().max().item(), net.training
        (0.0, False)
    """
    return ModeSwitch(*modules).batch_statistics()


TARGET_STATISTICS = ("batch", "running")


class TargetTD0Estimator(TD0Estimator):
    """TD(0) target ``r + gamma * (1 - terminated) * Q'(s', mu'(s'))`` whose target pass leaves batch-norm
    statistics untouched.

    Args:
        target_statistics: what the target networks' batch norm normalises with: ``"batch"``, the next
            states' batch statistics, or ``"running"``, the targets' running statistics (eval mode).
        target_bounds: ``(low, high)`` to clamp every target into, or ``None`` (no clamp).
        **kwargs: ``TD0Estimator``'s arguments (``gamma``, ``value_network``, ...).
    """

    def __init__(self, *, target_statistics: str = "batch", target_bounds: tuple[float, float] | None = None,
                 **kwargs) -> None:
        if target_statistics not in TARGET_STATISTICS:
            raise ValueError(f"loss.target_statistics must be one of {', '.join(TARGET_STATISTICS)}, "
                             f"got {target_statistics!r}")
        super().__init__(**kwargs)
        self.target_statistics, self.target_bounds = target_statistics, target_bounds
        # The value network's modules, gathered at the first estimate (TorchRL lets an estimator be built
        # without a value network).
        self._modes = None

    def value_estimate(self, tensordict, target_params=None, next_value=None, **kwargs):
        if self._modes is None:
            self._modes = ModeSwitch(self.value_network)
        mode = self._modes.batch_statistics() if self.target_statistics == "batch" else self._modes.mode(False)
        with mode:
            target = super().value_estimate(tensordict, target_params=target_params, next_value=next_value,
                                            **kwargs)
        if self.target_bounds is not None:
            target = target.clamp(*self.target_bounds)
        return target


def discounted_bounds(reward_bounds: Sequence[float], gamma: float | None) -> tuple[float, float]:
    """The range of discounted returns that rewards within ``reward_bounds`` can add up to.

    Args:
        reward_bounds: ``[low, high]``, the range every reward lies in.
        gamma: discount factor, below 1 (``None``, a loss without one, is refused).

    Raises:
        ValueError: naming ``loss.reward_bounds`` when the bounds or ``gamma`` cannot give a range.

    Example:
        >>> [round(b, 6) for b in discounted_bounds([0, 1], 0.99)]
        [0.0, 100.0]
    """
    if len(reward_bounds) != 2 or not reward_bounds[0] < reward_bounds[1]:
        raise ValueError(f"loss.reward_bounds must be [low, high] with low < high, got {list(reward_bounds)}")
    if gamma is None or not gamma < 1:
        raise ValueError(f"loss.reward_bounds bounds the targets by reward / (1 - gamma): it needs loss.gamma < 1, "
                         f"got {gamma}")
    low, high = (float(b) for b in reward_bounds)
    return low / (1 - gamma), high / (1 - gamma)


def make_ddpg_loss(
    *,
    actor_network: nn.Module,
    value_network: nn.Module,
    gamma: float = 0.99,
    delay_actor: bool = True,
    delay_value: bool = True,
    loss_function: str = "l2",
    reward_bounds: Sequence[float] | None = None,
    target_statistics: str = "batch",
) -> DDPGLoss:
    """Build ``DDPGLoss`` with its TD(0) value estimator.

    Args:
        actor_network: the policy (reads ``"observation"``, writes ``"action"``).
        value_network: the critic (reads ``"observation"`` and ``"action"``, writes ``"state_action_value"``).
        gamma: discount factor. Default 0.99 (paper).
        delay_actor: keep a target copy of the actor. Default ``True`` (paper).
        delay_value: keep a target copy of the critic. Default ``True`` (paper).
        loss_function: critic regression loss, ``"l2"`` (paper), ``"l1"`` or ``"smooth_l1"``.
        reward_bounds: ``(low, high)``, the range every reward lies in (``(0, 1)`` for dm_control). The TD
            targets are then clamped to ``[low, high] / (1 - gamma)``, the discounted returns such rewards can
            add up to, so an overestimating target critic cannot push the critic past them. Default ``None``
            (no clamp, as in the paper).
        target_statistics: what batch norm in the target pass normalises with: ``"batch"``, the next
            states' batch statistics (as the online critic is trained), or ``"running"``, the target
            networks' running statistics. The paper does not say; ``"batch"`` (the default) keeps the critic
            from diverging (docs/paper_preset.md). Either way no running buffer changes.

    Example:
        >>> loss = make_ddpg_loss(actor_network=actor, value_network=critic)  # doctest: +SKIP
        >>> losses = loss(batch)  # "loss_actor", "loss_value", ...         # doctest: +SKIP
    """
    loss = DDPGLoss(actor_network, value_network, loss_function=loss_function, delay_actor=delay_actor,
                    delay_value=delay_value)
    # TorchRL's TD(0) estimator and keys, with the target pass in eval mode.
    target_bounds = None if reward_bounds is None else discounted_bounds(reward_bounds, gamma)
    estimator = TargetTD0Estimator(gamma=gamma, value_network=loss.actor_critic, target_bounds=target_bounds,
                                   target_statistics=target_statistics)
    keys = loss.tensor_keys
    estimator.set_keys(value=keys.state_action_value, reward=keys.reward, done=keys.done,
                       terminated=keys.terminated)
    # ``loss.value_estimator = ...`` would be caught by nn.Module (the estimator is a module) and never
    # reach the property; TorchRL's own estimator factories assign the private slot the same way.
    loss._value_estimator = estimator
    return loss
