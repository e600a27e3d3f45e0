"""Summarise a sweep: ``python -m ddpg_trl.report SWEEP_DIR [--out FILE]``.

Finds every run under ``SWEEP_DIR`` (a directory holding ``metrics.jsonl``, at any depth), groups the runs
by task and setting (preset / observations / ablation), and writes a Markdown report: a table in the
format of the paper's Table 1, learning curves, Q-estimate-vs-return densities (the paper's Figure 3) and,
when the sweep holds ablation runs, an ablation comparison. The report goes to ``SWEEP_DIR/report.md``
(or ``FILE``) and its PNG figures to a folder beside it named after it without ``.md``
(``SWEEP_DIR/report/``). The report's path is printed. See ``docs/report.md``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import re
import sys
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml  # PyYAML comes with omegaconf; config.yaml is plain, resolved YAML

from ddpg_trl.baselines import PAPER_NORMALISED, planner_returns
from ddpg_trl.metrics import read_metrics
from ddpg_trl.versions import MACHINE_FIELDS, PACKAGES, RUN_FIELDS, read_versions

RESAMPLES = 10_000  # bootstrap resamples of the seeds, for the table and the curve bands
LEVEL = 0.95
RNG_SEED = 0  # a fixed bootstrap RNG, so the same runs always give the same report
NO_ABLATION = "none"
NORMALISED_NOTE = ("Normalised scores put the uniform-random policy at 0 and the planning baseline at 1: "
                   "(R - random) / (planner - random), with the planner's mean return from "
                   "`python -m ddpg_trl.baselines.planner --all` (n/a for tasks it has no return for). \"paper's "
                   "normalised R_av\" is the paper's Table 1 for the closest of its tasks and the same observations; "
                   "its tasks were its own MuJoCo models and its planner iLQG, so the comparison is loose. The "
                   "margin over the random policy is shown for every task.")
SCORES_NOTE = ("A run's final score is its last `eval/return_mean`. R_av is the mean of the final scores over the "
               "seeds of a row, R_best the best seed's. The 95% CI is a percentile bootstrap of R_av: the seeds "
               f"resampled with replacement {RESAMPLES:,} times (fixed RNG seed {RNG_SEED}); with one seed it is "
               "the value itself. \"random\" is the uniform-random policy's mean return (`ddpg_trl.baselines`); "
               "n/a where the task has no measured baseline. \"frames\" are the frames of the final evaluations.")
CURVES_NOTE = ("Eval return against frames: the mean over seeds with a 95% percentile-bootstrap band over seeds "
               f"({RESAMPLES:,} resamples at each evaluation). Horizontal lines: the random policy's and the "
               "planner's returns, where measured; with both, the right axis reads the normalised score.")
CALIBRATION_NOTE = ("As the paper's Figure 3: the critic's Q(s_t, a_t) against the discounted return observed "
                    "from s_t (gamma = `loss.gamma`), for the steps of each run's last evaluation in "
                    "`q_calibration.jsonl`, pooled over seeds. Points on the dashed y = x line are estimated "
                    "exactly.")
ABLATIONS_NOTE = ("Final scores of each ablation beside the full method (\"none\") of the same preset, "
                  "observations and components; \"vs none\" is R_av minus that row's R_av. A run's curve mean is "
                  "its mean eval return over all its evaluations after frame 0: one evaluation's return can swing "
                  "by hundreds from the next, a whole curve much less. p is the exact two-sided Mann-Whitney "
                  "(rank-sum) test of the row's runs against the full method's, on the final scores and on the "
                  "curve means; with 5 seeds against 5, p cannot go below 0.008.")


class ReportError(Exception):
    """Input the report cannot be made from (no such directory, no runs); one line for the user."""


@dataclass
class Run:
    """One training run, as the report sees it.

    Attributes:
        path: the run directory.
        name: its path relative to the sweep directory (how the report names it).
        task: ``task_name`` of its config.
        preset, obs, ablation: what its setting is made of: its command's ``experiment``, ``obs`` and
            ``ablation`` choices (from Hydra's record, ``.hydra/hydra.yaml``; defaults "paper", "state", "none").
        components: the algorithm's component groups its command chose, e.g. ``"loss=td3"`` (from Hydra's
            record of the command line, ``.hydra/overrides.yaml``; empty when it chose none or left no record).
        seed: its ``seed``.
        gamma: ``loss.gamma``, the discount of the observed returns in ``q_calibration.jsonl``.
        frames: the frames of its evaluations, in order.
        returns: ``eval/return_mean`` of those evaluations.
        calibration: the (Q estimates, observed discounted returns) of its last evaluation, or ``None``
            when the run has no ``q_calibration.jsonl``.
        versions: the software it ran with, one dict per entry of its ``versions.json`` (empty when it has
            none: a run from before versions were recorded).
    """

    path: Path
    name: str
    task: str
    preset: str
    obs: str
    ablation: str
    seed: int
    gamma: float
    frames: list[int]
    returns: list[float]
    calibration: tuple[list[float], list[float]] | None
    versions: list[dict] = field(default_factory=list)
    components: str = ""

    @property
    def setting(self) -> str:
        """``preset / obs``, then the chosen components and the ablation where there are any, e.g.
        "paper / state" or "paper / state / loss=td3"."""
        parts = [self.preset, self.obs, *([self.components] if self.components else []),
                 *([self.ablation] if self.ablation != NO_ABLATION else [])]
        return " / ".join(parts)

    @property
    def final(self) -> float:
        """The final score: the last evaluation's ``eval/return_mean``."""
        return self.returns[-1]

    @property
    def curve_mean(self) -> float:
        """The mean eval return over the run's evaluations after frame 0 (its final score if it has no other)."""
        later = [r for f, r in zip(self.frames, self.returns) if f > 0]
        return float(np.mean(later)) if later else self.final


