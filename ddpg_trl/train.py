"""Train DDPG: ``python -m ddpg_trl.train +task=cartpole_swingup [key=value ...]``.

Compose the config, check it, build the components, run the loop. ``python -m ddpg_trl.train
resume=RUN_DIR [total_frames=N]`` continues a run from its latest checkpoint instead; ``resume=auto`` (for
launchers that requeue jobs) continues the run directory when it holds a checkpoint and starts it otherwise.
"""

from __future__ import annotations

import copy
import gc
import shutil
import sys
import warnings
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ddpg_trl.builder import build_trainer
from ddpg_trl.checkpoint import CheckpointError, find_checkpoint, load_checkpoint
from ddpg_trl.config import (
    ConfigError,
    TrainConfig,
    check_task_argument,
    config_dir,
    renders_pixels,
    validate,
)
from ddpg_trl.metrics import truncate_metrics
from ddpg_trl.rendering import RenderBackendError, require_gl_backend
from ddpg_trl.trainer import DDPGTrainer, NonFiniteError, TrainingInterrupted
from ddpg_trl.versions import record_versions

RESUME_OVERRIDABLE = ("total_frames", "progress", "threads")  # what may change when a run continues
NOT_TRAINING = ("task_planner", "planner")  # keys training never reads: a run continues whatever they are
# Defaults that changed after runs were made with the old ones: such a run continues with the old value.
CHANGED_DEFAULTS = {"learner.update_order": "joint"}
# Keys that moved when the learner and the evaluator left the trainer: an older run's values move with them.
MOVED_KEYS = {"trainer.update_order": "learner.update_order", "trainer.final_lr_scale": "learner.final_lr_scale",
              "trainer.video_every": "evaluator.video_every", "trainer.video_size": "evaluator.video_size",
              "trainer.eval_episodes": None}
RUN_FILES = ("config.yaml", "metrics.jsonl", "checkpoints")  # a directory holding these holds a run
# conf/hydra/launcher/ray.yaml fills in the Ray launcher's own schema of the same name on purpose (so that
# hydra/launcher=ray is ours); Hydra warns three times per job that such matching is deprecated.
warnings.filterwarnings("ignore", message=r"\n'hydra/launcher/ray' is validated against ConfigStore schema")


@hydra.main(config_path=str(config_dir()), config_name="config", version_base=None)
def _main(cfg: DictConfig) -> float:
    run_dir = Path(cfg.run_dir)
    if cfg.resume == "auto" and (run_dir / "checkpoints" / "latest.pt").is_file():
        return _auto_resume(cfg, run_dir)
    try:
        validate(cfg)
        if cfg.resume != "auto":  # auto with no checkpoint: the run died before its first; start it again
            _refuse_existing_run(run_dir)
        if renders_pixels(cfg) or OmegaConf.select(cfg, "evaluator.video_every", default=0):  # pictures need GL
            require_gl_backend()
    except (ConfigError, RenderBackendError) as err:
        _discard_fresh_run_dir(run_dir)
        sys.exit(f"error: {err}")
    if cfg.resume == "auto" and any((run_dir / name).exists() for name in RUN_FILES):
        truncate_metrics(run_dir, -1)
        truncate_metrics(run_dir, -1, "q_calibration.jsonl")
        shutil.rmtree(run_dir / "replay", ignore_errors=True)
        print(f"restarting {run_dir}: it stopped before its first checkpoint")
    run_dir.mkdir(parents=True, exist_ok=True)
    Path(run_dir, "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    trainer = build_trainer(cfg)  # sets the torch threads that versions.json records
    record_versions(run_dir, 0)
    return _run(trainer, run_dir)


def resume(path: str, overrides: list[str], finished_ok: bool = False, state: dict | None = None) -> float:
    """Continue the run that ``path`` (a run directory or one of its checkpoint files) belongs to.

    Args:
        path: the run directory, or a checkpoint file under its ``checkpoints/``.
        overrides: ``key=value`` changes, limited to ``RESUME_OVERRIDABLE`` (e.g. ``total_frames=200000``).
        finished_ok: return quietly, rather than fail, when the run has all its frames already.
        state: the checkpoint at ``path``, if the caller has loaded it already.

    Example:
        >>> resume("runs/cartpole_swingup/2026-12-13_10-00-00_seed0", ["total_frames=200000"])  # doctest: +SKIP
    """
    file = find_checkpoint(path)
    run_dir = file.parent.parent if file.parent.name == "checkpoints" else Path(path)
    if not (run_dir / "config.yaml").is_file():
        raise CheckpointError(f"{str(run_dir)!r} holds no config.yaml: it is not a ddpg_trl run directory")
    state = state if state is not None else load_checkpoint(file)
    cfg = OmegaConf.merge(OmegaConf.structured(TrainConfig), upgrade_config(state["config"]))
    _check_same_run(cfg, OmegaConf.load(run_dir / "config.yaml"), file)
    cfg.run_dir = str(run_dir)  # the directory may have moved since the run started
    for override in overrides:
        key = override.partition("=")[0]
        if key not in RESUME_OVERRIDABLE:
            raise ConfigError(f"{key!r} cannot change when a run resumes (only {', '.join(RESUME_OVERRIDABLE)} "
                              "can); start a new run instead")
        cfg[key] = OmegaConf.from_dotlist([override])[key]
    validate(cfg)
    frames = state["counters"]["frames"]
    if frames >= cfg.total_frames and finished_ok:
        print(f"{run_dir} already has its {frames} frames: nothing to do")
        return float("nan")
    if frames >= cfg.total_frames:
        raise ConfigError(f"the run already has {frames} frames; pass total_frames=N with N > {frames} "
                          "to train it further")
    trainer = build_trainer(cfg)
    try:
        notes = trainer.run_state.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError) as err:
        raise CheckpointError(f"cannot resume from {str(file)!r}: {str(err).splitlines()[0]}") from err
    # Only once the checkpoint has loaded: drop what the stopped process logged after it.
    dropped = trainer.metrics.truncate(frames)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    print(f"resuming {run_dir} at frame {frames} from {file.name}"
          + (f"; dropped {dropped} metric rows logged after it" if dropped else ""))
    for note in [*notes, record_versions(run_dir, frames)]:
        if note is not None:
            print(f"note: {note}")
    return _run(trainer, run_dir)


