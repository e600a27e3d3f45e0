"""The paper's actor and critic, as TorchRL modules built from the environment's specs.

Actor: (BN) -> Linear 400 -> (BN) -> ReLU -> Linear 300 -> (BN) -> ReLU -> Linear -> tanh scaled to the
action bounds. Critic: (BN) -> Linear 400 -> (BN) -> ReLU -> concat(action) -> Linear 300 -> ReLU ->
Linear 1: the action enters at the second hidden layer, after the last normalization (``action_layer=1``;
``0`` feeds it with the state to the first layer, as CleanRL and SB3 do).

Hidden layers keep PyTorch's default initialisation, which is the paper's uniform(+-1/sqrt(fan_in)); the
output layers are drawn uniformly in ``[-final_init, final_init]`` (3e-3 in the paper).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, ConvNet, TanhModule, ValueOperator


class BatchNorm(nn.BatchNorm1d):
    """``BatchNorm1d`` over the last dimension, for inputs with any number of leading batch dims.

    A single environment feeds the policy unbatched observations (shape ``[features]``), which
    ``nn.BatchNorm1d`` refuses. Acting runs in eval mode, where each sample is normalised with the
    running statistics, so folding the leading dims into one batch dim changes nothing.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        return super().forward(x.reshape(-1, x.shape[-1])).reshape(*lead, x.shape[-1])


def _check_bn_after_relu(batch_norm: bool, bn_after_relu: bool) -> None:
    if bn_after_relu and not batch_norm:  # moving a batch norm that is not there would do nothing
        raise ValueError("network.bn_after_relu needs network.batch_norm=true")


def _hidden_norm(hidden_sizes: Sequence[int], batch_norm: bool, layer_norm: bool, bn_momentum: float = 0.1) -> dict:
    """TorchRL ``MLP`` keyword arguments putting BN or LayerNorm after each hidden Linear (or neither)."""
    if batch_norm and layer_norm:
        raise ValueError("batch_norm and layer_norm are exclusive: switch one of them off")
    if batch_norm:
        return dict(norm_class=BatchNorm,
                    norm_kwargs=[{"num_features": h, "momentum": bn_momentum} for h in hidden_sizes])
    if layer_norm:
        return dict(norm_class=nn.LayerNorm, norm_kwargs=[{"normalized_shape": h} for h in hidden_sizes])
    return {}


def _mlp(in_features: int, hidden_sizes: Sequence[int], out_features: int, batch_norm: bool,
         final_init: float, layer_norm: bool = False, bn_momentum: float = 0.1,
         bn_after_relu: bool = False) -> nn.Sequential:
    """Input BN (optional), then TorchRL's MLP with BN or LayerNorm after each hidden Linear, ReLU (with
    ``bn_after_relu``, each hidden BN follows its ReLU instead)."""
    _check_bn_after_relu(batch_norm, bn_after_relu)
    hidden_norm = _hidden_norm(hidden_sizes, batch_norm, layer_norm, bn_momentum)  # refuses both at once
    # TorchRL's MLP puts its norm before the activation: with bn_after_relu it is built without, then given them.
    body = MLP(in_features=in_features, out_features=out_features, num_cells=list(hidden_sizes),
               activation_class=nn.ReLU, **({} if bn_after_relu else hidden_norm))
    _init_final(body[-1], final_init)
    if bn_after_relu:  # the same norms, each after its ReLU
        layers, norm_kwargs = [], iter(hidden_norm["norm_kwargs"])
        for layer in body:
            layers.append(layer)
            if isinstance(layer, nn.ReLU):
                layers.append(hidden_norm["norm_class"](**next(norm_kwargs)))
        body = nn.Sequential(*layers)
    return nn.Sequential(BatchNorm(in_features, momentum=bn_momentum), body) if batch_norm else nn.Sequential(body)


def _init_final(layer: nn.Linear, bound: float) -> None:
    nn.init.uniform_(layer.weight, -bound, bound)
    nn.init.uniform_(layer.bias, -bound, bound)


