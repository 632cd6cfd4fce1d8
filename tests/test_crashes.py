"""Runs that lose at most a checkpoint's worth to a kill, a second command that never touches a live
run, a second Ctrl-C, and faults while a run starts or finishes: through the command line, with
real signals and real second processes. The commands that are signalled or killed are processes of
their own, forked from the lab's fork server with their imports done (``helpers.start``: the
script as ``__main__``, its flags in ``sys.argv``; how that differs from a fresh interpreter,
``helpers.launch_command``); those that only resume what they left, or meet a damaged file, run in
this process (``helpers.run_in_process``). Either spares an interpreter's start each."""

from lab import engine, launch

import argparse
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import torch
from helpers import (
    Command,
    children,
    dead,
    folder_of,
    launch_command,
    read_json,
    read_rows,
    run_command,
    run_in_process,
    start,
    stop,
    wait_for_rows,
    without_wall_time,
)

import a2c
import dqn

EVALUATIONS = ["--eval-every", "1500", "--final-eval-episodes", "20"]
KILLABLE = {  # name: (script, module, results folder, flags); evaluations every 1500 steps, resumed too
    name: (script, module, folder_of(module, "", *flags).name, flags) for name, (script, module, flags) in {
        "a2c": ("a2c.py", a2c, ["--total-steps", "15000", *EVALUATIONS]),
        "a2c M=3": ("a2c.py", a2c, ["--total-steps", "15000", "--episodes-per-update", "3", *EVALUATIONS]),
        "dqn": ("dqn.py", dqn, ["--total-steps", "6000", "--learning-starts", "500", "--train-freq", "4",
                                "--target-update", "100", *EVALUATIONS]),
    }.items()
}


BATCH = ["--runs", "2", "--seed", "3", "--workers", "1"]


def rows_of(folder: Path, seeds=(3, 4)) -> dict:
    """Each run's training rows (but for wall times) and evaluation rows."""
    return {seed: (without_wall_time(read_rows(folder / f"seed_{seed}.csv")),
                   read_rows(folder / f"seed_{seed}.eval.csv")) for seed in seeds}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The rows of each script's batch (``KILLABLE``, ``BATCH``) never interrupted, made once."""
    made = {}

    def rows(script: str) -> dict:
        if script not in made:
            _, module, name, steps = KILLABLE[script]
            results = tmp_path_factory.mktemp("uninterrupted")
            assert run_in_process(module, "--results-dir", str(results), "--quiet", *steps, *BATCH) == 0
            made[script] = rows_of(results / "CartPole-v1" / name)
        return made[script]

    return rows


@pytest.mark.parametrize("script", KILLABLE)
def test_sigint_keeps_finished_episodes_and_the_rerun_resumes_exactly(tmp_path, script, uninterrupted,
                                                                     capsys):
    """A batch of two runs interrupted together; the same command (run in this process) resumes
    both, and their rows are those of runs never interrupted. DQN's replay buffers and target
    networks are restored too."""
    script_file, module, name, steps = KILLABLE[script]
    flags = [*steps, *BATCH]
    folder = tmp_path / "CartPole-v1" / name
    csvs = [folder / "seed_3.csv", folder / "seed_4.csv"]
    proc = start(script_file, tmp_path, *flags)
    wait_for_rows(csvs, 100)
    assert stop(proc, signal.SIGINT) == 130, proc.stderr.read()
    interrupted_at = []
    for seed, path in zip((3, 4), csvs, strict=True):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "interrupted" and (folder / f"seed_{seed}.ckpt").exists()
        assert path.read_text().endswith("\n")  # whole lines only
        rows = read_rows(path)
        assert len(rows) == info["episodes"] >= 100
        assert int(rows[-1]["env_steps"]) == info["env_steps"] < int(steps[1])
        interrupted_at.append(len(rows))
    # the same command again continues from the last finished episodes ...
    capsys.readouterr()
    assert run_in_process(module, "--results-dir", str(tmp_path), "--quiet", *flags) == 0
    assert "resuming" in capsys.readouterr().err
    for seed, episodes in zip((3, 4), interrupted_at, strict=True):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "completed" and info["resumed_at_episode"] == [episodes]
        assert not (folder / f"seed_{seed}.ckpt").exists()
    # ... and writes exactly the rows of runs that were never interrupted
    assert rows_of(folder) == uninterrupted(script)


