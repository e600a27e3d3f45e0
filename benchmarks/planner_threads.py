"""Seconds per planned step of the MPPI planner with its rollouts on 1 thread and on N threads.

Each measurement plans and executes ``--steps`` control steps of one task from the same start, after one
untimed step (the first allocates the rollout buffers). Thread counts take turns over ``--rounds`` rounds,
and the speed-up is the median of each round's ratio, so that a slow spell of the shared machine falls on
both sides of a ratio. Since every sample is rolled out whole on one thread, the plans, and so the executed
steps, are the same for every thread count; the benchmark checks this and reports it as ``same_actions``.

    python benchmarks/planner_threads.py [--task hopper_stand] [--threads 1 2] [--samples 256] [--steps 30]

Writes benchmarks/results/planner_threads.json.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result  # noqa: E402


def seconds_per_step(task: str, threads: int, samples: int, steps: int) -> tuple[float, list]:
    """Mean wall time of one planned and executed step, and the executed actions."""
    import ddpg_trl  # noqa: F401  (sets the rendering backend before dm_control loads)
    from dm_control import suite

    from ddpg_trl.baselines.planner import MPPIPlanner, make_cost

    domain, name = task.split("_", 1)
    env = suite.load(domain, name, task_kwargs={"random": 0})
    env.reset()
    planner = MPPIPlanner(samples=samples, threads=threads, seed=0)
    planner.reset(env.physics, make_cost(task, env.physics), env._n_sub_steps)
    actions = [planner.act(env.physics)]
    env.step(actions[0])
    start = time.perf_counter()
    for _ in range(steps):
        actions.append(planner.act(env.physics))
        env.step(actions[-1])
    return (time.perf_counter() - start) / steps, [a.tolist() for a in actions]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="hopper_stand")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()

    seconds = {t: [] for t in args.threads}
    actions = {}
    for _ in range(args.rounds):
        for threads in args.threads:
            took, actions[threads] = seconds_per_step(args.task, threads, args.samples, args.steps)
            seconds[threads].append(took)
    base = args.threads[0]
    write_result("planner_threads", {
        "task": args.task, "samples": args.samples, "steps": args.steps, "rounds": args.rounds,
        "seconds_per_step": {str(t): [round(s, 4) for s in v] for t, v in seconds.items()},
        "median_seconds_per_step": {str(t): round(statistics.median(v), 4) for t, v in seconds.items()},
        "speedup_vs_threads_" + str(base): {
            str(t): round(statistics.median(b / s for b, s in zip(seconds[base], v)), 2)
            for t, v in seconds.items() if t != base},
        "same_actions": all(actions[t] == actions[base] for t in args.threads),
    })


if __name__ == "__main__":
    main()