def make_actor(
    *,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
    hidden_sizes: Sequence[int] = (400, 300),
    batch_norm: bool = True,
    final_init: float = 3e-3,
    layer_norm: bool = False,
    bn_momentum: float = 0.1,
    output_norm: bool = False,
    bn_after_relu: bool = False,
) -> TensorDictSequential:
    """Deterministic policy mu(s): reads ``"observation"``, writes ``"action"`` within the action bounds.

    Args:
        observation_spec: spec of the ``"observation"`` entry (its last dim is the input size).
        action_spec: bounded action spec; its bounds scale the tanh output.
        hidden_sizes: widths of the hidden layers. Default ``(400, 300)`` (paper).
        batch_norm: normalise the input and every hidden layer. Default ``True`` (paper).
        final_init: half-width of the uniform init of the output layer. Default ``3e-3`` (paper).
        layer_norm: LayerNorm after every hidden Linear instead of batch normalization (exclusive with
            ``batch_norm``). Default ``False``.
        bn_momentum: weight of each batch in batch norm's running statistics, which the policy acts with.
            Default ``0.1`` (PyTorch's; the paper gives none, TensorFlow-era code used 0.001).
        output_norm: batch norm on the output layer too, before the tanh ("all layers of mu" read as
            including the output; needs ``batch_norm``). The output layer's init then only sets where the
            first batches' statistics start. Default ``False``.
        bn_after_relu: each hidden layer's batch norm after its ReLU, normalising the next layer's input,
            instead of before it ("batch normalization on the state input and all layers" read as the layers'
            inputs; needs ``batch_norm``). Default ``False``.

    Example:
        >>> from ddpg_trl.envs import make_dmcontrol_env
        >>> env = make_dmcontrol_env("cartpole", "swingup")
        >>> actor = make_actor(observation_spec=env.observation_spec["observation"],
        ...                    action_spec=env.action_spec).eval()
        >>> actor(env.reset())["action"].shape
        torch.Size([1])
    """
    if output_norm and not batch_norm:
        raise ValueError("network.actor_output_norm needs network.batch_norm=true")
    net = _mlp(observation_spec.shape[-1], hidden_sizes, action_spec.shape[-1], batch_norm, final_init,
               layer_norm, bn_momentum, bn_after_relu)
    if output_norm:
        net.append(BatchNorm(action_spec.shape[-1], momentum=bn_momentum))
    return TensorDictSequential(
        TensorDictModule(net, in_keys=["observation"], out_keys=["action_preactivation"]),
        TanhModule(in_keys=["action_preactivation"], out_keys=["action"], spec=action_spec),
    )


