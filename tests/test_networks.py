"""Actor and critic: bounds, batch-norm modes, and where the action enters the critic."""

import pytest
import torch
from torch import nn

from ddpg_trl.envs import make_dmcontrol_env, make_gym_env
from ddpg_trl.networks import BatchNorm, make_actor, make_critic


def _specs(env):
    return dict(observation_spec=env.observation_spec["observation"], action_spec=env.action_spec)


@pytest.mark.parametrize("batch_norm", [True, False])
def test_actor_respects_action_bounds(batch_norm):
    env = make_gym_env("Pendulum-v1")  # bounds [-2, 2]: the tanh must be scaled, not just squashed
    actor = make_actor(**_specs(env), batch_norm=batch_norm, final_init=3.0).eval()
    td = env.reset().expand(256).clone()
    td["observation"] = torch.randn(256, 3) * 100
    action = actor(td)["action"]
    low, high = env.action_spec.space.low, env.action_spec.space.high
    assert (action >= low).all() and (action <= high).all()
    assert action.abs().max() > 1.5  # uses the range beyond tanh's [-1, 1]


def test_actor_acts_on_a_single_unbatched_observation(cartpole_env):
    actor = make_actor(**_specs(cartpole_env)).eval()
    assert actor(cartpole_env.reset())["action"].shape == (1,)


def test_paper_initialisation_of_output_layers(cartpole_env):
    actor = make_actor(**_specs(cartpole_env), final_init=3e-3)
    critic = make_critic(**_specs(cartpole_env), final_init=3e-3)
    last_linear = [m for m in actor.modules() if isinstance(m, nn.Linear)][-1]
    assert last_linear.weight.abs().max() <= 3e-3
    first_linear = [m for m in actor.modules() if isinstance(m, nn.Linear)][0]
    assert first_linear.weight.abs().max() <= 1 / first_linear.in_features ** 0.5
    assert [m for m in critic.modules() if isinstance(m, nn.Linear)][-1].bias.abs().max() <= 3e-3


def test_batch_norm_eval_uses_running_statistics_and_leaves_them_alone():
    bn = BatchNorm(3)
    bn.running_mean.fill_(5.0)
    bn.eval()
    x = torch.full((3,), 5.0)
    assert torch.allclose(bn(x), torch.zeros(3), atol=1e-3)  # normalised with running mean 5
    assert torch.equal(bn.running_mean, torch.full((3,), 5.0))
    bn.train()
    bn(torch.randn(64, 3))
    assert not torch.equal(bn.running_mean, torch.full((3,), 5.0))  # train mode updates the statistics


def test_batch_norm_train_mode_uses_batch_statistics(cartpole_env):
    actor = make_actor(**_specs(cartpole_env))
    td = cartpole_env.reset().expand(32).clone()
    td["observation"] = torch.randn(32, 5) * 10 + 50  # far from the initial running stats (0, 1)
    eval_out = actor.eval()(td.clone())["action_preactivation"]
    train_out = actor.train()(td.clone())["action_preactivation"]
    assert not torch.allclose(eval_out, train_out)


def test_batch_norm_is_switchable(cartpole_env):
    with_bn = make_actor(**_specs(cartpole_env), batch_norm=True)
    without = make_actor(**_specs(cartpole_env), batch_norm=False)
    count = lambda m: sum(isinstance(x, nn.BatchNorm1d) for x in m.modules())  # noqa: E731
    assert count(with_bn) == 3  # input and both hidden layers
    assert count(without) == 0
    assert count(make_critic(**_specs(cartpole_env), batch_norm=True)) == 2  # input and first hidden layer


def test_action_enters_the_critic_at_the_second_hidden_layer():
    env = make_dmcontrol_env("cheetah", "run")
    critic = make_critic(**_specs(env), hidden_sizes=(400, 300))
    net = critic.module
    first = [m for m in net.state_layers.modules() if isinstance(m, nn.Linear)]
    assert len(first) == 1 and first[0].in_features == 17  # state only
    second = [m for m in net.joint_layers.modules() if isinstance(m, nn.Linear)][0]
    assert second.in_features == 400 + 6 and second.out_features == 300

    obs = torch.randn(8, 17, requires_grad=True)
    action = torch.randn(8, 6, requires_grad=True)
    net.eval()(obs, action).sum().backward()
    assert action.grad.abs().sum() > 0
    # The second hidden layer's input is [first hidden layer's output, action].
    seen = {}
    second.register_forward_hook(lambda module, inputs, output: seen.update(x=inputs[0]))
    net(obs, action)
    assert torch.equal(seen["x"][:, 400:], action)
    assert torch.equal(seen["x"][:, :400], net.state_layers(obs))


def test_action_can_enter_the_critic_at_the_input():
    env = make_dmcontrol_env("cheetah", "run")
    net = make_critic(**_specs(env), hidden_sizes=(64, 32), batch_norm=False, action_layer=0).module
    assert not any(isinstance(m, nn.Linear) for m in net.state_layers.modules())
    first = [m for m in net.joint_layers.modules() if isinstance(m, nn.Linear)][0]
    assert first.in_features == 17 + 6
    seen = {}
    first.register_forward_hook(lambda module, inputs, output: seen.update(x=inputs[0]))
    obs, action = torch.randn(4, 17), torch.randn(4, 6)
    net(obs, action)
    assert torch.equal(seen["x"], torch.cat([obs, action], -1))


def test_critic_action_layer_must_name_a_hidden_layer(cartpole_env):
    with pytest.raises(ValueError, match="action_layer"):
        make_critic(**_specs(cartpole_env), hidden_sizes=(64,), action_layer=1)


