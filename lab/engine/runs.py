"""``Runs``, the batch as a training script sees it, and ``execute``, which trains one batch.

A batch is R runs of one script whose networks have the same shapes (the seeds of ``--runs``, the
settings of a sweep). The script builds its stacked networks from ``init_generators()``, registers
what it learns with ``track(actor=..., ...)``, then steps the runs one of two ways:
- ``episodes(policy)``, for methods that update after each episode: rounds in which every running
  run samples one whole episode with its current policy (``EpisodeSampler``; runs whose episode
  ended wait for the others); the script makes one batched update, one step per run, and ``log``s;
- ``first_observations()``, ``step()``, ``log()`` and ``next_episodes()``, for methods that learn
  within an episode (DQN, ``StepDriver``);
- ``rollouts(policy)``, for a script with ``--num-envs`` and ``--num-steps`` (PPO): rounds in
  which every running run plays T steps of each of its E environments, cut mid-episode
  (``RolloutSampler``); the script makes one batched update and ``log``s each episode that ended.
After each update the ``Lifecycle`` checks the runs' health, writes their rows, evaluates the runs
that are due, and completes or checkpoints them, each through a part of its own in this package.
"""

from __future__ import annotations

from lab.engine.batch import Batch, Generators
from lab.engine.ledger import Ledger, StopNow
from lab.engine.lifecycle import KEPT, Lifecycle, OnEnd
from lab.engine.logbook import Logbook
from lab.engine.provenance import process_state, run_info
from lab.engine.reporting import Report
from lab.engine.rollouts import RolloutSampler
from lab.engine.sampler import EpisodeSampler
from lab.engine.stepper import StepDriver
from lab.envs import EnvPool
from lab.episodes import Episodes, Rollout
from lab.files.record import keep_for_resume, record_failure
from lab.files.writing import RunFileError
from lab.planning import Job

from collections.abc import Callable, Iterator
from types import SimpleNamespace

import numpy as np
import torch
from torch import nn


