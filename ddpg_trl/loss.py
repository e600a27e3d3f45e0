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

import torch
from torch import nn
from torch.nn.modules.batchnorm import _BatchNorm
from torchrl.objectives import DDPGLoss, TD3Loss
from torchrl.objectives.utils import ValueEstimators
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
        if self.value_network is None:  # the loss wrote the next value itself (TD3Loss): only the clamp is ours
            mode = contextlib.nullcontext()
        else:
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
    action_spec=None,
) -> DDPGLoss:
    """Build ``DDPGLoss`` with its TD(0) value estimator.

    Args:
        actor_network: the policy (reads ``"observation"``, writes ``"action"``).
        value_network: the critic (reads ``"observation"`` and ``"action"``, writes ``"state_action_value"``).
        action_spec: the env's action spec, which the builder hands every loss; DDPG's needs none.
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
    _install_estimator(loss, estimator)
    return loss


def _install_estimator(loss, estimator: TargetTD0Estimator) -> None:
    """Make ``estimator`` the loss's value estimator, reading the loss's own tensordict keys."""
    keys = loss.tensor_keys
    estimator.set_keys(value=keys.state_action_value, reward=keys.reward, done=keys.done,
                       terminated=keys.terminated)
    # ``loss.value_estimator = ...`` would be caught by nn.Module (the estimator is a module) and never
    # reach the property; TorchRL's own estimator factories assign the private slot the same way.
    loss._value_estimator = estimator


def make_td3_loss(
    *,
    actor_network: nn.Module,
    value_network: nn.Module,
    action_spec,
    gamma: float = 0.99,
    policy_noise: float = 0.2,
    noise_clip: float = 0.5,
    actor_delay: int = 2,
    num_qvalue_nets: int = 2,
    loss_function: str = "l2",
    delay_actor: bool = True,
    delay_value: bool = True,
    reward_bounds: Sequence[float] | None = None,
) -> TD3Loss:
    """Build TorchRL's ``TD3Loss`` (Fujimoto et al., 2018) over the builder's actor and critic.

    TD3's three changes to DDPG: twin critics, each regressed on the smaller of the two target critics'
    estimates; target policy smoothing, clipped Gaussian noise on the target action; and a delayed actor, which
    with the target networks steps once every ``actor_delay`` critic steps. The first two live in
    ``TD3Loss``; the loss declares the third as its ``actor_delay`` attribute, which the learner reads.

    ``TD3Loss`` keeps the twins' parameters stacked (a leading dimension of ``num_qvalue_nets``), drawn anew
    within each tensor's range. ``value_network`` is then made the first twin: its parameters and buffers become
    views of the stacked ones, so what reads the critic module (the evaluator's Q estimates, checkpoints)
    reads the critic being trained.

    Args:
        actor_network: the policy (reads ``"observation"``, writes ``"action"``).
        value_network: the critic (reads ``"observation"`` and ``"action"``, writes ``"state_action_value"``).
        action_spec: the env's action spec: the smoothed target actions are clipped to its bounds.
        gamma: discount factor. Default 0.99.
        policy_noise: std of the Gaussian noise on the target action. Default 0.2 (TD3's).
        noise_clip: that noise is clipped to ``[-noise_clip, noise_clip]``. Default 0.5 (TD3's).
        actor_delay: critic steps per actor (and target) step. Default 2 (TD3's).
        num_qvalue_nets: critics whose minimum gives the target. Default 2 (TD3's).
        loss_function: critic regression loss: ``"l2"`` (TD3's), ``"l1"`` or ``"smooth_l1"``.
        delay_actor: keep a target copy of the actor. Default ``True`` (TD3's).
        delay_value: keep target copies of the critics. Default ``True`` (TD3's).
        reward_bounds: ``(low, high)`` of every reward: the TD targets are clamped to the discounted returns
            such rewards allow, as :func:`make_ddpg_loss` does. Default ``None`` (no clamp, TD3's).

    Batch norm (``network.batch_norm``) in the target pass normalises the next states with their own batch
    statistics, as ``make_ddpg_loss``'s default ``target_statistics="batch"`` does.

    Example:
        >>> loss = make_td3_loss(actor_network=actor, value_network=critic, action_spec=env.action_spec)  # doctest: +SKIP
        >>> loss.actor_delay, loss.qvalue_network_params.batch_size                                      # doctest: +SKIP
        (2, torch.Size([2]))
    """
    if actor_delay < 1:
        raise ValueError(f"loss.actor_delay must be >= 1, got {actor_delay}")
    loss = TD3Loss(actor_network, value_network, action_spec=action_spec, num_qvalue_nets=num_qvalue_nets,
                   policy_noise=policy_noise, noise_clip=noise_clip, loss_function=loss_function,
                   delay_actor=delay_actor, delay_qvalue=delay_value)
    if reward_bounds is None:
        loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    else:  # TorchRL's TD(0) with the clamp (TD3Loss computes the next value and hands it to the estimator)
        _install_estimator(loss, TargetTD0Estimator(gamma=gamma, value_network=None,
                                                    target_bounds=discounted_bounds(reward_bounds, gamma)))
    loss.actor_delay = actor_delay
    view_first_copy(loss.qvalue_network_params, value_network)
    return loss


def view_first_copy(stacked, module: nn.Module) -> None:
    """Make ``module``'s parameters and buffers views of the first copy in ``stacked`` (a loss's parameters of
    several copies of ``module``, with a leading copy dimension), so that ``module`` computes with that copy's
    current values.

    Args:
        stacked: a ``TensorDictParams`` with batch size ``[copies]``, keyed like ``module``'s state.
        module: the module whose tensors become the views.
    """
    for key, value in stacked.items(True, True):
        *path, name = key
        owner = module.get_submodule(".".join(path))
        view = value.data[0]  # shares the stacked storage: every in-place step of the copies shows here
        if name in owner._parameters:
            owner._parameters[name] = nn.Parameter(view, requires_grad=False)
        else:
            owner._buffers[name] = view


def trained_parameters(loss: nn.Module, module: nn.Module) -> tuple[list[torch.Tensor], int]:
    """The tensors an optimiser of ``module`` must step, and how many leading copy dimensions they carry.

    A TorchRL loss keeps each network's parameters as ``<name>_params`` beside the network ``<name>``. Where
    they are the module's own (DDPG), the module's parameters are returned in its order (which checkpoints of
    optimiser state rely on); where the loss holds its own copies (TD3's twin critics), those.

    Args:
        loss: a TorchRL ``LossModule``.
        module: one of the networks the loss was built over.

    Example:
        >>> params, copies = trained_parameters(loss, critic)   # doctest: +SKIP
    """
    own = [p for p in module.parameters() if p.requires_grad]
    for name, params in loss.named_children():
        if name.startswith("target_") or not name.endswith("_params") or loss.__dict__.get(name[:-7]) is not module:
            continue
        held = [p for p in params.values(True, True) if isinstance(p, nn.Parameter) and p.requires_grad]
        if {id(p) for p in held} == {id(p) for p in own}:
            return own, 0
        return held, params.batch_dims
    return own, 0
