"""Videos of test episodes: frames rendered from the simulator while the policy acts, written as mp4.

Example:
    >>> frames = []
    >>> run_test_episodes(env, actor, 1, on_step=frame_recorder(env, frames, size=128))  # doctest: +SKIP
    >>> write_mp4("episode.mp4", frames, fps=30)                                       # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from torchrl.envs import EnvBase, TransformedEnv


def frame_recorder(env: EnvBase, frames: list[np.ndarray], size: int = 128) -> Callable:
    """A rollout callback that appends the env's current picture (``H x W x 3`` uint8) to ``frames``.

    Args:
        env: a dm_control env (rendered at ``size`` x ``size`` from camera 0, or a pixel env's camera, at
            most its offscreen buffer's size) or a Gymnasium env made with
            ``render_mode="rgb_array"`` (rendered at its own size).
        frames: the list to fill.
        size: height and width of dm_control frames.

    Raises:
        ValueError: if the env cannot render.
    """
    inner = (env.base_env if isinstance(env, TransformedEnv) else env)._env
    if hasattr(inner, "physics"):  # dm_control
        # A pixel env's offscreen buffer is sized to its observations; frames cannot be larger.
        offscreen = inner.physics.model.vis.global_
        size = min(size, offscreen.offwidth, offscreen.offheight)
        camera = getattr(inner, "_render_kwargs", {}).get("camera_id", 0)

        def render():
            return inner.physics.render(height=size, width=size, camera_id=camera)
    elif getattr(inner, "render_mode", None) == "rgb_array":  # Gymnasium
        render = inner.render
    else:
        raise ValueError(f"cannot render {type(inner).__name__}: videos need dm_control or a Gymnasium env "
                         "made with render_mode='rgb_array'")
    return lambda *_: frames.append(np.asarray(render(), dtype=np.uint8).copy())


def write_mp4(path: str | Path, frames: Sequence[np.ndarray], fps: int = 30) -> Path:
    """Encode ``frames`` (``H x W x 3`` uint8 each) as an H.264 mp4 at ``fps``.

    Args:
        path: the output file (its directory is created).
        frames: the pictures, all of one size.
        fps: frames per second.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames[0].shape[:2]
    with av.open(str(path), mode="w") as container:
        stream = container.add_stream("libx264", rate=Fraction(fps))
        # H.264 with yuv420p needs even sizes.
        stream.width, stream.height, stream.pix_fmt = width - width % 2, height - height % 2, "yuv420p"
        for frame in frames:
            picture = av.VideoFrame.from_ndarray(frame[: stream.height, : stream.width], format="rgb24")
            container.mux(stream.encode(picture))
        container.mux(stream.encode())  # flush
    return path
