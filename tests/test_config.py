"""Composition: every task x preset builds real components; overrides, typos, and user components."""

import os

import pytest
import torch
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError

from ddpg_trl.config import AUTO_THREADS_MAX, ConfigError, available_tasks, torch_threads, validate
from ddpg_trl.networks import BatchNorm
from tests.conftest import build, compose_config, fill

TASKS = available_tasks()
PAPER_TASKS = {"cartpole_swingup", "cartpole_balance", "pendulum_swingup", "reacher_easy", "reacher_hard",
               "cheetah_run", "walker_walk", "walker_run", "hopper_stand", "hopper_hop", "finger_spin",
               "ball_in_cup_catch", "halfcheetah", "hopper", "walker2d", "inverted_pendulum", "pendulum"}


def test_all_documented_tasks_are_shipped():
    assert PAPER_TASKS <= set(TASKS)


@pytest.mark.parametrize("experiment", ["paper", "modern", "modern_ln", "modern_plus", "td3"])
@pytest.mark.parametrize("task", TASKS)
def test_every_task_and_preset_instantiates(tmp_path, task, experiment):
    trainer = build(tmp_path, f"experiment={experiment}", task=task)
    env = trainer.evaluator.env
    td = env.reset()
    with torch.no_grad():
        action = trainer.learner.actor(td)["action"]
    assert action.shape == env.action_spec.shape
    assert env.action_spec.is_in(action)
    has_bn = any(isinstance(m, BatchNorm) for m in trainer.learner.actor.modules())
    assert has_bn == (experiment == "paper")
    has_ln = any(isinstance(m, torch.nn.LayerNorm) for m in [*trainer.learner.actor.modules(),
                                                                *trainer.learner.critic.modules()])
    assert has_ln == (experiment in ("modern_ln", "modern_plus"))
    reward_range = trainer.run_state.config["reward_range"]  # the task's own, as the run recorded it
    bounded = experiment == "modern_plus" and reward_range is not None
    expected = pytest.approx([r / (1 - 0.99) for r in reward_range]) if bounded else None
    bounds = getattr(trainer.learner.loss.value_estimator, "target_bounds", None)
    assert (None if bounds is None else list(bounds)) == expected
    assert trainer.buffer.batch_size == {"paper": 64, "td3": 100}.get(experiment, 256)
    assert trainer.learner.actor_delay == (2 if experiment == "td3" else 1)


def test_modern_preset_values():
    cfg = compose_config(["+task=cartpole_swingup", "experiment=modern"])
    assert list(cfg.network.hidden_sizes) == [256, 256] and cfg.network.batch_norm is False
    assert cfg.target_update.tau == 0.005 and cfg.optim.actor.lr == cfg.optim.critic.lr == 3e-4
    assert cfg.exploration._target_.endswith("AdditiveGaussianModule") and cfg.exploration.std == 0.1


def test_modern_ln_preset_is_modern_with_layer_norm():
    modern = compose_config(["+task=cartpole_swingup", "experiment=modern"])
    layer_norm = compose_config(["+task=cartpole_swingup", "experiment=modern_ln"])
    assert layer_norm.network.layer_norm is True and modern.network.layer_norm is False
    for key in ("network", "optim", "exploration", "buffer", "target_update", "loss"):
        a, b = (OmegaConf.to_container(c[key]) for c in (modern, layer_norm))
        a.pop("layer_norm", None), b.pop("layer_norm", None)
        assert a == b, key  # nothing else differs from the modern preset


def test_modern_plus_preset_is_modern_ln_with_bounded_targets_and_decaying_learning_rates():
    # The benchmark's modern_plus figures were measured with exactly these overrides on modern_ln.
    plus = OmegaConf.to_container(compose_config(["+task=cartpole_swingup", "experiment=modern_plus"]),
                                  resolve=True)
    by_hand = OmegaConf.to_container(compose_config(["+task=cartpole_swingup", "experiment=modern_ln",
                                                     "loss.reward_bounds=[0,1]", "optim.final_lr_scale=0"]),
                                     resolve=True)
    assert plus == by_hand


def test_paper_preset_values():
    cfg = compose_config(["+task=cartpole_swingup"])
    assert list(cfg.network.hidden_sizes) == [400, 300] and cfg.network.batch_norm is True
    assert cfg.target_update.tau == 0.001 and cfg.loss.gamma == 0.99
    assert cfg.optim.actor.lr == 1e-4 and cfg.optim.critic.lr == 1e-3
    assert cfg.optim.critic.weight_decay == 1e-2 and cfg.optim.actor.weight_decay == 0.0
    assert cfg.buffer.batch_size == 64 and cfg.buffer.storage.max_size == 1_000_000
    assert (cfg.exploration.theta, cfg.exploration.sigma) == (0.15, 0.2)


def test_task_files_set_the_env_and_budget():
    cfg = compose_config(["+task=walker_walk"])
    assert (cfg.env.domain, cfg.env.task, cfg.task_name) == ("walker", "walk", "walker_walk")
    gym = compose_config(["+task=halfcheetah"])
    assert gym.env.env_name == "HalfCheetah-v5" and gym.env._target_.endswith("make_gym_env")