class CriticNet(nn.Module):
    """Q(s, a) with the action joining at hidden layer ``action_layer`` (the paper: the second, ``1``).

    Args:
        obs_dim: size of the observation vector.
        action_dim: size of the action vector.
        hidden_sizes: widths of the hidden layers.
        batch_norm: normalise the state input and the hidden layers before the action joins.
        final_init: half-width of the uniform init of the output layer.
        action_layer: how many hidden layers see the state alone before the action is concatenated;
            ``0`` concatenates it to the input (CleanRL, SB3), ``1`` to the first hidden layer's output.
        layer_norm: LayerNorm after every hidden Linear, the joint layers included (exclusive with
            ``batch_norm``).
        bn_momentum: batch norm's running-statistics momentum.
        bn_after_relu: the state layers' batch norm after their ReLU, normalising what the action joins
            (needs ``batch_norm``).
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: Sequence[int] = (400, 300),
                 batch_norm: bool = True, final_init: float = 3e-3, action_layer: int = 1,
                 layer_norm: bool = False, bn_momentum: float = 0.1, bn_after_relu: bool = False) -> None:
        super().__init__()
        if not 0 <= action_layer < len(hidden_sizes):
            raise ValueError(f"action_layer must be in [0, {len(hidden_sizes) - 1}], got {action_layer}")
        _check_bn_after_relu(batch_norm, bn_after_relu)
        state_sizes, joint_sizes = hidden_sizes[:action_layer], hidden_sizes[action_layer:]
        state_norm = _hidden_norm(state_sizes, batch_norm, layer_norm, bn_momentum)  # refuses both at once
        layers: list[nn.Module] = [BatchNorm(obs_dim, momentum=bn_momentum)] if batch_norm else []
        width = obs_dim
        for i, size in enumerate(state_sizes):
            block = [nn.Linear(width, size), nn.ReLU()]
            if state_norm:
                block.insert(2 if bn_after_relu else 1,
                             state_norm["norm_class"](**state_norm["norm_kwargs"][i]))
            layers.extend(block)
            width = size
        self.state_layers = nn.Sequential(*layers)
        # The paper's batch norm stops where the action joins; LayerNorm, being per sample, goes on.
        self.joint_layers = MLP(in_features=width + action_dim, out_features=1, num_cells=list(joint_sizes),
                                activation_class=nn.ReLU, **_hidden_norm(joint_sizes, False, layer_norm))
        _init_final(self.joint_layers[-1], final_init)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.joint_layers(torch.cat([self.state_layers(observation), action], dim=-1))


def make_critic(
    *,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
    hidden_sizes: Sequence[int] = (400, 300),
    batch_norm: bool = True,
    final_init: float = 3e-3,
    action_layer: int = 1,
    layer_norm: bool = False,
    bn_momentum: float = 0.1,
    bn_after_relu: bool = False,
) -> ValueOperator:
    """Action-value critic: reads ``"observation"`` and ``"action"``, writes ``"state_action_value"``.

    Args:
        observation_spec: spec of the ``"observation"`` entry.
        action_spec: action spec (its last dim is the action size).
        hidden_sizes: widths of the hidden layers (at least two). Default ``(400, 300)`` (paper).
        batch_norm: normalise the layers before the action input. Default ``True`` (paper).
        final_init: half-width of the uniform init of the output layer. Default ``3e-3`` (paper).
        action_layer: number of state-only hidden layers before the action joins. Default ``1`` (paper:
            the action enters at the second hidden layer); ``0`` concatenates it to the input.
        layer_norm: LayerNorm after every hidden Linear, before and after the action joins (exclusive
            with ``batch_norm``). Default ``False``.
        bn_momentum: batch norm's running-statistics momentum. Default ``0.1`` (PyTorch's).
        bn_after_relu: the state layers' batch norm after their ReLU instead of before it (needs
            ``batch_norm``). Default ``False``.

    Example:
        >>> from ddpg_trl.envs import make_dmcontrol_env
        >>> env = make_dmcontrol_env("cartpole", "swingup")
        >>> critic = make_critic(observation_spec=env.observation_spec["observation"],
        ...                      action_spec=env.action_spec).eval()
        >>> critic(env.rand_step(env.reset()))["state_action_value"].shape
        torch.Size([1])
    """
    net = CriticNet(observation_spec.shape[-1], action_spec.shape[-1], hidden_sizes, batch_norm, final_init,
                    action_layer, layer_norm, bn_momentum, bn_after_relu)
    return ValueOperator(net, in_keys=["observation", "action"])


# -- pixel networks -------------------------------------------------------------------------------------

class BatchNorm2d(nn.BatchNorm2d):
    """``BatchNorm2d`` that also takes one unbatched image ``[C, H, W]`` (a single env acting)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x[None])[0] if x.dim() == 3 else super().forward(x)


class PixelEncoder(nn.Module):
    """The paper's convolutional trunk: conv layers without pooling, flattened to one feature vector.

    Args:
        in_channels: channels of the stacked observation (9 for three RGB frames).
        image_size: height and width of the frames.
        channels: filters per conv layer. Paper: three layers of 32.
        kernel_size: kernel of every conv layer (the paper does not give it).
        strides: stride per layer (the paper does not give them).
        batch_norm: normalise after each conv layer.
        trunk_features: ``None`` (paper) passes the flattened conv output on; a number adds DrQ-v2's
            trunk, Linear to that many features, LayerNorm, tanh.
    """

    def __init__(self, in_channels: int, image_size: int, channels: Sequence[int] = (32, 32, 32),
                 kernel_size: int = 3, strides: Sequence[int] = (2, 2, 2), batch_norm: bool = True,
                 trunk_features: int | None = None) -> None:
        super().__init__()
        norm = dict(norm_class=BatchNorm2d, norm_kwargs=[{"num_features": c} for c in channels]) if batch_norm else {}
        self.conv = ConvNet(in_features=in_channels, num_cells=list(channels), kernel_sizes=kernel_size,
                            strides=list(strides), activation_class=nn.ReLU, **norm)
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, in_channels, image_size, image_size)).shape[-1]
        self.trunk = (nn.Sequential(nn.Linear(flat, trunk_features), nn.LayerNorm(trunk_features), nn.Tanh())
                      if trunk_features else nn.Identity())
        self.out_features = trunk_features or flat

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.trunk(self.conv(pixels))


