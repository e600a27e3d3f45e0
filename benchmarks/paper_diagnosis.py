"""Why the paper's DDPG does not learn: each candidate cause switched on its own in the plain-PyTorch reference.

Every variant is ``benchmarks/reference_ddpg.py`` with the paper's hyperparameters and one (or a few) of the
choices the paper leaves open changed. Runs go in parallel, one torch thread each, to
``benchmarks/runs/paper_diagnosis/VARIANT/TASK_seedN``; results accumulate in
``benchmarks/results/paper_diagnosis.json`` under ``TASK_seedN_FRAMESk`` (a rerun of some variants keeps the
others' figures). A run already there continues from its checkpoint to a larger ``--frames``.

    python benchmarks/paper_diagnosis.py [--task cartpole_swingup] [--seeds 0] [--frames 100000] [--jobs 2]
                                         [--variants baseline ou_dt_1 ...] [--reuse]
    python benchmarks/paper_diagnosis.py --variants ou_dt_1 --extra='--target-mode train' --label +target_train
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, write_result  # noqa: E402

HERE = Path(__file__).resolve().parent
RUNS = HERE / "runs" / "paper_diagnosis"

# name -> (reference flags, what the variant changes). "baseline" is the preset as the issue found it.
VARIANTS: dict[str, tuple[list[str], str]] = {
    "baseline": ([], "paper's hyperparameters; OU dt 0.01, BN momentum 0.1, eval-mode target pass, L2 on all "
                     "critic weight matrices"),
    "ou_dt_1": (["--ou-dt", "1.0"], "OU time step 1 (correlation time ~7 steps instead of ~670)"),
    "ou_dt_0.1": (["--ou-dt", "0.1"], "OU time step 0.1 (correlation time ~66 steps, 0.66 s of dm_control's "
                                      "100 Hz; the same stationary std, 0.37)"),
    "wd_hidden": (["--wd-scope", "hidden"], "L2 on the critic's hidden layers only, not its output layer"),
    "wd_none": (["--wd-scope", "none"], "no L2 on the critic"),
    "wd_unnormed": (["--wd-scope", "unnormed"], "L2 only on the critic's weight matrices not followed by batch "
                                               "norm (joint and output layers)"),
    "wd_decoupled": (["--wd-form", "decoupled"], "decoupled weight decay (AdamW: w <- w - lr * 1e-2 * w) "
                                                  "instead of an L2 penalty through Adam"),
    "bn_eps_1e-3": (["--bn-eps", "1e-3"], "batch norm epsilon 1e-3 (TensorFlow's and Keras's default)"),
    "bn_momentum_0.001": (["--bn-momentum", "0.001"], "running statistics decayed by 0.999 (TensorFlow-era)"),
    "bn_momentum_0.01": (["--bn-momentum", "0.01"], "running statistics decayed by 0.99"),
    "target_train": (["--target-mode", "train"], "target pass on the next states' batch statistics"),
    "actor_critic_eval": (["--actor-critic-mode", "eval"], "critic on running statistics inside the actor loss"),
    "target_buffers_none": (["--target-buffers", "none"], "target BN statistics never updated"),
    "no_bn": (["--no-bn"], "no batch normalization"),
    "reward_x10": (["--reward-scale", "10"], "rewards scaled by 10"),
    "final_init_3e-4": (["--final-init", "3e-4"], "output layers initialised 10x smaller"),
    # The paper's own pace-setters, varied to measure how much of the preset's slowness they explain (the
    # preset keeps the paper's values).
    "tau_0.005": (["--tau", "0.005"], "target networks 5x faster (tau 0.005, the modern presets')"),
    "actor_lr_1e-3": (["--actor-lr", "1e-3"], "actor learning rate 10x larger (1e-3, the critic's)"),
    "tau_0.005_actor_lr_1e-3": (["--tau", "0.005", "--actor-lr", "1e-3"], "both pace-setters at once: tau 0.005 "
                                                                           "and the actor's learning rate 1e-3"),
    # The paper's other fixed values, varied one at a time towards the modern presets' to find what else slows it.
    "ou_std_0.1": (["--ou-sigma", "0.0527"], "OU sigma 0.053: with theta 0.15 and time step 1 a stationary std of "
                                             "0.1, the size of the modern presets' Gaussian noise (the paper's 0.37)"),
    "batch_256": (["--batch-size", "256"], "minibatch 256 (the modern presets') instead of the paper's 64"),
    "no_warmup": (["--init-random-frames", "0"], "no uniform-random warm-up: OU-noised policy actions and updates "
                                                 "from the first full minibatch, as in the paper's Algorithm 1"),
    "actor_step_before": (["--actor-step", "before"], "the actor's gradient through the critic before this "
                                                      "update's critic step (as the preset's DDPGLoss)"),
    "actor_output_bn": (["--actor-output-bn"], "batch norm on the actor's output layer too, before its tanh "
                                               "(\"all layers of mu\" read as including the output)"),
    "bn_after_relu": (["--bn-after-relu"], "each hidden layer's batch norm after its ReLU, normalising the next "
                                           "layer's input (\"batch norm on the state input and all layers\" read as "
                                           "the layers' inputs), not its pre-activations"),
}


def run_dir(variant: str, task: str, seed: int) -> Path:
    return RUNS / variant / f"{task}_seed{seed}"


def rows_of(path: Path) -> list[dict]:
    file = path / "metrics.jsonl"
    return [json.loads(line) for line in file.read_text().splitlines()] if file.is_file() else []


def finished(path: Path, frames: int) -> bool:
    return any(r["frames"] >= frames and "eval/return_mean" in r for r in rows_of(path))


def summarise(rows: list[dict], frames: int) -> dict:
    """The eval curve up to ``frames`` with the critic's calibration, and the worst the critic got in training."""
    rows = [r for r in rows if r["frames"] <= frames]
    evals = [r for r in rows if "eval/return_mean" in r]
    train = [r for r in rows if "train/q_mean" in r]
    return {
        "curve": [[r["frames"], round(r["eval/return_mean"], 1)] for r in evals],
        "eval_q": [[r["frames"], round(r["eval/q_mean"], 2)] for r in evals],
        "observed": [[r["frames"], round(r["eval/observed_return_mean"], 2)] for r in evals],
        "final_return": round(evals[-1]["eval/return_mean"], 1),
        "best_return": round(max(r["eval/return_mean"] for r in evals), 1),
        "max_train_q": round(max((r["train/q_mean"] for r in train), default=float("nan")), 2),
        "max_critic_loss": round(max((r["loss/critic"] for r in train), default=float("nan")), 4),
        "final_critic_loss": round(train[-1]["loss/critic"], 4) if train else None,
        "final_action_saturation": train[-1].get("train/action_saturation") if train else None,
        "diverged": any(r.get("diverged") for r in rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole_swingup")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--reuse", action="store_true", help="keep runs that already reached --frames")
    parser.add_argument("--extra", type=shlex.split, default=[],
                        help="flags added to every variant, as one string (a combination): --extra='--ou-dt 1'")
    parser.add_argument("--label", default="", help="suffix of the variants' names when --extra is given")
    args = parser.parse_args()
    if args.extra and not args.label:
        parser.error("--extra needs --label, so that a combination does not overwrite the single variants")

    jobs = [(v, s) for s in args.seeds for v in args.variants]
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda j: (j, run_one(j[0], args, j[1])), jobs))

    previous = RESULTS / "paper_diagnosis.json"
    table = json.loads(previous.read_text())["runs"] if previous.is_file() else {}
    for (variant, seed), summary in results:
        name = variant + args.label
        entry = table.setdefault(name, {"flags": VARIANTS[variant][0] + args.extra,
                                        "change": VARIANTS[variant][1] + (f"; with {' '.join(args.extra)}"
                                                                          if args.extra else "")})
        entry.setdefault("results", {})[f"{args.task}_seed{seed}_{args.frames // 1000}k"] = summary
    write_result("paper_diagnosis", {"runs": table})


def run_one(variant: str, args, seed: int) -> dict:
    """Train one reference run (unless --reuse finds it finished) and summarise its metrics."""
    path = run_dir(variant + args.label, args.task, seed)
    if not (args.reuse and finished(path, args.frames)):
        cmd = [sys.executable, str(HERE / "reference_ddpg.py"), "--task", args.task, "--seed", str(seed),
               "--frames", str(args.frames), "--out", str(path), *VARIANTS[variant][0], *args.extra]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{variant}{args.label} {args.task} seed {seed} failed:\n{proc.stderr[-3000:]}")
    return summarise(rows_of(path), args.frames)


if __name__ == "__main__":
    main()
