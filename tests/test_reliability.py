"""Bad input, never overwriting, interruptions, crashes and numerical faults, for batches of runs."""

import argparse
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
import torch
from helpers import read_json, read_rows, run_in_process, run_script, start, wait_for_rows, without_wall_time

import a2c
import a2c_entropy
import actor_critic
import cli
import common
import dqn
import engine
import reinforce
import sweep
from runfiles import RunFileError, write_json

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
    (actor_critic, ["--env-id", "Pendulum-v1"], "--env-id"),  # continuous actions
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
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    capsys.readouterr()
    assert small_run(tmp_path) == 0
    err = capsys.readouterr().err
    assert "already completed" in err and "--force" in err
    assert snapshot(folder) == before


def test_existing_failed_run_is_refused_until_force(tmp_path, capsys):
    assert small_run(tmp_path, "--lr", "1e30") == 1  # diverges: a failed run
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    capsys.readouterr()
    assert small_run(tmp_path, "--lr", "1e30") == 2
    err = capsys.readouterr().err
    assert "--force" in err and "failed" in err and len(err.strip().splitlines()) == 1
    assert snapshot(folder) == before
    assert small_run(tmp_path, "--force") == 0
    assert read_json(folder / "seed_42.json")["status"] == "completed"


def test_other_configuration_in_the_same_place_is_refused(tmp_path, capsys):
    assert small_run(tmp_path) == 0
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    capsys.readouterr()
    assert small_run(tmp_path, "--lr", "0.001") == 2
    err = capsys.readouterr().err
    assert "lr" in err and "--force" in err
    assert snapshot(folder) == before


def test_nan_stops_the_run_with_the_step_and_quantity(tmp_path):
    assert small_run(tmp_path, "--lr", "1e30", script=reinforce) == 1
    folder = tmp_path / "CartPole-v1" / "reinforce"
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
    root = tmp_path / "sweep" / "sweeps" / "a2c-lr" / "CartPole-v1"
    assert read_json(root / "lr=1e30" / "seed_42.json")["status"] == "failed"
    assert read_json(root / "lr=5e-4" / "seed_42.json")["status"] == "completed"
    assert small_run(tmp_path / "alone", steps="3000") == 0
    alone = read_rows(tmp_path / "alone" / "CartPole-v1" / "a2c" / "seed_42.csv")
    assert without_wall_time(read_rows(root / "lr=5e-4" / "seed_42.csv")) == without_wall_time(alone)


def crashing_train(runs: engine.Runs) -> None:
    policy = common.policy_network(runs.obs_dim, runs.n_actions, 8, runs.init_generators())
    runs.track(policy=policy)
    for episodes in runs.episodes(policy):
        if runs.episode[0] == 3:
            raise RuntimeError("boom")
        runs.log(episodes.members, loss=torch.zeros(len(episodes.members)))


def test_a_crash_leaves_every_run_of_the_batch_failed_with_the_error_and_the_csv(tmp_path):
    parser = cli.build_parser("test", "")
    args = parser.parse_args(["--total-steps", "1000", "--results-dir", str(tmp_path), "--runs", "2"])
    jobs = parser.jobs(crashing_train, args, name="crashing")
    ended = engine.execute(jobs, lambda: False, lambda steps, returns: None)
    assert ended == [("failed", "RuntimeError: boom")] * 2
    for job in jobs:
        info = read_json(job.files.json)
        assert info["status"] == "failed" and info["error"] == "RuntimeError: boom"
        assert len(read_rows(job.files.csv)) == 2


def test_json_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "seed_0.json"
    write_json(path, {"status": "running"})

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(RunFileError, match="seed_0.json.tmp: disk full"):
        write_json(path, {"status": "completed", "big": list(range(1000))})
    assert json.loads(path.read_text()) == {"status": "running"}


def stop(proc: subprocess.Popen, sig: int) -> int:
    """Send ``sig``; the exit status. (How soon it stops is not timed: the runs' counters show that
    they stopped early, at an episode's end.)"""
    proc.send_signal(sig)
    proc.wait(timeout=120)
    return proc.returncode


RESUMABLE = {  # script: (results folder, flags); DQN's replay buffers and target networks are restored too
    "a2c.py": ("a2c", ["--total-steps", "15000"]),
    "dqn.py": ("dqn_replay_target", ["--total-steps", "6000", "--learning-starts", "500",
                                     "--train-freq", "4", "--target-update", "100"]),
}


@pytest.mark.parametrize("script", RESUMABLE)
def test_sigint_keeps_finished_episodes_and_the_rerun_resumes_exactly(tmp_path, script):
    """A batch of two runs interrupted together; the same command resumes both, and their rows are
    those of runs never interrupted."""
    name, steps = RESUMABLE[script]
    flags = [*steps, "--runs", "2", "--seed", "3", "--workers", "1"]
    total = int(steps[1])
    folder = tmp_path / "a" / "CartPole-v1" / name
    csvs = [folder / "seed_3.csv", folder / "seed_4.csv"]
    proc = start(script, tmp_path / "a", *flags)
    wait_for_rows(csvs, 100)
    assert stop(proc, signal.SIGINT) == 130, proc.stderr.read()
    interrupted_at = []
    for seed, path in zip((3, 4), csvs, strict=True):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "interrupted" and (folder / f"seed_{seed}.ckpt").exists()
        assert path.read_text().endswith("\n")  # whole lines only
        rows = read_rows(path)
        assert len(rows) == info["episodes"] >= 100
        assert int(rows[-1]["env_steps"]) == info["env_steps"] < total
        interrupted_at.append(len(rows))
    # the same command again continues from the last finished episodes ...
    resumed = run_script(script, "--results-dir", str(tmp_path / "a"), "--quiet", *flags)
    assert resumed.returncode == 0 and "resuming" in resumed.stderr
    for seed, episodes in zip((3, 4), interrupted_at, strict=True):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "completed" and info["resumed_at_episode"] == [episodes]
        assert not (folder / f"seed_{seed}.ckpt").exists()
    # ... and writes exactly the rows of runs that were never interrupted
    assert run_in_process(dqn if script == "dqn.py" else a2c, "--results-dir", str(tmp_path / "b"),
                          "--quiet", *flags) == 0
    for seed in (3, 4):
        assert without_wall_time(read_rows(folder / f"seed_{seed}.csv")) == without_wall_time(
            read_rows(tmp_path / "b" / "CartPole-v1" / name / f"seed_{seed}.csv"))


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
