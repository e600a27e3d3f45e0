"""What the planners minimise on each task: the task's reward, or a smooth surrogate of it, as a cost.

A cost is evaluated on batches: ``running(X [..., nx], U [..., nu]) -> [...]`` for each control step and
``final(X [..., nx]) -> [...]`` at the horizon's end, with ``x = [qpos, qvel, act]``. A cost whose reward
reads MuJoCo sensors (a body's velocity) has ``uses_sensors = True`` and takes them as a third argument,
``running(X, U, S [..., nsensordata])``, the sensor values of the states ``X``; only the sampling planner,
whose batched rollouts record them, can use such a cost. Where a task's reward
is smooth the cost is exactly its negative; where it is a tolerance with no margin (a flat 1 inside a region,
0 outside, which gives a planner no gradient and a sampler no signal until it is reached), the cost is a smooth
surrogate with the same optimum. Each task's choice is in :data:`COSTS` and in ``docs/baselines.md``.

Costs are built for one episode from the environment's physics (``make_cost(task, physics)``), because some
tasks draw their goal at reset (reacher's target).
"""

from __future__ import annotations

import copy
from functools import partial

import mujoco
import numpy as np
from dm_control.utils import rewards


class CartpoleCost:
    """Minus dm_control's smooth cartpole reward (swingup and balance): upright, centred, small control and
    small angular velocity, multiplied; exact, no surrogate. At the horizon's end a terminal cost stands for
    the steps beyond it: ``terminal_weight`` steps of the same cost, and the cart's position and speed squared,
    so a plan does not end with the cart drifting or racing towards the end of its rail (where the pole is
    knocked over); the reward's own centring term is too flat for a short horizon to see."""

    uses_sensors = False

    terminal_weight, cart_weight, cart_speed_weight = 20.0, 1.0, 0.5

    def __init__(self, physics) -> None:
        del physics  # the reward depends on the state and control only

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        cart, angle, angular_velocity = X[..., 0], X[..., 1], X[..., 3]
        upright = (np.cos(angle) + 1) / 2
        centred = (1 + rewards.tolerance(cart, margin=2)) / 2
        small_control = (4 + rewards.tolerance(U[..., 0], margin=1, value_at_margin=0, sigmoid="quadratic")) / 5
        small_velocity = (1 + rewards.tolerance(angular_velocity, margin=5)) / 2
        return -(upright * centred * small_control * small_velocity)

    def final(self, X: np.ndarray) -> np.ndarray:
        still = self.running(X, np.zeros(X.shape[:-1] + (1,)))
        return (self.terminal_weight * still + self.cart_weight * X[..., 0] ** 2
                + self.cart_speed_weight * X[..., 2] ** 2)


class PendulumCost:
    """Surrogate of pendulum swingup's reward (1 within 30 degrees of upright, else 0): ``1 - cos(angle)``,
    smallest upright, a small angular-velocity term so the pendulum is caught rather than swung through, and
    the squared gap between the pendulum's energy and its energy at rest upright, as a fraction of the energy
    a swing-up needs. The motor's torque is too weak to lift the pole directly, so it must pump energy over
    several swings; without the energy term a horizon of one second sees no reason to, and the pole arrives at
    the top too fast or too slow. Every term is smallest upright at rest, the reward's optimum."""

    uses_sensors = False

    velocity_weight, energy_weight = 0.01, 10.0

    def __init__(self, physics) -> None:
        # E(angle, speed) = potential * cos(angle) + const + kinetic * speed^2, read from MuJoCo's own energy.
        model = copy.copy(physics.model.ptr)
        model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        data = mujoco.MjData(model)

        def energy(angle: float, speed: float) -> float:
            data.qpos[0], data.qvel[0] = angle, speed
            mujoco.mj_forward(model, data)
            return float(data.energy.sum())

        self.potential = (energy(0.0, 0.0) - energy(np.pi, 0.0)) / 2  # m g l, upright 0 (dm_control's angle)
        self.kinetic = energy(0.0, 1.0) - energy(0.0, 0.0)            # I / 2

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        del U  # the task does not penalise torque
        upright_distance = 1 - np.cos(X[..., 0])
        # Energy relative to resting upright, over what lifting the pole from the bottom takes (2 m g l).
        energy_gap = (self.kinetic * X[..., 1] ** 2 - self.potential * upright_distance) / (2 * self.potential)
        return (upright_distance + self.velocity_weight * upright_distance * X[..., 1] ** 2
                + self.energy_weight * energy_gap ** 2)

    def final(self, X: np.ndarray) -> np.ndarray:
        return self.running(X, None)


class ReacherCost:
    """Surrogate of reacher's reward (1 while the fingertip touches the target, else 0): the fingertip's
    distance to the target (smoothed at zero), with the target of this episode."""

    uses_sensors = False

    def __init__(self, physics) -> None:
        self.model = copy.copy(physics.model.ptr)
        self.data = mujoco.MjData(self.model)
        self.target = physics.named.data.geom_xpos["target", :2].copy()
        self.finger = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "finger")

    def _fingertip(self, qpos: np.ndarray) -> np.ndarray:
        return _per_state(self.model, self.data, qpos, lambda data: data.geom_xpos[self.finger, :2])

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        del U
        offset = self._fingertip(X[..., :self.model.nq]) - self.target
        return np.sqrt((offset ** 2).sum(-1) + 1e-4)

    def final(self, X: np.ndarray) -> np.ndarray:
        return self.running(X, None)


