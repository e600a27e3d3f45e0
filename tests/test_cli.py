"""The command line as a user runs it: `python -m ddpg_trl.train` and `python -m ddpg_trl.evaluate`."""

import json
import os

import pytest
import torch

from ddpg_trl.config import AUTO_THREADS_MAX
from ddpg_trl.metrics import read_metrics
from ddpg_trl.versions import read_versions
from tests.conftest import TINY, needs_ray, run_module


def _train(tmp_path, *args, name="run", env=None):
    run_dir = tmp_path / name
    proc = run_module("ddpg_trl.train", *TINY, *args, f"hydra.run.dir={run_dir}", cwd=tmp_path, env=env)
    return proc, run_dir


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("cli")
    proc, run_dir = _train(tmp_path, "+task=pendulum")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run_dir


def test_train_writes_config_metrics_and_checkpoints(trained_run):
    config = (trained_run / "config.yaml").read_text()
    assert "task_name: pendulum" in config and "${" not in config  # resolved
    rows = read_metrics(trained_run)
    assert all("frames" in r for r in rows)
    keys = set().union(*rows)
    assert {"eval/return_mean", "eval/return_std", "loss/critic", "loss/actor", "time/fps",
            "train/episode_return"} <= keys
    assert rows[-1]["frames"] == 300
    ckpts = trained_run / "checkpoints"
    assert (ckpts / "latest.pt").is_file() and (ckpts / "frames_000000300.pt").is_file()
    assert (ckpts / "frames_000000200.pt").is_file()  # checkpoint_every=200
    state = torch.load(ckpts / "latest.pt", weights_only=True)
    assert state["counters"]["frames"] == 300
    assert {"actor", "critic", "loss", "actor_optimizer", "critic_optimizer"} <= set(state["learner"])
    assert any(k.startswith("target_actor_network_params") for k in state["learner"]["loss"])


def test_evaluate_prints_return_mean_and_std_as_json(trained_run, tmp_path):
    proc = run_module("ddpg_trl.evaluate", f"checkpoint={trained_run}", "episodes=3", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["episodes"] == 3 and result["return_std"] >= 0
    assert -2000 < result["return_mean"] <= 0  # Pendulum-v1 returns over 200 steps
    again = json.loads(run_module("ddpg_trl.evaluate", f"checkpoint={trained_run}", "episodes=3",
                                  cwd=tmp_path).stdout.strip().splitlines()[-1])
    assert again["return_mean"] == result["return_mean"]  # deterministic


@pytest.mark.parametrize("logger, produced", [("csv", "logs/scalars/eval/return_mean.csv"),
                                              ("tensorboard", "tensorboard"),
                                              ("wandb", "wandb"),
                                              ("none", None)])
def test_logger_backends(tmp_path, logger, produced):
    proc, run_dir = _train(tmp_path, "+task=pendulum", f"logger={logger}", "total_frames=200",
                           "checkpoint_every=1000")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "eval/return_mean" in (run_dir / "metrics.jsonl").read_text()
    if produced:
        assert (run_dir / produced).exists(), sorted(p.name for p in run_dir.rglob("*"))[:40]


def test_dm_control_task_runs_end_to_end(tmp_path):
    # without OMP_NUM_THREADS (which the tests set to 1), as a user's shell usually is
    proc, run_dir = _train(tmp_path, "+task=cartpole_swingup", "eval_every=300", env={"OMP_NUM_THREADS": None})
    assert proc.returncode == 0, proc.stderr[-3000:]
    # a run alone, at threads=auto: every core (up to AUTO_THREADS_MAX), recorded with the run's versions
    cores = len(os.sched_getaffinity(0))
    assert read_versions(run_dir)[0]["versions"]["torch_threads"] == min(cores, AUTO_THREADS_MAX)
    evals = [r for r in read_metrics(run_dir) if "eval/return_mean" in r]
    assert [r["frames"] for r in evals] == [0, 300]
    assert all(0 <= r["eval/return_mean"] <= 1000 for r in evals)


@pytest.mark.parametrize("launcher, banner", [
    # The default: joblib, one job per core at threads=1.
    (None, f"Joblib.Parallel(n_jobs={len(os.sched_getaffinity(0))}"),
    ("submitit_local", "Submitit 'local' sweep"),
    # A local Ray started by the launcher, with as many CPUs as this process may use.
    pytest.param("ray", f"'num_cpus': {len(os.sched_getaffinity(0))}", marks=needs_ray),
])
def test_multirun_sweep_gives_each_run_its_directory(tmp_path, launcher, banner):
    choice = [f"hydra/launcher={launcher}"] if launcher else []
    proc = run_module("ddpg_trl.train", "-m", "+task=pendulum", "seed=0,1", *TINY, *choice,
                      f"hydra.sweep.dir={tmp_path / 'sweep'}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert banner in proc.stdout + proc.stderr
    runs = sorted(p.parent.name for p in (tmp_path / "sweep").glob("*/metrics.jsonl"))
    assert runs == ["pendulum_seed0_0", "pendulum_seed1_1"]
    seeds = [json.loads(line)["frames"] for line in (tmp_path / "sweep" / runs[1] / "metrics.jsonl").open()]
    assert seeds[-1] == 300  # each job ran to the end
    # threads=auto: one torch thread per job, as the launcher runs a job per core
    assert [read_versions(tmp_path / "sweep" / run)[0]["versions"]["torch_threads"] for run in runs] == [1, 1]


def test_the_progress_bar_ends_on_the_final_evaluation(tmp_path):
    # total_frames is no multiple of eval_every: the last evaluation comes after the loop, past every log event
    args = [a for a in TINY if not a.startswith(("progress", "total_frames"))]
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *args, "total_frames=250", "progress=true",
                      "logger=none", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    final = read_metrics(tmp_path / "run")[-1]
    assert final["frames"] == 250 and "eval/return_mean" in final
    last_bar = proc.stderr.replace("\r", "\n").strip().splitlines()
    last_bar = [line for line in last_bar if "eval_return=" in line][-1]
    assert f"eval_return={final['eval/return_mean']:.1f}" in last_bar
