"""DDPG's update: TD targets, where gradients flow, batch-norm statistics, and the soft target update."""

import math

import pytest
import torch

from ddpg_trl.loss import batch_statistics, module_mode
from tests.conftest import build, compose_config, fill, update


def _buffers(params):
    return {k: v.clone() for k, v in params.items(True, True) if "running" in str(k)}


@pytest.mark.parametrize("statistics", ["running", "batch"])
def test_td_target_is_r_plus_gamma_q_target_of_next_state(tmp_path, statistics):
    trainer = build(tmp_path, f"loss.target_statistics={statistics}")
    batch = fill(trainer)
    batch["next", "terminated"][:8] = True  # no bootstrapping there
    loss, actor, critic = trainer.learner.loss, trainer.learner.actor, trainer.learner.critic
    for _ in range(20):  # move the online running statistics away from the targets' initial 0 and 1
        trainer.learner.update(batch.clone())
    with module_mode(True, actor, critic):
        target = loss(batch.clone())["target_value"]

    nxt = batch["next"].clone()
    # "running": eval mode, the targets' own running statistics; "batch": the statistics of these s'.
    mode = module_mode(False, actor, critic) if statistics == "running" else batch_statistics(actor, critic)
    with torch.no_grad(), loss.target_actor_network_params.to_module(actor), \
            loss.target_value_network_params.to_module(critic), mode:
        q_next = critic(actor(nxt))["state_action_value"]
    not_done = (~batch["next", "terminated"]).float()
    expected = batch["next", "reward"] + 0.99 * not_done * q_next
    assert torch.allclose(target, expected.squeeze(-1), atol=1e-5)


def test_reward_bounds_clamp_td_targets_to_the_attainable_discounted_returns(tmp_path):
    free = build(tmp_path / "free")
    clamped = build(tmp_path / "clamped", "loss.reward_bounds=[0,0.005]")  # targets within [0, 0.5]
    clamped.learner.loss.load_state_dict(free.learner.loss.state_dict())  # same online and target weights
    batch = fill(free)
    batch["next", "reward"] = torch.linspace(-2.0, 2.0, batch.shape[0]).unsqueeze(-1)
    with module_mode(True, free.learner.actor, free.learner.critic, clamped.learner.actor, clamped.learner.critic):
        unclamped = free.learner.loss(batch.clone())["target_value"]
        target = clamped.learner.loss(batch.clone())["target_value"]
    assert unclamped.min() < 0 and unclamped.max() > 0.5  # targets beyond both bounds
    assert torch.allclose(target, unclamped.clamp(0.0, 0.005 / (1 - 0.99)))


def test_n_step_targets_sum_discounted_rewards_and_bootstrap_n_steps_ahead(tmp_path):
    trainer = build(tmp_path, "n_steps=3", "env.max_episode_steps=40")
    env, gamma = trainer.evaluator.env, 0.99
    rollout = env.rollout(100, break_when_any_done=False)  # two whole episodes and the start of a third
    trainer.buffer.extend(rollout)
    assert len(trainer.buffer) == 97  # the last 3 wait for the rewards that complete their returns
    stored = trainer.buffer.storage.get(torch.arange(97))
    reward = rollout["next", "reward"].squeeze(-1)
    for t in (0, 10, 37, 38, 39, 40):  # inside an episode, and the returns cut short by its end at step 39
        k = min(3, 40 - t % 40)
        assert stored["steps_to_next_obs"][t].item() == k
        expected = sum(gamma ** i * reward[t + i] for i in range(k))
        assert torch.allclose(stored["next", "reward"][t].squeeze(), expected, atol=1e-6)
        assert torch.equal(stored["next", "observation"][t], rollout["next", "observation"][t + k - 1])

    batch = trainer.buffer.storage.get(torch.arange(64))
    loss, actor, critic = trainer.learner.loss, trainer.learner.actor, trainer.learner.critic
    with module_mode(True, actor, critic):
        target = loss(batch.clone())["target_value"]
    with torch.no_grad(), loss.target_actor_network_params.to_module(actor), \
            loss.target_value_network_params.to_module(critic), batch_statistics(actor, critic):  # the default
        q_next = critic(actor(batch["next"].clone()))["state_action_value"]
    discount = gamma ** batch["steps_to_next_obs"].float().view_as(batch["next", "reward"])
    expected = batch["next", "reward"] + discount * (~batch["next", "terminated"]).float() * q_next
    assert torch.allclose(target, expected.squeeze(-1), atol=1e-5)


