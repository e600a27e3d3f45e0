"""An independent DDPG in plain PyTorch and NumPy, written from the paper, to check the `paper` preset against.

No TorchRL and no ddpg_trl code: its own networks (``nn.BatchNorm1d``), replay arrays, Ornstein-Uhlenbeck
process and target copies, driven on the raw dm_control suite with the same seeds, warm-up, evaluation
protocol and hyperparameters as ``python -m ddpg_trl.train +task=TASK experiment=paper``. Each choice the
paper leaves open is a flag, so every candidate cause of a failure can be switched on its own:

    python benchmarks/reference_ddpg.py --task cartpole_swingup --seed 0 --frames 100000 --out DIR
    python benchmarks/reference_ddpg.py ... --ou-dt 1.0 --bn-momentum 0.001 --target-mode train

It writes ``DIR/metrics.jsonl`` (one row per evaluation and per 1000 training frames, with the same names as
the trainer's metrics) and ``DIR/checkpoint.pt``, and prints a JSON summary as its last line. Run again with
the same ``--out`` (and a larger ``--frames``), it continues from the checkpoint. ``benchmarks/paper_preset.py`` runs it
beside the preset.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
import torch._dynamo  # noqa: F401  before dm_control: with MUJOCO_GL=egl loaded, its later import segfaults
from torch import nn

TASKS = {  # the suite's (domain, task) for the task names of conf/task
    "cartpole_swingup": ("cartpole", "swingup"), "cartpole_balance": ("cartpole", "balance"),
    "pendulum_swingup": ("pendulum", "swingup"), "reacher_easy": ("reacher", "easy"),
    "reacher_hard": ("reacher", "hard"), "cheetah_run": ("cheetah", "run"), "walker_walk": ("walker", "walk"),
}
EVAL_SEED_OFFSET = 10_000  # as the trainer: evaluation episodes use their own environment and seed


# -- environment ------------------------------------------------------------------------------------------

class Env:
    """A dm_control task with a flat float32 observation (the entries in the suite's order)."""

    def __init__(self, task: str, seed: int) -> None:
        from dm_control import suite

        domain, name = TASKS[task]
        self.env = suite.load(domain, name, task_kwargs={"random": seed})
        spec = self.env.action_spec()
        self.low, self.high = spec.minimum.astype(np.float32), spec.maximum.astype(np.float32)
        self.action_dim = spec.shape[0]
        self.obs_dim = sum(int(np.prod(s.shape)) for s in self.env.observation_spec().values())

    @staticmethod
    def _flat(observation) -> np.ndarray:
        return np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in observation.values()])

    def reset(self) -> np.ndarray:
        return self._flat(self.env.reset().observation)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """Returns (next observation, reward, episode over). dm_control episodes end by time limit only."""
        ts = self.env.step(action)
        return self._flat(ts.observation), float(ts.reward or 0.0), ts.last()


# -- networks ---------------------------------------------------------------------------------------------

def _linear(fan_in: int, fan_out: int, bound: float | None = None) -> nn.Linear:
    """Paper's init: uniform in +-1/sqrt(fan_in), or +-bound for the output layers."""
    layer = nn.Linear(fan_in, fan_out)
    b = 1.0 / math.sqrt(fan_in) if bound is None else bound
    nn.init.uniform_(layer.weight, -b, b)
    nn.init.uniform_(layer.bias, -b, b)
    return layer


class Actor(nn.Module):
    """BN(s) -> 400 -> BN -> ReLU -> 300 -> BN -> ReLU -> tanh output, scaled to [low, high] (with
    ``after_relu``, each hidden BN follows its ReLU instead)."""

    def __init__(self, obs_dim, action_dim, low, high, hidden=(400, 300), norm=None, final_init=3e-3,
                 output_norm=False, after_relu=False):
        super().__init__()
        layers: list[nn.Module] = [norm(obs_dim)] if norm else []
        width = obs_dim
        for h in hidden:
            layers.append(_linear(width, h))
            if norm:
                layers.extend([nn.ReLU(), norm(h)] if after_relu else [norm(h), nn.ReLU()])
            else:
                layers.append(nn.ReLU())
            width = h
        layers.append(_linear(width, action_dim, final_init))
        if norm and output_norm:  # "all layers of mu" read as including the output, before the tanh
            layers.append(norm(action_dim))
        self.net = nn.Sequential(*layers)
        self.register_buffer("scale", torch.as_tensor((high - low) / 2))
        self.register_buffer("centre", torch.as_tensor((high + low) / 2))

    def forward(self, obs):
        return self.centre + self.scale * torch.tanh(self.net(obs))


