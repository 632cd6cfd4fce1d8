"""Throughput benchmark: the batch engine against the same engine with one run per process (K = 1)
and against the common-way reference, each algorithm in one invocation.

    python -m benchmarks.throughput [--runs 10] [--steps 300000] [--workers 2] [--reference-steps 50000]
                                    [--algorithms a2c dqn ...] [--doc docs/speed.md]

For each algorithm, one after the other, so that drift of the machine hits all three:
- engine: --runs runs of --steps steps, trained in batches by --workers processes (the scripts'
  own machinery: planning, worker processes, files);
- engine, K = 1: the same runs, each alone in its process, --workers at a time;
- reference (benchmarks/reference.py, the common way): --workers runs of --reference-steps steps,
  one per process;
- engine, unpinned: the engine measurement again in a process started with PINNED_NUMERICS=0, every
  library on its fastest path for this CPU (the cost of the pinned numerics).
Every process runs one torch thread on its own core. Printed per algorithm: steps/s per core of each
(all steps over wall time, start-up included, per worker), over the whole runs and over the first
--reference-steps steps of every run (the phase of learning the reference ran), the ratios, and
the peak resident memory of one process.
"""

from __future__ import annotations

from lab import numerics  # first: importing lab pins torch's and NumPy's code paths

import concurrent.futures
import json
import multiprocessing as mp
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.printed import printed_parser

ROOT = Path(__file__).resolve().parent.parent

SCRIPTS = ["reinforce", "actor_critic", "a2c", "a2c_entropy", "ppo", "dqn"]  # the report's order, PPO, DQN


def _peak_children_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def measure_engine(algorithm: str, runs: int, steps: int, workers: int, first: int, alone: bool) -> dict:
    """Train ``runs`` runs in a fresh folder with the engine; ``alone``: one run per batch."""
    from lab import planning
    from lab.running import workers as running

    import importlib

    module = importlib.import_module(algorithm)
    with tempfile.TemporaryDirectory() as results:
        parser = module.parser()
        args = parser.parse_args(["--total-steps", str(steps), "--runs", str(runs), "--results-dir", results])
        jobs = parser.jobs(module.train, args)
        batches = planning.batches(jobs, workers, 1 if alone else None)
        start = time.perf_counter()
        outcomes = running.run_jobs(jobs, workers, True, running.StopFlag(), 1 if alone else None)
        seconds = time.perf_counter() - start
        assert all(o.status == "completed" for o in outcomes), [o.error for o in outcomes]
        done, first_seconds = 0, 0.0
        for batch in batches:  # the wall time each batch took for its runs' first ``first`` steps
            reached = []
            for i in batch:
                rows = [line.split(",") for line in jobs[i].files.csv.read_text().splitlines()[1:]]
                done += int(rows[-1][1])
                reached.append(next(float(r[-1]) for r in rows if int(r[1]) >= first))
            first_seconds += max(reached)
    return {"steps": done, "seconds": seconds, "first_rate": runs * first / first_seconds,
            "peak_mb": _peak_children_mb()}


def _reference_run(algorithm: str, steps: int, seed: int) -> dict:
    os.environ.update(numerics.ENVIRONMENT)  # the reference runs pinned too, like the engine
    import torch

    from benchmarks import reference

    torch.set_num_threads(1)
    start = time.perf_counter()
    out = reference.train(algorithm, steps, seed)
    out["seconds"] = time.perf_counter() - start
    return out


def measure_reference(algorithm: str, steps: int, workers: int) -> dict:
    """``workers`` reference runs in parallel, one per process."""
    ctx = mp.get_context("spawn")
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        outs = list(pool.map(_reference_run, [algorithm] * workers, [steps] * workers,
                             range(42, 42 + workers)))
    seconds = time.perf_counter() - start
    return {"steps": sum(o["steps"] for o in outs), "seconds": seconds,
            "first_rate": sum(o["steps"] for o in outs) / sum(o["seconds"] for o in outs),
            "peak_mb": _peak_children_mb()}


def in_fresh_process(fn, *args) -> dict:
    """``fn(*args)`` in a new interpreter, so that each measurement's peak memory is its own."""
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def unpinned(algorithm: str, runs: int, steps: int, workers: int, first: int) -> dict:
    """``measure_engine`` in an interpreter started without the pinned settings (PINNED_NUMERICS=0):
    every library on its fastest path for this CPU."""
    env = {k: v for k, v in os.environ.items() if k not in numerics.ENVIRONMENT}
    env.update(numerics.THREADS, PINNED_NUMERICS="0")
    code = ("import json; from benchmarks import throughput; "
            f"print(json.dumps(throughput.measure_engine({algorithm!r}, {runs}, {steps}, {workers}, {first}, "
            "False)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = printed_parser(__doc__, "benchmark")
    parser.add_argument("--runs", type=int, default=10, help="runs of each engine measurement")
    parser.add_argument("--steps", type=int, default=300_000, help="steps of each engine run")
    parser.add_argument("--workers", type=int, default=2, help="processes (and cores) of every measurement")
    parser.add_argument("--reference-steps", type=int, default=50_000, help="steps of each reference run")
    parser.add_argument("--algorithms", nargs="+", choices=SCRIPTS, default=SCRIPTS)
    args = parser.parse_args()
    if args.steps < args.reference_steps:
        parser.error("--steps must be at least --reference-steps")

    pinned = "pinned numerics" if numerics.requested() else "native numerics (PINNED_NUMERICS=0)"
    lines = [f"{numerics.cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"{pinned}; {args.workers} workers, one torch thread each; engine {args.runs} runs x "
             f"{args.steps:,} steps, reference {args.workers} runs x {args.reference_steps:,} steps. "
             "Steps/s per core, start-up included; first steps: each run's first "
             f"{args.reference_steps:,}, the phase the reference ran.", "",
             "| algorithm | engine | engine, first steps | K = 1 engine | reference | engine / reference "
             "| engine / reference, first steps | engine / K = 1 | engine, unpinned | pinned / unpinned "
             "| peak RSS MB (engine / K = 1 / reference) |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    print("\n".join(lines), flush=True)
    for algorithm in args.algorithms:
        batched = in_fresh_process(measure_engine, algorithm, args.runs, args.steps, args.workers,
                                   args.reference_steps, False)
        alone = in_fresh_process(measure_engine, algorithm, args.runs, args.steps, args.workers,
                                 args.reference_steps, True)
        ref = in_fresh_process(measure_reference, algorithm, args.reference_steps, args.workers)
        native = unpinned(algorithm, args.runs, args.steps, args.workers, args.reference_steps)
        rate = {name: m["steps"] / m["seconds"] / args.workers
                for name, m in (("batched", batched), ("alone", alone), ("ref", ref), ("native", native))}
        lines.append(f"| {algorithm} | {rate['batched']:,.0f} | {batched['first_rate']:,.0f} "
                     f"| {rate['alone']:,.0f} | {ref['first_rate']:,.0f} "
                     f"| {rate['batched'] / ref['first_rate']:.1f}x "
                     f"| {batched['first_rate'] / ref['first_rate']:.1f}x "
                     f"| {rate['batched'] / rate['alone']:.1f}x | {rate['native']:,.0f} "
                     f"| {rate['batched'] / rate['native']:.2f} "
                     f"| {batched['peak_mb']:.0f} / {alone['peak_mb']:.0f} / {ref['peak_mb']:.0f} |")
        print(lines[-1], flush=True)
    if args.doc is not None:
        from lab.analysis.readme import replace_block

        replace_block(args.doc, "benchmark", "\n".join(lines))


if __name__ == "__main__":
    main()
