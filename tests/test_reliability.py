"""Bad input, never overwriting, interruptions, crashes and numerical faults, for batches of runs."""

from lab import cli, engine, launch, planning
from lab.files.writing import RunFileError, write_json
from lab.naming import Identity
from lab.running import progress

import argparse
import json
import os
import signal
from pathlib import Path

import broken_env
import pytest
import torch
from helpers import (
    folder_of,
    read_json,
    read_rows,
    run_in_process,
    run_script,
    start,
    stop,
    wait_for_rows,
    without_wall_time,
)

import a2c
import a2c_entropy
import actor_critic
import common
import dqn
import evaluate
import plot_results
import ppo
import reinforce
import reproduce
import sweep

BAD_FLAGS = [
    (a2c, ["--total-steps", "0"], "--total-steps"),
    (a2c, ["--runs", "0"], "--runs"),
    (a2c, ["--hidden-size", "0"], "--hidden-size"),
    (a2c, ["--n-step", "0"], "--n-step"),
    (a2c, ["--workers", "0"], "--workers"),
    (a2c, ["--lr", "0"], "--lr"),
    (a2c, ["--lr", "abc"], "--lr"),
    (reinforce, ["--gamma", "0"], "--gamma"),
    (reinforce, ["--gamma", "1.5"], "--gamma"),
    (reinforce, ["--seed", "-1"], "--seed"),
    (a2c_entropy, ["--entropy-coef", "-0.1"], "--entropy-coef"),
    (actor_critic, ["--env-id", "NoSuchEnv-v0"], "--env-id"),
    (dqn, ["--env-id", "Pendulum-v1"], "--env-id"),  # continuous actions
    (actor_critic, ["--env-id", "no_such_module:Env-v0"], "--env-id"),  # gym.make's module:id form
    (reinforce, ["--n-step", "3"], "--n-step"),  # REINFORCE has no critic
    (dqn, ["--exploration-fraction", "0"], "--exploration-fraction"),
    (dqn, ["--end-e", "1.5"], "--end-e"),
    (dqn, ["--train-freq", "0"], "--train-freq"),
    (dqn, ["--learning-starts", "-5"], "--learning-starts"),
]


@pytest.mark.parametrize("script, flags, named", BAD_FLAGS)
def test_bad_flag_one_line_exit_2_nothing_written(tmp_path, capsys, script, flags, named):
    results = tmp_path / "results"
    assert run_in_process(script, *flags, "--results-dir", str(results)) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], lines
    assert not results.exists()


def test_a_bad_flag_through_the_command_line_is_one_line_and_no_traceback(tmp_path):
    # a fresh interpreter (not helpers.run_command): what a user sees includes what the imports print
    result = run_script("a2c.py", "--lr", "abc", "--results-dir", str(tmp_path / "results"))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "--lr" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "results").exists()


def small_run(results: Path, *extra: str, script=a2c, steps: str = "2000") -> int:
    return run_in_process(script, "--total-steps", steps, "--runs", "1", "--results-dir", str(results),
                          "--quiet", *extra)


def snapshot(folder: Path) -> dict:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_completed_runs_are_skipped_and_untouched(tmp_path, capsys):
    assert small_run(tmp_path) == 0
    folder = tmp_path / "CartPole-v1" / "a2c-total_steps=2000"
    before = snapshot(folder)
    capsys.readouterr()
    assert small_run(tmp_path) == 0
    err = capsys.readouterr().err
    assert "already completed" in err and "--force" in err
    assert snapshot(folder) == before


def test_existing_failed_run_is_refused_until_force(tmp_path, capsys):
    assert small_run(tmp_path, "--lr", "1e30") == 1  # diverges: a failed run
    folder = tmp_path / "CartPole-v1" / "a2c-lr=1e+30,total_steps=2000"
    before = snapshot(folder)
    capsys.readouterr()
    assert small_run(tmp_path, "--lr", "1e30") == 2
    err = capsys.readouterr().err
    assert "--force" in err and "failed" in err and len(err.strip().splitlines()) == 1
    assert snapshot(folder) == before
    # marked, so that a run anew shows: its start_time may fall in the same second as the first's
    (folder / "seed_42.json").write_text(json.dumps({**read_json(folder / "seed_42.json"), "marked": True}))
    assert small_run(tmp_path, "--lr", "1e30", "--force") == 1  # run anew (and diverges again)
    assert "marked" not in read_json(folder / "seed_42.json")


