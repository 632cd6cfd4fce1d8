"""DQN: the TD target, the replay buffer, the exploration schedule, the update, and runs."""

from lab import cartpole, engine, envs

import argparse

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import folder_of, read_json, read_rows, run_in_process, without_wall_time

import common
import dqn


def test_td_targets_bootstrap_unless_terminal():
    rewards = torch.tensor([[1.0, 1.0, 0.5]])
    next_q = torch.tensor([[[1.0, 3.0], [2.0, 5.0], [-1.0, -2.0]]])
    terminated = torch.tensor([[0.0, 1.0, 0.0]])
    # by hand, gamma = 0.9: 1 + 0.9 * 3 = 3.7; terminal: 1; 0.5 + 0.9 * max(-1, -2) = -0.4
    expected = torch.tensor([[3.7, 1.0, -0.4]])
    torch.testing.assert_close(dqn.td_targets(rewards, next_q, terminated, torch.tensor([[0.9]])), expected)


def short_cartpole(max_steps: int) -> str:
    """CartPole with a time limit of ``max_steps``, registered under a new id."""
    env_id = f"CartPoleLimit{max_steps}-v1"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point="gymnasium.envs.classic_control:CartPoleEnv",
                     max_episode_steps=max_steps)
    return env_id


def dqn_jobs(tmp_path, *flags):
    parser = dqn.parser()
    args = parser.parse_args([*flags, "--results-dir", str(tmp_path)])
    return parser.jobs(dqn.train, args)


@pytest.mark.parametrize("max_steps", [500, 9])
def test_the_loop_stores_termination_not_truncation(tmp_path, monkeypatch, max_steps):
    """Episodes that hit the time limit must be stored as not terminal (they bootstrap)."""
    stored, ends = [], []
    original_add, original_step = dqn.ReplayBuffer.add, engine.Runs.step

    def add(self, runs, obs, actions, rewards, next_obs, terminated):
        stored.extend(terminated[runs].tolist())
        original_add(self, runs, obs, actions, rewards, next_obs, terminated)

    def step(self, actions):
        result = original_step(self, actions)
        ends.extend(zip(result[2][self.stepped].tolist(), result[3][self.stepped].tolist(), strict=True))
        return result

    monkeypatch.setattr(dqn.ReplayBuffer, "add", add)
    monkeypatch.setattr(engine.Runs, "step", step)
    jobs = dqn_jobs(tmp_path, "--env-id", short_cartpole(max_steps), "--total-steps", "600",
                    "--learning-starts", "100", "--runs", "2")
    assert engine.execute(jobs, lambda: False, lambda steps, returns: None) == [("completed", None)] * 2
    assert stored == [terminated for terminated, _ in ends]
    truncations = sum(truncated for _, truncated in ends)
    terminations = sum(terminated for terminated, _ in ends)
    if max_steps == 9:  # a random start rarely falls within 9 steps: most episodes are cut short
        assert truncations > 40
    else:
        assert truncations == 0 and terminations > 40


def filled_buffer(capacity: int, n: int) -> dqn.ReplayBuffer:
    """One run's ring; transition i has obs (i, i), action i % 2, reward i, next_obs (i + 1, i + 1),
    terminal every 3rd."""
    buffer = dqn.ReplayBuffer(np.array([capacity]), obs_dim=2)
    for i in range(n):
        buffer.add(np.array([0]), np.full((1, 2), i, np.float32), np.array([i % 2]), np.array([float(i)]),
                   np.full((1, 2), i + 1, np.float32), np.array([i % 3 == 2]))
    return buffer


def test_replay_buffer_keeps_the_last_capacity_transitions():
    buffer = filled_buffer(capacity=3, n=5)  # 0 1 2 3 4: 0 and 1 overwritten by 3 and 4
    assert buffer.size.tolist() == [3]
    stored = buffer.sample(np.array([0]), 100, [np.random.default_rng(0)])[2]
    assert stored.unique().tolist() == [2.0, 3.0, 4.0]
    obs, actions, rewards, next_obs, terminated = buffer.newest(np.array([0]), 3)
    assert rewards.tolist() == [[2.0, 3.0, 4.0]]  # oldest first, across the wrap-around
    assert obs[0, :, 0].tolist() == [2.0, 3.0, 4.0] and next_obs[0, :, 0].tolist() == [3.0, 4.0, 5.0]
    assert actions.tolist() == [[0, 1, 0]] and terminated.tolist() == [[1.0, 0.0, 0.0]]
    assert buffer.newest(np.array([0]), 2)[2].tolist() == [[3.0, 4.0]]
    assert obs.dtype == torch.float32 and actions.dtype == torch.int64