def _per_state(model, data, qpos: np.ndarray, read) -> np.ndarray:
    """``read(data)`` after forward kinematics (positions only, a few microseconds a state) at each state of
    ``qpos [..., nq]``, on a cost's own ``model`` and ``data``; shaped ``[...]`` plus what ``read`` returns."""
    flat = qpos.reshape(-1, qpos.shape[-1])
    out = []
    for q in flat:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out.append(np.array(read(data), dtype=float))  # a copy: data's arrays change with the next state
    return np.stack(out).reshape(qpos.shape[:-1] + out[0].shape)


def _address(model, kind, name: str) -> int:
    """The index of a named joint's position (``"qpos"``), velocity (``"qvel"``) or sensor (``"sensor"``)."""
    obj = mujoco.mjtObj.mjOBJ_SENSOR if kind == "sensor" else mujoco.mjtObj.mjOBJ_JOINT
    index = mujoco.mj_name2id(model, obj, name)
    if index < 0:
        raise KeyError(f"the model has no {'sensor' if kind == 'sensor' else 'joint'} named {name!r}")
    table = {"sensor": model.sensor_adr, "qpos": model.jnt_qposadr, "qvel": model.jnt_dofadr}[kind]
    return int(table[index])


class CheetahRunCost:
    """Surrogate of cheetah run's reward (the torso subtree's forward speed over 10 m/s, capped at 1, and a
    flat 0 for any backward speed): minus the speed over 10, capped at 1 but not floored, so that a plan
    that goes backwards less fast still scores better."""

    uses_sensors = True
    run_speed = 10.0

    def __init__(self, physics) -> None:
        self.speed = _address(physics.model.ptr, "sensor", "torso_subtreelinvel")  # its x component first

    def running(self, X: np.ndarray, U: np.ndarray, S: np.ndarray) -> np.ndarray:
        del X, U
        return -np.minimum(S[..., self.speed], self.run_speed) / self.run_speed

    def final(self, X: np.ndarray) -> np.ndarray:
        return np.zeros(X.shape[:-1])  # the speed is a sensor: the sum of the running costs carries it


