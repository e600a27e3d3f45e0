"""The `paper` preset's update is the paper's algorithm: from the same weights and batches, the TorchRL-built
trainer and the plain-PyTorch reference (``benchmarks/reference_ddpg.py``, no TorchRL code) end in the same
networks, targets, batch-norm statistics and losses."""

from __future__ import annotations

import copy
import json
import sys

import pytest
import torch
from torch import nn

from tests.conftest import build, fill, load_benchmark, update


def _tensors(module: nn.Module) -> list[torch.Tensor]:
    """Parameters and buffers in layer order, without the action-scaling constants (not learned)."""
    skip = ("action_low", "action_high", "scale", "centre")
    return [v for k, v in module.state_dict().items() if not k.endswith(skip)]


def _copy_into(source: nn.Module, target: nn.Module) -> None:
    keys = [k for k in target.state_dict() if not k.endswith(("scale", "centre"))]
    values = _tensors(source)
    assert [tuple(v.shape) for v in values] == [tuple(target.state_dict()[k].shape) for k in keys]
    target.load_state_dict(dict(zip(keys, values)), strict=False)


def _target_copy(params, network: nn.Module) -> nn.Module:
    """The target network as a module: ``network`` with the loss's target parameters swapped in."""
    with params.to_module(network):
        return copy.deepcopy(network)


# The trainer's update orders and the reference's matching --actor-step: "sequential" takes the actor's
# gradient through the critic after its step (the paper's Algorithm 1), "joint" through the critic before it.
ORDERS = {"sequential": "after", "joint": "before"}


@pytest.fixture(scope="module", params=list(ORDERS))
def agents(request, tmp_path_factory):
    """The paper preset's trainer and a reference agent with the preset's open choices, same weights."""
    reference = load_benchmark("reference_ddpg")
    flags = load_benchmark("paper_preset").REFERENCE_FLAGS
    trainer = build(tmp_path_factory.mktemp("preset"), f"learner.update_order={request.param}")
    args = reference.parser().parse_args(["--out", "unused", *flags, "--actor-step", ORDERS[request.param]])
    agent = reference.DDPG(reference.Env("cartpole_swingup", seed=0), args)
    _copy_into(trainer.learner.actor, agent.actor)
    _copy_into(trainer.learner.critic, agent.critic)
    agent.actor_target, agent.critic_target = copy.deepcopy(agent.actor), copy.deepcopy(agent.critic)
    return trainer, agent


def test_preset_update_equals_the_reference_update(agents):
    trainer, agent = agents
    torch.manual_seed(1)
    fill(trainer, 500)  # 500 steps of one episode: nothing terminates, both bootstrap every target
    for _ in range(3):
        batch = trainer.buffer.sample()
        ours = update(trainer.learner, batch)
        theirs = agent.update((batch["observation"], batch["action"], batch["next", "reward"].squeeze(-1),
                               batch["next", "observation"]))
        assert ours["loss/critic"] == pytest.approx(theirs["loss/critic"], rel=1e-4)
        assert ours["loss/actor"] == pytest.approx(theirs["loss/actor"], rel=1e-4)
        assert ours["train/q_mean"] == pytest.approx(theirs["train/q_mean"], rel=1e-4, abs=1e-6)

    loss = trainer.learner.loss
    pairs = {
        "actor": (trainer.learner.actor, agent.actor),
        "critic": (trainer.learner.critic, agent.critic),
        "target actor": (_target_copy(loss.target_actor_network_params, loss.actor_network), agent.actor_target),
        "target critic": (_target_copy(loss.target_value_network_params, loss.value_network), agent.critic_target),
    }
    # Three Adam steps move a weight by up to 3e-3; atol 2e-5 is far below that yet above the float noise of
    # parameters whose gradient is nearly zero (the input batch norm's shift, which the next one cancels).
    for name, (mine, reference) in pairs.items():
        for i, (a, b) in enumerate(zip(_tensors(mine), _tensors(reference), strict=True)):
            assert torch.allclose(a.double(), b.double(), rtol=1e-4, atol=2e-5), f"{name}: tensor {i} differs"
    # The weights did move: the comparison is not between two untouched copies.
    moved = agent.critic.joint[0].weight - pairs["target critic"][0].module.joint_layers[0].weight
    assert moved.abs().max() > 1e-5


@pytest.mark.parametrize("override, flag", [("network.batch_norm=false", "--no-bn"),
                                            ("network.bn_after_relu=true", "--bn-after-relu")])
def test_the_reference_builds_the_presets_networks_for_each_batch_norm_setting(tmp_path, override, flag):
    """The reference's flags for the paper's ablation and for batch norm after the ReLU build the networks the
    preset builds with the matching key: with the preset's weights, both compute the same actions and values."""
    reference = load_benchmark("reference_ddpg")
    trainer = build(tmp_path, override)
    args = reference.parser().parse_args(["--out", "unused", *load_benchmark("paper_preset").REFERENCE_FLAGS, flag])
    agent = reference.DDPG(reference.Env("cartpole_swingup", seed=0), args)
    _copy_into(trainer.learner.actor, agent.actor)
    _copy_into(trainer.learner.critic, agent.critic)
    batch = fill(trainer, 500)
    for net in (trainer.learner.actor, trainer.learner.critic, agent.actor, agent.critic):
        net.train()  # batch statistics: what the updates use
    with torch.no_grad():
        ours_mu, theirs_mu = trainer.learner.actor(batch.clone())["action"], agent.actor(batch["observation"])
        ours_q = trainer.learner.critic(batch.clone())["state_action_value"].squeeze(-1)
        theirs_q = agent.critic(batch["observation"], batch["action"])
    assert torch.allclose(ours_mu, theirs_mu, atol=1e-6)
    assert torch.allclose(ours_q, theirs_q, atol=1e-6)
    assert ours_q.std() > 0  # the values depend on the inputs: not two untouched constant outputs