def test_each_runs_ring_is_its_own():
    buffer = dqn.ReplayBuffer(np.array([2, 4]), obs_dim=1)
    for i in range(5):  # run 0 stores i, run 1 stores 10 + i, run 1 only on even steps
        runs = np.array([0, 1]) if i % 2 == 0 else np.array([0])
        buffer.add(runs, np.array([[i], [10 + i]], np.float32), np.zeros(2, np.int64),
                   np.array([i, 10 + i], np.float32), np.zeros((2, 1), np.float32), np.zeros(2, bool))
    assert buffer.size.tolist() == [2, 3]
    rewards = buffer.newest(np.array([0, 1]), 2)[2]
    assert rewards.tolist() == [[3.0, 4.0], [12.0, 14.0]]


def test_replay_buffer_samples_only_what_is_stored():
    buffer = filled_buffer(capacity=10, n=2)
    rewards = buffer.sample(np.array([0]), 1000, [np.random.default_rng(0)])[2]
    assert set(rewards.flatten().tolist()) == {0.0, 1.0}


def test_replay_buffer_samples_uniformly():
    buffer = filled_buffer(capacity=4, n=6)  # holds rewards 2, 3, 4, 5
    draws = 40_000
    rewards = buffer.sample(np.array([0]), draws, [np.random.default_rng(1)])[2].numpy()
    counts = np.array([(rewards == r).sum() for r in (2.0, 3.0, 4.0, 5.0)])
    assert counts.sum() == draws
    # chi-square with 3 degrees of freedom: 16.3 is its 99.9% quantile
    chi2 = ((counts - draws / 4) ** 2 / (draws / 4)).sum()
    assert chi2 < 16.3, counts


def test_replay_buffer_sampling_follows_the_seed_and_a_runs_state_round_trips():
    buffer = filled_buffer(capacity=8, n=11)
    first = buffer.sample(np.array([0]), 64, [np.random.default_rng(7)])
    again = buffer.sample(np.array([0]), 64, [np.random.default_rng(7)])
    other = buffer.sample(np.array([0]), 64, [np.random.default_rng(8)])
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert not torch.equal(first[2], other[2])
    copy = dqn.ReplayBuffer(np.array([8, 8]), obs_dim=2)
    copy.load_run_state(1, buffer.run_state(0))
    assert (copy.size[1], copy.next[1]) == (buffer.size[0], buffer.next[0])
    assert all(torch.equal(a[0], b[0]) for a, b in
               zip(copy.newest(np.array([1]), 8), buffer.newest(np.array([0]), 8), strict=True))


def test_epsilon_decays_linearly_then_stays():
    args = argparse.Namespace(start_e=np.array([1.0, 1.0]), end_e=np.array([0.1, 0.0]),
                              exploration_fraction=np.array([0.5, 0.25]), total_steps=np.array([1000, 1000]))
    got = np.array([dqn.epsilon(np.array([s, s]), args) for s in (0, 250, 500, 900)])
    np.testing.assert_allclose(got, [[1.0, 1.0], [0.55, 0.0], [0.1, 0.0], [0.1, 0.0]])


@pytest.mark.parametrize("with_target_network", [True, False])
def test_the_td_target_carries_no_gradient(with_target_network):
    """The loss's gradient equals that of a hand-built loss whose target is a constant, and the
    target network gets no gradient (its own copy, or Q_theta's without a target network)."""
    q = common.q_network(4, 2, 16, [torch.Generator().manual_seed(0)])
    target = common.q_network(4, 2, 16, [torch.Generator().manual_seed(1)]) if with_target_network \
        else q.copy()
    rng = np.random.default_rng(0)
    obs, next_obs = (torch.from_numpy(rng.normal(size=(1, 32, 4)).astype(np.float32)) for _ in range(2))
    actions, rewards = torch.from_numpy(rng.integers(0, 2, size=(1, 32))), torch.ones(1, 32)
    terminated = torch.from_numpy((np.arange(32) % 5 == 0).astype(np.float32))[None]
    batch = (obs, actions, rewards, next_obs, terminated)
    dqn.q_loss(q, target, batch, None, torch.tensor([[0.99]])).sum().backward()
    grads = [p.grad.clone() for p in q.parameters()]
    assert all(p.grad is None for p in target.parameters())
    q.zero_grad()
    y = (rewards + 0.99 * (1 - terminated) * target(next_obs).max(dim=-1).values).detach()
    q_taken = q(obs)[0, torch.arange(32), actions[0]]
    ((q_taken - y[0]) ** 2).mean().backward()
    for got, want in zip(grads, (p.grad for p in q.parameters()), strict=True):
        torch.testing.assert_close(got, want)