def test_runs_of_other_flags_go_to_their_own_folder(tmp_path, capsys):
    assert small_run(tmp_path) == 0
    folder = tmp_path / "CartPole-v1" / "a2c-total_steps=2000"
    before = snapshot(folder)
    assert small_run(tmp_path, "--lr", "0.001") == 0  # not refused: its flags name another folder
    assert "a2c-lr=0.001,total_steps=2000; plot it" in capsys.readouterr().out
    assert snapshot(folder) == before
    other = read_json(tmp_path / "CartPole-v1" / "a2c-lr=0.001,total_steps=2000" / "seed_42.json")
    assert other["status"] == "completed" and other["config"]["lr"] == 0.001


def test_other_configuration_in_a_folder_named_by_hand_is_refused(tmp_path):
    """A folder that its runs' flags do not name (a sweep's --name, reproduce.py's methods) may hold
    runs of other flags: those are refused, naming each flag that differs."""
    assert small_run(tmp_path) == 0
    parser = a2c.parser()
    args = parser.parse_args(["--total-steps", "2000", "--runs", "1", "--lr", "0.001",
                              "--results-dir", str(tmp_path)])
    by_hand = Identity("a2c", (("total_steps", "2000"),))  # not its flags' folder, a2c-lr=0.001,...
    planned = planning.plan(parser.jobs(a2c.train, args, identity=by_hand), force=False)
    assert "lr 0.0005 there, 0.001 now" in planned.error and "--force" in planned.error


def test_nan_stops_the_run_with_the_step_and_quantity(tmp_path):
    assert small_run(tmp_path, "--lr", "1e30", script=reinforce) == 1
    folder = folder_of(reinforce, tmp_path, "--total-steps", "2000", "--lr", "1e30")
    info = read_json(folder / "seed_42.json")
    assert info["status"] == "failed"
    assert "nan" in info["error"] and "env step" in info["error"]
    rows = read_rows(folder / "seed_42.csv")
    assert len(rows) >= 1 and info["episodes"] == len(rows) + 1  # the failing episode is not logged


def test_a_nan_in_one_run_fails_it_alone_and_the_others_go_on(tmp_path):
    """Two settings of a sweep train in one batch; the diverging one fails, the other completes with
    the rows it has alone."""
    flags = ["a2c", "--grid", "lr=5e-4,1e30", "--runs", "1", "--total-steps", "3000", "--workers", "1",
             "--quiet", "--results-dir", str(tmp_path / "sweep")]
    assert sweep.main(flags) == 1
    root = tmp_path / "sweep" / "sweeps" / "a2c-total_steps=3000-lr" / "CartPole-v1"
    assert read_json(root / "lr=1e30" / "seed_42.json")["status"] == "failed"
    assert read_json(root / "lr=5e-4" / "seed_42.json")["status"] == "completed"
    assert small_run(tmp_path / "alone", steps="3000") == 0
    alone = read_rows(tmp_path / "alone" / "CartPole-v1" / "a2c-total_steps=3000" / "seed_42.csv")
    assert without_wall_time(read_rows(root / "lr=5e-4" / "seed_42.csv")) == without_wall_time(alone)


def crashing_train(runs: engine.Runs) -> None:
    policy = common.policy_network(runs.obs_dim, runs.action_space, 8, runs.init_generators())
    runs.track(actor=policy)
    for episodes in runs.episodes(policy):
        if runs.episode[0] == 3:
            raise RuntimeError("boom")
        runs.log(episodes.rows, loss=torch.zeros(len(episodes.rows)))


def test_a_crash_leaves_every_run_of_the_batch_failed_with_the_error_and_the_csv(tmp_path):
    parser = cli.build_parser("test", "")
    args = parser.parse_args(["--total-steps", "1000", "--results-dir", str(tmp_path), "--runs", "2"])
    jobs = parser.jobs(crashing_train, args, identity=Identity("crashing"))
    ended = engine.execute(jobs, lambda: False, lambda steps, returns: None)
    assert ended == [("failed", "RuntimeError: boom")] * 2
    for job in jobs:
        info = read_json(job.files.json)
        assert info["status"] == "failed" and info["error"] == "RuntimeError: boom"
        assert len(read_rows(job.files.csv)) == 2


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_batch_that_cannot_be_set_up_fails_each_run_with_its_error_in_one_line(tmp_path, capsys, workers):
    """Its environment cannot be made, which no check of the flags foresaw (``launch.launch``, past
    ``--env-id``'s check): in this process or on workers, each run fails with the error, in one line
    and in its JSON, and the command exits 1."""
    parser = a2c.parser()
    args = parser.parse_args(["--env-id", "tests.broken_env:Unmakeable-v0", "--total-steps", "500", "--runs",
                              "2", "--workers", workers, "--results-dir", str(tmp_path), "--quiet"])
    jobs = parser.jobs(a2c.train, args)
    assert launch.launch(jobs, args, parser) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    error = f"RuntimeError: {broken_env.ERROR}"
    assert lines == [f"{job.describe()}: failed: {error} (details in {job.files.json})" for job in jobs]
    for job in jobs:
        info = read_json(job.files.json)
        assert info["status"] == "failed" and info["error"] == error
        assert info["seed"] == job.seed and info["config"]["env_id"] == "tests.broken_env:Unmakeable-v0"