class PixelActorNet(nn.Module):
    """mu(pixels[, features]): conv encoder, then (BN) fully connected layers, pre-tanh action."""

    def __init__(self, encoder: PixelEncoder, feature_dim: int, action_dim: int, hidden_sizes: Sequence[int],
                 batch_norm: bool, final_init: float, layer_norm: bool = False) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = _mlp(encoder.out_features + feature_dim, hidden_sizes, action_dim, batch_norm, final_init,
                         layer_norm)

    def forward(self, pixels: torch.Tensor, *features: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.encoder(pixels), *features], dim=-1))


class PixelCriticNet(nn.Module):
    """Q(pixels[, features], a): conv encoder, then :class:`CriticNet`'s layers (the action joining late)."""

    def __init__(self, encoder: PixelEncoder, feature_dim: int, action_dim: int, hidden_sizes: Sequence[int],
                 batch_norm: bool, final_init: float, action_layer: int, layer_norm: bool = False) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = CriticNet(encoder.out_features + feature_dim, action_dim, hidden_sizes, batch_norm,
                              final_init, action_layer, layer_norm)

    def forward(self, pixels: torch.Tensor, *rest: torch.Tensor) -> torch.Tensor:
        *features, action = rest
        return self.head(torch.cat([self.encoder(pixels), *features], dim=-1), action)


def _pixel_inputs(observation_spec, pixel_key: str) -> tuple[list[str], int, int, int]:
    """In-keys (pixels first, then the feature vector when there is one), channels, size, feature width."""
    pixels = observation_spec[pixel_key]
    keys, feature_dim = [pixel_key], 0
    if "observation" in observation_spec.keys():
        keys.append("observation")
        feature_dim = observation_spec["observation"].shape[-1]
    return keys, pixels.shape[-3], pixels.shape[-1], feature_dim


def reads_pixels(factory):
    """Declare that a network factory's modules read ``"pixels"``: start-up checks then ask the env factory
    named in ``env._target_`` to declare that it renders them (``ddpg_trl.pixel_env.pixel_observations``).

    Example:
        >>> @reads_pixels
        ... def make_my_pixel_actor(*, observation_spec, action_spec, **kwargs): ...
        >>> make_my_pixel_actor.reads_pixels
        True
    """
    factory.reads_pixels = True
    return factory


@reads_pixels
def make_pixel_actor(
    *,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
    hidden_sizes: Sequence[int] = (200, 200),
    channels: Sequence[int] = (32, 32, 32),
    kernel_size: int = 3,
    strides: Sequence[int] = (2, 2, 2),
    batch_norm: bool = True,
    final_init: float = 3e-4,
    trunk_features: int | None = None,
    layer_norm: bool = False,
    pixel_key: str = "pixels",
) -> TensorDictSequential:
    """Deterministic policy from pixels (and features, when the env keeps ``"observation"``).

    Args:
        observation_spec: the env's whole observation spec (pixels, and features for pixels + features).
        action_spec: bounded action spec; its bounds scale the tanh output.
        hidden_sizes: fully connected layers after the encoder. Paper: ``(200, 200)``.
        channels: filters per conv layer. Paper: ``(32, 32, 32)``.
        kernel_size: conv kernel size.
        strides: conv strides.
        batch_norm: batch normalization in the encoder and the fully connected layers. Paper: on.
        final_init: half-width of the output layer's uniform init. Paper (pixels): ``3e-4``.
        trunk_features: see :class:`PixelEncoder` (``None``: the paper's, no trunk).
        layer_norm: LayerNorm after every hidden Linear of the fully connected layers (exclusive with
            ``batch_norm``), as in :func:`make_actor`.
        pixel_key: the pixel entry.

    Example:
        >>> from ddpg_trl.pixel_env import make_dmcontrol_pixel_env
        >>> env = make_dmcontrol_pixel_env("cartpole", "swingup")
        >>> actor = make_pixel_actor(observation_spec=env.observation_spec, action_spec=env.action_spec).eval()
        >>> actor(env.reset())["action"].shape
        torch.Size([1])
    """
    keys, in_channels, size, feature_dim = _pixel_inputs(observation_spec, pixel_key)
    encoder = PixelEncoder(in_channels, size, channels, kernel_size, strides, batch_norm, trunk_features)
    net = PixelActorNet(encoder, feature_dim, action_spec.shape[-1], hidden_sizes, batch_norm, final_init,
                        layer_norm)
    return TensorDictSequential(
        TensorDictModule(net, in_keys=keys, out_keys=["action_preactivation"]),
        TanhModule(in_keys=["action_preactivation"], out_keys=["action"], spec=action_spec),
    )


