"""Deep Q-Network (DQN), the report's value-based comparison (section 4.1, Figure 2), on one environment.

Q-learning with a network Q_theta(s, .) and epsilon-greedy exploration; one gradient step on the TD
error (Q_theta(s, a) - y)^2 every --train-freq environment steps, with the TD target
y = r + gamma * max_a' Q_target(s', a') held constant, and no bootstrap only where s' is a true
terminal state (CartPole-v1's 500-step limit is a truncation: it bootstraps).

Two switches make the report's four variants, each with its own results folder:
  --no-replay --no-target-network   dqn_naive          --replay --no-target-network   dqn_replay
  --no-replay --target-network      dqn_target         --replay --target-network      dqn_replay_target
Experience replay: each update samples --batch-size transitions uniformly from the last --buffer-size.
Without it, each update uses the --train-freq transitions that came since the previous one, each
once, in order. Target network: Q_target is a copy of Q_theta refreshed every --target-update steps.
Without it, the target uses Q_theta itself.

The report gives no DQN hyperparameters. The defaults are CleanRL's dqn.py defaults for CartPole-v1.
Two departures: one hidden layer of --hidden-size units, like this project's other networks, and
exploration over the first quarter of the run, which is CleanRL's 250,000 steps at this project's
1M steps.
"""

import argparse
import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

import common

Batch = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class ReplayBuffer:
    """The last ``capacity`` transitions ``(s, a, r, s', terminated)`` in a ring of NumPy arrays."""

    FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated")  # the arrays, in a Batch's order

    def __init__(self, capacity: int, obs_dim: int) -> None:
        self.capacity, self.size, self.next = capacity, 0, 0
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
            terminated: bool) -> None:
        """Store one transition, over the oldest one once the buffer is full."""
        i = self.next
        self.obs[i], self.actions[i], self.rewards[i] = obs, action, reward
        self.next_obs[i], self.terminated[i] = next_obs, terminated
        self.next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly, with replacement, from those stored."""
        return self._batch(rng.integers(0, self.size, size=batch_size))

    def newest(self, n: int) -> Batch:
        """The ``n`` most recent transitions, oldest first."""
        return self._batch((self.next - n + np.arange(n)) % self.capacity)

    def _batch(self, index: np.ndarray) -> Batch:
        """Tensors ``obs (B, obs_dim)``, ``actions (B,)``, ``rewards (B,)``, ``next_obs (B, obs_dim)``,
        ``terminated (B,)`` (1.0 where s' is terminal)."""
        return tuple(torch.from_numpy(getattr(self, name)[index]) for name in self.FIELDS)

    def state_dict(self) -> dict:
        return {"size": self.size, "next": self.next,
                **{name: torch.from_numpy(getattr(self, name).copy()) for name in self.FIELDS}}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.next = state["size"], state["next"]
        for name in self.FIELDS:
            getattr(self, name)[:] = state[name].numpy()


def td_targets(rewards: torch.Tensor, next_q: torch.Tensor, terminated: torch.Tensor,
               gamma: float) -> torch.Tensor:
    """``y = r + gamma * max_a' Q(s', a')``, with no bootstrap where s' is terminal.

    ``rewards``, ``terminated``: ``(B,)``; ``next_q``: ``(B, n_actions)``; returns ``(B,)``."""
    return rewards + gamma * (1.0 - terminated) * next_q.max(dim=1).values


def q_loss(q_network: nn.Module, target_network: nn.Module, batch: Batch, gamma: float) -> torch.Tensor:
    """Mean squared TD error of a minibatch (scalar), with the TD target held constant."""
    obs, actions, rewards, next_obs, terminated = batch
    with torch.no_grad():
        targets = td_targets(rewards, target_network(next_obs), terminated, gamma)
    q_taken = q_network(obs).gather(1, actions[:, None]).squeeze(1)  # Q_theta(s, a), (B,)
    return F.mse_loss(q_taken, targets)


def epsilon(step: int, args: argparse.Namespace) -> float:
    """Exploration rate at env step ``step``: linear from --start-e to --end-e over the first
    --exploration-fraction of the run, then constant."""
    progress = min(1.0, step / (args.exploration_fraction * args.total_steps))
    return args.start_e + progress * (args.end_e - args.start_e)


def train(args: argparse.Namespace, run: common.Run) -> None:
    # Networks: Q_theta(s, .), one value per action, and the target network (Q_theta itself without
    # one). Without replay the buffer only holds the transitions since the last update.
    q_network = common.mlp([run.obs_dim, args.hidden_size, run.n_actions])
    target_network = copy.deepcopy(q_network) if args.target_network else q_network
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.lr, fused=True)
    buffer = ReplayBuffer(args.buffer_size if args.replay else args.train_freq, run.obs_dim)
    run.track(q_network=q_network, target_network=target_network, optimizer=optimizer, buffer=buffer)
    greedy = common.FastPolicy(q_network)

    for obs in run.episode_starts():
        done, losses = False, []
        while not done:
            # Act epsilon-greedily with respect to Q_theta.
            explore = epsilon(run.env_steps, args)
            if run.rng.random() < explore:
                action = int(run.rng.integers(run.n_actions))
            else:
                action = int(greedy.outputs(obs).argmax())
            next_obs, reward, terminated, truncated = run.step(action)

            # Store the transition; only a true terminal state stops the bootstrap.
            buffer.add(obs, action, reward, next_obs, terminated)
            obs, done, step = next_obs, terminated or truncated, run.env_steps

            # Learn: one gradient step on a minibatch every --train-freq steps.
            if step > args.learning_starts and step % args.train_freq == 0:
                if args.replay:
                    batch = buffer.sample(args.batch_size, run.rng)
                else:
                    batch = buffer.newest(args.train_freq)  # exactly the transitions since the last update
                loss = q_loss(q_network, target_network, batch, args.gamma)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                losses.append(loss.item())

            # Refresh the target network with a copy of Q_theta.
            if args.target_network and step > args.learning_starts and step % args.target_update == 0:
                target_network.load_state_dict(q_network.state_dict())
        run.log(q_loss=float(np.mean(losses)) if losses else None, epsilon=explore)