def test_json_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "seed_0.json"
    write_json(path, {"status": "running"})

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(RunFileError, match="seed_0.json.tmp: disk full"):
        write_json(path, {"status": "completed", "big": list(range(1000))})
    assert json.loads(path.read_text()) == {"status": "running"}


def test_sigterm_stops_every_worker_and_each_run_says_so(tmp_path):
    folder = tmp_path / "CartPole-v1" / "actor_critic"
    proc = start("actor_critic.py", tmp_path, "--total-steps", "1000000", "--runs", "3", "--workers", "2")
    wait_for_rows([folder / f"seed_{seed}.csv" for seed in (42, 43, 44)], 50)
    assert stop(proc, signal.SIGTERM) == 128 + signal.SIGTERM, proc.stderr.read()
    for seed in (42, 43, 44):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "interrupted"
        assert info["episodes"] == len(read_rows(folder / f"seed_{seed}.csv"))
        assert (folder / f"seed_{seed}.ckpt").exists()


def test_checked_flag_types_reject_what_they_should():
    with pytest.raises(argparse.ArgumentTypeError):
        cli.unit_interval("0")
    assert cli.unit_interval("1") == 1.0
    with pytest.raises(argparse.ArgumentTypeError):
        cli.positive_float("nan")


def test_each_help_shows_each_default_once():
    parsers = [m.parser() for m in (reinforce, actor_critic, a2c, a2c_entropy, ppo, dqn)]
    parsers += [sweep.build_parser(), plot_results.build_parser(), reproduce.build_parser()]
    for parser in parsers:
        for action in parser._actions:
            text = parser.formatter_class(parser.prog)._expand_help(action) if action.help else ""
            assert text.count("default") <= 1 and "default: None" not in text, (parser.prog, text)
            assert "default: False" not in text and "default: True" not in text, (parser.prog, text)


def test_each_help_has_an_example_and_takes_no_abbreviation():
    parsers = [m.parser() for m in (reinforce, actor_critic, a2c, a2c_entropy, ppo, dqn)]
    parsers += [sweep.build_parser(), plot_results.build_parser(), reproduce.build_parser(),
                evaluate.build_parser()]
    for parser in parsers:
        assert not parser.allow_abbrev and f"python {parser.prog}" in parser.format_help(), parser.prog
    result = run_script("a2c.py", "--total-step", "100", "--runs", "1", "--quiet")
    assert result.returncode == 2 and "--total-step" in result.stderr and "Traceback" not in result.stderr


def test_launch_puts_the_signal_handlers_back(tmp_path):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert small_run(tmp_path) == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def a_train(**fault):
    """A REINFORCE-like loop with one fault: no track(), a missing log, changed metrics, an early end."""

    def train(runs: engine.Runs) -> None:
        policy = common.policy_network(runs.obs_dim, runs.action_space, 8, runs.init_generators())
        if not fault.get("untracked"):
            runs.track(actor=policy)
        for episodes in runs.episodes(policy):
            if fault.get("stop_at") == runs.episode[0]:
                return
            if fault.get("unlogged") == runs.episode[0]:
                continue
            name = "other" if fault.get("renamed") == runs.episode[0] else "loss"
            runs.log(episodes.rows, **{name: [0.0] * len(episodes.rows)})

    return train


@pytest.mark.parametrize("fault, error", [
    ({"untracked": True}, "the script must call runs.track() before it steps the runs"),
    ({"unlogged": 3}, "the training loop must log every episode of every run"),
    ({"renamed": 3}, "logged metrics ('other',), expected ('loss',)"),
    ({"stop_at": 3}, "the training loop ended before the run's --total-steps"),
])
def test_the_contract_of_runs_log_and_track(tmp_path, fault, error):
    parser = cli.build_parser("test", "")
    args = parser.parse_args(["--total-steps", "1000", "--results-dir", str(tmp_path), "--runs", "2"])
    ended = engine.execute(parser.jobs(a_train(**fault), args, identity=Identity("faulty")), lambda: False,
                           lambda steps, returns: None)
    assert [status for status, _ in ended] == ["failed"] * 2
    assert all(error in message for _, message in ended), ended


