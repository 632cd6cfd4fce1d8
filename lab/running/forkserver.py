"""Where the worker processes come from: forked from a fork server (multiprocessing's
``forkserver``), a fresh interpreter that imported what a worker needs once and runs no thread, so
a command's workers pay one import of torch and numba's kernels between them, not one each. The
server serves this process's later commands too (a test session, a notebook) while the
environment and the lab's code are those it imported; else a fresh one replaces it. Where there
is no fork server that the lab may use (below), each worker is spawned, a fresh interpreter of its
own.

multiprocessing has one fork server per process, shared with any other code of the process that
starts processes by the forkserver method, and no public way to stop it: ``_stop`` is private (the
same from Python 3.11 to 3.14; without it, the workers are spawned). Stopping it waits until every
process forked from it has ended, since each holds the pipe whose closing ends the server, and
those processes' exit codes are lost (they read 255). Hence the rules:
- the workers use a server only if this module started it: one that other code started has its
  preload and environment, not the lab's, and is theirs to stop; the workers are spawned instead;
- a stale server is replaced only when no process forked from it is alive, the lab's or another's
  (Linux's ``/proc/<pid>/task/<pid>/children``; where that cannot be read, it is never replaced);
  else this command's workers are spawned;
- the server is started, and restarted if it died between two workers' starts, from the project's
  folder (in Python 3.11 it imports from its working directory, not from this process's
  ``sys.path``, and an import that fails there is silent) and with SIGINT and SIGTERM ignored: it
  inherits that, so a Ctrl-C or a SIGTERM to the process group while it imports reaches the
  command alone (multiprocessing would ignore SIGINT in the server only once the imports are
  done, and SIGTERM never). A signal in the start itself (about 10 ms) is lost; the command gets
  the next one."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.context
import multiprocessing.forkserver
import os
import signal
from multiprocessing.context import BaseContext
from pathlib import Path

LAB = Path(__file__).resolve().parent.parent
PRELOAD = ["lab", "lab.running.workers"]  # lab first, as in every entry point: it pins the numerics
NOT_READ_AT_IMPORT = ("PYTEST_CURRENT_TEST",)  # rewritten by pytest for each test; no library reads it
_SERVER = multiprocessing.forkserver._forkserver
_USABLE = "forkserver" in mp.get_all_start_methods() and hasattr(_SERVER, "_stop")
_ours: int | None = None  # the process id of the server this module started
_started_with: tuple | None = None  # what that server imported with


def _now() -> tuple:
    """What a server's imports depend on: the environment (what torch, NumPy and numba read as they
    load, the pinning among it) and the lab's source files (their sizes and modification times).
    Hidden names (an editor's lock file ``.#x.py``, often a link to nowhere; a notebook's
    ``.ipynb_checkpoints``) are not the lab's code."""
    environment = tuple(sorted((k, v) for k, v in os.environ.items() if k not in NOT_READ_AT_IMPORT))
    code = []
    for path in sorted(LAB.rglob("*.py")):
        if any(part.startswith(".") for part in path.relative_to(LAB).parts):
            continue
        try:
            stat = path.stat()
        except OSError:  # gone since the listing, or a link to nowhere: not imported either
            continue
        code.append((str(path), stat.st_mtime_ns, stat.st_size))
    return environment, tuple(code)


def _busy(server: int) -> bool:
    """Whether a process forked from ``server`` is alive (or that cannot be told)."""
    try:
        return bool(Path(f"/proc/{server}/task/{server}/children").read_text().split())
    except OSError:
        return True


def _start() -> None:
    """Start the server (if it is not running) from the project's folder, with SIGINT and SIGTERM
    ignored: it inherits that (a handler of ours it would not), so a Ctrl-C or a SIGTERM to the
    whole process group (a terminal, a scheduler ending a job) while it imports reaches the
    command alone, which stops as on any other, instead of killing the server and failing the
    command's next worker start with a traceback. Its workers handle SIGTERM (their ``StopFlag``)."""
    global _ours
    # a handler set outside Python (getsignal None) could not be put back: that signal is left alone
    signals = [sig for sig in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(sig) is not None]
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in signals}
    try:
        with contextlib.chdir(LAB.parent):  # this process's, for the few milliseconds of the start
            _SERVER.ensure_running()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _ours = _SERVER._forkserver_pid


class _Process(multiprocessing.context.ForkServerProcess):
    """A forkserver process whose start restarts a server that died since the last start as
    ``_start`` does; multiprocessing would restart it from this process's working directory,
    whose ``lab`` it would then import, if it has one, and without the guard."""

    @staticmethod
    def _Popen(process_obj):
        _start()
        return multiprocessing.context.ForkServerProcess._Popen(process_obj)


class _Context(multiprocessing.context.ForkServerContext):
    """The forkserver method, with the server started as ``_start`` starts it."""
    Process = _Process


def workers_context() -> BaseContext:
    """The context to start workers from: the fork server's (started, or replaced if stale), or
    spawn's (there is none, it is another's, or it is stale and busy)."""
    global _started_with
    if not _USABLE or _SERVER._forkserver_pid not in (None, _ours):
        return mp.get_context("spawn")
    running = _SERVER._forkserver_pid
    now = _now()
    if running is not None and now != _started_with:
        if _busy(running):
            return mp.get_context("spawn")
        _SERVER._stop()  # at once: nothing forked from it is alive
        running = None
    if running is None:
        _SERVER.set_forkserver_preload(PRELOAD)
    _start()  # the same server, or a new one (stopped above, or dead)
    _started_with = now
    return _Context()
