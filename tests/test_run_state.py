"""The trainer split into learner, evaluator and run state: checkpoints kept, any collector, older runs, compile."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest
import torch

from ddpg_trl.checkpoint import load_checkpoint
from ddpg_trl.collector import STEP_KEY
from ddpg_trl.learner import GUARDED_CALLS, SkipGuardsAfterWarmup
from ddpg_trl.metrics import read_metrics
from tests.conftest import TINY, build, compose_config, fill, run_module, update

HERE = Path(__file__).resolve().parent


def test_checkpoint_keep_leaves_the_newest_checkpoints_and_the_run_still_resumes(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=pendulum", *TINY, "total_frames=1000", "checkpoint_keep=2",
                      "logger=none", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    files = sorted(p.name for p in (run_dir / "checkpoints").glob("frames_*.pt"))
    assert files == ["frames_000000800.pt", "frames_000001000.pt"]
    assert load_checkpoint(run_dir)["counters"]["frames"] == 1000  # latest.pt still points at the newest
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=1200", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in (run_dir / "checkpoints").glob("frames_*.pt")) == ["frames_000001000.pt",
                                                                                   "frames_000001200.pt"]


def train_and_resume_with_a_new_episode(tmp_path, *overrides: str, check_checkpoint=None) -> Path:
    """Train a tiny run with ``overrides`` (``check_checkpoint(state)`` then looks at its checkpoint), resume it
    to 500 frames, and check that the resume said it starts a new episode. Returns the run directory."""
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *TINY, "logger=none", *overrides,
                      f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if check_checkpoint is not None:
        check_checkpoint(load_checkpoint(run_dir))
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=500", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "cannot be restored mid-episode: a new episode starts" in proc.stdout
    assert read_metrics(run_dir)[-1]["frames"] == 500
    return run_dir


def test_torchrls_own_collector_trains_and_resumes_with_a_new_episode(tmp_path):
    """A collector the package does not ship, used through TorchRL's public API only: the run trains and
    checkpoints, and its resume says that the episode in progress could not be continued."""
    train_and_resume_with_a_new_episode(tmp_path, "collector._target_=torchrl.collectors.Collector")


def test_the_default_collector_resumes_mid_episode_without_a_note(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *TINY, "logger=none", f"hydra.run.dir={run_dir}",
                      cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    state = load_checkpoint(run_dir)
    assert state["collector"]["current_step"]["observation"].shape[-1] == 5  # the step the run stopped on
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=500", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "new episode" not in proc.stdout


def test_a_compiled_run_resumes_exactly(tmp_path):
    """What a long run gets by default (compile=auto compiles it): stopped and resumed, compile=true gives the
    uninterrupted run's numbers."""
    args = ["+task=cartpole_swingup", *TINY, "logger=none", "compile=true"]
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    for run_dir, frames in ((whole, 400), (parts, 200)):
        proc = run_module("ddpg_trl.train", *args, f"total_frames={frames}", f"hydra.run.dir={run_dir}", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
    proc = run_module("ddpg_trl.train", f"resume={parts}", "total_frames=400", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]

    def figures(run_dir):
        return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in read_metrics(run_dir)]

    assert any("loss/critic" in row for row in figures(whole))  # it learned, compiled, before and after the stop
    assert figures(parts) == figures(whole)


def test_a_run_checkpointed_by_the_previous_release_resumes(tmp_path):
    """``tests/data/format1_run`` was written by the release before the trainer split (the flat checkpoint
    layout, ``trainer.update_order`` in the trainer's node): it continues, its update count and replay intact."""
    run_dir = tmp_path / "format1_run"
    shutil.copytree(HERE / "data" / "format1_run", run_dir)
    shutil.copy(run_dir / "checkpoints" / "frames_000000400.pt", run_dir / "checkpoints" / "latest.pt")
    old = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=True)
    assert "actor" in old and "learner" not in old  # really the old layout
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=600", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resuming" in proc.stdout and "new episode" not in proc.stdout
    new = load_checkpoint(run_dir)
    assert new["counters"]["frames"] == 600
    assert new["learner"]["updates"] == old["counters"]["updates"] + 200  # one update per frame, continued
    assert new["counters"]["replay_written"] == 600
    assert "update_order: sequential" in (run_dir / "config.yaml").read_text()  # the order it was made with


