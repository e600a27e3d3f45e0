"""The random-policy baseline: the measuring command on a real env, and the shipped data with its arithmetic."""

import json
import math

import pytest

from ddpg_trl.baselines import (
    normalised_score,
    random_baseline,
    random_margin,
    random_returns,
)
from ddpg_trl.config import available_tasks
from tests.conftest import run_module

MODULE = "ddpg_trl.baselines.random"


def _last_json(proc) -> dict:
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def pendulum_result(tmp_path_factory):
    return _last_json(run_module(MODULE, "+task=pendulum", "episodes=2", cwd=tmp_path_factory.mktemp("random")))


def test_command_prints_json_last(pendulum_result):
    result = pendulum_result
    assert set(result) == {"task", "return_mean", "return_std", "episodes", "seed"}
    assert result["task"] == "pendulum" and result["episodes"] == 2 and result["seed"] == 0
    # Pendulum-v1 rewards lie in [-16.3, 0] per step over 200 steps.
    assert math.isfinite(result["return_mean"]) and -2000 <= result["return_mean"] <= 0
    assert result["return_std"] >= 0


def test_same_seed_same_returns(pendulum_result, tmp_path):
    again = _last_json(run_module(MODULE, "+task=pendulum", "episodes=2", "seed=0", cwd=tmp_path))
    assert again["return_mean"] == pendulum_result["return_mean"]
    assert again["return_std"] == pendulum_result["return_std"]


def test_overrides_reach_the_env(tmp_path):
    # A 10-step cap passes through to the env factory, so the return is at most 10 steps' worth.
    result = _last_json(run_module(MODULE, "+task=cartpole_swingup", "episodes=1", "env.max_episode_steps=10",
                                   "seed=3", cwd=tmp_path))
    assert result["seed"] == 3 and 0 <= result["return_mean"] <= 10


@pytest.mark.parametrize("args, expected", [
    (["+task=nope"], "unknown task 'nope'"),
    ([], "no task was given"),
])
def test_bad_task_names_the_tasks(tmp_path, args, expected):
    proc = run_module(MODULE, *args, cwd=tmp_path)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert expected in proc.stderr and ", ".join(available_tasks()) in proc.stderr


@pytest.mark.parametrize("args, expected", [
    (["+task=pendulum", "episodes=0"], "episodes must be a positive integer"),
    (["+task=pendulum", "seed=abc"], "could not be converted to Integer"),
    (["--all", "+task=pendulum"], "drop the +task= override"),
])
def test_bad_arguments_one_line(tmp_path, args, expected):
    proc = run_module(MODULE, *args, cwd=tmp_path)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and expected in lines[0]


def test_shipped_data_covers_every_task():
    document = random_baseline()
    assert sorted(document["tasks"]) == available_tasks()
    assert document["command"].startswith("python -m ddpg_trl.baselines.random --all")
    for task, entry in document["tasks"].items():
        assert math.isfinite(entry["return_mean"]) and math.isfinite(entry["return_std"]), task
        assert entry["return_std"] >= 0 and entry["episodes"] == document["episodes"], task
    returns = random_returns()
    assert sorted(returns) == available_tasks() and all(math.isfinite(v) for v in returns.values())
    # dm_control rewards lie in [0, 1] per step over 1000 steps.
    assert 0 <= returns["cartpole_swingup"] <= 1000 and -2000 <= returns["pendulum"] <= 0


def test_score_arithmetic_on_shipped_data():
    random = random_returns()["cheetah_run"]
    assert random_margin("cheetah_run", random) == 0
    assert random_margin("cheetah_run", random + 250.0) == pytest.approx(250.0)
    assert normalised_score("cheetah_run", 500.0) is None  # no planner data
    assert normalised_score("cheetah_run", random, planner=random + 100.0) == 0
    assert normalised_score("cheetah_run", random + 100.0, planner=random + 100.0) == pytest.approx(1.0)
    assert normalised_score("cheetah_run", random + 25.0, planner=random + 100.0) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="no scale"):
        normalised_score("cheetah_run", 1.0, planner=random)
    with pytest.raises(KeyError, match="no random baseline for task 'nope'"):
        random_margin("nope", 1.0)


def test_shipped_planner_data_covers_the_reproduced_tasks_and_beats_random():
    from ddpg_trl.baselines import planner_baseline, planner_returns
    from ddpg_trl.baselines.costs import COSTS

    document = planner_baseline()
    # The paper's Table 1 tasks that the reproduction runs need their normaliser; other tasks with a cost
    # join the file when measured.
    reproduced = {"cartpole_swingup", "cartpole_balance", "pendulum_swingup", "reacher_easy", "cheetah_run"}
    assert reproduced <= set(document["tasks"]) <= set(COSTS)
    random = random_returns()
    for task, entry in document["tasks"].items():
        assert entry["command"].startswith("python -m ddpg_trl.baselines.planner --all"), task
        assert entry["versions"]["mujoco"] and entry["date"], task
        assert entry["planner"] in ("ilqg", "mppi") and entry["task"] == task, task
        assert len(entry["returns"]) == entry["episodes"] and entry["seconds_per_episode"] > 0, task
        # The normaliser must stand well above the random policy, or scores against it mean little.
        assert planner_returns()[task] > random[task] + 300, task
