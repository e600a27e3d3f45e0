"""Test episodes: the deterministic policy mu(s), no exploration noise, batch norm on running statistics."""

from __future__ import annotations

import torch
from torch import nn
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ddpg_trl.loss import module_mode


@torch.no_grad()
def evaluate_policy(env: EnvBase, actor: nn.Module, episodes: int, max_steps: int = 100_000) -> list[float]:
    """Run ``episodes`` test episodes and return their undiscounted returns.

    Args:
        env: the evaluation environment (distinct from the training env, so training episodes are not cut).
        actor: the policy; exploration modules after it are skipped by using the actor alone.
        episodes: number of episodes.
        max_steps: safety cap on steps per episode; episodes normally end at the env's time limit.

    Example:
        >>> returns = evaluate_policy(eval_env, actor, episodes=5)  # doctest: +SKIP
    """
    returns = []
    with set_exploration_type(ExplorationType.DETERMINISTIC), module_mode(False, actor):
        for _ in range(episodes):
            rollout = env.rollout(max_steps, policy=actor, break_when_any_done=True)
            returns.append(rollout["next", "reward"].sum().item())
    return returns
