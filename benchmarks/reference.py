"""The comparison baseline of the throughput benchmark: each algorithm written the common way.

Policy gradients: a torch forward per environment step that keeps its autograd graph
(log-probabilities, entropies and values collected in lists), returns and n-step targets in Python
loops, and one backward per episode at its end. DQN: a torch forward per step to act, a deque of
transition tuples as the replay buffer, and each minibatch stacked from tuples. The same algorithms,
networks, losses, hyperparameters and update schedule as the project's scripts, so that the
benchmark's ratio measures implementation only. Not used for results.
"""

import copy
import random
import time
from collections import deque

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them, as the scripts' networks (one run's)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def policy_network(obs_dim: int, n_actions: int, hidden_size: int) -> nn.Sequential:
    return mlp([obs_dim, hidden_size, n_actions])


def value_network(obs_dim: int, hidden_size: int) -> nn.Sequential:
    return mlp([obs_dim, hidden_size, 1])


def train(algorithm: str, total_steps: int, seed: int, lr: float = 5e-4, gamma: float = 0.99,
          n_step: int = 1, entropy_coef: float = 0.01, hidden_size: int = 128) -> dict:
    """Train ``algorithm`` for ``total_steps`` steps; returns the seconds spent collecting and updating."""
    if algorithm == "dqn":
        return train_dqn(total_steps, seed)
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


def train_dqn(total_steps: int, seed: int, lr: float = 2.5e-4, gamma: float = 0.99, hidden_size: int = 128,
              buffer_size: int = 10_000, batch_size: int = 128, learning_starts: int = 10_000,
              train_freq: int = 10, target_update: int = 500, end_e: float = 0.05,
              exploration_fraction: float = 0.25) -> dict:
    """DQN with replay and a target network, with dqn.py's defaults."""
    torch.manual_seed(seed)
    random.seed(seed)
    env = gym.make("CartPole-v1")
    q = policy_network(env.observation_space.shape[0], env.action_space.n, hidden_size)
    target = copy.deepcopy(q)
    optimizer = torch.optim.Adam(q.parameters(), lr=lr)
    buffer: deque = deque(maxlen=buffer_size)
    steps, episodes, update_s = 0, 0, 0.0
    start = time.perf_counter()
    while steps < total_steps:
        obs, _ = env.reset(seed=seed if episodes == 0 else None)
        done = False
        while not done:
            epsilon = max(end_e, 1.0 - (1.0 - end_e) * steps / (exploration_fraction * total_steps))
            if random.random() < epsilon:
                action = env.action_space.sample()
            else:
                with torch.no_grad():
                    action = q(torch.as_tensor(obs)).argmax().item()
            next_obs, reward, terminated, truncated, _ = env.step(action)
            buffer.append((obs, action, reward, next_obs, terminated))
            obs, done = next_obs, terminated or truncated
            steps += 1
            if steps > learning_starts and steps % train_freq == 0:
                mid = time.perf_counter()
                o, a, r, o2, term = zip(*random.sample(buffer, batch_size), strict=True)
                o, o2 = torch.as_tensor(np.array(o)), torch.as_tensor(np.array(o2))
                a, r, term = torch.tensor(a), torch.tensor(r), torch.tensor(term, dtype=torch.float32)
                with torch.no_grad():
                    y = r + gamma * (1 - term) * target(o2).max(dim=1).values
                loss = ((q(o).gather(1, a[:, None]).squeeze(1) - y) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                update_s += time.perf_counter() - mid
            if steps > learning_starts and steps % target_update == 0:
                target.load_state_dict(q.state_dict())
        episodes += 1
    collect_s = time.perf_counter() - start - update_s
    return {"steps": steps, "episodes": episodes, "collect_s": collect_s, "update_s": update_s}
