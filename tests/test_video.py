"""Videos of evaluation episodes: mp4 files in the run directory and in wandb, without changing the run."""

import av
import numpy as np
import pytest

from ddpg_trl.metrics import read_metrics
from tests.conftest import TINY, run_module

SHORT = [*TINY, "env.max_episode_steps=40", "logger=none"]


def _decode(path):
    with av.open(str(path)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def _train(tmp_path, name, *args):
    run_dir = tmp_path / name
    proc = run_module("ddpg_trl.train", *SHORT, *args, f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run_dir


def test_every_kth_evaluation_is_recorded_and_recording_changes_nothing(tmp_path):
    plain = _train(tmp_path, "plain", "+task=cartpole_swingup")
    recorded = _train(tmp_path, "recorded", "+task=cartpole_swingup", "evaluator.video_every=2")
    # Evaluations at frames 0, 200, 300: the first and the third are recorded.
    assert sorted(p.name for p in (recorded / "videos").iterdir()) == ["eval_000000000.mp4", "eval_000000300.mp4"]
    frames = _decode(recorded / "videos" / "eval_000000300.mp4")
    assert len(frames) >= 35 and frames[0].shape == (128, 128, 3)
    assert np.std(frames[0]) > 5 and not np.array_equal(frames[0], frames[-1])  # a picture, and it moves
    evals = [[r for r in read_metrics(d) if "eval/return_mean" in r] for d in (plain, recorded)]
    assert evals[0] == evals[1]


def test_gymnasium_mujoco_episodes_are_recorded(tmp_path):
    run_dir = _train(tmp_path, "hopper", "+task=hopper", "evaluator.video_every=1", "eval_every=300")
    frames = _decode(run_dir / "videos" / "eval_000000000.mp4")
    assert frames and np.std(frames[0]) > 5


def test_videos_go_to_wandb(tmp_path):
    run_dir = _train(tmp_path, "wandb", "+task=cartpole_swingup", "evaluator.video_every=3", "logger=wandb")
    uploaded = list((run_dir / "wandb").rglob("media/videos/**/*.mp4"))
    assert uploaded, sorted(str(p.relative_to(run_dir)) for p in (run_dir / "wandb").rglob("*"))[:30]


def test_an_env_that_cannot_render_is_refused():
    from torchrl.envs import GymEnv

    from ddpg_trl.video import frame_recorder

    with pytest.raises(ValueError, match="cannot render"):
        frame_recorder(GymEnv("Pendulum-v1"), [])
