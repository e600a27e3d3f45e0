"""The learner's update, eager against ``learner.compile=true``: milliseconds per update, one run, as ratios.

Both learners are built from the same config (cartpole_swingup from states) and share weights and batches.
Each preset is timed in alternating rounds of eager and compiled updates after the compilation's warm-up.
The compiled learner's losses must agree with the eager one's before anything is timed.

    python benchmarks/compiled_update.py [--presets paper modern] [--updates 300] [--rounds 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result  # noqa: E402


def build(preset: str, compile: bool, run_dir: Path):
    from hydra import compose, initialize_config_dir

    from ddpg_trl.builder import build_trainer
    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        cfg = compose("config", ["+task=cartpole_swingup", f"experiment={preset}", "logger=none", "progress=false",
                                 "buffer.storage.max_size=5000", f"learner.compile={str(compile).lower()}",
                                 f"run_dir={run_dir}"])
    return build_trainer(cfg)


def time_updates(learner, batches) -> float:
    start = time.perf_counter()
    for batch in batches:
        learner.update(batch)
    return (time.perf_counter() - start) / len(batches) * 1000


def main() -> None:
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["paper", "modern"])
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            eager = build(preset, False, Path(tmp) / f"{preset}_eager")
            compiled = build(preset, True, Path(tmp) / f"{preset}_compiled")
            torch.set_num_threads(args.threads)
            saved = io.BytesIO()
            torch.save(eager.learner.state_dict(), saved)
            saved.seek(0)
            compiled.learner.load_state_dict(torch.load(saved, weights_only=True))
            env = eager.evaluator.env
            eager.buffer.extend(env.rollout(5000, break_when_any_done=False))
            # Fresh batches for every pass: the loss writes its outputs into a batch, and a batch seen twice would
            # have more keys than the compiled graph was made for (a recompilation the loop never meets).
            def fresh():
                return [eager.buffer.sample() for _ in range(args.updates)]

            batches = fresh()
            start = time.perf_counter()
            first = compiled.learner.update(batches[0].clone())
            compile_s = time.perf_counter() - start
            reference = eager.learner.update(batches[0].clone())
            first, reference = ({k: v.item() for k, v in stats.items()} for stats in (first, reference))
            agree = all(abs(first[k] - reference[k]) <= 1e-4 * max(1.0, abs(reference[k])) for k in reference)
            if not agree:
                raise SystemExit(f"{preset}: compiled losses {first} differ from eager {reference}")
            warm_s = time_updates(compiled.learner, fresh()) * args.updates / 1000  # untimed
            time_updates(eager.learner, fresh())
            eager_ms, compiled_ms = [], []
            for _ in range(args.rounds):
                eager_ms.append(time_updates(eager.learner, fresh()))
                compiled_ms.append(time_updates(compiled.learner, fresh()))
            figures[preset] = {
                "eager_ms_per_update": [round(v, 3) for v in eager_ms],
                "compiled_ms_per_update": [round(v, 3) for v in compiled_ms],
                "speedup_median": round(statistics.median(e / c for e, c in zip(eager_ms, compiled_ms)), 3),
                "first_compiled_update_s": round(compile_s, 1),
                "warm_up_round_s": round(warm_s, 1),
            }
    write_result("compiled_update", {"threads": args.threads, "updates_per_round": args.updates,
                                      "rounds": args.rounds, "presets": figures})


if __name__ == "__main__":
    main()
