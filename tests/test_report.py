"""`python -m ddpg_trl.report SWEEP_DIR` on a real tiny sweep: two seeds of pendulum plus one ablation run."""

import itertools
import json
import math
import shutil
import statistics
import sys

import numpy as np
import pytest
import yaml

from ddpg_trl.report import bootstrap_ci, compare_ablations, load_runs, rank_test_p, summarise, write_report
from ddpg_trl.versions import machine_fingerprint
from tests.conftest import TINY, run_module

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """A sweep made as a user makes one: a seed multirun, then an ablation run added to the same directory."""
    tmp = tmp_path_factory.mktemp("report")
    sweep_dir = tmp / "sweep"
    seeds = run_module("ddpg_trl.train", "-m", "+task=pendulum", "seed=0,1", *TINY, "logger=none",
                       f"hydra.sweep.dir={sweep_dir}", cwd=tmp)
    assert seeds.returncode == 0, seeds.stderr[-3000:]
    ablation = run_module("ddpg_trl.train", "-m", "+task=pendulum", "+ablation=no_batch_norm", "seed=0", *TINY,
                          "logger=none", f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=ablation_${hydra.job.num}",
                          cwd=tmp)
    assert ablation.returncode == 0, ablation.stderr[-3000:]
    return sweep_dir


@pytest.fixture(scope="module")
def report(sweep):
    """The report made by the command line, with the bytes of it and of its figures from a first run."""
    first = _report_cli(sweep)
    files = {p: p.read_bytes() for p in [first, *sorted((sweep / "report").glob("*.png"))]}
    second = _report_cli(sweep)
    assert second == first
    return first, files


