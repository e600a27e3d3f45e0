"""Headless OpenGL backend selection and fast dm_control rendering for pixel observations.

MuJoCo and dm_control read ``MUJOCO_GL`` once, when they are first imported, so the backend is chosen
when ``ddpg_trl`` is imported (:func:`select_gl_backend`), before anything imports them:

- unset: the first of :data:`CANDIDATES` that can create a MuJoCo rendering context in a short
  subprocess probe (a probe in this process would fix PyOpenGL's platform for good). Answers are
  cached on disk, so the probe runs once per machine and environment, not in every process.
- nothing works: ``MUJOCO_GL`` stays unset and the reasons are kept for :func:`require_gl_backend`.
- ``MUJOCO_GL`` set by the user: respected. A user-set ``egl`` or ``osmesa`` is probed the same way,
  because a broken one makes ``import mujoco`` or ``import dm_control.suite`` raise; if it cannot work,
  rendering is switched off for this process so that state-only runs still work, and
  :func:`require_gl_backend` explains what is wrong.

With ``egl`` or ``osmesa`` in use, Mesa's CPU renderer draws on the calling thread
(``LP_NUM_THREADS=0``, :data:`RASTER_THREADS_DEFAULT`) unless the user set the variable.

Pixel environments call :func:`require_gl_backend` before they build, and :func:`configure_offscreen`
on the physics before its first render.

Example:
    >>> from ddpg_trl.rendering import configure_offscreen, require_gl_backend
    >>> from dm_control import suite
    >>> require_gl_backend()                                               # doctest: +SKIP
    'egl'
    >>> env = suite.load("cartpole", "swingup")
    >>> settings = configure_offscreen(env.physics, 64, 64)
    >>> env.physics.render(height=64, width=64, camera_id=0).shape         # doctest: +SKIP
    (64, 64, 3)
"""

from __future__ import annotations

import json
import os
import sys

# This module runs at every `import ddpg_trl`: only cheap standard modules at module level, the rest
# where they are needed (a cache hit needs none of them).

CANDIDATES = ("egl", "osmesa")
"""Headless backends tried in order when ``MUJOCO_GL`` is unset."""

FAST_SETTINGS = {"shadowsize": 128, "numslices": 16, "numstacks": 8}
"""``model.vis.quality`` values of ``quality="fast"`` (upper bounds: a model asking for less keeps its own)."""

FAITHFUL_MEAN_ABS_DIFF = 0.5
"""Largest mean absolute pixel difference (0..255) from the default render that counts as faithful."""

FAITHFUL_CHANNEL_SHIFT = 0.5
"""Largest shift of any frame's per-channel mean (0..255) from the default render that counts as faithful."""

RASTER_THREADS_ENV = "LP_NUM_THREADS"
"""Mesa llvmpipe's rasterizer thread count, read once when the first GL display opens."""

RASTER_THREADS_DEFAULT = "0"
"""Set in :data:`RASTER_THREADS_ENV` at import unless the user set it: rasterize on the calling thread.
llvmpipe splits a frame into 64x64 tiles, so a 64x64 observation is one tile and its hand-off to a
rasterizer thread is pure wait (1.2-1.6x the frames/s without it at 64x64, 1.0-1.2x at 84x84 on two
cores; pictures bit-identical). GPU drivers ignore the variable."""

