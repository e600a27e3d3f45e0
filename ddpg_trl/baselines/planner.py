"""The planning baseline (normalised score 1): ``python -m ddpg_trl.baselines.planner +task=NAME [episodes=N]``.

A receding-horizon controller on the task's own dm_control physics: at every step it reads the simulator's
state, optimises a horizon of controls against the task's cost (:mod:`ddpg_trl.baselines.costs`), executes
the first and repeats. Two optimisers share the interface, ``planner=ilqg`` and ``planner=mppi``; without one
on the command line a task file's ``task_planner.default`` picks (else ilqg). Their settings are
``conf/planner/NAME.yaml``, a task file's ``task_planner.NAME`` overrides them, and the command line overrides
both (``planner.horizon=80``). Episodes are the test episodes of training:
the environment comes from the same factory with the evaluation seed (``seed + EVAL_SEED_OFFSET``), and
returns are the environment's own rewards. The last line printed is one JSON object:
``{"task", "planner", "return_mean", "return_std", "episodes", "seconds_per_episode", "settings", "returns"}``.

``python -m ddpg_trl.baselines.planner --all [--tasks=A,B] [episodes=N]`` measures every task that has a cost
(or those listed), each with its own planner, into ``ddpg_trl/baselines/planner_returns.json``
(``--out=PATH``: elsewhere); entries of tasks not measured stay.
"""

from __future__ import annotations

import copy
import datetime
import json
import shlex
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from hydra.utils import get_class, instantiate
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException
from torchrl.envs.utils import step_mdp

from ddpg_trl.baselines import PLANNER_RETURNS_FILE, command_arguments, one_line_error
from ddpg_trl.baselines.costs import COSTS, make_cost
from ddpg_trl.baselines.dynamics import MujocoDynamics
from ddpg_trl.baselines.ilqg import ilqg
from ddpg_trl.builder import EVAL_SEED_OFFSET, seed_everything
from ddpg_trl.config import check_task_argument, config_dir, torch_threads
from ddpg_trl.versions import software_versions

DEFAULT_EPISODES = 10
DEFAULT_PLANNER = "ilqg"
DEFAULT_OUT = Path(__file__).resolve().parent / PLANNER_RETURNS_FILE  # what --all writes


class ILQGPlanner:
    """Receding-horizon iLQG: a few iterations per step, warm-started from the last step's plan.

    Args:
        horizon: control steps planned ahead.
        iterations: iLQG backward passes per executed step (the first step of an episode gets
            ``first_iterations``).
        first_iterations: backward passes for the plan of an episode's first step, made from zero controls.
        regularization: iLQG's initial Levenberg-Marquardt term.

    Example:
        >>> planner = ILQGPlanner(horizon=50, iterations=3)
        >>> planner.reset(env.physics, cost, n_substeps=1)   # doctest: +SKIP
        >>> action = planner.act(env.physics)                # doctest: +SKIP
    """

    name = "ilqg"
    reads_sensors = False  # its derivatives are those of the state: a cost that reads sensors is refused

    def __init__(self, horizon: int = 50, iterations: int = 3, first_iterations: int = 30,
                 regularization: float = 0.0) -> None:
        self.horizon, self.iterations, self.first_iterations = horizon, iterations, first_iterations
        self.regularization = regularization

    def reset(self, physics, cost, n_substeps: int) -> None:
        """Start an episode: copy the model (the planner's own), take this episode's cost.

        Raises:
            ValueError: if the cost reads sensors, which iLQG's derivatives do not carry.
        """
        check_cost(self, type(cost))
        self.dynamics = MujocoDynamics(copy.copy(physics.model.ptr), n_substeps)
        self.cost, self.controls, self.fresh = cost, np.zeros((self.horizon, self.dynamics.nu)), True

    def act(self, physics) -> np.ndarray:
        """The control to execute now, from the simulator's current state (read only)."""
        x = self.dynamics.state_of(physics.data.ptr)
        iterations = self.first_iterations if self.fresh else self.iterations
        result = ilqg(self.dynamics, self.cost, x, self.controls, iterations=iterations,
                      regularization=self.regularization)
        self.fresh = False
        self.controls = np.concatenate([result.controls[1:], result.controls[-1:]])  # warm start
        return result.controls[0]


