"""Turn a composed config into a ready :class:`~ddpg_trl.trainer.DDPGTrainer`.

This is the one place where values that come from the environment (observation and action specs) are
handed to the components. Each component node is a Hydra ``_partial_`` factory; the builder calls it with
the runtime objects it needs, so a user's replacement receives exactly the same arguments:

=================  ==========================================================================
node               called with
=================  ==========================================================================
``env``            ``seed=``
``network.actor``  ``observation_spec=`` (see :func:`network_observation_spec`), ``action_spec=``
``network.critic`` ``observation_spec=``, ``action_spec=``
``exploration``    ``spec=`` (the action spec)
``loss``           ``actor_network=``, ``value_network=``, ``action_spec=``; the optimisers then step the
                   parameters the loss trains (:func:`~ddpg_trl.loss.trained_parameters`: the loss's own copies
                   where it keeps them, as TD3's twin critics)
``target_update``  ``loss_module=`` (``null``: no target update, for a loss without targets)
``optim.actor``    ``params=`` (the actor's parameter groups); ``optim.critic`` likewise
``collector``      ``create_env_fn=`` (a :class:`~ddpg_trl.envs.TrainEnvFactory`: in this process it returns the
                   training env itself, in a worker process it builds a copy), ``policy=`` (what the
                   ``policy`` node made of the actor and the exploration module). Two of the node's keys are the builder's, not passed on:
                   ``num_envs`` (the training env becomes that many envs stepped as one batch) and
                   ``policy_sync_every`` (read by the ``trainer`` node)
``policy``         the actor and the exploration module, positionally (default: ``TensorDictSequential``)
``n_step_returns`` nothing; with ``n_steps > 1`` the transform is appended to the buffer's
``learner``        ``actor=``, ``critic=``, ``loss=``, ``target_update=``, ``actor_optimizer=``, ``critic_optimizer=``
``evaluator``      ``env=`` (the evaluation env), ``actor=``, ``critic=``, ``metrics=``, ``run_dir=``
``logger``         nothing (a complete node, or empty for no logger)
``trainer``        ``collector=``, ``buffer=``, ``learner=``, ``exploration=``, ``evaluator=``, ``run_state=``,
                   ``metrics=``
=================  ==========================================================================
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from ddpg_trl.config import torch_threads
from ddpg_trl.envs import TrainEnvFactory
from ddpg_trl.loss import trained_parameters
from ddpg_trl.metrics import MetricsWriter
from ddpg_trl.networks import share_encoder
from ddpg_trl.pixel_env import PIXELS_KEY
from ddpg_trl.run_state import RunState
from ddpg_trl.trainer import DDPGTrainer

# Keys of the collector node that configure how the builder and trainer use the collector, not the collector.
COLLECTOR_KEYS = ("num_envs", "policy_sync_every")
EVAL_SEED_OFFSET = 10_000  # evaluation episodes never replay the training env's random stream


def seed_everything(seed: int) -> None:
    """Seed torch and numpy (environments are seeded when built)."""
    torch.manual_seed(seed)
    np.random.seed(seed)


def network_observation_spec(env):
    """What network factories receive as ``observation_spec``: the ``"observation"`` entry's spec for
    low-dimensional envs, the whole observation spec (``"pixels"``, and ``"observation"`` for pixels +
    features) for pixel envs."""
    spec = env.observation_spec
    return spec if PIXELS_KEY in spec.keys() else spec["observation"]


def build_networks(cfg: DictConfig, env):
    """Build the actor and critic for ``env`` from ``cfg.network``, in eval mode (ready to act); with
    ``network.shared_encoder`` the actor reads the critic's pixel encoder."""
    specs = dict(observation_spec=network_observation_spec(env), action_spec=env.action_spec)
    actor, critic = instantiate(cfg.network.actor)(**specs).eval(), instantiate(cfg.network.critic)(**specs).eval()
    if cfg.network.get("shared_encoder", False):
        share_encoder(actor, critic)
    return actor, critic


def parameter_groups(loss, module: torch.nn.Module, decay_biases_and_norms: bool) -> list[dict]:
    """Optimiser parameter groups of ``module``'s trained tensors (the loss's copies where it keeps its own,
    see :func:`~ddpg_trl.loss.trained_parameters`): with ``decay_biases_and_norms=False`` only weight matrices
    (two or more dims per copy) keep the optimiser's weight decay; biases and batch-norm scales and shifts get
    none.

    Decaying batch norm's scale pulls every normalised activation towards zero, and decaying the output
    bias pulls Q towards zero, neither of which is what an L2 penalty on the weights is for.
    """
    params, copies = trained_parameters(loss, module)
    if decay_biases_and_norms:
        return [{"params": params}]
    groups = [{"params": [p for p in params if p.dim() - copies >= 2]},
              {"params": [p for p in params if p.dim() - copies < 2], "weight_decay": 0.0}]
    return [g for g in groups if g["params"]]


