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
spell of the machine falls on both sides of a ratio.

Fresh processes carry their own noise (``env_paper_bare``'s ratio to raw was 1.01-1.03 in one run and
0.81-0.82 in the next), too much to judge a 0.9x goal. The ``paired`` section therefore also compares
the pixel env with raw MuJoCo in one process, on the env's own physics and renderer (one GL context),
in 1 s chunks taking turns, with an A/A control (raw against raw); see ``paired_worker``. Writes
benchmarks/results/render.json.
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


def make_env_variant(size: int, quality: str = "fast", paper: bool = False, bare: bool = False,
                     repeat: int | None = None):
    """One step of ddpg_trl's pixel env, with TorchRL's transforms and episode bookkeeping included:
    agent stacking at action repeat 1 (one control step and one render per step, so TorchRL's per-step
    work falls on every frame), or with ``paper`` the paper's setting (``obs=pixels``: three control
    steps and three renders per step); ``repeat`` sets another action repeat. ``bare`` steps the env's
    TorchRL base (``DMControlWrapper``) without any transform, to tell TorchRL's env step from the
    transforms' work. The env is the callable's ``env`` attribute."""
    import torch

    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env

    repeat = repeat or (3 if paper else 1)
    env = make_dmcontrol_pixel_env("cartpole", "swingup", size=size, stack_mode="paper" if paper else "agent",
                                   action_repeat=repeat, frame_stack=repeat if paper else 3, seed=0,
                                   render_quality=quality)
    if bare:
        env = env.base_env
    actions = torch.rand(4096, *env.action_spec.shape) * 2 - 1  # drawn ahead, like the others' numpy draws
    state = {"td": env.reset(), "n": 0}

    def frame(with_step: bool = True):
        state["td"]["action"] = actions[state["n"] % len(actions)]
        state["n"] += 1
        _, state["td"] = env.step_and_maybe_reset(state["td"])

    frame.settings, frame.env = None, env
    frame.frames_per_call = repeat if paper else 1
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


def paired_worker(args) -> None:
    """Frames/s of raw MuJoCo and of the pixel env on one physics and one renderer, in one process.

    Both loops draw with the pixel env's own ``mujoco.Renderer``, so they share the GL context, the
    model's offscreen settings and the process; the only difference is the code around the render. One
    call is one agent step's worth: ``raw`` runs ``--repeat`` dm_control control steps, rendering
    (``update_scene`` and ``render``) after each (``--mode paper``) or after the last (``agent``);
    ``env`` is one ``step_and_maybe_reset`` of the pixel env in that mode. Chunks take turns: raw, env,
    raw again; the second raw chunk is an A/A control that shows how far two identical chunks drift.
    """
    import numpy as np
    import torch

    from ddpg_trl.envs import unwrap_dm_env

    torch.set_num_threads(1)
    paper, repeat = args.mode == "paper", args.repeat
    step = make_env_variant(args.sizes[0], paper=paper, repeat=repeat)
    pixels = step.env.base_env._env  # the RepeatedPixels wrapper inside DMControlWrapper
    renderer, dm_env = pixels.renderer, unwrap_dm_env(pixels)
    rng = np.random.default_rng(0)
    spec = dm_env.action_spec()

    def raw():
        action = rng.uniform(spec.minimum, spec.maximum)
        for i in range(repeat):
            if dm_env.step(action).last():
                dm_env.reset()
            if paper or i == repeat - 1:
                renderer.update_scene(dm_env.physics.data.ptr, camera=0)
                renderer.render()

    raw.frames_per_call = step.frames_per_call
    for _ in range(20):
        raw(), step()
    fps = {"raw": [], "env": [], "raw_again": []}
    for _ in range(args.rounds):
        for name, frame in (("raw", raw), ("env", step), ("raw_again", raw)):
            fps[name].append(chunk_fps(frame, args.seconds))
    print(json.dumps(fps))


def measure_paired(size: int, seconds: float, rounds: int, mode: str = "paper", repeat: int = 3) -> dict:
    """The paired measurement (:func:`paired_worker`) in a process of its own, summarised."""
    fps = run_worker("paired", "--sizes", str(size), "--seconds", str(seconds), "--rounds", str(rounds),
                     "--mode", mode, "--repeat", str(repeat))
    # Each env chunk against the mean of the raw chunks either side of it, so that a drift cancels out.
    env_over_raw = [e / ((a + b) / 2) for e, a, b in zip(fps["env"], fps["raw"], fps["raw_again"])]
    return {"stack_mode": mode, "action_repeat": repeat, "size": size,
            "fps_raw": round(statistics.median(fps["raw"] + fps["raw_again"]), 1),
            "fps_env": round(statistics.median(fps["env"]), 1),
            "env_over_raw": round(statistics.median(env_over_raw), 3),
            "env_over_raw_range": [round(min(env_over_raw), 3), round(max(env_over_raw), 3)],
            "raw_again_over_raw": round(statistics.median(b / a for a, b in zip(fps["raw"], fps["raw_again"])), 3),
            "rounds": rounds, "chunk_seconds": seconds}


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
    return run_worker(variant, "--sizes", str(size), "--seconds", str(seconds), "--domain", domain,
                      "--task", task, "--camera", str(camera), *([] if with_step else ["--no-step"]),
                      raster_threads=str(os.cpu_count()) if variant in MESA_THREADED else RASTER_THREADS_DEFAULT)


def run_worker(worker: str, *args: str, raster_threads: str = RASTER_THREADS_DEFAULT) -> dict:
    """Run this script with ``--worker worker *args`` in a fresh process and return the JSON it prints last."""
    cmd = [sys.executable, __file__, "--worker", worker, *args]
    env = dict(os.environ, LP_NUM_THREADS=raster_threads)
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
    parser.add_argument("--mode", default="paper", help=argparse.SUPPRESS)
    parser.add_argument("--repeat", type=int, default=3, help=argparse.SUPPRESS)
    parser.add_argument("--paired-rounds", type=int, default=15,
                        help="rounds of the same-process env-vs-raw comparison (1 s chunks)")
    args = parser.parse_args()
    if args.worker == "paired":
        return paired_worker(args)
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

    # The pixel env against raw MuJoCo on the same renderer in one process (see paired_worker): obs=pixels
    # at each size, and the agent stacking of experiment=modern obs=pixels (84x84, cartpole's action repeat 8,
    # and DrQ-v2's 2).
    paired = {f"obs_pixels/{size}x{size}": measure_paired(size, 1.0, args.paired_rounds) for size in args.sizes}
    for repeat in (8, 2):
        paired[f"modern_pixels/84x84/repeat{repeat}"] = measure_paired(84, 1.0, args.paired_rounds, "agent", repeat)
    for size in args.sizes:
        by_size[size]["env_paper_over_raw_paired"] = paired[f"obs_pixels/{size}x{size}"]["env_over_raw"]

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
        "paired": paired,
        "domains": domains,
        "rounds": args.rounds, "chunk_seconds": args.seconds,
        "wall_s": round(time.perf_counter() - started, 1),
        "note": ("each fps figure is the median over rounds of one variant measured alone in a fresh process, "
                 "the variants taking turns; each ratio the median of the rounds' ratios; render_fps_* are "
                 "render-only (no physics step); paired: the pixel env and raw MuJoCo on one renderer "
                 "in one process, 1 s chunks taking turns (raw, env, raw again), env_over_raw the median of "
                 "each env chunk over the mean of the raw chunks either side, raw_again_over_raw the A/A "
                 "control."),
    }
    write_result("render", result)


if __name__ == "__main__":
    main()
