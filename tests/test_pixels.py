"""Learning from pixels: the observation pipeline, the frame-once replay storage, the pixel networks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.data import TensorDictReplayBuffer

from ddpg_trl.augment import RandomShift
from ddpg_trl.frame_storage import (
    FrameStackMemmapStorage,
    FrameStackSampler,
    FrameStackStorage,
)
from ddpg_trl.metrics import read_metrics
from ddpg_trl.networks import make_pixel_actor, make_pixel_critic
from ddpg_trl.pixel_env import make_dmcontrol_pixel_env
from ddpg_trl.replay_journal import ReplayJournal
from ddpg_trl.config import ConfigError, validate
from tests.conftest import REPO, TINY, compose_config, fill, run_module

FRAME_BYTES = 64 * 64 * 3


@pytest.fixture(scope="module")
def rollouts():
    """Random-action rollouts over several short episodes, in both stacking modes."""
    out = {}
    for mode, repeat in (("paper", 3), ("agent", 2)):
        env = make_dmcontrol_pixel_env("cartpole", "swingup", stack_mode=mode, action_repeat=repeat, seed=0,
                                       max_episode_steps=9)
        out[mode] = env.rollout(40, break_when_any_done=False)
    return out


# -- observation pipeline -------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["paper", "agent"])
def test_pixel_observations_are_nine_channel_float_frames_in_unit_range(rollouts, mode):
    pixels = rollouts[mode]["pixels"]
    assert pixels.shape == (40, 9, 64, 64) and pixels.dtype == torch.float32
    assert 0 <= pixels.min() and pixels.max() <= 1 and pixels.std() > 0.05
    # uint8 renderings scaled by 1/255: every value is k/255
    assert torch.equal((pixels * 255).round() / 255, pixels)


def test_paper_mode_stacks_the_renderings_made_inside_one_repeated_action():
    env = make_dmcontrol_pixel_env("cartpole", "swingup", stack_mode="paper", action_repeat=3, seed=0)
    td = env.reset()
    assert torch.equal(td["pixels"][:3], td["pixels"][6:])  # a reset repeats its one rendering
    physics = env.base_env._env.physics
    for _ in range(30):  # build up speed, so that the three sub-step renderings differ
        td = env.step(td.set("action", torch.ones(1)))["next"]
    newest = torch.as_tensor(physics.render(height=64, width=64, camera_id=0).copy()).permute(2, 0, 1) / 255
    assert torch.equal(td["pixels"][6:], newest)  # the last channels are the rendering after the last sub-step
    renderer = env.base_env._env.renderer  # the env's own renderer draws the same frame again
    renderer.update_scene(physics.data.ptr, camera=0)
    assert torch.equal(torch.as_tensor(renderer.render()).permute(2, 0, 1) / 255, newest)
    assert (td["pixels"][:3] - td["pixels"][6:]).abs().mean() > 1e-3  # earlier channels: earlier sub-steps


def test_agent_mode_stacks_the_last_agent_observations(rollouts):
    td = rollouts["agent"]
    pixels, nxt, first = td["pixels"], td["next", "pixels"], td["is_init"].squeeze(-1)
    assert torch.equal(nxt[:-1][~first[1:]], pixels[1:][~first[1:]])
    continuing = ~first[1:]
    assert torch.equal(pixels[1:][continuing][:, :6], pixels[:-1][continuing][:, 3:])  # shifted by one frame
    starts = pixels[first]
    assert len(starts) >= 4 and torch.equal(starts[:, :3], starts[:, 6:])  # reset: its frame, repeated


def test_pixels_state_keeps_features_and_grayscale_and_resize_change_shapes():
    env = make_dmcontrol_pixel_env("cartpole", "swingup", state=True, grayscale=True, stack_mode="agent",
                                   action_repeat=2, size=32, render_size=48, seed=0)
    td = env.rollout(3)
    assert td["pixels"].shape == (3, 3, 32, 32)  # three 1-channel frames, resized to 32
    assert td["observation"].shape == (3, 5) and td["observation"].dtype == torch.float32


def test_paper_mode_refuses_a_stack_other_than_the_repeat():
    with pytest.raises(ValueError, match="frame_stack .4. must equal env.action_repeat .3."):
        make_dmcontrol_pixel_env("cartpole", "swingup", stack_mode="paper", action_repeat=3, frame_stack=4)


# -- the frame-once storage -----------------------------------------------------------------------------

def _buffer(mode: str, max_size: int = 1000, storage_cls=FrameStackStorage, **kwargs) -> TensorDictReplayBuffer:
    storage = storage_cls(max_size, frame_stack=3, stack_mode=mode, **kwargs)
    return TensorDictReplayBuffer(storage=storage, sampler=FrameStackSampler(), batch_size=16)


@pytest.mark.parametrize("mode", ["paper", "agent"])
def test_stacks_rebuilt_from_the_storage_equal_the_env_stacks_across_episodes(rollouts, mode):
    td = rollouts[mode]
    buffer = _buffer(mode)
    for part in (td[:7], td[7:25], td[25:]):  # batches that start mid-episode, as the collector's do
        buffer.extend(part)
    stored = buffer.storage.get(torch.arange(len(td)))
    assert torch.equal(stored["pixels"], td["pixels"])
    assert torch.equal(stored["next", "pixels"], td["next", "pixels"])
    assert torch.equal(stored["action"], td["action"]) and torch.equal(stored["next", "reward"], td["next", "reward"])


def test_storage_stays_exact_after_the_ring_wraps_and_never_samples_overwritten_frames(rollouts):
    td = rollouts["agent"]
    buffer = _buffer("agent", max_size=16, frame_capacity=20)
    for part in td.split(5):
        buffer.extend(part)
    positions = torch.arange(len(td) - 16, len(td))
    valid = buffer.storage.valid(positions % 16)
    assert valid.any() and not valid.all()  # 20 frames cannot hold every stack of 16 transitions
    stored = buffer.storage.get(positions[valid] % 16)
    assert torch.equal(stored["pixels"], td["pixels"][positions[valid]])
    for _ in range(20):
        index = buffer.sampler.sample(buffer.storage, 16)[0]
        assert buffer.storage.valid(index).all()


def test_agent_mode_stores_about_one_uint8_frame_per_transition(rollouts):
    buffer = _buffer("agent", max_size=1000)
    buffer.extend(rollouts["agent"])
    per_transition = buffer.storage.bytes_allocated() / 1000
    naive = 2 * 9 * 64 * 64 * 4  # obs and next obs stacks, float32
    assert per_transition <= 1.1 * FRAME_BYTES and per_transition < naive / 20


def test_memmap_storage_matches_and_journal_restores_exactly(rollouts, tmp_path):
    td = rollouts["paper"]
    buffer = _buffer("paper", storage_cls=FrameStackMemmapStorage, scratch_dir=str(tmp_path / "a"))
    journal = ReplayJournal(tmp_path / "journal")
    buffer.extend(td[:13])
    journal.save(buffer)
    buffer.extend(td[13:])
    journal.save(buffer)
    restored = _buffer("paper", storage_cls=FrameStackMemmapStorage, scratch_dir=str(tmp_path / "b"))
    journal.restore(restored, written=len(td))
    assert len(restored) == len(td) and restored.write_count == len(td)
    expected, got = buffer.storage.get(torch.arange(len(td))), restored.storage.get(torch.arange(len(td)))
    assert torch.equal(got["pixels"], td["pixels"]) and torch.equal(got["next", "pixels"], expected["next", "pixels"])
    chunk_bytes = sum(p.stat().st_size for p in (tmp_path / "journal").glob("*.pt"))
    assert chunk_bytes < 1.5 * 3 * FRAME_BYTES * len(td)  # compact: the new frames, not rebuilt stacks


def test_random_shift_crops_a_padded_copy_and_shifts_obs_and_next_independently():
    images = torch.rand(64, 3, 16, 16)
    batch = TensorDict({"pixels": images, ("next", "pixels"): images.clone()}, batch_size=[64])
    out = RandomShift(pad=2)(batch.clone())
    padded = torch.nn.functional.pad(images, (2, 2, 2, 2), mode="replicate")
    crops = [[torch.equal(padded[i, :, y:y + 16, x:x + 16], out["pixels"][i]) for y in range(5) for x in range(5)]
             for i in range(4)]
    assert all(any(c) for c in crops)
    assert not torch.equal(out["pixels"], out["next", "pixels"])
    assert torch.equal(batch["pixels"], images)  # what the buffer stores is left alone


# -- networks -------------------------------------------------------------------------------------------

def test_pixel_networks_act_within_bounds_and_use_the_features(rollouts):
    env = make_dmcontrol_pixel_env("cartpole", "swingup", state=True, seed=0)
    actor = make_pixel_actor(observation_spec=env.observation_spec, action_spec=env.action_spec).eval()
    critic = make_pixel_critic(observation_spec=env.observation_spec, action_spec=env.action_spec).eval()
    assert actor.module[0].in_keys == ["pixels", "observation"]
    td = env.rollout(4, policy=actor)
    assert td["action"].abs().max() <= 1
    q = critic(td.clone())["state_action_value"]
    moved = td.clone()
    moved["observation"] = moved["observation"] + 1
    assert q.shape == (4, 1) and not torch.allclose(critic(moved)["state_action_value"], q)
    final = critic.module.head.joint_layers[-1]
    assert final.weight.abs().max() <= 3e-4  # the paper's pixel output init


# -- end to end -----------------------------------------------------------------------------------------

PIXEL_TINY = [*TINY, "env.max_episode_steps=50", "buffer.storage.max_size=1000", "network.hidden_sizes=[32,32]"]


@pytest.mark.parametrize("extra", [["obs=pixels_state"], ["experiment=modern_plus", "obs=pixels", "network.hidden_sizes=[32,32]",
                                                          "network.channels=[8,8,8,8]"]])
def test_a_tiny_pixel_run_trains_evaluates_and_checkpoints(tmp_path, extra):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", *PIXEL_TINY, *extra, "logger=none",
                      f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = read_metrics(run_dir)
    assert metrics[-1]["frames"] == 300 and "eval/return_mean" in metrics[-1]
    assert any("loss/critic" in row for row in metrics)
    assert (run_dir / "checkpoints").is_dir()


def test_a_pixel_env_from_outside_the_package_passes_the_start_up_checks_and_trains(tmp_path):
    run_dir = tmp_path / "run"
    proc = run_module("ddpg_trl.train", "+task=cartpole_swingup", "obs=pixels",
                      "env._target_=tests.components.make_gray_pixel_env", *PIXEL_TINY, f"hydra.run.dir={run_dir}",
                      cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert read_metrics(run_dir)[-1]["frames"] == 300
    undeclared = run_module("ddpg_trl.train", "+task=cartpole_swingup", "obs=pixels",
                            "env._target_=tests.components.make_undeclared_pixel_env", *PIXEL_TINY, cwd=tmp_path)
    assert undeclared.returncode != 0 and "declares it with ddpg_trl.pixel_env.pixel_observations" in undeclared.stderr


@pytest.mark.parametrize("overrides, message", [
    (["+task=pendulum", "obs=pixels"], "need an env that renders pixels; pendulum's env"),
    (["+task=cartpole_swingup", "network=conv"], "need an env that renders pixels; cartpole_swingup's env"),
])
def test_impossible_pixel_settings_are_refused(tmp_path, overrides, message):
    proc = run_module("ddpg_trl.train", *overrides, *TINY, cwd=tmp_path)
    assert proc.returncode != 0 and message in proc.stderr and "Traceback" not in proc.stderr


def test_a_sigterm_pixel_run_resumes_to_the_same_metrics(tmp_path):
    args = ["+task=cartpole_swingup", "obs=pixels", "total_frames=400", "init_random_frames=100",
            "eval_every=200", "eval_episodes=1", "checkpoint_every=200", "env.max_episode_steps=60",
            "progress=false", "buffer.batch_size=8",
            "trainer.log_every=100", "network.hidden_sizes=[16,16]", "network.channels=[8,8,8]", "logger=none",
            "buffer.storage.max_size=1000"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}

    def start(run_dir):
        return subprocess.Popen([sys.executable, "-m", "ddpg_trl.train", *args, f"hydra.run.dir={run_dir}"],
                                cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    full = start(tmp_path / "full")
    assert full.wait(600) == 0, full.communicate()[1][-3000:]
    run_dir = tmp_path / "cut"
    proc = start(run_dir)
    deadline = time.monotonic() + 300
    while not ((run_dir / "metrics.jsonl").is_file() and read_metrics(run_dir) and
               read_metrics(run_dir)[-1]["frames"] >= 300):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1][-3000:]
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(120) == 128 + signal.SIGTERM
    resumed = run_module("ddpg_trl.train", f"resume={run_dir}", cwd=tmp_path, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]

    def comparable(d):
        return [{k: v for k, v in row.items() if k != "time/fps"} for row in read_metrics(d)]

    assert comparable(run_dir) == comparable(tmp_path / "full")


EXPERIMENTS = ["paper", "modern", "modern_ln", "modern_plus", "td3"]


@pytest.mark.parametrize("obs", ["pixels", "pixels_state"])
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_composes_with_pixel_observations(tmp_path, experiment, obs):
    """obs picks the observation, experiment the hyperparameters: each pair composes and passes the
    start-up checks, and the experiment's state values and its pixel values both arrive."""
    cfg = compose_config(["+task=cheetah_run", f"experiment={experiment}", f"obs={obs}"], run_dir=tmp_path)
    validate(cfg)
    state = compose_config(["+task=cheetah_run", f"experiment={experiment}"], run_dir=tmp_path)
    assert cfg.env._target_.endswith("make_dmcontrol_pixel_env") and cfg.env.state is (obs == "pixels_state")
    assert cfg.network.actor._target_.endswith("make_pixel_actor") and cfg.trainer.sample_ahead == 1
    modern = experiment.startswith("modern")
    # DrQ-v2's conventions for the modern family; the paper's 64x64, repeat 3, batch 16 for the paper's
    assert (cfg.env.size, cfg.env.action_repeat, cfg.env.stack_mode) == ((84, 4, "agent") if modern else
                                                                          (64, 3, "paper"))
    assert list(cfg.network.hidden_sizes) == ([1024, 1024] if modern else list(state.network.hidden_sizes)
                                              if experiment == "td3" else [200, 200])
    assert cfg.buffer.batch_size == {"paper": 16, "td3": 100}.get(experiment, 256)
    assert (cfg.buffer.get("transform") is not None) is modern  # random shifts
    # what the experiment sets from states and does not change for pixels stays
    assert cfg.loss._target_ == state.loss._target_ and cfg.exploration._target_ == state.exploration._target_
    assert cfg.network.layer_norm is (experiment in ("modern_ln", "modern_plus"))
    bounds = OmegaConf.select(cfg, "loss.reward_bounds")  # per agent step: k repeated rewards of [0, 1]
    assert bounds == ([0.0, float(cfg.env.action_repeat)] if experiment == "modern_plus" else None)
    assert cfg.optim.final_lr_scale == state.optim.final_lr_scale


