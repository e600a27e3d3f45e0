"""Faults during training: divergence stops the run cleanly; an unstable simulation only ends an episode."""

import numpy as np
import pytest

from ddpg_trl.checkpoint import load_checkpoint
from ddpg_trl.learner import NonFiniteError
from ddpg_trl.metrics import read_metrics
from tests.conftest import build, fill, run_module


# A learning rate of 1e30 blows the critic up at its first step. The sequential update then takes the actor's
# loss through that critic within the same update; the joint one meets it in the next update's critic loss.
@pytest.mark.parametrize("order, first_bad", [("sequential", "loss/actor is nan at update 1 "),
                                              ("joint", "loss/critic is nan at update 2 ")])
def test_a_diverging_run_stops_naming_the_loss_and_keeps_the_last_good_checkpoint(tmp_path, order, first_bad):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=pendulum", "total_frames=300", "init_random_frames=100",
                      "checkpoint_every=50", "eval_every=1000", "eval_episodes=1", "progress=false",
                      "buffer.batch_size=16", "logger=none", "optim.critic.lr=1e30", "optim.actor.lr=1e30",
                      f"learner.update_order={order}", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 1
    assert f"training diverged: {first_bad}(frame 100)" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert load_checkpoint(run_dir)["counters"]["frames"] == 50  # written before learning began


def test_physics_error_ends_the_episode_and_is_counted(tmp_path):
    trainer = build(tmp_path, "total_frames=40", "init_random_frames=40", "eval_every=1000", "eval_episodes=1",
                    "checkpoint_every=1000", "collector.frames_per_batch=20", "trainer.log_every=20")
    trainer.collector.env.base_env._env.physics.data.qvel[:] = np.nan  # the next step diverges
    trainer.train()
    rows = read_metrics(tmp_path / "run")
    assert [r["train/physics_errors"] for r in rows if "train/physics_errors" in r] == [1, 1]
    assert any("train/episode_return" in r for r in rows)  # the broken episode ended; training went on
    assert trainer.frames == 40


def test_the_learner_reads_a_run_of_updates_and_names_the_first_that_is_not_finite(tmp_path):
    trainer = build(tmp_path, "experiment=modern", "network.hidden_sizes=[32,32]", task="pendulum")
    learner, batch = trainer.learner, fill(trainer)
    learner.set_frames(700)
    stats = [learner.update(batch.clone()) for _ in range(3)]
    values = learner.read(stats)
    assert all(len(v) == 3 and all(np.isfinite(v)) for v in values.values())
    stats[1]["loss/actor"] = stats[1]["loss/actor"] * float("inf")
    stats[2]["loss/critic"] = stats[2]["loss/critic"] * float("nan")
    with pytest.raises(NonFiniteError, match=r"loss/actor is (inf|-inf) at update 2 \(frame 700\)"):
        learner.read(stats)