class MPPIPlanner:
    """Model-predictive path integral control over batched MuJoCo rollouts (``mujoco.rollout``).

    Args:
        horizon: control steps planned ahead.
        samples: noisy control sequences rolled out per iteration.
        noise_std: standard deviation of the control noise, as a fraction of each control's half range.
        temperature: the softmax temperature, as a fraction of the sampled costs' spread (median - min).
        iterations: sampling rounds per executed step.
        seed: seed of the planner's own noise.
        threads: threads the rollouts are spread over (MuJoCo's own pool). Each sample is rolled out whole on
            one thread, so the plans, and the returns, are those of one thread.

    Example:
        >>> planner = MPPIPlanner(horizon=50, samples=256, threads=2)
        >>> planner.reset(env.physics, cost, n_substeps=1)   # doctest: +SKIP
        >>> action = planner.act(env.physics)                # doctest: +SKIP
    """

    name = "mppi"
    reads_sensors = True  # its rollouts record them

    def __init__(self, horizon: int = 80, samples: int = 256, noise_std: float = 0.3, temperature: float = 0.1,
                 iterations: int = 1, seed: int = 0, threads: int = 1) -> None:
        if threads < 1:
            raise ValueError(f"planner threads must be at least 1, got {threads}")
        if threads > 1 and not hasattr(rollout, "Rollout"):
            raise ValueError(f"threads={threads}: this mujoco ({mujoco.__version__}) has no threaded rollouts "
                             "(mujoco.rollout.Rollout); use threads=1")
        self.horizon, self.samples, self.noise_std = horizon, samples, noise_std
        self.temperature, self.iterations, self.threads = temperature, iterations, threads
        self.rng = np.random.default_rng(seed)
        self.pool = rollout.Rollout(nthread=threads) if threads > 1 else None

    def reset(self, physics, cost, n_substeps: int) -> None:
        """Start an episode: copy the model (the planner's own), take this episode's cost."""
        self.model = copy.copy(physics.model.ptr)
        self.data = [mujoco.MjData(self.model) for _ in range(self.threads)]  # one scratch data per thread
        self.n_substeps, self.cost = n_substeps, cost
        self.dynamics = MujocoDynamics(self.model, n_substeps)  # for the state layout and control range
        low, high = self.dynamics.control_low, self.dynamics.control_high
        self.centre, self.half = (high + low) / 2, (high - low) / 2
        self.controls = np.tile(self.centre, (self.horizon, 1))
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def act(self, physics) -> np.ndarray:
        """The control to execute now, from the simulator's current state (read only)."""
        state = np.empty(mujoco.mj_stateSize(self.model, self.spec))
        mujoco.mj_getState(physics.model.ptr, physics.data.ptr, state, self.spec)
        x0 = self.dynamics.state_of(physics.data.ptr)
        nx = self.dynamics.nx
        for _ in range(self.iterations):
            noise = self.rng.standard_normal((self.samples, self.horizon, len(self.centre))) * self.noise_std
            candidates = np.clip(self.controls + noise * self.half, self.dynamics.control_low,
                                 self.dynamics.control_high)
            candidates[0] = self.controls  # the current plan is always among the candidates
            per_substep = np.repeat(candidates, self.n_substeps, axis=1)
            if self.pool is None:
                states, sensors = rollout.rollout(self.model, self.data[0], state[None], per_substep)
            else:
                states, sensors = self.pool.rollout(self.model, self.data, state[None], per_substep)
            # The state after each control step; the layout is [time, qpos, qvel, act, ...].
            after = states[:, self.n_substeps - 1::self.n_substeps, 1:1 + nx]
            before = np.concatenate([np.broadcast_to(x0, (self.samples, 1, nx)), after[:, :-1]], axis=1)
            if getattr(self.cost, "uses_sensors", False):
                # A step's sensor values are those of the state it starts from (mj_step computes them
                # before it integrates): the first substep of each control step holds those of `before`.
                running = self.cost.running(before, candidates, sensors[:, ::self.n_substeps])
            else:
                running = self.cost.running(before, candidates)
            costs = running.sum(1) + self.cost.final(after[:, -1])
            # The temperature scales with the costs' spread among the better half, so one catastrophic
            # sample (a fallen pole) does not flatten the weights of all the others.
            spread = max(np.median(costs) - costs.min(), 1e-12)
            weights = np.exp(-(costs - costs.min()) / (self.temperature * spread))
            self.controls = np.einsum("k,khu->hu", weights / weights.sum(), candidates)
        action = self.controls[0].copy()
        self.controls = np.concatenate([self.controls[1:], self.controls[-1:]])  # warm start
        return action


def require_costs(tasks: list[str]) -> None:
    """Refuse tasks that have no cost.

    Raises:
        ValueError: naming the first such task and the tasks that have a cost.
    """
    missing = [task for task in tasks if task not in COSTS]
    if missing:
        raise ValueError(f"no planner cost for task {missing[0]!r} yet; tasks with one: {', '.join(sorted(COSTS))}")


