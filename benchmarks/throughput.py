"""Throughput benchmark: the project's training loop against the common-way reference.

    python benchmarks/throughput.py [--steps 200000] [--reference-steps 20000] [--algorithms a2c ...]

Each measurement runs in a fresh process pinned to one core with one torch thread. For every
algorithm the project's loop (``common.execute``: collection, updates, CSV logging) and the reference
(``benchmarks/reference.py``) run one after the other, so drift of the machine hits both. Printed per
algorithm: steps/s of each and their ratio, over the project's whole measured run and over the same
first steps the reference ran (the same phase of learning); the share of time spent collecting
episodes; and peak resident memory.
"""

import argparse
import concurrent.futures
import multiprocessing as mp
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

# the policy-gradient scripts in the report's order, then DQN (its default variant, replay + target);
# named here rather than taken from plot_results, whose scipy import would weigh on every measured
# process's memory
SCRIPTS = ["reinforce", "actor_critic", "a2c", "a2c_entropy", "dqn"]


def _prepare() -> None:
    """One core, one torch thread, and the one-time lazy imports of torch done before timing."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    import torch

    torch.set_num_threads(1)
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # its first use imports torch._dynamo


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure_project(algorithm: str, steps: int, seed: int, phase_steps: int) -> dict:
    _prepare()
    import importlib

    import common

    module = importlib.import_module(algorithm)
    collect = 0.0
    episodes = common.Run.episodes

    def timed_episodes(run, policy):
        nonlocal collect
        source = episodes(run, policy)
        while True:
            start = time.perf_counter()
            try:
                episode = next(source)
            except StopIteration:
                return
            collect += time.perf_counter() - start
            yield episode

    common.Run.episodes = timed_episodes  # DQN learns within episodes: its share is not measured
    with tempfile.TemporaryDirectory() as results:
        args = module.parser().parse_args(["--total-steps", str(steps), "--results-dir", results])
        job = common.Job(algorithm, module.train, args, seed)
        start = time.perf_counter()
        status, error = common.execute(job, lambda: False, lambda steps, returns: None)
        seconds = time.perf_counter() - start
        assert status == "completed", error
        rows = [line.split(",") for line in job.path(".csv").read_text().splitlines()[1:]]
    done = int(rows[-1][1])
    phase = next(r for r in rows if int(r[1]) >= phase_steps)  # wall_seconds is the last column
    return {"steps": done, "seconds": seconds, "collect_s": collect or None, "episodes": len(rows),
            "phase_steps": int(phase[1]), "phase_seconds": float(phase[-1]), "peak_mb": _peak_mb()}


def measure_reference(algorithm: str, steps: int, seed: int) -> dict:
    _prepare()
    import reference

    start = time.perf_counter()
    out = reference.train(algorithm, steps, seed)
    out.update(seconds=time.perf_counter() - start, peak_mb=_peak_mb())
    return out


def in_fresh_process(fn, *args) -> dict:
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200_000, help="steps of the project's loop")
    parser.add_argument("--reference-steps", type=int, default=20_000, help="steps of the reference")
    parser.add_argument("--seed", type=int, default=42)
    parser.add_argument("--algorithms", nargs="+", choices=SCRIPTS, default=SCRIPTS)
    parser.add_argument("--readme", type=Path, default=None,
                        help="also put the table into this file's <!-- benchmark --> block")
    args = parser.parse_args()
    if args.steps < args.reference_steps:
        parser.error("--steps must be at least --reference-steps")

    lines = [f"{cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}; one core, one "
             f"torch thread; project {args.steps:,} steps, reference {args.reference_steps:,} steps.", "",
             "| algorithm | project steps/s | reference steps/s | ratio | ratio, same first steps "
             "| collecting (project / reference) | peak RSS MB (project / reference) |",
             "| --- | ---: | ---: | ---: | ---: | --- | --- |"]
    print("\n".join(lines), flush=True)
    for algorithm in args.algorithms:
        ours = in_fresh_process(measure_project, algorithm, args.steps, args.seed, args.reference_steps)
        ref = in_fresh_process(measure_reference, algorithm, args.reference_steps, args.seed)
        ours_rate, ref_rate = ours["steps"] / ours["seconds"], ref["steps"] / ref["seconds"]
        phase_rate = ours["phase_steps"] / ours["phase_seconds"]
        share = "-" if ours["collect_s"] is None else f"{ours['collect_s'] / ours['seconds']:.0%}"
        collect = f"{share} / {ref['collect_s'] / ref['seconds']:.0%}"
        memory = f"{ours['peak_mb']:.0f} / {ref['peak_mb']:.0f}"
        lines.append(f"| {algorithm} | {ours_rate:,.0f} | {ref_rate:,.0f} | {ours_rate / ref_rate:.1f}x "
                     f"| {phase_rate / ref_rate:.1f}x | {collect} | {memory} |")
        print(lines[-1], flush=True)
    if args.readme is not None:
        import common

        common.replace_block(args.readme, "benchmark", "\n".join(lines))


if __name__ == "__main__":
    main()