CACHE_DIR_ENV = "DDPG_TRL_CACHE_DIR"
# Records the user's MUJOCO_GL after it was found unusable and switched off, so that child processes
# (sweep workers) report the same problem instead of "rendering is disabled".
_REQUESTED_ENV = "DDPG_TRL_REQUESTED_MUJOCO_GL"
_DISABLED = ("off", "disable", "disabled", "false", "0")
_KNOWN = ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1", *_DISABLED)
# The shared library PyOpenGL loads for each backend; without it `import mujoco` fails.
_LIBRARY = {"egl": "EGL", "osmesa": "OSMesa"}
# What can change a probe's answer: the interpreter and packages, installed libraries and GL drivers
# (ld.so.cache and the glvnd vendor folders change when a driver is installed) and these variables.
_KEY_ENV = ("LD_LIBRARY_PATH", "PYOPENGL_PLATFORM", "MUJOCO_EGL_DEVICE_ID", "CUDA_VISIBLE_DEVICES",
            "__EGL_VENDOR_LIBRARY_FILENAMES", "__EGL_VENDOR_LIBRARY_DIRS", "EGL_PLATFORM",
            "LIBGL_ALWAYS_SOFTWARE", "GALLIUM_DRIVER", "DISPLAY", "WAYLAND_DISPLAY")
_KEY_PATHS = ("/etc/ld.so.cache", "/usr/share/glvnd/egl_vendor.d", "/etc/glvnd/egl_vendor.d")
_PROBE_TIMEOUT_S = 60.0

# The outcome of select_gl_backend in this process.
_state: dict = {"backend": None, "source": "not selected", "tried": {}, "requested": None, "verified": False,
                "raster_threads": None}


class RenderBackendError(RuntimeError):
    """No OpenGL backend can render MuJoCo scenes in this process; the message says what was tried."""


def _missing_library(backend: str) -> str | None:
    """Why ``backend``'s shared library cannot be loaded, or None when it can (or needs none we know)."""
    import ctypes

    name = _LIBRARY.get(backend)
    if name is None:
        return None
    # The same file names, in the same order, as PyOpenGL's loader tries.
    files = [f"lib{name}.so", *(f"lib{name}.so.{i}" for i in range(9, -1, -1))]
    for file in files:
        try:
            ctypes.CDLL(file, mode=ctypes.RTLD_GLOBAL)
            return None
        except OSError:
            continue
    return f"lib{name} is not installed (no lib{name}.so* could be loaded)"


def _probe_here(backend: str) -> dict:
    """Create a tiny MuJoCo rendering context with ``backend`` in *this* process (the probe child)."""
    reason = _missing_library(backend)
    if reason:
        return {"ok": False, "reason": reason}
    os.environ["MUJOCO_GL"] = backend
    try:
        import mujoco

        gl = mujoco.GLContext(16, 16)
        gl.make_current()
        # MjrContext checks the OpenGL version and extensions MuJoCo needs.
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
        mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100).free()
        gl.free()
    except Exception as error:  # noqa: BLE001  any failure means "this backend cannot render here"
        return {"ok": False, "reason": f"{type(error).__name__}: {error}".strip()}
    return {"ok": True, "reason": ""}


def _probe_subprocess(backend: str) -> dict:
    """Run :func:`_probe_here` in a fresh interpreter and return its answer (``transient`` on timeout)."""
    import subprocess

    # run_path executes this file without importing the ddpg_trl package (whose import would select).
    code = ("import json, runpy, sys; ns = runpy.run_path(sys.argv[1], run_name='ddpg_trl_gl_probe'); "
            "print(json.dumps(ns['_probe_here'](sys.argv[2])))")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", _REQUESTED_ENV)}
    try:
        done = subprocess.run([sys.executable, "-c", code, __file__, backend], env=env, capture_output=True,
                              text=True, timeout=_PROBE_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        return {"ok": False, "reason": f"the probe did not finish within {_PROBE_TIMEOUT_S:.0f} s",
                "transient": True}
    except OSError as error:
        return {"ok": False, "reason": f"the probe could not start: {error}", "transient": True}
    lines = done.stdout.strip().splitlines()
    try:
        return json.loads(lines[-1])
    except (IndexError, ValueError):
        tail = done.stderr.strip().splitlines()[-1:] or [f"exit status {done.returncode}"]
        return {"ok": False, "reason": f"the probe crashed: {tail[0]}"}


def _cache_file(backend: str) -> str:
    import importlib.util
    import zlib  # cheaper to import than hashlib, and a cache key needs no cryptography

    parts = [backend, sys.executable, sys.version, os.uname().nodename]
    parts += [f"{k}={os.environ.get(k)}" for k in _KEY_ENV]
    for path in _KEY_PATHS + tuple(
            getattr(importlib.util.find_spec(m), "origin", None) or m for m in ("mujoco", "OpenGL")):
        try:
            parts.append(f"{path}:{os.stat(path).st_mtime_ns}")
        except OSError:
            parts.append(f"{path}:-")
    text = "\n".join(parts).encode()
    key = f"{zlib.crc32(text):08x}{zlib.adler32(text):08x}"
    root = os.environ.get(CACHE_DIR_ENV) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "ddpg_trl")
    return os.path.join(root, f"gl-probe-{backend}-{key}.json")


