"""DQN: the TD target, the replay buffer, the exploration schedule, the update, and runs."""

import argparse

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import read_json, read_rows, run_script

import common
import dqn


def test_td_targets_bootstrap_unless_terminal():
    rewards = torch.tensor([1.0, 1.0, 0.5])
    next_q = torch.tensor([[1.0, 3.0], [2.0, 5.0], [-1.0, -2.0]])
    terminated = torch.tensor([0.0, 1.0, 0.0])
    # by hand, gamma = 0.9: 1 + 0.9 * 3 = 3.7; terminal: 1; 0.5 + 0.9 * max(-1, -2) = -0.4
    expected = torch.tensor([3.7, 1.0, -0.4])
    torch.testing.assert_close(dqn.td_targets(rewards, next_q, terminated, 0.9), expected)


def short_cartpole(max_steps: int) -> str:
    """CartPole with a time limit of ``max_steps``, registered under a new id."""
    env_id = f"CartPoleLimit{max_steps}-v1"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point="gymnasium.envs.classic_control:CartPoleEnv",
                     max_episode_steps=max_steps)
    return env_id


@pytest.mark.parametrize("max_steps", [500, 9])
def test_the_loop_stores_termination_not_truncation(tmp_path, monkeypatch, max_steps):
    """Episodes that hit the time limit must be stored as not terminal (they bootstrap)."""
    stored, ends = [], []
    original_add, original_step = dqn.ReplayBuffer.add, common.Run.step

    def add(self, obs, action, reward, next_obs, terminated):
        stored.append(terminated)
        original_add(self, obs, action, reward, next_obs, terminated)

    def step(self, action):
        result = original_step(self, action)
        ends.append(result[2:])  # (terminated, truncated)
        return result

    monkeypatch.setattr(dqn.ReplayBuffer, "add", add)
    monkeypatch.setattr(common.Run, "step", step)
    args = dqn.parser().parse_args(["--env-id", short_cartpole(max_steps), "--total-steps", "600",
                                    "--learning-starts", "100", "--results-dir", str(tmp_path)])
    job = common.Job(dqn.variant(args), dqn.train, args, 0)
    assert common.execute(job, lambda: False, lambda steps, returns: None) == ("completed", None)
    assert stored == [terminated for terminated, _ in ends]
    truncations = sum(truncated for _, truncated in ends)
    terminations = sum(terminated for terminated, _ in ends)
    if max_steps == 9:  # a random start rarely falls within 9 steps: most episodes are cut short
        assert truncations > 20
    else:
        assert truncations == 0 and terminations > 20


def filled_buffer(capacity: int, n: int) -> dqn.ReplayBuffer:
    """Transition i has obs (i, i), action i % 2, reward i, next_obs (i + 1, i + 1), terminal every 3rd."""
    buffer = dqn.ReplayBuffer(capacity, obs_dim=2)
    for i in range(n):
        buffer.add(np.full(2, i, np.float32), i % 2, float(i), np.full(2, i + 1, np.float32), i % 3 == 2)
    return buffer


def test_replay_buffer_keeps_the_last_capacity_transitions():
    buffer = filled_buffer(capacity=3, n=5)  # 0 1 2 3 4: 0 and 1 overwritten by 3 and 4
    assert buffer.size == 3
    assert sorted(buffer.rewards.tolist()) == [2.0, 3.0, 4.0]
    obs, actions, rewards, next_obs, terminated = buffer.newest(3)
    assert rewards.tolist() == [2.0, 3.0, 4.0]  # oldest first, across the wrap-around
    assert obs[:, 0].tolist() == [2.0, 3.0, 4.0] and next_obs[:, 0].tolist() == [3.0, 4.0, 5.0]
    assert actions.tolist() == [0, 1, 0] and terminated.tolist() == [1.0, 0.0, 0.0]
    assert buffer.newest(2)[2].tolist() == [3.0, 4.0]
    assert obs.dtype == torch.float32 and actions.dtype == torch.int64


def test_replay_buffer_samples_only_what_is_stored():
    buffer = filled_buffer(capacity=10, n=2)
    rewards = buffer.sample(1000, np.random.default_rng(0))[2]
    assert set(rewards.tolist()) == {0.0, 1.0}


def test_replay_buffer_samples_uniformly():
    buffer = filled_buffer(capacity=4, n=6)  # holds rewards 2, 3, 4, 5
    draws = 40_000
    rewards = buffer.sample(draws, np.random.default_rng(1))[2].numpy()
    counts = np.array([(rewards == r).sum() for r in (2.0, 3.0, 4.0, 5.0)])
    assert counts.sum() == draws
    # chi-square with 3 degrees of freedom: 16.3 is its 99.9% quantile
    chi2 = ((counts - draws / 4) ** 2 / (draws / 4)).sum()
    assert chi2 < 16.3, counts


