"""A sweep's batches as Ray tasks, here or on a cluster. Each task trains one batch in a temporary
folder of its node, from the files of its runs shipped to it (an interrupted run resumes there), and
ships the runs' files back, which are written here as the task ends. A coordinator actor on this
machine carries the progress up and a stop request down. Ray is optional:
``pip install -r requirements-ray.txt``."""

from __future__ import annotations

from lab import engine, numerics
from lab.files.writing import write_json
from lab.planning import Job, batches
from lab.running.progress import Progress
from lab.running.ray_coordinator import Coordinator
from lab.running.signals import StopFlag
from lab.running.workers import Outcome

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import socket
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the project's folder: shipped to the nodes
TASK_RETRIES = 3  # Ray reruns a task whose node or worker died this many times
RAY_MISSING = "--ray needs Ray, which is not installed: pip install -r requirements-ray.txt"


KERNEL_CACHE = "lab/__pycache__/kernels.*.nb[ic]"  # numba's cache of lab/kernels.py's loops
# Ray's own switches for what it ships: by default it drops what .gitignore lists, and __pycache__
# and .git whole; here shipped_excludes() says all of it (ray_constants, Ray 2.60). Ray warns of each
# default that is in the folder (".git is now ignored by default"): none is left to warn of
RAY_PACKAGING = {"RAY_RUNTIME_ENV_IGNORE_GITIGNORE": "1", "RAY_OVERRIDE_RUNTIME_ENV_DEFAULT_EXCLUDES": ""}


def shipped_excludes() -> list[str]:
    """What Ray leaves out of the project's folder when it ships it to the nodes (gitignore
    patterns, under ``RAY_PACKAGING``): what .gitignore lists, the runs, the checkpoints, git's
    folder and virtual environments, but for numba's cache of the kernels (``KERNEL_CACHE``). Shipped,
    it spares every task's process compiling the kernels again on its node (seconds each): numba
    keys its cache by the source's content and the pinned target (``lab.numerics``), so the loops
    compiled here are those a node would compile."""
    gitignore = ROOT / ".gitignore"  # a copy of the project may have none
    text = gitignore.read_text() if gitignore.exists() else ""
    ignored = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]
    # Ray matches a folder by its name without the slash: these folders are left out whole, not
    # walked file by file (.venv's thousands); __pycache__/ is walked, for the kernels' cache
    folders = [line.rstrip("/") for line in ignored if line.endswith("/") and line != "__pycache__/"]
    fixed = ["results", ".git", ".venv", "venv", "*.ckpt"]
    return [*dict.fromkeys([*ignored, *folders, *fixed]), f"!{KERNEL_CACHE}"]


@contextlib.contextmanager
def packaging_settings():
    """``RAY_PACKAGING`` in the environment while Ray packs the project (in ``ray.init``), as before after."""
    saved = {name: os.environ.get(name) for name in RAY_PACKAGING}
    os.environ.update(RAY_PACKAGING)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class RayError(Exception):
    """A sweep cannot run on Ray (the cluster is unreachable)."""


class RemoteStop:
    """``should_stop`` of a run on Ray: asks the coordinator, at most four times a second."""

    def __init__(self, coordinator) -> None:
        self.coordinator, self.asked, self.stop = coordinator, 0.0, False

    def __call__(self) -> bool:
        import ray

        if not self.stop and time.monotonic() - self.asked > 0.25:
            self.stop = ray.get(self.coordinator.stop_requested.remote())
            self.asked = time.monotonic()
        return self.stop


def run_remote(jobs: list[Job], files: list[dict[str, bytes]], coordinator
               ) -> list[tuple[str, str | None, dict[str, bytes]]]:
    """A Ray task: one batch of runs in a temporary folder of its node; returns how each ended and
    its files."""
    import ray

    stop = RemoteStop(coordinator)
    if stop():
        return [("not started", None, {})] * len(jobs)
    with tempfile.TemporaryDirectory() as tmp:
        here = [dataclasses.replace(j, args=argparse.Namespace(**{**vars(j.args), "results_dir": Path(tmp)}))
                for j in jobs]
        for job, shipped in zip(here, files, strict=True):
            job.files.write_all(shipped)  # an interrupted run's files, to resume from
        ended = engine.execute(here, stop, lambda steps, returns: coordinator.report.remote(steps, returns))
        node = {"node_id": ray.get_runtime_context().get_node_id(), "node_results_dir": tmp}
        for job, home in zip(here, jobs, strict=True):  # the JSON names where its files belong
            if job.files.json.exists():
                info = json.loads(job.files.json.read_text())
                info["config"]["results_dir"], info["ray"] = str(home.args.results_dir), node
                write_json(job.files.json, info)
        return [(status, error, job.files.read_all())
                for (status, error), job in zip(ended, here, strict=True)]