def _probe(backend: str, *, refresh: bool = False) -> tuple[dict, str]:
    """The (cached) probe answer for ``backend`` and where it came from (``"cache"`` or ``"probe"``)."""
    try:
        file = _cache_file(backend)
    except (OSError, ValueError, ImportError):  # e.g. no home folder: probe without a cache
        file = None
    if file is not None and not refresh:
        try:
            with open(file) as cached:
                return json.load(cached), "cache"
        except (OSError, ValueError):
            pass
    answer = _probe_subprocess(backend)
    if file is not None and not answer.get("transient"):
        import tempfile

        try:  # atomic, so that concurrent sweep workers never read half a file
            os.makedirs(os.path.dirname(file), exist_ok=True)
            with tempfile.NamedTemporaryFile("w", dir=os.path.dirname(file), delete=False, suffix=".tmp") as tmp:
                tmp.write(json.dumps(answer))
            os.replace(tmp.name, file)
        except OSError:
            pass
    return answer, "probe"


def select_gl_backend(*, candidates: tuple[str, ...] = CANDIDATES, refresh: bool = False) -> str | None:
    """Choose the MuJoCo OpenGL backend for this process by setting ``MUJOCO_GL``; ``ddpg_trl`` calls it on import.

    A ``MUJOCO_GL`` set by the user is kept. If it is ``egl`` or ``osmesa`` it is probed first, because
    with a broken one ``import mujoco`` (osmesa) or ``import dm_control.suite`` (egl) raises: then
    rendering is switched off (``MUJOCO_GL=disabled``) so that state-only runs work, and
    :func:`require_gl_backend` reports the problem. If ``MUJOCO_GL`` is unset, each of ``candidates`` is
    probed in order until one works; if none does, ``MUJOCO_GL`` stays unset. Probes run in a
    subprocess and their answers are cached in ``$DDPG_TRL_CACHE_DIR`` (default ``~/.cache/ddpg_trl``),
    so a process normally only reads one small file. With ``egl`` or ``osmesa`` chosen, ``LP_NUM_THREADS``
    defaults to :data:`RASTER_THREADS_DEFAULT` (a value the user set is kept). Nothing changes once
    ``mujoco`` has been imported: the choice could no longer take effect.

    Args:
        candidates: backends to try when ``MUJOCO_GL`` is unset, best first. Default: ``("egl", "osmesa")``.
        refresh: probe again instead of reading cached answers. Default: False.

    Returns:
        The backend in ``MUJOCO_GL`` after selection, or None when none works (or rendering is off).

    Example:
        >>> select_gl_backend()  # doctest: +SKIP
        'egl'
    """
    requested = os.environ.get("MUJOCO_GL")
    if requested is not None and requested.strip().lower() in _DISABLED and os.environ.get(_REQUESTED_ENV):
        requested = os.environ[_REQUESTED_ENV]  # a parent process switched the unusable value off
    _state.update(backend=None, tried={}, requested=requested, verified=False, raster_threads=None)
    if "mujoco" in sys.modules:
        _state.update(backend=requested, source="preloaded")
        return requested
    if requested is not None:
        value = requested.strip().lower()
        _state["source"] = "user"
        if value in _DISABLED:
            return None
        if value not in _KNOWN:
            reason = f"{requested!r} is not a backend MuJoCo knows (egl, osmesa, glfw or off)"
        elif value in CANDIDATES:
            answer, _ = _probe(value, refresh=refresh)
            reason = None if answer["ok"] else answer["reason"]
        else:  # glfw and the like: no import-time failure to prevent; require_gl_backend probes them
            reason = None
        if reason is None:
            _state.update(backend=value, verified=value in CANDIDATES)
            _default_raster_threads(value)
            return value
        os.environ["MUJOCO_GL"] = "disabled"
        os.environ[_REQUESTED_ENV] = requested
        _state["tried"][requested] = reason
        return None
    for backend in candidates:
        answer, source = _probe(backend, refresh=refresh)
        _state["tried"][backend] = answer["reason"]
        if answer["ok"]:
            os.environ["MUJOCO_GL"] = backend
            _state.update(backend=backend, source=source, verified=True)
            _default_raster_threads(backend)
            return backend
    _state["source"] = "none works"
    return None


