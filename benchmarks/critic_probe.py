"""Actor or critic: which one holds a run back? Each checkpoint's actor against the policy greedy in its critic.

For every checkpoint of the given runs (default: the reproduction sweep's cartpole_swingup runs, the full method
and its ablations), this script rebuilds the run's actor and critic and runs its test episodes twice, from the
same starts: with the actor mu(s), and with the action that maximises the critic's Q(s, a) over a grid of
actions. If the greedy policy scores higher, the critic knows a better policy than the actor has learnt (the
actor lags); if not, the critic is what limits the run. Along the actor's episodes it also records how much the
critic thinks the action matters (Q's range over the grid), how much the actor leaves on the table (max over
the grid of Q minus Q(s, mu(s))), and Q(s, mu(s)) against the discounted return observed from s. With
``--target-actor`` it also runs the episodes with the target actor mu' (the actor's slow average by tau, which
the critic's targets are computed with), from the same starts.

    python benchmarks/critic_probe.py                                   # the sweep's cartpole_swingup runs
    python benchmarks/critic_probe.py benchmarks/runs/reproduction/cartpole_swingup_none_seed0 --episodes 2
    python benchmarks/critic_probe.py --target-actor --from 200000 --result NAME    # mu' too, from 200k on
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import rebuild_from_checkpoint, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEFAULT_RUNS = sorted((REPO / "benchmarks" / "runs" / "reproduction").glob("cartpole_swingup_*_seed*"))
TARGET_ACTOR_PREFIX = "target_actor_network_params."  # where DDPGLoss's state_dict keeps mu'


class GreedyInCritic(TensorDictModuleBase):
    """The policy argmax_a Q(s, a) over ``grid`` evenly spaced actions per dimension (one-dimensional actions)."""

    def __init__(self, critic, low: float, high: float, grid: int):
        super().__init__()
        self.critic, self.actions = critic, torch.linspace(low, high, grid)[:, None]
        self.in_keys, self.out_keys = [k for k in critic.in_keys if k != "action"], ["action"]

    def q_over_grid(self, td: TensorDictBase) -> torch.Tensor:
        """Q(s, a) for every state of ``td`` (shape ``[B]``) and every grid action: ``[B, grid]``."""
        b, g = td.batch_size[0], len(self.actions)
        grid = td.select(*self.in_keys).unsqueeze(1).expand(b, g).clone()
        grid["action"] = self.actions.expand(b, g, 1)
        return self.critic(grid)["state_action_value"].squeeze(-1)

    @torch.no_grad()
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        single = td.batch_dims == 0
        batch = td.unsqueeze(0) if single else td
        batch["action"] = self.actions[self.q_over_grid(batch).argmax(-1)]
        return batch.squeeze(0) if single else batch


def target_actor_state(loss_state: dict) -> dict | None:
    """The target actor's weights in a checkpoint's loss state, under the actor's own keys (``None`` for a loss
    without target networks)."""
    state = {k[len(TARGET_ACTOR_PREFIX):]: v for k, v in loss_state.items() if k.startswith(TARGET_ACTOR_PREFIX)}
    return state or None


def probe(checkpoint: Path, episodes: int, grid: int, seed: int, target_actor: bool = False) -> dict:
    """The actor's and the greedy policy's test returns from one checkpoint, with the critic's view along the
    actor's episodes (and the target actor's returns, from the same starts, with ``target_actor``)."""
    from ddpg_trl.evaluation import q_calibration, run_test_episodes
    from ddpg_trl.loss import module_mode

    state, cfg, env, actor, critic = rebuild_from_checkpoint(checkpoint, seed)
    if env.action_spec.shape[-1] != 1:
        raise SystemExit(f"{checkpoint}: the greedy policy searches one action dimension, this task has "
                         f"{env.action_spec.shape[-1]}")
    greedy = GreedyInCritic(critic, env.action_spec.space.low.item(), env.action_spec.space.high.item(), grid)
    env.set_seed(seed)
    rollouts = run_test_episodes(env, actor, episodes)
    env.set_seed(seed)  # the same starts for the greedy policy
    greedy_rollouts = run_test_episodes(env, greedy, episodes)
    extra = {}
    target_state = target_actor_state(state["learner"]["loss"]) if target_actor else None
    if target_state is not None:
        mu_target = copy.deepcopy(actor)
        mu_target.load_state_dict(target_state)
        env.set_seed(seed)
        extra["target_return"] = statistics.mean(r["next", "reward"].sum().item()
                                                 for r in run_test_episodes(env, mu_target, episodes))
    q, observed = q_calibration(rollouts, critic, float(cfg.loss.gamma))
    with torch.no_grad(), module_mode(False, critic):
        states = torch.cat([r.select(*greedy.in_keys) for r in rollouts])
        over_grid = greedy.q_over_grid(states)
    return {"checkpoint": str(checkpoint.relative_to(REPO)) if checkpoint.is_relative_to(REPO) else str(checkpoint),
            "frames": int(state["counters"]["frames"]),
            "actor_return": statistics.mean(r["next", "reward"].sum().item() for r in rollouts),
            "greedy_return": statistics.mean(r["next", "reward"].sum().item() for r in greedy_rollouts),
            "q_range_over_actions": over_grid.amax(-1).sub(over_grid.amin(-1)).mean().item(),
            "q_left_by_actor": over_grid.amax(-1).sub(q).mean().item(),
            "q_mean": q.mean().item(), "observed_return_mean": observed.mean().item(), **extra}


def summary(rows: list[dict]) -> list[dict]:
    """Per setting (a run's name without its ``_seedN``) and checkpoint frames: medians over the runs."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["run"].rsplit("_seed", 1)[0], row["frames"]), []).append(row)
    keys = ("actor_return", "greedy_return", "q_range_over_actions", "q_left_by_actor", "q_mean",
            "observed_return_mean")
    out = []
    for (setting, frames), g in sorted(groups.items()):
        row = {"setting": setting, "frames": frames, "n": len(g),
               "greedy_ahead": sum(r["greedy_return"] > r["actor_return"] for r in g),
               **{f"median_{k}": statistics.median(r[k] for r in g) for k in keys}}
        if all("target_return" in r for r in g):
            row["target_ahead"] = sum(r["target_return"] > r["actor_return"] for r in g)
            row["median_target_return"] = statistics.median(r["target_return"] for r in g)
        out.append(row)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path, default=DEFAULT_RUNS, help="run directories")
    parser.add_argument("--episodes", type=int, default=2, help="test episodes per policy and checkpoint")
    parser.add_argument("--grid", type=int, default=41, help="actions the greedy policy compares")
    parser.add_argument("--seed", type=int, default=12345, help="seed of the test episodes' env")
    parser.add_argument("--every", type=int, default=50_000,
                        help="probe the checkpoints at multiples of this many frames (checkpoint_every)")
    parser.add_argument("--from", dest="start", type=int, default=0, help="skip checkpoints before these frames")
    parser.add_argument("--target-actor", action="store_true",
                        help="also run the test episodes with the target actor mu'")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--result", default="critic_probe", help="name of the results file")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for run in args.runs:
        for checkpoint in sorted((run / "checkpoints").glob("frames_*.pt")):
            frames = int(checkpoint.stem.split("_")[1])
            if frames % args.every or frames < args.start:  # not a multiple: written when a run was stopped
                continue
            rows.append({"run": run.name, **probe(checkpoint, args.episodes, args.grid, args.seed,
                                                  args.target_actor)})
            print({k: round(v, 2) if isinstance(v, float) else v for k, v in rows[-1].items()}, file=sys.stderr)
    if not rows:
        raise SystemExit("no checkpoints (frames_*.pt) in the given runs")
    targets = [r for r in rows if "target_return" in r]
    target = {"target_ahead": sum(r["target_return"] > r["actor_return"] for r in targets),
              "target_behind": sum(r["target_return"] < r["actor_return"] for r in targets),
              "target_probed": len(targets)} if args.target_actor else {}
    write_result(args.result, {"episodes": args.episodes, "grid": args.grid, "seed": args.seed,
                               "from_frames": args.start, **target,
                               "greedy_ahead": sum(r["greedy_return"] > r["actor_return"] for r in rows),
                               "checkpoints": len(rows), "summary": summary(rows), "rows": rows},
                 script="critic_probe.py")


if __name__ == "__main__":
    main()
