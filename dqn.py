"""Deep Q-Network (DQN), the report's value-based comparison (section 4.1, Figure 2).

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
1M steps. The seeds of one command train together, each exactly its own run (see lab/engine/).
"""

from lab import cli, envs, launch  # first: importing lab pins torch's and NumPy's code paths
from lab.engine import Runs

import argparse

import numpy as np
import torch

import common

Batch = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class ReplayBuffer:
    """Each run's last ``capacity[r]`` transitions ``(s, a, r, s', terminated)``, in one ring per run:
    a row of ``s``, ``a``, ``r``, ``s'`` and ``terminated`` (1.0 where ``s'`` is terminal), float32."""

    def __init__(self, capacity: np.ndarray, obs_dim: int) -> None:
        self.capacity = np.asarray(capacity, dtype=np.int64)
        runs, longest = len(self.capacity), int(self.capacity.max())
        self.size, self.next = np.zeros(runs, dtype=np.int64), np.zeros(runs, dtype=np.int64)
        self.obs_dim = obs_dim
        self.data = np.zeros((runs, longest, 2 * obs_dim + 3), dtype=np.float32)

    def add(self, runs: np.ndarray, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, terminated: np.ndarray) -> None:
        """Store one transition of each of ``runs`` (rows of the ``(R, ...)`` arrays), over its ring's
        oldest once the ring is full."""
        i, d = self.next[runs], self.obs_dim
        if len(runs) == len(self.next) and (i == i[0]).all():  # every run, at the same place in its ring:
            row = self.data[:, int(i[0])]  # written in place, field by field
            row[:, :d], row[:, d], row[:, d + 1], row[:, d + 2: 2 * d + 2], row[:, -1] = (
                obs, actions, rewards, next_obs, terminated)
            np.remainder(self.next + 1, self.capacity, out=self.next)
            np.minimum(self.size + 1, self.capacity, out=self.size)
            return
        self.data[runs, i] = np.concatenate([obs[runs], actions[runs, None], rewards[runs, None],
                                             next_obs[runs], terminated[runs, None]], axis=1)
        self.next[runs] = (i + 1) % self.capacity[runs]
        self.size[runs] = np.minimum(self.size[runs] + 1, self.capacity[runs])

    def sample(self, runs: np.ndarray, batch_size: int, rngs: list[np.random.Generator]) -> Batch:
        """For each of ``runs``, ``batch_size`` of its transitions, drawn uniformly with replacement
        with the run's own generator."""
        return self._batch(runs, np.stack([rngs[r].integers(0, self.size[r], size=batch_size) for r in runs]))

    def newest(self, runs: np.ndarray, n: int) -> Batch:
        """For each of ``runs``, its ``n`` most recent transitions, oldest first."""
        return self._batch(runs, (self.next[runs, None] - n + np.arange(n)) % self.capacity[runs, None])

    def _batch(self, runs: np.ndarray, index: np.ndarray) -> Batch:
        """Tensors ``obs (G, B, obs_dim)``, ``actions (G, B)``, ``rewards (G, B)``,
        ``next_obs (G, B, obs_dim)``, ``terminated (G, B)`` (1.0 where s' is terminal)."""
        d, (G, B) = self.obs_dim, index.shape
        flat = self.data.reshape(-1, self.data.shape[-1])
        rows = np.take(flat, (np.asarray(runs)[:, None] * self.data.shape[1] + index).ravel(), axis=0)
        rows = torch.from_numpy(rows.reshape(G, B, -1))
        return (rows[..., :d], rows[..., d].long(), rows[..., d + 1], rows[..., d + 2: 2 * d + 2],
                rows[..., -1])

    def run_state(self, run: int) -> dict:
        return {"size": int(self.size[run]), "next": int(self.next[run]),
                "data": torch.from_numpy(self.data[run, : self.capacity[run]].copy())}

    def load_run_state(self, run: int, state: dict) -> None:
        self.size[run], self.next[run] = state["size"], state["next"]
        self.data[run, : len(state["data"])] = state["data"].numpy()