# ---------------------------------------------------------------------------------------------- loading


def load_runs(sweep_dir: str | Path, skipped: list[str] | None = None, frames: int | None = None) -> list[Run]:
    """Read every run under ``sweep_dir`` (each directory holding a ``metrics.jsonl``, at any depth).

    Args:
        sweep_dir: the sweep directory (``hydra.sweep.dir``), or any directory above runs.
        skipped: if given, gets one ``"path: reason"`` line per run directory that could not be read
            (no ``config.yaml``, no evaluation yet, unreadable JSON, short of ``frames``).
        frames: read each run as it stood at this many frames: its evaluations up to there, the last of them
            its final score, the Q estimates of that evaluation. A run not yet evaluated at ``frames`` or
            later is skipped, so that a sweep still running compares its runs at one budget. ``None``: as
            they stand.

    Returns:
        The runs, sorted by task, setting (ablation "none" first), seed and path.

    Raises:
        ReportError: ``sweep_dir`` is not a directory, or holds no readable run.

    Example:
        >>> runs = load_runs("multirun/2026-12-13_10-00-00")                         # doctest: +SKIP
        >>> [(r.task, r.setting, r.seed, r.final) for r in runs][:1]                 # doctest: +SKIP
        [('pendulum', 'paper / state', 0, -1050.3)]
    """
    root = Path(sweep_dir)
    if not root.is_dir():
        raise ReportError(f"no directory {str(root)!r}")
    runs = []
    for metrics in sorted(root.rglob("metrics.jsonl")):
        try:
            runs.append(_load_run(metrics.parent, _relative(metrics.parent, root), frames))
        except ReportError as err:
            if skipped is not None:
                skipped.append(f"{_relative(metrics.parent, root)}: {err}")
    if not runs and frames is not None:
        raise ReportError(f"no run under {str(root)!r} has been evaluated at {frames} frames or later")
    if not runs:
        raise ReportError(f"no runs under {str(root)!r}: no directory there holds a readable metrics.jsonl "
                          "with an evaluation (make a sweep with python -m ddpg_trl.train -m ...)")
    return sorted(runs, key=lambda r: (r.task, _setting_key(r), r.seed, str(r.path)))


def _load_run(run_dir: Path, name: str, frames: int | None = None) -> Run:
    cfg = _read_config(run_dir / "config.yaml")
    try:
        evals = [row for row in read_metrics(run_dir) if "eval/return_mean" in row]
    except (ValueError, OSError) as err:  # a run killed mid-write can leave a broken last line
        raise ReportError(f"unreadable metrics.jsonl: {err}") from err
    if not evals:
        raise ReportError("no evaluation in metrics.jsonl yet")
    if frames is not None:
        if evals[-1]["frames"] < frames:
            raise ReportError(f"evaluated to {int(evals[-1]['frames'])} frames, short of the report's {frames}")
        evals = [row for row in evals if row["frames"] <= frames]
    try:
        preset, obs, ablation = _setting_choices(run_dir, cfg)
        return Run(path=run_dir, name=name, task=str(cfg["task_name"]), preset=preset, obs=obs, ablation=ablation,
                   seed=int(cfg.get("seed", 0)), gamma=float((cfg.get("loss") or {}).get("gamma", "nan")),
                   frames=[int(r["frames"]) for r in evals],
                   returns=[float(r["eval/return_mean"]) for r in evals],
                   calibration=_last_calibration(run_dir / "q_calibration.jsonl", evals[-1]["frames"]),
                   versions=[entry["versions"] for entry in read_versions(run_dir)],
                   components=_chosen_components(run_dir))
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ReportError(f"config.yaml or metrics.jsonl lacks a usable {err}") from err