def test_replay_buffer_sampling_follows_the_seed_and_the_state_round_trips():
    buffer = filled_buffer(capacity=8, n=11)
    first = buffer.sample(64, np.random.default_rng(7))
    again = buffer.sample(64, np.random.default_rng(7))
    other = buffer.sample(64, np.random.default_rng(8))
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert not torch.equal(first[2], other[2])
    copy = dqn.ReplayBuffer(8, obs_dim=2)
    copy.load_state_dict(buffer.state_dict())
    assert (copy.size, copy.next) == (buffer.size, buffer.next)
    assert all(torch.equal(a, b) for a, b in zip(copy.newest(8), buffer.newest(8), strict=True))


def test_epsilon_decays_linearly_then_stays():
    args = argparse.Namespace(start_e=1.0, end_e=0.1, exploration_fraction=0.5, total_steps=1000)
    assert [dqn.epsilon(s, args) for s in (0, 250, 500, 900)] == pytest.approx([1.0, 0.55, 0.1, 0.1])


@pytest.mark.parametrize("with_target_network", [True, False])
def test_the_td_target_carries_no_gradient(with_target_network):
    torch.manual_seed(0)
    q = common.mlp([4, 16, 2])
    target = common.mlp([4, 16, 2]) if with_target_network else q
    buffer = dqn.ReplayBuffer(32, obs_dim=4)
    rng = np.random.default_rng(0)
    for i in range(32):
        buffer.add(rng.normal(size=4), i % 2, 1.0, rng.normal(size=4), i % 5 == 0)
    batch = buffer.newest(32)
    obs, actions, rewards, next_obs, terminated = batch
    dqn.q_loss(q, target, batch, 0.99).backward()
    grads = [p.grad.clone() for p in q.parameters()]
    # The same loss with the target computed apart, as plain numbers
    q.zero_grad()
    y = (rewards + 0.99 * (1 - terminated) * target(next_obs).max(dim=1).values).detach()
    q_taken = q(obs)[torch.arange(32), actions]
    ((q_taken - y) ** 2).mean().backward()
    for got, want in zip(grads, (p.grad for p in q.parameters()), strict=True):
        torch.testing.assert_close(got, want)


VARIANTS = {
    "dqn_naive": ["--no-replay", "--no-target-network"],
    "dqn_replay": ["--replay", "--no-target-network"],
    "dqn_target": ["--no-replay", "--target-network"],
    "dqn_replay_target": [],  # the default
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_smoke_run_of_each_variant(tmp_path, variant):
    result = run_script("dqn.py", "--total-steps", "2000", "--learning-starts", "500", "--runs", "1",
                        "--results-dir", str(tmp_path), "--quiet", *VARIANTS[variant])
    assert result.returncode == 0, result.stderr
    folder = tmp_path / "CartPole-v1" / variant
    rows = read_rows(folder / "seed_42.csv")
    assert list(rows[0]) == ["episode", "env_steps", "return", "length", "q_loss", "epsilon", "wall_seconds"]
    lengths = np.array([int(r["length"]) for r in rows])
    assert [int(r["env_steps"]) for r in rows] == list(np.cumsum(lengths))
    assert int(rows[-1]["env_steps"]) >= 2000 > int(rows[-2]["env_steps"])
    # a loss exactly in the episodes that took a step past 500 divisible by --train-freq 10
    updated = [any(s > 500 and s % 10 == 0 for s in range(int(r["env_steps"]) - int(r["length"]) + 1,
                                                         int(r["env_steps"]) + 1)) for r in rows]
    assert [r["q_loss"] != "" for r in rows] == updated
    assert 0 < sum(updated) < len(rows)
    epsilons = [float(r["epsilon"]) for r in rows]
    assert epsilons == sorted(epsilons, reverse=True) and epsilons[-1] == pytest.approx(0.05)
    info = read_json(folder / "seed_42.json")
    assert info["status"] == "completed" and info["algorithm"] == variant
    assert info["config"]["replay"] == ("replay" in variant)
    assert info["config"]["target_network"] == variant.endswith("target")


def test_dqn_with_replay_and_target_network_learns_clearly_above_random(tmp_path):
    """A random policy lasts about 22 steps on CartPole; this short run reaches far more."""
    result = run_script("dqn.py", "--total-steps", "30000", "--learning-starts", "1000",
                        "--train-freq", "4", "--exploration-fraction", "0.3", "--lr", "1e-3",
                        "--runs", "1", "--results-dir", str(tmp_path), "--quiet")
    assert result.returncode == 0, result.stderr
    returns = [float(r["return"]) for r in read_rows(tmp_path / "CartPole-v1/dqn_replay_target/seed_42.csv")]
    assert np.mean(returns[-20:]) > 100
