"""What an algorithm script (and sweep.py, reproduce.py) does once its flags are parsed: lock the runs,
plan them, run them behind one progress bar, and say how they ended, as an exit status."""

from __future__ import annotations

from lab import cli
from lab.files.locks import LiveRunError, RunLocks
from lab.planning import Job, plan
from lab.running.workers import JobRunner, Outcome, StopFlag, run_jobs
from lab.wording import plot_command, plural, them

import argparse
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn


def summarize(todo: list[Job], outcomes: list[Outcome], signum: int | None) -> int:
    """Print one line per run of ``todo`` that did not complete, in order, those a stop left
    unstarted too; return the exit status."""
    ended = {id(o.job): o for o in outcomes}
    for job in todo:
        o = ended.get(id(job))
        if o is None:  # stopped before it began: its files (if any) are as they were
            again = "resume it" if job.files.checkpoint.exists() else "train it"
            print(f"{job.describe()}: not started: the command was stopped before it began; run the same "
                  f"command again to {again}", file=sys.stderr)
        elif o.status == "failed":
            print(f"{job.describe()}: failed: {o.error} (details in {job.files.json})", file=sys.stderr)
        elif o.status == "interrupted" and o.error:  # its process was killed; it has a checkpoint
            print(f"{job.describe()}: interrupted: {o.error}", file=sys.stderr)
        elif o.status == "interrupted":
            print(f"{job.describe()}: interrupted at {job.files.csv}; run the same command again to resume",
                  file=sys.stderr)
    if signum is not None or len(ended) < len(todo):
        return 128 + (signum or signal.SIGINT)
    return cli.EXIT_FAILED if any(o.status != "completed" for o in outcomes) else 0


def launch(jobs: list[Job], args: argparse.Namespace, parser: argparse.ArgumentParser,
           runner: JobRunner | None = None, prepare: Callable[[], None] | None = None,
           then: tuple[str, str] | None = None) -> int:
    """Lock the runs, plan them (skip, resume, refuse to overwrite or to touch a live run), run them,
    and return the exit status.

    ``runner`` executes the jobs to run; by default ``run_jobs`` with ``--workers`` processes.
    ``prepare`` is called once the plan stands, before anything is removed or run. ``then`` (what
    to do next, and the command) makes a command that succeeds end with one line: where its runs
    are, and that command."""
    locks = RunLocks()
    try:
        try:
            for job in jobs:
                locks.acquire(job.files, job.describe())
        except LiveRunError as exc:
            parser.error(str(exc))
        planned = plan(jobs, args.force)
        if planned.error:
            parser.error(planned.error)
        running = {id(job) for job in planned.todo}
        for job in jobs:
            if id(job) not in running:
                locks.release(job.files)
        for note in planned.notes:
            print(note, file=sys.stderr)
        if prepare is not None:
            prepare()
        for job in planned.fresh:
            job.files.remove()
        status = execute(planned.todo, args, runner) if planned.todo else 0
        if status == 0 and then is not None:
            print(ended(jobs, len(planned.todo), *then))
        return status
    finally:
        locks.release_all()


def execute(todo: list[Job], args: argparse.Namespace, runner: JobRunner | None) -> int:
    """Run the planned jobs and say how each ended behind the signal handlers (a Ctrl-C while the
    lines are printed only counts); the exit status. The handlers are restored as it returns."""
    stop = StopFlag()
    stop.install()
    try:
        outcomes = run_jobs(todo, args.workers, args.quiet, stop) if runner is None else runner(todo, stop)
        return summarize(todo, outcomes, signum=stop.signal)
    finally:
        stop.restore()


def exit_with(status: int) -> NoReturn:
    """End the command with ``status``. Once a signal has stopped it (128 + the signal), a further
    Ctrl-C or SIGTERM while it exits is ignored: Python's default handler would end the ending
    command with a traceback and another status (-2, not 130)."""
    if status > 128:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.exit(status)


def ended(jobs: list[Job], trained: int, verb: str, command: str) -> str:
    """The last line of a command that succeeded: where its runs are, and what to run next."""
    where = Path(os.path.commonpath([str(job.folder) for job in jobs]))
    total = len(jobs)
    if trained == total:
        done = f"wrote {plural(total, 'run')} to {where}"
    elif trained == 0:
        done = f"{plural(total, 'run')} already in {where}"
    else:
        done = f"wrote {plural(trained, 'run')} to {where} ({total - trained} already there)"
    return f"{done}; {verb} {them(total)}: {command}"


def run(train: Callable, parser: cli.ScriptParser, argv: list[str] | None = None) -> int:
    """What an algorithm script does: parse and check the flags, run the seeds, return the exit
    status. Bad flags exit (SystemExit) with status 2 and one line on stderr."""
    args = parser.parse_args(argv)
    cli.check_env_id(parser, args.env_id, getattr(args, "action_bins", None))
    cli.check_numerics(parser)
    cli.check_tensorboard(parser, args)
    then = ("plot", plot_command(args.results_dir, args.env_id))
    return launch(parser.jobs(train, args), args, parser, then=then)


def main(train: Callable, parser: cli.ScriptParser) -> None:
    """Entry point of an algorithm script."""
    exit_with(run(train, parser))