def _read_config(path: Path) -> dict:
    """The run's resolved ``config.yaml`` (plain YAML: the training command resolved it)."""
    if not path.is_file():
        raise ReportError("no config.yaml")
    try:
        cfg = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, OSError) as err:
        raise ReportError(f"unreadable config.yaml: {err}") from err
    if not isinstance(cfg, dict) or "task_name" not in cfg:
        raise ReportError("config.yaml has no task_name")
    return cfg


def _setting_choices(run_dir: Path, cfg: dict) -> tuple[str, str, str]:
    """The run's ``experiment``, ``obs`` and ``ablation`` choices, as Hydra recorded them in
    ``.hydra/hydra.yaml``; runs from before that read them from their config's ``preset``, ``obs`` and
    ``ablation`` keys."""
    try:
        hydra_cfg = yaml.safe_load((run_dir / ".hydra" / "hydra.yaml").read_text())
        choices = hydra_cfg["hydra"]["runtime"]["choices"] or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        choices = {}
    return (str(choices.get("experiment") or cfg.get("preset", "paper")),
            str(choices.get("obs") or cfg.get("obs", "state")),
            str(choices.get("ablation") or cfg.get("ablation", NO_ABLATION)))


def _last_calibration(path: Path, frames: float) -> tuple[list[float], list[float]] | None:
    """The pairs of the last complete line of ``q_calibration.jsonl`` up to ``frames`` (the run's last
    evaluation read); ``None`` for runs without one."""
    if not path.is_file():
        return None
    for line in reversed(path.read_text().splitlines()):
        try:
            row = json.loads(line)
            if row.get("frames", frames) > frames:  # an evaluation past the report's budget
                continue
            return [float(v) for v in row["q"]], [float(v) for v in row["return"]]
        except (ValueError, KeyError, TypeError):
            continue  # blank or half-written line
    return None


def _setting_key(run: Run) -> tuple:
    return run.preset, run.obs, run.components, run.ablation != NO_ABLATION, run.ablation


# Config groups that change the algorithm: a run whose command chose one is a setting of its own.
COMPONENT_GROUPS = ("loss", "buffer", "exploration", "network")


def _chosen_components(run_dir: Path) -> str:
    """``"loss=td3, buffer=prioritized"``: the component groups of the run's command line, in that order."""
    path = run_dir / ".hydra" / "overrides.yaml"
    try:
        overrides = yaml.safe_load(path.read_text()) if path.is_file() else []
    except (yaml.YAMLError, OSError):
        return ""
    chosen = dict(o.split("=", 1) for o in overrides or [] if isinstance(o, str) and "=" in o)
    return ", ".join(f"{g}={chosen[g]}" for g in COMPONENT_GROUPS if g in chosen)


