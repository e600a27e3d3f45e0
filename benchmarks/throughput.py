"""Training throughput on cartpole_swingup from states, one gradient step per frame: ddpg_trl's presets and
collectors against their limit and against Stable-Baselines3's DDPG, every figure a ratio measured in the same
run, in alternating rounds.

    python benchmarks/throughput.py [--frames 5000] [--rounds 2] [--variants ...] [--no-peer]

- **Limit** of a preset: 1 / (t_env + t_update), measured in this process. t_update is one update written here in
  plain PyTorch (the preset's widths, normalization, batch size, optimisers as the preset configures them:
  fused Adam, AdamW for a decoupled decay; soft target update, the actor's loss through the critic), t_env one
  raw dm_control step plus one forward of such an actor.
- **ddpg_trl**: real ``python -m ddpg_trl.train`` runs, frames/s of the learning phase (the median of the logged
  ``time/fps`` after the warm-up), for the defaults a user gets and for the collector options.
- **Breakdown**: milliseconds per frame in collection, replay extend, sampling and the update, timed in this
  process on each preset's trainer.
- **Peer**: Stable-Baselines3's DDPG (``pip install -e ".[bench]"``) with ``experiment=modern``'s settings on the
  same task through a small Gymnasium adapter, steps/s of its learning phase, at its default torch threads
  and at one.

Writes ``benchmarks/results/throughput.json`` and prints it as its last line.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
TASK = ("cartpole", "swingup")

# name -> overrides of `python -m ddpg_trl.train +task=cartpole_swingup`; without threads=N, the default
# (threads=auto: every core, up to 4, for a run alone)
VARIANTS = {
    "paper": ["experiment=paper"],
    "modern": ["experiment=modern"],
    "modern_ln": ["experiment=modern_ln"],
    "modern_plus": ["experiment=modern_plus"],
    # what a run that learns for 50k frames or more gets by default (compile=auto; this budget is shorter)
    "paper compile=true": ["experiment=paper", "compile=true"],
    "modern compile=true": ["experiment=modern", "compile=true"],
    "modern_ln compile=true": ["experiment=modern_ln", "compile=true"],
    # one torch thread: the default before threads=auto, and what each job of a sweep gets
    "paper compile=true threads=1": ["experiment=paper", "compile=true", "threads=1"],
    "modern threads=1": ["experiment=modern", "threads=1"],
    "modern_ln compile=true threads=1": ["experiment=modern_ln", "compile=true", "threads=1"],
    "modern num_envs=2": ["experiment=modern", "collector.num_envs=2"],
    "modern num_envs=4": ["experiment=modern", "collector.num_envs=4", "collector.frames_per_batch=20"],
    "modern num_envs=8": ["experiment=modern", "collector.num_envs=8", "collector.frames_per_batch=40"],
    "modern async": ["experiment=modern", "collector=async"],
    "paper async": ["experiment=paper", "collector=async"],
    # two worker processes (pip install -e ".[ray]" for the first)
    "modern distributed (ray)": ["experiment=modern", "collector=distributed"],
    "modern distributed (torch)": ["experiment=modern", "collector=distributed_torch"],
}
PRESETS = ("paper", "modern", "modern_ln", "modern_plus")


def default_threads() -> int:
    """The torch threads a run alone gets by default here (``threads=auto``)."""
    from ddpg_trl.config import torch_threads

    return torch_threads("auto")


def limit_key(variant: str) -> str | None:
    """The limit a variant is held to: its preset's at its torch threads ("paper threads=2"); None for a
    collector variant, which the limit of one in-process update per frame does not describe."""
    preset, *rest = variant.split()
    if preset not in PRESETS or any(w != "compile=true" and not w.startswith("threads=") for w in rest):
        return None
    threads = next((w for w in rest if w.startswith("threads=")), f"threads={default_threads()}")
    return f"{preset} {threads}"


def ddpg_trl_fps(overrides: list[str], frames: int, warmup: int) -> float:
    """Learning-phase frames/s of one real training run."""
    from ddpg_trl.metrics import read_metrics

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "ddpg_trl.train", "+task=cartpole_swingup", *overrides,
               f"total_frames={frames}", f"init_random_frames={warmup}", f"eval_every={10 * frames}",
               "eval_episodes=1", f"checkpoint_every={10 * frames}", "logger=none", "progress=false",
               f"hydra.run.dir={tmp}/run"]
        subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, timeout=1800)
        rows = read_metrics(Path(tmp) / "run")
    # skip the warm-up and the first learning interval; the final interval includes the last evaluation
    fps = [r["time/fps"] for r in rows if "time/fps" in r and warmup + 1000 < r["frames"] < frames]
    return statistics.median(fps)


# --- the limit: the same networks and update in plain PyTorch --------------------------------------------


def _settings(preset: str) -> dict:
    """What the plain update needs from a preset's composed config."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        cfg = compose("config", ["+task=cartpole_swingup", f"experiment={preset}", "run_dir=unused"])
    get = lambda key, default=None: OmegaConf.select(cfg, key, default=default)  # noqa: E731
    return {"hidden": list(get("network.hidden_sizes")), "batch_norm": bool(get("network.batch_norm")),
            "layer_norm": bool(get("network.layer_norm", False)), "batch": int(get("buffer.batch_size")),
            "critic_wd": float(get("optim.critic.weight_decay", 0.0)), "tau": float(get("target_update.tau")),
            "lr": (float(get("optim.actor.lr")), float(get("optim.critic.lr"))),
            "utd": float(get("trainer.utd_ratio")),
            "optimizers": (get("optim.actor._target_"), get("optim.critic._target_")),
            "fused": (bool(get("optim.actor.fused", False)), bool(get("optim.critic.fused", False)))}