def test_a_run_from_before_the_update_order_existed_resumes_with_the_joint_update(tmp_path):
    """The previous release's layout without ``trainer.update_order`` (runs made before the key existed, when
    the update was joint): the resume keeps the joint update, though other trainer keys move to the new
    ``learner`` node first."""
    run_dir = tmp_path / "format1_run"
    shutil.copytree(HERE / "data" / "format1_run", run_dir)
    state = torch.load(run_dir / "checkpoints" / "frames_000000400.pt", weights_only=True)
    del state["config"]["trainer"]["update_order"]
    assert "final_lr_scale" in state["config"]["trainer"]  # a key that moves to learner beside it
    torch.save(state, run_dir / "checkpoints" / "latest.pt")
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=600", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "update_order: joint" in (run_dir / "config.yaml").read_text()


def test_the_learner_updates_alone_and_its_state_round_trips(tmp_path):
    """The update needs nothing of the loop: a batch in, the networks and targets stepped, losses out; and a
    second learner given its state_dict makes the same next update."""
    first, second = build(tmp_path / "a"), build(tmp_path / "b")
    batch = fill(first)
    first.learner.update(batch.clone())
    saved = io.BytesIO()  # as a checkpoint does (an optimiser loaded from live state would share its moments)
    torch.save(first.learner.state_dict(), saved)
    saved.seek(0)
    second.learner.load_state_dict(torch.load(saved, weights_only=True))
    assert second.learner.updates == 1
    a, b = update(first.learner, batch.clone()), update(second.learner, batch.clone())
    assert a == b
    for p, q in zip(first.learner.loss.parameters(), second.learner.loss.parameters()):
        assert torch.equal(p, q)


@pytest.mark.parametrize("overrides", [["experiment=paper"], ["experiment=modern", "obs=pixels", "buffer.transform=null"]])
def test_a_batchs_minibatches_drawn_in_one_call_are_the_ones_drawn_one_at_a_time(tmp_path, overrides):
    """The loop draws a batch's minibatches together (trainer.sample_ahead): the same transitions, in the same
    order, as one draw per update, from the state buffer and the pixel frame buffer alike, so the learning
    curves do not change (a random augmentation of the batch draws its shifts in another order)."""
    trainer = build(tmp_path, *overrides, "buffer.batch_size=8")
    fill(trainer, frames=200)
    torch.manual_seed(3)
    together = trainer.sample_minibatches(3)
    torch.manual_seed(3)
    apart = [trainer.buffer.sample() for _ in range(3)]
    assert [b.batch_size for b in together] == [torch.Size([8])] * 3
    for a, b in zip(together, apart):
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        assert all(torch.equal(a.get(k), b.get(k)) for k in a.keys(True, True))


# The paper's pixel networks (conv layers with batch norm), small enough to compile in seconds
PIXEL_NETS = ["obs=pixels", "env.size=32", "network.channels=[8,8]", "network.strides=[2,2]",
              "network.hidden_sizes=[16,16]", "buffer.storage.max_size=1000"]