def test_n_step_returns_that_reach_a_terminal_state_do_not_bootstrap(tmp_path):
    trainer = build(tmp_path, "n_steps=3", task="inverted_pendulum")
    rollout = trainer.evaluator.env.rollout(200, break_when_any_done=False)  # a random policy falls within steps
    trainer.buffer.extend(rollout)
    stored = trainer.buffer.storage.get(torch.arange(len(trainer.buffer)))
    terminal = rollout["next", "terminated"].squeeze(-1)
    ends = terminal.nonzero().squeeze(-1)
    assert len(ends) >= 2
    for t in range(len(trainer.buffer)):
        k = stored["steps_to_next_obs"][t].item()
        # the flag is the one of the window's last step: set exactly when the window ends in a fall
        assert stored["next", "terminated"][t].item() == terminal[t + k - 1].item()
    end = ends[1].item()
    assert stored["next", "terminated"][end - 2].item() and stored["steps_to_next_obs"][end - 2].item() == 3


@pytest.mark.parametrize("statistics", ["running", "batch"])
def test_target_pass_never_updates_target_running_statistics(tmp_path, statistics):
    trainer = build(tmp_path, f"loss.target_statistics={statistics}")  # paper preset: batch norm on
    batch = fill(trainer)
    loss = trainer.learner.loss
    target_before = {**_buffers(loss.target_actor_network_params), **_buffers(loss.target_value_network_params)}
    online_before = _buffers(loss.actor_network_params)
    assert target_before  # there is something to check
    with module_mode(True, trainer.learner.actor, trainer.learner.critic):
        loss(batch)
    target_after = {**_buffers(loss.target_actor_network_params), **_buffers(loss.target_value_network_params)}
    for key, value in target_before.items():
        assert torch.equal(value, target_after[key]), key
    # ...while learning does update the online networks' statistics from the batch.
    online_after = _buffers(loss.actor_network_params)
    assert any(not torch.equal(v, online_after[k]) for k, v in online_before.items())


@pytest.mark.parametrize("statistics", ["running", "batch"])
def test_only_the_running_target_pass_reads_the_targets_running_statistics(tmp_path, statistics):
    # So with the preset's "batch" the soft update of the targets' batch-norm buffers cannot change learning.
    trainer = build(tmp_path, f"loss.target_statistics={statistics}")
    batch = fill(trainer)
    loss = trainer.learner.loss
    with module_mode(True, trainer.learner.actor, trainer.learner.critic):
        before = loss(batch.clone())["target_value"]
        for params in (loss.target_actor_network_params, loss.target_value_network_params):
            for key, value in params.items(True, True):
                if key[-1] in ("running_mean", "running_var"):
                    value.data.copy_(torch.rand_like(value) * 3 + 0.5)
        after = loss(batch.clone())["target_value"]
    assert torch.equal(before, after) == (statistics == "batch")


def test_acting_and_evaluation_leave_running_statistics_alone(tmp_path):
    trainer = build(tmp_path)
    before = _buffers(trainer.learner.loss.actor_network_params)
    trainer.evaluate()
    next(iter(trainer.collector))
    after = _buffers(trainer.learner.loss.actor_network_params)
    assert all(torch.equal(v, after[k]) for k, v in before.items())
    assert not trainer.learner.actor.training and not trainer.learner.critic.training


def test_actor_loss_does_not_reach_the_critic_and_critic_loss_does_not_reach_the_actor(tmp_path):
    trainer = build(tmp_path)
    batch = fill(trainer)
    with module_mode(True, trainer.learner.actor, trainer.learner.critic):
        out = trainer.learner.loss(batch)
    actor_params = list(trainer.learner.actor.parameters())
    critic_params = list(trainer.learner.critic.parameters())
    from_actor_loss = torch.autograd.grad(out["loss_actor"], critic_params + actor_params, allow_unused=True,
                                          retain_graph=True)
    assert all(g is None or not g.any() for g in from_actor_loss[: len(critic_params)])
    assert any(g is not None and g.any() for g in from_actor_loss[len(critic_params):])
    from_critic_loss = torch.autograd.grad(out["loss_value"], actor_params + critic_params, allow_unused=True)
    assert all(g is None or not g.any() for g in from_critic_loss[: len(actor_params)])
    assert any(g is not None and g.any() for g in from_critic_loss[len(actor_params):])


