"""Prioritized replay (Schaul et al., 2016) as ``buffer=prioritized``: TorchRL's ``PrioritizedSampler`` with its
importance-sampling exponent beta annealed by collected frames, and a checkpoint form of its priorities.

TorchRL does the rest: the sampled batch carries ``"index"`` and ``"priority_weight"``, the losses weight each
transition's error by ``"priority_weight"``, and ``TensorDictReplayBuffer.update_tensordict_priority`` writes a
batch's ``"td_error"`` (the learner puts each transition's |TD error| there) back as its priority.
"""

from __future__ import annotations

from typing import Any

import torch
from torchrl.data import PrioritizedSampler

__all__ = ["AnnealedPrioritizedSampler"]


class AnnealedPrioritizedSampler(PrioritizedSampler):
    """``PrioritizedSampler`` whose beta moves linearly from ``beta`` at frame 0 to ``beta_end`` at
    ``annealing_frames``, as the loop reports collected frames (:meth:`set_frames`): a function of the frame count
    alone, so a resumed run continues the same schedule.

    Its :meth:`state_dict` holds the priorities as a tensor (TorchRL's holds the segment-tree objects, which a
    checkpoint loaded with ``weights_only=True`` cannot carry); :meth:`load_state_dict` writes them back into the
    trees of a buffer refilled to the same size.

    Args:
        max_capacity: the storage's size.
        alpha: how strongly priorities shape sampling (0: uniform). Default 0.6 (Schaul et al., proportional).
        beta: the importance-sampling exponent at frame 0. Default 0.4 (Schaul et al.).
        beta_end: beta at ``annealing_frames`` and after. Default 1.0 (unbiased by the end).
        annealing_frames: frames over which beta moves.
        eps: added to every |TD error| so that no transition's priority is zero.

    Example:
        >>> sampler = AnnealedPrioritizedSampler(1000, alpha=0.6, beta=0.4, annealing_frames=100)
        >>> sampler.set_frames(50)
        >>> round(sampler.beta, 2)
        0.7
    """

    def __init__(self, max_capacity: int, alpha: float = 0.6, beta: float = 0.4, *, beta_end: float = 1.0,
                 annealing_frames: int = 1, eps: float = 1e-6, **kwargs) -> None:
        if not 0 <= beta_end:
            raise ValueError(f"buffer.sampler.beta_end must be >= 0, got {beta_end}")
        super().__init__(max_capacity, alpha, beta, eps=eps, **kwargs)
        self.beta_start, self.beta_end, self.annealing_frames = beta, beta_end, max(int(annealing_frames), 1)

    def set_frames(self, frames: int) -> None:
        """Set beta for a run that has collected ``frames`` frames."""
        progress = min(max(frames, 0) / self.annealing_frames, 1.0)
        self.beta = self.beta_start + (self.beta_end - self.beta_start) * progress

    def state_dict(self) -> dict[str, Any]:
        """TorchRL's state with every leaf of its two priority trees read out as a tensor."""
        state = super().state_dict()
        leaves = torch.arange(self.max_size, device=self.device)
        max_priority, max_index = state["_max_priority"]
        return {"_schema_version": state["_schema_version"], "_alpha": state["_alpha"], "_beta": state["_beta"],
                "_eps": state["_eps"], "sum_tree": torch.as_tensor(state["_sum_tree"][leaves]).cpu(),
                "min_tree": torch.as_tensor(state["_min_tree"][leaves]).cpu(),
                "max_priority": None if max_priority is None else torch.as_tensor(max_priority).cpu(),
                "max_priority_index": None if max_index is None else torch.as_tensor(max_index).cpu()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Write the priorities of :meth:`state_dict` into this sampler's trees (and its alpha, beta, eps)."""
        if "sum_tree" not in state_dict:  # TorchRL's own form
            return super().load_state_dict(state_dict)
        state = super().state_dict()  # copies of the trees, of the right kind and device, to write into
        leaves = torch.arange(self.max_size, device=self.device)
        state["_sum_tree"][leaves] = state_dict["sum_tree"].to(self.device)
        state["_min_tree"][leaves] = state_dict["min_tree"].to(self.device)
        max_priority, max_index = state_dict["max_priority"], state_dict["max_priority_index"]
        state["_max_priority"] = (max_priority, max_index)
        state.update({k: state_dict[k] for k in ("_schema_version", "_alpha", "_beta", "_eps")})
        super().load_state_dict(state)
