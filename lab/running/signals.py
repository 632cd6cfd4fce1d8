"""Stopping a command cleanly: SIGINT or SIGTERM asks the runs to stop at an episode's end, a second
signal to end at once."""

from __future__ import annotations

import fcntl
import os
import select
import signal
import sys


def die_with(lifeline: int) -> None:
    """End this process (SIGKILL) as soon as the command that started it ends, killed or not: a
    worker never outlives the command, whose locks on the runs end with it, so no second command
    can take a run that a worker still writes. ``lifeline`` is this worker's end of a pipe whose
    other end the command alone holds and never writes to. The kernel closes that end as the
    command ends, before its parent can see it has ended, and a pipe's last writer closing signals
    the reader's owner (``O_ASYNC``): here SIGKILL (Linux's ``F_SETSIG``). That holds whoever the
    worker's parent is (the fork server, ``lab.running.forkserver``). Elsewhere the worker's
    ``StopFlag`` notices at the next episode's end that the pipe has closed."""
    if sys.platform != "linux":
        return
    try:
        fcntl.fcntl(lifeline, fcntl.F_SETSIG, signal.SIGKILL)
        fcntl.fcntl(lifeline, fcntl.F_SETOWN, os.getpid())
        fcntl.fcntl(lifeline, fcntl.F_SETFL, fcntl.fcntl(lifeline, fcntl.F_GETFL) | os.O_ASYNC)
    except OSError:
        return  # refused: the StopFlag's poll remains
    if closed(lifeline):  # it ended before the call
        os._exit(1)


def closed(lifeline: int) -> bool:
    """Whether the command's end of ``lifeline`` has closed: nothing is written to it, so the pipe
    is readable only at its end of file."""
    return bool(select.select([lifeline], [], [], 0)[0])


class StopFlag:
    """Set by SIGINT or SIGTERM; the runs check it between episodes, and ``now`` (a second signal,
    to end at once) between steps. The handler only records the signal, and whoever runs the jobs
    forwards the stop. With ``lifeline`` (``die_with``'s), the flag is also set when the command
    is gone (a worker whose command was killed). ``restore`` puts the previous handlers back."""

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM),
                 lifeline: int | None = None) -> None:
        self.signal: int | None = None  # the first one
        self.count = 0
        self._signals, self._lifeline = signals, lifeline
        self._previous: dict[int, object] = {}

    def install(self) -> None:
        """Handle the signals (again, after a library replaced the handlers)."""
        for sig in self._signals:
            previous = signal.signal(sig, self._handle)
            self._previous.setdefault(sig, previous)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def _handle(self, signum: int, _frame) -> None:
        self.signal = self.signal or signum
        self.count += 1

    @property
    def now(self) -> bool:
        """A second signal came: end the runs at once, within their episodes."""
        return self.count >= 2

    def __call__(self) -> bool:
        if self.signal is None and self._lifeline is not None and closed(self._lifeline):
            self.signal = signal.SIGTERM  # the command that started this worker is gone
        return self.signal is not None
