"""Headless GL backend selection and the fast offscreen setting, with real MuJoCo and dm_control."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ddpg_trl.rendering import (
    FAITHFUL_CHANNEL_SHIFT,
    FAITHFUL_MEAN_ABS_DIFF,
    FAST_SETTINGS,
    RASTER_THREADS_DEFAULT,
    RenderBackendError,
    compare_to_default,
    configure_offscreen,
    frame_difference,
    require_gl_backend,
)
from tests.conftest import REPO

# An EGL vendor list naming no driver: libEGL loads, but no device display can be created, as on a
# machine without a Mesa or GPU EGL driver.
NO_EGL_DRIVER = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}

# Imports ddpg_trl first (as the CLI does), then reports what a pixel run and a state run would see.
PROBE = textwrap.dedent("""
    import json, os, sys
    import ddpg_trl
    from ddpg_trl.rendering import RenderBackendError, gl_backend_status, require_gl_backend
    out = {"mujoco_gl": os.environ.get("MUJOCO_GL"), "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
           "status": gl_backend_status()}
    if "torchrl" in sys.argv:
        import torchrl.envs  # raised AttributeError with MUJOCO_GL=osmesa and no libOSMesa
    from dm_control import suite
    env = suite.load("cartpole", "swingup")
    env.reset()
    out["state_step"] = bool(env.step([0.0]).reward is not None)
    try:
        out["backend"] = require_gl_backend()
        out["frame_std"] = float(env.physics.render(height=16, width=16, camera_id=0).std())
    except RenderBackendError as error:
        out["error"] = str(error)
    print(json.dumps(out))
