"""What the fsyncs cost: one batch of runs trained in this process with a checkpoint every
``--checkpoint-every`` seconds (far more often than the default 60 s, to have many), as it is and
with ``os.fsync`` made a no-op, alternately; each checkpoint (``Lifecycle.save_checkpoint``: the
CSVs synced, the state serialised, written, synced and renamed, the folder synced) and each fsync
timed. Prints, per script: the fsyncs per checkpoint, what one takes, what a checkpoint takes with
and without them, and what they cost a batch at the default period.

    python -m benchmarks.fsync_cost --doc docs/durability.md
    python -m benchmarks.fsync_cost --scripts a2c --steps 200000 --results-dir /mnt/other-disk
"""

from __future__ import annotations

from lab import engine, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.engine.lifecycle import Lifecycle

import importlib
import os
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.printed import Printed, printed_parser

DEFAULT_PERIOD = 60.0  # seconds: --checkpoint-every's default


def measured(script: str, steps: int, runs: int, every: float, results_dir: Path | None,
             sync: bool) -> dict:
    """One batch: the seconds of each checkpoint and of each fsync made in one, its wall time."""
    module = importlib.import_module(script)
    parser = module.parser()
    timings: dict = {"checkpoints": [], "fsyncs": [], "sizes": []}
    fsync, save = os.fsync, Lifecycle.save_checkpoint
    saving = [False]

    def timed_fsync(fd: int) -> None:
        start = time.perf_counter()
        if sync:
            fsync(fd)
        if saving[0]:
            timings["fsyncs"].append(time.perf_counter() - start)

    def timed_save(lifecycle: Lifecycle, run: int) -> bool:
        saving[0], start = True, time.perf_counter()
        try:
            return save(lifecycle, run)
        finally:
            timings["checkpoints"].append(time.perf_counter() - start)
            timings["sizes"].append(lifecycle.checkpoints.jobs[run].files.checkpoint.stat().st_size)
            saving[0] = False

    os.fsync, Lifecycle.save_checkpoint = timed_fsync, timed_save
    try:
        with tempfile.TemporaryDirectory(dir=results_dir) as tmp:
            args = parser.parse_args(["--total-steps", str(steps), "--runs", str(runs), "--results-dir", tmp,
                                      "--quiet", "--checkpoint-every", str(every)])
            start = time.perf_counter()
            jobs = parser.jobs(module.train, args)
            ended = engine.execute(jobs, lambda: False, lambda steps, returns: None)
            timings["wall"] = time.perf_counter() - start
    finally:
        os.fsync, Lifecycle.save_checkpoint = fsync, save
    assert all(status == "completed" for status, _ in ended), ended
    return timings


def summary(script: str, runs: int, synced: list[dict], unsynced: list[dict]) -> str:
    """One line: the fsyncs and checkpoints (medians and means), the batches' wall times, and the
    fsyncs' share of the training time at the default period, from what they added to each batch."""
    checkpoints = [len(t["checkpoints"]) for t in synced]
    per_checkpoint = sum(len(t["fsyncs"]) for t in synced) / sum(checkpoints)
    fsyncs = [s for t in synced for s in t["fsyncs"]]
    with_sync, without = ([s for t in ts for s in t["checkpoints"]] for ts in (synced, unsynced))
    size = statistics.median(s for t in synced for s in t["sizes"])
    walls = [[t["wall"] for t in ts] for ts in (synced, unsynced)]
    added = (statistics.mean(walls[0]) - statistics.mean(walls[1])) / statistics.mean(checkpoints)
    share = runs * max(added, statistics.mean(with_sync) - statistics.mean(without)) / DEFAULT_PERIOD

    def ms(values: list[float]) -> str:
        return f"{statistics.median(values) * 1e3:.2f} ms median, {statistics.mean(values) * 1e3:.2f} ms mean"

    def seconds(values: list[float]) -> str:
        return " and ".join(f"{v:.1f}" for v in values) + " s"

    return (f"- {script}: {sum(checkpoints)} checkpoints of {size / 1e3:.0f} kB, {per_checkpoint:.0f} fsyncs "
            f"each; an fsync {ms(fsyncs)}; a checkpoint {ms(with_sync)} with them, {ms(without)} without. "
            f"The batches: {seconds(walls[0])} with, {seconds(walls[1])} without, {added * 1e3:.1f} ms more "
            f"per checkpoint. At the default --checkpoint-every {DEFAULT_PERIOD:.0f}, a batch of {runs} runs "
            f"makes {runs} checkpoints a minute; their fsyncs take {share:.3%} of its training time")


def main() -> None:
    parser = printed_parser(__doc__, "fsync-cost")
    parser.add_argument("--scripts", nargs="+", default=["a2c", "dqn"])
    parser.add_argument("--steps", type=int, default=100_000, help="steps of each run")
    parser.add_argument("--runs", type=int, default=5, help="runs in the batch")
    parser.add_argument("--checkpoint-every", type=float, default=0.1, metavar="SECONDS")
    parser.add_argument("--repeats", type=int, default=2, help="batches with and without fsync, alternately")
    parser.add_argument("--results-dir", type=Path, default=None,
                        help="where the runs write (the disk whose fsyncs are measured); default: the "
                             "temporary folder")
    args = parser.parse_args()
    where = args.results_dir or Path(tempfile.gettempdir())
    printed = Printed(f"{numerics.cpu_model()}; runs written under {where}; {args.runs} runs x "
                      f"{args.steps:,} steps in one process, a checkpoint every {args.checkpoint_every:g} s, "
                      f"{args.repeats} batches with fsync and as many with os.fsync a no-op, "
                      "alternately:", "")
    for script in args.scripts:
        synced, unsynced = [], []
        for _ in range(args.repeats):
            for sync, into in ((True, synced), (False, unsynced)):
                into.append(measured(script, args.steps, args.runs, args.checkpoint_every, args.results_dir,
                                     sync))
        printed.add(summary(script, args.runs, synced, unsynced))
    printed.write(args.doc, "fsync-cost")


if __name__ == "__main__":
    main()