def _default_raster_threads(backend: str) -> None:
    """Rasterize on the calling thread (:data:`RASTER_THREADS_DEFAULT`) unless the user chose a count."""
    if backend in CANDIDATES:  # the backends Mesa's llvmpipe can sit behind
        os.environ.setdefault(RASTER_THREADS_ENV, RASTER_THREADS_DEFAULT)
    _state["raster_threads"] = os.environ.get(RASTER_THREADS_ENV)


def gl_backend_status() -> dict:
    """What :func:`select_gl_backend` decided in this process, for logs and bug reports.

    Returns:
        ``backend`` (str or None), ``source`` (``"user"``, ``"probe"``, ``"cache"``, ``"none works"`` or
        ``"preloaded"``), ``requested`` (the user's ``MUJOCO_GL`` or None), ``tried`` (backend -> why it
        failed, ``""`` for the one that worked) and ``raster_threads`` (``LP_NUM_THREADS`` as set for
        this process, None when no backend was chosen).

    Example:
        >>> gl_backend_status()["backend"]  # doctest: +SKIP
        'egl'
    """
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in _state.items() if k != "verified"}


def _error_message() -> str:
    requested = _state["requested"]
    tried = {b: r.strip().rstrip(".") for b, r in _state["tried"].items()}
    if _state["source"] == "preloaded" and requested is None:
        return ("mujoco was imported before ddpg_trl with MUJOCO_GL unset, so no headless OpenGL backend "
                "was chosen: import ddpg_trl first, or set MUJOCO_GL=egl (or osmesa) before starting Python")
    if requested is None:
        reasons = "; ".join(f"{b}: {r}" for b, r in tried.items())
        return (f"no headless OpenGL backend can render MuJoCo scenes here, and pixel observations need one "
                f"(tried {reasons}). Install libEGL with a Mesa or GPU driver (Debian/Ubuntu: apt-get install "
                f"libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL to a "
                f"backend that works on this machine")
    value = requested.strip().lower()
    if value in _DISABLED:
        return (f"MUJOCO_GL={requested} switches MuJoCo rendering off, and pixel observations need it: "
                f"unset MUJOCO_GL to let ddpg_trl pick a working backend, or set it to egl or osmesa")
    fix = {"egl": "install libEGL with a Mesa or GPU driver (Debian/Ubuntu: apt-get install libegl1 "
                  "libgl1-mesa-dri), set MUJOCO_GL=osmesa,",
           "osmesa": "install OSMesa (Debian/Ubuntu: apt-get install libosmesa6), set MUJOCO_GL=egl,"}
    return (f"MUJOCO_GL={requested} cannot render here: {tried.get(requested, 'unknown reason')}. To fix: "
            f"{fix.get(value, 'set MUJOCO_GL=egl or MUJOCO_GL=osmesa,')} or unset MUJOCO_GL to let ddpg_trl "
            f"pick a working backend")


