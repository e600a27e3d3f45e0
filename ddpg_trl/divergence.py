"""A warning for a critic whose estimates leave the returns the task's rewards allow.

Rewards within ``[low, high]`` discounted by ``gamma`` add up to a return within ``[low, high] / (1 - gamma)``
(``[0, 100]`` for dm_control at gamma 0.99), so a mean Q estimate outside that range is an overestimation
the critic feeds on, not a value it can have learnt. A diverging run passes the bound long before its loss
becomes NaN: the guard says so once, while there is still time to stop it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


class QRangeGuard:
    """Checks the critic's mean estimates against the discounted-return range and reports the first breach.

    Args:
        reward_range: ``[low, high]``, the range every reward lies in, or ``None`` (unbounded: never warns).
        gamma: the discount, below 1.
        tolerance: slack on each side, as a fraction of the range's width (a critic that is still fitting
            may sit a little outside it without being on its way to divergence).

    Example:
        >>> guard = QRangeGuard([0.0, 1.0], gamma=0.99)
        >>> guard.check({"train/q_mean": 42.0}, frames=10_000) is None
        True
        >>> print(guard.check({"train/q_mean": 177.7}, frames=190_000))  # doctest: +ELLIPSIS
        critic diverging: train/q_mean is 177.7 at frame 190000, outside [0, 100], ...
        >>> guard.check({"train/q_mean": 640.2}, frames=210_000) is None  # warns once
        True
    """

    def __init__(self, reward_range: Sequence[float] | None, gamma: float, tolerance: float = 0.05) -> None:
        self.bounds: tuple[float, float] | None = None
        if reward_range is not None and gamma < 1:
            low, high = (float(r) / (1 - gamma) for r in reward_range)
            self.bounds = (low, high)
            self._slack = tolerance * (high - low)
        self.warning: str | None = None  # the message, once given

    def check(self, estimates: dict[str, float], frames: int) -> str | None:
        """Return a warning the first time one of ``estimates`` (name: mean Q) leaves the range, else ``None``."""
        if self.bounds is None or self.warning is not None:
            return None
        low, high = self.bounds
        for name, value in estimates.items():
            if math.isfinite(value) and low - self._slack <= value <= high + self._slack:
                continue
            self.warning = (f"critic diverging: {name} is {value:.1f} at frame {frames}, outside "
                            f"[{low:g}, {high:g}], the discounted returns the task's rewards allow. The run "
                            "may still recover, but a critic this far off usually keeps growing "
                            "(docs/metrics.md)")
            return self.warning
        return None