def variant(args: argparse.Namespace) -> str:
    """The results folder of a variant: dqn_naive, dqn_replay, dqn_target or dqn_replay_target."""
    parts = [name for name, on in (("replay", args.replay), ("target", args.target_network)) if on]
    return "_".join(["dqn", *parts]) if parts else "dqn_naive"


def parser() -> common.ArgumentParser:
    """The command line: the shared flags and DQN's."""
    p = common.build_parser("dqn", __doc__, lr=2.5e-4)
    p.add_argument("--replay", action=argparse.BooleanOptionalAction, default=True,
                   help="experience replay")
    p.add_argument("--target-network", action=argparse.BooleanOptionalAction, default=True,
                   help="a target network for the TD target")
    p.add_argument("--buffer-size", type=common.positive_int, default=10_000,
                   help="transitions the replay buffer holds")
    p.add_argument("--batch-size", type=common.positive_int, default=128,
                   help="transitions per minibatch, with replay")
    p.add_argument("--learning-starts", type=common.nonnegative_int, default=10_000,
                   help="env steps before the first update")
    p.add_argument("--train-freq", type=common.positive_int, default=10,
                   help="env steps between two updates")
    p.add_argument("--target-update", type=common.positive_int, default=500,
                   help="env steps between two copies of Q_theta into the target network")
    p.add_argument("--start-e", type=common.probability, default=1.0, help="initial exploration rate")
    p.add_argument("--end-e", type=common.probability, default=0.05, help="final exploration rate")
    p.add_argument("--exploration-fraction", type=common.unit_interval, default=0.25,
                   help="part of the run over which epsilon decays linearly")
    p.variant = variant
    return p


if __name__ == "__main__":
    common.main(train, parser())
