"""Soft target updates that carry batch-norm statistics along with the weights, in one fused operation.

TorchRL's ``SoftUpdate`` blends only parameters (tensors that require grad). A target network with batch
normalization also holds running means and variances; left alone they would stay at their initial values
(0 and 1) forever, and the eval-mode target pass would normalise with statistics that describe nothing.
Here they follow the online network's statistics with the same tau.
"""

from __future__ import annotations

import torch
from torchrl.objectives import LossModule, SoftUpdate


class SoftUpdateWithStatistics(SoftUpdate):
    """``theta' <- tau * theta + (1 - tau) * theta'`` for parameters and floating-point buffers alike.

    Integer buffers (batch norm's ``num_batches_tracked``) are copied. Every floating-point pair is blended by
    one ``torch._foreach_lerp_`` call: the same arithmetic as ``SoftUpdate``'s per-network ``lerp_``, without
    rebuilding the networks' parameter tensordicts at each step (about 0.5 ms a step on a CPU).

    Args:
        loss_module: a loss with target parameters (e.g. ``DDPGLoss(..., delay_actor=True)``).
        tau: the Polyak factor, in (0, 1]. Exclusive with ``eps`` (``eps = 1 - tau``).
        eps: ``1 - tau``.

    Example:
        >>> updater = SoftUpdateWithStatistics(loss, tau=0.001)  # doctest: +SKIP
        >>> updater.step()                                        # after each gradient step  # doctest: +SKIP
    """

    def __init__(self, loss_module: LossModule, *, eps: float | None = None, tau: float | None = None) -> None:
        super().__init__(loss_module, eps=eps, tau=tau)
        # The tensors themselves: checkpoints load into them in place, so the references stay valid.
        self._sources_float, self._targets_float, self._copied = [], [], []
        for key, source in self._sources.items(True, True):  # the parameters SoftUpdate blends
            key = key if isinstance(key, tuple) else (key,)
            self._add(source, self._targets.get((f"target_{key[0]}", *key[1:])))
        for source_name, target_name in zip(self._source_names, self._target_names):
            source, target = getattr(loss_module, source_name), getattr(loss_module, target_name)
            for key, value in source.items(True, True):
                if not value.requires_grad:  # the buffers SoftUpdate leaves alone
                    self._add(value, target.get(key))

    def _add(self, source: torch.Tensor, target: torch.Tensor) -> None:
        if target.is_floating_point():
            self._sources_float.append(source.data)
            self._targets_float.append(target.data)
        else:
            self._copied.append((source, target))

    @torch.no_grad()
    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (init_()) before step()")
        torch._foreach_lerp_(self._targets_float, self._sources_float, 1 - self.eps)
        for source, target in self._copied:
            target.copy_(source)