def test_component_fields_are_overridable():
    cfg = compose_config(["+task=cartpole_swingup", "exploration.sigma=0.3", "buffer.batch_size=256",
                          "network.hidden_sizes=[256,256]"])
    assert cfg.exploration.sigma == 0.3 and cfg.buffer.batch_size == 256
    assert list(cfg.network.actor.hidden_sizes) == [256, 256]  # interpolated into both networks


@pytest.mark.parametrize("override, key", [("total_frame=10", "total_frame"),
                                           ("exploration.sigmaa=0.3", "sigmaa"),
                                           ("seed=abc", "seed")])
def test_typos_fail_at_composition_naming_the_key(override, key):
    with pytest.raises((ConfigCompositionException, ConfigKeyError)) as info:
        compose_config(["+task=cartpole_swingup", override])
    assert key in str(info.value) + str(info.value.__cause__)


@pytest.mark.parametrize("override, words", [
    ("target_update.tau=1.5", "target_update.tau"), ("target_update.tau=0", "target_update.tau"),
    ("loss.gamma=1.2", "loss.gamma"), ("optim.critic.lr=0", "optim.critic.lr"),
    ("optim.actor.lr=-1e-4", "optim.actor.lr"), ("buffer.batch_size=2000000", "buffer.batch_size"),
    ("total_frames=0", "total_frames"), ("threads=0", "threads"), ("threads=two", "threads"),
    ("threads=1.5", "threads"),
])
def test_impossible_values_are_refused(override, words):
    cfg = compose_config(["+task=cartpole_swingup", override])
    with pytest.raises(ConfigError, match=words.replace(".", r"\.")):
        validate(cfg)


def test_user_components_replace_ours_from_overrides(tmp_path):
    conf = tmp_path / "user_conf" / "exploration"
    conf.mkdir(parents=True)
    (conf / "constant.yaml").write_text("_target_: tests.components.ConstantNoise\n_partial_: true\noffset: 0.25\n")
    trainer = build(tmp_path, "network.actor._target_=tests.components.make_linear_actor",
                    f"hydra.searchpath=[file://{tmp_path / 'user_conf'}]", "exploration=constant",
                    "init_random_frames=0", "collector.frames_per_batch=20")
    assert type(trainer.exploration).__name__ == "ConstantNoise"
    assert type(trainer.learner.actor).__name__ == "_Seq"
    batch = next(iter(trainer.collector))
    with torch.no_grad():
        mu = trainer.learner.actor(batch.select("observation").clone())["action"]
    assert torch.allclose(batch["action"], (mu + 0.25).clamp(-1, 1), atol=1e-6)
    trainer.exploration.step(20)
    assert trainer.exploration.frames == 20
    metrics = trainer.learner.update(fill(trainer))  # the loss and optimisers work with the user's actor
    assert set(metrics) >= {"loss/critic", "loss/actor"}


def test_the_policy_and_n_step_nodes_take_components_of_ones_own(tmp_path):
    trainer = build(tmp_path, "policy._target_=tests.components.NoiseRecordingPolicy", "init_random_frames=0",
                    "collector.frames_per_batch=20", "n_steps=3", "n_step_returns._target_=torchrl.envs.MultiStepTransform")
    batch = next(iter(trainer.collector))  # what the collector ran was the user's policy
    with torch.no_grad():
        mean = trainer.learner.actor(batch.select("observation").clone())["action"]
    assert batch["noise"].abs().sum() > 0
    assert torch.allclose(batch["action"] - batch["noise"], mean, atol=1e-6)
    assert type(trainer.buffer.transform[-1]).__name__ == "MultiStepTransform"  # TorchRL's own, not ours


def test_missing_task_is_reported():
    cfg = compose_config([])
    with pytest.raises(ConfigError, match="available tasks: .*cartpole_swingup"):
        validate(cfg)


def test_memmap_buffer_stores_transitions_on_disk_in_the_run_directory(tmp_path):
    trainer = build(tmp_path, "buffer=memmap")
    batch = fill(trainer, 100)
    assert batch.batch_size == (64,)
    files = list((tmp_path / "run" / "replay_buffer").rglob("*.memmap"))
    assert files and sum(f.stat().st_size for f in files) > 0


def test_threads_auto_gives_a_run_alone_every_core_and_a_count_stays_as_set(monkeypatch):
    """threads=auto (the default) puts every core this process may use to work, up to AUTO_THREADS_MAX, less
    those a distributed collector's workers take, or follows OMP_NUM_THREADS where that is set; a count is used
    as given. (Each job of a sweep gets one: tests/test_cli.py's sweep test.)"""
    cores = len(os.sched_getaffinity(0))
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert torch_threads("auto") == 3 and torch_threads(2) == 2  # a count the user gives still wins
    for ignored in ("0", "many"):  # values torch ignores too
        monkeypatch.setenv("OMP_NUM_THREADS", ignored)
        assert torch_threads("auto") == min(cores, AUTO_THREADS_MAX)
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert compose_config(["+task=cartpole_swingup"]).threads == "auto"
    assert torch_threads("auto") == min(cores, AUTO_THREADS_MAX)
    assert torch_threads("auto", other_processes=cores) == 1  # never fewer than one
    assert torch_threads(3) == 3
    with pytest.raises(ConfigError, match="threads must be a positive number of torch threads or auto, got 0"):
        torch_threads(0)
