"""Bad input, never overwriting, interruptions, crashes and numerical faults."""

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT, read_json, read_rows, run_script, without_wall_time

import common

BAD_FLAGS = [
    ("a2c.py", ["--total-steps", "0"], "--total-steps"),
    ("a2c.py", ["--runs", "0"], "--runs"),
    ("a2c.py", ["--hidden-size", "0"], "--hidden-size"),
    ("a2c.py", ["--n-step", "0"], "--n-step"),
    ("a2c.py", ["--workers", "0"], "--workers"),
    ("a2c.py", ["--lr", "0"], "--lr"),
    ("a2c.py", ["--lr", "abc"], "--lr"),
    ("reinforce.py", ["--gamma", "0"], "--gamma"),
    ("reinforce.py", ["--gamma", "1.5"], "--gamma"),
    ("reinforce.py", ["--seed", "-1"], "--seed"),
    ("a2c_entropy.py", ["--entropy-coef", "-0.1"], "--entropy-coef"),
    ("actor_critic.py", ["--env-id", "NoSuchEnv-v0"], "--env-id"),
    ("actor_critic.py", ["--env-id", "Pendulum-v1"], "--env-id"),  # continuous actions
    ("reinforce.py", ["--n-step", "3"], "--n-step"),  # REINFORCE has no critic
    ("dqn.py", ["--exploration-fraction", "0"], "--exploration-fraction"),
    ("dqn.py", ["--end-e", "1.5"], "--end-e"),
    ("dqn.py", ["--train-freq", "0"], "--train-freq"),
    ("dqn.py", ["--learning-starts", "-5"], "--learning-starts"),
]


@pytest.mark.parametrize("script, flags, named", BAD_FLAGS)
def test_bad_flag_one_line_exit_2_nothing_written(tmp_path, script, flags, named):
    results = tmp_path / "results"
    result = run_script(script, *flags, "--results-dir", str(results))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not results.exists()


def small_run(results: Path, *extra: str, script: str = "a2c.py", steps: str = "2000"):
    return run_script(script, "--total-steps", steps, "--runs", "1", "--results-dir", str(results),
                      "--quiet", *extra)


def snapshot(folder: Path) -> dict:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_completed_runs_are_skipped_and_untouched(tmp_path):
    assert small_run(tmp_path).returncode == 0
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    again = small_run(tmp_path)
    assert again.returncode == 0
    assert "already completed" in again.stderr and "--force" in again.stderr
    assert snapshot(folder) == before


def test_existing_failed_run_is_refused_until_force(tmp_path):
    assert small_run(tmp_path, "--lr", "1e30").returncode == 1  # diverges: a failed run
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    refused = small_run(tmp_path, "--lr", "1e30")
    assert refused.returncode == 2 and "--force" in refused.stderr and "failed" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    assert snapshot(folder) == before
    forced = small_run(tmp_path, "--force")
    assert forced.returncode == 0
    assert read_json(folder / "seed_42.json")["status"] == "completed"


def test_other_configuration_in_the_same_place_is_refused(tmp_path):
    assert small_run(tmp_path).returncode == 0
    folder = tmp_path / "CartPole-v1" / "a2c"
    before = snapshot(folder)
    refused = small_run(tmp_path, "--lr", "0.001")
    assert refused.returncode == 2 and "lr" in refused.stderr and "--force" in refused.stderr
    assert snapshot(folder) == before


def test_nan_stops_the_run_with_the_step_and_quantity(tmp_path):
    result = small_run(tmp_path, "--lr", "1e30", script="reinforce.py")
    assert result.returncode == 1
    folder = tmp_path / "CartPole-v1" / "reinforce"
    info = read_json(folder / "seed_42.json")
    assert info["status"] == "failed"
    assert "nan" in info["error"] and "env step" in info["error"]
    rows = read_rows(folder / "seed_42.csv")
    assert len(rows) >= 1 and info["episodes"] == len(rows) + 1  # the failing episode is not logged
    assert "failed" in result.stderr


def crashing_train(args, run):
    for _ in run.episodes(common.FastPolicy(common.policy_network(run.obs_dim, run.n_actions, 8))):
        if run.episode == 3:
            raise RuntimeError("boom")
        run.log(loss=0.0)


def make_job(tmp_path, train, steps=1000):
    args = common.build_parser("test", "").parse_args(
        ["--total-steps", str(steps), "--results-dir", str(tmp_path), "--hidden-size", "8"])
    return common.Job("crashing", train, args, 0)


def test_a_crash_leaves_failed_with_the_error_and_the_csv(tmp_path):
    job = make_job(tmp_path, crashing_train)
    status, error = common.execute(job, lambda: False, lambda steps, returns: None)
    assert status == "failed" and error == "RuntimeError: boom"
    info = read_json(job.path(".json"))
    assert info["status"] == "failed" and info["error"] == "RuntimeError: boom"
    assert len(read_rows(job.path(".csv"))) == 2