@pytest.mark.parametrize("experiment, tau, loaded", [("paper", 0.001, False), ("modern", 0.005, False),
                                                     ("paper", 0.001, True)])
def test_soft_update_moves_targets_by_tau(tmp_path, experiment, tau, loaded):
    trainer = build(tmp_path, f"experiment={experiment}")
    if loaded:  # a resumed run: another run's checkpoint loaded into the networks the updater blends
        other = build(tmp_path / "other", f"experiment={experiment}", "seed=1")
        fill(other)
        other.learner.update(other.buffer.sample())
        trainer.learner.load_state_dict(other.learner.state_dict())
    batch = fill(trainer)
    loss = trainer.learner.loss
    for name in ("value_network_params", "actor_network_params"):
        online_before = getattr(loss, name).detach().clone()
        target_before = getattr(loss, f"target_{name}").clone()
        trainer.learner.update(batch)
        online_after = getattr(loss, name).detach()
        target_after = getattr(loss, f"target_{name}")
        # weights and batch-norm statistics alike (integer counters are copied)
        expected = target_before.apply(lambda t, o: (1 - tau) * t + tau * o if t.is_floating_point() else o,
                                       online_after)
        for key, value in expected.items(True, True):
            assert torch.allclose(target_after.get(key), value, atol=1e-7), (name, key)
        # the gradient step did move the online network, so the check above is not vacuous
        assert any(not torch.equal(online_before.get(k), online_after.get(k))
                   for k in online_after.keys(True, True))


def test_update_reports_finite_losses(tmp_path):
    trainer = build(tmp_path)
    metrics = update(trainer.learner, fill(trainer))
    assert set(metrics) == {"loss/critic", "loss/actor", "train/q_mean"}
    assert all(math.isfinite(v) for v in metrics.values())


def test_learning_rates_fall_linearly_to_final_lr_scale_by_total_frames(tmp_path):
    trainer = build(tmp_path, "experiment=modern", "total_frames=1000", "init_random_frames=200",
                    "optim.final_lr_scale=0.1", task="pendulum")
    batch = fill(trainer)
    rates = {}
    for frames in (200, 600, 1000, 3000):  # start of learning, halfway, the end, past the end (extended run)
        trainer.learner.set_frames(frames)
        trainer.learner.update(batch)
        rates[frames] = [g["lr"] for opt in (trainer.learner.actor_optimizer, trainer.learner.critic_optimizer)
                         for g in opt.param_groups]
    assert rates[200] == pytest.approx([3e-4] * len(rates[200]))
    assert rates[600] == pytest.approx([3e-4 * 0.55] * len(rates[200]))
    assert rates[1000] == pytest.approx([3e-5] * len(rates[200])) == rates[3000]


def test_a_learning_rate_scaled_to_zero_stops_learning(tmp_path):
    trainer = build(tmp_path, "total_frames=1000", "init_random_frames=200", "optim.final_lr_scale=0")
    batch = fill(trainer)
    trainer.learner.set_frames(1000)
    before = [p.clone() for p in trainer.learner.actor.parameters()]
    trainer.learner.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(before, trainer.learner.actor.parameters()))
    trainer.learner.set_frames(600)
    trainer.learner.update(batch)
    assert not all(torch.equal(a, b) for a, b in zip(before, trainer.learner.actor.parameters()))


def test_batch_statistics_normalise_by_the_batch_and_record_nothing():
    norm = torch.nn.BatchNorm1d(2).eval()
    x = torch.tensor([[1.0, 10.0], [3.0, 30.0]])
    before = {k: v.clone() for k, v in norm.state_dict().items()}
    with batch_statistics(norm):
        out = norm(x)
    assert torch.allclose(out, torch.tensor([[-1.0, -1.0], [1.0, 1.0]]), atol=1e-3)  # the batch's mean and var
    assert all(torch.equal(before[k], v) for k, v in norm.state_dict().items())  # counter included
    assert not norm.training and norm.track_running_stats
    assert torch.allclose(norm(x), x / (1 + 1e-5) ** 0.5)  # eval mode again: running mean 0, var 1


