"""The workers' fork server (``lab.running.forkserver``): a child of this process that has imported
torch and runs one thread when it forks, reused by this process's later commands, and replaced
when the environment or the lab's code is no longer what it imported with, when that hurts no one;
and the workers' lifelines (``lab.running.signals.die_with``), which end them with their command."""

from lab.running import forkserver, signals, workers

import errno
import os
import signal
import time
from pathlib import Path

import pytest
from helpers import children, dead, folder_of, read_json, run_in_process, start

import a2c


def server() -> int:
    """This process's fork server."""
    servers = children(os.getpid(), "multiprocessing.forkserver")
    assert len(servers) == 1, servers
    return servers[0]


def test_the_server_imported_torch_runs_one_thread_and_serves_until_the_lab_changes():
    context = forkserver.workers_context()
    first = server()
    process = context.Process(target=time.sleep, args=(0,))  # forked once the server's imports are done
    process.start()
    process.join()
    assert process.exitcode == 0
    assert "libtorch_cpu" in Path(f"/proc/{first}/maps").read_text()  # the preload did import torch
    assert os.listdir(f"/proc/{first}/task") == [str(first)]  # no torch or OpenMP thread to fork
    forkserver.workers_context()
    assert server() == first  # the next command's workers come from the same server
    source = forkserver.LAB / "wording.py"
    times = source.stat()
    try:
        os.utime(source, ns=(times.st_atime_ns, times.st_mtime_ns + 10**9))  # as an edit would
        forkserver.workers_context()
        assert server() != first and not Path(f"/proc/{first}").exists()
    finally:
        os.utime(source, ns=(times.st_atime_ns, times.st_mtime_ns))


def test_workers_load_torch_with_the_environment_of_their_command(tmp_path, monkeypatch):
    """A command unpinned, with torch's default kernels asked for, after this process's server
    started pinned: its workers' torch loaded those kernels (the pinned server would have given
    them AVX2's), and the runs' JSON say so. (That pinned workers get AVX2's, test_numerics.)"""
    forkserver.workers_context()
    monkeypatch.setenv("PINNED_NUMERICS", "0")
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "default")
    flags = ["--total-steps", "300", "--runs", "2", "--workers", "2", "--quiet", "--eval-every", "0",
             "--final-eval-episodes", "0"]
    assert run_in_process(a2c, *flags, "--results-dir", str(tmp_path)) == 0
    for seed in (42, 43):
        state = read_json(folder_of(a2c, tmp_path, *flags) / f"seed_{seed}.json")["numerics"]
        assert (state["pinned"], state["torch_capability"]) == (False, "DEFAULT")


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_while_the_server_imports_reaches_the_command_alone(tmp_path, sig, status):
    """A Ctrl-C or a SIGTERM to the whole process group (a terminal, a job's scheduler) as the
    server has just started importing: the server ignores it (it would die, and the command's
    next worker start with it, in a traceback), and the command stops as on any other."""
    proc = start("a2c.py", tmp_path, "--total-steps", "300", "--runs", "2", "--workers", "2",
                 "--eval-every", "0", "--final-eval-episodes", "0", new_session=True)
    deadline = time.monotonic() + 60
    while not children(proc.pid, "multiprocessing.forkserver") and time.monotonic() < deadline:
        time.sleep(0.005)
    os.killpg(proc.pid, sig)
    assert proc.wait(timeout=60) == status
    assert "Traceback" not in proc.stderr.read()


def test_a_server_this_module_did_not_start_is_left_alone(monkeypatch):
    """Another's server (here: as if another part of this process had started it) has its own
    preload and environment: the workers are spawned, and the server is neither used nor stopped."""
    forkserver.workers_context()
    first = server()
    monkeypatch.setattr(forkserver, "_ours", None)
    assert forkserver.workers_context().get_start_method() == "spawn"
    assert server() == first