def _relative(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix() if path != root else "."


# ---------------------------------------------------------------------------------------------- statistics


def bootstrap_ci(values: Sequence[float], resamples: int = RESAMPLES, level: float = LEVEL,
                 seed: int = RNG_SEED) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean of ``values``.

    ``values`` (one per seed) are resampled with replacement ``resamples`` times with a generator seeded
    by ``seed``, so the same values always give the same interval.

    Args:
        values: the sample, e.g. each seed's final score.
        resamples: number of bootstrap resamples.
        level: coverage of the interval.
        seed: seed of the resampling RNG.

    Returns:
        ``(low, high)``; both equal the value when there is a single one.

    Example:
        >>> low, high = bootstrap_ci([1.0, 2.0, 3.0, 4.0])
        >>> low <= 2.5 <= high
        True
        >>> bootstrap_ci([7.0])
        (7.0, 7.0)
    """
    sample = np.asarray(values, dtype=float)
    if sample.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    if sample.size == 1:
        return float(sample[0]), float(sample[0])
    rng = np.random.default_rng(seed)
    means = sample[rng.integers(0, sample.size, size=(resamples, sample.size))].mean(axis=1)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def rank_test_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Exact two-sided Mann-Whitney (rank-sum) p-value of samples ``a`` and ``b``, ties given their mean rank.

    Every way of splitting the pooled values into groups of ``len(a)`` and ``len(b)`` is equally likely under
    the null hypothesis; p is the fraction of splits whose rank sum lies at least as far from its mean as
    ``a``'s does. The splits are counted by rank sum, not listed, so large samples cost little.

    Args:
        a, b: the two samples (e.g. each seed's final score under two settings), neither empty.

    Returns:
        The p-value, in (0, 1].

    Example:
        >>> rank_test_p([1, 2, 3], [4, 5, 6])  # 2 of the 20 splits are as extreme
        0.1
    """
    a, b = list(a), list(b)
    if not a or not b:
        raise ValueError("the rank test needs two non-empty samples")
    pool = np.asarray(a + b, dtype=float)
    order = np.argsort(pool, kind="stable")
    ranks = np.empty(len(pool))
    ranks[order] = np.arange(1, len(pool) + 1)
    for value in np.unique(pool):  # tied values share their mean rank
        ranks[pool == value] = ranks[pool == value].mean()
    doubled = np.rint(2 * ranks).astype(int)  # mean ranks are multiples of 1/2: count in integers
    total, n = int(doubled.sum()), len(a)
    # counts[k][s]: the subsets of k pooled values whose doubled ranks add up to s.
    counts = np.zeros((n + 1, total + 1), dtype=object)
    counts[0][0] = 1
    for r in doubled:
        counts[1:, r:] = counts[1:, r:] + counts[:-1, :total + 1 - r]
    sums = np.arange(total + 1)
    centre = n * total / len(pool)
    observed = abs(int(doubled[:n].sum()) - centre)
    extreme = counts[n][np.abs(sums - centre) >= observed - 1e-9].sum()
    return float(extreme / counts[n].sum())


def summarise(runs: Iterable[Run]) -> list[dict]:
    """One row per (task, setting), in the format of the paper's Table 1.

    Args:
        runs: the runs, e.g. from :func:`load_runs`.

    Returns:
        Dicts with ``task``, ``setting``, ``preset``, ``obs``, ``ablation``, ``n`` (runs), ``frames`` (the
        final evaluations' frames, as ``(min, max)``), ``r_av`` (mean final score), ``ci`` (its bootstrap
        95% interval), ``r_best`` (best final score), ``random`` and ``margin`` (``r_av - random``; ``None``
        when there is no random baseline for the task).

    Example:
        >>> rows = summarise(load_runs("multirun/2026-12-13_10-00-00"))              # doctest: +SKIP
        >>> rows[0]["task"], rows[0]["setting"], rows[0]["n"]                        # doctest: +SKIP
        ('pendulum', 'paper / state', 2)
    """
    baseline, planners = random_baseline(), planner_baseline()
    rows = []
    for (task, _), group in _groups(runs, lambda r: (r.task, _setting_key(r))).items():
        finals = [r.final for r in group]
        r_av, r_best = float(np.mean(finals)), max(finals)
        rand, plan = baseline.get(task), planners.get(task)
        scale = None if rand is None or plan is None or plan == rand else plan - rand
        paper = PAPER_NORMALISED.get(task, {}).get(group[0].obs) if group[0].ablation == NO_ABLATION else None
        rows.append({"task": task, "setting": group[0].setting, "preset": group[0].preset,
                     "obs": group[0].obs, "ablation": group[0].ablation, "n": len(group),
                     "frames": (min(r.frames[-1] for r in group), max(r.frames[-1] for r in group)),
                     "r_av": r_av, "ci": bootstrap_ci(finals), "r_best": r_best, "random": rand,
                     "margin": None if rand is None else r_av - rand, "planner": plan,
                     "r_av_normalised": None if scale is None else (r_av - rand) / scale,
                     "r_best_normalised": None if scale is None else (r_best - rand) / scale,
                     "paper_normalised": paper})
    return rows


def random_baseline() -> dict[str, float]:
    """The random policy's mean return per task, from ``ddpg_trl.baselines``; ``{}`` if it is unavailable.

    The baseline module and its shipped measurements may be missing (older checkouts), and the report
    then shows "n/a" for the margin rather than failing.

    Example:
        >>> random_baseline().get("pendulum")                                        # doctest: +SKIP
        -1234.5
    """
    api = _baseline_module()
    try:
        return dict(api.random_returns()) if api is not None else {}
    except (OSError, ValueError, KeyError):  # no or malformed random_returns.json
        return {}


def planner_baseline() -> dict[str, float]:
    """The planner's mean return per task, from ``ddpg_trl.baselines``; ``{}`` where none is shipped.

    Example:
        >>> planner_baseline().get("cartpole_swingup")                               # doctest: +SKIP
        850.2
    """
    try:
        return planner_returns()
    except (OSError, ValueError, KeyError):  # a malformed planner_returns.json
        return {}


def _baseline_module():
    """The module that provides ``random_returns``: ``ddpg_trl.baselines.random`` or its package."""
    for name in ("ddpg_trl.baselines.random", "ddpg_trl.baselines"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if hasattr(module, "random_returns"):
            return module
    return None


def _groups(runs: Iterable[Run], key) -> dict:
    """Runs grouped by ``key``, groups and their members in input (sorted) order."""
    groups = defaultdict(list)
    for run in runs:
        groups[key(run)].append(run)
    return dict(groups)


def mean_curve(runs: Sequence[Run]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean eval return over seeds at each evaluation frame, with its bootstrap 95% band.

    At each frame, the runs that evaluated there are averaged (so a run that stopped early or is still
    going only counts where it has data).

    Args:
        runs: the runs of one setting.

    Returns:
        ``(frames, mean, low, high)`` arrays.

    Example:
        >>> frames, mean, low, high = mean_curve(load_runs("multirun/x"))            # doctest: +SKIP
    """
    by_frame = defaultdict(list)
    for run in runs:
        for frames, value in zip(run.frames, run.returns):
            by_frame[frames].append(value)
    frames = sorted(by_frame)
    bands = [bootstrap_ci(by_frame[f]) for f in frames]
    return (np.array(frames), np.array([np.mean(by_frame[f]) for f in frames]),
            np.array([b[0] for b in bands]), np.array([b[1] for b in bands]))


# ---------------------------------------------------------------------------------------------- figures


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # headless: no display on cluster nodes or in CI
    import matplotlib.pyplot as plt

    return plt


# The figures a report draws, by file name: removed from its folder before it draws them again, so that a
# report left where an earlier one was holds no figure of a task or ablation it no longer reports.
FIGURE_PATTERNS = ("curves_*.png", "q_vs_return_*.png", "ablations_*.png")


def _clear_figures(figures: Path) -> None:
    for pattern in FIGURE_PATTERNS:
        for png in figures.glob(pattern):
            png.unlink()


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # No "Software" stamp: the PNG bytes then depend on the data only.
    fig.savefig(path, dpi=100, metadata={"Software": None})
    _pyplot().close(fig)


def plot_curves(groups: dict[str, list[Run]], path: Path, title: str, random: float | None = None,
                planner: float | None = None) -> Path:
    """Eval return against frames, one line (mean over seeds, 95% bootstrap band) per group.

    Args:
        groups: ``{label: runs}``, e.g. ``{"paper / state": [...]}``.
        path: the PNG to write.
        title: the figure's title.
        random: the random policy's return, drawn as a horizontal line (``None``: none).
        planner: the planner's return, drawn likewise; with both, a normalised-score axis on the right.

    Example:
        >>> plot_curves({"paper / state": runs}, Path("report/curves_pendulum.png"), "pendulum")  # doctest: +SKIP
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    for label, runs in groups.items():
        frames, mean, low, high = mean_curve(runs)
        line, = ax.plot(frames, mean, marker="o" if len(frames) < 20 else None, label=f"{label} (n={len(runs)})")
        ax.fill_between(frames, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    for level, name, style in ((random, "random policy", ":"), (planner, "planner", "--")):
        if level is not None:
            ax.axhline(level, color="grey", linestyle=style, linewidth=1, label=f"{name} ({level:.1f})")
    if random is not None and planner is not None and planner != random:
        span = planner - random
        ax.secondary_yaxis("right", functions=(lambda r: (r - random) / span, lambda n: n * span + random),
                           ).set_ylabel("normalised score (random 0, planner 1)")
    ax.set(title=title, xlabel="frames", ylabel="eval return (mean over seeds)")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    _save(fig, path)
    return path


def plot_calibration(groups: dict[str, list[Run]], path: Path, title: str) -> Path:
    """Density of (estimated Q, observed discounted return) pairs, one subplot per group, with y = x.

    The pairs are each run's last evaluation in ``q_calibration.jsonl``, pooled over the group's seeds.

    Args:
        groups: ``{label: runs}``; every run must have ``calibration``.
        path: the PNG to write.
        title: the figure's title.

    Example:
        >>> plot_calibration({"paper / state": runs}, Path("report/q_pendulum.png"), "pendulum")  # doctest: +SKIP
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(groups), figsize=(5.6 * len(groups), 4.6), squeeze=False,
                             layout="constrained")
    for ax, (label, runs) in zip(axes[0], groups.items()):
        q = np.concatenate([r.calibration[0] for r in runs])
        observed = np.concatenate([r.calibration[1] for r in runs])
        finite = np.isfinite(q) & np.isfinite(observed)  # a diverged critic must not blank the plot
        q, observed = q[finite], observed[finite]
        low, high = _square_extent(q, observed)
        cells = ax.hexbin(q, observed, gridsize=40, extent=(low, high, low, high), mincnt=1, bins="log",
                          cmap="viridis")
        ax.plot([low, high], [low, high], color="black", linewidth=1, linestyle="--", label="y = x")
        ax.set(title=f"{label} (n={len(runs)})", xlabel="estimated Q", ylabel="observed discounted return",
               xlim=(low, high), ylim=(low, high), aspect="equal")
        ax.legend(loc="upper left", fontsize="small")
        fig.colorbar(cells, ax=ax, label="pairs (log scale)", shrink=0.8)
    fig.suptitle(title)
    _save(fig, path)
    return path


def _square_extent(*arrays: np.ndarray) -> tuple[float, float]:
    """One range for both axes, so that y = x is the diagonal; padded so it is never empty."""
    if not all(a.size for a in arrays):
        return -1.0, 1.0
    low = float(min(a.min() for a in arrays))
    high = float(max(a.max() for a in arrays))
    pad = max(0.05 * (high - low), 1e-3)
    return low - pad, high + pad


# ---------------------------------------------------------------------------------------------- markdown


def _fmt(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _fmt_frames(frames: tuple[int, int]) -> str:
    return str(frames[0]) if frames[0] == frames[1] else f"{frames[0]}-{frames[1]}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _score_table(rows: list[dict]) -> str:
    header = ["task", "setting", "seeds (n)", "frames", "R_av", "95% CI", "R_best", "random", "R_av - random",
              "planner", "normalised R_av", "normalised R_best", "paper's normalised R_av"]
    return _table(header, [[r["task"], r["setting"], str(r["n"]), _fmt_frames(r["frames"]), _fmt(r["r_av"]),
                            f"[{_fmt(r['ci'][0])}, {_fmt(r['ci'][1])}]", _fmt(r["r_best"]), _fmt(r["random"]),
                            _fmt(r["margin"]), _fmt(r["planner"]), _fmt(r["r_av_normalised"], 3),
                            _fmt(r["r_best_normalised"], 3), _fmt(r["paper_normalised"], 3)] for r in rows])


def _section_scores(rows: list[dict]) -> str:
    return "\n\n".join([
        "## Final scores",
        _score_table(rows),
        NORMALISED_NOTE,
        SCORES_NOTE,
    ])


def _section_curves(runs: list[Run], figures: Path, report: Path) -> str:
    parts = ["## Learning curves", CURVES_NOTE]
    randoms, planners = random_baseline(), planner_baseline()
    for task, task_runs in _groups(runs, lambda r: r.task).items():
        settings = _groups(task_runs, lambda r: r.setting)
        png = plot_curves(settings, figures / f"curves_{_slug(task)}.png", f"{task}: eval return",
                          random=randoms.get(task), planner=planners.get(task))
        parts += [f"### {task}", _image(png, report, f"{task} learning curves")]
    return "\n\n".join(parts)


def _section_calibration(runs: list[Run], figures: Path, report: Path) -> str:
    parts = ["## Q estimates against observed returns", CALIBRATION_NOTE]
    for task, task_runs in _groups(runs, lambda r: r.task).items():
        parts.append(f"### {task}")
        with_data = [r for r in task_runs if r.calibration and r.calibration[0]]
        missing = [r for r in task_runs if not (r.calibration and r.calibration[0])]
        if with_data:
            gammas = ", ".join(sorted({f"{r.gamma:g}" for r in with_data}))
            png = plot_calibration(_groups(with_data, lambda r: r.setting),
                                   figures / f"q_vs_return_{_slug(task)}.png",
                                   f"{task}: Q estimate vs observed return (gamma {gammas})")
            parts.append(_image(png, report, f"{task} Q against observed return"))
        if missing:
            names = ", ".join(f"`{r.name}`" for r in missing)
            parts.append(f"No Q-calibration data (no `q_calibration.jsonl`, written by newer runs) for: {names}; "
                         + ("those runs are left out of the plot." if with_data else "no plot for this task."))
    return "\n\n".join(parts)


def _section_ablations(runs: list[Run], rows: list[dict], figures: Path, report: Path) -> str:
    """Per task with ablation runs: their final scores and curve means beside "none", with rank tests, and their
    curves (the paper's Figure 2)."""
    parts, comparisons = ["## Ablations", ABLATIONS_NOTE], compare_ablations(runs)
    for task, task_runs in _groups(runs, lambda r: r.task).items():
        task_comparisons = [c for c in comparisons if c["task"] == task]
        if not task_comparisons:  # compare_ablations leaves out the tasks without ablation runs
            continue
        task_rows = [r for r in rows if r["task"] == task]
        parts += [f"### {task}", _ablation_table(task_rows, task_comparisons)]
        png = plot_curves(_ablation_groups(task_runs, task_comparisons), figures / f"ablations_{_slug(task)}.png",
                          f"{task}: ablations")
        parts.append(_image(png, report, f"{task} ablation curves"))
    return "\n\n".join(parts)


def _ablation_groups(task_runs: list[Run], comparisons: list[dict]) -> dict[str, list[Run]]:
    """The curves of the ablated settings among :func:`compare_ablations`'s rows and of their references (a full
    method with no ablation of it is left out), labelled by ablation when there is at most one reference (the
    usual case), by the whole setting otherwise."""
    references = {c["reference"] for c in comparisons if c["reference"] is not None}
    shown = references | {c["setting"] for c in comparisons if c["ablation"] != NO_ABLATION}
    label = (lambda r: r.ablation) if len(references) == 1 else (lambda r: r.setting)
    return _groups([r for r in task_runs if r.setting in shown], label)


def compare_ablations(runs: Iterable[Run]) -> list[dict]:
    """Each setting of a task that has ablation runs, compared with its full method (the paper's Figure 2).

    One evaluation's return swings by hundreds between evaluations; the mean over a whole curve much less, so
    each run is compared by both its final score and its curve mean (:attr:`Run.curve_mean`). An ablated
    setting's reference is the setting with the same preset, observations and components and no ablation.

    Args:
        runs: the runs, e.g. from :func:`load_runs`. Tasks without ablation runs are left out.

    Returns:
        One dict per (task, setting), in the runs' order, with ``task``, ``setting``, ``preset``, ``obs``,
        ``ablation``, ``n``, ``finals`` and ``curve_means`` (per run), ``median_final``,
        ``median_curve_mean``, ``reference`` (the full method's setting; ``None`` for a full method or where
        there is none) and ``p_finals``, ``p_curve_means``: the exact two-sided Mann-Whitney p of the
        finals and of the curve means against the reference's (:func:`rank_test_p`; ``None`` without one).

    Example:
        >>> rows = compare_ablations(load_runs("benchmarks/runs/reproduction"))      # doctest: +SKIP
        >>> [(r["ablation"], round(r["p_curve_means"] or 1, 3)) for r in rows][-1]   # doctest: +SKIP
        ('no_target_net_no_batch_norm', 0.008)
    """
    rows = []
    for task, task_runs in _groups(runs, lambda r: r.task).items():
        if all(r.ablation == NO_ABLATION for r in task_runs):
            continue
        by_setting = _groups(task_runs, lambda r: r.setting)
        full = {(g[0].preset, g[0].obs, g[0].components): setting
                for setting, g in by_setting.items() if g[0].ablation == NO_ABLATION}
        for setting, group in by_setting.items():
            first = group[0]
            finals, means = [r.final for r in group], [r.curve_mean for r in group]
            reference = None if first.ablation == NO_ABLATION else full.get((first.preset, first.obs, first.components))
            ref = by_setting.get(reference, [])
            rows.append({"task": task, "setting": setting, "preset": first.preset, "obs": first.obs,
                         "ablation": first.ablation, "n": len(group), "finals": finals, "curve_means": means,
                         "median_final": float(np.median(finals)), "median_curve_mean": float(np.median(means)),
                         "reference": reference,
                         "p_finals": rank_test_p(finals, [r.final for r in ref]) if ref else None,
                         "p_curve_means": rank_test_p(means, [r.curve_mean for r in ref]) if ref else None})
    return rows


def _ablation_table(task_rows: list[dict], comparisons: list[dict]) -> str:
    """Table 1's rows of one task beside :func:`compare_ablations`'s for the same settings."""
    r_av = {r["setting"]: r["r_av"] for r in task_rows}
    by_setting = {c["setting"]: c for c in comparisons}
    table = []
    for r in task_rows:
        c = by_setting[r["setting"]]
        delta = None if c["reference"] is None else r["r_av"] - r_av[c["reference"]]
        p_final = "" if c["p_finals"] is None else _fmt(c["p_finals"], 3)
        p_curve = "" if c["p_curve_means"] is None else _fmt(c["p_curve_means"], 3)
        table.append([f"{r['preset']} / {r['obs']}", r["ablation"], str(r["n"]), _fmt(r["r_av"]),
                      f"[{_fmt(r['ci'][0])}, {_fmt(r['ci'][1])}]", "" if r["ablation"] == NO_ABLATION else _fmt(delta),
                      p_final, _fmt(c["median_curve_mean"]), p_curve])
    return _table(["preset / obs", "ablation", "seeds (n)", "R_av", "95% CI", "vs none", "p (finals)",
                   "median curve mean", "p (curve means)"], table)


def _section_runs(runs: list[Run], skipped: list[str]) -> str:
    table = _table(["run", "task", "setting", "seed", "frames", "final score"],
                   [[f"`{r.name}`", r.task, r.setting, str(r.seed), str(r.frames[-1]),
                     _fmt(r.final)] for r in runs])
    parts = ["## Runs", "Run directories relative to the sweep directory.", table]
    if skipped:
        parts.append("Skipped run directories:\n\n" + "\n".join(f"- `{line}`" for line in skipped))
    return "\n\n".join(parts)


def _section_software(runs: list[Run]) -> str:
    """Each package's versions and the processors over the runs, with how many runs used each (a resumed run may
    count twice)."""
    counts: dict[str, dict[str, int]] = {name: {} for name in (*PACKAGES, *MACHINE_FIELDS, *RUN_FIELDS)}
    for run in runs:
        for name in counts:
            for version in {str(v.get(name, "not recorded")) for v in run.versions} or {"not recorded"}:
                counts[name][version] = counts[name].get(version, 0) + 1
    rows = [[name, ", ".join(f"{v} ({n} runs)" if len(found) > 1 else v for v, n in sorted(found.items()))]
            for name, found in counts.items()]
    intro = ("The versions, the processor and the torch threads each run recorded in its `versions.json`; where "
             "runs differ, the number of runs with each follows it. The same software and seed on another processor "
             "can give other numbers once learning starts.")
    return "\n\n".join(["## Software", intro, _table(["package", "version"], rows)])


def _image(png: Path, report: Path, alt: str) -> str:
    return f"![{alt}]({png.relative_to(report.parent).as_posix()})"


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


# ---------------------------------------------------------------------------------------------- entry


def write_report(sweep_dir: str | Path, out: str | Path | None = None, frames: int | None = None,
                 title: str | None = None) -> Path:
    """Write the sweep's Markdown report and its PNG figures; return the report's path.

    Args:
        sweep_dir: the sweep directory (``hydra.sweep.dir``); runs are found below it at any depth.
        out: the report file; default ``SWEEP_DIR/report.md``. The figures go to the folder beside it
            named after it without the suffix (``SWEEP_DIR/report/``).
        frames: report the runs as they stood at this many frames, leaving out those not evaluated there yet
            (see :func:`load_runs`); ``None``: as they stand.
        title: the sweep's name in the report's heading; default the sweep directory's name.

    Raises:
        ReportError: ``sweep_dir`` is missing or holds no run.

    Example:
        >>> write_report("multirun/2026-12-13_10-00-00")                             # doctest: +SKIP
        PosixPath('multirun/2026-12-13_10-00-00/report.md')
    """
    sweep_dir = Path(sweep_dir)
    skipped: list[str] = []
    runs = load_runs(sweep_dir, skipped, frames)
    report = Path(out) if out is not None else sweep_dir / "report.md"
    figures = report.with_suffix("") if report.suffix else report.with_name(report.name + "_figures")
    rows = summarise(runs)
    _clear_figures(figures)
    budget = "" if frames is None else f", each as it stood at {frames} frames"
    sections = [
        f"# Sweep report: {title or sweep_dir.resolve().name}",
        f"{len(runs)} runs{budget}; tasks: {', '.join(sorted({r.task for r in runs}))}.",
        _section_scores(rows),
        _section_curves(runs, figures, report),
        _section_calibration(runs, figures, report),
    ]
    if any(r.ablation != NO_ABLATION for r in runs):
        sections.append(_section_ablations(runs, rows, figures, report))
    sections.append(_section_software(runs))
    sections.append(_section_runs(runs, skipped))
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text("\n\n".join(sections) + "\n", encoding="utf-8")
    return report


def main(argv: list[str] | None = None) -> None:
    """Console entry point: ``python -m ddpg_trl.report SWEEP_DIR [--out FILE] [--frames N]``.

    Bad input (no such directory, no runs in it, an unwritable ``--out``) ends with one ``error: ...``
    line and exit status 1.

    Args:
        argv: the arguments; default ``sys.argv[1:]``.

    Example:
        >>> main(["multirun/2026-12-13_10-00-00"])                                   # doctest: +SKIP
        multirun/2026-12-13_10-00-00/report.md
    """
    parser = argparse.ArgumentParser(prog="python -m ddpg_trl.report", description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", metavar="SWEEP_DIR", help="a sweep directory (hydra.sweep.dir)")
    parser.add_argument("--out", metavar="FILE", help="the report file (default SWEEP_DIR/report.md)")
    parser.add_argument("--frames", metavar="N", type=int,
                        help="each run as it stood at N frames; runs not evaluated at N yet are left out")
    args = parser.parse_args(argv)
    if args.frames is not None and args.frames <= 0:
        sys.exit(f"error: --frames must be positive, got {args.frames}")
    try:
        print(write_report(args.sweep_dir, args.out, args.frames))
    except (ReportError, OSError) as err:
        sys.exit(f"error: {err}")


if __name__ == "__main__":
    main()