def test_an_unknown_target_statistics_value_is_refused(tmp_path):
    with pytest.raises(ValueError, match="loss.target_statistics must be one of batch, running"):
        build(tmp_path, "loss.target_statistics=train")


def test_critic_weight_decay_falls_on_weight_matrices_only(tmp_path):
    trainer = build(tmp_path)  # paper: weight decay 1e-2 on the critic, none on the actor
    decayed, free = trainer.learner.critic_optimizer.param_groups
    assert decayed["weight_decay"] == 1e-2 and free["weight_decay"] == 0.0
    assert all(p.dim() == 2 for p in decayed["params"]) and all(p.dim() == 1 for p in free["params"])
    assert len(decayed["params"]) + len(free["params"]) == len(list(trainer.learner.critic.parameters()))
    assert all(g["weight_decay"] == 0.0 for g in trainer.learner.actor_optimizer.param_groups)
    everything = build(tmp_path / "all", "optim.decay_biases_and_norms=true").learner.critic_optimizer.param_groups
    assert len(everything) == 1 and everything[0]["weight_decay"] == 1e-2


def test_critic_weight_decay_is_decoupled_from_adams_moments(tmp_path):
    # With no gradient from the loss, decoupled decay shrinks each weight matrix by exactly lr * wd per step
    # and leaves the biases alone; an L2 term through Adam would instead be normalised into a full lr-sized
    # step towards zero.
    trainer = build(tmp_path)
    optimizer = trainer.learner.critic_optimizer
    decayed, free = optimizer.param_groups
    lr, wd = decayed["lr"], decayed["weight_decay"]
    before = [p.detach().clone() for p in trainer.learner.critic.parameters()]
    for p in trainer.learner.critic.parameters():
        p.grad = torch.zeros_like(p)
    optimizer.step()
    shrunk = {id(p) for p in decayed["params"]}
    for old, p in zip(before, trainer.learner.critic.parameters()):
        expected = old * (1 - lr * wd) if id(p) in shrunk else old
        assert torch.allclose(p.detach(), expected, rtol=0, atol=1e-9)
    assert any(not torch.equal(old, p) for old, p in zip(before, trainer.learner.critic.parameters()))


def test_no_target_net_ablation_bootstraps_from_the_online_networks(tmp_path):
    # Without batch norm, so the loss's own train-mode passes cannot shift what the target pass sees.
    trainer = build(tmp_path, "+ablation=no_target_net_no_batch_norm")
    assert trainer.learner.target_update is None
    batch = fill(trainer)
    loss, actor, critic = trainer.learner.loss, trainer.learner.actor, trainer.learner.critic
    for _ in range(3):  # the online networks move; the targets must move with them
        trainer.learner.update(batch.clone())
    with torch.no_grad(), module_mode(False, actor, critic):
        q_next = critic(actor(batch["next"].clone()))["state_action_value"]
    with module_mode(True, actor, critic):
        target = loss(batch.clone())["target_value"]
    not_done = (~batch["next", "terminated"]).float()
    expected = batch["next", "reward"] + 0.99 * not_done * q_next
    assert torch.allclose(target, expected.squeeze(-1), atol=1e-5)


def test_ablation_none_is_the_full_method():
    # A Figure 2 sweep holds the full method beside the ablations: +ablation=none must change nothing.
    assert compose_config(["+task=cartpole_swingup", "+ablation=none"]) == compose_config(["+task=cartpole_swingup"])


@pytest.mark.parametrize("ablation, batch_norm, targets", [("no_batch_norm", False, True),
                                                           ("no_target_net", True, False),
                                                           ("no_target_net_no_batch_norm", False, False)])
def test_ablations_compose_with_the_paper_preset(ablation, batch_norm, targets):
    cfg = compose_config(["+task=cartpole_swingup", f"+ablation={ablation}"])
    assert cfg.network.batch_norm is batch_norm
    assert cfg.loss.delay_actor is targets and cfg.loss.delay_value is targets
    assert (cfg.target_update is not None) is targets
    assert cfg.target_update is None or cfg.target_update.tau == 0.001  # the preset's other values stay
