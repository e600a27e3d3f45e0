"""Environment factories: a TorchRL env with the transforms every DDPG run needs.

Every factory returns a ``TransformedEnv`` whose observation is one float32 vector under ``"observation"``
and which tracks episode starts (``is_init``, read by the OU noise to reset), step counts and episode
returns (``episode_reward``). The ``env`` config group points at one of these with ``_partial_: true``;
the builder calls it once for training and once for evaluation.
"""

from __future__ import annotations

from torchrl.envs import (
    CatTensors,
    Compose,
    DMControlEnv,
    DoubleToFloat,
    EnvBase,
    GymEnv,
    InitTracker,
    RewardSum,
    StepCounter,
    TransformedEnv,
)


def _bookkeeping(env: EnvBase, max_episode_steps: int | None, seed: int | None) -> TransformedEnv:
    """Wrap ``env`` with episode bookkeeping (a dict observation is concatenated) and seed it."""
    obs_keys = [k for k in env.observation_spec.keys() if k != "observation"]
    transforms = [InitTracker(), StepCounter(max_steps=max_episode_steps), DoubleToFloat(), RewardSum()]
    if obs_keys:
        transforms.append(CatTensors(in_keys=obs_keys, out_key="observation", del_keys=True))
    env = TransformedEnv(env, Compose(*transforms))
    if seed is not None:
        env.set_seed(seed)
    return env


def make_dmcontrol_env(
    domain: str,
    task: str,
    *,
    max_episode_steps: int | None = None,
    frame_skip: int = 1,
    seed: int | None = None,
    device: str = "cpu",
) -> TransformedEnv:
    """Build a DeepMind Control Suite task from low-dimensional observations.

    Args:
        domain: suite domain, e.g. ``"cartpole"``.
        task: task within the domain, e.g. ``"swingup"``.
        max_episode_steps: optional cap on agent steps per episode (a truncation, not a termination);
            ``None`` keeps the suite's own time limit (1000 steps for most tasks).
        frame_skip: action repeat (1 for state-based DDPG).
        seed: environment seed; ``None`` leaves it unseeded.
        device: device of the produced tensors.

    Example:
        >>> env = make_dmcontrol_env("cartpole", "swingup", seed=0)
        >>> env.observation_spec["observation"].shape
        torch.Size([5])
    """
    base = DMControlEnv(domain, task, from_pixels=False, pixels_only=False, frame_skip=frame_skip,
                        device=device)
    return _bookkeeping(base, max_episode_steps, seed)


def make_gym_env(
    env_name: str,
    *,
    max_episode_steps: int | None = None,
    frame_skip: int = 1,
    seed: int | None = None,
    device: str = "cpu",
) -> TransformedEnv:
    """Build a Gymnasium environment (MuJoCo tasks such as ``HalfCheetah-v5``, or ``Pendulum-v1``).

    Args:
        env_name: Gymnasium id.
        max_episode_steps: optional cap on agent steps per episode; ``None`` keeps Gymnasium's limit.
        frame_skip: action repeat.
        seed: environment seed; ``None`` leaves it unseeded.
        device: device of the produced tensors.

    Example:
        >>> env = make_gym_env("Pendulum-v1", seed=0)
        >>> env.action_spec.space.high
        tensor([2.])
    """
    base = GymEnv(env_name, frame_skip=frame_skip, device=device)
    return _bookkeeping(base, max_episode_steps, seed)
