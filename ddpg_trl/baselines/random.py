"""Measure the uniform-random policy: ``python -m ddpg_trl.baselines.random +task=NAME [episodes=10] [seed=0]``.

The task's config is composed exactly as training composes it (``conf/config.yaml`` plus ``+task=NAME``
and any other overrides, e.g. ``env.max_episode_steps=200``), its environment is built by the same
factory with the evaluation seed (``seed + EVAL_SEED_OFFSET``, the env a trained policy is tested on),
and ``episodes`` full episodes are played with actions drawn uniformly from the action spec. It prints
the mean and std of the undiscounted episode return and, as its last line, one JSON object:
``{"task": ..., "return_mean": ..., "return_std": ..., "episodes": ..., "seed": ...}``.

``python -m ddpg_trl.baselines.random --all [episodes=10] [seed=0] [--out=PATH]`` measures every shipped
task and writes the package's ``random_returns.json`` (or ``PATH``).
"""

from __future__ import annotations

import datetime
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from hydra.utils import instantiate
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException
from torchrl.envs import EnvBase

from ddpg_trl.baselines import RANDOM_RETURNS_FILE, command_arguments, one_line_error
from ddpg_trl.builder import EVAL_SEED_OFFSET, seed_everything
from ddpg_trl.config import available_tasks, check_task_argument, config_dir, torch_threads
from ddpg_trl.versions import software_versions

DEFAULT_EPISODES = 10
MAX_STEPS = 100_000  # safety cap per episode, as in evaluation; episodes end at the env's time limit
DEFAULT_OUT = Path(__file__).resolve().parent / RANDOM_RETURNS_FILE


class UsageError(ValueError):
    """A bad command line; the message says what to pass instead."""


@torch.no_grad()
def random_policy_returns(env: EnvBase, episodes: int, max_steps: int = MAX_STEPS) -> list[float]:
    """Play ``episodes`` episodes of uniform random actions and return their undiscounted returns.

    Args:
        env: a TorchRL environment; actions come from ``env.action_spec.rand()`` (torch's global RNG).
        episodes: number of episodes.
        max_steps: safety cap on steps per episode.

    Example:
        >>> from ddpg_trl.envs import make_gym_env
        >>> returns = random_policy_returns(make_gym_env("Pendulum-v1", seed=0), episodes=2)
        >>> len(returns)
        2
    """
    returns = []
    for _ in range(episodes):
        # No policy: TorchRL's rollout samples every action uniformly from the action spec.
        rollout = env.rollout(max_steps, break_when_any_done=True)
        returns.append(rollout["next", "reward"].sum().item())
    return returns


def measure_random(cfg: DictConfig, episodes: int = DEFAULT_EPISODES) -> dict:
    """Random-policy episode returns on the environment of a composed training config.

    Args:
        cfg: a training config composed with ``+task=NAME`` (see ``conf/config.yaml``).
        episodes: number of episodes.

    Returns:
        ``{"task", "return_mean", "return_std", "episodes", "seed"}``.

    Example:
        >>> from hydra import compose, initialize_config_dir
        >>> with initialize_config_dir(str(config_dir()), version_base=None):
        ...     cfg = compose("config", ["+task=pendulum"])
        >>> measure_random(cfg, episodes=2)["episodes"]
        2
    """
    torch.set_num_threads(torch_threads(cfg.threads))
    seed_everything(cfg.seed)
    # The evaluation env's seed, so the random policy starts from the states a trained policy is tested on.
    env = instantiate(cfg.env)(seed=cfg.seed + EVAL_SEED_OFFSET)
    try:
        returns = random_policy_returns(env, episodes)
    finally:
        env.close()
    return {"task": cfg.task_name, "return_mean": float(np.mean(returns)), "return_std": float(np.std(returns)),
            "episodes": episodes, "seed": int(cfg.seed)}


def _compose(overrides: list[str]) -> DictConfig:
    with initialize_config_dir(str(config_dir()), version_base=None):
        return compose("config", overrides)


def _parse(argv: list[str]) -> tuple[bool, int, Path, list[str]]:
    """Split off this command's own arguments; the rest are Hydra overrides of the training config."""
    all_tasks, episodes, out, overrides = False, DEFAULT_EPISODES, DEFAULT_OUT, []
    for arg in argv:
        if arg == "--all":
            all_tasks = True
        elif arg.startswith("--out="):
            out = Path(arg.split("=", 1)[1])
        elif arg.startswith("episodes="):
            value = arg.split("=", 1)[1]
            if not value.isdigit() or int(value) < 1:
                raise UsageError(f"episodes must be a positive integer, got {value!r}")
            episodes = int(value)
        elif arg.startswith("--"):
            raise UsageError(f"unknown option {arg!r}; options: --all, --out=PATH (with --all)")
        else:
            overrides.append(arg)
    if all_tasks and any(a.lstrip("+~").startswith("task=") for a in overrides):
        raise UsageError("--all measures every task; drop the +task= override, or drop --all")
    if not all_tasks and out != DEFAULT_OUT:
        raise UsageError("--out only applies with --all")
    return all_tasks, episodes, out, overrides


def _report(result: dict) -> str:
    return (f"{result['task']}: random-policy return over {result['episodes']} episodes: "
            f"{result['return_mean']:.1f} +- {result['return_std']:.1f}")


def measure_all(overrides: list[str], episodes: int, command: str, out: Path = DEFAULT_OUT) -> dict:
    """Measure every task of ``available_tasks()`` and write the baseline document to ``out``.

    Args:
        overrides: Hydra overrides applied to every task's config (e.g. ``["seed=0"]``).
        episodes: episodes per task.
        command: the command line recorded in the document.
        out: where the JSON goes.

    Returns:
        The document: ``{"command", "date", "episodes", "seed", "versions", "tasks": {task: {...}}}``.

    Example:
        >>> measure_all(["seed=0"], 10, "python -m ddpg_trl.baselines.random --all")  # doctest: +SKIP
    """
    tasks, seed = {}, None
    for task in available_tasks():
        start = time.perf_counter()
        result = measure_random(_compose([f"+task={task}", *overrides]), episodes)
        seed = result["seed"]
        tasks[task] = {k: result[k] for k in ("return_mean", "return_std", "episodes")}
        print(f"{_report(result)} ({time.perf_counter() - start:.0f} s)", flush=True)
    document = {
        "command": command,
        "date": datetime.date.today().isoformat(),
        "episodes": episodes,
        "seed": seed,
        "versions": software_versions(),
        "tasks": tasks,
    }
    out.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    return document


def main(argv: list[str] | None = None) -> None:
    """Console entry point: ``python -m ddpg_trl.baselines.random``."""
    argv = command_arguments(argv, __doc__)
    if argv is None:
        return
    try:
        all_tasks, episodes, out, overrides = _parse(argv)
        if all_tasks:
            start = time.perf_counter()
            command = shlex.join(["python", "-m", "ddpg_trl.baselines.random", *argv])
            measure_all(overrides, episodes, command, out)
            print(f"wrote {out} ({time.perf_counter() - start:.0f} s)")
            return
        check_task_argument(overrides)  # exits with training's one-line message on a missing/unknown task
        result = measure_random(_compose(overrides), episodes)
    except (UsageError, HydraException, OmegaConfBaseException) as err:
        sys.exit(f"error: {one_line_error(err)}")
    print(_report(result))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
