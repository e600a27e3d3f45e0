"""Small user-defined components, as a researcher would write them, to test the plug-in contracts."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import TanhModule, ValueOperator

from ddpg_trl.networks import reads_pixels
from ddpg_trl.pixel_env import pixel_observations


def make_linear_actor(*, observation_spec, action_spec, **unused):
    """A linear policy: same call contract as ``ddpg_trl.networks.make_actor``."""
    net = nn.Linear(observation_spec.shape[-1], action_spec.shape[-1])
    return _Seq(
        TensorDictModule(net, in_keys=["observation"], out_keys=["pre"]),
        TanhModule(in_keys=["pre"], out_keys=["action"], spec=action_spec),
    )


class _Seq(nn.Module):
    """Run tensordict modules in order (a plain alternative to TensorDictSequential)."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, *modules):
        super().__init__()
        self.mods = nn.ModuleList(modules)

    def forward(self, td):
        for m in self.mods:
            td = m(td)
        return td


class ConstantNoise(TensorDictModuleBase):
    """Adds a fixed offset to the action while exploring; counts the frames it was stepped by."""

    def __init__(self, spec, offset: float = 0.5):
        super().__init__()
        self.in_keys = ["action"]
        self.out_keys = ["action"]
        self.spec = spec
        self.offset = offset
        self.frames = 0

    def forward(self, td):
        if exploration_type() in (ExplorationType.RANDOM, None):
            td.set("action", self.spec.project(td.get("action") + self.offset))
        return td

    def step(self, frames: int = 1) -> None:
        self.frames += frames


def make_scaled_reward_env(*, scale: float, **kwargs):
    """dm_control from states with every reward multiplied by ``scale`` (TorchRL's ``RewardScaling``): an env
    whose rewards lie outside the task's declared ``reward_range``."""
    from torchrl.envs import RewardScaling

    from ddpg_trl.envs import make_dmcontrol_env

    env = make_dmcontrol_env(**kwargs)
    env.append_transform(RewardScaling(loc=0.0, scale=scale))
    return env


def _gray_pixel_env(**kwargs):
    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env

    return make_dmcontrol_pixel_env(**{**kwargs, "grayscale": True})


# A pixel env of one's own: dm_control frames in grayscale, declared as observing pixels for the start-up checks.
make_gray_pixel_env = pixel_observations(_gray_pixel_env)


def make_undeclared_pixel_env(**kwargs):
    """The same env without the declaration: start-up checks cannot know that it renders pixels."""
    return _gray_pixel_env(**kwargs)


class NoiseRecordingPolicy(TensorDictModuleBase):
    """A policy of one's own (the ``policy`` node): the actor, then the exploration module, keeping the noise
    it added under ``"noise"`` in every collected transition."""

    def __init__(self, actor, exploration):
        super().__init__()
        self.actor, self.exploration = actor, exploration
        self.in_keys = list(actor.in_keys)
        self.out_keys = ["action", "noise"]

    def forward(self, td):
        td = self.actor(td)
        mean = td.get("action").clone()
        td = self.exploration(td)
        td.set("noise", td.get("action") - mean)
        return td


class _TinyPixelNet(nn.Module):
    """pixels (and an action) -> out: a small conv encoder under ``encoder``, then one Linear."""

    def __init__(self, in_channels: int, out_features: int, action_dim: int = 0):
        super().__init__()
        self.encoder = nn.Sequential(nn.Conv2d(in_channels, 4, 3, stride=2), nn.ReLU(), nn.AdaptiveAvgPool2d(1),
                                     nn.Flatten(-3))
        self.head = nn.Linear(4 + action_dim, out_features)

    def forward(self, pixels, *action):
        return self.head(torch.cat([self.encoder(pixels), *action], dim=-1))


@reads_pixels
def make_tiny_pixel_actor(*, observation_spec, action_spec, **unused):
    """A pixel actor of one's own, with an ``encoder`` that ``network.shared_encoder`` can share."""
    net = _TinyPixelNet(observation_spec["pixels"].shape[-3], action_spec.shape[-1])
    return TensorDictSequential(TensorDictModule(net, in_keys=["pixels"], out_keys=["pre"]),
                                TanhModule(in_keys=["pre"], out_keys=["action"], spec=action_spec))


@reads_pixels
def make_tiny_pixel_critic(*, observation_spec, action_spec, **unused):
    net = _TinyPixelNet(observation_spec["pixels"].shape[-3], 1, action_spec.shape[-1])
    return ValueOperator(net, in_keys=["pixels", "action"])
