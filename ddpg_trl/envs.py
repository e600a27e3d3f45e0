"""Environment factories: a TorchRL env with the transforms every DDPG run needs.

Every factory returns a ``TransformedEnv`` whose observation is one float32 vector under ``"observation"``
and which tracks episode starts (``is_init``, read by the OU noise to reset), step counts and episode
returns (``episode_reward``). The ``env`` config group points at one of these with ``_partial_: true``;
the builder calls it once for training and once for evaluation.

dm_control tasks also write ``"physics_error"``: True on the step where the simulation diverged, which
ends the episode as a truncation (see :class:`StableDMControlEnv`).
"""

from __future__ import annotations

import logging
from functools import partial

import torch
from dm_control.rl.control import PhysicsError
from dm_control.suite.wrappers import pixels as dm_pixels
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical
from torchrl.envs import (
    CatTensors,
    Compose,
    DMControlEnv,
    DMControlWrapper,
    DoubleToFloat,
    EnvBase,
    GymEnv,
    InitTracker,
    RewardSum,
    SerialEnv,
    StepCounter,
    TransformedEnv,
)

log = logging.getLogger(__name__)

PHYSICS_ERROR_KEY = "physics_error"


class _StablePhysics:
    """A diverged simulation ends the episode instead of raising (see :class:`StableDMControlEnv`)."""

    def _make_specs(self, env) -> None:
        super()._make_specs(env)
        # The observation entries to replay when the physics diverges, before the flag joins the spec.
        self._valid_obs_keys = list(self.observation_spec.keys(True, True))
        # An info-like entry goes in the observation spec (as TorchRL's info readers do), not the done
        # spec: it only explains why the episode ended, ``done``/``truncated`` already end it.
        self._done_shape = self.full_done_spec["done"].shape
        self.observation_spec[PHYSICS_ERROR_KEY] = Categorical(
            n=2, shape=self._done_shape, dtype=torch.bool, device=self.device)
        self._last_obs = None

    def _remember(self, out: TensorDictBase) -> TensorDictBase:
        out.set(PHYSICS_ERROR_KEY, torch.zeros(self._done_shape, dtype=torch.bool, device=self.device))
        # A copy, as plain tensors (a TensorDict clone costs several times more on every step): the
        # returned tensors may be changed in place downstream.
        self._last_obs = {key: out.get(key).clone() for key in self._valid_obs_keys}
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        return self._remember(super()._reset(tensordict, **kwargs))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        try:
            return self._remember(super()._step(tensordict))
        except PhysicsError as err:
            log.warning("dm_control physics diverged, ending the episode as a truncation: %s", err)
        # dm_control raised before marking the episode over; mark it as after a last step, so that even a
        # stray step() (without reset()) restarts the episode instead of stepping the diverged physics.
        unwrap_dm_env(self._env)._reset_next_step = True
        true = torch.ones(self._done_shape, dtype=torch.bool, device=self.device)
        out = TensorDict(batch_size=self.batch_size, device=self.device)
        for key, value in self._last_obs.items():
            out.set(key, value.clone())
        out.update({self.reward_key: self.reward_spec.zero(), "done": true, "truncated": true.clone(),
                    "terminated": ~true, PHYSICS_ERROR_KEY: true.clone()})
        return out


class TrainEnvFactory:
    """The training env as collectors take it: a picklable callable that builds the env once per process.

    Called in the process that made it, it returns the same env every time: the trainer's own, whose simulator
    state a checkpoint holds, which a single-process collector then steps. A multi-process collector pickles it
    and each worker builds its own env, with the same seeds, from the env node's factory.

    Args:
        make_env: the ``env`` node's factory, called with ``seed=``.
        seed: the env's seed; with ``num_envs > 1`` the envs get ``seed``, ``seed + 1``, ...
        num_envs: envs stepped as one batch (TorchRL's ``SerialEnv``, in this process; a batch of size
            ``[num_envs]``); 1 gives the plain env.

    Example:
        >>> from functools import partial
        >>> factory = TrainEnvFactory(partial(make_dmcontrol_env, "cartpole", "swingup"), seed=0, num_envs=2)
        >>> factory() is factory(), factory().batch_size
        (True, torch.Size([2]))
    """

    def __init__(self, make_env, seed: int, num_envs: int = 1) -> None:
        self.make_env, self.seed, self.num_envs = make_env, seed, num_envs
        self._env: EnvBase | None = None

    def __call__(self, **kwargs) -> EnvBase:
        if self._env is None or self._env.is_closed:
            self._env = self._build()
        return self._env

    def _build(self) -> EnvBase:
        if self.num_envs == 1:
            return self.make_env(seed=self.seed)
        # One process: on 2 cores, ParallelEnv's inter-process round trips cost more than the steps they
        # overlap (2 envs: 264 against SerialEnv's 554 env frames/s; benchmarks/README.md#throughput).
        env = SerialEnv(self.num_envs, [partial(self.make_env, seed=self.seed + i) for i in range(self.num_envs)])
        env.start()
        return env

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_env": None}  # a worker builds its own env



def unwrap_dm_env(env):
    """The ``control.Environment`` inside dm_control pixel wrappers (which only forward attribute reads)."""
    while isinstance(env, dm_pixels.Wrapper):
        env = env._env
    return env


class StableDMControlEnv(_StablePhysics, DMControlEnv):
    """A ``DMControlEnv`` on which a diverged simulation ends the episode instead of raising.

    When dm_control raises ``PhysicsError`` during a step, the step returns ``done=True``,
    ``truncated=True``, ``terminated=False`` (a numerical blow-up is not a terminal state of the task, so
    the TD target keeps bootstrapping), reward 0 (rewards of frame-skip sub-steps already taken are
    dropped) and the last valid observation. The boolean entry ``"physics_error"`` (shaped like
    ``"done"``, declared in the observation spec) is True on that step and False on every other step and
    reset. The next ``reset()`` starts a clean episode.

    Args:
        env_name: suite domain, e.g. ``"cartpole"``.
        task_name: task within the domain, e.g. ``"swingup"``.
        **kwargs: passed to :class:`~torchrl.envs.DMControlEnv` (``from_pixels``, ``frame_skip``,
            ``device``, ...).

    Example:
        >>> import numpy as np
        >>> env = StableDMControlEnv("cartpole", "swingup")
        >>> td = env.reset()
        >>> env._env.physics.data.qvel[:] = np.nan  # make the next step diverge
        >>> td = env.rand_step(td)
        >>> td["next", "physics_error"].item(), td["next", "truncated"].item(), td["next", "terminated"].item()
        (True, True, False)
    """


class StableDMControlWrapper(_StablePhysics, DMControlWrapper):
    """A ``DMControlWrapper`` (over an already built dm_control env) with the same divergence handling as
    :class:`StableDMControlEnv`.

    Args:
        env: a dm_control environment, possibly inside pixel wrappers.
        **kwargs: passed to :class:`~torchrl.envs.DMControlWrapper`.
    """


def _bookkeeping(env: EnvBase, max_episode_steps: int | None, seed: int | None) -> TransformedEnv:
    """Wrap ``env`` with episode bookkeeping (a dict observation is concatenated) and seed it."""
    obs_keys = [k for k in env.observation_spec if k not in ("observation", PHYSICS_ERROR_KEY)]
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
    base = StableDMControlEnv(domain, task, from_pixels=False, pixels_only=False, frame_skip=frame_skip,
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
    # rgb_array rendering costs nothing until a video asks for a frame.
    base = GymEnv(env_name, frame_skip=frame_skip, device=device, render_mode="rgb_array")
    return _bookkeeping(base, max_episode_steps, seed)
