"""Evaluate a checkpoint: ``python -m ddpg_trl.evaluate checkpoint=PATH [episodes=10] [seed=0]``.

Rebuilds the environment and actor from the config stored in the checkpoint, runs deterministic episodes
(no exploration noise, batch norm on running statistics), prints the return mean and std, and ends with
one JSON line: ``{"return_mean": ..., "return_std": ..., "episodes": ..., "checkpoint": ...}``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np
import torch
from hydra import compose, initialize
from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException
from hydra.utils import instantiate
from omegaconf import MISSING, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ddpg_trl.builder import build_networks, seed_everything
from ddpg_trl.checkpoint import CheckpointError, find_checkpoint, load_checkpoint
from ddpg_trl.evaluation import evaluate_policy


@dataclass
class EvaluateConfig:
    """Arguments of ``ddpg_trl.evaluate``."""

    checkpoint: str = MISSING  # a checkpoint file, or a run directory (its checkpoints/latest.pt)
    episodes: int = 10
    seed: int = 12345  # evaluation env seed
    threads: int = 1


ConfigStore.instance().store(name="evaluate", node=EvaluateConfig)


def evaluate_checkpoint(path: str, episodes: int = 10, seed: int = 12345) -> dict[str, float]:
    """Run ``episodes`` deterministic episodes of the actor saved at ``path``.

    Args:
        path: a checkpoint file or a run directory.
        episodes: number of test episodes.
        seed: seed of the evaluation environment and of torch.

    Returns:
        ``{"return_mean", "return_std", "episodes", "checkpoint"}``.

    Example:
        >>> evaluate_checkpoint("runs/cartpole_swingup/2026-01-01_00-00-00_seed0", episodes=5)  # doctest: +SKIP
        {'return_mean': 843.2, 'return_std': 3.1, 'episodes': 5, 'checkpoint': '...'}
    """
    file = find_checkpoint(path)
    state = load_checkpoint(file)
    cfg = OmegaConf.create(state["config"])
    if not torch.cuda.is_available():  # a GPU run's checkpoint evaluates on a machine without one
        cfg.device = "cpu"
    seed_everything(seed)
    env = instantiate(cfg.env)(seed=seed)
    actor, _ = build_networks(cfg, env)
    actor.to(env.device)  # where the env puts its observations
    try:
        actor.load_state_dict(state["learner"]["actor"])
    except RuntimeError as err:
        raise CheckpointError(f"checkpoint {str(file)!r} does not match the network its config describes: "
                              f"{str(err).splitlines()[0]}") from err
    returns = evaluate_policy(env, actor, episodes)
    return {"return_mean": float(np.mean(returns)), "return_std": float(np.std(returns)),
            "episodes": episodes, "checkpoint": str(file)}


def main(argv: list[str] | None = None) -> None:
    """Console entry point (``ddpg-evaluate``)."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        with initialize(config_path=None, version_base=None):
            cfg = compose("evaluate", overrides=argv)
        if OmegaConf.is_missing(cfg, "checkpoint"):
            raise CheckpointError("no checkpoint given: pass checkpoint=PATH (a .pt file or a run directory)")
        torch.set_num_threads(cfg.threads)
        result = evaluate_checkpoint(cfg.checkpoint, cfg.episodes, cfg.seed)
    except (CheckpointError, HydraException, OmegaConfBaseException) as err:
        sys.exit(f"error: {err}")
    print(f"return over {result['episodes']} episodes: {result['return_mean']:.1f} +- {result['return_std']:.1f}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
