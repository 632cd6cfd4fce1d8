"""The NumPy sampling path against torch, and episode collection."""

import gymnasium as gym
import numpy as np
import torch

from common import FastPolicy, collect_episode, policy_network


def test_fast_policy_logits_equal_torch_and_follow_updates():
    torch.manual_seed(0)
    policy = policy_network(4, 3, 16)
    fast = FastPolicy(policy)
    obs = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
    for _ in range(2):  # before and after an optimiser step: the arrays are views, not copies
        with torch.no_grad():
            expected = policy(torch.from_numpy(obs)).numpy()
        np.testing.assert_allclose(np.stack([fast.outputs(o) for o in obs]), expected, rtol=1e-5, atol=1e-6)
        optimizer = torch.optim.Adam(policy.parameters(), lr=0.1)
        policy(torch.from_numpy(obs)).sum().backward()
        optimizer.step()


def test_gumbel_max_samples_the_softmax_distribution():
    torch.manual_seed(1)
    policy = policy_network(4, 3, 8)
    fast = FastPolicy(policy)
    obs = np.array([0.1, -0.2, 0.3, 0.05], dtype=np.float32)
    with torch.no_grad():
        probs = torch.softmax(policy(torch.from_numpy(obs)), -1).numpy()
    n = 60_000
    noise = np.random.default_rng(2).gumbel(size=(n, 3)).astype(np.float32)
    counts = np.bincount([fast.act(obs, g) for g in noise], minlength=3)
    sigma = np.sqrt(n * probs * (1 - probs))
    assert np.all(np.abs(counts - n * probs) < 4 * sigma), (counts, n * probs)


def test_collect_episode_truncated_by_time_limit():
    env = gym.make("CartPole-v1", max_episode_steps=5)
    policy = FastPolicy(policy_network(4, 2, 8))
    episode = collect_episode(env, policy, np.random.default_rng(0), seed=0)
    assert episode.length == 5 and not episode.terminated
    assert episode.observations.shape == (6, 4) and episode.rewards.shape == (5,)


def test_collect_episode_terminated_and_seeded():
    env = gym.make("CartPole-v1")
    policy = FastPolicy(policy_network(4, 2, 8))
    first = collect_episode(env, policy, np.random.default_rng(3), seed=7)
    again = collect_episode(env, policy, np.random.default_rng(3), seed=7)
    assert first.terminated and first.length < 500
    np.testing.assert_array_equal(first.observations, again.observations)
    np.testing.assert_array_equal(first.actions, again.actions)
    # the last observation is the state after the last step: CartPole terminates outside its bounds
    x, _, theta, _ = first.observations[-1]
    assert abs(x) > 2.4 or abs(theta) > 0.2095
