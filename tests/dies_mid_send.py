"""``a2c.train``, but the worker process that trains seed 42 alone is killed in the middle of a
message to its command: the first one of the kind that ``DIE_MID_SEND`` names (``progress`` or
``end``), half written. A job's ``train`` for ``tests/test_crashes.py``, imported by the workers.

A batch reports its progress at most five times a second, and once more as a run ends (after its
JSON says how it ended): a run that ends within 0.2 s of its start, as a short one can on a fast
idle core, sends its first progress message only then, and the kill would find it completed. So
for ``progress`` this worker reports after every update: its first progress message goes out while
its run trains, however fast the machine."""

from lab.engine import reporting

import os
import pickle
import signal
import struct
from multiprocessing import connection

import a2c

SEED = 42


def train(runs) -> None:
    if [job.seed for job in runs.jobs] == [SEED]:
        kind, send = os.environ["DIE_MID_SEND"], connection.Connection._send_bytes

        def half_then_die(self, buffer) -> None:
            data = bytes(buffer)
            if pickle.loads(data)[0] == kind:  # the length, then half the message, as a kill would leave it
                os.write(self.fileno(), struct.pack("!i", len(data)) + data[: len(data) // 2])
                os.kill(os.getpid(), signal.SIGKILL)
            send(self, buffer)

        connection.Connection._send_bytes = half_then_die
        if kind == "progress":
            reporting.ProgressReport.flush_if_due = reporting.ProgressReport.flush
    a2c.train(runs)