def test_a_run_stopped_before_its_first_episode_resumes_from_its_checkpoint_at_episode_0(tmp_path):
    parser = a2c.parser()
    flags = ["--total-steps", "1500", "--runs", "2", "--results-dir", str(tmp_path / "a"), "--quiet"]
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    assert engine.execute(jobs, lambda: True, lambda steps, returns: None) == [("interrupted", None)] * 2
    assert all(job.files.checkpoint.exists() and not read_rows(job.files.csv) for job in jobs)
    assert run_in_process(a2c, *flags) == 0
    assert run_in_process(a2c, *flags[:-3], "--results-dir", str(tmp_path / "b")) == 0
    for job in jobs:
        info = read_json(job.files.json)
        assert info["status"] == "completed" and info["resumed_at_episode"] == [0]
        assert job.files.csv.read_text().count("episode,") == 1  # one header
        fresh = tmp_path / "b" / "CartPole-v1" / job.folder.name / f"seed_{job.seed}.csv"
        assert without_wall_time(read_rows(job.files.csv)) == without_wall_time(read_rows(fresh))


def test_a_resumed_commands_progress_bar_starts_where_its_runs_stand_and_ends_full(tmp_path, monkeypatch):
    """It started at 0 and ended short by the steps the runs had before: at 80% for runs resumed
    at a fifth of their steps."""
    flags = ["--total-steps", "3000", "--runs", "2", "--workers", "1", "--results-dir", str(tmp_path)]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    calls = iter(range(1_000_000))
    stopped = engine.execute(jobs, lambda: next(calls) >= 30, lambda steps, returns: None)
    assert stopped == [("interrupted", None)] * 2
    done = sum(read_json(job.files.json)["env_steps"] for job in jobs)
    assert 0 < done < 6000
    bars = []
    close = progress.Progress.close

    def closing(self):
        bars.append((self.bar.initial, self.bar.n, self.bar.total))
        close(self)

    monkeypatch.setattr(progress.Progress, "close", closing)
    assert run_in_process(a2c, *flags) == 0  # resumed, with its progress bar (no --quiet)
    assert bars == [(done, 6000, 6000)]


def test_an_interrupt_tells_each_runs_story(tmp_path, capsys, monkeypatch):
    """Two runs, in two batches, stopped while the first trains: each gets its line (the first
    interrupted, the second not started, the issue's run with "no line and no files"), the bar
    counts no run as finished, and the same command again names the episode each resumes at: the
    one after the interrupted run's last row, from its CSV."""
    from lab.running.workers import run_jobs

    bars = []
    close = progress.Progress.close

    def closing(self):
        bars.append((self.done, self.runs))
        close(self)

    monkeypatch.setattr(progress.Progress, "close", closing)
    parser = a2c.parser()
    flags = ["--total-steps", "1500", "--runs", "2", "--results-dir", str(tmp_path), "--quiet",
             "--workers", "1", "--eval-every", "0", "--final-eval-episodes", "0"]
    args = parser.parse_args(flags)
    calls = iter(range(1_000_000))

    def interrupted_runner(todo, _stop):  # one batch at a time; the stop comes within the first
        return run_jobs(todo, 1, True, lambda: next(calls) >= 30, largest_batch=1)

    assert launch.launch(parser.jobs(a2c.train, args), args, parser, runner=interrupted_runner) == 130
    folder = folder_of(a2c, tmp_path, *flags)
    assert capsys.readouterr().err.splitlines() == [
        f"{folder.name} seed 42: interrupted at {folder}/seed_42.csv; run the same command again to resume",
        f"{folder.name} seed 43: not started: the command was stopped before it began; run the same "
        "command again to train it"]
    assert bars == [(0, 2)] and not (folder / "seed_43.json").exists()
    rows = read_rows(folder / "seed_42.csv")
    assert run_in_process(a2c, *flags) == 0
    notes = capsys.readouterr().err.splitlines()
    assert notes == [f"{folder.name} seed 42: resuming the run interrupted in {folder} at episode "
                     f"{len(rows) + 1:,}, from its checkpoint after episode {len(rows):,} "
                     f"({int(rows[-1]['env_steps']):,} env steps)"]
    assert bars[1] == (2, 2)
