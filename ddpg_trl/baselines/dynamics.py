"""A task's physics as a planner sees it: one control step as a function of the state, and its derivatives.

The state is ``x = [qpos, qvel, act]``; one control step holds the control for ``n_substeps`` MuJoCo steps
(dm_control's control timestep over the physics timestep). The derivatives chain MuJoCo's own
finite-difference transition Jacobians (``mujoco.mjd_transitionFD``) over those substeps; for models that
integrate with RK4, which ``mjd_transitionFD`` does not support (cartpole), they are central differences of
the whole control step. Everything runs on a private ``MjData``: the environment a plan is made for is never
touched.
"""

from __future__ import annotations

import mujoco
import numpy as np


class MujocoDynamics:
    """``x' = f(x, u)`` for one control step of ``model``, with ``A = df/dx`` and ``B = df/du``.

    Args:
        model: the task's ``MjModel`` (a planner should pass a copy it owns). Only models whose positions
            have as many coordinates as velocities (hinge and slide joints: every planar dm_control task) are
            supported, so that a state difference is a tangent vector.
        n_substeps: MuJoCo steps per control step.
        eps: finite-difference step of ``mjd_transitionFD``.

    Example:
        >>> from dm_control import suite
        >>> env = suite.load("cartpole", "swingup")
        >>> dynamics = MujocoDynamics(copy.copy(env.physics.model.ptr))  # a deep copy of the model
        >>> x = dynamics.state_of(env.physics.data.ptr)                           # doctest: +SKIP
        >>> x_next, A, B = dynamics.linearize(x, np.zeros(dynamics.nu))            # doctest: +SKIP
    """

    def __init__(self, model: mujoco.MjModel, n_substeps: int = 1, eps: float = 1e-6) -> None:
        if model.nq != model.nv:
            raise ValueError(f"a model with nq={model.nq} != nv={model.nv} (ball or free joints) is not supported")
        if n_substeps < 1:
            raise ValueError(f"n_substeps must be at least 1, got {n_substeps}")
        self.model, self.data = model, mujoco.MjData(model)
        self.n_substeps, self.eps = int(n_substeps), eps
        self.nq, self.na, self.nu = model.nq, model.na, model.nu
        self.nx = 2 * model.nv + model.na
        self.control_low, self.control_high = self._control_range()

    def _control_range(self) -> tuple[np.ndarray, np.ndarray]:
        limited = self.model.actuator_ctrllimited.astype(bool)
        low = np.where(limited, self.model.actuator_ctrlrange[:, 0], -np.inf)
        high = np.where(limited, self.model.actuator_ctrlrange[:, 1], np.inf)
        return low, high

    def state_of(self, data: mujoco.MjData) -> np.ndarray:
        """The state ``[qpos, qvel, act]`` of ``data`` (read only)."""
        return np.concatenate([data.qpos, data.qvel, data.act]).copy()

    def _load(self, x: np.ndarray, u: np.ndarray) -> None:
        d = self.data
        d.qpos[:] = x[:self.nq]
        d.qvel[:] = x[self.nq:2 * self.nq]
        d.act[:] = x[2 * self.nq:]
        d.ctrl[:] = u
        d.time = 0.0  # the dm_control tasks' dynamics do not depend on time

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state one control step after ``x`` under the control ``u``."""
        self._load(x, u)
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, self.data)
        return self.state_of(self.data)

    def linearize(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f(x, u), df/dx, df/du)`` for one control step.

        Over substeps ``x_{i+1} = g(x_i, u)``: ``A = A_n ... A_1`` and ``B = sum_i A_n ... A_{i+1} B_i``.
        """
        if self.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
            return self._linearize_by_differences(x, u)
        self._load(x, u)
        A_total, B_total = np.eye(self.nx), np.zeros((self.nx, self.nu))
        A, B = np.zeros((self.nx, self.nx)), np.zeros((self.nx, self.nu))
        for _ in range(self.n_substeps):
            mujoco.mjd_transitionFD(self.model, self.data, self.eps, True, A, B, None, None)
            A_total, B_total = A @ A_total, A @ B_total + B
            mujoco.mj_step(self.model, self.data)
        return self.state_of(self.data), A_total, B_total

    def _linearize_by_differences(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        A = np.stack([(self.step(x + self.eps * e, u) - self.step(x - self.eps * e, u)) / (2 * self.eps)
                      for e in np.eye(self.nx)], axis=1)
        B = np.stack([(self.step(x, u + self.eps * e) - self.step(x, u - self.eps * e)) / (2 * self.eps)
                      for e in np.eye(self.nu)], axis=1)
        return self.step(x, u), A, B
