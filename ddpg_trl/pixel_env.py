"""dm_control tasks observed through pixels: rendering, action repeat and TorchRL's image transforms.

Two ways of stacking frames, both common in the literature (``stack_mode``):

``"paper"``
    DDPG's own: each action is repeated ``action_repeat`` times and the observation holds the renderings
    made after each of those simulator steps (3 x RGB = 9 channels at action repeat 3).
``"agent"``
    The later convention (PlaNet, CURL, DrQ, DrQ-v2): the action is repeated ``action_repeat`` times
    with one rendering after the last step, and the observation stacks the last ``frame_stack`` agent
    observations (TorchRL's ``CatFrames``); the first observation of an episode is repeated to fill
    the stack.

The pixel entry is ``"pixels"``: float32 in [0, 1], shape ``[frame_stack * C, size, size]`` with frames
oldest first (C = 3, or 1 with ``grayscale``). With ``state=True`` the low-dimensional features are
kept too, as one vector under ``"observation"`` (the paper's pixels + features setting).
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np
from dm_control import suite
from dm_control.suite.wrappers import pixels as dm_pixels
from dm_env import specs
from torchrl.envs import (
    CatFrames,
    CatTensors,
    Compose,
    DoubleToFloat,
    FlattenObservation,
    GrayScale,
    InitTracker,
    Resize,
    RewardSum,
    StepCounter,
    ToTensorImage,
    TransformedEnv,
)

from ddpg_trl.envs import PHYSICS_ERROR_KEY, StableDMControlWrapper

PIXELS_KEY = "pixels"
STACK_MODES = ("paper", "agent")
# Cameras that show the whole body; every other domain's camera 0 does.
DEFAULT_CAMERAS = {"quadruped": 2}


class RepeatedPixels(dm_pixels.Wrapper):
    """A dm_control environment that repeats each action and adds a ``"pixels"`` observation.

    ``"pixels"`` is uint8 ``[K, H, W, 3]``: with ``render_every_step`` the ``K = repeat`` renderings made
    after each repeated simulator step, otherwise ``K = 1`` rendering after the last one (no time is
    spent rendering frames nobody sees). The reset observation repeats its single rendering ``K``
    times. Rewards of the repeated steps are summed; an episode that ends inside a repeat stops there and
    its missing renderings repeat the last one.

    Frames are drawn by one ``mujoco.Renderer`` on the calling thread, with the model's offscreen
    settings (see :func:`ddpg_trl.rendering.configure_offscreen`): the same pixels as
    ``physics.render``, without a new camera and scene per call and without dm_control's hand-off of
    every OpenGL call to its render thread.

    Args:
        env: a dm_control ``control.Environment``.
        repeat: simulator steps per action.
        render_every_step: render after every repeated step (the paper's observation).
        height: frame height.
        width: frame width.
        camera_id: the camera to render from.
        pixels_only: drop the low-dimensional observations.
    """

    def __init__(self, env, *, repeat: int, render_every_step: bool, height: int, width: int,
                 camera_id: int, pixels_only: bool) -> None:
        if repeat < 1:
            raise ValueError(f"action_repeat must be >= 1, got {repeat}")
        # The parent's __init__ is skipped: it renders once through physics.render only to learn the frame
        # shape, which starts dm_control's own GL context and render thread for nothing. These are the
        # attributes it sets (TorchRL recognises the class, so seeding reaches the inner task).
        self._env, self._pixels_only, self._observation_key = env, pixels_only, PIXELS_KEY
        self._render_kwargs = {"height": height, "width": width, "camera_id": camera_id}
        self._observation_is_dict = True
        self._observation_spec = collections.OrderedDict() if pixels_only else env.observation_spec().copy()
        self._repeat, self._render_every_step = repeat, render_every_step
        self._frames_per_step = repeat if render_every_step else 1
        self._camera_id = camera_id
        self._renderer = mujoco.Renderer(env.physics.model.ptr, height, width)
        self._observation_spec[PIXELS_KEY] = specs.Array(
            shape=(self._frames_per_step, height, width, 3), dtype=np.uint8, name=PIXELS_KEY)

    @property
    def renderer(self) -> mujoco.Renderer:
        """The ``mujoco.Renderer`` that draws the frames (e.g. to time it alone, or draw extra views)."""
        return self._renderer

    def _new_frames(self) -> np.ndarray:
        # A fresh array per step: TorchRL wraps it without copying, so it must not be reused.
        return np.empty(self._observation_spec[PIXELS_KEY].shape, dtype=np.uint8)

    def _render(self, out: np.ndarray) -> None:
        self._renderer.update_scene(self._env.physics.data.ptr, camera=self._camera_id)
        self._renderer.render(out=out)

    def _with_pixels(self, time_step, frames: np.ndarray, rendered: int):
        frames[rendered:] = frames[rendered - 1]  # an episode that ended inside the repeat
        if self._pixels_only:
            observation = collections.OrderedDict()
        else:
            observation = collections.OrderedDict(time_step.observation)
        observation[PIXELS_KEY] = frames
        return time_step._replace(observation=observation)

    def reset(self):
        time_step, frames = self._env.reset(), self._new_frames()
        self._render(frames[0])
        return self._with_pixels(time_step, frames, 1)

    def step(self, action):
        frames, rendered, reward = self._new_frames(), 0, 0.0
        for _ in range(self._repeat):
            time_step = self._env.step(action)
            reward += time_step.reward or 0.0
            if self._render_every_step:
                self._render(frames[rendered])
                rendered += 1
            if time_step.last():
                break
        if not self._render_every_step:
            self._render(frames[0])
            rendered = 1
        return self._with_pixels(time_step._replace(reward=reward), frames, rendered)

    def close(self) -> None:
        self._renderer.close()
        self._env.close()


def pixel_observations(factory):
    """Declare that an env factory's envs observe ``"pixels"`` (what ``obs=pixels`` and the pixel networks
    need): start-up checks read the mark from the factory named in ``env._target_``.

    Example:
        >>> @pixel_observations
        ... def make_my_pixel_env(*, seed=None, **kwargs): ...
        >>> make_my_pixel_env.pixel_observations
        True
    """
    factory.pixel_observations = True
    return factory


@pixel_observations
def make_dmcontrol_pixel_env(
    domain: str,
    task: str,
    *,
    size: int = 64,
    render_size: int | None = None,
    camera_id: int | None = None,
    stack_mode: str = "paper",
    action_repeat: int = 3,
    frame_stack: int = 3,
    grayscale: bool = False,
    state: bool = False,
    render_quality: str = "fast",
    max_episode_steps: int | None = None,
    seed: int | None = None,
    device: str = "cpu",
) -> TransformedEnv:
    """Build a DeepMind Control Suite task observed through pixels (optionally with its features).

    Args:
        domain: suite domain, e.g. ``"cartpole"``.
        task: task within the domain, e.g. ``"swingup"``.
        size: height and width of the observed frames. Default 64 (paper).
        render_size: height and width rendered before TorchRL's ``Resize``; ``None`` renders at ``size``
            (no resize).
        camera_id: camera to render from; ``None`` picks the domain's usual one (2 for quadruped, else 0).
        stack_mode: ``"paper"`` (renderings inside one repeated action) or ``"agent"`` (last agent
            observations), see the module docstring.
        action_repeat: simulator steps per agent action. Paper: 3.
        frame_stack: frames per observation; in ``"paper"`` mode it must equal ``action_repeat``.
        grayscale: observe luminance only (1 channel per frame).
        state: keep the low-dimensional features as ``"observation"`` (pixels + features).
        render_quality: ``"fast"`` (offscreen buffer sized to the frame, see
            :func:`ddpg_trl.rendering.configure_offscreen`), ``"aliased"`` (``"fast"`` without
            multisampling) or ``"default"`` (dm_control's settings).
        max_episode_steps: optional cap on agent steps per episode; ``None`` keeps the suite's limit
            (1000 simulator steps, i.e. ``1000 / action_repeat`` agent steps).
        seed: environment seed; ``None`` leaves it unseeded.
        device: device of the produced tensors.

    Raises:
        RenderBackendError: when no headless OpenGL backend works.
        ValueError: on an unknown ``stack_mode`` or a paper-mode stack that differs from the repeat.

    Example:
        >>> env = make_dmcontrol_pixel_env("cartpole", "swingup", seed=0)
        >>> env.observation_spec["pixels"].shape
        torch.Size([9, 64, 64])
    """
    from ddpg_trl.rendering import configure_offscreen, require_gl_backend

    if stack_mode not in STACK_MODES:
        raise ValueError(f"env.stack_mode must be one of {', '.join(STACK_MODES)}, got {stack_mode!r}")
    if stack_mode == "paper" and frame_stack != action_repeat:
        raise ValueError(f"env.stack_mode=paper stacks the renderings of one repeated action, so "
                         f"env.frame_stack ({frame_stack}) must equal env.action_repeat ({action_repeat})")
    if size < 1 or frame_stack < 1:
        raise ValueError(f"env.size and env.frame_stack must be >= 1, got {size} and {frame_stack}")
    require_gl_backend()
    render_size = render_size or size
    camera_id = DEFAULT_CAMERAS.get(domain, 0) if camera_id is None else camera_id
    dm_env = suite.load(domain, task)
    configure_offscreen(dm_env.physics, render_size, render_size, quality=render_quality)
    paper = stack_mode == "paper"
    wrapped = RepeatedPixels(dm_env, repeat=action_repeat, render_every_step=paper, height=render_size,
                             width=render_size, camera_id=camera_id, pixels_only=not state)
    base = StableDMControlWrapper(wrapped, device=device)
    base.fast_encoding()  # the observation layout never changes: encode numpy to tensors without re-checking

    transforms = [InitTracker(), StepCounter(max_steps=max_episode_steps), DoubleToFloat(), RewardSum()]
    features = [k for k in base.observation_spec.keys() if k not in (PIXELS_KEY, PHYSICS_ERROR_KEY)]
    if features:  # pixels + features: one float32 feature vector, as in the state-based setting
        transforms.append(CatTensors(in_keys=features, out_key="observation", del_keys=True))
    # [K, H, W, 3] uint8 -> [K, 3, H, W] float in [0, 1]
    transforms.append(ToTensorImage(in_keys=[PIXELS_KEY], from_int=True))
    if render_size != size:
        transforms.append(Resize(size, size, in_keys=[PIXELS_KEY]))
    if grayscale:
        transforms.append(GrayScale(in_keys=[PIXELS_KEY]))
    if not paper:
        transforms.append(CatFrames(N=frame_stack, dim=-4, in_keys=[PIXELS_KEY]))
    # [frames, C, H, W] -> [frames * C, H, W]: the stack becomes channels, oldest frame first
    transforms.append(FlattenObservation(first_dim=-4, last_dim=-3, in_keys=[PIXELS_KEY]))
    env = TransformedEnv(base, Compose(*transforms))
    if seed is not None:
        env.set_seed(seed)
    return env