class Runs:
    """The R runs of one batch: ``args`` holds each run's flags as arrays ``(R,)``, ``shared(name)``
    a flag that every run of the batch has the same (a network size).

    What a script reads of the runs' state is its own: ``episode``, ``env_steps``, ``in_episode``
    and ``stepped`` are copies, made as they are read (read them again after a ``step``), and the
    observations that ``first_observations``, ``step`` and ``next_episodes`` return are arrays the
    engine does not write again (``tests/test_engine_state.py``). Shared on purpose: ``rngs``, each
    run's generators, which the script draws from (DQN's exploration and replay)."""

    def __init__(self, jobs: list[Job], should_stop: Callable[[], bool], report: Report,
                 on_end: OnEnd | None = None) -> None:
        self.batch = Batch(jobs)
        self.jobs, self.size, self.args, self.rngs = jobs, self.batch.size, self.batch.args, self.batch.rngs
        per_run = self.batch.shared("num_envs") if hasattr(self.args, "num_envs") else None  # rollouts' E
        self.envs = EnvPool(jobs[0].args.env_id, self.size, [j.seed for j in jobs], per_run,
                            getattr(jobs[0].args, "action_bins", None))  # DQN's grid, if any
        self.obs_dim, self.action_space = self.envs.obs_dim, self.envs.action_space
        self.continuous, self.n_actions = self.envs.continuous, self.envs.n_actions
        self.ledger, self.logbook = Ledger(self.size, self.obs_dim, should_stop), Logbook(self.size)
        self.roller = None if per_run is None else RolloutSampler(self.envs, self.ledger, self.rngs.actions)
        self.lifecycle = Lifecycle(self.batch, self.envs, self.ledger, self.logbook, report, on_end,
                                   {} if self.roller is None else {"rollouts": self.roller})
        self.sampler = EpisodeSampler(self.envs, self.ledger, self.rngs.actions)
        self.stepper = StepDriver(self.envs, self.ledger)

    # -- what a training script uses ------------------------------------------------------------
    @property
    def episode(self) -> np.ndarray:
        """Each run's current (or last) episode's number ``(R,)``: a copy."""
        return self.ledger.episode.copy()

    @property
    def env_steps(self) -> np.ndarray:
        """Each run's environment steps so far ``(R,)``: a copy."""
        return self.ledger.env_steps.copy()

    @property
    def in_episode(self) -> np.ndarray:
        """Whose episode is under way ``(R,)`` bool: a copy."""
        return self.ledger.in_episode.copy()

    @property
    def stepped(self) -> np.ndarray:
        """Who took the last ``step`` ``(R,)`` bool: a copy."""
        return self.ledger.stepped.copy()

    def init_generators(self) -> list[torch.Generator]:
        """One torch generator per run, seeded with the run's seed: its networks' initial weights."""
        return self.batch.init_generators()

    def streams(self, purpose: int) -> Generators:
        """Each run's generator for a purpose of ``lab.streams`` that the script draws from itself
        (``MINIBATCHES``), independent of every other stream of the run. Track it
        (``runs.track(..., name=generators)``): its state is then checkpointed with the run."""
        return self.batch.streams(purpose)

    def shared(self, name: str):
        """A flag that every run of the batch has the same value of (the batch is built so)."""
        return self.batch.shared(name)

    def track(self, actor: nn.Module | None = None, **others) -> None:
        """Register what the runs learn: ``actor``, the network that acts (evaluated, saved as the
        model's actor, its gradient checked by ``--stop-grad-norm``), and the other stacked objects
        (networks, the optimiser, a replay buffer), each with ``run_state(r)`` and
        ``load_run_state(r, state)``. They are checkpointed per run and restored for the runs that
        resume (one whose checkpoint does not fit them fails); the networks' parameters are checked
        for non-finite values after every update."""
        self.lifecycle.track(actor, others)

    def episodes(self, policy: nn.Module, steps: np.ndarray | None = None) -> Iterator[Episodes]:
        """Rounds in which every running run samples one whole episode with ``policy`` (its own
        net of it), until every run has taken its ``--total-steps`` (or a stop is requested, between
        two updates). A run that has its ``--episodes-per-update`` episodes since its last update
        (and, with ``steps (R,)``, at least ``steps[k]`` environment steps in them: a batch of
        whole episodes, PPO's) updates now: they are yielded, one ``Episodes`` for all such runs of
        the round, padded to the power of two of its longest episode. The script updates and logs,
        then asks for the next round, which writes the rows."""
        self.lifecycle.begin()
        per_update = getattr(self.args, "episodes_per_update", np.ones(self.size, dtype=np.int64))
        at_least = np.zeros(self.size, dtype=np.int64) if steps is None else np.asarray(steps)
        waiting: list[list[tuple]] = [[] for _ in range(self.size)]  # each run's episodes since its update
        taken = [0] * self.size  # the environment steps of those episodes
        while True:
            runs = self.ledger.to_continue(unfinished=[k for k in range(self.size) if waiting[k]])
            if not runs:
                return
            for k, episode in zip(runs, self.sampler.collect(policy, runs), strict=True):
                self.logbook.played(k, *self.ledger.end(k))
                waiting[k].append(episode)
                taken[k] += len(episode[2])
            updating = [k for k in runs if len(waiting[k]) >= per_update[k] and taken[k] >= at_least[k]]
            if not updating:
                continue
            rows = [k for k in updating for _ in waiting[k]]
            args = SimpleNamespace(**{name: values[rows] for name, values in vars(self.args).items()})
            played = [episode for k in updating for episode in waiting[k]]
            yield Episodes.of(rows, self.size, *map(list, zip(*played, strict=True)), args)
            for k in updating:
                waiting[k], taken[k] = [], 0
            self.lifecycle.episodes_ended(updating)

    def rollouts(self, policy: nn.Module) -> Iterator[Rollout]:
        """Rounds in which every running run plays a rollout with ``policy`` (its own net of it):
        ``--num-steps`` T steps of each of its ``--num-envs`` E environments, until every run has
        taken its ``--total-steps`` (or a stop is requested, between two rollouts). Each round's
        rollouts are yielded as one ``Rollout``; the script updates, then ``log``s every episode
        that ended in it (``Rollout.rows``), and the next round writes their rows."""
        self.lifecycle.begin()
        steps = self.shared("num_steps")
        while True:
            runs = self.ledger.to_continue()
            if not runs:
                return
            played = self.roller.collect(policy, runs, steps)
            rows = []
            for k, ended in zip(runs, played.episodes, strict=True):
                for row in self.ledger.rolled(k, steps * self.roller.per_run, ended):
                    self.logbook.played(k, *row)
                    rows.append(k)
            args = SimpleNamespace(**{name: values[runs] for name, values in vars(self.args).items()})
            yield Rollout.of(runs, self.size, played, rows, args)
            self.lifecycle.episodes_ended(runs)

    def first_observations(self) -> np.ndarray:
        """Start every running run's first episode; returns each run's observation ``(R, obs_dim)``."""
        self.lifecycle.begin()
        self.stepper.start(self.ledger.to_continue())
        return self.ledger.obs.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One environment step of every run whose episode is under way (``stepped`` says which),
        with its action from ``actions (R,)``. Returns ``next_obs (R, obs_dim)``, ``rewards (R,)``,
        ``terminated (R,)`` and ``truncated (R,)``; for the runs that did not step, ``next_obs`` holds
        their last observation and the others zeros."""
        return self.stepper.step(actions)

    def log(self, runs: list[int] | np.ndarray, **metrics) -> None:
        """The metrics of the episodes of ``runs`` that just ended: one sequence (a tensor, an array
        or a list) per metric, a value per run (None: nothing to report). The rows are written when
        the next round (``episodes``) or the next steps (``next_episodes``) are asked for, after the
        update."""
        self.logbook.log(runs, metrics)

    def next_episodes(self) -> np.ndarray:
        """Write the rows of the episodes logged since the last call, then start the next episode of
        each of those runs that goes on. Returns each run's current observation ``(R, obs_dim)``."""
        ended = self.logbook.logged_runs()
        if ended:
            for k in ended:
                self.logbook.played(k, *self.ledger.end(k))
            self.lifecycle.episodes_ended(ended)
            if not self.ledger.stop_requested():
                self.stepper.start([k for k in ended if self.ledger.running(k)])
        return self.ledger.obs.copy()


