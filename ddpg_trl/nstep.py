"""n-step returns for the replay buffer: TorchRL's ``MultiStepTransform``, with terminal states respected.

``MultiStepTransform`` sums the rewards of up to ``n`` steps and points ``("next", obs)`` at the state
``k <= n`` steps ahead (``"steps_to_next_obs"``; DDPGLoss's TD(0) estimator then discounts by
``gamma ** k``). It leaves the done flags at the first step, so a window that reaches a terminal state
would still bootstrap from it. :class:`NStepReturns` carries the last step's ``terminated`` flag along
instead, which is what the target needs: no bootstrap when the window ended the episode.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.envs import MultiStepTransform

_END_TERMINATED = "_end_terminated"


class NStepReturns(MultiStepTransform):
    """``MultiStepTransform`` whose ``("next", "terminated")`` is the flag of the window's last step.

    Args:
        n_steps: steps summed per return (1 leaves transitions as they are).
        gamma: discount of the summed rewards.

    Example:
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(1000),
        ...                                 transform=NStepReturns(n_steps=3, gamma=0.99))
    """

    def __init__(self, n_steps: int, gamma: float) -> None:
        super().__init__(n_steps=n_steps, gamma=gamma)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        # A copy under a key MultiStepTransform treats as an observation, so it moves with ("next", obs).
        if self._buffer is not None and tensordict.device is not None and self._buffer.device != tensordict.device:
            # Restored from a checkpoint on the CPU; the collector's batches may live on a GPU.
            self._buffer = self._buffer.to(tensordict.device)
        tensordict.set(("next", _END_TERMINATED), tensordict.get(("next", "terminated")).clone())
        out = super()._inv_call(tensordict)
        if out is not None:
            out.set(("next", "terminated"), out.get(("next", _END_TERMINATED)))
            del out["next", _END_TERMINATED]
        return out