def require_gl_backend() -> str:
    """The OpenGL backend pixel environments will render with; raise if none can render.

    Call it before building a pixel environment (or recording a video), so that a missing driver stops
    the run with one clear message instead of a traceback from inside MuJoCo at the first frame.
    Backends not probed at import (e.g. a user-set ``glfw``) are probed on the first call.

    Returns:
        The backend name, e.g. ``"egl"``.

    Raises:
        RenderBackendError: no backend works; the message names each backend tried, why it failed, and
            what to install or set.

    Example:
        >>> require_gl_backend()  # doctest: +SKIP
        'egl'
    """
    if _state["source"] == "not selected":
        select_gl_backend()
    backend = _state["backend"]
    if backend is None:
        raise RenderBackendError(_error_message())
    if not _state["verified"]:
        answer, _ = _probe(backend.strip().lower())
        if not answer["ok"]:
            _state["tried"][_state["requested"] or backend] = answer["reason"]
            _state["backend"] = None
            raise RenderBackendError(_error_message())
        _state["verified"] = True
    return backend


def configure_offscreen(physics, height: int, width: int, *, quality: str = "fast") -> dict:
    """Size MuJoCo's offscreen buffer to the frames and, for ``"fast"``, cut the render cost that small frames hide.

    dm_control models ask for a 640x480 offscreen buffer, 4x multisampling, 2048x2048 shadow maps and
    finely tessellated capsules; on a CPU renderer (Mesa llvmpipe) at 64x64 that costs most of the frame
    time. ``"fast"`` sets the buffer to ``height`` x ``width``, the shadow map to at most 128 and the
    tessellation to at most 16 slices x 8 stacks (:data:`FAST_SETTINGS`). Multisampling, shadows,
    reflections and the skybox stay on: switching any of those off changed the image more than the
    threshold (:data:`FAITHFUL_MEAN_ABS_DIFF`). ``"aliased"`` is ``"fast"`` without multisampling:
    faster still, but edges alias and thin parts (cartpole's rail at 64x64) can drop out, about 1 level
    of 255 from the default on average, above the threshold. ``"default"`` keeps dm_control's settings,
    only growing the buffer if the frames would not fit.

    Call it before the first render; if the physics has rendered already, its rendering contexts are
    freed so that the next render builds them with the new settings. Renders larger than the buffer
    then raise ``ValueError`` in dm_control, so pass the largest size this physics will render (e.g. a
    video size larger than the observations).

    Args:
        physics: a dm_control ``Physics`` (``suite_env.physics``).
        height: frame height in pixels.
        width: frame width in pixels.
        quality: ``"fast"`` (default), ``"aliased"`` or ``"default"``.

    Returns:
        The values now in ``physics.model.vis``: ``offwidth``, ``offheight``, ``offsamples``,
        ``shadowsize``, ``numslices``, ``numstacks``.

    Raises:
        ValueError: unknown ``quality`` or a size below 1.

    Example:
        >>> from dm_control import suite
        >>> env = suite.load("cheetah", "run")
        >>> configure_offscreen(env.physics, 84, 84)["shadowsize"]  # doctest: +SKIP
        128
    """
    if quality not in ("fast", "aliased", "default"):
        raise ValueError(f"quality must be 'fast', 'aliased' or 'default', got {quality!r}")
    if int(height) < 1 or int(width) < 1:
        raise ValueError(f"frame size must be positive, got {height}x{width}")
    vis = physics.model.vis
    if quality in ("fast", "aliased"):
        vis.global_.offwidth, vis.global_.offheight = int(width), int(height)
        for name, limit in FAST_SETTINGS.items():
            setattr(vis.quality, name, min(getattr(vis.quality, name), limit))
        if quality == "aliased":
            vis.quality.offsamples = 0
    else:
        vis.global_.offwidth = max(vis.global_.offwidth, int(width))
        vis.global_.offheight = max(vis.global_.offheight, int(height))
    # The buffer, shadow map and meshes are built with the GL context; rebuild it if it exists.
    if getattr(physics, "_contexts", None):
        physics._free_rendering_contexts()
    return {"offwidth": vis.global_.offwidth, "offheight": vis.global_.offheight,
            **{k: int(getattr(vis.quality, k)) for k in ("offsamples", "shadowsize", "numslices", "numstacks")}}


