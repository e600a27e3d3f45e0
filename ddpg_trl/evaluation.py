"""Test episodes: the deterministic policy mu(s), no exploration noise, batch norm on running statistics."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ddpg_trl.loss import module_mode


@torch.no_grad()
def run_test_episodes(env: EnvBase, actor: nn.Module, episodes: int, max_steps: int = 100_000,
                      on_step: Callable | None = None) -> list[TensorDictBase]:
    """Run ``episodes`` test episodes with the deterministic policy; return one rollout per episode.

    Args:
        env: the evaluation environment (distinct from the training env, so training episodes are not cut).
        actor: the policy; exploration modules after it are skipped by using the actor alone.
        episodes: number of episodes.
        max_steps: safety cap on steps per episode; episodes normally end at the env's time limit.
        on_step: called as ``on_step(env, tensordict)`` after every step of the first episode (e.g. to
            record a video); it must not change the env's state.

    Example:
        >>> rollouts = run_test_episodes(eval_env, actor, episodes=5)  # doctest: +SKIP
    """
    with set_exploration_type(ExplorationType.DETERMINISTIC), module_mode(False, actor):
        return [env.rollout(max_steps, policy=actor, break_when_any_done=True, callback=on_step if i == 0 else None)
                for i in range(episodes)]


def evaluate_policy(env: EnvBase, actor: nn.Module, episodes: int, max_steps: int = 100_000) -> list[float]:
    """Run ``episodes`` test episodes and return their undiscounted returns (see :func:`run_test_episodes`).

    Example:
        >>> returns = evaluate_policy(eval_env, actor, episodes=5)  # doctest: +SKIP
    """
    return [r["next", "reward"].sum().item() for r in run_test_episodes(env, actor, episodes, max_steps)]


@torch.no_grad()
def q_calibration(rollouts: list[TensorDictBase], critic: nn.Module,
                  gamma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The critic's estimate Q(s_t, a_t) beside the discounted return observed from s_t, at every step.

    The observed return stops at the episode's end (a time limit cuts it short the same way for every
    method), as in the paper's Figure 3.

    Args:
        rollouts: test episodes from :func:`run_test_episodes`.
        critic: the Q network (reads its ``in_keys``: observation entries and ``action``), run on running batch-norm statistics.
        gamma: the discount.

    Returns:
        ``(q, observed)``: two flat tensors with one entry per step of every episode.

    Example:
        >>> q, observed = q_calibration(run_test_episodes(env, actor, 2), critic, gamma=0.99)  # doctest: +SKIP
    """
    estimates, observed = [], []
    with module_mode(False, critic):
        for rollout in rollouts:
            inputs = rollout.select(*critic.in_keys).clone()
            estimates.append(critic(inputs)["state_action_value"].flatten())
            rewards = rollout["next", "reward"].flatten().double()
            to_go, running = torch.empty_like(rewards), 0.0
            for t in range(len(rewards) - 1, -1, -1):
                running = rewards[t] + gamma * running
                to_go[t] = running
            observed.append(to_go.float())
    return torch.cat(estimates), torch.cat(observed)
