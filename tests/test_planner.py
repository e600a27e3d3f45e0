"""The planning baseline's parts: MuJoCo derivatives over a control step, iLQG against closed-form LQR."""

from __future__ import annotations

import copy

# ddpg_trl first: it loads tensordict (and triton) before Mesa's GL libraries, which dm_control loads.
from ddpg_trl.baselines.dynamics import MujocoDynamics  # isort: skip
from ddpg_trl.baselines.ilqg import ilqg  # isort: skip

import mujoco
import numpy as np
import pytest
from dm_control import suite

# A 2-D point mass on two slide joints, no gravity, semi-implicit Euler: exactly linear,
# q' = q + h v + h^2 u / m, v' = v + h u / m.
POINT_MASS = """
<mujoco>
  <option timestep="0.1" gravity="0 0 0" integrator="Euler"/>
  <worldbody>
    <body>
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="sphere" size="0.1" mass="2"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x"/>
    <motor joint="y"/>
  </actuator>
</mujoco>
"""


class Quadratic:
    """``x'Qx/2 + u'Ru/2`` per step and ``x'Q_f x/2`` at the end, batched."""

    def __init__(self, Q, R, Qf):
        self.Q, self.R, self.Qf = Q, R, Qf

    def running(self, X, U):
        return 0.5 * (np.einsum("...i,ij,...j->...", X, self.Q, X) + np.einsum("...i,ij,...j->...", U, self.R, U))

    def final(self, X):
        return 0.5 * np.einsum("...i,ij,...j->...", X, self.Qf, X)


def lqr_gains(A, B, Q, R, Qf, T):
    """Finite-horizon discrete LQR: u_t = K_t x_t from the Riccati recursion."""
    P, gains = Qf, []
    for _ in range(T):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ A + A.T @ P @ B @ K
        gains.append(K)
    return gains[::-1]


