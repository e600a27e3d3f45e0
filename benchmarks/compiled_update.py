"""Eager against compiled (``compile=true``), one process, as ratios: the learner's update alone, and whole
learning-phase frames of the training loop.

- **Update**: both learners are built from the same config (cartpole_swingup, from states unless the preset's
  overrides say ``obs=pixels``) and share weights and batches, ``--updates`` of them drawn ahead (from pixels
  with batches of 256, keep it small: 100 such batches take 13 GB). Each preset is timed in alternating rounds
  of eager and compiled updates after the compilation's warm-up. The compiled learner's losses must agree with
  the eager one's before anything is timed. A third learner, compiled with ``learner.skip_guards=false``,
  checks torch.compile's guards on every update, where the default skips them after its warm-up: its rounds
  alternate with the other two.
- **Loop** (``--blocks N``): three trainers, ``compile=false``, ``compile=true`` and ``compile=true`` with
  torch.compile's guards checked on every update and policy call (``learner.skip_guards=false
  ++collector.skip_guards=false``), each run the loop's own work per collected batch (collect with the policy,
  store, sample, update) in alternating blocks of 100 frames after the random warm-up and the compilation; the
  figures are medians over blocks of one block's time over its neighbour's of the other trainer, so the
  machine's drift cancels. The time the compiled trainer's first learning frames take, compilation included,
  is reported beside them.

    python benchmarks/compiled_update.py [--presets paper modern 'modern collector.compile_policy=false']
        [--updates 300] [--rounds 3] [--blocks 16] [--threads 1]

A preset may carry overrides after its name, applied to both sides: ``'modern collector.compile_policy=false'``
compiles only the update on the compiled side; ``'paper obs=pixels buffer.storage.max_size=20000'`` times it from
pixels with buffers that fit in memory.
"""

from __future__ import annotations

import argparse
import gc
import io
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result  # noqa: E402


def build(preset: str, run_dir: Path, *overrides: str):
    """A trainer for cartpole_swingup built as ``python -m ddpg_trl.train`` builds it; ``preset`` is an experiment
    name, optionally followed by overrides (``"modern collector.compile_policy=false"``)."""
    from hydra import compose, initialize_config_dir

    from ddpg_trl.builder import build_trainer
    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        experiment, *preset_overrides = preset.split()
        cfg = compose("config", ["+task=cartpole_swingup", f"experiment={experiment}", "logger=none", "progress=false",
                                 *overrides, *preset_overrides, f"run_dir={run_dir}"])
    return build_trainer(cfg)