def check_cost(planner, cost_type: type) -> None:
    """Refuse a cost that reads MuJoCo sensors for a planner that cannot supply them.

    Raises:
        ValueError: naming the cost and the planner that can use it.
    """
    cost_type = getattr(cost_type, "func", cost_type)  # a cost with task settings is a functools.partial
    if getattr(cost_type, "uses_sensors", False) and not planner.reads_sensors:
        raise ValueError(f"{cost_type.__name__} reads MuJoCo sensors, which {planner.name} cannot "
                         "differentiate: use planner=mppi for this task")


def dm_control_env(env):
    """The dm_control environment inside one of the project's TorchRL dm_control envs."""
    base = getattr(env, "base_env", env)
    inner = getattr(base, "_env", None)
    if inner is None or not hasattr(inner, "physics"):
        raise TypeError(f"{type(base).__name__} is not a dm_control environment: the planner needs MuJoCo physics")
    return inner


@torch.no_grad()
def planner_returns(env, planner, task: str, episodes: int) -> tuple[list[float], float]:
    """Play ``episodes`` test episodes of ``env`` with ``planner``.

    Args:
        env: one of the project's dm_control TorchRL envs (``ddpg_trl.envs.make_dmcontrol_env``).
        planner: an :class:`ILQGPlanner` or :class:`MPPIPlanner` (``reset`` and ``act``).
        task: the ``task_name``, which picks the cost.
        episodes: number of episodes.

    Returns:
        The undiscounted episode returns and the mean wall time of an episode in seconds. Each episode's
        return is also written to stderr as it ends.
    """
    inner = dm_control_env(env)
    frame_skip = int(getattr(env.base_env, "frame_skip", 1))
    n_substeps = inner._n_sub_steps * frame_skip  # MuJoCo steps per agent action
    returns, start = [], time.perf_counter()
    for _ in range(episodes):
        td = env.reset()
        planner.reset(inner.physics, make_cost(task, inner.physics), n_substeps)
        total = 0.0
        while True:
            action = planner.act(inner.physics)
            td["action"] = torch.as_tensor(action, dtype=env.action_spec.dtype)
            td = env.step(td)
            total += td["next", "reward"].item()
            if td["next", "done"].item():
                break
            td = step_mdp(td)
        returns.append(total)
        # An episode can take many minutes (the hopper's, the walker's): say how each went as it ends.
        print(f"{task}: episode {len(returns)}/{episodes}: return {total:.1f} "
              f"({time.perf_counter() - start:.0f} s so far)", file=sys.stderr, flush=True)
    return returns, (time.perf_counter() - start) / episodes


def _parse(argv: list[str]) -> tuple[int, list[str], bool]:
    """``(episodes, Hydra overrides, whether the command line chose the planner)``."""
    episodes, overrides, chosen = DEFAULT_EPISODES, [], False
    for arg in argv:
        if arg.startswith("episodes="):
            value = arg.split("=", 1)[1]
            if not value.isdigit() or int(value) < 1:
                raise ValueError(f"episodes must be a positive integer, got {value!r}")
            episodes = int(value)
        else:
            chosen |= arg.lstrip("+").startswith("planner=")
            overrides.append(arg if not arg.startswith("planner=") else "+" + arg)
    return episodes, overrides, chosen


def _compose(overrides: list[str], chosen: bool):
    """The training config plus a planner: the command line's, else the task file's ``task_planner.default``,
    else :data:`DEFAULT_PLANNER`."""
    with initialize_config_dir(str(config_dir()), version_base=None):
        if chosen:
            return compose("config", overrides)
        task_only = [o for o in overrides if not o.lstrip("+").startswith("planner.")]
        default = OmegaConf.select(compose("config", task_only), "task_planner.default", default=DEFAULT_PLANNER)
        return compose("config", [*overrides, f"+planner={default}"])


def planner_settings(cfg, overrides: list[str]) -> dict:
    """``conf/planner/NAME.yaml``, then the task file's ``task_planner.NAME``, then the command line's
    ``planner.KEY=...`` overrides, in rising precedence."""
    settings = OmegaConf.to_container(cfg.planner, resolve=True)
    name = get_class(settings["_target_"]).name  # "ilqg" or "mppi", the key of task_planner
    task = cfg.get("task_planner")
    from_task = (OmegaConf.to_container(task, resolve=True) if task else {}).get(name) or {}
    given = {o.split("=", 1)[0].split(".", 1)[1] for o in overrides if o.lstrip("+").startswith("planner.")}
    settings.update({k: v for k, v in from_task.items() if k not in given})
    return settings


