"""Running the scripts as a user would (a subprocess, or the same call in this process), and
reading what they write."""

from lab import engine, launch
from lab.running import forkserver

import csv
import gzip
import json
import os
import runpy
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import weakref
from pathlib import Path
from types import SimpleNamespace

ROOT = Path(__file__).resolve().parent.parent


def run_script(script: str, *args: str, timeout: float = 240, env: dict | None = None
               ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / script), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def run_python(code: str, env: dict | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    """``python -c code`` in the project's folder."""
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


def run_in_process(script, *flags: str) -> int:
    """What ``python <script>.py <flags>`` does, in this process: the exit status (2 for bad flags)."""
    try:
        return launch.run(script.train, script.parser(), list(flags))
    except SystemExit as exc:
        return exc.code


def folder_of(script, results: Path, *flags: str) -> Path:
    """The folder under ``results`` that ``python <script>.py <flags>`` writes its runs to: the one
    its flags name (``a2c-total_steps=3000``; ``lab.cli.ScriptParser.folder_name``)."""
    parser = script.parser()
    args = parser.parse_args(list(flags))
    return Path(results) / args.env_id / parser.folder_name(args)


def make_runs(script, results: Path, *flags: str, should_stop=lambda: False) -> engine.Runs:
    """The batch of runs of ``script`` with these flags, started, for a test to step by hand."""
    parser = script.parser()
    args = parser.parse_args([*flags, "--results-dir", str(results), "--eval-every", "0",
                              "--final-eval-episodes", "0"])  # nothing learned, nothing to evaluate
    runs = engine.Runs(parser.jobs(script.train, args), should_stop, lambda steps, returns: None)
    runs.lifecycle.start()
    runs.track()  # the test's policy learns nothing: a checkpoint holds only the random streams
    return runs


def read_rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in rows]


def children(pid: int, named: str) -> list[int]:
    """The child processes of ``pid`` whose command line holds ``named`` (one that ends meanwhile is
    not counted)."""
    pids = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    found = []
    for child in pids:
        try:
            if named in Path(f"/proc/{child}/cmdline").read_text():
                found.append(int(child))
        except OSError:  # it ended between the listing and the reading
            pass
    return found


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def write_run(root, algorithm, seed, returns, total_steps, status="completed", gz=False, identity=None):
    """A run in the scripts' format; CartPole-like: each episode's length equals its return. Its JSON
    records ``identity`` (``lab.naming.Identity.record``) if given, as a run's does; without it, it is
    one written before runs recorded theirs."""
    folder = root / "CartPole-v1" / algorithm
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["episode,env_steps,return,length,policy_loss,wall_seconds"]
    steps = 0
    for i, r in enumerate(returns, start=1):
        steps += int(r)
        lines.append(f"{i},{steps},{r},{int(r)},0.5,{i * 0.01:.3f}")
    text = "\n".join(lines) + "\n"
    if gz:
        with gzip.open(folder / f"seed_{seed}.csv.gz", "wt") as f:
            f.write(text)
    else:
        (folder / f"seed_{seed}.csv").write_text(text)
    info = {"status": status, "config": {"total_steps": total_steps}, "env_steps": steps,
            **({"identity": identity} if identity else {})}
    (folder / f"seed_{seed}.json").write_text(json.dumps(info))
    return folder