@pytest.mark.parametrize("target_network", [True, False])
def test_the_target_networks_are_refreshed_on_schedule(tmp_path, monkeypatch, target_network):
    """With a target network: every --target-update steps once learning has started; without one,
    after every update (so that the target is Q_theta itself)."""
    refreshed, learned = [], []
    original_copy, original_step = common.StackedMLP.copy_runs, common.Adam.step

    def copy_runs(self, source, runs):
        refreshed.append((int(owner.env_steps[0]), runs.tolist()))
        original_copy(self, source, runs)

    def adam_step(self, runs):
        learned.append(int(owner.env_steps[0]))
        original_step(self, runs)

    original_init = engine.Runs.__init__

    def init(self, *args, **kwargs):
        nonlocal owner
        original_init(self, *args, **kwargs)
        owner = self

    owner = None
    monkeypatch.setattr(common.StackedMLP, "copy_runs", copy_runs)
    monkeypatch.setattr(common.Adam, "step", adam_step)
    monkeypatch.setattr(engine.Runs, "__init__", init)
    flag = "--target-network" if target_network else "--no-target-network"
    jobs = dqn_jobs(tmp_path, flag, "--total-steps", "1200", "--learning-starts", "200", "--train-freq", "4",
                    "--target-update", "100", "--runs", "1")
    assert engine.execute(jobs, lambda: False, lambda steps, returns: None) == [("completed", None)]
    total = int(owner.env_steps[0])
    assert learned == list(range(204, total + 1, 4))
    expected = list(range(300, total + 1, 100)) if target_network else learned
    assert refreshed == [(s, [0]) for s in expected]


VARIANTS = {
    "dqn_naive": ["--no-replay", "--no-target-network"],
    "dqn_replay": ["--replay", "--no-target-network"],
    "dqn_target": ["--no-replay", "--target-network"],
    "dqn_replay_target": [],  # the default
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_smoke_run_of_each_variant(tmp_path, variant):
    flags = ["--total-steps", "2000", "--learning-starts", "500", "--runs", "1", *VARIANTS[variant]]
    status = run_in_process(dqn, *flags, "--results-dir", str(tmp_path), "--quiet")
    assert status == 0
    folder = tmp_path / "CartPole-v1" / f"{variant}-learning_starts=500,total_steps=2000"
    assert folder == folder_of(dqn, tmp_path, *flags)  # the variant, then the flags that differ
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
    assert info["status"] == "completed" and info["algorithm"] == folder.name and info["script"] == "dqn.py"
    assert info["config"]["replay"] == ("replay" in variant)
    assert info["config"]["target_network"] == variant.endswith("target")


def test_dqn_with_replay_and_target_network_learns_clearly_above_random(tmp_path):
    """A random policy lasts about 22 steps on CartPole; this short run reaches far more."""
    flags = ["--total-steps", "20000", "--learning-starts", "500", "--train-freq", "4",
             "--exploration-fraction", "0.3", "--lr", "1e-3", "--runs", "1"]
    status = run_in_process(dqn, *flags, "--results-dir", str(tmp_path), "--quiet")
    assert status == 0
    returns = [float(r["return"]) for r in read_rows(folder_of(dqn, tmp_path, *flags) / "seed_42.csv")]
    assert np.mean(returns[-20:]) > 100


def test_cartpole_runs_give_the_same_rows_through_gymnasiums_own_step(tmp_path, monkeypatch):
    """CartPole runs step through lab.cartpole's dynamics: the rows are those of each run stepping
    its own wrapped CartPoleEnv."""
    fast_steps = []
    original = cartpole.FewCartPoles.step
    monkeypatch.setattr(cartpole.FewCartPoles, "step",
                        lambda self, actions, active: fast_steps.append(1) or original(self, actions, active))
    flags = ["--total-steps", "3000", "--learning-starts", "500", "--train-freq", "4", "--runs", "3",
             "--quiet", "--workers", "1", "--final-eval-episodes", "0"]
    assert run_in_process(dqn, *flags, "--results-dir", str(tmp_path / "fast")) == 0
    assert len(fast_steps) >= 3000
    monkeypatch.setattr(envs, "is_plain_cartpole", lambda env: False)
    fast_steps.clear()
    assert run_in_process(dqn, *flags, "--results-dir", str(tmp_path / "own")) == 0
    assert not fast_steps
    for seed in (42, 43, 44):
        rows = [without_wall_time(read_rows(folder_of(dqn, tmp_path / where, *flags) / f"seed_{seed}.csv"))
                for where in ("fast", "own")]
        assert rows[0] == rows[1]


def speed_page_steps() -> dict[int, float]:
    """docs/speed.md's dqn-actions table (benchmarks.dqn_actions): microseconds a DQN step by its
    actions, and A2C's on Reacher-v5 (key 0); and the share of A2C's step an action costs (key -1)."""
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parent.parent / "docs" / "speed.md").read_text()
    block = page.split("<!-- dqn-actions:start -->")[1].split("<!-- dqn-actions:end -->")[0]
    rows = re.findall(r"\| DQN on [^|]+ \| ([\d,]+) \| (\d+) \|", block)
    steps = {int(n.replace(",", "")): float(us) for n, us in rows}
    steps[0] = float(re.search(r"\| A2C on Reacher-v5, for scale \| \| (\d+) \|", block).group(1))
    steps[-1] = float(re.search(r"an action costs ([\d.]+) of A2C's step", block).group(1))
    return steps


