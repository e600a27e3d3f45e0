"""`benchmarks/bn_statistics_probe.py`: test returns under re-drawn batch-norm statistics, weights fixed."""

import torch
from torch import nn

from tests.conftest import build, fill, load_benchmark


def _weights(module):
    return {k: v.clone() for k, v in module.named_parameters()}


def test_precise_statistics_are_the_states_average_and_leave_the_weights(tmp_path):
    probe = load_benchmark("bn_statistics_probe")
    actor = build(tmp_path).learner.actor
    observations = torch.randn(4000, 5) * 3.0 + 5.0  # cartpole's 5 observation entries, far from N(0, 1)
    before = _weights(actor)
    probe.redraw_statistics(actor, observations, batches=100, batch_size=64, generator=torch.Generator().manual_seed(0),
                            momentum=None)
    first = probe.batch_norms(actor)[0]  # the input's: it sees the states themselves
    assert torch.allclose(first.running_mean, observations.mean(0), atol=0.2)
    assert torch.allclose(first.running_var, observations.var(0), rtol=0.1)
    assert all(torch.equal(v, before[k]) for k, v in actor.named_parameters())
    assert not actor.training and all(m.momentum == 0.1 for m in probe.batch_norms(actor))  # put back


def test_a_draw_at_the_runs_momentum_moves_the_statistics_part_of_the_way():
    probe = load_benchmark("bn_statistics_probe")
    from tensordict.nn import TensorDictModule

    actor = TensorDictModule(nn.BatchNorm1d(2), in_keys=["observation"], out_keys=["action"]).eval()
    observations = torch.full((100, 2), 4.0)
    probe.redraw_statistics(actor, observations, batches=10, batch_size=8, generator=torch.Generator(),
                            momentum=0.1)
    # ten passes at 0.1 from a mean of 0 towards 4: 4 * (1 - 0.9 ** 10)
    assert torch.allclose(actor.module.running_mean, torch.full((2,), 4 * (1 - 0.9 ** 10)))


def test_the_probe_reads_a_runs_replay_and_leaves_its_files(tmp_path):
    """On a real checkpoint: the replay comes from the journal up to the checkpoint's writes, later chunks stay
    on disk, and the checkpoint's own statistics give the return a plain evaluation of that actor gives."""
    probe = load_benchmark("bn_statistics_probe")
    trainer = build(tmp_path, "eval_episodes=1")
    fill(trainer, 300)
    trainer.frames = 300
    checkpoint = trainer.save()
    fill(trainer, 200)
    trainer.run_state.journal.save(trainer.buffer)  # a chunk past the checkpoint, as a run that went on leaves
    files = sorted(p.name for p in (tmp_path / "run").rglob("*") if p.is_file())

    observations = probe.replay_observations(tmp_path / "run", 300)
    assert torch.equal(observations, trainer.buffer.storage.get(torch.arange(300))["observation"])
    row = probe.probe(checkpoint, episodes=1, draws=2, batches=10, precise_batches=20, seed=0)
    assert sorted(p.name for p in (tmp_path / "run").rglob("*") if p.is_file()) == files
    assert row["frames"] == 300 and len(row["redrawn_returns"]) == 2
    assert row["own_return"] == probe_own_return(trainer, seed=0)


def probe_own_return(trainer, seed: int) -> float:
    """The trainer's actor, as the checkpoint holds it, on one test episode from the probe's start."""
    from ddpg_trl.evaluation import run_test_episodes

    env = trainer.evaluator.env
    env.set_seed(seed)
    actor = trainer.learner.actor.eval()
    return round(run_test_episodes(env, actor, 1)[0]["next", "reward"].sum().item(), 1)