def td_targets(rewards: torch.Tensor, next_q: torch.Tensor, terminated: torch.Tensor,
               gamma: torch.Tensor) -> torch.Tensor:
    """``y = r + gamma * max_a' Q(s', a')``, with no bootstrap where s' is terminal.

    ``rewards``, ``terminated``: ``(G, B)``; ``next_q``: ``(G, B, n_actions)``; ``gamma``: each run's,
    ``(G, 1)``; returns ``(G, B)``."""
    return rewards + gamma * (1.0 - terminated) * next_q.max(dim=-1).values


def q_loss(q_network: common.StackedMLP, target_network: common.StackedMLP, batch: Batch,
           runs: torch.Tensor | None, gamma: torch.Tensor) -> torch.Tensor:
    """Each run's mean squared TD error over its minibatch ``(G,)``, with the TD target held constant."""
    obs, actions, rewards, next_obs, terminated = batch
    with torch.no_grad():
        targets = td_targets(rewards, target_network(next_obs, runs), terminated, gamma)
    q_taken = q_network(obs, runs).gather(-1, actions[..., None]).squeeze(-1)  # Q_theta(s, a), (G, B)
    return ((q_taken - targets) ** 2).mean(-1)


def epsilon(steps: np.ndarray, args: argparse.Namespace) -> np.ndarray:
    """Each run's exploration rate at its env step ``steps``: linear from --start-e to --end-e over
    the first --exploration-fraction of the run, then constant."""
    progress = np.minimum(1.0, steps / (args.exploration_fraction * args.total_steps))
    return args.start_e + progress * (args.end_e - args.start_e)


def train(runs: Runs) -> None:
    # Networks: each run's Q_theta(s, .), one value per action, stacked and initialised from the
    # run's seed, and its target copy: refreshed every --target-update steps, or after every update
    # for runs without a target network (their target is then Q_theta itself). Without replay a
    # run's ring only holds the transitions since its last update.
    args = runs.args
    q_network = common.q_network(runs.obs_dim, runs.n_actions, common.Network.of(runs),
                                      runs.init_generators())
    target_network = q_network.copy()
    optimizer = common.Adam(q_network.parameters(), lr=args.lr)
    buffer = ReplayBuffer(np.where(args.replay, args.buffer_size, args.train_freq), runs.obs_dim)
    runs.track(actor=q_network, target_network=target_network, optimizer=optimizer, buffer=buffer)
    replay, batch_size = runs.shared("replay"), runs.shared("batch_size")  # the batch's minibatch shape
    train_freq = runs.shared("train_freq")
    gamma = torch.tensor(args.gamma, dtype=torch.float32)[:, None]  # (R, 1)
    loss_sum, updates = np.zeros(runs.size), np.zeros(runs.size, dtype=np.int64)  # this episode's

    obs = runs.first_observations()
    while runs.in_episode.any():
        # Act epsilon-greedily with respect to Q_theta, each run with its own epsilon and generator.
        stepping = np.flatnonzero(runs.in_episode)  # the runs whose episode is under way: they step
        explore = epsilon(runs.env_steps, args)
        actions = q_network.outputs(obs).argmax(1)
        for r, explore_r in zip(stepping.tolist(), explore[stepping].tolist(), strict=True):
            if runs.rngs.actions[r].random() < explore_r:
                actions[r] = runs.rngs.actions[r].integers(runs.n_actions)
        next_obs, rewards, terminated, truncated = runs.step(actions)
        steps = runs.env_steps

        # Store each run's transition; only a true terminal state stops the bootstrap.
        buffer.add(stepping, obs, actions, rewards, next_obs, terminated)

        # Learn: one gradient step on a minibatch for each run at one of its --train-freq steps.
        started = runs.stepped & (steps > args.learning_starts)
        learning = started & (steps % args.train_freq == 0)
        learners = np.flatnonzero(learning)
        if len(learners):
            if replay:
                batch = buffer.sample(learners, batch_size, runs.rngs.replay)
            else:
                batch = buffer.newest(learners, train_freq)  # exactly the transitions since the last update
            index = None if len(learners) == runs.size else torch.from_numpy(learners)
            loss = q_loss(q_network, target_network, batch, index, gamma[learners])
            optimizer.zero_grad()
            loss.sum().backward()  # the sum of the runs' own losses: each run's own gradient
            optimizer.step(learners)
            loss_sum[learners] += loss.detach().numpy()
            updates[learners] += 1

        # Refresh the target networks with a copy of Q_theta.
        refresh = np.where(args.target_network, started & (steps % args.target_update == 0), learning)
        if refresh.any():
            target_network.copy_runs(q_network, np.flatnonzero(refresh))

        # Each run whose episode ended logs it (the mean loss of its updates in it), then starts anew.
        ended = np.flatnonzero(runs.stepped & (terminated | truncated))
        if len(ended):
            runs.log(ended, q_loss=[loss_sum[r] / updates[r] if updates[r] else None for r in ended],
                     epsilon=explore[ended])
            loss_sum[ended], updates[ended] = 0.0, 0
        obs = runs.next_episodes()


