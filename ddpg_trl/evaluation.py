"""Test episodes: the deterministic policy mu(s), no exploration noise, batch norm on running statistics."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from ddpg_trl.loss import module_mode
from ddpg_trl.video import frame_recorder, write_mp4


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


class Evaluator:
    """The periodic evaluation of a run: test episodes, the critic's calibration on them, and a video of the
    first episode on every ``video_every``-th evaluation.

    Args:
        env: the evaluation environment.
        actor: the deterministic policy mu(s).
        critic: the critic whose estimates on the test episodes are compared with the observed returns.
        metrics: where the results go (``eval/return_mean``, ``eval/return_std``, ``eval/q_mean``,
            ``eval/observed_return_mean``, and the per-step pairs in ``q_calibration.jsonl``).
        run_dir: videos go to ``run_dir/videos/eval_<frames>.mp4``.
        episodes: test episodes per evaluation.
        gamma: discount of the observed returns.
        video_every: record on every ``video_every``-th evaluation, the first one included (0: never).
        video_size: height and width of dm_control video frames.

    Example:
        >>> evaluator = Evaluator(env=eval_env, actor=actor, critic=critic, metrics=metrics,  # doctest: +SKIP
        ...                       run_dir="runs/x", episodes=5)
        >>> evaluator(frames=10_000)["eval/return_mean"]                                       # doctest: +SKIP
        74.9
    """

    def __init__(self, *, env: EnvBase, actor: nn.Module, critic: nn.Module, metrics, run_dir, episodes: int = 5,
                 gamma: float = 0.99, video_every: int = 0, video_size: int = 128) -> None:
        self.env, self.actor, self.critic, self.metrics = env, actor, critic, metrics
        self.run_dir, self.episodes, self.gamma = Path(run_dir), episodes, gamma
        self.video_every, self.video_size = video_every, video_size
        self.evaluations = 0

    def __call__(self, frames: int) -> dict[str, float]:
        """Run the test episodes now and log their results at ``frames``."""
        pictures: list = []  # the first episode's pictures, on evaluations that record a video
        video = self.video_every > 0 and self.evaluations % self.video_every == 0
        on_step = frame_recorder(self.env, pictures, self.video_size) if video else None
        rollouts = run_test_episodes(self.env, self.actor, self.episodes, on_step=on_step)
        self.evaluations += 1
        if pictures:
            self.metrics.log_video(write_mp4(self.run_dir / "videos" / f"eval_{frames:09d}.mp4", pictures), frames)
        returns = [r["next", "reward"].sum().item() for r in rollouts]
        q, observed = q_calibration(rollouts, self.critic, self.gamma)
        result = {"eval/return_mean": float(np.mean(returns)), "eval/return_std": float(np.std(returns)),
                  "eval/q_mean": q.mean().item(), "eval/observed_return_mean": observed.mean().item()}
        self.metrics.log(result, frames)
        self.metrics.log_calibration(q, observed, frames)
        return result

    def state_dict(self) -> dict[str, int]:
        return {"evaluations": self.evaluations}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.evaluations = state["evaluations"]