def _plain_networks(obs_dim: int, act_dim: int, s: dict):
    import torch
    from torch import nn

    def norm(width):
        return [nn.BatchNorm1d(width)] if s["batch_norm"] else [nn.LayerNorm(width)] if s["layer_norm"] else []

    def body(sizes):
        layers = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), *norm(b), nn.ReLU()]
        return layers

    h1, h2 = s["hidden"]
    actor = nn.Sequential(*([nn.BatchNorm1d(obs_dim)] if s["batch_norm"] else []), *body([obs_dim, h1, h2]),
                          nn.Linear(h2, act_dim), nn.Tanh())

    class Critic(nn.Module):  # the action joins at the second layer, as in the presets
        def __init__(self):
            super().__init__()
            self.first = nn.Sequential(*([nn.BatchNorm1d(obs_dim)] if s["batch_norm"] else []),
                                       *body([obs_dim, h1]))
            # batch norm stops where the action joins (the paper); LayerNorm goes on, as in the presets
            joint = [nn.LayerNorm(h2)] if s["layer_norm"] else []
            self.rest = nn.Sequential(nn.Linear(h1 + act_dim, h2), *joint, nn.ReLU(), nn.Linear(h2, 1))

        def forward(self, obs, action):
            return self.rest(torch.cat([self.first(obs), action], -1))

    return actor, Critic()


def plain_update_seconds(s: dict, obs_dim: int, act_dim: int, updates: int = 300) -> float:
    """Seconds per DDPG update of the preset's networks and batch, plain PyTorch."""
    import copy

    import torch
    from hydra.utils import get_class

    actor, critic = _plain_networks(obs_dim, act_dim, s)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    # the preset's optimisers (Adam; AdamW where the critic's decay is decoupled), fused where the preset's are
    (actor_opt, critic_opt), (actor_fused, critic_fused) = s["optimizers"], s["fused"]
    opt_a = get_class(actor_opt)(actor.parameters(), lr=s["lr"][0], fused=actor_fused)
    opt_c = get_class(critic_opt)(critic.parameters(), lr=s["lr"][1], weight_decay=s["critic_wd"], fused=critic_fused)
    n = s["batch"]
    data = [torch.randn(n, obs_dim), torch.rand(n, act_dim) * 2 - 1, torch.rand(n, 1), torch.randn(n, obs_dim)]
    params = [p for net in (actor, critic) for p in net.parameters()]
    targets = [p for net in (actor_t, critic_t) for p in net.parameters()]

    def update():
        obs, act, rew, nxt = data
        with torch.no_grad():
            y = rew + 0.99 * critic_t(nxt, actor_t(nxt))
        loss_c = (critic(obs, act) - y).pow(2).mean()
        opt_c.zero_grad()
        loss_c.backward()
        opt_c.step()
        loss_a = -critic(obs, actor(obs)).mean()
        opt_a.zero_grad()
        loss_a.backward()
        opt_a.step()
        with torch.no_grad():
            torch._foreach_lerp_(targets, params, s["tau"])

    for _ in range(30):
        update()
    start = time.perf_counter()
    for _ in range(updates):
        update()
    return (time.perf_counter() - start) / updates


def _flat_observation(time_step):
    """A dm_control time step's observation entries as one float32 vector."""
    import numpy as np

    return np.concatenate([np.ravel(v) for v in time_step.observation.values()]).astype(np.float32)


