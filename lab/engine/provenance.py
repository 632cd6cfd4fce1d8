"""What a run's JSON records of what it is and where it came from: its identity (which names its
folder and labels it), script, configuration, package versions, the code's commit, pinned numerics,
and the host and process that trained it, written when it starts."""

from __future__ import annotations

from lab import kernels, numerics
from lab.files.writing import now
from lab.planning import COMMITTED, Job

import functools
import os
import platform
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch


def versions() -> dict:
    return {"python": platform.python_version(), "torch": torch.__version__,
            "gymnasium": gym.__version__, "numpy": np.__version__, "platform": platform.platform()}


def git(folder: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=folder, capture_output=True, text=True, timeout=30,
                          check=True).stdout.strip()


@functools.cache
def code_commit(folder: Path = COMMITTED.parent) -> str:
    """The commit checked out in ``folder`` (``git describe --always``), with ``-dirty`` when a tracked
    file outside ``results/`` differs from it, once per process; "unknown" outside a git checkout or
    without git. ``results/`` is left out because rerunning the committed runs rewrites it: the code
    that wrote them is clean even while they change."""
    try:
        commit = git(folder, "describe", "--always")
        changed = git(folder, "status", "--porcelain", "--untracked-files=no", "--", ".",
                      f":(exclude){COMMITTED.name}")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not commit:
        return "unknown"
    return commit + "-dirty" if changed else commit


def process_state() -> dict:
    """What this process computes with, for a run's JSON: ``lab.numerics.state()`` and the kernels'
    loops it compiled rather than loaded from numba's cache (``kernels_compiled``)."""
    return {**numerics.state(), "kernels_compiled": kernels.compiled_here()}


def run_info(job: Job, numerics_state: dict) -> dict:
    """The content of a new run's JSON (``status`` running)."""
    return {"algorithm": job.algorithm, "identity": job.identity.record(), "script": job.script,
            "env_id": job.args.env_id, "seed": job.seed, "config": job.config(), "versions": versions(),
            "commit": code_commit(), "numerics": numerics_state, "host": platform.node(),
            "process": os.getpid(), "status": "running",
            "start_time": now(), "end_time": None, "wall_seconds": None, "env_steps": 0,
            "episodes": 0, "error": None, "resumed_at_episode": []}