class WalkerCost:
    """Minus dm_control's walker reward (walk and run share it; smooth, exact, no surrogate): standing
    (the torso above 1.2 m, a tolerance with a 0.6 m margin) and upright, times moving at the task's speed (the
    centre of mass's horizontal velocity, a sensor). The torso's height and tilt come from the root joints:
    height ``z0 + rootz``, and ``cos(rooty)`` for the projection of its z axis on the world's."""

    uses_sensors = True
    stand_height = 1.2

    def __init__(self, physics, move_speed: float) -> None:
        model = physics.model.ptr
        self.move_speed = move_speed
        self.rootz, self.rooty = _address(model, "qpos", "rootz"), _address(model, "qpos", "rooty")
        self.base_height = float(model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso"), 2])
        self.speed = _address(model, "sensor", "torso_subtreelinvel")  # its x component first

    def running(self, X: np.ndarray, U: np.ndarray, S: np.ndarray) -> np.ndarray:
        del U
        standing = rewards.tolerance(self.base_height + X[..., self.rootz], bounds=(self.stand_height, np.inf),
                                     margin=self.stand_height / 2)
        stand = (3 * standing + (1 + np.cos(X[..., self.rooty])) / 2) / 4
        move = rewards.tolerance(S[..., self.speed], bounds=(self.move_speed, np.inf), margin=self.move_speed / 2,
                                 value_at_margin=0.5, sigmoid="linear")
        return -stand * (5 * move + 1) / 6

    def final(self, X: np.ndarray) -> np.ndarray:
        return np.zeros(X.shape[:-1])  # the speed is a sensor: the sum of the running costs carries it


class FingerSpinCost:
    """Surrogate of finger spin's reward (1 while the spinner's hinge turns at 15 rad/s or faster, negative
    direction, else 0): the hinge's velocity over 15, floored at ``floor_velocity`` (25 rad/s), so a plan that
    spins it faster but not yet fast enough still scores better, and one that spins it past 15 keeps a margin
    for the friction to eat before the finger's next flick. Every paid state costs -1 or less."""

    uses_sensors = False
    spin_velocity, floor_velocity = 15.0, 25.0

    def __init__(self, physics) -> None:
        self.hinge = physics.model.ptr.nq + _address(physics.model.ptr, "qvel", "hinge")  # x = [qpos, qvel, act]

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        del U
        return np.maximum(X[..., self.hinge], -self.floor_velocity) / self.spin_velocity

    def final(self, X: np.ndarray) -> np.ndarray:
        return self.running(X, None)


class BallInCupCost:
    """Surrogate of ball-in-cup catch's reward (1 while the ball lies inside the cup's target box, else 0): the
    squared distance from the ball to the box's centre, 0 only there. Both come from the slide joints: the cup
    and the ball each move in the x-z plane from the positions the model gives their bodies."""

    uses_sensors = False

    def __init__(self, physics) -> None:
        model = physics.model.ptr
        self.cup = [_address(model, "qpos", name) for name in ("cup_x", "cup_z")]
        self.ball = [_address(model, "qpos", name) for name in ("ball_x", "ball_z")]
        named = physics.named.model
        # target - ball when every joint is at 0; the joints' displacements add to it
        self.offset = (named.body_pos["cup"] + named.site_pos["target"] - named.body_pos["ball"])[[0, 2]]

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        del U
        to_target = X[..., self.cup] - X[..., self.ball] + self.offset
        return (to_target ** 2).sum(-1)

    def final(self, X: np.ndarray) -> np.ndarray:
        return self.running(X, None)


class HopperStandCost:
    """dm_control's hopper_stand reward: standing (the torso's centre of mass 0.6-2 m above the foot's) times
    small control. The two heights come from forward kinematics on the cost's own copy of the model, so the
    cost reads no sensor and iLQG can plan with it too. Standing is a flat tolerance in the reward; here it
    falls off linearly over ``stand_margin`` below 0.6 m, so that the plans of a fallen hopper differ, and is
    the reward's own everywhere it pays. Small control is the reward's, exactly."""

    uses_sensors = False
    stand_height, stand_margin = 0.6, 0.3

    def __init__(self, physics) -> None:
        self.model = copy.copy(physics.model.ptr)
        self.data = mujoco.MjData(self.model)
        self.torso, self.foot = (mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
                                 for name in ("torso", "foot"))

    def height(self, qpos: np.ndarray) -> np.ndarray:
        """The torso's centre of mass above the foot's (dm_control's ``Physics.height``), per state."""
        return _per_state(self.model, self.data, qpos,
                          lambda data: data.xipos[self.torso, 2] - data.xipos[self.foot, 2])

    def standing(self, X: np.ndarray) -> np.ndarray:
        return rewards.tolerance(self.height(X[..., :self.model.nq]), bounds=(self.stand_height, 2.0),
                                 margin=self.stand_margin, sigmoid="linear", value_at_margin=0.0)

    def running(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        small = rewards.tolerance(U, margin=1, value_at_margin=0, sigmoid="quadratic").mean(-1)
        return -self.standing(X) * (small + 4) / 5

    def final(self, X: np.ndarray) -> np.ndarray:
        return np.zeros(X.shape[:-1])  # no terminal term: the sum of the running costs carries the reward


class HopperHopCost(HopperStandCost):
    """dm_control's hopper_hop reward: standing as in :class:`HopperStandCost`, times hopping forwards at
    2 m/s or faster (the torso subtree's speed, a sensor: MPPI only), exactly the reward's."""

    uses_sensors = True
    hop_speed = 2.0

    def __init__(self, physics) -> None:
        super().__init__(physics)
        self.speed = _address(self.model, "sensor", "torso_subtreelinvel")  # its x component first

    def running(self, X: np.ndarray, U: np.ndarray, S: np.ndarray) -> np.ndarray:
        hopping = rewards.tolerance(S[..., self.speed], bounds=(self.hop_speed, np.inf), margin=self.hop_speed / 2,
                                    value_at_margin=0.5, sigmoid="linear")
        return -self.standing(X) * hopping


# task_name -> cost class; a task not listed has no planner yet.
COSTS = {
    "cartpole_swingup": CartpoleCost,
    "cartpole_balance": CartpoleCost,
    "pendulum_swingup": PendulumCost,
    "reacher_easy": ReacherCost,
    "reacher_hard": ReacherCost,
    "cheetah_run": CheetahRunCost,
    "walker_walk": partial(WalkerCost, move_speed=1.0),
    "walker_run": partial(WalkerCost, move_speed=8.0),
    "finger_spin": FingerSpinCost,
    "ball_in_cup_catch": BallInCupCost,
    "hopper_stand": HopperStandCost,
    "hopper_hop": HopperHopCost,
}


def make_cost(task: str, physics):
    """The cost of ``task`` for the episode ``physics`` is in (read, not changed).

    Args:
        task: a ``task_name`` (``+task=NAME``).
        physics: the dm_control ``Physics`` of the environment, after its reset.

    Raises:
        KeyError: naming the tasks that have a cost, when ``task`` has none.

    Example:
        >>> from dm_control import suite
        >>> env = suite.load("cartpole", "swingup"); _ = env.reset()
        >>> cost = make_cost("cartpole_swingup", env.physics)
        >>> float(cost.running(np.zeros(4), np.zeros(1)))  # upright, centred, still: reward 1
        -1.0
    """
    if task not in COSTS:
        raise KeyError(f"no planner cost for task {task!r} yet; tasks with one: {', '.join(sorted(COSTS))}")
    return COSTS[task](physics)
