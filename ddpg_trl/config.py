"""The structured top-level configuration, the config directory, and start-up checks.

The schema below is registered in Hydra's ConfigStore as ``base_train`` and sits first in
``conf/config.yaml``'s defaults, so a misspelt or mistyped top-level override fails at start-up with the
key named. Component groups (``env``, ``network``, ...) are YAML nodes with a ``_target_``; Hydra's struct
mode rejects unknown keys inside them as well.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf


def config_dir() -> Path:
    """Return the directory holding the Hydra configs.

    A built wheel ships them inside the package (``ddpg_trl/conf``); a source checkout keeps them at the
    repository's top level (``conf/``).
    """
    packaged = Path(__file__).resolve().parent / "conf"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "conf"


def available_tasks() -> list[str]:
    """Names accepted by ``+task=NAME``: the files of the ``task`` config group."""
    return sorted(p.stem for p in (config_dir() / "task").glob("*.yaml"))


@dataclass
class TaskPixels:
    """Per-task pixel settings that task files give (used by ``experiment=modern obs=pixels``)."""

    action_repeat: int = 2  # PlaNet/CURL/DrQ's per-task value where they give one, else DrQ-v2's 2


@dataclass
class TrainConfig:
    """Top-level keys of a training run: the documented, stable command-line surface."""

    task_name: Optional[str] = None  # set by the task file; None means no task was chosen
    reward_range: Optional[list[float]] = None  # [low, high] of the task's every reward; null where unbounded
    # The same per agent step (conf/config.yaml derives it): an action repeated k times sums k rewards.
    step_reward_range: Optional[list[float]] = None
    seed: int = 0
    total_frames: int = 1_000_000  # environment steps collected in the whole run
    init_random_frames: int = 5_000  # uniform random actions before the policy acts and learning starts
    n_steps: int = 1  # n-step returns: rewards of n steps summed before bootstrapping (1: the paper's TD(0))
    eval_every: int = 10_000  # frames between evaluations
    eval_episodes: int = 5  # deterministic episodes per evaluation
    checkpoint_every: int = 50_000  # frames between checkpoints (one is always written at the end)
    checkpoint_keep: int = 3  # checkpoint files kept, newest first (0: every one)
    device: str = "cpu"
    # torch intra-op threads: a count, or "auto" (every core this process may use, up to AUTO_THREADS_MAX, in a
    # run of its own; 1 in each job of a sweep, whose launcher runs a job per core; see torch_threads)
    threads: Any = "auto"
    # torch.compile the update and the acting policy: true, false or "auto" (true for runs that learn for at
    # least COMPILE_MIN_FRAMES frames, where the first compilation pays for itself)
    compile: Any = "auto"
    progress: bool = True  # show a progress bar
    run_dir: Optional[str] = None  # the run's output directory (Hydra's, unless set)
    resume: Optional[str] = None  # a run directory to continue, or "auto": continue run_dir if it has a checkpoint
    env: Any = field(default_factory=dict)
    network: Any = field(default_factory=dict)
    exploration: Any = field(default_factory=dict)
    buffer: Any = field(default_factory=dict)
    loss: Any = field(default_factory=dict)
    target_update: Any = field(default_factory=dict)
    optim: Any = field(default_factory=dict)
    collector: Any = field(default_factory=dict)
    trainer: Any = field(default_factory=dict)
    learner: Any = field(default_factory=dict)
    evaluator: Any = field(default_factory=dict)
    policy: Any = field(default_factory=dict)
    n_step_returns: Any = field(default_factory=dict)
    logger: Any = None
    pixels: TaskPixels = field(default_factory=TaskPixels)
    planner: Any = None  # set only by python -m ddpg_trl.baselines.planner (conf/planner/NAME.yaml)
    task_planner: Any = field(default_factory=dict)  # a task's planner settings: {ilqg: {...}, mppi: {...}}


ConfigStore.instance().store(name="base_train", node=TrainConfig)


def _wandb_offline() -> bool:
    # wandb goes online only when the user has configured it: an API key or an explicit online mode.
    if os.environ.get("WANDB_MODE", "").lower() in ("online", "run"):
        return False
    return not os.environ.get("WANDB_API_KEY")


def _cores() -> int:
    # The CPU cores this process may use (its affinity, not the machine's count).
    return len(os.sched_getaffinity(0))


def _omp_threads() -> Optional[int]:
    # OMP_NUM_THREADS as a count, when set to one: the convention torch, test runners and cluster schedulers use
    # to share a machine's cores out. A value torch itself would ignore (not a positive count) is ignored too.
    first = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    return int(first) if first.isdigit() and int(first) > 0 else None


# threads=auto's most threads for a run of its own. Measured only on 2 cores, where a run alone ran 1.17-1.40x
# faster at two threads than at one (benchmarks/README.md#torch-threads-threadsauto); the cap keeps networks this
# small from spreading over every core of a large machine, untested there.
AUTO_THREADS = "auto"
AUTO_THREADS_MAX = 4
THREADS_ERROR = "threads must be a positive number of torch threads or auto, got {!r}"


def _threads_valid(threads) -> bool:
    return threads == AUTO_THREADS or (type(threads) is int and threads > 0)


def _sweep_job() -> bool:
    # Whether this process runs one job of a Hydra multirun (then its launcher runs other jobs beside it).
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def _job_threads(threads) -> int:
    # The torch threads of one job of a sweep: threads=auto gives each job one, so a job per core fits.
    return 1 if threads == AUTO_THREADS else int(threads)


def torch_threads(threads, other_processes: int = 0) -> int:
    """The torch threads a training process runs for ``threads``.

    Args:
        threads: a positive count, used as it is, or ``"auto"``: in a run of its own ``OMP_NUM_THREADS`` when
            that is set, else every core this process may use (its CPU affinity) less ``other_processes``, at
            least 1 and at most ``AUTO_THREADS_MAX``; in a job of a sweep, 1 (the launchers run as many jobs
            at once as there are cores).
        other_processes: processes of this run that need a core of their own (a distributed collector's
            workers).

    Raises:
        ConfigError: when ``threads`` is neither.

    Example:
        >>> torch_threads(3), torch_threads("auto") >= 1
        (3, True)
    """
    if not _threads_valid(threads):
        raise ConfigError(THREADS_ERROR.format(threads))
    if threads != AUTO_THREADS:
        return threads
    if _sweep_job():
        return 1
    omp = _omp_threads()
    if omp is not None:
        return omp
    return max(1, min(AUTO_THREADS_MAX, _cores() - other_processes))


def _parallel_jobs(threads) -> int:
    # Jobs of a local sweep that fit the cores this process may use, at their torch threads each.
    return max(1, _cores() // max(1, _job_threads(threads)))


def _cores_per_job(threads) -> int:
    # The cores a Ray task asks for: its torch threads, but never more than there are (it would never start).
    return max(1, min(_job_threads(threads), _cores()))


def _explicit_threads(threads):
    # A count the user set, or None for auto (then a multi-process collector leaves a core to each worker).
    return None if threads == AUTO_THREADS else int(threads)


# Frames of learning (total_frames - init_random_frames) from which compile=auto compiles: compiled, the update and
# policy saved 2.2-2.5 ms a frame on a 2-core CPU, and compiling them took about 50 s the first time (seconds
# once torch's cache holds them), repaid after about 23k frames (benchmarks/README.md#compiling-the-update).
COMPILE_MIN_FRAMES = 50_000
COMPILE_MODES = (True, False, "auto")
COMPILE_MODE_ERROR = "compile must be true, false or auto, got {!r}"


def _compiled(mode, total_frames, init_random_frames) -> bool:
    # What compile=MODE means for this run: compile=auto compiles runs that learn long enough to repay it.
    if mode not in COMPILE_MODES:
        raise ConfigError(COMPILE_MODE_ERROR.format(mode))
    if mode == "auto":
        return int(total_frames) - int(init_random_frames) >= COMPILE_MIN_FRAMES
    return bool(mode)


def _repeated(reward_range, *repeats):
    # The range of a reward summed over an action's repeats (frame_skip, action_repeat: absent ones are 1).
    if reward_range is None:
        return None
    k = math.prod(int(repeat) for repeat in repeats)
    return [float(r) * k for r in reward_range]


for _name, _resolver in (("ddpg_trl.wandb_offline", _wandb_offline), ("ddpg_trl.repeated", _repeated),
                         ("ddpg_trl.parallel_jobs", _parallel_jobs), ("ddpg_trl.cores", _cores),
                         ("ddpg_trl.cores_per_job", _cores_per_job), ("ddpg_trl.compiled", _compiled),
                         ("ddpg_trl.job_threads", _job_threads), ("ddpg_trl.explicit_threads", _explicit_threads)):
    if not OmegaConf.has_resolver(_name):
        OmegaConf.register_new_resolver(_name, _resolver)


class ConfigError(ValueError):
    """A configuration value that cannot work; the message names the key."""


def validate(cfg) -> None:
    """Reject impossible values before anything is built.

    Args:
        cfg: the composed training config.

    Raises:
        ConfigError: naming the first offending key.
    """
    if cfg.task_name is None:
        raise ConfigError(task_hint("no task was given"))
    checks = [
        (cfg.total_frames > 0, "total_frames must be positive"),
        (cfg.init_random_frames >= 0, "init_random_frames must be >= 0"),
        (cfg.total_frames >= cfg.init_random_frames,
         f"total_frames ({cfg.total_frames}) is below init_random_frames ({cfg.init_random_frames}): "
         "the run would end before learning starts"),
        (cfg.eval_every > 0, "eval_every must be positive"),
        (cfg.eval_episodes > 0, "eval_episodes must be positive"),
        (cfg.checkpoint_every > 0, "checkpoint_every must be positive"),
        (cfg.checkpoint_keep >= 0, f"checkpoint_keep must be >= 0 (0 keeps every checkpoint), got {cfg.checkpoint_keep}"),
        (_threads_valid(cfg.threads), THREADS_ERROR.format(cfg.threads)),
        (cfg.compile in COMPILE_MODES, COMPILE_MODE_ERROR.format(cfg.compile)),
        (cfg.n_steps >= 1, f"n_steps must be >= 1, got {cfg.n_steps}"),
    ]
    checks += _device_checks(str(cfg.device)) + _network_checks(cfg) + _exploration_checks(cfg)
    target = str(OmegaConf.select(cfg, "env._target_", default=""))
    pixel_nets = [n for n in ("network.actor", "network.critic") if _declares(cfg, n, "reads_pixels")]
    if pixel_nets and not renders_pixels(cfg):
        net = OmegaConf.select(cfg, f"{pixel_nets[0]}._target_")
        checks.append((False, f"the pixel networks ({net}, chosen by obs=pixels or network=conv) need an env "
                              f"that renders pixels; {cfg.task_name}'s env ({target}) declares none (a dm_control "
                              "task renders them; an env factory of your own declares it with "
                              "ddpg_trl.pixel_env.pixel_observations)"))
    if cfg.n_steps > 1 and not _declares(cfg, "buffer.storage", "stores_whole_transitions", default=True):
        checks.append((False, f"n_steps={cfg.n_steps} needs a buffer of whole transitions; the frame buffer "
                              "rebuilds stacks from single frames (use buffer=memory or n_steps=1)"))
    num_envs = OmegaConf.select(cfg, "collector.num_envs", default=1)
    frames_per_batch = OmegaConf.select(cfg, "collector.frames_per_batch")
    checks.append((num_envs >= 1, f"collector.num_envs must be >= 1, got {num_envs}"))
    if num_envs > 1 and frames_per_batch is not None:
        checks.append((frames_per_batch % num_envs == 0,
                       f"collector.frames_per_batch ({frames_per_batch}) must be a multiple of collector.num_envs "
                       f"({num_envs}): each batch holds the same number of steps of every env"))
    if num_envs > 1 and cfg.n_steps > 1:
        checks.append((False, f"n_steps={cfg.n_steps} needs one env's steps in order; collector.num_envs={num_envs} "
                              "interleaves several (use collector.num_envs=1 or n_steps=1)"))
    workers = OmegaConf.select(cfg, "collector.num_collectors", default=None)
    if workers is not None:
        checks.append((workers >= 1, f"collector.num_collectors must be >= 1, got {workers}"))
        if workers >= 1 and OmegaConf.select(cfg, "collector.sync", default=False) and frames_per_batch is not None:
            checks.append((frames_per_batch % (workers * num_envs) == 0,
                           f"collector.frames_per_batch ({frames_per_batch}) must be a multiple of "
                           f"collector.num_collectors x collector.num_envs ({workers * num_envs}): a synchronous "
                           "batch holds the same number of steps of every worker's envs"))
        if workers > 1 and cfg.n_steps > 1:
            checks.append((False, f"n_steps={cfg.n_steps} needs one env's steps in order; collector.num_collectors="
                                  f"{workers} interleaves several (use n_steps=1)"))
    ahead = OmegaConf.select(cfg, "trainer.sample_ahead")
    if ahead is not None:
        checks.append((ahead >= 1, f"trainer.sample_ahead must be >= 1 (1: one draw per update), got {ahead}"))
    sync = OmegaConf.select(cfg, "collector.policy_sync_every", default=0)
    checks.append((sync >= 0, f"collector.policy_sync_every must be >= 0 (0: never), got {sync}"))
    momentum = OmegaConf.select(cfg, "network.bn_momentum")
    if momentum is not None:
        checks.append((0 < momentum <= 1, f"network.bn_momentum must lie in (0, 1], got {momentum}"))
    if OmegaConf.select(cfg, "network.batch_norm") and OmegaConf.select(cfg, "network.layer_norm"):
        checks.append((False, "network.batch_norm and network.layer_norm are exclusive: set one of them to false"))
    if OmegaConf.select(cfg, "network.actor_output_norm") and not OmegaConf.select(cfg, "network.batch_norm"):
        checks.append((False, "network.actor_output_norm=true needs network.batch_norm=true"))
    if OmegaConf.select(cfg, "network.bn_after_relu") and not OmegaConf.select(cfg, "network.batch_norm"):
        checks.append((False, "network.bn_after_relu=true needs network.batch_norm=true"))
    tau = OmegaConf.select(cfg, "target_update.tau")
    if tau is not None:
        checks.append((0 < tau <= 1, f"target_update.tau must lie in (0, 1], got {tau}"))
    gamma = OmegaConf.select(cfg, "loss.gamma")
    if gamma is not None:
        checks.append((0 <= gamma <= 1, f"loss.gamma must lie in [0, 1], got {gamma}"))
    statistics = OmegaConf.select(cfg, "loss.target_statistics")
    if statistics is not None:
        checks.append((statistics in ("batch", "running"),
                       f"loss.target_statistics must be one of batch, running, got {statistics!r}"))
    order = OmegaConf.select(cfg, "learner.update_order")
    if order is not None:
        from ddpg_trl.learner import UPDATE_ORDERS  # imports torch: only where the order is set

        checks.append((order in UPDATE_ORDERS,
                       f"learner.update_order must be one of {', '.join(UPDATE_ORDERS)}, got {order!r}"))
    if OmegaConf.select(cfg, "learner.cudagraphs"):
        device = str(OmegaConf.select(cfg, "device"))
        checks.append((device.startswith("cuda"), f"learner.cudagraphs=true records CUDA graphs: it needs "
                                                  f"device=cuda, got device={device}"))
    bounds = OmegaConf.select(cfg, "loss.reward_bounds")
    if bounds is not None:
        from ddpg_trl.loss import discounted_bounds  # imports torchrl: only where the bounds are set

        try:
            discounted_bounds(list(bounds), gamma)
        except ValueError as err:
            checks.append((False, str(err)))
    for key in ("optim.final_lr_scale", "learner.final_lr_scale"):  # the learner's may be set on its own
        scale = OmegaConf.select(cfg, key)
        if scale is not None:
            checks.append((0 <= scale <= 1, f"{key} must lie in [0, 1], got {scale}"))
    for name in ("actor", "critic"):
        lr = OmegaConf.select(cfg, f"optim.{name}.lr")
        if lr is not None:
            checks.append((lr > 0, f"optim.{name}.lr must be positive, got {lr}"))
    batch_size = OmegaConf.select(cfg, "buffer.batch_size")
    max_size = OmegaConf.select(cfg, "buffer.storage.max_size")
    if batch_size is not None:
        checks.append((batch_size > 0, f"buffer.batch_size must be positive, got {batch_size}"))
        if max_size is not None:
            checks.append(
                (batch_size <= max_size,
                 f"buffer.batch_size ({batch_size}) exceeds buffer.storage.max_size ({max_size})")
            )
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


def renders_pixels(cfg: DictConfig) -> bool:
    """Whether the env factory named in ``env._target_`` declares pixel observations
    (``ddpg_trl.pixel_env.pixel_observations``): such runs need a working GL backend."""
    return _declares(cfg, "env", "pixel_observations")


def _declares(cfg: DictConfig, node: str, capability: str, default: bool = False) -> bool:
    """What the ``_target_`` of the config node ``node`` declares about ``capability`` (``default`` when it
    declares nothing or cannot be imported)."""
    target = _declared(str(OmegaConf.select(cfg, f"{node}._target_", default="")))
    return bool(getattr(target, capability, default))


def _declared(target: str):
    """The class or function a ``_target_`` names, to read what it declares (``None`` if it cannot be imported:
    instantiating it will then say why)."""
    if not target:
        return None
    from hydra.utils import get_object

    try:
        return get_object(target)
    except Exception:  # noqa: BLE001 - any import failure is reported when the node is instantiated
        return None


def _device_checks(device: str) -> list[tuple[bool, str]]:
    if not device.startswith("cuda"):
        return []
    import torch  # only where a GPU is asked for

    return [(torch.cuda.is_available(),
             f"device={device}: torch sees no CUDA GPU on this machine (torch.cuda.is_available() is False); "
             "use device=cpu")]


def _network_checks(cfg) -> list[tuple[bool, str]]:
    # The composed values of the shipped networks' keys; a network of one's own without them is not checked.
    sizes = OmegaConf.select(cfg, "network.hidden_sizes")
    if sizes is None:
        return []
    sizes = list(sizes)
    joins = OmegaConf.select(cfg, "network.critic_action_layer", default=0) or 0
    return [(all(isinstance(h, int) and h > 0 for h in sizes),
             f"network.hidden_sizes must be positive layer widths, got {sizes}"),
            (len(sizes) > joins,
             f"network.hidden_sizes needs more than network.critic_action_layer={joins} widths (the critic's "
             f"state-only layers, then at least one that sees the action), got {sizes}")]


# Exploration keys that scale the noise (OU's sigma, the Gaussian's std and annealed factor): a negative one is
# a typo, not a noise.
NOISE_SCALE_KEYS = ("sigma", "std", "sigma_init", "sigma_end", "eps_init", "eps_end")


def _exploration_checks(cfg) -> list[tuple[bool, str]]:
    checks = []
    for key in NOISE_SCALE_KEYS:
        value = OmegaConf.select(cfg, f"exploration.{key}")
        if value is not None:
            checks.append((value >= 0, f"exploration.{key} must be >= 0 (a noise scale), got {value}"))
    theta, dt = OmegaConf.select(cfg, "exploration.theta"), OmegaConf.select(cfg, "exploration.dt")
    if dt is not None:
        checks.append((dt > 0, f"exploration.dt must be positive, got {dt}"))
    if theta is not None and dt is not None and dt > 0:
        # x <- x + theta (mu - x) dt: the process decays back to mu only for 0 <= theta dt < 2.
        checks.append((0 <= theta * dt < 2, f"exploration.theta must lie in [0, 2 / exploration.dt) = "
                                            f"[0, {2 / dt:g}) for the noise to stay bounded, got {theta}"))
    return checks


def task_hint(problem: str) -> str:
    """One message naming the problem and every available task."""
    return (
        f"{problem}. Choose one with +task=NAME; available tasks: {', '.join(available_tasks())}"
    )


# Experiments that earlier releases had, and the command that now means the same.
RENAMED_EXPERIMENTS = {"paper_pixels": "obs=pixels", "modern_pixels": "experiment=modern obs=pixels"}


def check_task_argument(argv: list[str]) -> None:
    """Fail fast, before Hydra creates a run directory, when ``+task`` is missing or unknown (or the command
    names an experiment that is gone, with the command that replaced it).

    Args:
        argv: the command-line arguments (without the program name).
    """
    if any(a in ("-h", "--help", "--hydra-help", "--info") or a.startswith("--cfg") for a in argv):
        return
    experiments = [v for key, _, value in (a.partition("=") for a in argv) if key.lstrip("+") == "experiment"
                   for v in value.split(",")]
    for old in (v for v in experiments if v in RENAMED_EXPERIMENTS):
        sys.exit(f"error: experiment={old} is gone: the same setting is now {RENAMED_EXPERIMENTS[old]} "
                 "(obs and experiment compose)")
    values = [a.split("=", 1)[1] for a in argv if a.lstrip("+~").startswith("task=")]
    if not values:
        sys.exit(f"error: {task_hint('no task was given')}")
    known = set(available_tasks())
    for value in values:
        if "(" in value or "*" in value:  # a sweep expression: leave it to Hydra
            continue
        unknown = [v for v in value.split(",") if v.strip() not in known]
        if unknown:
            sys.exit(f"error: {task_hint(f'unknown task {unknown[0]!r}')}")