def _auto_resume(cfg: DictConfig, run_dir: Path) -> float:
    """Continue a requeued or relaunched job (or leave it be if it has finished) when its config is the
    run's own, apart from what a resume may change."""
    try:
        state = load_checkpoint(run_dir)
    except CheckpointError as err:
        sys.exit(f"error: {err}")
    saved = OmegaConf.create(upgrade_config(state["config"]))
    free = ("run_dir", "resume", *RESUME_OVERRIDABLE, *NOT_TRAINING)
    current = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    changed = [k for k in _changed_keys(saved, current) if k.split(".")[0] not in free]
    if changed:
        sys.exit(f"error: resume=auto found a run in {str(run_dir)!r} whose {changed[0]} differs from this "
                 "command's; use another run directory for a different experiment")
    return _resume_or_exit(str(run_dir), [f"{k}={cfg[k]}" for k in RESUME_OVERRIDABLE], finished_ok=True,
                           state=state)


def upgrade_config(saved: dict) -> dict:
    """A checkpoint's config in today's layout: keys moved to their new nodes, nodes and keys added since
    the run was made taken from today's defaults, except where the default changed (``CHANGED_DEFAULTS``).

    Example:
        >>> upgrade_config({"trainer": {"update_order": "joint"}})["learner"]["update_order"]
        'joint'
    """
    saved = copy.deepcopy(saved)
    defaults = OmegaConf.to_container(OmegaConf.load(config_dir() / "config.yaml"), resolve=False)
    collector = saved.get("collector") or {}
    if "learner" not in saved and collector.get("_target_") == "torchrl.collectors.Collector":
        collector["_target_"] = "ddpg_trl.collector.ResumableCollector"  # the old default, which resumed exactly
    def has(key: str) -> bool:
        node, leaf = key.split(".")
        return leaf in (saved.get(node) or {})

    # Which changed defaults the run never set, under the key's old name or its new one: read before moving.
    unset = [k for k in CHANGED_DEFAULTS if not has(k) and not any(has(o) for o, n in MOVED_KEYS.items() if n == k)]
    for old, new in MOVED_KEYS.items():
        if has(old):
            node, leaf = old.split(".")
            value = saved[node].pop(leaf)
            if new is not None:
                new_node, new_leaf = new.split(".")
                saved.setdefault(new_node, copy.deepcopy(defaults[new_node]))[new_leaf] = value
    for key in unset:
        node, leaf = key.split(".")
        saved.setdefault(node, copy.deepcopy(defaults[node]))[leaf] = CHANGED_DEFAULTS[key]
    saved.setdefault("compile", False)  # runs made before the key existed were eager, and continue so
    for key in ("preset", "obs", "ablation"):  # restated Hydra's choices, read from .hydra/hydra.yaml now
        saved.pop(key, None)
    for key in ("learner", "evaluator", "checkpoint_keep", "policy", "n_step_returns"):
        saved.setdefault(key, copy.deepcopy(defaults[key]))
    for node in ("learner", "evaluator"):  # keys added to our classes' nodes since (e.g. learner.cudagraphs)
        if saved[node].get("_target_") == defaults[node]["_target_"]:
            for leaf, value in defaults[node].items():
                saved[node].setdefault(leaf, copy.deepcopy(value))
    return saved


