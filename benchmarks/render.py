"""Pixel-observation frames/s on cartpole_swingup: dm_control's default rendering, the tuned setting
(`configure_offscreen(..., quality="fast")`), raw MuJoCo (`mujoco.Renderer` with the same settings) and
ddpg_trl's pixel env (tuned setting, one reused camera, TorchRL transforms), at 64x64 and 84x84, plus how
faithful the tuned frames are to the default ones on four domains.

    python benchmarks/render.py [--rounds 7] [--seconds 0.4] [--sizes 64 84]

Every frame is one control step of the dm_control env (`env.step` with a random action: one 10 ms
physics step for cartpole, plus observation and reward) followed by one render from camera 0, for all
three variants alike. The variants run in alternating chunks (default, tuned, raw, default, ...) and
the medians are reported, because the machine is shared. Writes benchmarks/results/render.json.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result  # noqa: E402

import ddpg_trl  # noqa: E402,F401  (chooses MUJOCO_GL before dm_control imports)
from ddpg_trl.rendering import (  # noqa: E402
    FAITHFUL_CHANNEL_SHIFT,
    FAITHFUL_MEAN_ABS_DIFF,
    compare_to_default,
    configure_offscreen,
    require_gl_backend,
)

# Domains for the faithfulness check and the render-only speed-ups: camera 0 except quadruped's side view.
DOMAINS = [("cartpole", "swingup", 0), ("cheetah", "run", 0), ("walker", "walk", 0), ("quadruped", "walk", 2)]


def make_env_variant(size: int, quality: str = "fast"):
    """One step of ddpg_trl's pixel env (agent stacking, action repeat 1: one render per step), with
    TorchRL's transforms, CatFrames and episode bookkeeping included."""
    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env

    env = make_dmcontrol_pixel_env("cartpole", "swingup", size=size, stack_mode="agent", action_repeat=1, seed=0,
                                   render_quality=quality)
    state = {"td": env.reset()}

    def frame(with_step: bool = True):
        _, state["td"] = env.step_and_maybe_reset(env.rand_action(state["td"]))

    frame.settings = None
    return frame


def make_variant(name: str, size: int, domain: str = "cartpole", task: str = "swingup", camera: int = 0):
    """A callable that does one control step and renders one frame with the named variant."""
    if name.startswith("env"):
        return make_env_variant(size, "aliased" if name == "env_aliased" else "fast")
    import mujoco
    import numpy as np
    from dm_control import suite

    env = suite.load(domain, task, task_kwargs={"random": 0})
    physics = env.physics
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    settings = configure_offscreen(physics, size, size, quality="default" if name == "default" else "fast")
    if name == "raw":
        renderer = mujoco.Renderer(physics.model.ptr, size, size)

        def render():
            renderer.update_scene(physics.data.ptr, camera=camera)
            return renderer.render()
    else:
        def render():
            return physics.render(height=size, width=size, camera_id=camera)
    env.reset()

    def frame(with_step: bool = True):
        if with_step and env.step(rng.uniform(spec.minimum, spec.maximum)).last():
            env.reset()
        return render()

    frame.settings = settings
    return frame


def chunk_fps(frame, seconds: float, **kwargs) -> float:
    """Frames/s of ``frame`` over a chunk of about ``seconds``."""
    n, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        frame(**kwargs)
        n += 1
    return n / elapsed


def alternate(frames: dict, rounds: int, seconds: float, **kwargs) -> dict:
    """Median frames/s of each variant, measured in alternating chunks."""
    for frame in frames.values():  # the first render builds the GL context
        for _ in range(3):
            frame(**kwargs)
    fps = {name: [] for name in frames}
    for _ in range(rounds):
        for name, frame in frames.items():
            fps[name].append(chunk_fps(frame, seconds, **kwargs))
    return {name: statistics.median(v) for name, v in fps.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7, help="alternating rounds per size")
    parser.add_argument("--seconds", type=float, default=0.4, help="length of one variant's chunk")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 84])
    args = parser.parse_args()
    backend = require_gl_backend()
    import torch

    torch.set_num_threads(1)  # as training runs (threads=1): torch and llvmpipe's threads share the cores
    started = time.perf_counter()

    by_size = {}
    for size in args.sizes:
        frames = {name: make_variant(name, size) for name in ("default", "tuned", "raw", "env", "env_aliased")}
        fps = alternate(frames, args.rounds, args.seconds)
        by_size[size] = {
            "fps_default": round(fps["default"], 1), "fps_tuned": round(fps["tuned"], 1),
            "fps_raw": round(fps["raw"], 1), "fps_env": round(fps["env"], 1),
            "tuned_over_default": round(fps["tuned"] / fps["default"], 2),
            "tuned_over_raw": round(fps["tuned"] / fps["raw"], 2),
            "env_over_default": round(fps["env"] / fps["default"], 2),
            "env_over_raw": round(fps["env"] / fps["raw"], 2),
            "fps_env_aliased": round(fps["env_aliased"], 1),
            "env_aliased_over_default": round(fps["env_aliased"] / fps["default"], 2),
            "vis_default": frames["default"].settings, "vis_tuned": frames["tuned"].settings,
        }

    # Faithfulness and render-only speed-up (no physics step) of the tuned setting on several domains.
    domains = {}
    for domain, task, camera in DOMAINS:
        for size in args.sizes:
            diff = compare_to_default(domain, task, height=size, width=size, camera_id=camera)
            frames = {name: make_variant(name, size, domain, task, camera) for name in ("default", "tuned")}
            fps = alternate(frames, 3, args.seconds / 2, with_step=False)
            domains[f"{domain}_{task}/{size}x{size}"] = {
                "camera_id": camera, "mean_abs_diff": round(diff["mean_abs_diff"], 3),
                "max_channel_shift": round(diff["max_channel_shift"], 3), "faithful": diff["faithful"],
                "render_fps_default": round(fps["default"], 1), "render_fps_tuned": round(fps["tuned"], 1),
                "render_speedup": round(fps["tuned"] / fps["default"], 2)}

    head = by_size[args.sizes[0]]
    result = {
        "task": "cartpole_swingup", "camera_id": 0, "gl_backend": backend,
        "per_frame": "one dm_control control step (env.step, random action) + one render",
        **head,
        "faithfulness": {**{k: v for k, v in domains[f"cartpole_swingup/{args.sizes[0]}x{args.sizes[0]}"].items()
                            if k in ("mean_abs_diff", "max_channel_shift", "faithful")},
                         "threshold_mean_abs_diff": FAITHFUL_MEAN_ABS_DIFF,
                         "threshold_max_channel_shift": FAITHFUL_CHANNEL_SHIFT,
                         "states": 12, "units": "0..255 pixel levels, vs the default render of the same state"},
        **{f"{s}x{s}": by_size[s] for s in args.sizes[1:]},
        "domains": domains,
        "rounds": args.rounds, "chunk_seconds": args.seconds,
        "wall_s": round(time.perf_counter() - started, 1),
        "note": ("medians of alternating chunks; the machine was shared with a background job on every core, "
                 "so absolute frames/s are depressed and noisy: compare the ratios within this run. "
                 "render_fps_* are render-only (no physics step)."),
    }
    write_result("render", result)


if __name__ == "__main__":
    main()
