"""The environments' simulator states, for an exact resume: MuJoCo's integration state and the episode
counters and random generators of dm_control and Gymnasium MuJoCo envs.

Everything here returns plain Python values and tensors, so checkpoints stay loadable with
``torch.load(weights_only=True)``. (The process's random generators are TorchRL's ``GlobalRNGState``.)
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import torch
from torchrl.envs import EnvBase, TransformedEnv

from ddpg_trl.envs import unwrap_dm_env


def env_state(env: EnvBase) -> dict[str, Any] | None:
    """The simulator state of a dm_control or Gymnasium MuJoCo env, or ``None`` for any other env.

    It holds MuJoCo's full integration state (time, positions, velocities, controls, solver warm start),
    the episode's step count and the env's random generator, which draws the next episode's start.
    """
    inner = unwrap_dm_env(getattr(env.base_env if isinstance(env, TransformedEnv) else env, "_env", None))
    if hasattr(inner, "physics") and hasattr(inner, "task"):  # dm_control.rl.control.Environment
        return {"kind": "dm_control", "mujoco": _mujoco_state(inner.physics.model.ptr, inner.physics.data.ptr),
                "step_count": inner._step_count, "reset_next_step": inner._reset_next_step,
                "random": _numpy_state(inner.task.random.get_state()), "transforms": _transform_state(env)}
    unwrapped = getattr(inner, "unwrapped", None)
    if hasattr(unwrapped, "model") and hasattr(unwrapped, "data"):  # a Gymnasium MujocoEnv
        return {"kind": "gymnasium", "mujoco": _mujoco_state(unwrapped.model, unwrapped.data),
                "wrappers": [_wrapper_counters(w) for w in _wrappers(inner)],
                "np_random": unwrapped.np_random.bit_generator.state}
    return None


def set_env_state(env: EnvBase, state: dict[str, Any]) -> None:
    """Restore what :func:`env_state` returned into an env of the same kind."""
    inner = unwrap_dm_env((env.base_env if isinstance(env, TransformedEnv) else env)._env)
    if state["kind"] == "dm_control":
        if state.get("transforms"):  # e.g. CatFrames' stack of the latest frames
            env.transform.load_state_dict(state["transforms"])
        physics = inner.physics
        _set_mujoco_state(physics.model.ptr, physics.data.ptr, state["mujoco"])
        inner._step_count, inner._reset_next_step = state["step_count"], state["reset_next_step"]
        inner.task.random.set_state(_numpy_tuple(state["random"]))
    else:
        unwrapped = inner.unwrapped
        _set_mujoco_state(unwrapped.model, unwrapped.data, state["mujoco"])
        for wrapper, counters in zip(_wrappers(inner), state["wrappers"]):
            wrapper.__dict__.update(counters)
        unwrapped.np_random.bit_generator.state = state["np_random"]


def _transform_state(env: EnvBase) -> dict[str, torch.Tensor]:
    """Buffers of stateful env transforms (frame stacks); empty for the state-based pipeline."""
    if not isinstance(env, TransformedEnv):
        return {}
    return {k: v.clone() for k, v in env.transform.state_dict().items()}


def _mujoco_state(model, data) -> torch.Tensor:
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, out, spec)
    return torch.from_numpy(out)


def _set_mujoco_state(model, data, state: torch.Tensor) -> None:
    mujoco.mj_setState(model, data, state.numpy(), mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(model, data)  # recompute positions-dependent quantities the observations read


def _wrappers(env) -> list:
    chain = []
    while hasattr(env, "env"):
        chain.append(env)
        env = env.env
    return chain


def _wrapper_counters(wrapper) -> dict[str, Any]:
    # Episode counters of Gymnasium's wrappers (TimeLimit's step count, OrderEnforcing's reset flag).
    return {k: v for k, v in vars(wrapper).items() if k in ("_elapsed_steps", "_has_reset")}


def _numpy_state(state: tuple) -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = state
    return {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached": float(cached)}


def _numpy_tuple(state: dict[str, Any]) -> tuple:
    keys = state["keys"].numpy().astype(np.uint32)
    return state["name"], keys, state["pos"], state["has_gauss"], state["cached"]