def check_reachable(address: str) -> None:
    """Fail at once, not after Ray's long retries, when nothing listens at a HOST:PORT address."""
    if address in ("local", "auto") or "://" in address:
        return
    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except (OSError, ValueError) as exc:
        raise RayError(f"nothing answers at {address} ({exc}); is the cluster's head started "
                         "(ray start --head)?") from None


class RayRunner:
    """Runs batches of jobs (``planning.batches``, one per CPU of the cluster) as Ray tasks of one
    CPU each, behind one progress bar, and writes each run's files here as its task ends. At
    ``address``: ``local`` (Ray started on this machine, with ``cpus`` CPUs), ``auto`` (the cluster
    this machine belongs to) or a cluster's ``HOST:PORT``."""

    def __init__(self, address: str, cpus: int, quiet: bool) -> None:
        self.address, self.cpus, self.quiet = address, cpus, quiet

    def __call__(self, jobs: list[Job], stop: StopFlag) -> list[Outcome]:
        import ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        self._connect()
        stop.install()  # again after ray.init, so that SIGINT and SIGTERM stop the runs at an episode's end
        progress = Progress(jobs, self.quiet)
        try:
            here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
            coordinator = ray.remote(num_cpus=0, scheduling_strategy=here)(Coordinator).remote()
            # a task lost with its node (or its worker process) runs again elsewhere, from the files
            # it was given: its runs' rows are the same
            task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(run_remote)
            tasks = batches(jobs, int(ray.cluster_resources().get("CPU", 1)))
            pending = {task.remote([jobs[i] for i in indices], [jobs[i].files.read_all() for i in indices],
                                   coordinator): indices for indices in tasks}
            outcomes: dict[int, Outcome] = {}
            forwarded = False
            while pending:
                if stop() and not forwarded:
                    coordinator.request_stop.remote()
                    forwarded = True
                if stop.count >= 2:  # a second signal: end now; the tasks' runs keep the files they had here
                    for ref in pending:
                        ray.cancel(ref, force=True)
                    break
                done, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0.5)
                for steps, returns in ray.get(coordinator.drain.remote()):
                    progress.advance(steps, returns)
                for ref in done:
                    self._ended(jobs, pending.pop(ref), ref, outcomes, progress)
            return [outcomes[i] for i in sorted(outcomes)]
        finally:
            progress.close()
            ray.shutdown()

    def _connect(self) -> None:
        import ray

        options = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING,
                   "runtime_env": {"working_dir": str(ROOT), "env_vars": dict(numerics.ENVIRONMENT),
                                   "excludes": shipped_excludes()}}
        check_reachable(self.address)
        try:
            with packaging_settings():
                if self.address == "local":
                    ray.init(num_cpus=self.cpus, **options)
                else:
                    ray.init(address=self.address, **options)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RayError(f"cannot connect to Ray at {self.address}: {exc} (a cluster with token "
                           "authentication also needs RAY_AUTH_MODE=token and its token; see "
                           "docs/ray.md)") from None

    @staticmethod
    def _ended(jobs: list[Job], indices: list[int], ref, outcomes: dict[int, Outcome],
               progress: Progress) -> None:
        """A task ended: write its runs' files here and record how each ended."""
        import ray

        try:
            ended = ray.get(ref)
        except ray.exceptions.RayError as exc:
            first_line = str(exc).splitlines()[0]
            ended = [("failed", f"the Ray task failed: {first_line}", {})] * len(indices)
        for i, (status, error, files) in zip(indices, ended, strict=True):
            if status == "not started":
                continue
            if files:
                jobs[i].files.write_all(files)
            outcomes[i] = Outcome(jobs[i], status, error)
            progress.run_ended(status)