def env_step_seconds(s: dict, steps: int = 2000) -> tuple[float, int, int]:
    """Seconds per raw dm_control step plus one actor forward (eval mode, one observation)."""
    import torch
    from dm_control import suite

    env = suite.load(*TASK, task_kwargs={"random": 0})
    ts = env.reset()
    obs_dim, act_dim = _flat_observation(ts).size, env.action_spec().shape[0]
    actor, _ = _plain_networks(obs_dim, act_dim, s)
    actor.eval()
    start = time.perf_counter()
    for _ in range(steps):
        with torch.no_grad():
            action = actor(torch.from_numpy(_flat_observation(ts))[None])[0].numpy()
        ts = env.step(action)
        if ts.last():
            ts = env.reset()
    return (time.perf_counter() - start) / steps, obs_dim, act_dim


def limit_fps(preset: str, threads: int = 1) -> dict:
    import torch

    torch.set_num_threads(threads)
    s = _settings(preset)
    t_env, obs_dim, act_dim = env_step_seconds(s)
    t_update = plain_update_seconds(s, obs_dim, act_dim)
    return {"t_env_ms": round(t_env * 1e3, 3), "t_update_ms": round(t_update * 1e3, 3),
            "limit_fps": round(1 / (t_env + s["utd"] * t_update), 1)}


# --- where a ddpg_trl step goes ---------------------------------------------------------------------------


def breakdown_ms(overrides: list[str], batches: int = 200, threads: int = 1) -> dict:
    """Milliseconds per frame in each phase of the loop (collect, extend, sample, update), timed in this
    process on a trainer built as ``python -m ddpg_trl.train`` builds it for a full run (compile=auto compiles
    where the preset does), after 1000 random frames and 200 learning ones of warm-up."""
    import torch
    from hydra import compose, initialize_config_dir

    from ddpg_trl.builder import build_trainer
    from ddpg_trl.config import config_dir

    with tempfile.TemporaryDirectory() as tmp, initialize_config_dir(str(config_dir()), version_base=None):
        cfg = compose("config", ["+task=cartpole_swingup", *overrides, "logger=none", "progress=false",
                                 f"threads={threads}", "init_random_frames=1000", f"run_dir={tmp}/run"])
        trainer = build_trainer(cfg)
        collector, buffer, learner = trainer.collector, trainer.buffer, trainer.learner
        batches_iter = iter(collector)
        while len(buffer) < 1000:
            buffer.extend(next(batches_iter).reshape(-1))
        for _ in range(20):  # untimed: a compiled policy and update (compile=auto) compile here
            buffer.extend(next(batches_iter).reshape(-1))
            for sample in trainer.sample_minibatches(10):
                learner.update(sample)
        spent = dict.fromkeys(("collect", "extend", "sample", "update"), 0.0)
        frames = 0
        for _ in range(batches):
            t0 = time.perf_counter()
            batch = next(batches_iter)
            t1 = time.perf_counter()
            buffer.extend(batch.reshape(-1))
            spent["collect"] += t1 - t0
            spent["extend"] += time.perf_counter() - t1
            t2 = time.perf_counter()
            # one draw per batch, as the loop makes it (the presets' 10 frames are within sample_ahead)
            samples = trainer.sample_minibatches(batch.numel())
            spent["sample"] += time.perf_counter() - t2
            for sample in samples:
                t3 = time.perf_counter()
                learner.update(sample)
                spent["update"] += time.perf_counter() - t3
            frames += batch.numel()
        collector.shutdown()
        torch.set_num_threads(1)
    return {k: round(v / frames * 1e3, 3) for k, v in spent.items()}


# --- the peer: Stable-Baselines3's DDPG through a Gymnasium adapter ------------------------------------