def build_trainer(cfg: DictConfig) -> DDPGTrainer:
    """Instantiate every component of ``cfg`` and wire them into a trainer.

    Args:
        cfg: a composed training config (see ``conf/config.yaml``) with ``run_dir`` set.

    Example:
        >>> from hydra import compose, initialize_config_dir
        >>> with initialize_config_dir(str(config_dir()), version_base=None):           # doctest: +SKIP
        ...     cfg = compose("config", ["+task=cartpole_swingup", "run_dir=/tmp/run"])
        >>> build_trainer(cfg).train()                                                   # doctest: +SKIP
    """
    workers = cfg.collector.get("num_collectors")  # a distributed collector's processes, each on a core
    torch.set_num_threads(torch_threads(cfg.threads, other_processes=workers or 0))
    # Adam's second moments and the slowly moving targets drift into subnormal floats, which make CPU
    # updates several times slower as a run goes on; flushing them to zero costs no accuracy that matters.
    torch.set_flush_denormal(True)
    if cfg.learner.get("compile") or cfg.collector.get("compile_policy"):
        # torch.compile caches graphs per function, not per trainer, and a warmed-up graph runs without most of
        # its guards (SkipGuardsAfterWarmup): in a process that built a trainer before (a sweep's job in a
        # reused worker, a notebook), this one could run the other's graph, with its constants baked in.
        torch._dynamo.reset()
    seed_everything(cfg.seed)
    run_dir = Path(cfg.run_dir)

    make_env = instantiate(cfg.env)
    num_envs = cfg.collector.get("num_envs", 1)
    # A factory per worker of a multi-worker collector (one otherwise), each with envs of its own seeds.
    factories = [TrainEnvFactory(make_env, seed=cfg.seed + k * num_envs, num_envs=num_envs)
                 for k in range(workers or 1)]
    train_env = factories[0]()
    train_env_fn = factories if workers else factories[0]
    eval_env = make_env(seed=cfg.seed + EVAL_SEED_OFFSET)

    # Specs of one env (the training env's carry a batch dimension when it steps several).
    actor, critic = (net.to(cfg.device) for net in build_networks(cfg, eval_env))
    exploration = instantiate(cfg.exploration)(spec=eval_env.action_spec).to(cfg.device)
    policy = instantiate(cfg.policy)(actor, exploration)

    loss = instantiate(cfg.loss)(actor_network=actor, value_network=critic, action_spec=eval_env.action_spec)
    target_update = instantiate(cfg.target_update)(loss_module=loss) if cfg.target_update else None
    decay_all = cfg.optim.decay_biases_and_norms
    learner = instantiate(cfg.learner)(
        actor=actor, critic=critic, loss=loss, target_update=target_update,
        actor_optimizer=instantiate(cfg.optim.actor)(params=parameter_groups(loss, actor, decay_all)),
        critic_optimizer=instantiate(cfg.optim.critic)(params=parameter_groups(loss, critic, decay_all)))

    buffer = instantiate(cfg.buffer)
    if cfg.n_steps > 1:  # rewards summed over n steps as they are stored; DDPGLoss discounts by gamma ** n
        buffer.append_transform(instantiate(cfg.n_step_returns))
    collector = instantiate(_without(cfg.collector, COLLECTOR_KEYS))(create_env_fn=train_env_fn, policy=policy)

    logger = instantiate(cfg.logger) if cfg.logger and cfg.logger.get("_target_") else None
    metrics = MetricsWriter(run_dir, logger)
    evaluator = instantiate(cfg.evaluator)(env=eval_env, actor=actor, critic=critic, metrics=metrics,
                                           run_dir=run_dir)
    run_state = RunState(run_dir=run_dir, config=_config_source(cfg, run_dir), learner=learner,
                         exploration=exploration, loop=None, buffer=buffer, collector=collector,
                         train_env=train_env, eval_env=eval_env, keep=cfg.checkpoint_keep)
    return instantiate(cfg.trainer)(collector=collector, buffer=buffer, learner=learner, exploration=exploration,
                                    evaluator=evaluator, run_state=run_state, metrics=metrics)


def _without(node: DictConfig, keys: tuple[str, ...]) -> DictConfig:
    """``node`` without ``keys``; its interpolations still resolve against the whole config."""
    node = copy.copy(node)
    with open_dict(node):
        for key in keys:
            node.pop(key, None)
    return node


def _config_source(cfg: DictConfig, run_dir: Path) -> dict:
    """The config with its interpolations kept, so a resumed run that changes ``total_frames`` changes
    every value derived from it; only ``run_dir`` (Hydra's, unavailable later) is written out."""
    source = OmegaConf.to_container(cfg, resolve=False)
    source["run_dir"] = str(run_dir)
    return source
