"""The comparison baseline of the throughput benchmark: each algorithm written the common way.

A torch forward per environment step that keeps its autograd graph (log-probabilities, entropies and
values collected in lists), returns and n-step targets in Python loops, and one backward per episode
at its end. The same algorithms, networks, losses and update schedule as the project's scripts, so
that the benchmark's ratio measures implementation only. Not used for results.
"""

import time

import gymnasium as gym
import torch
from torch.distributions import Categorical

from common import policy_network, value_network


def train(algorithm: str, total_steps: int, seed: int, lr: float = 5e-4, gamma: float = 0.99,
          n_step: int = 1, entropy_coef: float = 0.01, hidden_size: int = 128) -> dict:
    """Train ``algorithm`` for ``total_steps`` steps; returns the seconds spent collecting and updating."""
    torch.manual_seed(seed)
    env = gym.make("CartPole-v1")
    env.action_space.seed(seed)
    obs_dim, n_actions = env.observation_space.shape[0], env.action_space.n
    policy = policy_network(obs_dim, n_actions, hidden_size)
    critic = algorithm != "reinforce"
    value = value_network(obs_dim, hidden_size) if critic else None
    params = list(policy.parameters()) + (list(value.parameters()) if critic else [])
    optimizer = torch.optim.Adam(params, lr=lr)
    steps, episodes, collect_s, update_s = 0, 0, 0.0, 0.0
    while steps < total_steps:
        start = time.perf_counter()
        obs, _ = env.reset(seed=seed if episodes == 0 else None)
        log_probs, entropies, values, rewards = [], [], [], []
        done = terminated = False
        while not done:
            x = torch.as_tensor(obs)
            dist = Categorical(logits=policy(x))
            action = dist.sample()
            log_probs.append(dist.log_prob(action))
            entropies.append(dist.entropy())
            if critic:
                values.append(value(x).squeeze(-1))
            obs, reward, terminated, truncated, _ = env.step(action.item())
            rewards.append(float(reward))
            done = terminated or truncated
        if critic:
            with torch.no_grad():
                last = 0.0 if terminated else value(torch.as_tensor(obs)).item()
        mid = time.perf_counter()

        T = len(rewards)
        if critic:
            v = [val.item() for val in values] + [last]
            targets = []
            for t in range(T):
                m = min(n_step, T - t)
                targets.append(sum(gamma**k * rewards[t + k] for k in range(m)) + gamma**m * v[t + m])
            q = torch.tensor(targets)
            v_pred = torch.stack(values)
            value_loss = ((q - v_pred) ** 2).sum()
            weight = q if algorithm == "actor_critic" else q - v_pred.detach()
        else:
            returns, g = [], 0.0
            for r in reversed(rewards):
                g = r + gamma * g
                returns.append(g)
            weight = torch.tensor(returns[::-1])
            value_loss = torch.zeros(())
        policy_loss = -(weight * torch.stack(log_probs)).sum()
        if algorithm == "a2c_entropy":
            policy_loss = policy_loss - entropy_coef * torch.stack(entropies).sum()
        optimizer.zero_grad()
        (policy_loss + value_loss).backward()
        optimizer.step()
        steps += T
        episodes += 1
        collect_s += mid - start
        update_s += time.perf_counter() - mid
    return {"steps": steps, "episodes": episodes, "collect_s": collect_s, "update_s": update_s}
