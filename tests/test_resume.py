"""Runs that survive: a killed or signalled run, resumed, is the run that would have happened."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from ddpg_trl.checkpoint import load_checkpoint, save_checkpoint
from ddpg_trl.metrics import read_metrics
from tests.conftest import REPO, build, run_module

# Paper preset (batch norm, OU noise) on small networks; 1000-step episodes, so checkpoints at 800 and
# 1600 fall inside episodes and the simulator state has to travel with them.
# threads=1: threads=auto gives a run alone every core and a sweep's job one, and the paper preset's numbers
# depend on the count; the runs compared here include both kinds.
ARGS = ["+task=cartpole_swingup", "total_frames=2400", "init_random_frames=300", "eval_every=800",
        "eval_episodes=1", "checkpoint_every=800", "progress=false", "buffer.batch_size=16",
        "trainer.log_every=200", "network.hidden_sizes=[32,32]", "logger=none", "buffer.storage.max_size=1000",
        "threads=1"]


def _comparable(run_dir: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "time/fps"} for row in read_metrics(run_dir)]


def _start(run_dir: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, "-m", "ddpg_trl.train", *ARGS, *extra, f"hydra.run.dir={run_dir}"],
                            cwd=run_dir.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_until(proc: subprocess.Popen, ready, timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.05)


def _frames_logged(run_dir: Path) -> int:
    path = run_dir / "metrics.jsonl"
    return read_metrics(path)[-1]["frames"] if path.is_file() and path.stat().st_size else 0


def _resume(run_dir: Path) -> None:
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", cwd=run_dir.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resuming" in proc.stdout


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("resume") / "full"
    proc = _start(run_dir)
    assert proc.wait(300) == 0, proc.communicate()[1][-3000:]
    return _comparable(run_dir)


@pytest.mark.parametrize("kill_when", ["at_checkpoint", "between_checkpoints"])
def test_sigkilled_run_resumes_to_the_same_metrics(tmp_path, uninterrupted, kill_when):
    run_dir = tmp_path / "run"
    proc = _start(run_dir)
    if kill_when == "at_checkpoint":
        _wait_until(proc, lambda: (run_dir / "checkpoints" / "frames_000000800.pt").exists())
    else:
        _wait_until(proc, lambda: _frames_logged(run_dir) >= 1200)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _resume(run_dir)
    assert _comparable(run_dir) == uninterrupted  # bitwise: every loss, Q value and return


def test_sigterm_checkpoints_mid_episode_and_resumes_exactly(tmp_path, uninterrupted):
    run_dir = tmp_path / "run"
    proc = _start(run_dir, "buffer=memmap")
    _wait_until(proc, lambda: _frames_logged(run_dir) >= 1000)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM
    assert "SIGTERM" in stderr and f"resume={run_dir}" in stderr
    stopped_at = load_checkpoint(run_dir)["counters"]["frames"]
    assert 1000 <= stopped_at < 2400 and stopped_at % 800 != 0  # a checkpoint of its own, mid-episode
    _resume(run_dir)
    assert _comparable(run_dir) == uninterrupted


def test_n_step_run_resumes_exactly_with_the_returns_it_held_back(tmp_path):
    # SIGTERM lands mid-episode, with the last transitions still waiting for their 3-step returns.
    full = tmp_path / "full"
    assert _start(full, "n_steps=3", "total_frames=1600").wait(300) == 0
    run_dir = tmp_path / "run"
    proc = _start(run_dir, "n_steps=3", "total_frames=1600")
    _wait_until(proc, lambda: _frames_logged(run_dir) >= 1000)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM
    assert load_checkpoint(run_dir)["replay_pending"]["batch_size"] == [3]
    _resume(run_dir)
    assert _comparable(run_dir) == _comparable(full)


@pytest.mark.parametrize("plugin", ["loss=td3", "buffer=prioritized"])
def test_a_killed_plugin_run_resumes_to_the_same_metrics(tmp_path, plugin):
    # TD3's twins, their targets and the actor's delay phase; prioritized replay's priorities, which the
    # resumed buffer gets back after the journal has refilled it.
    full = tmp_path / "full"
    assert _start(full, plugin, "total_frames=1600").wait(300) == 0
    run_dir = tmp_path / "run"
    proc = _start(run_dir, plugin, "total_frames=1600")
    _wait_until(proc, lambda: _frames_logged(run_dir) >= 1000)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _resume(run_dir)
    assert _comparable(run_dir) == _comparable(full)


def test_a_finished_run_extends_with_total_frames(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start(run_dir, "total_frames=800")
    assert proc.wait(300) == 0
    refused = run_module("ddpg_trl.train", f"resume={run_dir}", cwd=tmp_path)
    assert refused.returncode != 0 and "total_frames=N with N > 800" in refused.stderr
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=1200", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert read_metrics(run_dir)[-1]["frames"] == 1200
    assert "total_frames: 1200" in (run_dir / "config.yaml").read_text()


def test_a_run_ending_on_a_checkpoint_boundary_writes_its_last_checkpoint_once(tmp_path):
    trainer = build(tmp_path, "total_frames=400", "init_random_frames=200", "collector.frames_per_batch=100",
                    "eval_every=400", "eval_episodes=1", "checkpoint_every=200", "buffer.batch_size=16")
    trainer.train()
    checkpoint = tmp_path / "run" / "checkpoints" / "frames_000000400.pt"
    written = checkpoint.stat()
    assert trainer.save() == checkpoint  # the loop's checkpoint at frame 400 is the final one
    assert (checkpoint.stat().st_ino, checkpoint.stat().st_mtime_ns) == (written.st_ino, written.st_mtime_ns)
    assert sorted(p.name for p in checkpoint.parent.glob("frames_*.pt")) == ["frames_000000200.pt",
                                                                            "frames_000000400.pt"]


_WRITER = """
import sys, torch
from ddpg_trl.checkpoint import save_checkpoint
big = torch.zeros(40_000_000)  # 160 MB: each write takes long enough to be killed inside it
for frames in range(1, 1000):
    save_checkpoint({"format": 2, "learner": {"actor": {"w": big}}, "config": {}, "counters": {"frames": frames}},
                    sys.argv[1], frames)
    print(frames, flush=True)