class Critic(nn.Module):
    """BN(s) -> 400 -> BN -> ReLU, then concat(a) -> 300 -> ReLU -> 1 (the action joins the second layer)."""

    def __init__(self, obs_dim, action_dim, hidden=(400, 300), norm=None, final_init=3e-3, after_relu=False):
        super().__init__()
        first: list[nn.Module] = [_linear(obs_dim, hidden[0]), nn.ReLU()]
        if norm:  # the hidden layer's batch norm before its ReLU, or after it (on the joint layer's input)
            hidden_norm = [nn.ReLU(), norm(hidden[0])] if after_relu else [norm(hidden[0]), nn.ReLU()]
            first = [norm(obs_dim), first[0], *hidden_norm]
        self.state = nn.Sequential(*first)
        self.joint = nn.Sequential(_linear(hidden[0] + action_dim, hidden[1]), nn.ReLU(),
                                   _linear(hidden[1], 1, final_init))

    def forward(self, obs, action):
        return self.joint(torch.cat([self.state(obs), action], dim=-1)).squeeze(-1)


def set_mode(training: bool, *modules: nn.Module) -> None:
    for m in modules:
        m.train(training)


@contextlib.contextmanager
def untracked_statistics(*modules: nn.Module):
    """Batch norm that reads its running statistics in eval mode and never writes them (in train mode it
    normalises with the batch's own): the target networks' statistics move by the soft update alone."""
    norms = [m for root in modules for m in root.modules() if isinstance(m, nn.BatchNorm1d)]
    for m in norms:
        m.track_running_stats = False
    try:
        yield
    finally:
        for m in norms:
            m.track_running_stats = True


# -- replay and noise ---------------------------------------------------------------------------------------

