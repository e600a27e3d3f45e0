"""The software a result came from: the versions of Python and of the packages that change the numbers, and
the processor they ran on, with how many torch threads.

Every run writes them to ``RUN_DIR/versions.json`` when it starts (and adds an entry when it resumes under
different versions, on another processor or with other threads), the report prints them, and the benchmarks put them in their
result files. ``benchmarks/constraints.txt`` pins the versions of the committed results. The processor is
there because the same software and seed on another CPU can give a run that is the same at first and drifts
apart once learning starts: torch's kernels, and the code ``torch.compile`` generates, are chosen for the CPU's
vector instructions.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path

# What a run's numbers depend on (simulators and their bindings included); "python" is the interpreter.
PACKAGES = ("python", "torch", "torchrl", "tensordict", "mujoco", "dm_control", "gymnasium", "numpy", "hydra-core")
# The processor: its model and the vector instruction set torch's CPU kernels were chosen for.
MACHINE_FIELDS = ("cpu", "torch_cpu_kernels")
# How the run used it: torch's intra-op threads (threads=auto picks them per machine). In a check of 3000-frame
# runs on 1 and 2 threads the paper preset's numbers differed from the first logged losses on; modern's were the
# same. modern_ln's 30k-frame README run differed too.
RUN_FIELDS = ("torch_threads",)
VERSIONS_FILE = "versions.json"


def software_versions() -> dict[str, str | None]:
    """The installed version of each of :data:`PACKAGES` (``None`` for one that is not installed).

    Example:
        >>> versions = software_versions()
        >>> list(versions)[:3]
        ['python', 'torch', 'torchrl']
    """
    versions: dict[str, str | None] = {}
    for name in PACKAGES:
        if name == "python":
            versions[name] = platform.python_version()
            continue
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def machine_fingerprint() -> dict[str, str]:
    """The processor a run's numbers depend on: :data:`MACHINE_FIELDS`.

    Example:
        >>> sorted(machine_fingerprint())
        ['cpu', 'torch_cpu_kernels']
    """
    import torch

    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = (part.strip() for part in line.partition(":"))
            info.setdefault(key, value)
    except OSError:
        pass
    cpu = info.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in info and "model" in info:
        cpu += f" (family {info['cpu family']}, model {info['model']})"
    return {"cpu": cpu, "torch_cpu_kernels": torch.backends.cpu.get_cpu_capability()}


def record_versions(run_dir: str | Path, frames: int) -> str | None:
    """Add the current versions and processor to ``run_dir/versions.json`` when they differ from the last ones
    there.

    The file holds a list of ``{"frames": F, "versions": {...}}``, one entry per start, or per resume under
    other versions, on another processor or with other torch threads, from frame ``F`` on; ``versions`` holds
    :data:`PACKAGES`, :data:`MACHINE_FIELDS` and :data:`RUN_FIELDS` (runs recorded before the processor or the
    threads were lack those). Call it once the run's torch threads are set.

    Args:
        run_dir: the run directory.
        frames: the frame count the run starts or continues from.

    Returns:
        A note naming what changed since the last entry, or ``None`` (first entry, or nothing changed).

    Example:
        >>> record_versions("runs/cartpole_swingup/2026-12-16_10-00-00", 0)  # doctest: +SKIP
    """
    path = Path(run_dir) / VERSIONS_FILE
    entries = read_versions(run_dir)
    import torch

    current = {**software_versions(), **machine_fingerprint(), "torch_threads": torch.get_num_threads()}
    if entries and entries[-1]["versions"] == current:
        return None
    path.write_text(json.dumps([*entries, {"frames": frames, "versions": current}], indent=2) + "\n")
    if not entries:
        return None
    before = entries[-1]["versions"]
    changed = [f"{name} {before.get(name, 'not recorded')} -> {version}" for name, version in current.items()
               if before.get(name) != version]
    return ("this run continues under other software, on another processor or at another thread count than it "
            f"ran with: {', '.join(changed)}")


def read_versions(run_dir: str | Path) -> list[dict]:
    """The entries of ``run_dir/versions.json`` (empty when the run has none or it is unreadable).

    Example:
        >>> read_versions("runs/cartpole_swingup/2026-12-16_10-00-00")[0]["versions"]["torch"]  # doctest: +SKIP
        '2.14.1'
    """
    path = Path(run_dir) / VERSIONS_FILE
    try:
        entries = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    ok = isinstance(entries, list) and all(isinstance(e, dict) and isinstance(e.get("versions"), dict)
                                           for e in entries)
    return entries if ok else []
