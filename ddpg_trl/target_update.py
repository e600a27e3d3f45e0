"""Soft target updates that carry batch-norm statistics along with the weights.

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

    Integer buffers (batch norm's ``num_batches_tracked``) are copied.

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
        self._buffer_pairs = []
        for source_name, target_name in zip(self._source_names, self._target_names):
            source, target = getattr(loss_module, source_name), getattr(loss_module, target_name)
            for key, value in source.items(True, True):
                if not value.requires_grad:
                    self._buffer_pairs.append((value, target.get(key)))

    @torch.no_grad()
    def step(self) -> None:
        super().step()
        for source, target in self._buffer_pairs:
            if target.is_floating_point():
                target.lerp_(source, 1 - self.eps)
            else:
                target.copy_(source)