@pytest.mark.parametrize("task, overrides", [
    ("pendulum", ["experiment=modern", "network.hidden_sizes=[32,32]", "learner.update_order=sequential"]),
    ("pendulum", ["experiment=modern", "network.hidden_sizes=[32,32]", "learner.update_order=joint"]),
    # TD3's target policy noise: compiled random ops draw from torch's eager generator
    ("pendulum", ["experiment=td3", "network.hidden_sizes=[32,32]"]),
    # compile=auto compiles pixel runs too: conv layers with batch norm, from the frame buffer
    ("cartpole_swingup", PIXEL_NETS),
], ids=["sequential", "joint", "td3", "pixels"])
def test_a_compiled_learner_makes_the_eager_learners_updates(tmp_path, task, overrides):
    eager = build(tmp_path / "eager", *overrides, task=task)
    compiled = build(tmp_path / "compiled", *overrides, "learner.compile=true", task=task)
    saved = io.BytesIO()
    torch.save(eager.learner.state_dict(), saved)
    saved.seek(0)
    compiled.learner.load_state_dict(torch.load(saved, weights_only=True))
    batch = fill(eager)
    # Past the warm-up the compiled passes skip torch.compile's guards, except on a batch of another size:
    # the numbers stay the eager ones all along, the odd-sized batch's included.
    batches = [batch] * (GUARDED_CALLS + 2) + [batch[: len(batch) // 2], batch, batch]
    for i, b in enumerate(batches):
        torch.manual_seed(i)
        one = update(eager.learner, b.clone())
        torch.manual_seed(i)
        other = update(compiled.learner, b.clone())
        assert one == pytest.approx(other, rel=1e-3, abs=1e-5), f"update {i} (batch of {len(b)})"
    for net in ("actor", "critic"):
        for p, q in zip(getattr(eager.learner, net).parameters(), getattr(compiled.learner, net).parameters()):
            assert torch.allclose(p, q, atol=1e-4), net


def test_a_compiled_function_past_its_guard_warm_up_still_answers_inputs_it_was_not_made_for():
    """Skipping torch.compile's guards must not run a graph on inputs it was not made for: a batch of another
    size or with another entry (a layout not warmed up), or of another dtype (same layout: torch refuses to run
    it without its guards), is computed as the eager function computes it, before and after the warm-up."""
    from tensordict import TensorDict

    def f(td):
        return td["x"].sum(-1) * 2 + (td["y"].sum(-1) if "y" in td.keys() else 0)

    def batch(n=4, dtype=torch.float32, **more):
        return TensorDict({"x": torch.ones(n, 3, dtype=dtype), **more}, [n])

    step = SkipGuardsAfterWarmup(torch.compile(f, dynamic=False), warmup=2)
    inputs = [batch()] * 4 + [batch(2), batch(y=torch.ones(4, 3)), batch(dtype=torch.float64), batch()]
    for td in inputs:
        out = step(td)
        assert out.dtype == td["x"].dtype and torch.equal(out, f(td)), dict(td.items())
    # the first layout skipped the guards on its 3rd and 4th calls, then warmed up again after the float64 batch
    assert sorted(step.guarded_calls.values()) == [1, 1, 2]


def test_compile_auto_compiles_the_runs_that_learn_long_enough_to_repay_it():
    """compile=auto compiles the update and the acting policy of state runs with 50k frames of learning or
    more; true and false decide for any run."""
    def compiled(*overrides):
        cfg = compose_config(["+task=pendulum", *overrides])
        return cfg.learner.compile, cfg.collector.compile_policy

    assert compiled("total_frames=55000", "init_random_frames=5000") == (True, True)
    assert compiled("total_frames=54999", "init_random_frames=5000") == (False, False)
    assert compiled("total_frames=300", "compile=true") == (True, True)
    assert compiled("compile=false", "total_frames=60000") == (False, False)
    assert compiled("obs=pixels", "total_frames=60000") == (True, True)  # the paper's conv nets: faster compiled
    assert compiled("obs=pixels", "total_frames=300", "compile=true") == (True, True)
    assert compiled("experiment=modern", "total_frames=60000") == (True, True)  # faster compiled at two threads
    assert compiled("experiment=modern", "obs=pixels", "total_frames=60000") == (True, True)  # follows states
    assert compiled("experiment=td3", "total_frames=60000") == (True, True)  # faster compiled at two threads
    assert compiled("experiment=modern_plus", "total_frames=60000") == (True, True)  # LayerNorm: faster compiled


def test_a_run_made_before_compile_existed_continues_eager():
    """Today a long run compiles by default; one saved before the key existed resumes as it ran."""
    from omegaconf import OmegaConf

    from ddpg_trl.config import TrainConfig
    from ddpg_trl.train import upgrade_config

    cfg = compose_config(["+task=pendulum", "total_frames=600000"])
    assert cfg.learner.compile and cfg.collector.compile_policy
    saved = OmegaConf.to_container(cfg, resolve=False)
    del saved["compile"], saved["learner"]["compile"], saved["collector"]["compile_policy"]
    upgraded = OmegaConf.merge(OmegaConf.structured(TrainConfig), upgrade_config(saved))
    assert upgraded.learner.compile is False and not upgraded.collector.get("compile_policy", False)


@pytest.mark.parametrize("overrides, observed", [(["network.hidden_sizes=[32,32]"], "observation"),
                                                 (PIXEL_NETS, "pixels")], ids=["state", "pixels"])
def test_a_compiled_policy_acts_and_explores_as_the_eager_one(tmp_path, overrides, observed):
    """The compiled policy draws the eager policy's OU noise: same seed, same actions and noise state, up to
    float rounding (torch.compile's own random ops would draw other numbers)."""
    rollouts, noise = {}, {}
    for mode in ("false", "true"):
        trainer = build(tmp_path / mode, f"compile={mode}", "init_random_frames=0", "total_frames=40", *overrides)
        assert trainer.collector.compiled_policy == trainer.learner.compiled == (mode == "true")
        rollouts[mode] = torch.cat([batch.clone() for batch in trainer.collector])
        noise[mode] = trainer.collector.state_dict()[STEP_KEY]["_ou_prev_noise"]  # where the process stands
        trainer.collector.shutdown()
    eager, compiled = rollouts["false"], rollouts["true"]
    assert eager.batch_size == compiled.batch_size == torch.Size([40])
    assert noise["false"].abs().max() > 0.01 and torch.allclose(noise["false"], noise["true"], atol=1e-5)
    for key in ("action", ("next", observed)):
        assert torch.allclose(eager[key].float(), compiled[key].float(), atol=1e-5), key


def test_a_checkpoint_with_a_gpus_random_state_resumes_on_a_machine_without_one(tmp_path):
    """A run started on a GPU saves CUDA's generator too (TorchRL's GlobalRNGState); continued where there is
    no GPU, it goes on with a note instead of failing."""
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *TINY, "logger=none", f"hydra.run.dir={run_dir}",
                      cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    latest = run_dir / "checkpoints" / "latest.pt"
    state = load_checkpoint(latest)
    state["rng"]["torch_cuda"] = [torch.get_rng_state()]  # what a GPU's generator state looks like: bytes
    latest.unlink()  # a hard link to the last frames_*.pt: write a file of its own
    torch.save(state, latest)
    proc = run_module("ddpg_trl.train", f"resume={run_dir}", "total_frames=500", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "holds a GPU's random state and this machine has no GPU" in proc.stdout
    assert read_metrics(run_dir)[-1]["frames"] == 500


def test_several_envs_step_as_one_batch_each_with_its_own_seed(tmp_path):
    trainer = build(tmp_path, "collector.num_envs=2", "init_random_frames=0")
    batch = next(iter(trainer.collector))
    trainer.collector.shutdown()
    assert batch.shape == (2, 5)  # frames_per_batch=10 over two envs
    first = batch["observation"][:, 0]
    assert not torch.equal(first[0], first[1])  # seeds seed and seed + 1: two different episodes
    assert trainer.evaluator.env.batch_size == ()  # the test episodes still run one env


def test_several_envs_train_checkpoint_and_resume(tmp_path):
    def check(state):
        assert state["counters"]["replay_written"] == 300  # every env's every step went to the replay
        assert state["collector"]["current_step"]["observation"].shape == (2, 5)

    train_and_resume_with_a_new_episode(tmp_path, "collector.num_envs=2", check_checkpoint=check)


def test_an_async_collector_trains_checkpoints_and_resumes(tmp_path):
    def check(state):
        assert state["counters"]["replay_written"] == 300  # the worker's batches all reached the replay

    run_dir = train_and_resume_with_a_new_episode(tmp_path, "collector=async", check_checkpoint=check)
    assert read_metrics(run_dir)[-1]["eval/return_mean"] >= 0  # the final evaluation after the resume


def test_an_async_collector_acts_with_the_weights_the_trainer_sends(tmp_path):
    """The worker's policy is a copy: it takes the learner's weights when they are sent, not before."""
    trainer = build(tmp_path, "collector=async", "init_random_frames=0", "exploration.sigma=0")
    final = [m for m in trainer.learner.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    batches = iter(trainer.collector)
    before = next(batches)["action"]
    with torch.no_grad():  # the actor now says tanh(2) wherever it is
        final.weight.zero_()
        final.bias.fill_(2.0)
    trainer.collector.update_policy_weights_()
    after = [next(batches)["action"] for _ in range(3)][-1]  # batches already under way used the old weights
    trainer.collector.shutdown()
    target = torch.tanh(torch.tensor(2.0))
    assert not torch.allclose(before, target.expand_as(before))
    assert torch.allclose(after, target.expand_as(after), atol=1e-6)


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not torch.cuda.is_available(), reason="recording a CUDA graph needs a CUDA device"))])
def test_a_cuda_graph_learner_makes_the_eager_learners_updates_and_follows_the_schedule(tmp_path, device):
    """``learner.cudagraphs``: past the warm-up the update is a replayed graph (on a GPU; on the CPU the
    wrapper passes through), and its learning rates, now tensors it reads, still fall with the schedule."""
    from ddpg_trl.learner import CUDAGRAPH_WARMUP, DDPGLearner

    settings = ("experiment=modern", "network.hidden_sizes=[32,32]", "optim.final_lr_scale=0.1",
                "total_frames=1000", "init_random_frames=200", f"device={device}")
    eager, other = (build(tmp_path / name, *settings, task="pendulum") for name in ("eager", "graph"))
    parts = other.learner
    graph = DDPGLearner(actor=parts.actor, critic=parts.critic, loss=parts.loss, target_update=parts.target_update,
                        actor_optimizer=parts.actor_optimizer, critic_optimizer=parts.critic_optimizer,
                        update_order=parts.update_order, final_lr_scale=0.1, total_frames=1000,
                        init_random_frames=200, cudagraphs=True)
    saved = io.BytesIO()
    torch.save(eager.learner.state_dict(), saved)
    saved.seek(0)
    graph.load_state_dict(torch.load(saved, weights_only=True))
    batch = fill(eager).to(device)
    for frames in range(200, 200 + 100 * (CUDAGRAPH_WARMUP + 3), 100):  # past the capture
        eager.learner.set_frames(frames)
        graph.set_frames(frames)
        a, b = update(eager.learner, batch.clone()), update(graph, batch.clone())
        assert a == pytest.approx(b, rel=1e-4, abs=1e-6), frames
        rates = [float(g["lr"]) for g in graph.critic_optimizer.param_groups]
        assert rates == pytest.approx([g["lr"] for g in eager.learner.critic_optimizer.param_groups], rel=1e-6)
    assert rates[0] == pytest.approx(3e-4 * (1 - 0.9 * 700 / 800), rel=1e-6)  # the schedule moved them
    for p, q in zip(eager.learner.critic.parameters(), graph.critic.parameters()):
        assert torch.allclose(p, q, atol=1e-5)
