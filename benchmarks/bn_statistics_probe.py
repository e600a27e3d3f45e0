"""How much of a test score is the actor's batch-norm statistics? Each checkpoint's actor, its weights fixed,
evaluated with running statistics re-drawn from its own replay.

Acting and evaluating normalise with running averages (the paper), which the actor's training passes update with
each minibatch's statistics: at PyTorch's momentum of 0.1 they average about the last ten minibatches of 64
states. For every checkpoint of the given runs this script keeps the actor's weights and runs the test
episodes, from the same starts:

- with the checkpoint's statistics (what the evaluation at that frame count saw);
- ``--draws`` times with statistics as ``--batches`` further training passes at the run's momentum would leave
  them, each draw from other minibatches of the run's replay (the weights unchanged): the spread of these
  returns is what the statistics' sampling noise alone does to a score;
- with precise statistics: the plain average over ``--precise-batches`` minibatches (what a very slow momentum
  approaches).

The replay is read from the run's journal (``run_dir/replay``), never written.

    python benchmarks/bn_statistics_probe.py RUN_DIR [RUN_DIR ...] [--draws 8] [--result NAME]
    python benchmarks/bn_statistics_probe.py RUN_DIR --at 100000 --momentum 0.01 --batches 300   # another momentum
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import rebuild_from_checkpoint, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def replay_observations(run_dir: Path, written: int) -> torch.Tensor:
    """The ``observation`` of every transition the replay held after ``written`` writes, read from the
    journal's chunk files without touching them."""
    from ddpg_trl.replay_journal import ReplayJournal

    chunks = [torch.load(path, map_location="cpu", weights_only=True)["observation"]
              for _, end, path in ReplayJournal(run_dir / "replay").chunks() if end <= written]
    if not chunks:
        raise SystemExit(f"{run_dir}: no replay journal up to {written} transitions")
    return torch.cat(chunks)


def batch_norms(module: nn.Module) -> list[nn.modules.batchnorm._BatchNorm]:
    return [m for m in module.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def redraw_statistics(actor, observations: torch.Tensor, batches: int, batch_size: int,
                      generator: torch.Generator, momentum: float | None) -> None:
    """Update the actor's running statistics with ``batches`` training passes over minibatches of
    ``observations`` at ``momentum`` (``None``: their plain average, from zero), weights untouched."""
    norms = batch_norms(actor)
    saved = [m.momentum for m in norms]
    for m in norms:
        if momentum is None:
            m.reset_running_stats()
        m.momentum = momentum
    actor.train()
    for _ in range(batches):
        rows = torch.randint(len(observations), (batch_size,), generator=generator)
        actor(TensorDict({"observation": observations[rows]}, batch_size=[batch_size]))
    actor.eval()
    for m, value in zip(norms, saved):
        m.momentum = value


def probe(checkpoint: Path, episodes: int, draws: int, batches: int, precise_batches: int, seed: int,
          momentum: float | None = None) -> dict:
    """Test returns of one checkpoint's actor under its own, re-drawn and precise running statistics."""
    from ddpg_trl.evaluation import run_test_episodes

    state, cfg, env, actor, _ = rebuild_from_checkpoint(checkpoint, seed)
    if not batch_norms(actor):
        raise SystemExit(f"{checkpoint}: this actor has no batch norm")
    own = {k: v.clone() for k, v in actor.state_dict().items()}
    observations = replay_observations(checkpoint.parent.parent, int(state["counters"]["replay_written"]))
    batch_size = int(cfg.buffer.batch_size)
    momentum = float(cfg.network.get("bn_momentum", 0.1)) if momentum is None else momentum
    generator = torch.Generator().manual_seed(seed)

    def test_return() -> float:
        env.set_seed(seed)  # the same starts every time
        return statistics.mean(r["next", "reward"].sum().item() for r in run_test_episodes(env, actor, episodes))

    actor.eval()
    own_return, redrawn = test_return(), []
    for _ in range(draws):
        actor.load_state_dict(own)
        redraw_statistics(actor, observations, batches, batch_size, generator, momentum)
        redrawn.append(test_return())
    actor.load_state_dict(own)
    redraw_statistics(actor, observations, precise_batches, batch_size, generator, None)
    precise_return = test_return()
    return {"checkpoint": str(checkpoint.relative_to(REPO)) if checkpoint.is_relative_to(REPO) else str(checkpoint),
            "frames": int(state["counters"]["frames"]), "own_return": round(own_return, 1),
            "redrawn_returns": [round(r, 1) for r in redrawn],
            "redrawn_mean": round(statistics.mean(redrawn), 1),
            "redrawn_std": round(statistics.stdev(redrawn), 1) if len(redrawn) > 1 else 0.0,
            "redrawn_range": round(max(redrawn) - min(redrawn), 1), "precise_return": round(precise_return, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (every checkpoint of each is probed)")
    parser.add_argument("--episodes", type=int, default=5, help="test episodes per evaluation (the trainer's 5)")
    parser.add_argument("--draws", type=int, default=8, help="re-drawn statistics per checkpoint")
    parser.add_argument("--batches", type=int, default=10, help="training passes per draw, at the run's momentum")
    parser.add_argument("--momentum", type=float, default=None, help="the draws' momentum (default: the run's)")
    parser.add_argument("--precise-batches", type=int, default=200, help="minibatches averaged for the precise "
                                                                          "statistics")
    parser.add_argument("--at", type=int, nargs="+", help="only the checkpoints at these frame counts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--result", default="bn_statistics_probe")
    args = parser.parse_args()
    torch.set_num_threads(1)

    rows = []
    for run in args.runs:
        checkpoints = [c for c in sorted((run / "checkpoints").glob("frames_*.pt"))
                       if args.at is None or int(c.stem.split("_")[1]) in args.at]
        if not checkpoints:
            raise SystemExit(f"{run}: no checkpoints" + (f" at {args.at} frames" if args.at else ""))
        for checkpoint in checkpoints:
            rows.append(probe(checkpoint, args.episodes, args.draws, args.batches, args.precise_batches, args.seed,
                              args.momentum))
            print(rows[-1], flush=True)
    spread = [r["redrawn_range"] for r in rows]
    write_result(args.result, {
        "episodes": args.episodes, "draws": args.draws, "batches": args.batches, "momentum": args.momentum,
        "precise_batches": args.precise_batches, "checkpoints": rows,
        "median_redrawn_range": statistics.median(spread),
        "median_abs_precise_minus_own": statistics.median(abs(r["precise_return"] - r["own_return"]) for r in rows),
    }, script="bn_statistics_probe.py")


if __name__ == "__main__":
    main()