def not_set_up(jobs: list[Job], error: str, on_end: OnEnd | None) -> list[tuple[str, str]]:
    """A batch whose set-up raised ``error``: each run fails, with the error in its JSON and to
    ``on_end``, as any run that ends. A resumed run keeps its files as they were, to resume once the
    cause is mended. Returns how each ended."""
    state, ended = process_state(), []
    for k, job in enumerate(jobs):
        message = error
        try:
            if job.files.checkpoint.exists():
                message += KEPT
                keep_for_resume(job.files, message)
            else:
                record_failure(job.files, run_info(job, state), message)
        except RunFileError:  # its JSON cannot be written: the error still reaches the user
            pass
        if on_end is not None:
            on_end(k, "failed", message)
        ended.append(("failed", message))
    return ended


def execute(jobs: list[Job], should_stop: Callable[[], bool], report: Report,
            on_end: OnEnd | None = None) -> list[tuple[str, str | None]]:
    """Train one batch of jobs to their end; returns how each ended: (status, error)."""
    torch.set_num_threads(1)
    try:
        runs = Runs(jobs, should_stop, report, on_end)
    except Exception as exc:  # the batch could not be set up (an environment that cannot be made)
        return not_set_up(jobs, f"{type(exc).__name__}: {exc}", on_end)
    lifecycle = runs.lifecycle
    try:
        lifecycle.start()
        jobs[0].train(runs)
        lifecycle.close()
    except StopNow:
        lifecycle.stop_now()
    except Exception as exc:  # recorded in each run's JSON
        lifecycle.abort(f"{type(exc).__name__}: {exc}")
        lifecycle.close()
    finally:
        lifecycle.release()
    return runs.ledger.outcomes()
