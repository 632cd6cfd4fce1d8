"""The losses of the four scripts: entropy bonus sign, targets without gradient, the advantage."""

import argparse

import numpy as np
import pytest
import torch

import a2c
import a2c_entropy
import actor_critic
import reinforce
from common import Episode, discounted_returns, policy_network, value_network


def make_episode(T=6, terminated=False, seed=0):
    rng = np.random.default_rng(seed)
    return Episode(observations=rng.normal(size=(T + 1, 4)).astype(np.float32),
                   actions=rng.integers(0, 2, size=T), rewards=np.ones(T, dtype=np.float32),
                   terminated=terminated)


def nets(seed=0):
    torch.manual_seed(seed)
    return policy_network(4, 2, 16), value_network(4, 16)


ARGS = argparse.Namespace(gamma=0.9, n_step=2, entropy_coef=0.1)


def with_beta(beta):
    return argparse.Namespace(**{**vars(ARGS), "entropy_coef": beta})


def test_entropy_bonus_is_minus_beta_times_categorical_entropy():
    policy, value = nets()
    episode = make_episode()
    with_bonus, _, entropy = a2c_entropy.losses(policy, value, episode, ARGS)
    without, _, _ = a2c_entropy.losses(policy, value, episode, with_beta(0.0))
    with torch.no_grad():
        p = torch.softmax(policy(torch.from_numpy(episode.observations[:-1])), -1).numpy()
    by_hand = -(p * np.log(p)).sum(-1)  # H = -sum_a p log p per step
    np.testing.assert_allclose(entropy.detach().numpy(), by_hand, rtol=1e-5)
    assert (with_bonus - without).item() == pytest.approx(-0.1 * by_hand.sum(), rel=1e-4)


def test_an_update_with_only_the_entropy_bonus_raises_entropy():
    policy, value = nets(3)
    episode = make_episode(T=20)
    zero = with_beta(0.0)
    optimizer = torch.optim.SGD(policy.parameters(), lr=0.5)
    before = a2c_entropy.losses(policy, value, episode, ARGS)[2].mean().item()
    for _ in range(5):
        with_bonus = a2c_entropy.losses(policy, value, episode, ARGS)[0]
        bonus_only = with_bonus - a2c_entropy.losses(policy, value, episode, zero)[0]
        optimizer.zero_grad()
        bonus_only.backward()
        optimizer.step()
    after = a2c_entropy.losses(policy, value, episode, ARGS)[2].mean().item()
    assert after > before + 1e-3


def test_a2c_entropy_with_zero_beta_is_a2c():
    policy, value = nets()
    episode = make_episode()
    zero = with_beta(0.0)
    a2c_losses = a2c.losses(policy, value, episode, zero)
    for x, y in zip(a2c_entropy.losses(policy, value, episode, zero), a2c_losses, strict=True):
        torch.testing.assert_close(x, y)


@pytest.mark.parametrize("module", [actor_critic, a2c, a2c_entropy])
def test_critic_targets_carry_no_gradient(module):
    """The critic's gradient equals that of sum_t (q_t - V(s_t))^2 with q a constant."""
    policy, value = nets()
    episode = make_episode(terminated=False)
    _, value_loss, _ = module.losses(policy, value, episode, ARGS)
    grads = torch.autograd.grad(value_loss, list(value.parameters()))
    obs = torch.from_numpy(episode.observations)
    with torch.no_grad():
        v = value(obs).squeeze(-1).numpy().astype(np.float64)
    # n = 2 targets by hand from the detached values, truncated episode: bootstrap V(s_T)
    T = episode.length
    q = np.array([sum(0.9**k for k in range(min(2, T - t))) + 0.9 ** min(2, T - t) * v[t + min(2, T - t)]
                  for t in range(T)])
    reference = ((torch.tensor(q, dtype=torch.float32) - value(obs[:-1]).squeeze(-1)) ** 2).sum()
    for g, r in zip(grads, torch.autograd.grad(reference, list(value.parameters())), strict=True):
        torch.testing.assert_close(g, r, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("module", [actor_critic, a2c, a2c_entropy])
def test_actor_loss_does_not_train_the_critic(module):
    policy, value = nets()
    policy_loss, _, _ = module.losses(policy, value, make_episode(), ARGS)
    grads = torch.autograd.grad(policy_loss, list(value.parameters()), allow_unused=True)
    assert all(g is None or torch.count_nonzero(g) == 0 for g in grads)


def test_actor_weights_ac_q_a2c_advantage_reinforce_return():
    policy, value = nets()
    episode = make_episode(T=5, terminated=True)
    obs = torch.from_numpy(episode.observations)
    dist = torch.distributions.Categorical(logits=policy(obs[:-1]))
    log_pi = dist.log_prob(torch.from_numpy(episode.actions))
    v = value(obs).squeeze(-1).detach().double().numpy()
    args = argparse.Namespace(gamma=0.9, n_step=1, entropy_coef=0.0)
    q = np.array([1 + 0.9 * v[1], 1 + 0.9 * v[2], 1 + 0.9 * v[3], 1 + 0.9 * v[4], 1.0])  # s_5 terminal
    g = discounted_returns(np.ones(5), 0.9)
    cases = [(actor_critic.losses(policy, value, episode, args)[0], q),
             (a2c.losses(policy, value, episode, args)[0], q - v[:5]),
             (reinforce.losses(policy, episode, args)[0], g)]
    for loss, weight in cases:
        expected = -(torch.tensor(weight, dtype=torch.float32) * log_pi).sum()
        assert loss.item() == pytest.approx(expected.item(), rel=1e-5, abs=1e-5)