def test_layer_norm_reaches_the_pixel_heads():
    env = make_dmcontrol_pixel_env("cartpole", "swingup", size=32)
    kwargs = dict(observation_spec=env.observation_spec, action_spec=env.action_spec, channels=(8, 8),
                  strides=(2, 2), hidden_sizes=(16, 16), batch_norm=False)
    for make in (make_pixel_actor, make_pixel_critic):
        norms = [m for m in make(**kwargs, layer_norm=True).modules() if isinstance(m, torch.nn.LayerNorm)]
        assert [m.normalized_shape for m in norms] == [(16,), (16,)], make.__name__
        assert not any(isinstance(m, torch.nn.LayerNorm) for m in make(**kwargs).modules())
    env.close()



def test_pixel_runs_record_videos_at_the_observation_size(tmp_path):
    from ddpg_trl.video import frame_recorder

    env = make_dmcontrol_pixel_env("cartpole", "swingup", seed=0)
    frames = []
    env.rollout(3, callback=frame_recorder(env, frames, size=128))
    assert len(frames) >= 2 and frames[0].shape == (64, 64, 3) and frames[0].std() > 0


def test_a_shared_encoder_is_the_critics_and_only_the_critic_loss_trains_it(tmp_path):
    from tests.conftest import build

    trainer = build(tmp_path, "obs=pixels", "network.shared_encoder=true", "network.hidden_sizes=[16,16]",
                    "network.channels=[8,8,8]", "buffer.storage.max_size=100")
    actor, critic = trainer.learner.actor, trainer.learner.critic
    encoder = critic.module.encoder
    assert not {id(p) for p in encoder.parameters()} & {id(p) for p in actor.parameters()}
    assert not any("encoder" in k for k in actor.state_dict())
    td = trainer.evaluator.env.rollout(3, policy=actor)
    batch = td.clone()
    with torch.no_grad():
        before = actor(batch.clone())["action"]
        encoder.conv[0].weight.mul_(-1)  # the actor sees the critic's encoder change
    assert not torch.equal(actor(batch.clone())["action"], before)
    out = trainer.learner.loss(td.clone())
    out["loss_actor"].backward(retain_graph=True)
    assert all(p.grad is None or not p.grad.any() for p in encoder.parameters())
    out["loss_value"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())


