"""Train DDPG: ``python -m ddpg_trl.train +task=cartpole_swingup [key=value ...]``.

Compose the config, check it, build the components, run the loop.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from ddpg_trl.builder import build_trainer
from ddpg_trl.config import ConfigError, check_task_argument, config_dir, validate


@hydra.main(config_path=str(config_dir()), config_name="config", version_base=None)
def _main(cfg: DictConfig) -> float:
    try:
        validate(cfg)
    except ConfigError as err:
        _discard_fresh_run_dir(Path(cfg.run_dir))
        sys.exit(f"error: {err}")
    Path(cfg.run_dir).mkdir(parents=True, exist_ok=True)
    Path(cfg.run_dir, "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    trainer = build_trainer(cfg)
    result = trainer.train()
    print(f"final eval/return_mean {result['eval/return_mean']:.1f} at {trainer.frames} frames "
          f"(run directory: {cfg.run_dir})")
    return result["eval/return_mean"]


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
    check_task_argument(sys.argv[1:])
    _main()


if __name__ == "__main__":
    main()
