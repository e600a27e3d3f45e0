"""Helpers shared by the benchmark scripts: machine description and the JSON result file."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shlex
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    """The machine and the software versions (``ddpg_trl.versions``) a result came from."""
    import torch

    from ddpg_trl.versions import software_versions

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "versions": software_versions(),
    }


def write_result(name: str, figures: dict, script: str | None = None) -> dict:
    """Write ``benchmarks/results/NAME.json`` and print the same object as the last line.

    ``script`` names the benchmark script when it is not ``NAME.py`` (a variant's results).
    """
    result = {
        "benchmark": name,
        "command": "python " + " ".join(shlex.quote(a) for a in [f"benchmarks/{script or name + '.py'}",
                                                                  *sys.argv[1:]]),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(),
        **figures,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result))
    return result