def test_layer_norm_normalises_every_hidden_layer_of_both_networks(cartpole_env):
    actor = make_actor(**_specs(cartpole_env), hidden_sizes=(64, 32), batch_norm=False, layer_norm=True)
    critic = make_critic(**_specs(cartpole_env), hidden_sizes=(64, 32), batch_norm=False, layer_norm=True)
    widths = lambda m: [x.normalized_shape[0] for x in m.modules() if isinstance(x, nn.LayerNorm)]  # noqa: E731
    assert widths(actor) == [64, 32] and widths(critic) == [64, 32]  # the critic's joint layer included
    seen = []
    linear, norm = critic.module.state_layers[:2]
    linear.register_forward_hook(lambda module, inputs, output: seen.append(output))
    norm.register_forward_hook(lambda module, inputs, output: seen.append(output))
    td = cartpole_env.reset().expand(16).clone()
    td["observation"] = torch.randn(16, 5) * 100
    td["action"] = torch.rand(16, 1) * 2 - 1
    critic(td)
    pre, post = seen
    assert pre.std(-1).mean() > 5  # large inputs give a wide pre-activation ...
    assert torch.allclose(post.mean(-1), torch.zeros(16), atol=1e-4)  # ... which each sample rescales
    assert torch.allclose(post.std(-1, unbiased=False), torch.ones(16), atol=1e-3)


def test_layer_norm_and_batch_norm_are_exclusive(cartpole_env):
    with pytest.raises(ValueError, match="exclusive"):
        make_actor(**_specs(cartpole_env), batch_norm=True, layer_norm=True)
    with pytest.raises(ValueError, match="exclusive"):
        make_critic(**_specs(cartpole_env), batch_norm=True, layer_norm=True)


def test_bn_momentum_sets_how_far_one_batch_moves_the_running_statistics(tmp_path):
    from tests.conftest import build

    trainer = build(tmp_path, "network.bn_momentum=0.01")
    actor, critic = trainer.learner.actor, trainer.learner.critic
    norms = [m for net in (actor, critic) for m in net.modules() if isinstance(m, nn.BatchNorm1d)]
    assert len(norms) == 5 and all(m.momentum == 0.01 for m in norms)  # actor: input + 2 hidden; critic: input + 1
    first = norms[0]  # the actor's input normalisation: its running mean starts at 0
    batch = trainer.evaluator.env.rollout(64, break_when_any_done=False)
    actor.train()
    actor(batch)
    assert torch.allclose(first.running_mean, 0.01 * batch["observation"].mean(0), atol=1e-6)


def test_actor_output_norm_normalises_the_output_layer_before_the_tanh(cartpole_env):
    plain = make_actor(**_specs(cartpole_env))
    normed = make_actor(**_specs(cartpole_env), output_norm=True)
    plain_norms, normed_norms = ([m for m in net.modules() if isinstance(m, nn.BatchNorm1d)] for net in (plain, normed))
    assert len(normed_norms) == len(plain_norms) + 1 and normed_norms[-1].num_features == 1
    td = cartpole_env.rollout(64, break_when_any_done=False)
    # In train mode each batch's pre-tanh actions have mean 0 and a std near 1 (batch norm's initial scale and
    # shift; its epsilon takes a little off), where the paper's small output init keeps them near 0.
    pre = normed.train()(td.clone())["action_preactivation"]
    assert torch.allclose(pre.mean(0), torch.zeros(1), atol=1e-5)
    assert 0.9 < pre.std(0).item() < 1.05
    assert plain.train()(td.clone())["action_preactivation"].abs().max() < 0.1
    with pytest.raises(ValueError, match="needs network.batch_norm"):
        make_actor(**_specs(cartpole_env), batch_norm=False, output_norm=True)


def _inputs_of_linears(net, td):
    """What each Linear of ``net`` receives on one train-mode pass of ``td``."""
    seen = []
    hooks = [m.register_forward_pre_hook(lambda _, args: seen.append(args[0].detach()))
             for m in net.modules() if isinstance(m, nn.Linear)]
    net.train()(td.clone())
    for h in hooks:
        h.remove()
    return seen


def test_bn_after_relu_normalises_the_next_layers_input(tmp_path, cartpole_env):
    from tests.conftest import build

    trainer = build(tmp_path, "network.bn_after_relu=true")
    td = cartpole_env.rollout(64, break_when_any_done=False)
    for make, after in ((make_actor, trainer.learner.actor), (make_critic, trainer.learner.critic)):
        before = make(**_specs(cartpole_env))
        assert sum(p.numel() for p in before.parameters()) == sum(p.numel() for p in after.parameters())
        # The critic's joint layer also takes the action, its last column: only the features before it count.
        features = (lambda x: x[..., :-1]) if make is make_critic else (lambda x: x)
        # Before the ReLU (the default), every layer past the first is fed ReLU outputs, none negative.
        assert all((features(x) >= 0).all() for x in _inputs_of_linears(before, td)[1:])
        # After it, the hidden features reaching the next layer (in the critic: what the action joins) have
        # each batch's mean 0 and std 1 per unit.
        normed = slice(1, 2) if make is make_critic else slice(1, None)  # the critic's BN ends at the action
        for x in _inputs_of_linears(after, td)[normed]:
            hidden = features(x)
            assert (hidden < 0).any()
            assert hidden.mean(0).abs().max() < 1e-4
            spread = hidden.std(0)  # units that rarely open have a variance near batch norm's epsilon: below 1
            assert (spread < 1.02).all() and spread.median() > 0.99
    # Without batch norm there is nothing to move: both factories refuse instead of building a plain network.
    for make in (make_actor, make_critic):
        with pytest.raises(ValueError, match="bn_after_relu needs network.batch_norm"):
            make(**_specs(cartpole_env), batch_norm=False, bn_after_relu=True)
