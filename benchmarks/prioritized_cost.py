"""What prioritized replay costs in training steps/s: `buffer=prioritized` against the uniform buffer under the
same experiment, cartpole_swingup from states, one gradient step per frame, in alternating rounds.

    python benchmarks/prioritized_cost.py [--experiments modern td3] [--frames 5000] [--warmup 1000] [--rounds 3]

Each round runs `python -m ddpg_trl.train` once per experiment with each buffer and reads the learning phase's
frames/s (`benchmarks/throughput.py`'s measure). The figure is each round's prioritized/uniform ratio, so the
machine's drift between rounds cancels; the median of those ratios is the cost. Writes
`benchmarks/results/prioritized_cost.json` and prints it as its last line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402
from throughput import ddpg_trl_fps  # noqa: E402

BUFFERS = {"uniform": [], "prioritized": ["buffer=prioritized"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiments", nargs="+", default=["modern", "td3"])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()

    fps = {e: {b: [] for b in BUFFERS} for e in args.experiments}
    for round_ in range(args.rounds):
        for experiment in args.experiments:
            for buffer, overrides in BUFFERS.items():
                # ddpg_trl_fps sets init_random_frames to the warm-up, for TD3's 10k as for the others
                run = ddpg_trl_fps([f"experiment={experiment}", "threads=1", *overrides], args.frames,
                                   args.warmup)
                fps[experiment][buffer].append(round(run, 1))
        print(json.dumps({"round": round_, "fps": fps}), flush=True)

    result = {"task": "cartpole_swingup", "frames": args.frames, "warmup": args.warmup, "rounds": args.rounds,
              "fps": fps, "ratio_prioritized_over_uniform": {}, "median_ratio": {}}
    for experiment, by_buffer in fps.items():
        ratios = [round(p / u, 3) for p, u in zip(by_buffer["prioritized"], by_buffer["uniform"])]
        result["ratio_prioritized_over_uniform"][experiment] = ratios
        result["median_ratio"][experiment] = statistics.median(ratios)
    result["note"] = ("frames/s of the learning phase, one gradient step per frame, threads=1; prioritized draws one "
                      "minibatch per update and writes its |TD error| back after each")
    write_result("prioritized_cost", result)


if __name__ == "__main__":
    main()
