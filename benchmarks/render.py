"""Pixel-observation frames/s on cartpole_swingup: dm_control's default rendering, the tuned setting
(`configure_offscreen(..., quality="fast")`), raw MuJoCo (`mujoco.Renderer` with the same settings) and
ddpg_trl's pixel env (tuned setting, TorchRL transforms), at 64x64 and 84x84, plus how faithful the
tuned frames are to the default ones on four domains.

`default` runs as dm_control does out of the box, Mesa rasterizing on one thread per core; every other
variant runs with ddpg_trl's `LP_NUM_THREADS=0` (rasterizing on the calling thread), except
`raw_threaded`, raw MuJoCo with Mesa's threads, which shows what that setting is worth.

    python benchmarks/render.py [--rounds 5] [--seconds 1.5] [--sizes 64 84]

Every frame is one control step of the dm_control env (a random action: one 10 ms physics step for
cartpole, plus observation and reward) followed by one render from camera 0, for all variants alike.
Each measurement is a fresh process running one variant alone, because OpenGL contexts in one process
slow each other down when rendering takes turns between them (a training run renders with one). The
variants take turns over several rounds (default, tuned, raw, env, ..., default, ...) and the medians
are reported, because the machine is shared; ratios are medians of each round's ratio, so that a slow
spell of the machine falls on both sides of a ratio. Writes benchmarks/results/render.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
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
    RASTER_THREADS_DEFAULT,
    compare_to_default,
    configure_offscreen,
    require_gl_backend,
)

# Domains for the faithfulness check and the render-only speed-ups: camera 0 except quadruped's side view.
DOMAINS = [("cartpole", "swingup", 0), ("cheetah", "run", 0), ("walker", "walk", 0), ("quadruped", "walk", 2)]


def make_env_variant(size: int, quality: str = "fast", paper: bool = False, bare: bool = False):
    """One step of ddpg_trl's pixel env, with TorchRL's transforms and episode bookkeeping included:
    agent stacking at action repeat 1 (one control step and one render per step, so TorchRL's per-step
    work falls on every frame), or with ``paper`` the paper's setting (``obs=pixels``: three control
    steps and three renders per step). ``bare`` steps the env's TorchRL base (``DMControlWrapper``)
    without any transform, to tell TorchRL's env step from the transforms' work."""
    import torch

    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env

    repeat = 3 if paper else 1
    env = make_dmcontrol_pixel_env("cartpole", "swingup", size=size, stack_mode="paper" if paper else "agent",
                                   action_repeat=repeat, frame_stack=3, seed=0, render_quality=quality)
    if bare:
        env = env.base_env
    actions = torch.rand(4096, *env.action_spec.shape) * 2 - 1  # drawn ahead, like the others' numpy draws
    state = {"td": env.reset(), "n": 0}

    def frame(with_step: bool = True):
        state["td"]["action"] = actions[state["n"] % len(actions)]
        state["n"] += 1
        _, state["td"] = env.step_and_maybe_reset(state["td"])

    frame.settings = None
    frame.frames_per_call = repeat
    return frame


# Variants measured with Mesa's own rasterizer threads (one per core, what LP_NUM_THREADS unset gives)
# instead of ddpg_trl's default.
MESA_THREADED = ("default", "raw_threaded")


def make_variant(name: str, size: int, domain: str = "cartpole", task: str = "swingup", camera: int = 0):
    """A callable that does one control step and renders one frame with the named variant."""
    if name.startswith("env"):
        return make_env_variant(size, "aliased" if name == "env_aliased" else "fast",
                                paper=name.startswith("env_paper"), bare=name.endswith("_bare"))
    import mujoco
    import numpy as np
    from dm_control import suite

    env = suite.load(domain, task, task_kwargs={"random": 0})
    physics = env.physics
    rng = np.random.default_rng(0)
    spec = env.action_spec()
    settings = configure_offscreen(physics, size, size, quality="default" if name == "default" else "fast")
    if name.startswith("raw"):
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
    return n * getattr(frame, "frames_per_call", 1) / elapsed


def measure_alone(variant: str, size: int, seconds: float, domain: str = "cartpole", task: str = "swingup",
                  camera: int = 0, with_step: bool = True) -> dict:
    """Frames/s of one variant in a process of its own (this script with ``--worker``)."""
    cmd = [sys.executable, __file__, "--worker", variant, "--sizes", str(size), "--seconds", str(seconds),
           "--domain", domain, "--task", task, "--camera", str(camera)] + ([] if with_step else ["--no-step"])
    env = dict(os.environ, LP_NUM_THREADS=str(os.cpu_count()) if variant in MESA_THREADED else RASTER_THREADS_DEFAULT)
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def worker(args) -> None:
    import torch

    torch.set_num_threads(1)  # as training runs (threads=1): torch and llvmpipe's threads share the cores
    frame = make_variant(args.worker, args.sizes[0], args.domain, args.task, args.camera)
    for _ in range(20):  # the first renders build the GL context and warm the caches
        frame(with_step=args.step)
    print(json.dumps({"fps": chunk_fps(frame, args.seconds, with_step=args.step), "settings": frame.settings}))


def alternate(variants: list[str], rounds: int, seconds: float, size: int, **kwargs) -> tuple[dict, dict]:
    """Frames/s of each variant in every round (each run alone, taking turns) and its settings."""
    fps, settings = {name: [] for name in variants}, {}
    for _ in range(rounds):
        for name in variants:
            out = measure_alone(name, size, seconds, **kwargs)
            fps[name].append(out["fps"])
            settings[name] = out["settings"]
    return fps, settings


def ratio(fps: dict, a: str, b: str) -> float:
    """Median over rounds of ``a``'s frames/s over ``b``'s in the same round."""
    return round(statistics.median(x / y for x, y in zip(fps[a], fps[b])), 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds of turns per size")
    parser.add_argument("--seconds", type=float, default=1.5, help="length of one measurement")
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 84])
    parser.add_argument("--worker", help=argparse.SUPPRESS)  # internal: measure this variant alone
    parser.add_argument("--domain", default="cartpole", help=argparse.SUPPRESS)
    parser.add_argument("--task", default="swingup", help=argparse.SUPPRESS)
    parser.add_argument("--camera", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--no-step", dest="step", action="store_false", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args)
    backend = require_gl_backend()
    started = time.perf_counter()

    by_size = {}
    for size in args.sizes:
        variants = ["default", "tuned", "raw", "raw_threaded", "env", "env_paper", "env_paper_bare", "env_aliased"]
        fps, settings = alternate(variants, args.rounds, args.seconds, size)
        med = {name: round(statistics.median(v), 1) for name, v in fps.items()}
        by_size[size] = {
            "fps_default": med["default"], "fps_tuned": med["tuned"], "fps_raw": med["raw"],
            "fps_env": med["env"], "fps_env_paper": med["env_paper"], "fps_env_paper_bare": med["env_paper_bare"],
            "fps_raw_threaded": med["raw_threaded"], "fps_env_aliased": med["env_aliased"],
            **{f"{a}_over_{b}": ratio(fps, a, b) for a, b in [
                ("tuned", "default"), ("tuned", "raw"), ("raw", "default"), ("raw", "raw_threaded"),
                ("env", "default"), ("env", "raw"), ("env_paper", "default"), ("env_paper", "raw"),
                ("env_paper_bare", "raw"), ("env_aliased", "default")]},
            "vis_default": settings["default"], "vis_tuned": settings["tuned"],
        }

    # Faithfulness and render-only speed-up (no physics step) of the tuned setting on several domains.
    domains = {}
    for domain, task, camera in DOMAINS:
        for size in args.sizes:
            diff = compare_to_default(domain, task, height=size, width=size, camera_id=camera)
            fps, _ = alternate(["default", "tuned"], 2, args.seconds / 2, size, domain=domain, task=task,
                               camera=camera, with_step=False)
            domains[f"{domain}_{task}/{size}x{size}"] = {
                "camera_id": camera, "mean_abs_diff": round(diff["mean_abs_diff"], 3),
                "max_channel_shift": round(diff["max_channel_shift"], 3), "faithful": diff["faithful"],
                "render_fps_default": round(statistics.median(fps["default"]), 1),
                "render_fps_tuned": round(statistics.median(fps["tuned"]), 1),
                "render_speedup": ratio(fps, "tuned", "default")}

    head = by_size[args.sizes[0]]
    result = {
        "task": "cartpole_swingup", "camera_id": 0, "gl_backend": backend,
        "per_frame": "one dm_control control step (env.step, random action) + one render",
        "variants": {"env": "pixel env, agent stacking, action repeat 1: TorchRL's per-step work on every frame",
                     "env_paper": "pixel env as obs=pixels runs it: paper stacking, 3 control steps and 3 "
                                  "renders per agent step",
                     "env_paper_bare": "as env_paper without any TorchRL transform: DMControlWrapper "
                                       "stepped by step_and_maybe_reset",
                     "env_aliased": "as env, render_quality=aliased (no multisampling)",
                     "raw_threaded": "as raw, with Mesa's rasterizer threads (LP_NUM_THREADS unset)"},
        "raster_threads": {"default": "one per core (Mesa's own)", "raw_threaded": "one per core",
                           "others": f"LP_NUM_THREADS={RASTER_THREADS_DEFAULT} (ddpg_trl's)"},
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
        "note": ("each fps figure is the median over rounds of one variant measured alone in a fresh process, "
                 "the variants taking turns; each ratio the median of the rounds' ratios; render_fps_* are "
                 "render-only (no physics step)."),
    }
    write_result("render", result)


if __name__ == "__main__":
    main()