def _report_cli(sweep_dir):
    proc = run_module("ddpg_trl.report", str(sweep_dir), cwd=sweep_dir.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    path = sweep_dir.parent / proc.stdout.strip().splitlines()[-1]
    assert path.resolve() == (sweep_dir / "report.md").resolve()
    return path.resolve()


def _eval_curves(sweep_dir, ablation):
    """Each run's (frames, eval/return_mean) pairs, read straight from its files."""
    curves = []
    for metrics in sorted(sweep_dir.glob("*/metrics.jsonl")):
        choices = yaml.safe_load((metrics.parent / ".hydra" / "hydra.yaml").read_text())["hydra"]["runtime"]["choices"]
        if (choices.get("ablation") or "none") != ablation:
            continue
        rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
        curves.append([(r["frames"], r["eval/return_mean"]) for r in rows if "eval/return_mean" in r])
    return curves


def _final_scores(sweep_dir, ablation):
    """Each run's last eval/return_mean."""
    return [curve[-1][1] for curve in _eval_curves(sweep_dir, ablation)]


def _table_row(text, task, setting):
    rows = [line for line in text.splitlines() if line.startswith(f"| {task} | {setting} |")]
    assert len(rows) == 1, text
    return [cell.strip() for cell in rows[0].strip("|").split("|")]


def test_table_has_a_row_per_setting_with_the_runs_scores(sweep, report):
    text = report[0].read_text()
    assert "## Final scores" in text
    for setting, ablation in [("paper / state", "none"), ("paper / state / no_batch_norm", "no_batch_norm")]:
        _, _, n, frames, r_av, ci, r_best, random, margin, planner, norm_av, norm_best, paper = _table_row(
            text, "pendulum", setting)
        assert (planner, norm_av, norm_best) == ("n/a", "n/a", "n/a")  # the planner has no Gymnasium task
        finals = _final_scores(sweep, ablation)
        assert int(n) == len(finals) == (2 if ablation == "none" else 1)
        assert frames == "300"
        assert abs(float(r_av) - statistics.fmean(finals)) <= 0.05 + 1e-9  # printed with one decimal
        assert abs(float(r_best) - max(finals)) <= 0.05 + 1e-9
        low, high = (float(v) for v in ci.strip("[]").split(","))
        assert low <= float(r_av) <= high
        if random != "n/a":
            assert abs(float(margin) - (float(r_av) - float(random))) <= 0.1 + 1e-9
    assert "planner" in text and "margin over the random policy" in text


def test_normalised_scores_put_random_at_zero_and_the_planner_at_one(monkeypatch, tmp_path):
    """A hand-computed row: random 27.2, planner 827.2, final scores 500 and 700."""
    from ddpg_trl import report as report_module
    from ddpg_trl.report import Run

    monkeypatch.setattr(report_module, "random_baseline", lambda: {"cartpole_swingup": 27.2})
    monkeypatch.setattr(report_module, "planner_baseline", lambda: {"cartpole_swingup": 827.2})
    runs = [Run(path=tmp_path, name=f"s{seed}", task="cartpole_swingup", preset="paper", obs=obs, ablation="none",
                seed=seed, gamma=0.99, frames=[0, 1000], returns=[0.0, final], calibration=None)
            for obs in ("state", "pixels_state") for seed, final in ((0, 500.0), (1, 700.0))]
    state, cntrl = summarise(runs)
    assert state["r_av_normalised"] == pytest.approx((600 - 27.2) / 800)  # 0.716
    assert state["r_best_normalised"] == pytest.approx((700 - 27.2) / 800)  # 0.841
    assert state["paper_normalised"] == 0.844  # the paper's Table 1, low-dimensional
    assert cntrl["paper_normalised"] is None  # the paper gives no figure for pixels and features together
    monkeypatch.setattr(report_module, "planner_baseline", lambda: {})
    assert summarise(runs)[0]["r_av_normalised"] is None


def test_report_is_byte_identical_when_made_twice(report):
    _, first_bytes = report
    assert len(first_bytes) == 4  # report.md and three figures
    for file, content in first_bytes.items():
        assert file.read_bytes() == content, file


def test_referenced_figures_are_pngs(report):
    path, _ = report
    text = path.read_text()
    images = [line.split("](", 1)[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert {i.split("/")[-1] for i in images} == {"curves_pendulum.png", "q_vs_return_pendulum.png",
                                                   "ablations_pendulum.png"}
    for image in images:
        data = (path.parent / image).read_bytes()
        assert len(data) > 1000 and data.startswith(PNG_MAGIC), image
    assert all(i.startswith("report/") for i in images)


def test_ablation_section_compares_with_the_full_method(report):
    text = report[0].read_text()
    section = text.split("## Ablations", 1)[1].split("\n## ", 1)[0]
    assert "no_batch_norm" in section and "| paper / state | none | 2 |" in section
    assert "vs none" in section


def test_ablation_table_tests_each_ablation_against_the_full_method(sweep, report):
    """Beside R_av: the median of the runs' curve means (every evaluation after frame 0) and the rank test's p
    against the full method. One ablation run against two full-method runs: of the three equally likely splits,
    two are as extreme as a value outside the other two (p = 2/3), all three as one between them (p = 1)."""
    section = report[0].read_text().split("## Ablations", 1)[1].split("\n## ", 1)[0]
    def cells(line):
        return [c.strip() for c in line.strip("|").split("|")]

    header = cells(next(line for line in section.splitlines() if line.startswith("| preset / obs")))
    rows = {row[1]: dict(zip(header, row)) for row in map(cells, section.splitlines())
            if row[0] == "paper / state"}
    curve_means = {name: [statistics.mean(r for f, r in curve if f > 0) for curve in _eval_curves(sweep, name)]
                   for name in ("none", "no_batch_norm")}
    assert len(curve_means["none"]) == 2 and len(curve_means["no_batch_norm"]) == 1
    for name, means in curve_means.items():
        assert rows[name]["median curve mean"] == f"{statistics.median(means):.1f}"
    assert rows["none"]["p (finals)"] == rows["none"]["p (curve means)"] == ""  # the full method is the reference

    def expected(one, two):
        return "1.000" if min(two) < one < max(two) else "0.667"

    finals = {name: _final_scores(sweep, name) for name in ("none", "no_batch_norm")}
    assert rows["no_batch_norm"]["p (finals)"] == expected(finals["no_batch_norm"][0], finals["none"])
    assert rows["no_batch_norm"]["p (curve means)"] == expected(curve_means["no_batch_norm"][0], curve_means["none"])


def test_compare_ablations_gives_the_tables_comparison_as_data(sweep, report):
    """What the ablation table shows, as numbers a script can use (benchmarks/reproduction.py writes them to
    its JSON): per setting the runs' finals and curve means read from their files, the full method as the
    ablation's reference, and the table's p values."""
    rows = {r["ablation"]: r for r in compare_ablations(load_runs(sweep))}
    assert set(rows) == {"none", "no_batch_norm"}
    for name, row in rows.items():
        curves = _eval_curves(sweep, name)
        assert row["task"] == "pendulum" and row["n"] == len(curves)
        assert sorted(row["finals"]) == pytest.approx(sorted(c[-1][1] for c in curves))
        assert sorted(row["curve_means"]) == pytest.approx(sorted(statistics.mean(r for f, r in c if f > 0)
                                                                  for c in curves))
        assert row["median_curve_mean"] == pytest.approx(statistics.median(row["curve_means"]))
    assert rows["none"]["reference"] is None and rows["none"]["p_finals"] is None
    ablated = rows["no_batch_norm"]
    assert ablated["reference"] == rows["none"]["setting"] == "paper / state"
    assert ablated["p_curve_means"] == pytest.approx(rank_test_p(ablated["curve_means"], rows["none"]["curve_means"]))
    section = report[0].read_text().split("## Ablations", 1)[1]
    line = next(line for line in section.splitlines() if "| no_batch_norm |" in line)
    cells = f"| {ablated['p_finals']:.3f} | {ablated['median_curve_mean']:.1f} | {ablated['p_curve_means']:.3f} |"
    assert cells in line
    assert compare_ablations([r for r in load_runs(sweep) if r.ablation == "none"]) == []  # no ablation: nothing


def test_ablation_curves_plot_each_ablation_with_its_own_full_method(tmp_path):
    """A sweep that also holds a TD3 full method without ablations: the ablation figure draws the paper
    preset's ablation and the paper preset's full method, not the TD3 runs under the same "none" label."""
    from ddpg_trl.report import Run, _ablation_groups

    def run(name, components, ablation, final):
        return Run(path=tmp_path, name=name, task="cartpole_swingup", preset="paper", obs="state", ablation=ablation,
                   seed=0, gamma=0.99, frames=[0, 1000], returns=[0.0, final], calibration=None,
                   components=components)

    runs = [run("full", "", "none", 500.0), run("td3", "loss=td3", "none", 800.0),
            run("no_bn", "", "no_batch_norm", 400.0)]
    groups = _ablation_groups(runs, compare_ablations(runs))
    assert {label: [r.name for r in g] for label, g in groups.items()} == {"none": ["full"], "no_batch_norm": ["no_bn"]}
    with_td3_ablation = [*runs, run("td3_no_bn", "loss=td3", "no_batch_norm", 700.0)]
    groups = _ablation_groups(with_td3_ablation, compare_ablations(with_td3_ablation))
    assert {label: [r.name for r in g] for label, g in groups.items()} == {  # two references: the settings name them
        "paper / state": ["full"], "paper / state / loss=td3": ["td3"], "paper / state / no_batch_norm": ["no_bn"],
        "paper / state / loss=td3 / no_batch_norm": ["td3_no_bn"]}


def _enumerated_p(a, b):
    """The rank test by listing every split of the pool: U counts the pairs a wins, ties as half."""
    def u(x, y):
        return sum((xi > yi) + 0.5 * (xi == yi) for xi in x for yi in y)

    pool, centre = list(a) + list(b), len(a) * len(b) / 2
    seen = abs(u(a, b) - centre)
    splits = [abs(u([pool[i] for i in idx], [pool[i] for i in range(len(pool)) if i not in idx]) - centre)
              for idx in itertools.combinations(range(len(pool)), len(a))]
    return sum(s >= seen - 1e-9 for s in splits) / len(splits)


def test_rank_test_p_is_the_exact_mann_whitney_test():
    """Fully separated samples of 3 and 3: 2 of the 20 splits are as extreme (p = 0.1); identical samples: 1;
    ties and unequal sizes as listing every split gives; 10 against 10 in a moment (2 of 184,756 splits)."""
    assert rank_test_p([1, 2, 3], [4, 5, 6]) == pytest.approx(0.1)
    assert rank_test_p([4, 5, 6], [1, 2, 3]) == pytest.approx(0.1)
    assert rank_test_p([1, 2, 3], [1, 2, 3]) == pytest.approx(1.0)
    for a, b in [([2, 2, 3], [2, 4, 5, 5]), ([1.5, 7], [1.5, 1.5, 3]), ([0, 0, 0, 1], [1, 1]), ([3], [1, 2, 3])]:
        assert rank_test_p(a, b) == pytest.approx(_enumerated_p(a, b)), (a, b)
    assert rank_test_p(range(10), range(10, 20)) == pytest.approx(2 / math.comb(20, 10))
    with pytest.raises(ValueError):
        rank_test_p([], [1.0])


def test_library_functions_agree_with_the_report(sweep, report):
    runs = load_runs(sweep)
    assert [(r.setting, r.seed) for r in runs] == [("paper / state", 0), ("paper / state", 1),
                                                   ("paper / state / no_batch_norm", 0)]
    assert all(r.calibration and len(r.calibration[0]) == len(r.calibration[1]) > 0 for r in runs)
    rows = summarise(runs)
    text = report[0].read_text()
    for row in rows:
        assert _table_row(text, row["task"], row["setting"])[4] == f"{row['r_av']:.1f}"


def test_old_runs_without_calibration_or_preset_are_reported(sweep, tmp_path):
    """A run from before presets, ablations and q_calibration.jsonl, and a directory that is not a run."""
    old = tmp_path / "old" / "pendulum_seed0"
    old.mkdir(parents=True)
    shutil.copy(sweep / "pendulum_seed0_0" / "metrics.jsonl", old)
    config = (sweep / "pendulum_seed0_0" / "config.yaml").read_text().splitlines()
    (old / "config.yaml").write_text("\n".join(l for l in config if not l.startswith(("preset:", "ablation:"))))
    (tmp_path / "old" / "stray").mkdir()
    shutil.copy(sweep / "pendulum_seed1_1" / "metrics.jsonl", tmp_path / "old" / "stray")

    path = write_report(tmp_path / "old", out=tmp_path / "out" / "summary.md")
    text = path.read_text()
    assert path == tmp_path / "out" / "summary.md"
    assert _table_row(text, "pendulum", "paper / state")[2] == "1"
    assert "No Q-calibration data" in text and "`pendulum_seed0`" in text
    assert not (tmp_path / "out" / "summary" / "q_vs_return_pendulum.png").exists()
    assert (tmp_path / "out" / "summary" / "curves_pendulum.png").read_bytes().startswith(PNG_MAGIC)
    assert "## Ablations" not in text
    assert "`stray: no config.yaml`" in text


def test_a_report_at_a_budget_reads_each_run_as_it_stood_and_leaves_out_runs_short_of_it(sweep, tmp_path):
    """A sweep still running: a copy of a seed whose metrics stop at 200 frames, as if it were still training."""
    view = tmp_path / "sweep"
    shutil.copytree(sweep, view, ignore=shutil.ignore_patterns("report*"))
    behind = view / "pendulum_seed1_1"
    for name in ("metrics.jsonl", "q_calibration.jsonl"):
        lines = (behind / name).read_text().splitlines()
        (behind / name).write_text("".join(f"{line}\n" for line in lines if json.loads(line)["frames"] <= 200))

    text = write_report(view, out=tmp_path / "at300.md", frames=300).read_text()
    assert "3 runs" not in text and "2 runs, each as it stood at 300 frames" in text
    assert _table_row(text, "pendulum", "paper / state")[2] == "1"  # the seed still at 200 is not averaged in
    assert "`pendulum_seed1_1: evaluated to 200 frames, short of the report's 300`" in text

    at200 = load_runs(view, frames=200)
    assert len(at200) == 3 and all(run.frames[-1] == 200 for run in at200)
    for run in at200:  # the final score and the Q estimates are those of the 200-frame evaluation
        rows = [json.loads(line) for line in (run.path / "metrics.jsonl").read_text().splitlines()]
        assert run.final == next(r["eval/return_mean"] for r in rows if r["frames"] == 200 and "eval/return_mean" in r)
        calibration = [json.loads(line) for line in (run.path / "q_calibration.jsonl").read_text().splitlines()]
        assert run.calibration[0] == next(c["q"] for c in calibration if c["frames"] == 200)
    assert _table_row(write_report(view, out=tmp_path / "at200.md", frames=200).read_text(),
                      "pendulum", "paper / state")[3] == "200"


def test_a_report_made_again_over_fewer_tasks_leaves_no_figure_of_the_others(sweep, tmp_path):
    """A report written where an earlier one was (as ``reproduction.py`` does at each budget) holds the figures
    of the tasks it reports and no other; files of other names in the folder stay."""
    out = tmp_path / "report.md"
    figures = tmp_path / "report"
    figures.mkdir()
    stale = [figures / "curves_cheetah_run.png", figures / "q_vs_return_cheetah_run.png",
             figures / "ablations_cheetah_run.png"]
    for png in stale:
        png.write_bytes(PNG_MAGIC)
    (figures / "notes.txt").write_text("mine")
    text = write_report(sweep, out=out).read_text()
    assert not any(png.exists() for png in stale)
    assert (figures / "notes.txt").read_text() == "mine"
    drawn = sorted(p.name for p in figures.glob("*.png"))
    assert drawn and all(f"report/{name}" in text for name in drawn)


def test_reproduction_keeps_each_budgets_entry_and_report(sweep, tmp_path, monkeypatch):
    """`benchmarks/reproduction.py --report-only` at a second budget adds to its results instead of replacing the
    first budget's (a sweep part-way to a larger budget must not cost the complete report of a smaller one)."""
    reproduction, results, _ = _reproduction_in(tmp_path, sweep, monkeypatch)
    for frames in ("300", "200"):
        _reproduce(reproduction, monkeypatch, "--frames", frames, "--report-only")
    data = json.loads((results / "reproduction.json").read_text())
    assert data["latest"] == "200" and list(data["budgets"]) == ["200", "300"]  # ordered by budget
    for budget in ("200", "300"):
        entry = data["budgets"][budget]
        assert entry["frames"] == int(budget) and entry["runs"] == 3 and entry["left_out"] == []
        assert entry["command"].endswith(f"--frames {budget} --report-only")
        report = (results / "reproduction" / budget / "report.md").read_text()
        assert f"3 runs, each as it stood at {budget} frames" in report
        assert {row["task"] for row in entry["table"]} == {"pendulum"}


def _reproduction_in(tmp_path, sweep, monkeypatch):
    """benchmarks/reproduction.py with its sweep, results and record under ``tmp_path``; the sweep a copy of
    the tiny one."""
    from tests.conftest import load_benchmark

    reproduction = load_benchmark("reproduction")
    results, view = tmp_path / "results", tmp_path / "sweep"
    shutil.copytree(sweep, view, ignore=shutil.ignore_patterns("report*"))
    monkeypatch.setattr(reproduction, "REPO", tmp_path)
    monkeypatch.setattr(reproduction, "SWEEP", view)
    monkeypatch.setattr(reproduction, "RESULTS", results)
    monkeypatch.setattr(sys.modules["_common"], "RESULTS", results)
    return reproduction, results, view


def _reproduce(reproduction, monkeypatch, *args):
    monkeypatch.setattr(sys, "argv", ["reproduction.py", *args])
    reproduction.main()


def test_reproduction_reports_from_its_record_when_the_run_directories_are_gone(sweep, tmp_path, monkeypatch,
                                                                                 capsys):
    """A fresh clone has no run directories: the committed record of each run (no checkpoint, no replay) gives
    the same report, a run started again from zero does not replace its record further along, and an entry is
    not replaced by one of fewer runs."""
    reproduction, results, view = _reproduction_in(tmp_path, sweep, monkeypatch)
    _reproduce(reproduction, monkeypatch, "--frames", "300", "--report-only")
    record = results / "reproduction" / "record"
    first = json.loads((results / "reproduction.json").read_text())["budgets"]["300"]
    names = sorted(p.parent.name for p in view.rglob("metrics.jsonl"))
    assert sorted(p.name for p in record.iterdir()) == names and first["runs"] == 3
    for name in names:
        assert (record / name / "metrics.jsonl").read_text() == (view / name / "metrics.jsonl").read_text()
        assert not list((record / name).rglob("*.pt"))  # what the report reads, not what resuming needs
        kept = [json.loads(line)["frames"] for line in (record / name / "q_calibration.jsonl").read_text().splitlines()]
        assert kept == [300]  # the budget's evaluation, not every one

    shutil.rmtree(view)  # the clone: no run directories, the record committed
    view.mkdir()
    _reproduce(reproduction, monkeypatch, "--frames", "300", "--report-only")
    again = json.loads((results / "reproduction.json").read_text())["budgets"]["300"]
    assert again["table"] == first["table"] and again["left_out"] == []
    assert "3 runs, each as it stood at 300 frames" in (results / "reproduction" / "300" / "report.md").read_text()

    restarted = view / names[0]  # trained again from zero, evaluated at its first frame only
    shutil.copytree(sweep / names[0], restarted)
    rows = [json.loads(line) for line in (restarted / "metrics.jsonl").read_text().splitlines()]
    (restarted / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows if r["frames"] == 0))
    _reproduce(reproduction, monkeypatch, "--frames", "300", "--report-only")
    assert (record / names[0] / "metrics.jsonl").read_text() == (sweep / names[0] / "metrics.jsonl").read_text()

    shutil.rmtree(record / names[0])  # now the record holds two runs where the entry was made from three
    _reproduce(reproduction, monkeypatch, "--frames", "300", "--report-only")
    assert "kept the 300 entry" in capsys.readouterr().err
    assert json.loads((results / "reproduction.json").read_text())["budgets"]["300"]["runs"] == 3


def test_the_reproduction_record_is_committed_with_the_results():
    """The record is what survives a new clone: git must not ignore it (as it ignores run directories)."""
    import subprocess

    from tests.conftest import REPO

    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    for path in ("benchmarks/results/reproduction/record/task_none_seed0/metrics.jsonl",
                 "benchmarks/results/reproduction/record/task_none_seed0/.hydra/hydra.yaml"):
        assert subprocess.run(["git", "check-ignore", "-q", path], cwd=REPO).returncode == 1, path
    assert subprocess.run(["git", "check-ignore", "-q", "benchmarks/runs/reproduction/x/metrics.jsonl"],
                          cwd=REPO).returncode == 0  # the run directories themselves stay out


def test_reproduction_trains_only_the_runs_its_record_lacks(tmp_path, monkeypatch):
    """Runs recorded at the budget are left out of the sweep's commands; the rest are grouped into Hydra
    multiruns over the seeds they need, each run in its named directory."""
    from tests.conftest import load_benchmark

    reproduction = load_benchmark("reproduction")
    monkeypatch.setattr(reproduction, "REPO", tmp_path)
    monkeypatch.setattr(reproduction, "SWEEP", tmp_path / "sweep")
    runs = reproduction.planned(["cartpole_swingup", "reacher_easy"], [0, 1], ["no_batch_norm"])
    assert len(runs) == 6 and runs[0] == ("cartpole_swingup", "none", 0)
    todo = [run for run in runs if run != ("reacher_easy", "none", 0)]
    commands = [" ".join(cmd[3:]) for cmd in reproduction.sweeps(todo, 1000)]
    assert len(commands) == 2
    assert "seed=0,1 " in commands[0] and commands[0].endswith("+task=cartpole_swingup +ablation=none,no_batch_norm")
    assert "seed=1 " in commands[1] and commands[1].endswith("+task=reacher_easy +ablation=none")
    assert all("total_frames=1000" in c and "resume=auto" in c for c in commands)
    assert reproduction.run_name(*runs[1]) == "cartpole_swingup_no_batch_norm_seed0"


@pytest.mark.parametrize("frames", ["400", "0"])
def test_a_budget_no_run_has_reached_or_below_one_gives_one_error_line(sweep, tmp_path, frames):
    proc = run_module("ddpg_trl.report", str(sweep), "--out", str(tmp_path / "r.md"), "--frames", frames,
                      cwd=tmp_path)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and frames in lines[0], proc.stderr
    assert not (tmp_path / "r.md").exists()


@pytest.mark.parametrize("which", ["missing", "empty"])
def test_bad_sweep_dir_gives_one_error_line(tmp_path, which):
    target = tmp_path / which
    if which == "empty":
        (target / "some_run").mkdir(parents=True)
    proc = run_module("ddpg_trl.report", str(target), cwd=tmp_path)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(target) in lines[0], proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert not (target / "report.md").exists()


def test_bootstrap_ci_brackets_the_mean_and_narrows_with_more_seeds():
    rng = np.random.default_rng(1)
    widths = []
    for n in (5, 50, 500):
        sample = rng.normal(10.0, 2.0, size=n)
        low, high = bootstrap_ci(sample)
        assert low < sample.mean() < high
        widths.append(high - low)
    assert widths[0] > widths[1] > widths[2]
    assert bootstrap_ci(sample) == bootstrap_ci(sample)  # fixed RNG seed
    assert bootstrap_ci([3.5]) == (3.5, 3.5)
    with pytest.raises(ValueError):
        bootstrap_ci([])


def test_each_run_records_its_software_and_the_report_prints_it(sweep, report):
    """The versions a run ran with are in its directory and in the report's Software table."""
    from importlib import metadata

    path, _ = report
    text = path.read_text()
    for run_dir in sorted(p.parent for p in sweep.glob("*/metrics.jsonl")):
        entries = json.loads((run_dir / "versions.json").read_text())
        assert [e["frames"] for e in entries] == [0]
        assert entries[0]["versions"]["torchrl"] == metadata.version("torchrl")
    assert "## Software" in text
    assert f"| torch | {metadata.version('torch')} |" in text
    assert f"| mujoco | {metadata.version('mujoco')} |" in text
    assert f"| torch_cpu_kernels | {machine_fingerprint()['torch_cpu_kernels']} |" in text
    assert f"| cpu | {machine_fingerprint()['cpu']} |" in text


def test_runs_with_other_versions_are_counted_apart(sweep, tmp_path):
    """A run under another torch shows as such; a run that never recorded its versions says so."""
    from importlib import metadata

    root = tmp_path / "mixed"
    for name in ("pendulum_seed0_0", "pendulum_seed1_1"):
        shutil.copytree(sweep / name, root / name)
    other = root / "pendulum_seed1_1" / "versions.json"
    entries = json.loads(other.read_text())
    entries[0]["versions"]["torch"] = "0.0.1"
    other.write_text(json.dumps(entries))
    (root / "pendulum_seed0_0" / "versions.json").unlink()
    text = write_report(root).read_text()
    assert "| torch | 0.0.1 (1 runs), not recorded (1 runs) |" in text
    assert f"| cpu | {machine_fingerprint()['cpu']} (1 runs), not recorded (1 runs) |" in text
    assert metadata.version("torch") not in text.split("## Software")[1].split("## Runs")[0]


def test_a_component_chosen_on_the_command_line_is_a_setting_of_its_own(sweep, tmp_path):
    swept = shutil.copytree(sweep, tmp_path / "sweep")
    td3 = run_module("ddpg_trl.train", "-m", "+task=pendulum", "loss=td3", "seed=0", *TINY, "logger=none",
                     f"hydra.sweep.dir={swept}", "hydra.sweep.subdir=td3_${hydra.job.num}", cwd=tmp_path)
    assert td3.returncode == 0, td3.stderr[-3000:]
    settings = {run.name: run.setting for run in load_runs(swept)}
    assert settings["td3_0"] == "paper / state / loss=td3"
    assert sorted(v for k, v in settings.items() if k != "td3_0" and "ablation" not in k) == ["paper / state"] * 2
    rows = {row["setting"]: row["n"] for row in summarise(load_runs(swept))}
    assert rows["paper / state / loss=td3"] == 1 and rows["paper / state"] == 2


def test_runs_name_their_setting_by_the_choices_hydra_recorded_or_their_old_keys(sweep, tmp_path):
    """New runs: the experiment/obs/ablation choices of .hydra/hydra.yaml; runs without that record: the
    preset/obs/ablation keys their config.yaml held before the choices were read from Hydra."""
    assert {r.setting for r in load_runs(sweep)} == {"paper / state", "paper / state / no_batch_norm"}
    old = tmp_path / "old" / "run"
    old.mkdir(parents=True)
    shutil.copy(sweep / "pendulum_seed0_0" / "metrics.jsonl", old)
    config = (sweep / "pendulum_seed0_0" / "config.yaml").read_text()
    (old / "config.yaml").write_text(config + "preset: modern_pixels\nobs: pixels\n")
    assert [r.setting for r in load_runs(tmp_path / "old")] == ["modern_pixels / pixels"]