@pytest.mark.parametrize("script", ["a2c", "dqn"])  # M = 3 stops at a group's end: the SIGINT test
def test_a_killed_command_resumes_from_its_last_checkpoint_exactly(tmp_path, script, uninterrupted, capsys):
    """The command killed; the same command (in this process) resumes its runs from their last
    periodic checkpoints, to the rows of runs never interrupted."""
    script_file, module, name, steps = KILLABLE[script]
    flags = [*steps, *BATCH, "--checkpoint-every", "0.05"]
    folder = tmp_path / "CartPole-v1" / name
    proc = start(script_file, tmp_path, *flags)
    wait_for_rows([folder / "seed_3.csv", folder / "seed_4.csv"], 100)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    for seed in (3, 4):  # what a killed process leaves: a run that says running, and a checkpoint
        assert read_json(folder / f"seed_{seed}.json")["status"] == "running"
        assert (folder / f"seed_{seed}.ckpt").exists()
    capsys.readouterr()
    assert run_in_process(module, "--results-dir", str(tmp_path), "--quiet", *flags) == 0
    resumed = capsys.readouterr().err
    assert resumed.count("left by a process that was killed") == 2, resumed
    for seed in (3, 4):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "completed" and len(info["resumed_at_episode"]) == 1
        assert info["resumed_at_episode"][0] > 0  # from a periodic checkpoint, not from the start
        assert not list(folder.glob("*.lock"))
    assert rows_of(folder) == uninterrupted(script)


def worker_pids(proc: Command) -> list[int]:
    """The workers of the command ``proc``: the children of its one fork server (forked from it,
    they have its command line), itself a child of the command."""
    servers = children(proc.pid, "multiprocessing.forkserver")
    assert len(servers) == 1, servers
    return children(servers[0], "multiprocessing.forkserver")


def start_on_two_workers(tmp_path: Path) -> tuple[Command, list[str], Path, list[int]]:
    """The A2C batch of ``KILLABLE`` on two workers, checkpointed often, once both runs have 20 rows:
    the command, its flags, its runs' folder and its workers' pids."""
    flags = [*KILLABLE["a2c"][3], *BATCH[:-1], "2", "--checkpoint-every", "0.05"]
    folder = tmp_path / "CartPole-v1" / KILLABLE["a2c"][2]
    proc = start("a2c.py", tmp_path, *flags)
    wait_for_rows([folder / "seed_3.csv", folder / "seed_4.csv"], 20)
    pids = worker_pids(proc)
    assert len(pids) == 2, pids
    return proc, flags, folder, pids


def test_a_killed_worker_leaves_its_run_resumable_and_the_others_complete(tmp_path, uninterrupted, capsys):
    """One worker killed: its run is left to resume, the other completes; the same command (in this
    process, on two workers) resumes it to the rows of runs never interrupted."""
    proc, flags, folder, pids = start_on_two_workers(tmp_path)
    os.kill(pids[0], signal.SIGKILL)
    proc.wait(timeout=120)
    stderr = proc.stderr.read()
    assert proc.returncode == 1, stderr
    assert "worker process died (exit code -9)" in stderr and "resumes it from its last checkpoint" in stderr
    statuses = sorted(read_json(folder / f"seed_{seed}.json")["status"] for seed in (3, 4))
    assert statuses == ["completed", "interrupted"]
    capsys.readouterr()
    assert run_in_process(a2c, "--results-dir", str(tmp_path), "--quiet", *flags) == 0
    again = capsys.readouterr().err
    assert "resuming" in again, again
    assert rows_of(folder) == uninterrupted("a2c")


