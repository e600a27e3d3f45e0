"""Bad input: one clear message, a non-zero exit, and no earlier run's files touched (docs/bad_input.md)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import torch

from tests.conftest import REPO, TINY, run_module


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two finished earlier runs, which no refused command may touch."""
    root = tmp_path_factory.mktemp("earlier")
    for task in ("pendulum", "cartpole_swingup"):
        proc = run_module("ddpg_trl.train", f"+task={task}", *TINY, f"hydra.run.dir={root / task}", cwd=root)
        assert proc.returncode == 0, proc.stderr[-3000:]
    return root


def _copy_run(runs: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(runs / "pendulum", tmp_path / "copy"))


def _truncated(runs, tmp_path):
    run = _copy_run(runs, tmp_path)
    latest = run / "checkpoints" / "latest.pt"
    data = latest.read_bytes()
    latest.unlink()  # a hard link: truncate a fresh file, not the frames_N.pt it points at
    latest.write_bytes(data[: len(data) // 2])
    return run


def _other_task(runs, tmp_path):
    run = _copy_run(runs, tmp_path)
    (run / "checkpoints" / "latest.pt").unlink()
    shutil.copy(runs / "cartpole_swingup" / "checkpoints" / "latest.pt", run / "checkpoints" / "latest.pt")
    return run


def _wrong_shape(runs, tmp_path):
    state = torch.load(runs / "pendulum" / "checkpoints" / "latest.pt", weights_only=True)
    state["config"]["network"]["hidden_sizes"] = [64, 64]  # the stored weights are 400-300
    torch.save(state, tmp_path / "reshaped.pt")
    return tmp_path / "reshaped.pt"


# (case, command, arguments; "{run}" is the earlier pendulum run, "{path}" what `prepare` made)
CASES = [
    ("no task", "train", [], None, ["no task was given", "cartpole_swingup", "halfcheetah"]),
    ("unknown task", "train", ["+task=cartpole_swingupp"], None,
     ["unknown task 'cartpole_swingupp'", "available tasks"]),
    ("unknown task in a sweep", "train", ["-m", "+task=pendulum,nope"], None, ["unknown task 'nope'"]),
    ("misspelt top-level key", "train", ["+task=pendulum", "total_frame=100"], None, ["total_frame"]),
    ("misspelt component key", "train", ["+task=pendulum", "exploration.sigmaa=0.3"], None, ["sigmaa"]),
    ("tau outside (0, 1]", "train", ["+task=pendulum", "target_update.tau=2"], None,
     ["target_update.tau must lie in (0, 1]"]),
    ("tau of zero", "train", ["+task=pendulum", "target_update.tau=0"], None, ["target_update.tau must lie"]),
    ("gamma outside [0, 1]", "train", ["+task=pendulum", "loss.gamma=-0.1"], None,
     ["loss.gamma must lie in [0, 1]"]),
    ("reward bounds the wrong way round", "train", ["+task=pendulum", "loss.reward_bounds=[1,0]"], None,
     ["loss.reward_bounds must be [low, high] with low < high"]),
    ("reward bounds without discount", "train", ["+task=pendulum", "loss.reward_bounds=[0,1]", "loss.gamma=1"],
     None, ["loss.reward_bounds bounds the targets by reward / (1 - gamma)"]),
    ("zero learning rate", "train", ["+task=pendulum", "optim.actor.lr=0"], None,
     ["optim.actor.lr must be positive"]),
    ("negative learning rate", "train", ["+task=pendulum", "optim.critic.lr=-1e-3"], None,
     ["optim.critic.lr must be positive"]),
    ("unknown target statistics", "train", ["+task=pendulum", "loss.target_statistics=train"], None,
     ["loss.target_statistics must be one of batch, running, got 'train'"]),
    ("unknown update order", "train", ["+task=pendulum", "learner.update_order=actor_first"], None,
     ["learner.update_order must be one of sequential, joint, got 'actor_first'"]),
    ("CUDA graphs on the CPU", "train", ["+task=pendulum", "learner.cudagraphs=true"], None,
     ["learner.cudagraphs=true records CUDA graphs: it needs device=cuda, got device=cpu"]),
    ("unknown compile mode", "train", ["+task=pendulum", "compile=maybe"], None,
     ["compile must be true, false or auto, got 'maybe'"]),
    ("negative checkpoint_keep", "train", ["+task=pendulum", "checkpoint_keep=-1"], None,
     ["checkpoint_keep must be >= 0"]),
    ("key that moved", "train", ["+task=pendulum", "trainer.update_order=joint"], None,
     ["trainer.update_order is now learner.update_order"]),
    ("learning-rate scale above one", "train", ["+task=pendulum", "optim.final_lr_scale=2"], None,
     ["optim.final_lr_scale must lie in [0, 1]"]),
    ("learner's learning-rate scale below zero", "train", ["+task=pendulum", "learner.final_lr_scale=-1"], None,
     ["learner.final_lr_scale must lie in [0, 1]"]),
    ("batch larger than the buffer", "train", ["+task=pendulum", "buffer.batch_size=2000",
                                               "buffer.storage.max_size=1000"], None,
     ["buffer.batch_size (2000) exceeds buffer.storage.max_size (1000)"]),
    ("total frames below the random frames", "train", ["+task=pendulum", "total_frames=100",
                                                       "init_random_frames=1000"], None,
     ["total_frames (100) is below init_random_frames (1000)"]),
    ("an experiment that is gone", "train", ["+task=cartpole_swingup", "experiment=modern_pixels"], None,
     ["experiment=modern_pixels is gone: the same setting is now experiment=modern obs=pixels"]),
    ("n-step returns below one step", "train", ["+task=pendulum", "n_steps=0"], None, ["n_steps must be >= 1"]),
    ("n-step returns with the frame buffer", "train", ["+task=cartpole_swingup", "obs=pixels", "n_steps=3"], None,
     ["n_steps=3 needs a buffer of whole transitions"]),
    ("no training env", "train", ["+task=pendulum", "collector.num_envs=0"], None,
     ["collector.num_envs must be >= 1, got 0"]),
    ("a batch that does not split over the envs", "train", ["+task=pendulum", "collector.num_envs=3"], None,
     ["collector.frames_per_batch (10) must be a multiple of collector.num_envs (3)"]),
    ("n-step returns over several envs", "train", ["+task=pendulum", "collector.num_envs=2", "n_steps=3"], None,
     ["n_steps=3 needs one env's steps in order"]),
    ("no collector worker", "train", ["+task=pendulum", "collector=distributed", "collector.num_collectors=0"], None,
     ["collector.num_collectors must be >= 1, got 0"]),
    ("a batch that does not split over the workers", "train",
     ["+task=pendulum", "collector=distributed", "collector.frames_per_batch=5"], None,
     ["collector.frames_per_batch (5) must be a multiple of collector.num_collectors x collector.num_envs (2)"]),
    ("n-step returns over several workers", "train", ["+task=pendulum", "collector=distributed", "n_steps=3"], None,
     ["n_steps=3 needs one env's steps in order; collector.num_collectors=2 interleaves several"]),
    ("no minibatch per draw", "train", ["+task=pendulum", "trainer.sample_ahead=0"], None,
     ["trainer.sample_ahead must be >= 1 (1: one draw per update), got 0"]),
    ("batch-norm momentum out of range", "train", ["+task=pendulum", "network.bn_momentum=0"], None,
     ["network.bn_momentum must lie in (0, 1], got 0"]),
    ("output batch norm without batch norm", "train",
     ["+task=pendulum", "network.batch_norm=false", "network.actor_output_norm=true"], None,
     ["network.actor_output_norm=true needs network.batch_norm=true"]),
    ("batch norm after the ReLU without batch norm", "train",
     ["+task=pendulum", "network.batch_norm=false", "network.bn_after_relu=true"], None,
     ["network.bn_after_relu=true needs network.batch_norm=true"]),
    ("batch norm and layer norm together", "train", ["+task=pendulum", "network.layer_norm=true"], None,
     ["network.batch_norm and network.layer_norm are exclusive"]),
    ("no hidden layer", "train", ["+task=pendulum", "network.hidden_sizes=[]"], None,
     ["network.hidden_sizes needs more than network.critic_action_layer=1 widths"]),
    ("zero-width layer", "train", ["+task=pendulum", "network.hidden_sizes=[400,0]"], None,
     ["network.hidden_sizes must be positive layer widths, got [400, 0]"]),
    ("negative noise scale", "train", ["+task=pendulum", "exploration.sigma=-1"], None,
     ["exploration.sigma must be >= 0 (a noise scale), got -1"]),
    ("negative Gaussian noise", "train", ["+task=pendulum", "experiment=modern", "exploration.std=-0.1"], None,
     ["exploration.std must be >= 0 (a noise scale), got -0.1"]),
    ("OU noise that never decays", "train", ["+task=pendulum", "exploration.theta=2.5"], None,
     ["exploration.theta must lie in [0, 2 / exploration.dt) = [0, 2)"]),
    ("run directory exists", "train", ["+task=pendulum", "hydra.run.dir={run}"], None,
     ["already holds a run", "resume="]),
    ("evaluate: no checkpoint given", "evaluate", [], None, ["no checkpoint given", "checkpoint=PATH"]),
    ("evaluate: checkpoint does not exist", "evaluate", ["checkpoint={path}"], lambda r, t: t / "missing.pt",
     ["no checkpoint found", "missing.pt"]),
    ("evaluate: corrupt checkpoint", "evaluate", ["checkpoint={path}"], _truncated,
     ["is corrupt or unreadable"]),
    ("evaluate: network shape mismatch", "evaluate", ["checkpoint={path}"], _wrong_shape,
     ["does not match the network"]),
    ("resume: checkpoint does not exist", "train", ["resume={path}"], lambda r, t: t / "nowhere",
     ["no checkpoint found", "nowhere"]),
    ("resume: corrupt checkpoint", "train", ["resume={path}"], _truncated, ["is corrupt or unreadable"]),
    ("resume: checkpoint from another task", "train", ["resume={path}"], _other_task,
     ["different task_name", "'cartpole_swingup' vs 'pendulum'"]),
    ("resume: changed hyperparameter", "train", ["resume={path}", "exploration.sigma=0.3"], _copy_run,
     ["'exploration.sigma' cannot change when a run resumes"]),
    ("resume: run already finished", "train", ["resume={path}"], _copy_run,
     ["already has 300 frames", "total_frames=N"]),
]


@pytest.mark.parametrize("case, command, args, prepare, words", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gets_one_message_and_touches_nothing(runs, tmp_path, case, command, args, prepare, words):
    path = prepare(runs, tmp_path) if prepare else None
    args = [a.format(run=runs / "pendulum", path=path) for a in args]
    before, prepared = _snapshot(runs), _snapshot(tmp_path)
    proc = run_module(f"ddpg_trl.{command}", *args, cwd=tmp_path)
    assert proc.returncode != 0
    for word in words:
        assert word in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) <= 8, proc.stderr
    assert _snapshot(runs) == before  # earlier runs untouched
    assert _snapshot(tmp_path) == prepared  # no run directory made, nothing prepared modified


NO_GPU = ("a GPU asked for where there is none", "train", ["+task=pendulum", "device=cuda"], None,
          ["device=cuda: torch sees no CUDA GPU on this machine"])


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA GPU is present: device=cuda is valid here")
def test_a_gpu_asked_for_where_there_is_none_gets_one_message(runs, tmp_path):
    test_bad_input_gets_one_message_and_touches_nothing(runs, tmp_path, *NO_GPU)


def test_every_case_is_in_the_docs_table():
    table = (REPO / "docs" / "bad_input.md").read_text()
    for case, _, _, _, words in [*CASES, NO_GPU]:
        assert f"| {case} |" in table, case
        assert words[0] in table, words[0]


@pytest.mark.parametrize("pictures", [["obs=pixels"], ["evaluator.video_every=1"]], ids=["pixels", "videos"])
def test_pixels_without_a_working_gl_backend_get_one_message_and_no_run_directory(runs, tmp_path, pictures):
    """The table's "pixels or videos with no working GL backend" row: MUJOCO_GL=osmesa on a machine without
    libOSMesa (skipped where OSMesa is installed, since it then works). Videos of a state run need GL
    as much as pixel observations do."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYTHONPATH": str(REPO),
           "DDPG_TRL_CACHE_DIR": str(tmp_path / "cache")}
    probe = subprocess.run([sys.executable, "-c", "import ddpg_trl.rendering as r, ddpg_trl; print(r.gl_backend_status())"],
                           env=env, capture_output=True, text=True)
    if "'backend': 'osmesa'" in probe.stdout:
        pytest.skip("OSMesa works on this machine")
    before = _snapshot(runs)
    workdir = tmp_path / "work"
    workdir.mkdir()
    proc = subprocess.run([sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", *pictures, *TINY],
                          cwd=workdir, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "MUJOCO_GL=osmesa cannot render here" in proc.stderr and "apt-get install libosmesa6" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) <= 8, proc.stderr
    assert _snapshot(runs) == before and not list(workdir.rglob("config.yaml"))