def measure_planner(overrides: list[str], chosen: bool, episodes: int) -> dict:
    """Play ``episodes`` test episodes of the task in ``overrides`` with its planner.

    Args:
        overrides: Hydra overrides of the training config, ``+task=NAME`` among them (and ``+planner=NAME``
            when ``chosen``).
        chosen: whether ``overrides`` pick the planner; else the task's default does.
        episodes: number of episodes.

    Returns:
        ``{"task", "planner", "return_mean", "return_std", "episodes", "seconds_per_episode", "settings",
        "returns", "seed"}``.

    Raises:
        ValueError: the task has no cost (or is not a dm_control task); Hydra's errors for bad overrides.

    Example:
        >>> measure_planner(["+task=pendulum_swingup"], False, episodes=1)["planner"]  # doctest: +SKIP
        'ilqg'
    """
    cfg = _compose(overrides, chosen)
    settings = planner_settings(cfg, overrides)
    planner = instantiate(OmegaConf.create(settings))
    require_costs([cfg.task_name])
    check_cost(planner, COSTS[cfg.task_name])  # before the environment is built
    torch.set_num_threads(torch_threads(cfg.threads))
    seed_everything(cfg.seed)
    env = instantiate(cfg.env)(seed=cfg.seed + EVAL_SEED_OFFSET)
    try:
        returns, seconds = planner_returns(env, planner, cfg.task_name, episodes)
    except TypeError as err:  # not a dm_control environment
        raise ValueError(str(err)) from err
    finally:
        env.close()
    return {"task": cfg.task_name, "planner": planner.name, "return_mean": float(np.mean(returns)),
            "return_std": float(np.std(returns)), "episodes": episodes, "seconds_per_episode": round(seconds, 2),
            "settings": {k: v for k, v in settings.items() if k != "_target_"}, "returns": returns,
            "seed": int(cfg.seed)}


def measure_all(overrides: list[str], episodes: int, command: str, out: Path = DEFAULT_OUT,
                tasks: list[str] | None = None) -> dict:
    """Measure every task that has a cost (or ``tasks``), each with its own planner, into the document ``out``.

    The document is written after each task, so a stopped measurement keeps the tasks it finished; the
    entries of tasks not measured this time stay as they were. It is read again before each write, so
    measurements of different tasks can run side by side into one document. Each entry records its own
    command, date and software versions.

    Returns:
        ``{"tasks": {task: {...}}}``, each task's entry as :func:`measure_planner` gives it plus its
        ``command``, ``date`` and ``versions``.
    """
    require_costs(tasks or [])  # before any task is measured
    document = {"tasks": _written_entries(out)}  # an unreadable file fails here, before hours of planning
    for task in tasks or sorted(COSTS):
        entry = measure_planner([f"+task={task}", *overrides], False, episodes)
        entries = _written_entries(out)  # again: a measurement beside this one may have written since
        entries[task] = {**entry, "command": command, "date": datetime.date.today().isoformat(),
                         "versions": software_versions()}
        print(_report(entry), flush=True)
        document = {"tasks": dict(sorted(entries.items()))}
        out.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    return document


def _written_entries(out: Path) -> dict:
    """The task entries ``out`` holds now (none if it does not exist), tasks without a cost left out."""
    try:
        document = json.loads(out.read_text(encoding="utf-8")) if out.is_file() else {}
    except json.JSONDecodeError as err:
        raise ValueError(f"--out={out} is not a planner results file (not JSON); it is left as it is") from err
    return {t: e for t, e in document.get("tasks", {}).items() if t in COSTS}


def _report(result: dict) -> str:
    return (f"{result['task']}: {result['planner']} return over {result['episodes']} episodes: "
            f"{result['return_mean']:.1f} +- {result['return_std']:.1f} ({result['seconds_per_episode']:.1f} s "
            "per episode)")


def main(argv: list[str] | None = None) -> None:
    """Console entry point: ``python -m ddpg_trl.baselines.planner``."""
    argv = command_arguments(argv, __doc__)
    if argv is None:
        return
    try:
        if "--all" in argv:
            out = Path(next((a.split("=", 1)[1] for a in argv if a.startswith("--out=")), DEFAULT_OUT))
            only = next((a.split("=", 1)[1].split(",") for a in argv if a.startswith("--tasks=")), None)
            rest = [a for a in argv if a != "--all" and not a.startswith(("--out=", "--tasks="))]
            if any(a.lstrip("+").startswith(("task=", "planner=")) for a in rest):
                raise ValueError("--all measures every task with its own planner; drop +task= and planner=")
            episodes, overrides, _ = _parse(rest)
            command = shlex.join(["python", "-m", "ddpg_trl.baselines.planner", *argv])
            measure_all(overrides, episodes, command, out, only)
            print(f"wrote {out}")
            return
        episodes, overrides, chosen = _parse(argv)
        check_task_argument(overrides)
        result = measure_planner(overrides, chosen, episodes)
    except (ValueError, HydraException, OmegaConfBaseException) as err:
        sys.exit(f"error: {one_line_error(err)}")
    print(_report(result))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
