"""GPU check of the learner and of pixel training: state updates/s eager, compiled, as CUDA graphs and both;
pixel frames/s of the training loop.

Meant for one short call on a machine with a CUDA GPU (about 3-5 minutes on one H100):

    MUJOCO_GL=egl python benchmarks/device_throughput.py [--device cuda] [--presets paper modern]
                                                         [--updates 500] [--pixel-seconds 60]

For each state preset (cartpole_swingup) one learner per variant is built as ``python -m ddpg_trl.train``
builds it, all with the same weights and batches on the device; each variant's first updates (the
compilation, the graph's capture) are timed apart, then every variant is timed in alternating rounds. The
variants' losses must agree with the eager learner's on the first batches before anything is timed: a wrong
graph is reported, not timed. The pixel part runs the training loop of ``experiment=modern obs=pixels`` (collect,
store, sample, update) for ``--pixel-seconds`` after a warm-up and reports agent steps/s and simulator frames/s
(times the action repeat).

Writes benchmarks/results/device_throughput.json naming the GPU and prints it as its last line. With
``--device cpu`` (a smoke run of the same code; CUDA graphs are skipped there) it writes
benchmarks/results/device_throughput-cpu.json instead, leaving the GPU figures alone.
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
from _common import PIXEL_SETTINGS, write_result  # noqa: E402

# (learner.compile, learner.cudagraphs) of each variant
VARIANTS = {"eager": (False, False), "compiled": (True, False), "cudagraphs": (False, True),
            "compiled+cudagraphs": (True, True)}


def build(run_dir: Path, device: str, *overrides: str):
    """A trainer built as ``python -m ddpg_trl.train`` builds it, and its composed config."""
    from hydra import compose, initialize_config_dir

    from ddpg_trl.builder import build_trainer
    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        cfg = compose("config", ["+task=cartpole_swingup", "logger=none", "progress=false",
                                 "buffer.storage.max_size=20000", f"device={device}", f"run_dir={run_dir}",
                                 *overrides])
    return build_trainer(cfg), cfg


def say(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def synchronize(device: str) -> None:
    import torch

    if device.startswith("cuda"):
        torch.cuda.synchronize()


def time_updates(learner, batches, device: str) -> float:
    """Updates per second over ``batches`` (the device drained before and after)."""
    synchronize(device)
    start = time.perf_counter()
    for batch in batches:
        learner.update(batch)
    synchronize(device)
    return len(batches) / (time.perf_counter() - start)


def state_updates(preset: str, device: str, updates: int, rounds: int, tmp: Path) -> dict:
    """Updates/s of each variant of ``preset``'s learner, in alternating rounds."""
    import torch

    variants = {name: flags for name, flags in VARIANTS.items() if device.startswith("cuda") or not flags[1]}
    trainers = {name: build(tmp / f"{preset}_{name}", device, f"experiment={preset}",
                            f"learner.compile={str(c).lower()}", f"learner.cudagraphs={str(g).lower()}")[0]
                for name, (c, g) in variants.items()}
    say(f"{preset}: built {', '.join(trainers)}")
    eager = trainers["eager"]
    saved = io.BytesIO()
    torch.save(eager.learner.state_dict(), saved)
    for trainer in trainers.values():
        saved.seek(0)
        trainer.learner.load_state_dict(torch.load(saved, weights_only=True, map_location=device))
    eager.buffer.extend(eager.evaluator.env.rollout(5000, break_when_any_done=False))

    def fresh(n):  # new batches each pass: the loss writes its outputs into a batch
        return [eager.buffer.sample().to(device) for _ in range(n)]

    result, first = {}, fresh(8)
    # The first updates (compilation, capture) timed apart; every variant's losses checked against eager's.
    reference = eager.learner.read([eager.learner.update(b.clone()) for b in first])
    for name, trainer in trainers.items():
        if name == "eager":
            continue
        start = time.perf_counter()
        got = trainer.learner.read([trainer.learner.update(b.clone()) for b in first])
        result[f"{name}_first_updates_s"] = round(time.perf_counter() - start, 2)
        say(f"{preset} {name}: first updates in {result[f'{name}_first_updates_s']} s")
        for key, wanted in reference.items():
            for w, h in zip(wanted, got[key]):
                if abs(w - h) > 1e-3 * max(1.0, abs(w)):
                    raise SystemExit(f"{preset} {name}: {key} is {h} where the eager update gives {w}")
    timings = {name: [] for name in trainers}
    for name, trainer in trainers.items():  # one untimed pass each
        time_updates(trainer.learner, fresh(min(updates, 100)), device)
    for _ in range(rounds):
        for name, trainer in trainers.items():
            timings[name].append(round(time_updates(trainer.learner, fresh(updates), device), 1))
    for name, values in timings.items():
        result[f"{name}_updates_per_s"] = values
    result["median_updates_per_s"] = {name: statistics.median(v) for name, v in timings.items()}
    return result


def pixel_frames(device: str, seconds: float, tmp: Path) -> dict:
    """Agent steps/s and simulator frames/s of the pixel training loop (collect, store, sample, update)."""
    trainer, cfg = build(tmp / "pixels", device, *PIXEL_SETTINGS["modern_pixels"], "init_random_frames=1000")
    repeat = int(cfg.env.action_repeat)
    batches = iter(trainer.collector)
    while trainer.frames < 1200:  # past the random frames, so every later batch is learnt from
        trainer._learn(trainer._store(next(batches)))
    say("pixels: warmed up, timing")
    synchronize(device)
    start, frames = time.perf_counter(), trainer.frames
    while time.perf_counter() - start < seconds:
        trainer._learn(trainer._store(next(batches)))
    synchronize(device)
    steps_per_s = (trainer.frames - frames) / (time.perf_counter() - start)
    trainer.collector.shutdown()
    return {"agent_steps_per_s": round(steps_per_s, 1), "action_repeat": repeat,
            "frames_per_s": round(steps_per_s * repeat, 1)}


def main() -> None:
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--presets", nargs="*", default=["paper", "modern"])
    parser.add_argument("--updates", type=int, default=500, help="updates per timed round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--pixel-seconds", type=float, default=60, help="0: no pixel part")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit("error: --device cuda needs a CUDA GPU; use --device cpu for a smoke run")
    torch.set_num_threads(args.threads)
    figures = {"device": args.device, "threads": args.threads, "updates_per_round": args.updates,
               "rounds": args.rounds, "state": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            figures["state"][preset] = state_updates(preset, args.device, args.updates, args.rounds, Path(tmp))
        if args.pixel_seconds > 0:
            figures["pixels"] = pixel_frames(args.device, args.pixel_seconds, Path(tmp))
    name = "device_throughput" if args.device.startswith("cuda") else "device_throughput-cpu"
    write_result(name, figures, script="device_throughput.py")


if __name__ == "__main__":
    main()