def _changed_keys(a, b, prefix: str = "") -> list[str]:
    """Dotted keys whose (unresolved) values differ between two configs."""
    a = OmegaConf.to_container(a, resolve=False) if OmegaConf.is_config(a) else a
    b = OmegaConf.to_container(b, resolve=False) if OmegaConf.is_config(b) else b
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return [] if a == b else [prefix.rstrip(".")]
    return [k for key in sorted(set(a) | set(b)) for k in _changed_keys(a.get(key), b.get(key), f"{prefix}{key}.")]


def _resume_or_exit(path: str, overrides: list[str], finished_ok: bool = False,
                    state: dict | None = None) -> float:
    try:
        return resume(path, overrides, finished_ok, state)
    except (CheckpointError, ConfigError, OmegaConfBaseException) as err:
        sys.exit(f"error: {err}")


def _run(trainer: DDPGTrainer, run_dir: Path) -> float:
    try:
        result = trainer.train()
    except TrainingInterrupted as stop:
        print(f"{stop}; continue with: python -m ddpg_trl.train resume={run_dir}", file=sys.stderr)
        sys.exit(128 + stop.signum)
    except NonFiniteError as err:
        latest = run_dir / "checkpoints" / "latest.pt"
        kept = f"the last good checkpoint is {latest}" if latest.is_file() else "no checkpoint was written"
        sys.exit(f"error: training diverged: {err}; {kept}")
    print(f"final eval/return_mean {result['eval/return_mean']:.1f} at {trainer.frames} frames "
          f"(run directory: {run_dir})")
    return result["eval/return_mean"]


def _check_same_run(checkpoint_cfg: DictConfig, run_cfg: DictConfig, file: Path) -> None:
    """Refuse a checkpoint made for another task or network than the run directory's config describes."""
    saved, expected = (OmegaConf.to_container(c, resolve=True) for c in (checkpoint_cfg, run_cfg))
    for key in ("task_name", "env", "network"):
        if saved.get(key) != expected.get(key):
            raise CheckpointError(f"checkpoint {str(file)!r} was made with a different {key} than the run "
                                  f"in {str(file.parent.parent)!r}: {saved.get(key)!r} vs {expected.get(key)!r}")


def _refuse_existing_run(run_dir: Path) -> None:
    found = [name for name in RUN_FILES if (run_dir / name).exists()]
    if found:
        raise ConfigError(f"run directory {str(run_dir)!r} already holds a run ({', '.join(found)}); "
                          f"continue it with resume={run_dir} or choose another directory")


def _discard_fresh_run_dir(run_dir: Path) -> None:
    """Remove the directory Hydra just made for a run that never started.

    Only a directory holding nothing but Hydra's ``.hydra/`` and an empty ``train.log`` goes: an earlier
    run's directory always holds more.
    """
    if not run_dir.is_dir():
        return
    entries = {p.name: p for p in run_dir.iterdir()}
    log = entries.pop("train.log", None)
    if set(entries) == {".hydra"} and (log is None or log.stat().st_size == 0):
        shutil.rmtree(entries[".hydra"])
        if log is not None:
            log.unlink()
        run_dir.rmdir()


def main() -> None:
    """Console entry point (``ddpg-train``)."""
    try:
        _dispatch(sys.argv[1:])
    finally:
        # Finalise the run's objects while the interpreter still runs: a multi-process collector's
        # weight-sync queues start a thread when collected, which hangs during interpreter shutdown.
        gc.collect()


def _dispatch(argv: list[str]) -> None:
    resume_args = [a for a in argv if a.startswith("resume=") and a != "resume=auto"]
    if resume_args:
        _resume_or_exit(resume_args[-1].split("=", 1)[1], [a for a in argv if a not in resume_args])
        return
    check_task_argument(argv)
    for arg in argv:  # a key that moved gets its new name, not Hydra's "not in struct"
        key = arg.lstrip("+~").split("=", 1)[0]
        if MOVED_KEYS.get(key):
            sys.exit(f"error: {key} is now {MOVED_KEYS[key]}")
    for arg in argv:  # Hydra writes into an explicit run directory before the config is even checked
        if arg.startswith(("hydra.run.dir=", "run_dir=")) and "resume=auto" not in argv:
            try:
                _refuse_existing_run(Path(arg.split("=", 1)[1]))
            except ConfigError as err:
                sys.exit(f"error: {err}")
    _main()


if __name__ == "__main__":
    main()
