"""Reproduction sweep: the paper preset (low-dimensional) on four tasks, five seeds, and its report.

One Hydra multirun through the default joblib launcher (jobs sized to the cores), then
`python -m ddpg_trl.report` over the sweep. The report (report.md and its PNGs) is copied to
benchmarks/results/reproduction/, and benchmarks/results/reproduction.json gets the Table 1 rows.

    python benchmarks/reproduction.py [--frames 25000] [--seeds 0 1 2 3 4] [--tasks ...] [--reuse]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
TASKS = ["cartpole_swingup", "pendulum_swingup", "reacher_easy", "cheetah_run"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=25_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--reuse", action="store_true", help="resume=auto: finish only the unfinished runs")
    args = parser.parse_args()
    sweep = REPO / "benchmarks" / "runs" / "reproduction"
    if not args.reuse:
        shutil.rmtree(sweep, ignore_errors=True)
    cmd = [sys.executable, "-m", "ddpg_trl.train", "-m", f"+task={','.join(args.tasks)}",
           f"seed={','.join(map(str, args.seeds))}", "experiment=paper", f"total_frames={args.frames}",
           f"eval_every={max(args.frames // 5, 1)}", f"checkpoint_every={args.frames}", "logger=none",
           "progress=false", "threads=1", "resume=auto", f"hydra.sweep.dir={sweep}"]
    start = time.perf_counter()
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start

    from ddpg_trl.report import load_runs, summarise, write_report

    report = write_report(sweep)
    out = RESULTS / "reproduction"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    shutil.copy(report, out / "report.md")
    shutil.copytree(report.parent / report.stem, out / report.stem)
    rows = [{k: row[k] for k in ("task", "setting", "n", "r_av", "ci", "r_best", "random", "margin")}
            for row in summarise(load_runs(sweep))]
    write_result("reproduction", {"frames": args.frames, "seeds": args.seeds, "tasks": args.tasks,
                                  "sweep_command": " ".join(cmd[1:]), "wall_s": wall, "table": rows,
                                  "report": "benchmarks/results/reproduction/report.md"})


if __name__ == "__main__":
    main()
