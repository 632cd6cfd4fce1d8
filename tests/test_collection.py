"""Collecting episodes in lockstep: the actions follow each run's policy, time limits truncate,
the first reset is seeded."""

import gymnasium as gym
import numpy as np
import torch
from gymnasium.spaces import Discrete
from helpers import make_runs

import a2c
import common


def constant_policy(logits: list[list[float]]) -> common.StackedMLP:
    """Policies whose logits are the same in every state: run r's are ``logits[r]``."""
    init = [torch.Generator().manual_seed(r) for r in range(len(logits))]
    policy = common.policy_network(4, Discrete(2), 8, init)
    with torch.no_grad():
        for w in policy.weights:
            w.zero_()
        policy.biases[-1].copy_(torch.tensor(logits))
    return policy


def test_each_runs_actions_follow_the_softmax_of_its_own_logits(tmp_path):
    logits = [[0.0, 1.0], [0.5, -0.5], [0.0, 0.0]]
    runs = make_runs(a2c, tmp_path, "--runs", "3", "--total-steps", "20000")
    counts = np.zeros((3, 2))
    for episodes in runs.episodes(constant_policy(logits)):
        for g, r in enumerate(episodes.rows):
            T = int(episodes.lengths[g])
            counts[r] += np.bincount(episodes.actions[g, :T].numpy(), minlength=2)
        runs.log(episodes.rows, loss=torch.zeros(len(episodes.rows)))
    for r, row in enumerate(logits):
        p = torch.softmax(torch.tensor(row), -1).numpy()
        n = counts[r].sum()
        assert n >= 20000
        sigma = np.sqrt(n * p * (1 - p))
        assert np.all(np.abs(counts[r] - n * p) < 4 * sigma), (r, counts[r], n * p)


def test_the_time_limit_truncates_and_the_last_observation_is_the_state_after_it(tmp_path):
    if "CartPoleLimit5-v1" not in gym.registry:
        gym.register("CartPoleLimit5-v1", entry_point="gymnasium.envs.classic_control:CartPoleEnv",
                     max_episode_steps=5)
    runs = make_runs(a2c, tmp_path, "--env-id", "CartPoleLimit5-v1", "--runs", "2", "--total-steps", "50")
    episodes = next(runs.episodes(constant_policy([[0.0, 0.0], [0.0, 0.0]])))
    assert episodes.observations.shape == (2, 17, 4) and episodes.lengths.tolist() == [5.0, 5.0]
    assert episodes.terminated == [False, False]
    # the observation after the fifth step is kept, the padding after it is zero
    assert torch.count_nonzero(episodes.observations[:, 5]) == 8 and not episodes.observations[:, 6:].any()


def test_terminal_episodes_end_outside_the_bounds_and_the_first_reset_is_seeded(tmp_path):
    first = []
    for name in ("a", "b"):
        runs = make_runs(a2c, tmp_path / name, "--runs", "1", "--seed", "7", "--total-steps", "50")
        episodes = next(runs.episodes(constant_policy([[0.0, 3.0]])))  # mostly right: it falls
        first.append(episodes.observations[0])
        T = int(episodes.lengths[0])
        x, _, theta, _ = episodes.observations[0, T].tolist()
        assert episodes.terminated == [True] and (abs(x) > 2.4 or abs(theta) > 0.2095)
    assert torch.equal(first[0], first[1])
