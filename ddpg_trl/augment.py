"""Image augmentation for sampled batches: random shifts (pad, then crop back at a random offset).

DrQ and DrQ-v2 regularise pixel-based critics this way. :class:`RandomShift` is a TorchRL transform, so a
replay buffer applies it to every sampled batch (``buffer.transform`` in the config), to the observation
and the next observation independently; what is stored stays untouched.

Example:
    >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    >>> buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), transform=RandomShift(pad=4))
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torchrl.envs import Transform


class RandomShift(Transform):
    """Shift each image of a batch by up to ``pad`` pixels in each direction (edges replicated).

    Args:
        pad: largest shift in pixels. DrQ/DrQ-v2: 4 (at 84x84).
        in_keys: image entries ``[..., C, H, W]`` to shift. Default: ``"pixels"`` and ``("next", "pixels")``.
    """

    def __init__(self, pad: int = 4, in_keys=None) -> None:
        in_keys = in_keys or ["pixels", ("next", "pixels")]
        super().__init__(in_keys=in_keys, out_keys=in_keys)
        if pad < 0:
            raise ValueError(f"pad must be >= 0, got {pad}")
        self.pad = pad

    def _apply_transform(self, images: torch.Tensor) -> torch.Tensor:
        if self.pad == 0:
            return images
        lead, (c, h, w) = images.shape[:-3], images.shape[-3:]
        flat = images.reshape(-1, c, h, w)
        padded = F.pad(flat, (self.pad,) * 4, mode="replicate")
        n = flat.shape[0]
        dy, dx = (torch.randint(0, 2 * self.pad + 1, (n, 1), device=images.device) for _ in range(2))
        rows = (dy + torch.arange(h, device=images.device))[:, :, None]  # [n, h, 1]
        cols = (dx + torch.arange(w, device=images.device))[:, None, :]  # [n, 1, w]
        shifted = padded[torch.arange(n, device=images.device)[:, None, None], :, rows, cols]  # [n, h, w, c]
        return shifted.permute(0, 3, 1, 2).reshape(*lead, c, h, w)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        # A replay-buffer transform: called on sampled batches only.
        return self._call(tensordict)