@reads_pixels
def make_pixel_critic(
    *,
    observation_spec: TensorSpec,
    action_spec: TensorSpec,
    hidden_sizes: Sequence[int] = (200, 200),
    channels: Sequence[int] = (32, 32, 32),
    kernel_size: int = 3,
    strides: Sequence[int] = (2, 2, 2),
    batch_norm: bool = True,
    final_init: float = 3e-4,
    action_layer: int = 1,
    trunk_features: int | None = None,
    layer_norm: bool = False,
    pixel_key: str = "pixels",
) -> ValueOperator:
    """Action-value critic from pixels (and features): its own encoder, then the action joining at
    hidden layer ``action_layer`` as in the low-dimensional critic.

    Args:
        observation_spec: the env's whole observation spec.
        action_spec: action spec.
        hidden_sizes: fully connected layers after the encoder. Paper: ``(200, 200)``.
        channels: filters per conv layer.
        kernel_size: conv kernel size.
        strides: conv strides.
        batch_norm: batch normalization in the encoder and before the action input.
        final_init: half-width of the output layer's uniform init.
        action_layer: state-only hidden layers before the action joins (paper: 1).
        trunk_features: see :class:`PixelEncoder`.
        layer_norm: LayerNorm after every hidden Linear of the fully connected layers, as in :class:`CriticNet`.
        pixel_key: the pixel entry.

    Example:
        >>> from ddpg_trl.pixel_env import make_dmcontrol_pixel_env
        >>> env = make_dmcontrol_pixel_env("cartpole", "swingup")
        >>> critic = make_pixel_critic(observation_spec=env.observation_spec, action_spec=env.action_spec)
        >>> critic.eval()(env.rand_step(env.reset()))["state_action_value"].shape
        torch.Size([1])
    """
    keys, in_channels, size, feature_dim = _pixel_inputs(observation_spec, pixel_key)
    encoder = PixelEncoder(in_channels, size, channels, kernel_size, strides, batch_norm, trunk_features)
    net = PixelCriticNet(encoder, feature_dim, action_spec.shape[-1], hidden_sizes, batch_norm, final_init,
                         action_layer, layer_norm)
    return ValueOperator(net, in_keys=[*keys, "action"])


class SharedEncoder(nn.Module):
    """Another network's encoder, used without training it: its features come out detached and its
    parameters stay out of this module's ``parameters()`` and ``state_dict()`` (the owner trains and saves
    them). With the critic as owner this is the shared-encoder scheme of SAC-AE and DrQ."""

    def __init__(self, encoder: nn.Module) -> None:
        super().__init__()
        self._owner = [encoder]  # in a list, so that nn.Module does not register it
        if hasattr(encoder, "out_features"):
            self.out_features = encoder.out_features

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self._owner[0](*inputs)


def _encoder_holder(network: nn.Module, role: str) -> nn.Module:
    """The first submodule of ``network`` with a child module named ``encoder`` (depth first, ``network``
    included; a child, not an attribute, since TensorDictModule forwards attribute reads to its module)."""
    for module in network.modules():
        if isinstance(dict(module.named_children()).get("encoder"), nn.Module):
            return module
    raise TypeError(f"network.shared_encoder needs an `encoder` submodule in the {role}: "
                    f"{type(network).__name__} has none (the pixel networks, network=conv, have one)")


def share_encoder(actor: nn.Module, critic: nn.Module) -> None:
    """Make ``actor`` read the encoder of ``critic``: one encoder, trained by the critic's loss only.

    Each network is searched for its first submodule with a child module named ``encoder`` (the pixel networks of
    :func:`make_pixel_actor` and :func:`make_pixel_critic` have one; so may networks of your own); the
    actor's is replaced by a :class:`SharedEncoder` of the critic's (their features must have the same shape).

    Example:
        >>> share_encoder(actor, critic)                                             # doctest: +SKIP
        >>> any(p is q for p in actor.parameters() for q in critic.parameters())     # doctest: +SKIP
        False
    """
    actor_net, critic_net = _encoder_holder(actor, "actor"), _encoder_holder(critic, "critic")
    actor_net.encoder = SharedEncoder(critic_net.encoder)
