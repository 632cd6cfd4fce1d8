"""The return helpers against values worked out by hand, and against a plain per-step loop."""

import numpy as np
import pytest

from common import discounted_returns, n_step_targets


def test_discounted_returns_by_hand():
    # G_2 = 3, G_1 = 2 + 0.5 * 3 = 3.5, G_0 = 1 + 0.5 * 3.5 = 2.75
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 2.0, 3.0]), 0.5), [2.75, 3.5, 3.0])
    np.testing.assert_allclose(discounted_returns(np.ones(3), 0.9), [2.71, 1.9, 1.0])


def test_discounted_returns_gamma_one_is_reward_to_go():
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 2.0, 3.0]), 1.0), [6.0, 5.0, 3.0])


def test_discounted_returns_single_step():
    np.testing.assert_allclose(discounted_returns(np.array([4.0]), 0.99), [4.0])


REWARDS = np.array([1.0, 2.0, 3.0])
VALUES = np.array([10.0, 20.0, 30.0, 40.0])  # V(s_0) .. V(s_3); s_3 is the state after the last step


@pytest.mark.parametrize("n, terminated, expected", [
    # n = 1: r_t + 0.5 V(s_{t+1}); the last target bootstraps V(s_3) = 40 only when truncated.
    (1, True, [1 + 0.5 * 20, 2 + 0.5 * 30, 3.0]),
    (1, False, [1 + 0.5 * 20, 2 + 0.5 * 30, 3 + 0.5 * 40]),
    # n = 2: t = 0 bootstraps V(s_2) = 30, a non-terminal state, whatever `terminated` says.
    (2, False, [1 + 0.5 * 2 + 0.25 * 30, 2 + 0.5 * 3 + 0.25 * 40, 3 + 0.5 * 40]),
    (2, True, [1 + 0.5 * 2 + 0.25 * 30, 2 + 0.5 * 3, 3.0]),
    # n longer than the episode: the sum stops at the last reward, then V(s_3) or 0.
    (5, False, [1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 40, 2 + 0.5 * 3 + 0.25 * 40, 3 + 0.5 * 40]),
    (5, True, [2.75, 3.5, 3.0]),
])
def test_n_step_targets_by_hand(n, terminated, expected):
    np.testing.assert_allclose(n_step_targets(REWARDS, VALUES, 0.5, n, terminated), expected)


def test_n_step_targets_gamma_one():
    expected = [1 + 2 + 30, 2 + 3 + 40, 3 + 40]
    np.testing.assert_allclose(n_step_targets(REWARDS, VALUES, 1.0, 2, False), expected)


def test_n_step_targets_with_long_n_and_termination_equal_discounted_returns():
    rewards = np.random.default_rng(0).normal(size=17)
    values = np.random.default_rng(1).normal(size=18)
    np.testing.assert_allclose(n_step_targets(rewards, values, 0.9, 100, True),
                               discounted_returns(rewards, 0.9))


def reference_targets(rewards, values, gamma, n, terminated):
    """The definition, one t at a time."""
    T = len(rewards)
    out = []
    for t in range(T):
        m = min(n, T - t)
        total = sum(gamma**k * rewards[t + k] for k in range(m))
        boot = 0.0 if (t + m == T and terminated) else values[t + m]
        out.append(total + gamma**m * boot)
    return np.array(out)


@pytest.mark.parametrize("T", [1, 2, 7, 30])
@pytest.mark.parametrize("n", [1, 3, 10])
@pytest.mark.parametrize("terminated", [True, False])
def test_n_step_targets_match_the_definition(T, n, terminated):
    rng = np.random.default_rng(T * 100 + n)
    rewards, values = rng.normal(size=T), rng.normal(size=T + 1)
    np.testing.assert_allclose(n_step_targets(rewards, values, 0.97, n, terminated),
                               reference_targets(rewards, values, 0.97, n, terminated))


def test_n_step_targets_checks_shapes():
    with pytest.raises(ValueError, match="shape"):
        n_step_targets(REWARDS, VALUES[:3], 0.9, 1, True)