def variant(args: argparse.Namespace) -> str:
    """The results folder of a variant: dqn_naive, dqn_replay, dqn_target or dqn_replay_target."""
    parts = [name for name, on in (("replay", args.replay), ("target", args.target_network)) if on]
    return "_".join(["dqn", *parts]) if parts else "dqn_naive"


# what each action adds to a step (the Q-network's output layer in acting, in the minibatches'
# forward and backward passes, in Adam), in policy-gradient steps on an arm (A2C's on Reacher-v5), at
# the defaults: measured by python -m benchmarks.dqn_actions (docs/speed.md), AMD EPYC, family 26, model 2
WORK_PER_ACTION = 0.0047


def work_per_step(args: argparse.Namespace) -> float:
    """What one step costs against a policy-gradient one, to balance the workers: the update, one
    minibatch every --train-freq steps, costs about a quarter of a step per transition in it (measured
    on CartPole's 2 actions: most of a step's time with replay's 128, a small part with the 10 newest);
    each action beyond those 2 adds WORK_PER_ACTION (an arm's grid of them)."""
    per_transition = 1 + (args.batch_size if args.replay else args.train_freq) / args.train_freq / 4
    return per_transition + (envs.discrete_actions(args.env_id, args.action_bins) - 2) * WORK_PER_ACTION


def parser() -> cli.ScriptParser:
    """The command line: the shared flags and DQN's."""
    p = cli.build_parser("dqn", __doc__, lr=2.5e-4, policy_gradient=False)
    p.add_argument("--replay", action=argparse.BooleanOptionalAction, default=True,
                   help="experience replay")
    p.add_argument("--target-network", action=argparse.BooleanOptionalAction, default=True,
                   help="a target network for the TD target")
    p.add_argument("--buffer-size", type=cli.positive_int, default=10_000,
                   help="transitions the replay buffer holds")
    p.add_argument("--batch-size", type=cli.positive_int, default=128,
                   help="transitions per minibatch, with replay")
    p.add_argument("--learning-starts", type=cli.nonnegative_int, default=10_000,
                   help="env steps before the first update")
    p.add_argument("--train-freq", type=cli.positive_int, default=10,
                   help="env steps between two updates")
    p.add_argument("--target-update", type=cli.positive_int, default=500,
                   help="env steps between two copies of Q_theta into the target network")
    p.add_argument("--start-e", type=cli.probability, default=1.0, help="initial exploration rate")
    p.add_argument("--end-e", type=cli.probability, default=0.05, help="final exploration rate")
    p.add_argument("--exploration-fraction", type=cli.unit_interval, default=0.25,
                   help="part of the run over which epsilon decays linearly")
    p.add_argument("--action-bins", type=cli.positive_int, default=None, metavar="K",
                   help="for Box actions (a robotic arm's torques): K values on each of the d "
                        "dimensions, the centres of K equal bins between its bounds; the grid's K^d "
                        "points are the Q-network's actions (default: off, Discrete actions only)")
    p.variant, p.variant_flags, p.work_per_step = variant, ("replay", "target_network"), work_per_step
    # runs that train together share their minibatches' shape, which these flags set
    p.batch_flags = (*cli.BATCH_FLAGS, "replay", "batch_size", "train_freq", "action_bins")
    return p


if __name__ == "__main__":
    launch.main(train, parser())
