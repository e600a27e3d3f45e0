"""Q-estimate calibration: the critic's Q(s_t, a_t) beside the discounted return observed from s_t."""

import json

import torch

from ddpg_trl.evaluation import q_calibration, run_test_episodes
from tests.conftest import build


def test_observed_returns_are_discounted_rewards_to_go_and_q_is_the_critic(tmp_path):
    trainer = build(tmp_path, task="pendulum")
    rollouts = run_test_episodes(trainer.evaluator.env, trainer.learner.actor, episodes=2)
    q, observed = q_calibration(rollouts, trainer.learner.critic, gamma=0.9)
    rewards = rollouts[0]["next", "reward"].flatten()
    assert len(q) == len(observed) == sum(r.numel() for r in rollouts)
    for t in (0, 57, len(rewards) - 1):
        expected = sum(0.9 ** k * rewards[t + k].item() for k in range(len(rewards) - t))
        assert abs(observed[t].item() - expected) < 1e-3
    with torch.no_grad():
        direct = trainer.learner.critic.eval()(rollouts[1].select("observation", "action"))["state_action_value"]
    assert torch.allclose(q[len(rewards):], direct.flatten())


def test_every_evaluation_records_the_calibration(tmp_path):
    trainer = build(tmp_path, "total_frames=400", "init_random_frames=100", "eval_every=200", "eval_episodes=2",
                    "checkpoint_every=1000", "buffer.batch_size=16", task="pendulum")
    trainer.train()
    rows = [json.loads(line) for line in (tmp_path / "run" / "q_calibration.jsonl").read_text().splitlines()]
    assert [r["frames"] for r in rows] == [0, 200, 400]
    assert all(len(r["q"]) == len(r["return"]) == 400 for r in rows)  # 2 episodes of 200 steps
    assert rows[-1]["q"] != rows[0]["q"]  # the critic learned something in between