def frame_difference(frames, reference) -> dict:
    """How far ``frames`` are from ``reference`` frames of the same states, in 0..255 pixel units.

    Args:
        frames: uint8 array ``[..., H, W, C]``.
        reference: array of the same shape (the default render).

    Returns:
        ``mean_abs_diff``: mean absolute difference over all pixels and channels; ``max_channel_shift``:
        the largest change of one frame's mean of one channel (a brighter or darker picture, e.g. from
        lost shadows); ``faithful``: both under :data:`FAITHFUL_MEAN_ABS_DIFF` and
        :data:`FAITHFUL_CHANNEL_SHIFT`.

    Example:
        >>> import numpy as np
        >>> frame_difference(np.zeros((2, 4, 4, 3)), np.ones((2, 4, 4, 3)))["mean_abs_diff"]
        1.0
    """
    import numpy as np

    a, b = np.asarray(frames, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape or a.ndim < 3:
        raise ValueError(f"frames {a.shape} and reference {b.shape} must have one shape [..., H, W, C]")
    a, b = a.reshape(-1, *a.shape[-3:]), b.reshape(-1, *b.shape[-3:])
    mad = float(np.abs(a - b).mean())
    shift = float(np.abs(a.mean(axis=(1, 2)) - b.mean(axis=(1, 2))).max())
    return {"mean_abs_diff": mad, "max_channel_shift": shift,
            "faithful": mad < FAITHFUL_MEAN_ABS_DIFF and shift < FAITHFUL_CHANNEL_SHIFT}


def compare_to_default(domain: str, task: str, *, height: int = 64, width: int = 64, camera_id: int = 0,
                       quality: str = "fast", states: int = 12, seed: int = 0) -> dict:
    """Render the same states of a dm_control task with ``quality`` and with the defaults, and compare.

    The states come from a random-action rollout (one every 20 control steps), so that bodies move
    away from their start pose.

    Args:
        domain: dm_control domain, e.g. ``"cartpole"``.
        task: its task, e.g. ``"swingup"``.
        height: frame height. Default 64.
        width: frame width. Default 64.
        camera_id: camera to render from. Default 0 (quadruped's side view is 2).
        quality: setting to check, as in :func:`configure_offscreen`. Default ``"fast"``.
        states: number of states compared. Default 12.
        seed: task and action seed. Default 0.

    Returns:
        :func:`frame_difference`'s fields plus ``states``.

    Example:
        >>> compare_to_default("cartpole", "swingup")["faithful"]  # doctest: +SKIP
        True
    """
    import numpy as np
    from dm_control import suite

    rollout = suite.load(domain, task, task_kwargs={"random": seed})
    rng = np.random.default_rng(seed)
    spec = rollout.action_spec()
    rollout.reset()
    saved = []
    for step in range(20 * states):
        rollout.step(rng.uniform(spec.minimum, spec.maximum))
        if step % 20 == 19:
            saved.append(rollout.physics.get_state().copy())
    rendered = []
    for tuned in (False, True):
        physics = suite.load(domain, task, task_kwargs={"random": seed}).physics
        if tuned:
            configure_offscreen(physics, height, width, quality=quality)
        frames = []
        for state in saved:
            with physics.reset_context():
                physics.set_state(state)
            frames.append(physics.render(height=height, width=width, camera_id=camera_id))
        rendered.append(np.stack(frames))
    return {**frame_difference(rendered[1], rendered[0]), "states": states}
