"""Executing planned runs: batches in this process or in ``--workers`` processes, behind one progress
bar, stopped cleanly by SIGINT or SIGTERM."""

from __future__ import annotations

from lab import engine
from lab.files.writing import now, write_json
from lab.planning import Job, batches
from lab.running.forkserver import workers_context
from lab.running.progress import Progress
from lab.running.signals import StopFlag, die_with

import contextlib
import json
import multiprocessing as mp
import signal
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait


@dataclass
class Outcome:
    job: Job
    status: str
    error: str | None = None


JobRunner = Callable[[list[Job], StopFlag], list[Outcome]]


def _worker(channel: Connection, lifeline: Connection) -> None:
    """A worker process of a command: asks it for a batch over ``channel``, trains it, and asks
    again, until it gets None or is asked to stop; it ends with the command (``die_with`` its
    ``lifeline``). The channel is its own: killed in the middle of a message, it breaks only that
    pipe (a queue shared by the workers would stay locked, and every other worker's messages with
    it)."""
    die_with(lifeline.fileno())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the command, which forwards it
    stop = StopFlag((signal.SIGTERM,), lifeline=lifeline.fileno())
    stop.install()
    while not stop():
        channel.send(("ready",))
        task = channel.recv()
        if task is None:
            break
        indices, jobs = task

        def report(steps: int, returns: list[float]) -> None:
            channel.send(("progress", steps, returns))

        def on_end(k: int, status: str, error: str | None, indices=indices) -> None:
            channel.send(("end", indices[k], status, error))

        engine.execute(jobs, stop, report, on_end)


def run_jobs(jobs: list[Job], workers: int, quiet: bool, stop: StopFlag,
             largest_batch: int | None = None) -> list[Outcome]:
    """Execute ``jobs`` in batches (``planning.batches``, at most ``largest_batch`` runs each), in
    this process (one worker) or in ``workers`` processes, until ``stop``."""
    tasks = batches(jobs, workers, largest_batch)
    progress = Progress(jobs, quiet)
    try:
        if min(workers, len(tasks)) <= 1:
            outcomes: dict[int, Outcome] = {}
            for indices in tasks:
                if stop():
                    break

                def on_end(k: int, status: str, error: str | None, indices=indices) -> None:
                    outcomes[indices[k]] = Outcome(jobs[indices[k]], status, error)
                    progress.run_ended(status)

                engine.execute([jobs[i] for i in indices], stop, progress.advance, on_end)
            return [outcomes[i] for i in sorted(outcomes)]
        return _run_in_processes(jobs, tasks, min(workers, len(tasks)), stop, progress)
    finally:
        progress.close()


def _run_in_processes(jobs: list[Job], tasks: list[list[int]], workers: int, stop: StopFlag,
                      progress: Progress) -> list[Outcome]:
    """Hand the batches ``tasks`` to ``workers`` processes, each as it asks for one, and gather how
    their runs end. Each worker has a pipe of its own, read to its end: its messages all arrive
    before the end of file that says it exited, whether it did so in the middle of one or not."""
    ctx = workers_context()  # forked from the fork server (no thread, torch imported), or spawned
    channels: dict[Connection, mp.process.BaseProcess] = {}
    waiting = list(range(len(tasks)))  # the batches not yet handed out, heaviest first
    given: dict[int, mp.process.BaseProcess] = {}  # batch number: the worker training it
    results: dict[int, Outcome] = {}
    forwarded = 0  # stop signals passed on to the workers: the first stops them, the second at once

    def hand_out(channel: Connection) -> None:
        """A worker asks for a batch: the next one, or None (none left, or a stop)."""
        number = waiting.pop(0) if waiting and not stop() else None
        try:
            channel.send(None if number is None else (tasks[number], [jobs[i] for i in tasks[number]]))
        except OSError:  # it died as it asked: the batch waits for another worker
            if number is not None:
                waiting.insert(0, number)
            return
        if number is not None:
            given[number] = channels[channel]

    # the ends that only this process holds, closed however this ends (an exception too): that
    # ends the workers still alive after the joins
    with contextlib.ExitStack() as lifelines:
        for _ in range(workers):
            here, there = ctx.Pipe()
            theirs, ours = ctx.Pipe(duplex=False)
            lifelines.enter_context(ours)
            process = ctx.Process(target=_worker, args=(there, theirs), daemon=True)
            process.start()
            there.close()  # the worker's end is the worker's alone: its exit is an end of file here
            theirs.close()
            channels[here] = process
        open_channels = set(channels)
        while open_channels:
            if stop() and forwarded < min(stop.count, 2):  # a signal to this process stops the workers too
                for process in channels.values():
                    if process.is_alive():  # a worker that ends meanwhile is left alone (no such process)
                        process.terminate()
                forwarded += 1
            for channel in wait(list(open_channels), timeout=0.2):
                try:
                    event = channel.recv()
                except (EOFError, OSError):  # its worker exited, or was killed (perhaps within a message)
                    open_channels.discard(channel)
                    channel.close()
                    continue
                if event[0] == "ready":
                    hand_out(channel)
                elif event[0] == "progress":
                    progress.advance(event[1], event[2])
                else:
                    results[event[1]] = Outcome(jobs[event[1]], event[2], event[3])
                    progress.run_ended(event[2])
        for process in channels.values():
            process.join(timeout=5)
    if not stop():  # not interrupted, yet runs are missing: their worker died (killed, out of memory)
        for number, indices in enumerate(tasks):
            for i in indices:
                if i in results:
                    continue
                if number in given:
                    results[i] = mark_dead(jobs[i], f"its worker process died (exit code "
                                                    f"{given[number].exitcode})")
                else:
                    results[i] = Outcome(jobs[i], "failed", "not run: the worker processes died")
    return [results[i] for i in sorted(results)]


def mark_dead(job: Job, error: str) -> Outcome:
    """Record in a run's JSON that its process was killed: ``interrupted`` (resumable) when it has a
    checkpoint, else ``failed``. A run whose JSON says it ended (its worker died before it could
    say so here) ended so. Returns that outcome."""
    status = "interrupted" if job.files.checkpoint.exists() else "failed"
    if status == "interrupted":
        error += "; the same command resumes it from its last checkpoint"
    try:
        info = json.loads(job.files.json.read_text())
    except (OSError, ValueError):
        return Outcome(job, status, error)
    if info.get("status") != "running":
        return Outcome(job, info.get("status"), info.get("error"))
    info.update(status=status, error=error, end_time=now())
    write_json(job.files.json, info)
    return Outcome(job, status, error)
