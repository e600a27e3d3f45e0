"""Reproduction at a real budget: the paper preset from states on five tasks and the Figure 2 ablations.

Hydra multiruns (the default joblib launcher, jobs sized to the cores) into one sweep,
`benchmarks/runs/reproduction`: the `paper` preset on cartpole_swingup, cartpole_balance, pendulum_swingup,
reacher_easy and cheetah_run, and on cartpole_swingup each of the paper's Figure 2 ablations (no target
network, no batch norm, neither), 5 seeds each. Every run lives in a fixed directory named after its task,
ablation (`none`: the full method) and seed, with `resume=auto`: running the script again continues each run
from its checkpoint, and a larger `--frames` trains the same runs further. So the budget can grow over several
sessions, every run reaching one budget before any goes past it. Then `python -m ddpg_trl.report` over the
sweep's record (below; Table 1 with the normalised scores, the ablation curves, the Q-against-return plots),
with every run as it stood at `--frames` and the runs not yet there left out and listed, is written to
`benchmarks/results/reproduction/BUDGET/` (e.g. `100k/`), and `benchmarks/results/reproduction.json` gets,
under `budgets.BUDGET`, the table, the runs left out, and for the ablations each run's mean eval return over
its curve with rank tests against the full method. Each budget keeps its own entry and report, so a sweep
part-way to a larger budget does not replace the last complete one, and an entry is not replaced by one of
fewer runs.

The run directories (checkpoints and replay: tens of MB a run) are not committed, so a fresh clone has none.
What the report reads of each run (its resolved config, Hydra's choices and overrides, `versions.json`, its
`metrics.jsonl`, and the Q-calibration lines of the evaluations the budgets report) is copied after every
call to `benchmarks/results/reproduction/record/NAME/`, which is committed, and the report is made from there. A
run already recorded at `--frames` is not trained again; one recorded short of it, without its directory,
trains again from its first frame (the same software gives the same numbers).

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
from collections import defaultdict
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, complete_lines, provenance, reached, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SWEEP = REPO / "benchmarks" / "runs" / "reproduction"
TASKS = ["cartpole_swingup", "cartpole_balance", "pendulum_swingup", "reacher_easy", "cheetah_run"]
ABLATIONS = ["no_target_net", "no_batch_norm", "no_target_net_no_batch_norm"]  # conf/ablation, besides none
ABLATION_TASK = "cartpole_swingup"  # the paper's Figure 2 shows its ablations on cartpole too


def run_name(task: str, ablation: str, seed: int) -> str:
    """A run's directory name in the sweep and in the record: ``TASK_ABLATION_seedS`` (``none``: the full
    method)."""
    return f"{task}_{ablation}_seed{seed}"


def planned(tasks: list[str], seeds: list[int], ablations: list[str]) -> list[tuple[str, str, int]]:
    """The sweep's runs as ``(task, ablation, seed)``: ``ABLATION_TASK`` with and without each ablation, the
    other tasks without."""
    settings = [(t, a) for t in tasks for a in (["none", *ablations] if t == ABLATION_TASK else ["none"])]
    return [(t, a, s) for s in seeds for t, a in settings]


def sweeps(runs: list[tuple[str, str, int]], frames: int) -> list[list[str]]:
    """The multirun commands that train ``runs`` (``(task, ablation, seed)``, as :func:`planned` gives them).

    Hydra sweeps a product of value lists, so the runs are grouped by the seeds they need: per group, one
    multirun of ``ABLATION_TASK`` over its ablations and one of the other tasks, without ablation. Seeds vary
    slowest, so a sweep stopped part-way has the first seeds of every setting. Runs are named
    ``TASK_ABLATION_seedS``, not by Hydra's job numbers: whatever tasks, seeds and ablations a later call asks
    for, a run keeps its directory.
    """
    common = [sys.executable, "-m", "ddpg_trl.train", "-m", "experiment=paper", f"total_frames={frames}",
              "logger=none", "progress=false", "threads=1", "resume=auto", f"hydra.sweep.dir={SWEEP.relative_to(REPO)}",
              "hydra.sweep.subdir=${task_name}_${hydra:runtime.choices.ablation}_seed${seed}"]
    seeds_of: dict[tuple[str, str], list[int]] = defaultdict(list)
    for task, ablation, seed in runs:
        seeds_of[(task, ablation)].append(seed)
    groups: dict[tuple[int, ...], list[tuple[str, str]]] = defaultdict(list)
    for setting, seeds in seeds_of.items():
        groups[tuple(sorted(seeds))].append(setting)
    commands = []
    for seeds, settings in sorted(groups.items()):
        head = [*common, f"seed={','.join(map(str, seeds))}"]
        ablations = [a for t, a in settings if t == ABLATION_TASK]
        others = [t for t, _ in settings if t != ABLATION_TASK]
        if ablations:
            commands.append([*head, f"+task={ABLATION_TASK}", f"+ablation={','.join(ablations)}"])
        if others:
            commands.append([*head, f"+task={','.join(others)}", "+ablation=none"])
    return commands


def record_run(run_dir: Path, dest: Path, budgets: list[int]) -> bool:
    """Copy what the report reads of one run to ``dest``, unless ``dest`` holds the run further along.

    Args:
        run_dir: the run's directory in the sweep.
        dest: its record (replaced).
        budgets: the frames of every budget reported: of ``q_calibration.jsonl`` (one line of test-episode
            steps per evaluation, ~17 kB each) the record keeps the last line at or before each, and the last.

    Returns:
        Whether the record was written.
    """
    frames_reached = reached(run_dir)
    if frames_reached < 0 or frames_reached < reached(dest):
        return False  # a run started again from zero does not replace a record of it further along
    shutil.rmtree(dest, ignore_errors=True)
    (dest / ".hydra").mkdir(parents=True)
    for name in ("config.yaml", "versions.json", ".hydra/overrides.yaml"):
        if (run_dir / name).is_file():  # paths inside the repository as the repository names them
            (dest / name).write_text((run_dir / name).read_text().replace(f"{REPO}/", ""))
    choices = yaml.safe_load((run_dir / ".hydra" / "hydra.yaml").read_text())["hydra"]["runtime"]["choices"]
    (dest / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"runtime": {"choices": choices}}}))
    (dest / "metrics.jsonl").write_text("".join(line + "\n" for line in complete_lines(run_dir / "metrics.jsonl")))
    calibration = complete_lines(run_dir / "q_calibration.jsonl")
    frames = [json.loads(line)["frames"] for line in calibration]
    keep = {len(frames) - 1} if frames else set()
    for budget in budgets:
        keep |= {max((i for i, f in enumerate(frames) if f <= budget), default=-1)} - {-1}
    (dest / "q_calibration.jsonl").write_text("".join(calibration[i] + "\n" for i in sorted(keep)))
    return True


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
    record = RESULTS / "reproduction" / "record"
    runs_planned = planned(args.tasks, args.seeds, args.ablations)
    todo = [run for run in runs_planned
            if max(reached(SWEEP / run_name(*run)), reached(record / run_name(*run))) < args.frames]
    commands, failed, wall = sweeps(todo, args.frames), [], 0.0
    if not args.report_only:
        start = time.perf_counter()
        for cmd in commands:
            with open(SWEEP / "launcher.log", "a") as log:  # the sweep's output, kept beside its runs
                if subprocess.run(cmd, cwd=REPO, stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                    failed.append(" ".join(cmd[1:]))  # a failed run must not cost the others their report
        wall = time.perf_counter() - start

    from ddpg_trl.report import ReportError, load_runs

    for cmd in failed:
        print(f"a run of this sweep failed (see {SWEEP / 'launcher.log'}): {cmd}", file=sys.stderr)
    previous = RESULTS / "reproduction.json"
    budgets = json.loads(previous.read_text()).get("budgets", {}) if previous.is_file() else {}
    reported = sorted({args.frames, *(entry["frames"] for entry in budgets.values())})
    recorded = [run.name for run in sorted(SWEEP.iterdir())
                if run.is_dir() and record_run(run, record / run.name, reported)]
    print(f"recorded {len(recorded)} run(s) in {record}")
    budget = budget_name(args.frames)
    short: list[str] = []
    try:  # at one budget: runs not yet evaluated at --frames are left out of the table, and listed
        runs = load_runs(record, short, frames=args.frames)
    except ReportError as err:
        sys.exit(f"no report: {err}; the sweep's output is in {SWEEP / 'launcher.log'}")
    if budgets.get(budget, {}).get("runs", 0) > len(runs):  # an entry made from run directories gone since
        print(f"kept the {budget} entry of {previous}: it holds {budgets[budget]['runs']} runs, the record "
              f"{len(runs)} (train the others to --frames {args.frames})", file=sys.stderr)
    else:
        sweep = {"sweep_commands": [" ".join(cmd[1:]) for cmd in commands], "trained": not args.report_only,
                 "failed_sweeps": failed, "wall_s": wall}
        _write_budget(budgets, args, record, runs, short, sweep)
    if failed:
        sys.exit(f"{len(failed)} sweep(s) had a failed run: see {SWEEP / 'launcher.log'}")


def _write_budget(budgets: dict, args: argparse.Namespace, record: Path, runs: list, short: list[str],
                  sweep: dict) -> None:
    """The budget's report in ``results/reproduction/BUDGET/`` from the runs' record, and its entry in
    ``reproduction.json`` (``sweep``: what this call ran)."""
    from ddpg_trl.report import compare_ablations, summarise, write_report

    budget = budget_name(args.frames)
    out = RESULTS / "reproduction" / budget
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    write_report(record, out=out / "report.md", frames=args.frames, title="reproduction")
    keys = ("task", "setting", "n", "frames", "r_av", "ci", "r_best", "random", "margin", "planner",
            "r_av_normalised", "r_best_normalised", "paper_normalised")
    rows = [{k: row[k] for k in keys} for row in summarise(runs)]
    budgets[budget] = {
        **provenance("reproduction.py"),  # each budget's own command, date and software
        "frames": args.frames, "seeds": args.seeds, "tasks": args.tasks,
        "ablations_run": args.ablations, "ablation_task": ABLATION_TASK, **sweep,
        "runs": len(runs), "left_out": short, "table": rows,
        "ablations": [_rounded(row) for row in compare_ablations(runs)],
        "report": f"benchmarks/results/reproduction/{budget}/report.md"}
    write_result("reproduction", {"latest": budget,
                                  "budgets": dict(sorted(budgets.items(), key=lambda kv: kv[1]["frames"]))})


if __name__ == "__main__":
    main()