""")


def run_probe(tmp_path, *args: str, **env_changes) -> dict:
    """Run PROBE in a fresh interpreter with ``env_changes`` (None removes a variable) and a private cache.

    Pass ``"torchrl"`` in ``args`` to import ``torchrl.envs`` too (slow: it imports torch).
    """
    env = {**os.environ, "PYTHONPATH": str(REPO), "DDPG_TRL_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("MUJOCO_GL", None)
    for key, value in env_changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    done = subprocess.run([sys.executable, "-c", PROBE, *args], env=env, capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


# --- fast setting ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("domain", "task", "size", "camera"),
                         [("cartpole", "swingup", 64, 0), ("cheetah", "run", 64, 0), ("walker", "walk", 84, 0)])
def test_fast_frames_are_faithful_to_the_default_render(domain, task, size, camera):
    diff = compare_to_default(domain, task, height=size, width=size, camera_id=camera, states=8)
    assert diff["mean_abs_diff"] < FAITHFUL_MEAN_ABS_DIFF, diff
    assert diff["max_channel_shift"] < FAITHFUL_CHANNEL_SHIFT, diff
    assert diff["faithful"]


def test_fast_setting_cuts_buffer_shadows_and_tessellation_but_keeps_multisampling():
    from dm_control import suite

    physics = suite.load("cartpole", "swingup").physics
    samples = physics.model.vis.quality.offsamples
    settings = configure_offscreen(physics, 64, 84)
    assert (settings["offheight"], settings["offwidth"]) == (64, 84)
    assert settings["offsamples"] == samples == 4
    assert {k: settings[k] for k in FAST_SETTINGS} == FAST_SETTINGS
    assert physics.render(height=64, width=84, camera_id=0).shape == (64, 84, 3)


def test_aliased_quality_also_drops_multisampling_and_stays_close_to_the_default():
    from dm_control import suite

    settings = configure_offscreen(suite.load("cartpole", "swingup").physics, 64, 64, quality="aliased")
    assert settings["offsamples"] == 0 and {k: settings[k] for k in FAST_SETTINGS} == FAST_SETTINGS
    diff = compare_to_default("cartpole", "swingup", height=64, width=64, quality="aliased", states=4)
    # Aliased edges: more than the faithfulness threshold, still about a level of 255 on average.
    assert FAITHFUL_MEAN_ABS_DIFF < diff["mean_abs_diff"] < 3, diff


def test_default_quality_keeps_dm_control_settings():
    from dm_control import suite

    physics = suite.load("cartpole", "swingup").physics
    vis = physics.model.vis
    before = (vis.global_.offwidth, vis.global_.offheight, vis.quality.offsamples, vis.quality.shadowsize,
              vis.quality.numslices, vis.quality.numstacks)
    settings = configure_offscreen(physics, 64, 64, quality="default")
    assert tuple(settings.values()) == before == (640, 480, 4, 2048, 28, 16)


def test_configuring_after_the_first_render_still_takes_effect():
    from dm_control import suite

    fresh = suite.load("cartpole", "swingup", task_kwargs={"random": 0}).physics
    configure_offscreen(fresh, 64, 64)
    used = suite.load("cartpole", "swingup", task_kwargs={"random": 0}).physics
    default_frame = used.render(height=64, width=64, camera_id=0)
    configure_offscreen(used, 64, 64)
    fast_frame = used.render(height=64, width=64, camera_id=0)
    assert np.array_equal(fast_frame, fresh.render(height=64, width=64, camera_id=0))
    assert not np.array_equal(fast_frame, default_frame)


def test_a_render_larger_than_the_configured_buffer_is_refused_by_dm_control():
    from dm_control import suite

    physics = suite.load("cartpole", "swingup").physics
    configure_offscreen(physics, 64, 64)
    with pytest.raises(ValueError, match="framebuffer width"):
        physics.render(height=64, width=128)


@pytest.mark.parametrize(("size", "quality"), [((64, 64), "best"), ((0, 64), "fast")])
def test_bad_arguments_are_refused(size, quality):
    from dm_control import suite

    with pytest.raises(ValueError):
        configure_offscreen(suite.load("cartpole", "swingup").physics, *size, quality=quality)


def test_frame_difference_measures_mean_error_and_channel_shift():
    reference = np.full((2, 8, 8, 3), 100, dtype=np.uint8)
    frames = reference.copy()
    frames[0, :, :, 1] += 2  # one frame's green channel two levels brighter
    diff = frame_difference(frames, reference)
    assert diff["mean_abs_diff"] == pytest.approx(2 / 6)  # 2 levels on 1 of 6 frame channels
    assert diff["max_channel_shift"] == pytest.approx(2.0)
    assert not diff["faithful"]
    assert frame_difference(reference, reference) == {"mean_abs_diff": 0.0, "max_channel_shift": 0.0,
                                                      "faithful": True}
    with pytest.raises(ValueError, match="one shape"):
        frame_difference(frames[:1], reference)


# --- backend selection -------------------------------------------------------------------------------

def test_require_gl_backend_returns_the_backend_in_use():
    assert require_gl_backend() == os.environ["MUJOCO_GL"]


def test_unset_mujoco_gl_picks_a_working_backend_and_caches_the_probe(tmp_path):
    first = run_probe(tmp_path)
    assert first["mujoco_gl"] == first["backend"] in ("egl", "osmesa")
    assert first["status"]["source"] == "probe"
    assert first["frame_std"] > 0 and first["state_step"]
    assert list((tmp_path / "cache").glob("gl-probe-*.json"))
    second = run_probe(tmp_path)
    assert second["backend"] == first["backend"]
    assert second["status"]["source"] == "cache"


def test_no_working_backend_leaves_mujoco_gl_unset_and_explains(tmp_path):
    out = run_probe(tmp_path, **NO_EGL_DRIVER)
    if out.get("backend") == "osmesa":
        pytest.skip("OSMesa is installed here, so a backend still works")
    assert out["mujoco_gl"] is None
    assert out["state_step"]  # state observations need no renderer
    message = out["error"]
    assert message.startswith("no headless OpenGL backend can render MuJoCo scenes here")
    assert "egl: ImportError: Cannot initialize a EGL device display" in message
    assert "osmesa: libOSMesa is not installed" in message
    assert "apt-get install libegl1 libgl1-mesa-dri" in message and "libosmesa6" in message
    assert "set MUJOCO_GL" in message


def test_user_set_osmesa_without_libosmesa_gives_the_clear_error(tmp_path):
    out = run_probe(tmp_path, "torchrl", MUJOCO_GL="osmesa")
    if out.get("backend") == "osmesa":
        pytest.skip("OSMesa is installed here")
    assert out["mujoco_gl"] == "disabled"  # so that `import mujoco` and state runs still work
    assert out["state_step"]
    assert out["error"] == (
        "MUJOCO_GL=osmesa cannot render here: libOSMesa is not installed (no libOSMesa.so* could be "
        "loaded). To fix: install OSMesa (Debian/Ubuntu: apt-get install libosmesa6), set MUJOCO_GL=egl, "
        "or unset MUJOCO_GL to let ddpg_trl pick a working backend")


def test_child_processes_report_the_users_unusable_backend(tmp_path):
    # A sweep worker inherits MUJOCO_GL=disabled from its parent and must still name the real problem.
    out = run_probe(tmp_path, MUJOCO_GL="disabled", DDPG_TRL_REQUESTED_MUJOCO_GL="osmesa")
    if out.get("backend") == "osmesa":
        pytest.skip("OSMesa is installed here")
    assert out["error"].startswith("MUJOCO_GL=osmesa cannot render here: libOSMesa is not installed")


def test_user_set_egl_without_a_driver_gives_the_clear_error(tmp_path):
    out = run_probe(tmp_path, "torchrl", MUJOCO_GL="egl", **NO_EGL_DRIVER)
    assert out["state_step"]  # `import dm_control.suite` raised ImportError here before
    assert out["error"].startswith("MUJOCO_GL=egl cannot render here: ImportError: Cannot initialize a EGL "
                                   "device display")
    assert "set MUJOCO_GL=osmesa" in out["error"]


def test_mujoco_gl_off_is_respected_and_reported(tmp_path):
    out = run_probe(tmp_path, MUJOCO_GL="off")
    assert out["mujoco_gl"] == "off" and out["state_step"]
    assert out["error"].startswith("MUJOCO_GL=off switches MuJoCo rendering off")


def test_rasterizing_on_the_calling_thread_is_the_default_and_a_user_choice_is_kept(tmp_path):
    default = run_probe(tmp_path, LP_NUM_THREADS=None)
    assert default["lp_num_threads"] == RASTER_THREADS_DEFAULT == "0"
    assert default["status"]["raster_threads"] == "0" and default["frame_std"] > 0
    chosen = run_probe(tmp_path, LP_NUM_THREADS="2")
    assert chosen["lp_num_threads"] == chosen["status"]["raster_threads"] == "2"


# Renders 84x84 frames (four of llvmpipe's 64x64 tiles, so threads split them) along a seeded rollout.
RENDER_FRAMES = textwrap.dedent("""
    import hashlib
    import ddpg_trl
    import torch
    from ddpg_trl.pixel_env import make_dmcontrol_pixel_env
    env = make_dmcontrol_pixel_env("cheetah", "run", size=84, stack_mode="agent", action_repeat=2, seed=3)
    torch.manual_seed(0)
    rollout = env.rollout(12, break_when_any_done=False)
    print(hashlib.sha256(rollout["next", "pixels"].numpy().tobytes()).hexdigest())
""")


def test_frames_are_identical_whatever_the_rasterizer_thread_count():
    digests = set()
    for threads in ("0", "2"):
        env = {**os.environ, "PYTHONPATH": str(REPO), "LP_NUM_THREADS": threads}
        done = subprocess.run([sys.executable, "-c", RENDER_FRAMES], env=env, capture_output=True, text=True,
                              timeout=120, check=False)
        assert done.returncode == 0, done.stderr[-3000:]
        digests.add(done.stdout.strip().splitlines()[-1])
    assert len(digests) == 1


def test_render_backend_error_is_a_runtime_error():
    assert issubclass(RenderBackendError, RuntimeError)