def test_a_stale_server_with_a_live_process_is_not_stopped():
    """Stopping a server waits for every process forked from it: a stale server with one alive is
    left running, and that command's workers are spawned, at once."""
    process = forkserver.workers_context().Process(target=time.sleep, args=(30,))
    process.start()
    first = server()
    source = forkserver.LAB / "wording.py"
    times = source.stat()
    try:
        os.utime(source, ns=(times.st_atime_ns, times.st_mtime_ns + 10**9))
        began = time.monotonic()
        assert forkserver.workers_context().get_start_method() == "spawn"
        assert time.monotonic() - began < 5 and server() == first and process.is_alive()
    finally:
        os.utime(source, ns=(times.st_atime_ns, times.st_mtime_ns))
        process.kill()
        process.join()


def test_a_server_that_died_between_two_starts_is_restarted_from_the_project(tmp_path, monkeypatch):
    """A command's server killed after its first worker started: the next worker's start restarts
    it from the project's folder, not from the command's working directory, whose ``lab`` (here
    one that leaves a mark) it would have imported instead."""
    context = forkserver.workers_context()
    first = server()
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab" / "__init__.py").write_text(
        "from pathlib import Path\nPath(__file__).with_name('imported').touch()\n")
    monkeypatch.chdir(tmp_path)
    os.kill(first, signal.SIGKILL)
    while not dead(first):  # a zombie: this process has not waited for it
        time.sleep(0.01)
    process = context.Process(target=os.getpid)
    process.start()
    process.join()
    assert process.exitcode == 0 and not (tmp_path / "lab" / "imported").exists()
    assert server() != first and "libtorch_cpu" in Path(f"/proc/{server()}/maps").read_text()


def test_the_staleness_check_skips_hidden_names_and_files_gone_since_the_listing(tmp_path, monkeypatch):
    """An editor's lock file (``.#x.py``, a link to nowhere), a notebook's copy in a hidden folder,
    and a file that vanished as the lab was listed (here: another link to nowhere) are not the
    lab's code, and break nothing."""
    (tmp_path / "x.py").write_text("x = 1\n")
    (tmp_path / ".#x.py").symlink_to("user@host.1234:1700000000")
    (tmp_path / ".ipynb_checkpoints").mkdir()
    (tmp_path / ".ipynb_checkpoints" / "x-checkpoint.py").write_text("x = 2\n")
    (tmp_path / "gone.py").symlink_to(tmp_path / "nowhere.py")
    monkeypatch.setattr(forkserver, "LAB", tmp_path)
    _, code = forkserver._now()
    assert [(Path(path).name, size) for path, _, size in code] == [("x.py", 6)]


def test_a_refused_lifeline_leaves_the_poll(monkeypatch):
    """Where the kernel refuses the lifeline's signal, the worker goes on, and its StopFlag still
    notices when the command's end of the pipe closes."""
    ours, theirs = os.pipe()

    def refuse(*args):
        raise OSError(errno.EINVAL, "refused")

    monkeypatch.setattr(signals.fcntl, "fcntl", refuse)
    try:
        signals.die_with(ours)
        stop = signals.StopFlag((), lifeline=ours)
        assert not stop()
        os.close(theirs)
        assert stop()
    finally:
        os.close(ours)


def test_an_exception_while_the_workers_run_ends_them(monkeypatch):
    """An exception in the command's loop (here from its wait for the workers' messages) ends
    the workers, though its traceback keeps the pipes to them open, as a caller that handles it
    would."""
    parser = a2c.parser()
    args = parser.parse_args(["--total-steps", "300", "--runs", "2", "--quiet"])
    jobs = parser.jobs(a2c.train, args)

    def broken(*_args, **_kwargs):
        raise BrokenPipeError("broken")

    monkeypatch.setattr(workers, "wait", broken)
    with pytest.raises(BrokenPipeError) as raised:  # kept, and the traceback's frames with it
        workers.run_jobs(jobs, 2, True, lambda: False)
    deadline = time.monotonic() + 10
    while children(server(), "multiprocessing.forkserver") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert children(server(), "multiprocessing.forkserver") == []
    assert str(raised.value) == "broken"  # the caller gets the exception itself