@pytest.mark.parametrize("kind", ["progress", "end"])
def test_a_worker_killed_in_the_middle_of_a_message_leaves_the_others_to_complete(tmp_path, kind):
    """The worker of seed 42 is killed while it writes a message to the command (its progress, or
    that its run completed), half of it sent, as a SIGKILL can land while a message is written (on
    a queue shared by the workers, with its lock held). The other worker's run completes, the
    command ends, and seed 42 is as its JSON says: interrupted (to resume) or completed."""
    flags = ["--total-steps", "2000", "--runs", "2", "--workers", "2", "--checkpoint-every", "0.05",
             "--eval-every", "0", "--final-eval-episodes", "0", "--results-dir", str(tmp_path), "--quiet"]
    code = ("import sys; sys.path.insert(0, 'tests'); from lab import launch; import a2c, dies_mid_send; "
            f"sys.exit(launch.run(dies_mid_send.train, a2c.parser(), {flags!r}))")
    proc = launch_command(["-c", code], environment={"DIE_MID_SEND": kind})
    folder = folder_of(a2c, tmp_path, *flags)
    deadline, other = time.monotonic() + 600, folder / "seed_43.json"
    while proc.poll() is None and time.monotonic() < deadline:  # once the other run is done, a minute more
        if other.exists() and read_json(other)["status"] == "completed":
            deadline = min(deadline, time.monotonic() + 60)
        time.sleep(0.5)
    if proc.poll() is None:
        proc.kill()
        pytest.fail("the command hung after a worker was killed in the middle of a message")
    stderr = proc.stderr.read()
    assert read_json(other)["status"] == "completed", stderr
    seed_42 = read_json(folder / "seed_42.json")
    if kind == "end":  # it had completed, and said so in its JSON
        assert proc.returncode == 0 and seed_42["status"] == "completed", stderr
    else:
        assert proc.returncode == 1 and seed_42["status"] == "interrupted", stderr
        assert f"{folder.name} seed 42: interrupted: its worker process died (exit code -9)" in stderr, stderr


