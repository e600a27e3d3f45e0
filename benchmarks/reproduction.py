"""Reproduction at a real budget: the paper preset from states on five tasks and the Figure 2 ablations.

Two Hydra multiruns (the default joblib launcher, jobs sized to the cores) into one sweep,
`benchmarks/runs/reproduction`: the `paper` preset on cartpole_swingup, cartpole_balance, pendulum_swingup,
reacher_easy and cheetah_run, and on cartpole_swingup each of the paper's Figure 2 ablations (no target
network, no batch norm, neither), 5 seeds each. Every run lives in a fixed directory named after its task,
ablation (`none`: the full method) and seed, with `resume=auto`: running the script again continues each run
from its checkpoint, and a larger `--frames` trains the same runs further. So the budget can grow over several
sessions, every run reaching one budget before any goes past it. Then `python -m ddpg_trl.report` over the
sweep (Table 1 with the normalised scores, the ablation curves, the Q-against-return plots), with every run as
it stood at `--frames` and the runs not yet there left out and listed, is copied to
`benchmarks/results/reproduction/BUDGET/` (e.g. `100k/`), and `benchmarks/results/reproduction.json` gets,
under `budgets.BUDGET`, the table, the runs left out, and for the ablations each run's mean eval return over
its curve with rank tests against the full method. Each budget keeps its own entry and report, so a sweep
part-way to a larger budget does not replace the last complete one.

    python benchmarks/reproduction.py --frames 100000            # train (or continue) every run to 100k
    python benchmarks/reproduction.py --frames 300000            # the same runs, further
    python benchmarks/reproduction.py --frames 100000 --report-only   # the report at 100k of the runs there
    python benchmarks/reproduction.py --tasks cartpole_swingup --ablations none   # one task, no ablations
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, provenance, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SWEEP = REPO / "benchmarks" / "runs" / "reproduction"
TASKS = ["cartpole_swingup", "cartpole_balance", "pendulum_swingup", "reacher_easy", "cheetah_run"]
ABLATIONS = ["no_target_net", "no_batch_norm", "no_target_net_no_batch_norm"]  # conf/ablation, besides none
ABLATION_TASK = "cartpole_swingup"  # the paper's Figure 2 shows its ablations on cartpole too


def sweeps(tasks: list[str], seeds: list[int], ablations: list[str], frames: int) -> list[list[str]]:
    """The multirun commands: ``ABLATION_TASK`` with and without each ablation, then the other tasks.

    Seeds vary slowest, so a sweep stopped part-way has the first seeds of every setting. Runs are named
    ``TASK_ABLATION_seedS`` (``none``: the full method), not by Hydra's job numbers: whatever tasks, seeds
    and ablations a later call asks for, a run keeps its directory.
    """
    common = [sys.executable, "-m", "ddpg_trl.train", "-m", f"seed={','.join(map(str, seeds))}",
              "experiment=paper", f"total_frames={frames}", "logger=none", "progress=false", "threads=1",
              "resume=auto", f"hydra.sweep.dir={SWEEP.relative_to(REPO)}",
              "hydra.sweep.subdir=${task_name}_${hydra:runtime.choices.ablation}_seed${seed}"]
    others = [t for t in tasks if t != ABLATION_TASK]
    commands = []
    if ABLATION_TASK in tasks:
        commands.append([*common, f"+task={ABLATION_TASK}", f"+ablation={','.join(['none', *ablations])}"])
    if others:
        commands.append([*common, f"+task={','.join(others)}", "+ablation=none"])
    return commands


def budget_name(frames: int) -> str:
    """The key and folder name of a budget: ``100000`` -> ``"100k"``."""
    return f"{frames // 1000}k" if frames % 1000 == 0 else str(frames)


def _rounded(row: dict) -> dict:
    """A row of the report's ablation comparison for the JSON: scores to 0.1, p to 0.001."""
    def r(key, x):
        return x if not isinstance(x, float) else round(x, 3 if key.startswith("p_") else 1)
    return {k: [r(k, x) for x in v] if isinstance(v, list) else r(k, v) for k, v in row.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000, help="train every run to this many frames")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--ablations", nargs="+", default=ABLATIONS, choices=[*ABLATIONS, "none"],
                        help=f"ablations to run on {ABLATION_TASK} besides the full method (default: all three; "
                             "`none`: the full method only)")
    parser.add_argument("--report-only", action="store_true",
                        help="train nothing; report the runs that have reached --frames")
    parser.add_argument("--fresh", action="store_true", help="delete the sweep's runs first")
    args = parser.parse_args()
    args.ablations = [a for a in args.ablations if a != "none"]

    if args.fresh:
        shutil.rmtree(SWEEP, ignore_errors=True)
    SWEEP.mkdir(parents=True, exist_ok=True)
    commands, failed, wall = sweeps(args.tasks, args.seeds, args.ablations, args.frames), [], 0.0
    if not args.report_only:
        start = time.perf_counter()
        for cmd in commands:
            with open(SWEEP / "launcher.log", "a") as log:  # the sweep's output, kept beside its runs
                if subprocess.run(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                    failed.append(" ".join(cmd[1:]))  # a failed run must not cost the others their report
        wall = time.perf_counter() - start

    from ddpg_trl.report import ReportError, compare_ablations, load_runs, summarise, write_report

    for cmd in failed:
        print(f"a run of this sweep failed (see {SWEEP / 'launcher.log'}): {cmd}", file=sys.stderr)
    try:  # at one budget: runs not yet evaluated at --frames are left out of the table, and listed
        report = write_report(SWEEP, frames=args.frames)
    except ReportError as err:
        sys.exit(f"no report: {err}; the sweep's output is in {SWEEP / 'launcher.log'}")
    budget = budget_name(args.frames)
    out = RESULTS / "reproduction" / budget
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    shutil.copy(report, out / "report.md")
    shutil.copytree(report.parent / report.stem, out / report.stem)
    keys = ("task", "setting", "n", "frames", "r_av", "ci", "r_best", "random", "margin", "planner",
            "r_av_normalised", "r_best_normalised", "paper_normalised")
    short: list[str] = []
    runs = load_runs(SWEEP, short, frames=args.frames)
    rows = [{k: row[k] for k in keys} for row in summarise(runs)]
    previous = RESULTS / "reproduction.json"
    budgets = json.loads(previous.read_text()).get("budgets", {}) if previous.is_file() else {}
    budgets[budget] = {
        **provenance("reproduction.py"),  # each budget's own command, date and software
        "frames": args.frames, "seeds": args.seeds, "tasks": args.tasks,
        "ablations_run": args.ablations, "ablation_task": ABLATION_TASK,
        "sweep_commands": [" ".join(cmd[1:]) for cmd in commands],
        "trained": not args.report_only, "failed_sweeps": failed, "wall_s": wall,
        "runs": len(runs), "left_out": short, "table": rows,
        "ablations": [_rounded(row) for row in compare_ablations(runs)],
        "report": f"benchmarks/results/reproduction/{budget}/report.md"}
    write_result("reproduction", {"latest": budget,
                                  "budgets": dict(sorted(budgets.items(), key=lambda kv: kv[1]["frames"]))})
    if failed:
        sys.exit(f"{len(failed)} sweep(s) had a failed run: see {SWEEP / 'launcher.log'}")


if __name__ == "__main__":
    main()
