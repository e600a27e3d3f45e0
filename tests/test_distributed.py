"""Collection spread over worker processes: TorchRL's Ray and torch.distributed collectors, two local workers."""

from __future__ import annotations

import torch

from tests.conftest import build, needs_ray
from tests.test_run_state import train_and_resume_with_a_new_episode


@needs_ray
def test_a_ray_collector_trains_checkpoints_and_resumes(tmp_path):
    def check(state):
        assert state["counters"]["replay_written"] == 300  # both workers' batches all reached the replay
        assert len(state["collector"]) == 2  # a state per worker

    train_and_resume_with_a_new_episode(tmp_path, "collector=distributed", check_checkpoint=check)


def test_a_torch_distributed_collector_trains_checkpoints_and_resumes(tmp_path):
    def check(state):
        assert state["counters"]["replay_written"] == 300
        assert state["collector"] is None  # TorchRL keeps no state for it: the resume starts new episodes

    train_and_resume_with_a_new_episode(tmp_path, "collector=distributed_torch", check_checkpoint=check)


@needs_ray
def test_ray_workers_step_their_own_envs_and_act_with_the_weights_the_trainer_sends(tmp_path):
    trainer = build(tmp_path, "collector=distributed", "init_random_frames=0", "exploration.sigma=0")
    final = [m for m in trainer.learner.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    trainer.collector.update_policy_weights_()
    batches = iter(trainer.collector)
    before = next(batches)
    assert before.shape == (2, 5)  # a synchronous batch: five steps of each worker
    first = before["observation"][:, 0]
    assert not torch.equal(first[0], first[1])  # seeds seed and seed + 1: two different episodes
    with torch.no_grad():  # the actor now says tanh(2) wherever it is
        final.weight.zero_()
        final.bias.fill_(2.0)
    trainer.collector.update_policy_weights_()
    after = next(batches)["action"]
    trainer.collector.shutdown()
    target = torch.tanh(torch.tensor(2.0))
    assert not torch.allclose(before["action"], target.expand_as(before["action"]))
    assert torch.allclose(after, target.expand_as(after), atol=1e-6)
