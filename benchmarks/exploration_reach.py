"""How far does the `paper` preset's exploration noise alone get on pendulum_swingup, at each OU time step?

Pendulum swing-up pays only with the pole near upright, and the motor cannot lift it there directly: it must be
pumped up over several swings. Before the critic knows anything, the policy acts as its initial actor (an output
near zero) plus the OU noise, so whether that noise ever reaches the reward decides whether the critic gets a
signal to learn from. This script runs the preset's own exploration module (`conf/exploration/ou.yaml`, built
from the composed config as training builds it) on a zero action, for each `exploration.dt` asked for, and the
uniform-random policy of the warm-up, on the preset's pendulum env, beside a deliberate pumping controller (full
torque in the direction the pole swings) that shows what the motor can do. Per setting, over `--episodes` episodes of
1000 steps from the start states of the test episodes (the same starts for every setting): the return, the steps
that earned reward, and the highest the pole got after the first 200 steps (its height is the cosine of its
angle from upright, 1 upright, -1 hanging), so that a start near upright does not count as a swing-up.

    python benchmarks/exploration_reach.py                          # dt 1 (the preset), 0.3, 0.1, 0.03, 0.01
    python benchmarks/exploration_reach.py --dts 1 0.1 --episodes 10
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import write_result  # noqa: E402

SETTLE = 200  # steps after which a start near upright has fallen: only a swing brings the pole back


def compose_preset(*overrides: str):
    """The composed training config of the `paper` preset on pendulum_swingup."""
    from hydra import compose, initialize_config_dir

    from ddpg_trl.config import config_dir

    with initialize_config_dir(str(config_dir()), version_base=None):
        return compose("config", ["+task=pendulum_swingup", "logger=none", "progress=false", *overrides])


def episode(env, act) -> dict:
    """One episode of ``act`` (tensordict in, tensordict with ``action`` out) from the env's next start."""
    from ddpg_trl.envs import unwrap_dm_env

    td = env.reset()
    physics = unwrap_dm_env(env).physics
    rewards, heights = [], []
    while True:
        td = env.step(act(td))
        rewards.append(float(td["next", "reward"]))
        heights.append(float(physics.pole_vertical()))
        if td["next", "done"].any():
            break
        td = td["next"]
    return {"return": sum(rewards), "rewarded_steps": sum(r > 0 for r in rewards),
            "highest_after_settling": max(heights[SETTLE:])}


def summary(episodes: list[dict]) -> dict:
    heights = [e["highest_after_settling"] for e in episodes]
    return {"return_mean": round(statistics.mean(e["return"] for e in episodes), 2),
            "rewarded_steps": sum(e["rewarded_steps"] for e in episodes),
            "episodes_past_horizontal": sum(h > 0 for h in heights),
            "highest_after_settling_median": round(statistics.median(heights), 3),
            "highest_after_settling_max": round(max(heights), 3)}


def make_settings(env, dts: list[float]) -> dict:
    """What acts in ``env`` (the preset's pendulum env), by name: the pumping yardstick, the warm-up's uniform
    random actions, and the preset's OU module on a zero action at each time step in ``dts``."""
    from hydra.utils import instantiate
    from tensordict.nn import TensorDictModule

    from ddpg_trl.envs import unwrap_dm_env

    physics = unwrap_dm_env(env).physics
    zero = TensorDictModule(lambda obs: torch.zeros(obs.shape[:-1] + env.action_spec.shape),
                            in_keys=["observation"], out_keys=["action"])
    settings = {
        # A deliberate controller, as the yardstick: full torque along the swing pumps the pole up.
        "pumping (full torque along the angular velocity)": lambda td: td.set(
            "action", torch.full(env.action_spec.shape, 1.0 if physics.angular_velocity()[0] >= 0 else -1.0)),
        "uniform random (warm-up)": lambda td: td.set("action", env.action_spec.rand())}
    for dt in dts:
        noise = instantiate(compose_preset(f"exploration.dt={dt}").exploration)(spec=env.action_spec)
        settings[f"zero action + OU noise, dt={dt:g}"] = lambda td, noise=noise: noise(zero(td))
    return settings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dts", type=float, nargs="+", default=[1.0, 0.3, 0.1, 0.03, 0.01])
    parser.add_argument("--episodes", type=int, default=30)
    args = parser.parse_args()

    from hydra.utils import instantiate

    from ddpg_trl.builder import EVAL_SEED_OFFSET

    torch.manual_seed(0)
    base = compose_preset()
    env = instantiate(base.env)()
    figures = {}
    for name, act in make_settings(env, args.dts).items():
        env.set_seed(base.seed + EVAL_SEED_OFFSET)  # the evaluations' env seed: their starts, for every setting
        with torch.no_grad():
            figures[name] = summary([episode(env, act) for _ in range(args.episodes)])
        print(name, figures[name], flush=True)
    ou = base.exploration
    write_result("exploration_reach", {"task": "pendulum_swingup", "episodes": args.episodes, "settle_steps": SETTLE,
                                       "ou": {"theta": ou.theta, "sigma": ou.sigma}, "settings": figures})


if __name__ == "__main__":
    main()