class Replay:
    """A ring of transitions in NumPy arrays, sampled uniformly."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, rng: np.random.Generator) -> None:
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros((capacity, action_dim), np.float32)
        self.reward = np.zeros(capacity, np.float32)
        self.capacity, self.size, self.pos, self.rng = capacity, 0, 0, rng

    def add(self, obs, action, reward, next_obs) -> None:
        i = self.pos
        self.obs[i], self.action[i], self.reward[i], self.next_obs[i] = obs, action, reward, next_obs
        self.pos, self.size = (i + 1) % self.capacity, min(self.size + 1, self.capacity)

    def sample(self, n: int):
        idx = self.rng.integers(0, self.size, n)
        return tuple(torch.from_numpy(a[idx]) for a in (self.obs, self.action, self.reward, self.next_obs))


class OUNoise:
    """dx = theta * (mu - x) * dt + sigma * sqrt(dt) * N(0, 1), x = 0 at each episode start."""

    def __init__(self, dim, theta, sigma, dt, rng: np.random.Generator) -> None:
        self.dim, self.theta, self.sigma, self.dt, self.rng = dim, theta, sigma, dt, rng
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(self.dim, np.float32)

    def __call__(self) -> np.ndarray:
        self.x = (self.x - self.theta * self.x * self.dt
                  + self.sigma * math.sqrt(self.dt) * self.rng.standard_normal(self.dim).astype(np.float32))
        return self.x


# -- agent -------------------------------------------------------------------------------------------------

class DDPG:
    def __init__(self, env: Env, args) -> None:
        def norm(width: int) -> nn.BatchNorm1d:
            return nn.BatchNorm1d(width, momentum=args.bn_momentum, eps=args.bn_eps)

        norm = None if args.no_bn else norm
        self.actor = Actor(env.obs_dim, env.action_dim, env.low, env.high, norm=norm, final_init=args.final_init,
                           output_norm=args.actor_output_bn, after_relu=args.bn_after_relu)
        self.critic = Critic(env.obs_dim, env.action_dim, norm=norm, final_init=args.final_init,
                             after_relu=args.bn_after_relu)
        self.actor_target, self.critic_target = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for net in (self.actor_target, self.critic_target):
            net.requires_grad_(False)
        set_mode(False, self.actor, self.critic, self.actor_target, self.critic_target)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=args.actor_lr, fused=True)
        # L2 on the critic as a penalty in the loss: 0.5 * wd * sum(w^2) over the chosen weight matrices.
        # Scopes: every weight matrix; all but the output layer's; only those not followed by batch norm,
        # whose scale the function depends on (the joint and output layers); none.
        linears = [m for m in self.critic.modules() if isinstance(m, nn.Linear)]
        scopes = {"all": linears, "hidden": linears[:-1], "none": [],
                  "unnormed": linears if args.no_bn else [self.critic.joint[0], self.critic.joint[2]]}
        self.decayed = [m.weight for m in scopes[args.wd_scope]]
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=args.critic_lr, fused=True)
        if args.wd_form == "decoupled":  # w <- w - lr * wd * w beside Adam's step, not through its moments
            ids = {id(w) for w in self.decayed}
            groups = [{"params": self.decayed, "weight_decay": args.critic_wd},
                      {"params": [p for p in self.critic.parameters() if id(p) not in ids], "weight_decay": 0.0}]
            self.critic_opt = torch.optim.AdamW(groups, lr=args.critic_lr, fused=True)
            self.decayed = []
        self.args = args

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.actor(torch.from_numpy(obs)[None])[0].numpy()

    @torch.no_grad()
    def q(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        return self.critic(torch.from_numpy(obs), torch.from_numpy(action)).numpy()

    def _actor_loss(self, obs):
        set_mode(True, self.actor)
        set_mode(self.args.actor_critic_mode == "train", self.critic)
        mu = self.actor(obs)
        return mu, -self.critic(obs, mu).mean()

    def update(self, batch) -> dict[str, float]:
        a = self.args
        obs, action, reward, next_obs = batch
        # Target: r + gamma * Q'(s', mu'(s')); dm_control tasks never terminate, so it always bootstraps.
        with torch.no_grad(), untracked_statistics(self.actor_target, self.critic_target):
            set_mode(a.target_mode == "train", self.actor_target, self.critic_target)
            y = a.reward_scale * reward + a.gamma * self.critic_target(next_obs, self.actor_target(next_obs))
            set_mode(False, self.actor_target, self.critic_target)
        if a.actor_step == "before":  # the actor's gradient through the critic as it was before this update
            mu, actor_loss = self._actor_loss(obs)
            grads = torch.autograd.grad(actor_loss, list(self.actor.parameters()))
        set_mode(True, self.critic)
        q = self.critic(obs, action)
        critic_loss = ((q - y) ** 2).mean()
        penalty = 0.5 * a.critic_wd * sum((w ** 2).sum() for w in self.decayed) if self.decayed else 0.0
        self.critic_opt.zero_grad(set_to_none=True)
        (critic_loss + penalty).backward()
        self.critic_opt.step()

        self.actor_opt.zero_grad(set_to_none=True)
        if a.actor_step == "before":
            for param, grad in zip(self.actor.parameters(), grads):
                param.grad = grad
        else:  # the paper's Algorithm 1: through the critic just updated
            mu, actor_loss = self._actor_loss(obs)
            actor_loss.backward()  # the critic's gradients from this pass are cleared before its next step
        self.actor_opt.step()
        set_mode(False, self.actor, self.critic)

        with torch.no_grad():
            for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                for p, tp in zip(net.parameters(), target.parameters()):
                    tp.lerp_(p, a.tau)
                for b, tb in zip(net.buffers(), target.buffers()):
                    if not tb.is_floating_point():
                        tb.copy_(b)
                    elif a.target_buffers == "soft":
                        tb.lerp_(b, a.tau)
                    elif a.target_buffers == "copy":
                        tb.copy_(b)
        # How much of the batch the policy sends to the action bounds (tanh saturated).
        saturated = ((mu.detach() - self.actor.centre).abs() > 0.99 * self.actor.scale).float().mean()
        return {"loss/critic": critic_loss.item(), "loss/actor": actor_loss.item(), "train/q_mean": q.mean().item(),
                "train/action_saturation": saturated.item()}


def evaluate(agent: DDPG, env: Env, episodes: int, gamma: float) -> dict[str, float]:
    """Noise-free test episodes; the critic's estimates beside the discounted returns observed."""
    returns, qs, observed = [], [], []
    for _ in range(episodes):
        obs, done, traj = env.reset(), False, []
        while not done:
            action = agent.act(obs)
            next_obs, reward, done = env.step(action)
            traj.append((obs, action, reward))
            obs = next_obs
        rewards = np.array([t[2] for t in traj])
        returns.append(rewards.sum())
        qs.append(agent.q(np.stack([t[0] for t in traj]), np.stack([t[1] for t in traj])))
        to_go, running = np.empty_like(rewards), 0.0
        for t in range(len(rewards) - 1, -1, -1):
            running = rewards[t] + gamma * running
            to_go[t] = running
        observed.append(to_go)
    return {"eval/return_mean": float(np.mean(returns)), "eval/return_std": float(np.std(returns)),
            "eval/q_mean": float(np.concatenate(qs).mean()),
            "eval/observed_return_mean": float(np.concatenate(observed).mean())}