def test_a_killed_command_takes_its_workers_with_it_and_resumes_exactly(tmp_path, uninterrupted, capsys):
    """SIGKILL of the command ends its workers at once: none writes on without the command's locks
    (a second command could take its runs). Each run is left as a killed command leaves it, running
    with its checkpoint, and the same command (in this process) resumes it."""
    proc, flags, folder, pids = start_on_two_workers(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    left = {path.name: path.read_bytes() for path in folder.iterdir()}
    deadline = time.monotonic() + 3  # the workers end at once; a worker that lives on would write
    while any(not dead(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [pid for pid in pids if not dead(pid)] == []
    # not a row, a JSON or a checkpoint written since (the workers are gone: none can write now)
    assert {path.name: path.read_bytes() for path in folder.iterdir()} == left
    for seed in (3, 4):  # no worker ended its run: it says running, as the command was killed
        assert read_json(folder / f"seed_{seed}.json")["status"] == "running"
        assert (folder / f"seed_{seed}.ckpt").exists()
    capsys.readouterr()
    assert run_in_process(a2c, "--results-dir", str(tmp_path), "--quiet", *flags) == 0
    resumed = capsys.readouterr().err
    assert resumed.count("left by a process that was killed") == 2, resumed
    assert rows_of(folder) == uninterrupted("a2c")


def test_a_second_command_is_refused_and_never_touches_a_live_run(tmp_path, capsys):
    flags = ["--total-steps", "1000000", "--runs", "2", "--workers", "2"]
    folder = tmp_path / "CartPole-v1" / "a2c"
    proc = start("a2c.py", tmp_path, *flags)
    csv = folder / "seed_42.csv"
    wait_for_rows([csv, folder / "seed_43.csv"], 20)
    inode, first_rows = csv.stat().st_ino, read_rows(csv)[:20]
    # a real second process (forked: what its imports print, test_reliability's fresh command sees)
    second = run_command("a2c.py", "--results-dir", str(tmp_path), "--quiet", *flags)
    lines = second.stderr.strip().splitlines()
    assert second.returncode == 2 and len(lines) == 1, second.stderr
    assert f"a2c seed 42 is live in process {proc.pid} " in lines[0]
    assert run_in_process(a2c, "--results-dir", str(tmp_path), "--quiet", *flags, "--force") == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"a2c seed 42 is live in process {proc.pid} " in lines[0], lines
    assert csv.stat().st_ino == inode and read_rows(csv)[:20] == first_rows  # not removed nor rewritten
    assert read_json(folder / "seed_42.json")["status"] == "running"
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130
    assert [read_json(folder / f"seed_{s}.json")["status"] for s in (42, 43)] == ["interrupted"] * 2
    assert len(read_rows(csv)) > 20 and not list(folder.glob("*.lock"))


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_second_ctrl_c_ends_at_once_with_whole_csvs(tmp_path, workers):
    """Each episode of SlowCartPole takes seconds: the first Ctrl-C waits for its end, the second
    does not. Ctrl-C reaches the whole process group, as from a terminal."""
    env_id = "tests.slow_env:SlowCartPole-v0"
    proc = start("a2c.py", tmp_path, "--env-id", env_id, "--total-steps", "100000", "--runs", "2",
                 "--workers", workers, new_session=True)
    folder = tmp_path / env_id / "a2c-total_steps=100000"
    csvs = [folder / "seed_42.csv", folder / "seed_43.csv"]
    wait_for_rows(csvs, 1)
    os.killpg(proc.pid, signal.SIGINT)
    with pytest.raises(subprocess.TimeoutExpired):  # it waits for the episodes to end
        proc.wait(timeout=0.5)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=60) == 130, proc.stderr.read()
    for seed, csv in zip((42, 43), csvs, strict=True):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "interrupted" and (folder / f"seed_{seed}.ckpt").exists()
        assert csv.read_text().endswith("\n")
        rows = read_rows(csv)  # it ended within an episode: the JSON counts the rows before it
        assert len(rows) == info["episodes"] and int(rows[-1]["env_steps"]) == info["env_steps"]


def test_a_worker_that_ends_as_the_stop_is_passed_on_does_not_fail_the_command(tmp_path, monkeypatch):
    """A Ctrl-C reaches the workers from the terminal too: one may have ended between the command's
    look at it and its SIGTERM, which then finds no such process. The command still ends with 130,
    not in a traceback (CI caught it so). Here every SIGTERM to a worker is delivered and then
    reported as finding no process."""
    real_kill = os.kill

    def kill(pid: int, sig: int) -> None:
        real_kill(pid, sig)
        if sig == signal.SIGTERM and pid != os.getpid():
            raise ProcessLookupError(3, "No such process")

    monkeypatch.setattr(os, "kill", kill)
    flags = ["--env-id", "tests.slow_env:SlowCartPole-v0", "--total-steps", "100000", "--runs", "2",
             "--workers", "2", "--quiet", "--results-dir", str(tmp_path)]
    folder = folder_of(a2c, tmp_path, *flags)

    def press_ctrl_c() -> None:  # once both runs have an episode
        wait_for_rows([folder / "seed_42.csv", folder / "seed_43.csv"], 1)
        real_kill(os.getpid(), signal.SIGINT)

    ctrl_c = threading.Thread(target=press_ctrl_c)
    ctrl_c.start()
    try:
        assert run_in_process(a2c, *flags) == 130
    finally:
        ctrl_c.join()
    for seed in (42, 43):
        assert read_json(folder / f"seed_{seed}.json")["status"] == "interrupted"


def test_a_ctrl_c_while_a_stopped_command_ends_does_not_kill_it(monkeypatch):
    """The runs stopped at the first Ctrl-C, and the command is saying how they ended, then exiting,
    when the second comes: it must still end with 130, not die of the signal. (CI once caught the
    second Ctrl-C of the test above in that window.) Signals are sent to this process; the handlers
    it had stand in for Python's defaults, which would end it, and are its again once execute
    returns."""
    killed = []

    def recorder(signum, frame):
        killed.append(signum)

    previous = {sig: signal.signal(sig, recorder) for sig in (signal.SIGINT, signal.SIGTERM)}
    told = launch.summarize

    def summarize(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # the second Ctrl-C, while the lines are printed
        time.sleep(0.01)
        return told(*args, **kwargs)

    monkeypatch.setattr(launch, "summarize", summarize)
    try:
        def runner(todo, stop):
            os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C: the runs stop at once
            return []
        status = launch.execute([], argparse.Namespace(), runner)
        restored = [signal.getsignal(sig) for sig in previous]
        with pytest.raises(SystemExit) as exited:
            launch.exit_with(status)
        os.kill(os.getpid(), signal.SIGINT)  # a third, as the process exits
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    assert status == 130 and exited.value.code == 130 and killed == []
    assert restored == [recorder, recorder]


def test_a_damaged_checkpoint_fails_its_run_with_one_line_naming_it(tmp_path, capsys):
    """Seed 42's checkpoint is garbage, seed 43's is cut short, seed 44's is fine: the first two fail,
    each with a line naming its file, and the third resumes and completes."""
    flags = ["--total-steps", "2000", "--runs", "3", "--results-dir", str(tmp_path), "--quiet"]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    assert engine.execute(jobs, lambda: True, lambda steps, returns: None) == [("interrupted", None)] * 3
    garbage, cut = jobs[0].files.checkpoint, jobs[1].files.checkpoint
    garbage.write_bytes(b"not a checkpoint")
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    assert run_in_process(a2c, *flags) == 1  # an exception that escaped would fail the test here
    stderr = capsys.readouterr().err
    lines = stderr.strip().splitlines()
    assert "Traceback" not in stderr, stderr
    failed = [line for line in lines if "failed" in line]
    assert len(failed) == 2, lines
    for job, checkpoint, line in zip(jobs, (garbage, cut), failed, strict=False):
        assert f"cannot resume from {checkpoint}" in line
        after = read_json(job.files.json)  # kept, to resume once the checkpoint is mended
        assert after["status"] == "interrupted" and str(checkpoint) in after["error"]
    assert read_json(jobs[2].files.json)["status"] == "completed"


def test_a_checkpoint_that_does_not_fit_fails_its_run_alone_with_one_line(tmp_path, capsys):
    """Of six runs' checkpoints, one is garbage, one lacks the critic, one has counters of the wrong
    kind, one is of an unknown format and one has none; the sixth is fine. The first five fail, each
    with one line naming its checkpoint and what is wrong (no exception's name); the sixth resumes
    and completes."""
    flags = ["--total-steps", "2000", "--runs", "6", "--results-dir", str(tmp_path), "--quiet"]
    parser = a2c.parser()
    jobs = parser.jobs(a2c.train, parser.parse_args(flags))
    assert engine.execute(jobs, lambda: True, lambda steps, returns: None) == [("interrupted", None)] * 6
    jobs[0].files.checkpoint.write_bytes(b"not a checkpoint")
    damages = {"learned": lambda state: state["learned"].pop("value"),
               "ledger": lambda state: state.update(ledger="episode 12"),
               "format": lambda state: state.update(format=99),
               "no format": lambda state: state.pop("format")}
    for job, damage in zip(jobs[1:5], damages.values(), strict=True):
        state = torch.load(job.files.checkpoint)
        damage(state)
        torch.save(state, job.files.checkpoint)
    assert run_in_process(a2c, *flags) == 1
    stderr = capsys.readouterr().err
    assert "Traceback" not in stderr, stderr
    failed = [line for line in stderr.strip().splitlines() if "failed" in line]
    assert len(failed) == 5, stderr
    reasons = ["it is damaged or not a checkpoint", "its piece 'learned' does not fit this run (no 'value')",
               "its piece 'ledger' does not fit this run",
               "it is in checkpoint format 99, this code reads format 1",
               "it has no checkpoint format (this code reads format 1)"]
    for job, line, reason in zip(jobs, failed, reasons, strict=False):
        assert line.startswith(f"{job.describe()}: failed: cannot resume from {job.files.checkpoint}: "
                               f"{reason}"), line
        assert "Error" not in line, line
        assert read_json(job.files.json)["status"] == "interrupted" and job.files.checkpoint.exists()
    assert read_json(jobs[5].files.json)["status"] == "completed"


def test_a_full_disk_at_start_leaves_no_run_saying_running(tmp_path, capsys):
    folder = tmp_path / "CartPole-v1" / "a2c-total_steps=2000"
    folder.mkdir(parents=True)
    (folder / "seed_42.json.tmp").symlink_to("/dev/full")  # every write to it: no space left
    assert run_in_process(a2c, "--total-steps", "2000", "--runs", "1", "--results-dir", str(tmp_path),
                          "--quiet") == 1
    stderr = capsys.readouterr().err
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert "seed_42.json.tmp: No space left on device" in stderr
    assert not (folder / "seed_42.json").exists()


@pytest.mark.parametrize("suffix", [".csv.gz.tmp", ".pt.tmp"])
def test_a_full_disk_at_the_finish_fails_the_run_and_keeps_its_rows(tmp_path, suffix, capsys):
    """The gzipped CSV or the saved model cannot be written: the run fails once, naming the file."""
    folder = tmp_path / "CartPole-v1" / "a2c-total_steps=2000"
    folder.mkdir(parents=True)
    (folder / f"seed_42{suffix}").symlink_to("/dev/full")
    assert run_in_process(a2c, "--total-steps", "2000", "--runs", "1", "--results-dir", str(tmp_path),
                          "--quiet", "--gzip") == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"seed_42{suffix}: No space left on device" in lines[0], lines
    info = read_json(folder / "seed_42.json")
    assert info["status"] == "failed" and "No space left on device" in info["error"]
    rows = read_rows(folder / "seed_42.csv") if (folder / "seed_42.csv").exists() else None
    assert rows is None or len(rows) == info["episodes"] > 0