def test_json_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "seed_0.json"
    common.write_json(path, {"status": "running"})

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError):
        common.write_json(path, {"status": "completed", "big": list(range(1000))})
    assert json.loads(path.read_text()) == {"status": "running"}


def start(script: str, results: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / script), "--results-dir", str(results), "--quiet",
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_rows(csv_paths: list[Path], rows: int, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.exists() and p.read_text().count("\n") > rows for p in csv_paths):
            return
        time.sleep(0.05)
    raise AssertionError(f"no {rows} rows in {csv_paths} after {timeout} s")


def stop_and_time(proc: subprocess.Popen, sig: int) -> tuple[int, float]:
    sent = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=30)
    return proc.returncode, time.monotonic() - sent


RESUMABLE = {  # script: (results folder, flags); DQN's replay buffer and target network are restored too
    "a2c.py": ("a2c", ["--total-steps", "40000"]),
    "dqn.py": ("dqn_replay_target", ["--total-steps", "20000", "--learning-starts", "1000",
                                     "--train-freq", "4", "--target-update", "100"]),
}


@pytest.mark.parametrize("script", RESUMABLE)
def test_sigint_keeps_finished_episodes_and_the_rerun_resumes_exactly(tmp_path, script):
    name, steps = RESUMABLE[script]
    flags = [*steps, "--runs", "1", "--seed", "3"]
    total = int(steps[1])
    folder = tmp_path / "a" / "CartPole-v1" / name
    proc = start(script, tmp_path / "a", *flags)
    wait_for_rows([folder / "seed_3.csv"], 200)
    rc, seconds = stop_and_time(proc, signal.SIGINT)
    assert rc == 130 and seconds < 2.0, (rc, seconds, proc.stderr.read())
    info = read_json(folder / "seed_3.json")
    assert info["status"] == "interrupted"
    text = (folder / "seed_3.csv").read_text()
    assert text.endswith("\n")  # whole lines only
    rows = read_rows(folder / "seed_3.csv")
    assert len(rows) == info["episodes"] >= 200 and int(rows[-1]["env_steps"]) == info["env_steps"] < total
    # the same command again continues from the last finished episode ...
    resumed = run_script(script, "--results-dir", str(tmp_path / "a"), "--quiet", *flags)
    assert resumed.returncode == 0 and "resuming" in resumed.stderr
    info = read_json(folder / "seed_3.json")
    assert info["status"] == "completed" and info["resumed_at_episode"] == [len(rows)]
    assert not (folder / "seed_3.ckpt").exists()
    # ... and writes exactly the rows of a run that was never interrupted
    straight = run_script(script, "--results-dir", str(tmp_path / "b"), "--quiet", *flags)
    assert straight.returncode == 0
    assert without_wall_time(read_rows(folder / "seed_3.csv")) == without_wall_time(
        read_rows(tmp_path / "b" / "CartPole-v1" / name / "seed_3.csv"))


def test_sigterm_stops_every_worker_and_each_run_says_so(tmp_path):
    folder = tmp_path / "CartPole-v1" / "actor_critic"
    proc = start("actor_critic.py", tmp_path, "--total-steps", "1000000", "--runs", "2", "--workers", "2")
    wait_for_rows([folder / "seed_42.csv", folder / "seed_43.csv"], 50)
    rc, seconds = stop_and_time(proc, signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM and seconds < 3.0, (rc, seconds, proc.stderr.read())
    for seed in (42, 43):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "interrupted"
        assert info["episodes"] == len(read_rows(folder / f"seed_{seed}.csv"))
        assert (folder / f"seed_{seed}.ckpt").exists()


def test_checked_flag_types_reject_what_they_should():
    with pytest.raises(argparse.ArgumentTypeError):
        common.unit_interval("0")
    assert common.unit_interval("1") == 1.0
    with pytest.raises(argparse.ArgumentTypeError):
        common.positive_float("nan")


def test_a_killed_worker_fails_its_run_and_the_others_complete(tmp_path):
    folder = tmp_path / "CartPole-v1" / "a2c"
    proc = start("a2c.py", tmp_path, "--total-steps", "15000", "--runs", "2", "--workers", "2")
    wait_for_rows([folder / "seed_42.csv", folder / "seed_43.csv"], 20)
    workers = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    pids = [int(pid) for pid in workers
            if "multiprocessing" in Path(f"/proc/{pid}/cmdline").read_text()
            and "resource_tracker" not in Path(f"/proc/{pid}/cmdline").read_text()]
    assert len(pids) == 2, workers
    os.kill(pids[0], signal.SIGKILL)
    proc.wait(timeout=120)
    stderr = proc.stderr.read()
    assert proc.returncode == 1, stderr
    statuses = sorted(read_json(folder / f"seed_{seed}.json")["status"] for seed in (42, 43))
    assert statuses == ["completed", "failed"]
    assert "worker process died (exit code -9)" in stderr