def test_the_planner_weighs_a_dqn_step_by_its_grid_of_actions_as_measured():
    """CartPole's DQN step weighs what it did (4.2 policy-gradient steps with replay, 1.25 without);
    each action beyond its 2 adds the page's measured share of A2C's step on Reacher-v5: by hand,
    Pusher's 3^7 = 2,187 actions 4.2 + 2,185 x 0.0047 = 14.4695, Reacher's 5^2 = 25 4.3081."""
    parser = dqn.parser()

    def work(*flags: str) -> float:
        return parser.jobs(dqn.train, parser.parse_args(list(flags)))[0].work / 1_000_000

    measured = speed_page_steps()
    assert dqn.WORK_PER_ACTION == measured[-1]
    assert work() == 4.2 and work("--no-replay") == 1.25
    assert work("--env-id", "Pusher-v5", "--action-bins", "3") == pytest.approx(14.4695)
    assert work("--env-id", "Reacher-v5", "--action-bins", "5") == pytest.approx(4.3081)


def test_the_arm_experiments_longest_batch_goes_first_and_the_workers_end_together():
    """reproduce.py --robot-arm's batches on 2 workers, each run costing the page's measured time a
    step (a policy-gradient method's A2C's on Reacher-v5, PPO's ppo.work_per_step times it, DQN's its
    grid's): the planner gives out first the batch that takes longest, Pusher's DQN, and as each
    worker asks for the next batch when it is free (lab.running.workers), the busiest ends within 5%
    of an even split. With every DQN step weighed alike (no action term), Reacher's DQN goes first
    (and at these times the workers still end within 5%)."""
    from lab import planning

    import reproduce

    measured = speed_page_steps()
    args = reproduce.build_parser().parse_args(["--robot-arm", "--skip-main", "--workers", "2"])
    jobs = [job for env_jobs in reproduce.robot_arm_jobs(args).values() for job in env_jobs]
    assert {job.script for job in jobs} >= {"dqn.py", "ppo.py", "a2c.py"}

    def seconds(job) -> float:  # a run's time at the measured costs
        if job.script == "dqn.py":
            actions = envs.discrete_actions(job.args.env_id, job.args.action_bins)
            return job.args.total_steps * measured[actions]
        return job.args.total_steps * measured[0] * (job.work_per_step if job.script == "ppo.py" else 1.0)

    def schedule() -> tuple[tuple[str, bool], float]:
        batches, times = planning.batches(jobs, 2), [0.0, 0.0]
        longest = max(batches, key=lambda batch: sum(seconds(jobs[i]) for i in batch))
        for batch in batches:  # in its order, each batch to the first worker free
            times[times.index(min(times))] += sum(seconds(jobs[i]) for i in batch)
        first = jobs[batches[0][0]]
        return (f"{first.args.env_id} {first.script}", batches[0] == longest), max(times) / (sum(times) / 2)

    (first, longest_first), busiest = schedule()
    assert (first, longest_first) == ("Pusher-v5 dqn.py", True) and busiest < 1.05
    for job in jobs:
        if job.script == "dqn.py":
            job.work_per_step = 4.2
    (first, longest_first), busiest = schedule()
    assert (first, longest_first) == ("Reacher-v5 dqn.py", False) and busiest < 1.05