"""


def test_a_kill_inside_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path)], env=env, stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "1"  # one complete checkpoint exists
    _wait_until(proc, lambda: (tmp_path / "frames_000000002.pt.tmp").exists())  # the second one is being written
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = load_checkpoint(tmp_path)
    assert state["counters"]["frames"] in (1, 2)  # a whole checkpoint, never a partial one
    assert state["learner"]["actor"]["w"].numel() == 40_000_000


def test_checkpoint_files_are_renamed_into_place(tmp_path):
    save_checkpoint({"format": 2, "learner": {}, "config": {}, "counters": {"frames": 5}}, tmp_path, 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames_000000005.pt", "latest.pt"]
    assert os.path.samefile(tmp_path / "latest.pt", tmp_path / "frames_000000005.pt")
    assert torch.load(tmp_path / "latest.pt", weights_only=True)["counters"]["frames"] == 5


def test_resume_auto_continues_a_relaunched_job_and_skips_a_finished_one(tmp_path):
    run_dir = tmp_path / "run"
    args = [*ARGS, "resume=auto", f"hydra.run.dir={run_dir}"]
    first = run_module("ddpg_trl.train", *args, "total_frames=800", cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    again = run_module("ddpg_trl.train", *args, "total_frames=800", cwd=tmp_path)
    assert again.returncode == 0 and "nothing to do" in again.stdout
    other = run_module("ddpg_trl.train", *args, "total_frames=1200", "exploration.sigma=0.3", cwd=tmp_path)
    assert other.returncode != 0 and "exploration.sigma differs" in other.stderr
    longer = run_module("ddpg_trl.train", *args, "total_frames=1200", cwd=tmp_path)
    assert longer.returncode == 0 and "resuming" in longer.stdout, longer.stderr[-3000:]
    assert read_metrics(run_dir)[-1]["frames"] == 1200


def _as_if_older(run_dir: Path, *keys: str) -> None:
    """Remove dotted ``keys`` from the config in the run's latest checkpoint: a run made before they existed."""
    latest = run_dir / "checkpoints" / "latest.pt"
    state = load_checkpoint(latest)
    for key in keys:
        *parents, leaf = key.split(".")
        node = state["config"]
        for name in parents:
            node = node[name]
        del node[leaf]
    torch.save(state, latest)


def test_a_run_from_before_the_sequential_update_continues_with_the_joint_one(tmp_path):
    """The default update order changed; an older run resumes with the order it ran with."""
    run_dir = tmp_path / "run"
    first = run_module("ddpg_trl.train", *ARGS, "total_frames=800", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "update_order: sequential" in (run_dir / "config.yaml").read_text()
    _as_if_older(run_dir, "learner")  # the layout before the learner had its own node
    resumed = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=1200", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "update_order: joint" in (run_dir / "config.yaml").read_text()


# A task file that gains planner settings (keys training never reads), or a key added to the learner's node
# since the run was made (it takes today's default): neither stops an older run from continuing.
@pytest.mark.parametrize("missing", ["task_planner", "learner.cudagraphs"])
def test_resume_auto_continues_a_run_made_before_a_key_existed(tmp_path, missing):
    run_dir = tmp_path / "run"
    args = [*ARGS, "resume=auto", f"hydra.run.dir={run_dir}"]
    first = run_module("ddpg_trl.train", *args, "total_frames=800", cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    _as_if_older(run_dir, missing)
    longer = run_module("ddpg_trl.train", *args, "total_frames=1200", cwd=tmp_path)
    assert longer.returncode == 0 and "resuming" in longer.stdout, longer.stderr[-3000:]
    assert load_checkpoint(run_dir)["counters"]["frames"] == 1200


def _submitit_task_pid(folder: Path) -> int | None:
    """The process running the submitit job whose files are under ``folder``."""
    for proc in Path("/proc").iterdir():
        try:
            cmdline = (proc / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if "submitit.core._submit" in cmdline and str(folder) in cmdline:
            return int(proc.name)
    return None


def test_a_preempted_submitit_job_requeues_and_resumes_by_itself(tmp_path, uninterrupted):
    sweep = tmp_path / "sweep"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "ddpg_trl.train", "-m", "hydra/launcher=submitit_local", *ARGS,
                             "resume=auto", f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=job"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run_dir = sweep / "job"
    _wait_until(proc, lambda: _frames_logged(run_dir) >= 1000)
    os.kill(_submitit_task_pid(sweep / ".submitit"), signal.SIGUSR2)  # what SLURM sends before preempting
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-3000:]
    logs = "".join(p.read_text() for p in (sweep / ".submitit").rglob("*_log.out"))
    assert "preempted at frame" in logs and "resuming" in logs
    assert _comparable(run_dir) == uninterrupted


def test_ctrl_c_writes_a_checkpoint_and_exits_130(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start(run_dir)
    _wait_until(proc, lambda: _frames_logged(run_dir) >= 400)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "SIGINT received" in stderr and "Traceback" not in stderr
    assert load_checkpoint(run_dir)["counters"]["frames"] >= 400
