"""``benchmarks/rerun_record.py``: a recorded run trained again on this machine gives the recorded evaluations."""

import json
import sys

import pytest

from tests.conftest import REPO, TINY, load_benchmark, run_module


def test_a_run_trained_again_on_the_same_machine_reproduces_its_record(tmp_path, monkeypatch, capsys):
    record = tmp_path / "record"
    made = run_module("ddpg_trl.train", "+task=pendulum", "seed=3", *TINY, "logger=none",
                      f"hydra.run.dir={record / 'pendulum_seed3'}", cwd=tmp_path)
    assert made.returncode == 0, made.stderr[-3000:]
    rerun = load_benchmark("rerun_record")
    for name, value in (("RECORD", record), ("RUNS", tmp_path / "again"), ("REPO", tmp_path)):
        monkeypatch.setattr(rerun, name, value)
    monkeypatch.setattr(sys.modules["_common"], "RESULTS", tmp_path / "results")
    monkeypatch.setenv("PYTHONPATH", str(REPO))  # the run starts in tmp_path, as the script starts it in the repo

    monkeypatch.setattr(sys, "argv", ["rerun_record.py", "pendulum_seed3", "--frames", "200"])
    rerun.main()
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [row["frames"] for row in result["evaluations"]] == [0, 200]
    assert result["reproduced"] and result["first_difference_at"] is None
    # The record stays as it was: the run trained again lives in a directory of its own.
    assert (record / "pendulum_seed3" / "metrics.jsonl").is_file() and (tmp_path / "again" / "pendulum_seed3").is_dir()

    monkeypatch.setattr(sys, "argv", ["rerun_record.py", "pendulum_seed4"])
    with pytest.raises(SystemExit, match="no recorded run 'pendulum_seed4' .*pendulum_seed3"):
        rerun.main()