def slug(preset: str) -> str:
    """A directory name for a preset and its overrides (no ``=``, which Hydra would read in ``run_dir=``)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", preset)


def loop_frames(preset: str, overrides: list[str], run_dir: Path, warmup: int, threads: int = 1):
    """A function that runs ``n`` frames of a trainer's loop (collect a batch, store it, make the batch's updates),
    the trainer built with ``overrides`` and past its ``warmup`` random frames."""
    trainer = build(preset, run_dir, *overrides, f"init_random_frames={warmup}", f"threads={threads}")
    batches = iter(trainer.collector)

    def frames(n: int) -> None:
        done = 0
        while done < n:
            collected = trainer._store(next(batches))  # what DDPGTrainer.train does with each batch
            trainer._learn(collected)
            done += collected

    frames(warmup)
    return frames


# The third checks torch.compile's guards on every update and every step's policy call (both skip them after a
# warm-up by default).
LOOPS = {"eager": ["compile=false"], "compiled": ["compile=true"],
         "compiled, guards checked": ["compile=true", "learner.skip_guards=false", "++collector.skip_guards=false"]}


def time_loops(preset: str, blocks: int, tmp: Path, threads: int = 1) -> dict:
    """Milliseconds per learning-phase frame of each of ``LOOPS``, in alternating blocks of 100 frames."""
    loops, first_s = {}, {}
    for name, overrides in LOOPS.items():
        loops[name] = loop_frames(preset, overrides, tmp / f"{slug(preset)}_loop_{slug(name)}", warmup=1000,
                                  threads=threads)
        start = time.perf_counter()
        loops[name](200)  # a compiled trainer compiles its policy and update here
        first_s[name] = time.perf_counter() - start
    ms = {name: [] for name in loops}
    for _ in range(blocks):
        for name, run in loops.items():
            start = time.perf_counter()
            run(100)
            ms[name].append((time.perf_counter() - start) * 10)

    def ratios(a, b):
        return [x / y for x, y in zip(ms[a], ms[b])]

    return {"eager_ms_per_frame": round(statistics.median(ms["eager"]), 2),
            "compiled_ms_per_frame": round(statistics.median(ms["compiled"]), 2),
            "compiled_over_eager_median": round(statistics.median(ratios("compiled", "eager")), 3),
            "compiled_over_eager_quartiles": [round(q, 3) for q in
                                              statistics.quantiles(ratios("compiled", "eager"), n=4)[::2]],
            "guards_checked_ms_per_frame": round(statistics.median(ms["compiled, guards checked"]), 2),
            "skipped_over_checked_median": round(statistics.median(
                ratios("compiled", "compiled, guards checked")), 3),
            "first_200_frames_s": {"eager": round(first_s["eager"], 1), "compiled": round(first_s["compiled"], 1)}}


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
    parser.add_argument("--blocks", type=int, default=16, help="blocks of 100 loop frames each (0: no loop)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--result", default="compiled_update", help="results/RESULT.json (for a subset of presets)")
    args = parser.parse_args()
    figures, loops = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            small = "buffer.storage.max_size=5000"
            eager = build(preset, Path(tmp) / f"{slug(preset)}_eager", small, "learner.compile=false")
            compiled = build(preset, Path(tmp) / f"{slug(preset)}_compiled", small, "learner.compile=true")
            guarded = build(preset, Path(tmp) / f"{slug(preset)}_guarded", small, "learner.compile=true",
                            "learner.skip_guards=false")
            torch.set_num_threads(args.threads)
            saved = io.BytesIO()
            torch.save(eager.learner.state_dict(), saved)
            for other in (compiled, guarded):
                saved.seek(0)
                other.learner.load_state_dict(torch.load(saved, weights_only=True))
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
            time_updates(guarded.learner, fresh())
            eager_ms, compiled_ms, guarded_ms = [], [], []
            for _ in range(args.rounds):
                eager_ms.append(time_updates(eager.learner, fresh()))
                compiled_ms.append(time_updates(compiled.learner, fresh()))
                guarded_ms.append(time_updates(guarded.learner, fresh()))
            figures[preset] = {
                "eager_ms_per_update": [round(v, 3) for v in eager_ms],
                "compiled_ms_per_update": [round(v, 3) for v in compiled_ms],
                "speedup_median": round(statistics.median(e / c for e, c in zip(eager_ms, compiled_ms)), 3),
                "compiled_guards_checked_ms_per_update": [round(v, 3) for v in guarded_ms],
                "skipped_over_checked_median": round(statistics.median(
                    c / g for c, g in zip(compiled_ms, guarded_ms)), 3),
                "first_compiled_update_s": round(compile_s, 1),
                "warm_up_round_s": round(warm_s, 1),
            }
            del eager, compiled, guarded, batches  # pixel trainers and their buffers take gigabytes
            gc.collect()
            if args.blocks:
                loops[preset] = time_loops(preset, args.blocks, Path(tmp), args.threads)
                print(preset, loops[preset], flush=True)
                gc.collect()
    write_result(args.result, {"threads": args.threads, "updates_per_round": args.updates, "rounds": args.rounds,
                               "presets": figures, "loop_blocks": args.blocks, "loop": loops},
                 script="compiled_update.py")


if __name__ == "__main__":
    main()
