"""Does this machine give the numbers of a recorded run? One run of the reproduction record, trained again.

Each run in `benchmarks/results/reproduction/record/NAME/` keeps the overrides it was launched with. This
script launches the same command (`python -m ddpg_trl.train` with those overrides, `resume=` dropped) in a new
directory under `benchmarks/runs/rerun_record/`, stops it after its evaluation at `--frames`, and sets its
evaluations beside the record's: equal ones (to float32 printing) say this machine reproduces the run, and the
first that differs says where the streams part. Training is seeded and the same software gives the same numbers
on the same processor; the record's `versions.json` and this machine's (in the result) name both.

    python benchmarks/rerun_record.py cartpole_swingup_none_seed0              # its first 20k frames
    python benchmarks/rerun_record.py cartpole_swingup_none_seed0 --frames 50000
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import reached, rows_of, write_result  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RECORD = HERE / "results" / "reproduction" / "record"
RUNS = HERE / "runs" / "rerun_record"


def evaluations(run_dir: Path, frames: int) -> dict[int, float]:
    """``eval/return_mean`` by frame, up to ``frames``, from a run's ``metrics.jsonl``."""
    return {r["frames"]: r["eval/return_mean"] for r in rows_of(run_dir)
            if "eval/return_mean" in r and r["frames"] <= frames}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", help="a run of the record, e.g. cartpole_swingup_none_seed0")
    parser.add_argument("--frames", type=int, default=20_000, help="stop after the evaluation at this frame count")
    args = parser.parse_args()

    recorded = RECORD / args.name
    if not (recorded / ".hydra" / "overrides.yaml").is_file():
        raise SystemExit(f"no recorded run {args.name!r} in {RECORD.relative_to(REPO)}: "
                         f"{', '.join(sorted(p.name for p in RECORD.iterdir()))}")
    overrides = [o for o in yaml.safe_load((recorded / ".hydra" / "overrides.yaml").read_text())
                 if not o.startswith("resume=")]
    before = evaluations(recorded, args.frames)
    if max(before, default=-1) < args.frames:
        raise SystemExit(f"the record of {args.name} has no evaluation at {args.frames} frames")

    run_dir = RUNS / args.name
    shutil.rmtree(run_dir, ignore_errors=True)  # a fresh run: only this script writes here
    command = [sys.executable, "-m", "ddpg_trl.train", *overrides, f"hydra.run.dir={run_dir}"]
    RUNS.mkdir(parents=True, exist_ok=True)
    log = RUNS / f"{args.name}.log"  # a file, not a pipe: a full pipe would stall the run
    with log.open("w") as out:
        process = subprocess.Popen(command, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
        while process.poll() is None and reached(run_dir) < args.frames:
            time.sleep(5)
        stopped = process.poll() is None
        if stopped:
            process.terminate()
            process.wait()
    if not stopped and process.returncode:
        raise SystemExit(f"the run failed:\n{log.read_text()[-3000:]}")
    again = evaluations(run_dir, args.frames)

    rows = [{"frames": f, "record": round(before[f], 3), "again": round(again[f], 3)} for f in sorted(again)]
    parted = next((r["frames"] for r in rows if r["record"] != r["again"]), None)
    record_versions = json.loads((recorded / "versions.json").read_text())
    write_result(f"rerun_record_{args.name}", {
        "run": args.name, "frames": args.frames, "overrides": overrides, "evaluations": rows,
        "reproduced": parted is None, "first_difference_at": parted, "record_versions": record_versions},
        script="rerun_record.py")


if __name__ == "__main__":
    main()