def test_ilqg_on_a_linear_system_is_the_lqr_solution():
    h, m, T = 0.1, 2.0, 30
    dynamics = MujocoDynamics(mujoco.MjModel.from_xml_string(POINT_MASS))
    A = np.block([[np.eye(2), h * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    B = np.vstack([h * h / m * np.eye(2), h / m * np.eye(2)])
    x0 = np.array([1.0, -0.5, 0.3, 0.2])
    _, A_fd, B_fd = dynamics.linearize(x0, np.zeros(2))
    assert np.allclose(A_fd, A, atol=1e-6) and np.allclose(B_fd, B, atol=1e-6)

    Q, R, Qf = np.diag([1.0, 2.0, 0.1, 0.1]), 0.01 * np.eye(2), 50 * np.eye(4)
    result = ilqg(dynamics, Quadratic(Q, R, Qf), x0, np.zeros((T, 2)), iterations=5)
    gains = lqr_gains(A, B, Q, R, Qf, T)
    x, expected = x0, []
    for K in gains:
        expected.append(K @ x)
        x = A @ x + B @ expected[-1]
    assert np.allclose(result.controls, np.array(expected), atol=1e-4)
    for t in (0, T // 2, T - 1):
        assert np.allclose(result.gains[t], gains[t], atol=1e-3)
    assert result.iterations <= 3  # one Newton step solves a linear-quadratic problem; one more confirms it


@pytest.mark.parametrize("domain, task, x", [
    ("pendulum", "swingup", [2.5, -1.0]),
    ("reacher", "easy", [0.3, -1.2, 2.0, 0.5]),
])
def test_the_control_step_derivatives_match_finite_differences_of_mj_step(domain, task, x):
    """mjd_transitionFD chained over a control step of two MuJoCo steps, on nonlinear dm_control physics."""
    env = suite.load(domain, task, task_kwargs={"random": 0})
    model = copy.copy(env.physics.model.ptr)  # MjModel copies are deep
    dynamics = MujocoDynamics(model, n_substeps=2)
    x, u = np.array(x), np.full(dynamics.nu, 0.3)
    x_next, A, B = dynamics.linearize(x, u)
    assert np.allclose(x_next, dynamics.step(x, u))
    data = mujoco.MjData(model)  # plain mj_step, two of them, from the perturbed states

    def two_steps(x, u):
        data.qpos[:], data.qvel[:], data.ctrl[:] = x[:model.nq], x[model.nq:], u
        mujoco.mj_step(model, data)
        mujoco.mj_step(model, data)
        return np.concatenate([data.qpos, data.qvel])

    eps = 1e-6
    A_fd = np.stack([(two_steps(x + eps * e, u) - two_steps(x - eps * e, u)) / (2 * eps) for e in np.eye(len(x))], 1)
    B_fd = np.stack([(two_steps(x, u + eps * e) - two_steps(x, u - eps * e)) / (2 * eps)
                     for e in np.eye(dynamics.nu)], 1)
    assert np.allclose(A, A_fd, atol=1e-4) and np.allclose(B, B_fd, atol=1e-5)
    # Not the identity: the comparison is between real, state-dependent Jacobians.
    assert np.abs(A - np.eye(len(x))).max() > 1e-2


def test_a_model_with_quaternions_is_refused():
    free = "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    with pytest.raises(ValueError, match="nq=7 != nv=6"):
        MujocoDynamics(mujoco.MjModel.from_xml_string(free))


def _full_state(physics):
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(physics.model.ptr, spec))
    mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state, spec)
    return state


def test_the_cheetah_cost_reads_the_speed_its_reward_is_made_of():
    """Along a random episode the cost, from the state's sensors alone, is minus the task's reward wherever the
    cheetah moves forwards, and minus speed / 10 (no floor) where it goes backwards."""
    from ddpg_trl.baselines.costs import make_cost

    env = suite.load("cheetah", "run", task_kwargs={"random": 0})
    env.reset()
    cost = make_cost("cheetah_run", env.physics)
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    forwards = backwards = 0
    for _ in range(300):
        reward = env.step(rng.uniform(spec.minimum, spec.maximum)).reward
        data = env.physics.data  # dm_control leaves the sensors of the state it stepped to
        x = np.concatenate([data.qpos, data.qvel, data.act])
        value = cost.running(x, np.zeros(spec.shape), data.sensordata.copy())
        speed = env.physics.speed()
        assert value == pytest.approx(-min(speed, 10.0) / 10.0, abs=1e-12)
        if speed >= 0:
            assert -value == pytest.approx(reward, abs=1e-9)
        forwards, backwards = forwards + (speed > 0), backwards + (speed < 0)
    assert forwards > 0 and backwards > 0  # both sides of the surrogate were compared


@pytest.mark.parametrize("task, domain, name", [("walker_walk", "walker", "walk"), ("walker_run", "walker", "run")])
def test_the_walker_cost_is_minus_its_reward_from_state_and_sensors(task, domain, name):
    """Along a random episode (the walker falls and lies on the ground), the cost read from the state and its
    sensors is exactly minus the task's reward, standing, falling or lying."""
    from ddpg_trl.baselines.costs import make_cost

    env = suite.load(domain, name, task_kwargs={"random": 0})
    env.reset()
    cost = make_cost(task, env.physics)
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    rewards = []
    for _ in range(200):
        reward = env.step(rng.uniform(spec.minimum, spec.maximum)).reward
        data = env.physics.data
        x = np.concatenate([data.qpos, data.qvel, data.act])
        assert -cost.running(x, np.zeros(spec.shape), data.sensordata.copy()) == pytest.approx(reward, abs=1e-9)
        rewards.append(reward)
    assert max(rewards) > 3 * min(rewards)  # the walker fell: standing and lying were both compared


@pytest.mark.parametrize("name", ["stand", "hop"])
def test_the_hopper_cost_is_minus_its_reward_wherever_the_reward_pays(name):
    """Along a random episode (the hopper falls from its random start), the cost's height is dm_control's
    own, the cost is exactly minus the task's reward wherever the hopper stands high enough to be paid, and
    below that its surrogate still tells a crouching hopper from one lying flat."""
    from ddpg_trl.baselines.costs import make_cost

    env = suite.load("hopper", name, task_kwargs={"random": 0})
    env.reset()
    cost = make_cost(f"hopper_{name}", env.physics)
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    paid = unpaid = crouching = 0
    for _ in range(300):
        u = rng.uniform(spec.minimum, spec.maximum)
        reward = env.step(u).reward
        data = env.physics.data
        x = np.concatenate([data.qpos, data.qvel, data.act])
        height = cost.height(data.qpos.copy())
        assert height == pytest.approx(env.physics.height(), abs=1e-12)
        value = cost.running(x, u, data.sensordata.copy()) if cost.uses_sensors else cost.running(x, u)
        if height >= cost.stand_height:
            assert -value == pytest.approx(reward, abs=1e-9)
            paid += 1
        else:
            assert reward == 0 and value <= 0
            if height <= cost.stand_height - cost.stand_margin:
                assert value == 0  # lying flat
            unpaid += 1
            crouching += value < 0
    assert paid > 0 and unpaid > 0  # standing and fallen were both compared
    if name == "stand":  # (hop pays nothing while the hopper moves backwards, in the reward too)
        assert crouching > 0


def test_the_finger_spin_cost_pays_exactly_where_the_reward_does_and_keeps_a_margin():
    """Spun by hand at a range of hinge speeds, the cost is -1 or lower exactly where the task pays its reward
    (15 rad/s or faster, negative direction), falls as the spin gets faster up to 25 rad/s, and is flat beyond."""
    from ddpg_trl.baselines.costs import make_cost

    env = suite.load("finger", "spin", task_kwargs={"random": 0})
    env.reset()
    cost = make_cost("finger_spin", env.physics)
    physics = env.physics
    hinge = physics.model.name2id("hinge", "joint")
    values = []
    for speed in (0.0, -5.0, -10.0, -14.9, -15.1, -20.0, -25.0, -30.0):
        with physics.reset_context():
            physics.data.qvel[physics.model.jnt_dofadr[hinge]] = speed
        x = np.concatenate([physics.data.qpos, physics.data.qvel, physics.data.act])
        value = float(cost.running(x, np.zeros(env.action_spec().shape)))
        assert (value <= -1.0) == (env.task.get_reward(physics) == 1.0)
        values.append(value)
    assert values == sorted(values, reverse=True)
    assert values[-3] > values[-2] == values[-1]  # still falling at 20 rad/s, flat from 25


def test_the_pendulum_cost_reads_mujocos_energy_and_makes_ilqg_swing_up_from_hanging():
    """The cost's energy term is MuJoCo's own energy relative to resting upright; with it, iLQG pumps a pole
    hanging just off the bottom up within 400 steps and holds it, where without it the pole never rises."""
    from ddpg_trl.baselines.costs import make_cost
    from ddpg_trl.baselines.planner import ILQGPlanner

    env = suite.load("pendulum", "swingup", task_kwargs={"random": 0})
    env.reset()
    model = copy.copy(env.physics.model.ptr)
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    data = mujoco.MjData(model)

    def energy(angle, speed):
        data.qpos[0], data.qvel[0] = angle, speed
        mujoco.mj_forward(model, data)
        return data.energy.sum()

    cost = make_cost("pendulum_swingup", env.physics)
    lift = energy(0.0, 0.0) - energy(np.pi, 0.0)
    for angle, speed in [(0.0, 0.0), (np.pi, 0.0), (0.5, 1.0), (-2.0, 6.0), (3.0, -4.0)]:
        gap = (energy(angle, speed) - energy(0.0, 0.0)) / lift
        rest = (1 - np.cos(angle)) * (1 + cost.velocity_weight * speed ** 2)
        assert cost.running(np.array([angle, speed]), None) == pytest.approx(rest + cost.energy_weight * gap ** 2)

    def rewards(energy_weight):
        env.reset()
        with env.physics.reset_context():
            env.physics.data.qpos[0], env.physics.data.qvel[0] = np.pi - 0.1, 0.0
        episode_cost = make_cost("pendulum_swingup", env.physics)
        episode_cost.energy_weight = energy_weight
        planner = ILQGPlanner(horizon=50)
        planner.reset(env.physics, episode_cost, n_substeps=1)
        return [env.step(planner.act(env.physics)).reward for _ in range(400)]

    assert sum(rewards(0.0)) == 0.0
    assert all(r == 1.0 for r in rewards(cost.energy_weight)[-50:])


def test_the_ball_in_cup_cost_is_the_distance_its_reward_is_judged_by():
    """Along a random episode the cost, from the joints alone, is the squared distance the task measures from
    the ball to the cup's target (its own ``ball_to_target``), and it is small wherever the reward is paid."""
    from ddpg_trl.baselines.costs import make_cost

    env = suite.load("ball_in_cup", "catch", task_kwargs={"random": 0})
    env.reset()
    cost = make_cost("ball_in_cup_catch", env.physics)
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    target_half = env.physics.named.model.site_size["target", [0, 2]]
    values = []
    for _ in range(300):
        reward = env.step(rng.uniform(spec.minimum, spec.maximum)).reward
        physics = env.physics
        x = np.concatenate([physics.data.qpos, physics.data.qvel])
        value = float(cost.running(x, np.zeros(spec.shape)))
        assert value == pytest.approx(float((physics.ball_to_target() ** 2).sum()), abs=1e-12)
        if reward == 1.0:
            assert value < (target_half ** 2).sum()
        values.append(value)
    assert max(values) > 10 * min(values)  # the ball swung about: near and far were both compared


@pytest.mark.parametrize("name", ["ilqg", "mppi"])
def test_planning_leaves_the_evaluated_environment_untouched(name):
    """Only the executed action moves the simulator: planning reads its state and changes nothing."""
    from ddpg_trl.baselines.costs import make_cost
    from ddpg_trl.baselines.planner import ILQGPlanner, MPPIPlanner

    env = suite.load("reacher", "easy", task_kwargs={"random": 3})
    env.reset()
    planner = ILQGPlanner(horizon=10, first_iterations=3) if name == "ilqg" else MPPIPlanner(horizon=10, samples=16)
    planner.reset(env.physics, make_cost("reacher_easy", env.physics), n_substeps=env._n_sub_steps)
    twin = suite.load("reacher", "easy", task_kwargs={"random": 3})
    twin.reset()
    target = env.physics.model.geom_pos.copy()
    for _ in range(3):
        before = _full_state(env.physics)
        action = planner.act(env.physics)
        assert np.array_equal(_full_state(env.physics), before)
        assert np.array_equal(env.physics.model.geom_pos, target)
        reward, twin_reward = env.step(action).reward, twin.step(action).reward
        assert reward == twin_reward and np.array_equal(_full_state(env.physics), _full_state(twin.physics))


def test_mppi_plans_the_same_on_two_threads():
    """threads=2 spreads the rollouts over MuJoCo's pool; on the hopper, with contacts, the plans stay those of one
    thread, so a normaliser does not depend on the threads it was measured with."""
    from ddpg_trl.baselines.costs import make_cost
    from ddpg_trl.baselines.planner import MPPIPlanner

    actions = {}
    for threads in (1, 2):
        env = suite.load("hopper", "stand", task_kwargs={"random": 3})
        env.reset()
        planner = MPPIPlanner(horizon=15, samples=24, threads=threads)
        planner.reset(env.physics, make_cost("hopper_stand", env.physics), n_substeps=env._n_sub_steps)
        actions[threads] = []
        for _ in range(8):
            actions[threads].append(planner.act(env.physics))
            env.step(actions[threads][-1])
    assert np.array_equal(np.array(actions[1]), np.array(actions[2]))
    assert np.abs(np.diff(actions[1], axis=0)).max() > 0  # the plan moved: the comparison saw planning


@pytest.mark.parametrize("name", ["ilqg", "mppi"])
def test_the_planner_command_balances_the_cartpole_far_better_than_random(tmp_path, name):
    """100 steps of cartpole_balance from the test episodes' start: the random policy loses the pole."""
    import json

    from ddpg_trl.baselines import random_returns
    from tests.conftest import run_module

    settings = {"ilqg": ["planner.horizon=20", "planner.first_iterations=10", "planner.iterations=2"],
                "mppi": ["planner.horizon=20", "planner.samples=64"]}[name]
    proc = run_module("ddpg_trl.baselines.planner", "+task=cartpole_balance", "env.max_episode_steps=100",
                      "episodes=1", f"planner={name}", *settings, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["planner"] == name and result["episodes"] == 1 and result["settings"]["horizon"] == 20
    # Progress, for episodes that take minutes: each one's return on stderr as it ends.
    assert f"cartpole_balance: episode 1/1: return {result['return_mean']:.1f} (" in proc.stderr
    # Upright, centred and still earns nearly 1 per step; the random policy earns a fraction of that.
    random_per_step = random_returns()["cartpole_balance"] / 1000
    assert result["return_mean"] > 90 and result["return_mean"] > 2 * 100 * random_per_step


def test_hopper_stand_plans_with_ilqg_too(tmp_path):
    """Standing needs no sensor (hopping does): iLQG takes hopper_stand's cost and plans an episode."""
    import json

    from tests.conftest import run_module

    proc = run_module("ddpg_trl.baselines.planner", "+task=hopper_stand", "planner=ilqg", "episodes=1",
                      "env.max_episode_steps=3", "planner.horizon=5", "planner.first_iterations=2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["planner"] == "ilqg" and result["episodes"] == 1


@pytest.mark.parametrize("args, message", [
    (["+task=halfcheetah"], "no planner cost for task 'halfcheetah'"),
    (["+task=cheetah_run", "planner=ilqg"], "CheetahRunCost reads MuJoCo sensors, which ilqg cannot differentiate"),
    (["+task=hopper_hop", "planner=ilqg"], "HopperHopCost reads MuJoCo sensors, which ilqg cannot differentiate"),
    (["+task=cartpole_swingup", "episodes=0"], "episodes must be a positive integer, got '0'"),
    (["+task=cartpole_swingup", "planner=lqr"], "planner"),
    (["+task=no_such_task"], "no_such_task"),
])
def test_bad_planner_input_gets_one_error_line(tmp_path, args, message):
    from tests.conftest import run_module

    proc = run_module("ddpg_trl.baselines.planner", *args, cwd=tmp_path)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], proc.stderr[-2000:]


def test_all_tasks_are_measured_into_one_file(tmp_path):
    """`--all` covers every task with a cost, each with its own planner, and records the command."""
    import json

    from ddpg_trl.baselines.costs import COSTS
    from tests.conftest import run_module

    out = tmp_path / "planner.json"
    proc = run_module("ddpg_trl.baselines.planner", "--all", "episodes=1", "env.max_episode_steps=3",
                      "planner.horizon=4", f"--out={out}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    document = json.loads(out.read_text())
    assert sorted(document["tasks"]) == sorted(COSTS)
    assert document["tasks"]["cartpole_swingup"]["planner"] == "mppi"  # the task file's choice
    assert document["tasks"]["pendulum_swingup"]["planner"] == "ilqg"
    # The command line wins over a task file (reacher plans 30 steps ahead by its own).
    assert all(entry["settings"]["horizon"] == 4 for entry in document["tasks"].values())
    entry = document["tasks"]["reacher_easy"]
    assert "--all" in entry["command"] and entry["versions"]["mujoco"]

    # --tasks= measures only those and keeps the other tasks' entries.
    proc = run_module("ddpg_trl.baselines.planner", "--all", "--tasks=reacher_easy", "episodes=1",
                      "env.max_episode_steps=2", "planner.horizon=3", f"--out={out}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = json.loads(out.read_text())
    assert sorted(again["tasks"]) == sorted(COSTS)
    assert again["tasks"]["reacher_easy"]["settings"]["horizon"] == 3
    assert again["tasks"]["cartpole_swingup"] == document["tasks"]["cartpole_swingup"]


def test_side_by_side_measurements_keep_each_others_tasks(tmp_path):
    """Two `--all --tasks=` measurements into one file (one per core) both land: neither overwrites the
    task the other wrote while it was planning."""
    import json
    import time
    from concurrent.futures import ThreadPoolExecutor

    from tests.conftest import run_module

    out = tmp_path / "planner.json"
    slow = ("--tasks=cartpole_swingup", "env.max_episode_steps=200", "planner.horizon=10")
    quick = ("--tasks=reacher_easy", "env.max_episode_steps=2", "planner.horizon=3")
    with ThreadPoolExecutor(2) as pool:
        # The slow one starts first and writes last, after the quick one has written its task.
        first = pool.submit(run_module, "ddpg_trl.baselines.planner", "--all", "episodes=1", *slow,
                            f"--out={out}", cwd=tmp_path)
        time.sleep(1.0)
        second = pool.submit(run_module, "ddpg_trl.baselines.planner", "--all", "episodes=1", *quick,
                             f"--out={out}", cwd=tmp_path)
        procs = [first.result(), second.result()]
    assert all(p.returncode == 0 for p in procs), [p.stderr[-2000:] for p in procs]
    document = json.loads(out.read_text())
    assert sorted(document["tasks"]) == ["cartpole_swingup", "reacher_easy"]
    assert document["tasks"]["cartpole_swingup"]["settings"]["horizon"] == 10


def test_an_unreadable_results_file_is_refused_before_planning_and_kept(tmp_path):
    from tests.conftest import run_module

    out = tmp_path / "planner.json"
    out.write_text("{half a file")
    proc = run_module("ddpg_trl.baselines.planner", "--all", "--tasks=reacher_easy", "episodes=1",
                      "env.max_episode_steps=2", "planner.horizon=3", f"--out={out}", cwd=tmp_path)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --out={out} is not a planner results file"), proc.stderr
    assert "reacher_easy: ilqg return" not in proc.stdout  # refused before the task was planned
    assert out.read_text() == "{half a file"
