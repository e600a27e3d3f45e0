"""Reference scores for the evaluation protocol: the uniform-random policy (normalised score 0).

The measured returns ship with the package in ``random_returns.json`` (produced by
``python -m ddpg_trl.baselines.random --all``, see ``docs/baselines.md``). This module only reads that
file, so importing it pulls in neither torch nor a simulator.

A normalised score puts the random policy at 0 and a reference planner at 1::

    score = (return - random) / (planner - random)

The planner's returns (``python -m ddpg_trl.baselines.planner --all``) ship in ``planner_returns.json`` for the
tasks it has a cost for; :func:`normalised_score` returns ``None`` unless a planner return is passed, and
reports show a normalised score where the task has both baselines and the raw return with
:func:`random_margin` (``return - random``) everywhere.
"""

from __future__ import annotations

import json
import math
import sys
from functools import lru_cache
from importlib import resources
from typing import Any

RANDOM_RETURNS_FILE = "random_returns.json"  # next to this module, shipped as package data
PLANNER_RETURNS_FILE = "planner_returns.json"  # written by python -m ddpg_trl.baselines.planner --all

# The paper's Table 1, normalised R_av from low-dimensional features ("state") and from pixels, under the name of
# the shipped task closest to each of the paper's own MuJoCo tasks (its reacher is taken as reacher_easy).
PAPER_NORMALISED = {
    "cartpole_swingup": {"state": 0.844, "pixels": 0.482},
    "cartpole_balance": {"state": 0.951, "pixels": 0.335},
    "pendulum_swingup": {"state": 0.946, "pixels": 0.663},
    "reacher_easy": {"state": 0.720, "pixels": 0.194},
    "cheetah_run": {"state": 0.903, "pixels": 0.457},
    "walker2d": {"state": 0.705, "pixels": 0.944},
    "hopper": {"state": 0.676, "pixels": 0.112},
}


def command_arguments(argv: list[str] | None, doc: str) -> list[str] | None:
    """A baseline command's arguments (``sys.argv[1:]`` when ``argv`` is None), or ``None`` after printing
    ``doc`` for ``-h``/``--help``.

    Example:
        >>> command_arguments(["+task=pendulum"], "usage")
        ['+task=pendulum']
    """
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(doc)
        return None
    return argv


def one_line_error(err: Exception) -> str:
    """Hydra's and OmegaConf's messages span lines and keep the reason in ``__cause__``: one line of both."""
    text = str(err).split("Config search path")[0]  # Hydra's search-path dump says nothing about the input
    parts = [" ".join(line.split()).rstrip(".") for line in text.splitlines() if line.strip()]
    if err.__cause__ is not None and str(err.__cause__).strip():
        parts.append(str(err.__cause__).strip().splitlines()[0].rstrip("."))
    return "; ".join(parts).replace(":; ", ": ")


@lru_cache(maxsize=1)
def random_baseline() -> dict[str, Any]:
    """The whole shipped baseline document: ``command``, ``date``, ``episodes``, ``seed``, ``tasks``.

    Example:
        >>> random_baseline()["tasks"]["pendulum"]["episodes"]  # doctest: +SKIP
        10
    """
    # importlib.resources finds the file in a source checkout, an editable install and a built wheel alike.
    text = resources.files(__name__).joinpath(RANDOM_RETURNS_FILE).read_text(encoding="utf-8")
    return json.loads(text)


def random_returns() -> dict[str, float]:
    """Mean undiscounted episode return of the uniform-random policy, per task.

    Returns:
        ``{task_name: return_mean}`` for every task measured in the shipped ``random_returns.json``.

    Example:
        >>> returns = random_returns()
        >>> sorted(returns)[:2]
        ['ball_in_cup_catch', 'cartpole_balance']
    """
    return {task: float(entry["return_mean"]) for task, entry in random_baseline()["tasks"].items()}


@lru_cache(maxsize=1)
def planner_baseline() -> dict[str, Any]:
    """The shipped planner document (``command``, ``date``, ``episodes``, ``versions``, ``tasks``), or ``{}``
    before one has been measured.

    Example:
        >>> planner_baseline()["tasks"]["cartpole_swingup"]["planner"]  # doctest: +SKIP
        'mppi'
    """
    resource = resources.files(__name__).joinpath(PLANNER_RETURNS_FILE)
    return json.loads(resource.read_text(encoding="utf-8")) if resource.is_file() else {}


def planner_returns() -> dict[str, float]:
    """Mean episode return of the planning baseline, per task that has one (``{}`` before any).

    Example:
        >>> sorted(planner_returns())[:1]  # doctest: +SKIP
        ['cartpole_balance']
    """
    return {task: float(entry["return_mean"]) for task, entry in planner_baseline().get("tasks", {}).items()}


def _random_mean(task: str) -> float:
    returns = random_returns()
    if task not in returns:
        raise KeyError(f"no random baseline for task {task!r}; measured tasks: {', '.join(sorted(returns))}")
    return returns[task]


def random_margin(task: str, value: float) -> float:
    """How far a return lies above the random policy's: ``value - random``.

    Args:
        task: a task name, as in ``+task=NAME``.
        value: an episode return (e.g. an evaluation's ``return_mean``) on that task.

    Raises:
        KeyError: the task has no measured random baseline.

    Example:
        >>> round(random_margin("pendulum", random_returns()["pendulum"] + 100.0), 6)
        100.0
    """
    return float(value) - _random_mean(task)


def normalised_score(task: str, value: float, planner: float | None = None) -> float | None:
    """The return on a scale where the random policy scores 0 and the planner 1.

    Args:
        task: a task name, as in ``+task=NAME``.
        value: an episode return on that task.
        planner: the reference planner's return on that task; ``None`` (no planner data) gives ``None``.

    Returns:
        ``(value - random) / (planner - random)``, or ``None`` when ``planner`` is ``None``.

    Raises:
        KeyError: the task has no measured random baseline.
        ValueError: ``planner`` equals the random return, so the scale is undefined.

    Example:
        >>> r = random_returns()["cartpole_swingup"]
        >>> round(normalised_score("cartpole_swingup", r + 50.0, planner=r + 100.0), 6)
        0.5
        >>> normalised_score("cartpole_swingup", 800.0) is None
        True
    """
    random = _random_mean(task)
    if planner is None:
        return None
    span = float(planner) - random
    if span == 0 or not math.isfinite(span):
        raise ValueError(f"planner return {planner!r} for task {task!r} gives no scale against the random "
                         f"return {random!r}")
    return (float(value) - random) / span


__all__ = ["PAPER_NORMALISED", "PLANNER_RETURNS_FILE", "RANDOM_RETURNS_FILE", "command_arguments",
           "normalised_score", "one_line_error", "planner_baseline", "planner_returns", "random_baseline",
           "random_margin", "random_returns"]