def test_a_shared_encoder_works_with_pixel_networks_of_ones_own(tmp_path):
    from tests.conftest import build

    nets = ["network.actor._target_=tests.components.make_tiny_pixel_actor",
            "network.critic._target_=tests.components.make_tiny_pixel_critic"]
    trainer = build(tmp_path, "obs=pixels", *nets, "network.shared_encoder=true", "buffer.storage.max_size=100")
    actor, critic = trainer.learner.actor, trainer.learner.critic
    assert type(actor.module[0].module.encoder).__name__ == "SharedEncoder"
    assert not {id(p) for p in critic.module.encoder.parameters()} & {id(p) for p in actor.parameters()}
    td = trainer.evaluator.env.reset()
    with torch.no_grad():
        before = actor(td.clone())["action"]
        critic.module.encoder[0].weight.mul_(-1)  # the actor reads the critic's encoder
    assert not torch.equal(actor(td.clone())["action"], before)
    assert trainer.learner.update(fill(trainer))["loss/critic"] >= 0  # trains
    # the same networks on a state env: refused at start-up, by their declaration
    cfg = compose_config(["+task=cartpole_swingup", *nets], run_dir=tmp_path / "state")
    with pytest.raises(ConfigError, match="need an env that renders pixels"):
        validate(cfg)