def dead(pid: int) -> bool:
    """Whether process ``pid`` has ended (gone, or a zombie not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] == "Z"
    except OSError:
        return True


class Command:
    """A command started by ``start``, as ``subprocess.Popen`` shows one: its ``pid``, ``send_signal``,
    ``kill``, ``poll``, ``wait`` (``subprocess.TimeoutExpired`` if it lives on), ``returncode``, and
    what it printed (``stdout.read()``, ``stderr.read()``) once it has ended."""

    def __init__(self, process, output: Path) -> None:
        self._process = process
        self.stdout = SimpleNamespace(read=lambda: (output / "stdout").read_text())
        self.stderr = SimpleNamespace(read=lambda: (output / "stderr").read_text())
        weakref.finalize(self, _end, process, output)  # a test that failed leaves none behind

    @property
    def pid(self) -> int:
        return self._process.pid

    @property
    def returncode(self) -> int | None:
        return self._process.exitcode

    def send_signal(self, sig: int) -> None:
        os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def poll(self) -> int | None:
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(self._process.name, timeout)
        return self._process.exitcode


def _end(process, output: Path) -> None:
    if process.exitcode is None:
        process.kill()
        process.join()
    shutil.rmtree(output, ignore_errors=True)


def _command(argv: list[str], output: Path, new_session: bool, environment: dict[str, str]) -> None:
    """``python *argv`` in the project's folder, in this process (a child forked for it), printing
    into ``output``'s files: the script runs as ``__main__``, with the signal handlers, working
    folder, ``sys.argv`` and first ``sys.path`` entry that a fresh interpreter would give it."""
    if new_session:
        os.setsid()
    for fd, name in ((1, "stdout"), (2, "stderr")):
        opened = os.open(output / name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(opened, fd)
        os.close(opened)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.update(environment)
    os.chdir(ROOT)
    sys.path.insert(0, str(ROOT))  # the script's folder (or, for -c, the working one) first
    if argv[0] == "-c":
        sys.argv = ["-c", *argv[2:]]
        exec(compile(argv[1], "<string>", "exec"), {"__name__": "__main__"})
    else:
        sys.argv = [str(ROOT / argv[0]), *argv[1:]]
        runpy.run_path(sys.argv[0], run_name="__main__")


def start(script: str, results: Path, *extra: str, new_session: bool = False) -> Command:
    """``python <script> --results-dir results --quiet extra...`` in the background, a process of its
    own (``launch_command``). With ``new_session``, in a process group of its own (to signal it and its
    workers, as a terminal does)."""
    return launch_command([script, "--results-dir", str(results), "--quiet", *extra], new_session=new_session)


def launch_command(argv: list[str], new_session: bool = False, environment: dict[str, str] | None = None
                   ) -> Command:
    """``python *argv`` (a script and its flags, or ``-c`` and code) in the project's folder, in the
    background: a process of its own, as a command is, forked from the lab's fork server, whose
    imports (torch, numba's kernels, the lab) are done, instead of a fresh interpreter that makes
    them again (about 3 s). What a test of a command's run checks (its signals, its exit status,
    its workers, the files and locks of its runs) is that process's. What it is not: a fresh
    interpreter. What the imports print went to the server's output, not the command's; the
    command ends by ``os._exit`` (no atexit handlers, no finalization), and a KeyboardInterrupt
    it lets out ends it with exit 1 and a traceback, where a fresh interpreter dies of the
    SIGINT; its ``sys.path`` is this process's, with the project's folder first. So a test of
    what a user sees from a fresh ``python`` (its output, its start) uses ``run_script``, as the
    quick start's does. ``environment`` is set before the script runs but after the imports: only
    for variables read at run time."""
    context = forkserver.workers_context()
    output = Path(tempfile.mkdtemp(prefix="command-"))
    process = context.Process(  # not a daemon: a command has workers
        target=_command, args=(argv, output, new_session, environment or {}))
    try:
        process.start()
    except BaseException:
        shutil.rmtree(output, ignore_errors=True)
        raise
    return Command(process, output)


def run_command(*argv: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """``python *argv`` in the project's folder, a process of its own (``launch_command``), to its end:
    its exit status and what it printed."""
    command = launch_command(list(argv))
    try:
        command.wait(timeout)
    finally:
        if command.poll() is None:
            command.kill()
    return subprocess.CompletedProcess(argv, command.returncode, command.stdout.read(), command.stderr.read())


def wait_for_rows(csv_paths: list[Path], rows: int, timeout: float = 120) -> None:
    """Until every CSV has more than ``rows`` lines (a header and ``rows`` episodes)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.exists() and p.read_text().count("\n") > rows for p in csv_paths):
            return
        time.sleep(0.05)
    raise AssertionError(f"no {rows} rows in {csv_paths} after {timeout} s")


def stop(proc: subprocess.Popen, sig: int) -> int:
    """Send ``sig``; the exit status. (How soon it stops is not timed: the runs' counters show that
    they stopped early, at an episode's end.)"""
    proc.send_signal(sig)
    proc.wait(timeout=120)
    return proc.returncode
