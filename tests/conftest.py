"""Shared helpers: compose the real Hydra config, build real components, run the real CLI."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from typing import Optional

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.pop("WANDB_API_KEY", None)
# pytest-xdist runs a test per core: threads=auto (which follows OMP_NUM_THREADS) gives each of its runs, in this
# process and the CLI runs it starts, one torch thread, so they neither oversubscribe the cores nor depend on
# the machine's count. Tests of threads=auto itself unset it.
os.environ["OMP_NUM_THREADS"] = "1"

REPO = Path(__file__).resolve().parent.parent
# Ray's tests (collectors and Hydra's launcher, both from the ray extra, which the test extra installs).
needs_ray = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None or importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
    reason="Ray or Hydra's Ray launcher is not installed (pip install -e '.[ray]')")


def load_benchmark(name: str):
    """The module of ``benchmarks/NAME.py`` (benchmark scripts are files, not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# Tiny budgets shared by CLI runs: a few seconds each.
TINY = ["total_frames=300", "init_random_frames=100", "eval_every=200", "eval_episodes=1",
        "checkpoint_every=200", "progress=false", "buffer.batch_size=16", "trainer.log_every=100"]


def compose_config(overrides: list[str], run_dir: Path | str = "/tmp/ddpg_trl_test_run"):
    """Compose ``conf/config.yaml`` with ``overrides``, as the CLI does."""
    from hydra import compose, initialize_config_dir

    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        return compose("config", [*overrides, f"run_dir={run_dir}"])


def run_module(module: str, *args: str, cwd: Path, timeout: float = 300,
               env: Optional[dict] = None) -> subprocess.CompletedProcess:
    """Run ``python -m module args`` in ``cwd`` (the test's own directory) and capture its output.

    ``env`` adds variables to the run's environment or, with a value of None, removes them from it.
    """
    env = {**os.environ, **(env or {}),
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    env = {key: value for key, value in env.items() if value is not None}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(autouse=True)
def _seed_and_threads():
    torch.manual_seed(0)
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def cartpole_env():
    from ddpg_trl.envs import make_dmcontrol_env

    return make_dmcontrol_env("cartpole", "swingup", seed=0)


def build(tmp_path: Path, *overrides: str, task: str = "cartpole_swingup"):
    """A real trainer for ``task`` with a small buffer, no logger backend and no progress bar."""
    from ddpg_trl.builder import build_trainer

    cfg = compose_config([f"+task={task}", "logger=none", "progress=false", "buffer.storage.max_size=5000",
                          *overrides], run_dir=tmp_path / "run")
    return build_trainer(cfg)


def fill(trainer, frames: int = 500):
    """Put ``frames`` random transitions in the trainer's buffer; return one sampled batch."""
    env = trainer.evaluator.env
    trainer.buffer.extend(env.rollout(frames, break_when_any_done=False))
    return trainer.buffer.sample()


def update(learner, batch) -> dict[str, float]:
    """One ``learner.update(batch)``, its figures read back as floats (as the loop reads them)."""
    return {name: values[0] for name, values in learner.read([learner.update(batch)]).items()}