def test_the_benchmark_keeps_a_committed_seed_unless_its_local_run_went_further(tmp_path):
    """A seed run on another machine leaves only its committed summary; ``paper_preset.py`` (and
    ``plugins.py``) keep it in the results unless this machine's run of that seed has got further."""
    seed_result = load_benchmark("paper_preset").seed_result
    committed = {"frames": 300_000, "final_return": 551.8, "curve": [[300_000, 551.8]]}
    run = tmp_path / "run"
    assert seed_result(run, committed, 300_000) == (committed, True)  # no run directory here

    run.mkdir()
    rows = [{"frames": 100_000, "train/q_mean": 12.0},
            {"frames": 100_000, "eval/return_mean": 241.0, "eval/q_mean": 11.0, "eval/observed_return_mean": 13.0}]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert seed_result(run, committed, 300_000) == (committed, True)  # the local run is behind
    local, from_committed = seed_result(run, {**committed, "frames": 50_000}, 300_000)
    assert not from_committed and local["final_return"] == 241.0 and local["max_train_q"] == 12.0
    # A committed summary past the frames asked for is not cut to them: the local run is summarised.
    assert seed_result(run, committed, 100_000)[0]["final_return"] == 241.0
    assert "versions" not in local
    # A run that recorded its software carries it into its summary (the result file's machine is the collector's).
    stretches = [{"frames": 0, "versions": {"mujoco": "4.2.0"}}]
    (run / "versions.json").write_text(json.dumps(stretches))
    assert seed_result(run, {**committed, "frames": 50_000}, 300_000)[0]["versions"] == stretches


def test_the_benchmark_compares_whole_curves_with_an_exact_rank_test():
    """``paper_preset.py``'s p-values: fully separated samples of 3 and 3 give 2 of the 20 splits (p = 0.1),
    identical ones 1.0; and only implementations whose seeds all reached a range are compared over it."""
    pp = load_benchmark("paper_preset")
    assert pp.mann_whitney_p([1, 2, 3], [4, 5, 6]) == pytest.approx(0.1)
    assert pp.mann_whitney_p([1, 2, 3], [1, 2, 3]) == pytest.approx(1.0)

    def impl(curves):
        return {"seeds": {f"seed{i}": {"curve": c, "frames": c[-1][0]} for i, c in enumerate(curves)}}

    long_a = impl([[[10_000, 1.0], [150_000, 3.0]], [[10_000, 2.0], [150_000, 4.0]]])
    long_b = impl([[[10_000, 5.0], [150_000, 9.0]], [[10_000, 6.0], [150_000, 8.0]]])
    short = impl([[[10_000, 0.0]], [[10_000, 0.0]]])
    out = pp.curve_means({"impls": {"a": long_a, "b": long_b, "short": short}})
    assert list(out) == ["10k-150k"]
    assert out["10k-150k"]["medians"] == {"a": 2.5, "b": 7.0}
    assert out["10k-150k"]["p"] == {"a/b": pytest.approx(1 / 3, abs=1e-3)}


def test_each_implementation_in_the_benchmark_results_keeps_the_budget_it_was_run_to(tmp_path, monkeypatch):
    """``paper_preset.py`` keeps the implementations a call did not run; each entry names its own budget and seeds,
    so a later call at another budget does not relabel an earlier one's runs."""
    pp = load_benchmark("paper_preset")
    monkeypatch.setattr(pp, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(pp, "RESULTS", tmp_path)
    monkeypatch.setattr(sys.modules["_common"], "RESULTS", tmp_path)
    for impl, frames in (("preset", 20_000), ("reference", 10_000)):
        run = tmp_path / "runs" / impl / "cartpole_swingup_seed0"
        run.mkdir(parents=True)
        rows = [{"frames": f, "eval/return_mean": f / 100, "eval/q_mean": 1.0, "eval/observed_return_mean": 2.0}
                for f in range(10_000, frames + 1, 10_000)]
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))

    def collect(impl, frames, seeds):
        monkeypatch.setattr(sys, "argv", ["paper_preset.py", "--collect", "--impls", impl, "--frames", str(frames),
                                          "--seeds", *map(str, seeds)])
        pp.main()
        return json.loads((tmp_path / "paper_preset.json").read_text())["tasks"]["cartpole_swingup"]

    collect("preset", 20_000, [0])
    task = collect("reference", 10_000, [0, 1])
    assert "frames" not in task and "seeds" not in task
    preset, reference = task["impls"]["preset"], task["impls"]["reference"]
    assert (preset["frames"], preset["seeds_asked"], preset["complete"]) == (20_000, [0], True)
    assert (reference["frames"], reference["seeds_asked"], reference["complete"]) == (10_000, [0, 1], False)
    assert preset["seeds"]["seed0"]["final_return"] == 200.0 and task["kept_from_earlier"] == ["preset"]
