"""Prioritized replay (``buffer=prioritized``): priorities from the critic's TD errors, importance weights in the
loss, and beta's schedule (exact resume with the priorities kept: tests/test_resume.py)."""

from __future__ import annotations

import pytest
import torch

from ddpg_trl.prioritized import AnnealedPrioritizedSampler
from tests.conftest import build, fill


def _priorities(sampler, index: torch.Tensor) -> torch.Tensor:
    """The stored priorities (|TD error| + eps) ** alpha of ``index``, read through the checkpoint form."""
    return sampler.state_dict()["sum_tree"][index]


@pytest.mark.parametrize("loss", [["loss=ddpg"], ["loss=td3", "loss.policy_noise=0.0"]], ids=["ddpg", "td3"])
def test_an_update_sets_the_sampled_priorities_to_the_td_errors(tmp_path, loss):
    # (TD3 without its target noise, so that the errors computed here and in the update agree.)
    trainer = build(tmp_path, "buffer=prioritized", *loss, "init_random_frames=0")
    fill(trainer)
    sampler, learner = trainer.buffer.sampler, trainer.learner
    (batch,) = trainer.sample_minibatches(1)
    index = batch["index"]
    before = _priorities(sampler, index)

    # The TD errors of this batch, by the loss itself on the networks as they are before the step.
    with torch.no_grad(), learner._modes.mode(True):
        critic_half = learner._critic_loss
        _, metadata = critic_half(batch.clone())
    squared = metadata["td_error"]
    expected_error = (squared.max(0).values if squared.dim() > 1 else squared).sqrt()

    learner.update(batch)
    torch.testing.assert_close(batch["td_error"], expected_error)
    trainer.buffer.update_tensordict_priority(batch)  # what the loop does after every update
    after = _priorities(sampler, index)
    unique = {int(i): k for k, i in enumerate(index)}  # a transition drawn twice keeps its last error
    keys = torch.tensor(list(unique.values()))
    torch.testing.assert_close(after[keys], (expected_error[keys] + sampler._eps) ** sampler.alpha)
    assert not torch.allclose(before, after)


def test_importance_weights_scale_each_transitions_share_of_the_critic_loss(tmp_path):
    """TorchRL's weighted mean: sum_i w_i delta_i^2 / sum_i w_i, so a transition drawn for its large error counts
    less by its weight, and weights that are all equal change nothing."""
    trainer = build(tmp_path, "buffer=prioritized", "network.batch_norm=false")
    batch = fill(trainer)
    loss = trainer.learner.loss
    assert "priority_weight" in batch.keys()  # the sampler's weights come with every batch
    uniform, metadata = loss.loss_value(batch.exclude("priority_weight"))
    squared = metadata["td_error"]
    torch.testing.assert_close(uniform, squared.mean())
    constant, _ = loss.loss_value(batch.clone().set("priority_weight", torch.full_like(squared, 0.3)))
    torch.testing.assert_close(constant, uniform)
    weights = torch.rand_like(squared)
    weighted, _ = loss.loss_value(batch.clone().set("priority_weight", weights))
    torch.testing.assert_close(weighted, (weights * squared).sum() / weights.sum())
    assert not torch.allclose(weighted, uniform)


def test_beta_anneals_with_the_frames_and_the_loop_tells_it(tmp_path):
    sampler = AnnealedPrioritizedSampler(100, alpha=0.6, beta=0.4, beta_end=1.0, annealing_frames=1000)
    for frames, beta in [(0, 0.4), (500, 0.7), (1000, 1.0), (5000, 1.0)]:
        sampler.set_frames(frames)
        assert sampler.beta == pytest.approx(beta)
    trainer = build(tmp_path, "buffer=prioritized", "total_frames=2000", "init_random_frames=100")
    fill(trainer)
    trainer.frames = 1000  # as if the loop had collected that many
    trainer._learn(10)
    assert trainer.buffer.sampler.beta == pytest.approx(0.4 + 0.6 * 1000 / 2000)