def sb3_fps(frames: int, warmup: int, threads: int | None) -> float:
    """Learning-phase steps/s of SB3's DDPG, in its own process (``MUJOCO_GL`` unset: it renders nothing)."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    cmd = [sys.executable, __file__, "--sb3-worker", str(frames), str(warmup), str(threads or 0)]
    out = subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True, env=env, timeout=1800)
    return float(out.stdout.strip().splitlines()[-1])


def _sb3_worker(frames: int, warmup: int, threads: int) -> None:
    import gymnasium as gym
    import numpy as np
    import torch
    from dm_control import suite
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    if threads:
        torch.set_num_threads(threads)

    class DMCEnv(gym.Env):  # dm_control as a Gymnasium env: flat float32 observations, actions in [-1, 1]
        def __init__(self):
            self.env = suite.load(*TASK, task_kwargs={"random": 0})
            size = sum(int(np.prod(v.shape)) for v in self.env.observation_spec().values())
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
            self.action_space = gym.spaces.Box(-1.0, 1.0, self.env.action_spec().shape, np.float32)

        def reset(self, *, seed=None, options=None):
            return _flat_observation(self.env.reset()), {}

        def step(self, action):
            ts = self.env.step(action)
            return _flat_observation(ts), float(ts.reward), False, ts.last(), {}

    class Clock(BaseCallback):  # the time at the end of the warm-up's first learning interval, as for ddpg_trl
        def _on_step(self) -> bool:
            if self.num_timesteps == warmup + 1000:
                self.start = time.perf_counter()
            return True

    env = DMCEnv()
    act_dim = env.action_space.shape[0]
    # experiment=modern: 256-256, batch 256, tau 0.005, lr 3e-4, Gaussian noise 0.1, one update per step
    model = DDPG("MlpPolicy", env, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=warmup,
                 batch_size=256, tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1,
                 action_noise=NormalActionNoise(np.zeros(act_dim), 0.1 * np.ones(act_dim)),
                 policy_kwargs={"net_arch": [256, 256]}, seed=0, device="cpu")
    clock = Clock()
    model.learn(total_timesteps=frames, callback=clock)
    print((frames - warmup - 1000) / (time.perf_counter() - clock.start))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--no-peer", action="store_true", help="skip Stable-Baselines3")
    parser.add_argument("--result", default="throughput", help="results/RESULT.json (a subset of the variants "
                                                                  "under a name of its own)")
    args = parser.parse_args()
    if not args.no_peer and importlib.util.find_spec("stable_baselines3") is None:  # before any round, not after one
        parser.error('the peer needs Stable-Baselines3: pip install -e ".[bench]" (or pass --no-peer)')

    fps: dict[str, list[float]] = {name: [] for name in args.variants}
    peer = {"sb3 default threads": [], "sb3 threads=1": []} if not args.no_peer else {}
    limits: dict[str, list[dict]] = {k: [] for k in map(limit_key, args.variants) if k}
    for round_ in range(args.rounds):  # alternating: each round measures everything once
        for key in limits:
            preset, threads = key.split()
            limits[key].append(limit_fps(preset, int(threads.split("=")[1])))
        for name in args.variants:
            fps[name].append(round(ddpg_trl_fps(VARIANTS[name], args.frames, args.warmup), 1))
        for name, values in peer.items():
            values.append(round(sb3_fps(args.frames, args.warmup, 1 if "threads=1" in name else None), 1))
        print(json.dumps({"round": round_, "fps": fps, "peer": peer}), flush=True)

    # each preset's as a full run gets it (compile=auto compiles where the preset does, threads=auto)
    breakdown = {p: breakdown_ms(VARIANTS[p], threads=default_threads())
                 for p in PRESETS if p in {v.split()[0] for v in args.variants}}
    med = {name: statistics.median(v) for name, v in {**fps, **peer}.items()}
    result = {"task": "cartpole_swingup", "frames": args.frames, "warmup": args.warmup, "rounds": args.rounds,
              "fps": fps, "peer": peer,
              "limit": {p: {"rounds": v, "limit_fps": statistics.median(r["limit_fps"] for r in v)}
                        for p, v in limits.items()}}
    # each round's own ratio, so the machine's drift between rounds cancels
    # a preset's limit also bounds its compiled variant (the same update, the same threads)
    result["ratio_to_limit"] = {name: [round(f / r["limit_fps"], 3) for f, r in zip(fps[name], limits[key])]
                                for name in fps if (key := limit_key(name))}
    if peer and any(name.startswith("modern") for name in fps):
        result["ratio_to_sb3"] = {
            name: [round(f / s, 3) for f, s in zip(fps[name], peer["sb3 default threads"])]
            for name in fps if name.startswith("modern")}
        result["ratio_to_sb3_threads_1"] = {
            name: [round(f / s, 3) for f, s in zip(fps[name], peer["sb3 threads=1"])]
            for name in fps if name.startswith("modern")}
    result["median_fps"] = {k: round(v, 1) for k, v in med.items()}
    result["breakdown_ms_per_frame"] = breakdown
    result["default_threads"] = default_threads()
    result["note"] = ("frames/s of the learning phase with one gradient step per frame; ddpg_trl at its default "
                      "threads=auto (default_threads here) unless the variant says otherwise")
    write_result(args.result, result, script="throughput.py")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--sb3-worker":
        _sb3_worker(*(int(a) for a in sys.argv[2:5]))
    else:
        main()