def save(path: Path, agent: DDPG, replay: Replay, rng: np.random.Generator, frame: int) -> None:
    """Everything needed to continue, but the environment's episode: a resumed run starts a new one."""
    nets = {name: getattr(agent, name).state_dict() for name in
            ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt")}
    data = {k: getattr(replay, k)[:replay.size].copy() for k in ("obs", "next_obs", "action", "reward")}
    state = {"frame": frame, "nets": nets, "replay": data, "replay_pos": replay.pos,
             "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state()}
    torch.save(state, path.with_suffix(".tmp"))
    path.with_suffix(".tmp").replace(path)


def load(path: Path, agent: DDPG, replay: Replay, rng: np.random.Generator) -> int:
    state = torch.load(path, weights_only=False)
    for name, value in state["nets"].items():
        getattr(agent, name).load_state_dict(value)
    for key, value in state["replay"].items():
        getattr(replay, key)[:len(value)] = value
    replay.size, replay.pos = len(state["replay"]["reward"]), state["replay_pos"]
    rng.bit_generator.state = state["rng"]
    torch.set_rng_state(state["torch_rng"])
    return state["frame"]


def train(args) -> dict:
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # Adam's tiny second moments otherwise make updates ~3x slower on CPU
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    env, eval_env = Env(args.task, args.seed), Env(args.task, args.seed + EVAL_SEED_OFFSET)
    agent = DDPG(env, args)
    replay = Replay(args.buffer_size, env.obs_dim, env.action_dim, rng)
    noise = OUNoise(env.action_dim, args.ou_theta, args.ou_sigma, args.ou_dt, rng)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint, metrics = out / "checkpoint.pt", out / "metrics.jsonl"
    first = 1
    if checkpoint.is_file():  # continue: keep the metrics up to the checkpoint, start a new episode
        first = load(checkpoint, agent, replay, rng) + 1
        kept = [line for line in metrics.read_text().splitlines() if json.loads(line)["frames"] < first]
        metrics.write_text("".join(line + "\n" for line in kept))
    log = metrics.open("a" if first > 1 else "w")

    def write(row: dict, frames: int) -> None:
        log.write(json.dumps({"frames": frames, **row}) + "\n")
        log.flush()

    if first == 1:
        write(evaluate(agent, eval_env, args.eval_episodes, args.gamma), 0)
    obs, episode_return, losses, start, last = env.reset(), 0.0, {}, time.perf_counter(), None
    for frame in range(first, args.frames + 1):
        if frame <= args.init_random_frames:
            action = rng.uniform(env.low, env.high).astype(np.float32)
        else:
            action = np.clip(agent.act(obs) + noise(), env.low, env.high)
        next_obs, reward, done = env.step(action)
        replay.add(obs, action, reward, next_obs)
        episode_return += reward
        obs = next_obs
        if done:
            write({"train/episode_return": episode_return}, frame)
            obs, episode_return = env.reset(), 0.0
            noise.reset()
        if frame >= args.init_random_frames and replay.size >= args.batch_size:
            for k, v in agent.update(replay.sample(args.batch_size)).items():
                losses.setdefault(k, []).append(v)
            if not math.isfinite(losses["loss/critic"][-1]):
                write({"diverged": True}, frame)
                break
        if frame % 1000 == 0 and losses:
            now = time.perf_counter()
            write({**{k: float(np.mean(v)) for k, v in losses.items()},
                   "time/fps": 1000 / (now - (last or start))}, frame)
            losses, last = {}, now
        if frame % args.eval_every == 0:
            row = evaluate(agent, eval_env, args.eval_episodes, args.gamma)
            write(row, frame)
            print(json.dumps({"frames": frame, **row}), flush=True)
        if frame % args.checkpoint_every == 0 or frame == args.frames:
            save(checkpoint, agent, replay, rng, frame)
    log.close()
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    curve = [(r["frames"], r["eval/return_mean"]) for r in rows if "eval/return_mean" in r]
    return {"task": args.task, "seed": args.seed, "curve": curve, "final_return": curve[-1][1],
            "wall_s": time.perf_counter() - start, "config": vars(args)}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="cartpole_swingup", choices=sorted(TASKS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=100_000)
    p.add_argument("--out", required=True, help="directory for metrics.jsonl")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--init-random-frames", type=int, default=5_000)
    p.add_argument("--checkpoint-every", type=int, default=50_000,
                   help="frames between checkpoints (one is written at the end too); a run whose --out holds one "
                        "continues from it, with a new episode")
    # the paper's hyperparameters
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--tau", type=float, default=0.001)
    p.add_argument("--actor-lr", type=float, default=1e-4)
    p.add_argument("--critic-lr", type=float, default=1e-3)
    p.add_argument("--critic-wd", type=float, default=1e-2)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--ou-theta", type=float, default=0.15)
    p.add_argument("--ou-sigma", type=float, default=0.2)
    p.add_argument("--final-init", type=float, default=3e-3)
    p.add_argument("--no-bn", action="store_true", help="no batch normalization (the paper's ablation)")
    p.add_argument("--actor-output-bn", action="store_true",
                   help="batch norm on the actor's output layer too, before its tanh")
    p.add_argument("--bn-after-relu", action="store_true",
                   help="each hidden layer's batch norm after its ReLU (on the next layer's input), not before")
    # where the paper is silent; defaults are what the preset did when the issue was filed
    p.add_argument("--ou-dt", type=float, default=0.01, help="OU time step (TorchRL's default 0.01)")
    p.add_argument("--bn-momentum", type=float, default=0.1, help="running-statistics momentum (PyTorch's 0.1)")
    p.add_argument("--bn-eps", type=float, default=1e-5, help="batch norm's epsilon (PyTorch's 1e-5)")
    p.add_argument("--target-mode", choices=["eval", "train"], default="eval",
                   help="batch norm in the target pass: running statistics (eval) or the batch's (train)")
    p.add_argument("--actor-critic-mode", choices=["eval", "train"], default="train",
                   help="batch norm of the critic inside the actor's loss")
    p.add_argument("--actor-step", choices=["after", "before"], default="after",
                   help="the critic the actor's gradient goes through: the one just updated (after, the paper's "
                        "Algorithm 1) or the one before this update (before: both losses from one pass, as the "
                        "preset's DDPGLoss)")
    p.add_argument("--target-buffers", choices=["soft", "copy", "none"], default="soft",
                   help="target BN statistics: soft-updated with tau, copied, or left alone")
    p.add_argument("--wd-scope", choices=["all", "hidden", "unnormed", "none"], default="all",
                   help="critic weight matrices under L2: all, all but the output layer, those not followed by "
                        "batch norm, none")
    p.add_argument("--wd-form", choices=["coupled", "decoupled"], default="coupled",
                   help="L2 as a penalty in the critic's loss (coupled, through Adam) or decoupled (AdamW)")
    p.add_argument("--reward-scale", type=float, default=1.0)
    return p


if __name__ == "__main__":
    print(json.dumps(train(parser().parse_args())))
