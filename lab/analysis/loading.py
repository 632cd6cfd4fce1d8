"""Reading the logged runs: each run's CSV (or .csv.gz) and JSON, checked, a method's seeds, the
results of an experiment, and the sweep folders written by sweep.py."""

from __future__ import annotations

from lab.analysis.catalogue import ALGORITHMS, label
from lab.naming import Identity

import csv
import gzip
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FIRST_COLUMNS = ["episode", "env_steps", "return", "length"]


class ResultsError(Exception):
    """A results file that cannot be used; the message names it and the problem."""


@dataclass
class RunData:
    """One completed run: per-episode cumulative steps and returns."""

    path: Path
    env_steps: np.ndarray  # (E,) int, increasing
    returns: np.ndarray  # (E,) float
    total_steps: int | None = None  # the run's --total-steps
    final_evaluation: float | None = None  # the mean return of its final evaluation, if it had one
    evaluations: np.ndarray | None = None  # (V, 2): env_steps and mean return of each evaluation
    config: dict | None = None  # the flags it ran with (its JSON's "config")
    wall_seconds: float | None = None  # how long it trained (its JSON's; pauses between resumes left out)


@dataclass
class AlgorithmRuns:
    """The runs of one method (or sweep setting), from its folder."""

    name: str  # the folder's name
    runs: list[RunData]
    incomplete: list[str]  # one reason per run left out
    identity: Identity | None = None  # what its runs are, as their JSONs record (None: named by the folder)

    def __post_init__(self) -> None:
        self.identity = self.identity or Identity(self.name)

    @property
    def label(self) -> str:
        """What its runs are, in the figures' and tables' words (``A2C, n_step=5``)."""
        return label(self.identity)


def read_csv_text(path: Path) -> str:
    """The text of a CSV, gzipped (``.gz``) or not."""
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt") as f:
                return f.read()
        return path.read_text()
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{path}: cannot be read ({exc})") from None


def not_a_number(lines: list[str]) -> str:
    """Which line of a CSV's ``lines`` has a value in its first four fields that is not a number."""
    for i, line in enumerate(lines[1:], start=2):
        values = line.split(",")[:4]
        try:
            [float(value) for value in values]
        except ValueError:
            return f"line {i} has a value that is not a number: {values}"
    return "a value is not a number"


def parse_run_csv(path: Path, environments: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check a run's CSV and return its (episode, env_steps, return) columns, each ``(E,)``. A run
    of whole episodes counts its env steps as the running sum of their lengths; one that played
    rollouts of ``environments`` environments at once (PPO's ``num_envs``), as all the steps of
    its environments, which never fall and hold at least the episodes' so far."""
    text = read_csv_text(path)
    if not text.strip():
        raise ResultsError(f"{path}: empty file")
    if not text.endswith("\n"):
        raise ResultsError(f"{path}: the last line is cut off (truncated file)")
    lines = text.splitlines()  # the runs' CSVs hold numbers, never a quoted comma
    header = lines[0].split(",")
    if header[:4] != FIRST_COLUMNS:
        raise ResultsError(f"{path}: header starts {header[:4]}, expected {FIRST_COLUMNS}")
    if len(lines) < 2:
        raise ResultsError(f"{path}: no episodes")
    fields = np.array([line.count(",") + 1 for line in lines[1:]])
    wrong = np.flatnonzero(fields != len(header))
    if wrong.size:
        line = wrong[0] + 2
        raise ResultsError(f"{path}: line {line} has {fields[line - 2]} fields, the header {len(header)}")
    try:  # NumPy's parser, in C: four times as fast as float() a value; no line is a comment
        data = np.loadtxt(lines[1:], delimiter=",", usecols=range(4), ndmin=2, dtype=np.float64,
                          comments=None)
    except ValueError:
        raise ResultsError(f"{path}: {not_a_number(lines)}") from None
    episode, steps, returns, length = data.T
    if not np.all(np.isfinite(data)):
        raise ResultsError(f"{path}: a value is not finite")
    if not np.array_equal(episode, np.arange(1, len(episode) + 1)):
        raise ResultsError(f"{path}: episodes are not numbered 1, 2, 3, ...")
    if environments is None:
        bad, what = np.flatnonzero(steps != np.cumsum(length)), "is not the running sum of lengths"
    else:
        bad = np.flatnonzero((steps < np.cumsum(length)) | (np.diff(steps, prepend=0) < 0)
                             | (steps % environments != 0))
        what = f"falls, counts fewer steps than its episodes or is not a multiple of {environments}"
    if bad.size:
        raise ResultsError(f"{path}: line {bad[0] + 2}: env_steps {what}")
    return episode, steps, returns


def read_evaluations(meta: Path) -> np.ndarray | None:
    """A run's evaluation CSV beside its JSON, as ``(V, 2)``: env_steps and mean return."""
    stem = meta.with_suffix("")
    path = next((p for p in (stem.with_suffix(".eval.csv"), stem.with_suffix(".eval.csv.gz")) if p.exists()),
                None)
    if path is None:
        return None
    rows = list(csv.DictReader(io.StringIO(read_csv_text(path))))
    try:
        return np.array([[float(r["env_steps"]), float(r["mean_return"])] for r in rows]).reshape(-1, 2)
    except (KeyError, TypeError, ValueError):
        raise ResultsError(f"{path}: not an evaluation CSV (env_steps,mean_return,...)") from None


def load_algorithm(folder: Path) -> AlgorithmRuns:
    """Every seed of one algorithm: completed runs checked and read, the others only counted."""
    runs, incomplete, identity = [], [], None
    jsons = sorted(folder.glob("seed_*.json"), key=lambda p: int(p.stem.split("_")[1]))
    csvs = {p.name.split(".")[0] for p in folder.glob("seed_*.csv*") if not p.name.endswith(".tmp")}
    for stem in sorted(csvs - {p.stem for p in jsons}):
        incomplete.append(f"{stem}: no JSON beside the CSV")
    for meta in jsons:
        try:
            info = json.loads(meta.read_text())
            status, total = info["status"], int(info["config"]["total_steps"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ResultsError(f"{meta}: unreadable run description ({exc})") from None
        identity = identity or recorded_identity(meta, info, folder.name)
        if status != "completed":
            incomplete.append(f"{meta.stem}: {status}")
            continue
        candidates = [meta.with_suffix(".csv"), meta.with_suffix(".csv.gz")]
        path = next((p for p in candidates if p.exists()), None)
        if path is None:
            raise ResultsError(f"{meta}: says completed but there is no {meta.stem}.csv or .csv.gz")
        environments = info["config"].get("num_envs")  # rollouts: episodes under way at the end have no row
        _, steps, returns = parse_run_csv(path, environments)
        reached = steps[-1] if environments is None else info["env_steps"]
        if reached < total:
            incomplete.append(f"{meta.stem}: stops at {int(reached)} of {total} steps")
            continue
        final = info.get("final_evaluation")
        runs.append(RunData(path, steps.astype(np.int64), returns, total,
                            final["mean_return"] if final else None, read_evaluations(meta), info["config"],
                            info.get("wall_seconds")))
    return AlgorithmRuns(folder.name, runs, incomplete, identity)


def recorded_identity(meta: Path, info: dict, folder: str) -> Identity:
    """The identity a run's JSON records (``lab.naming.Identity``; an older JSON's: its folder's)."""
    try:
        return Identity.recorded(info.get("identity"), folder)
    except (KeyError, TypeError, AttributeError) as exc:
        raise ResultsError(f"{meta}: unreadable identity ({exc})") from None


def folder_identity(folder: Path) -> Identity:
    """What a folder's runs are, as the first of their JSONs that records it says (``Identity``)."""
    for meta in sorted(folder.glob("seed_*.json")):
        try:
            info = json.loads(meta.read_text())
        except (OSError, ValueError):
            continue
        return recorded_identity(meta, info if isinstance(info, dict) else {}, folder.name)
    return Identity(folder.name)


def folders_of_runs(root: Path) -> list[Path]:
    """The folders of runs under ``root`` (those with a run's JSON), by name."""
    return sorted(p for p in root.iterdir() if p.is_dir() and any(p.glob("seed_*.json")))


def select(root: Path, name: str, one: bool = False) -> list[Path]:
    """The folders under ``root`` that ``name`` selects: the folder of that name, or the folders of
    runs of the method ``name`` (``a2c``: ``a2c-total_steps=10000``, ``a2c-n_step=5``), by name;
    with ``one``, exactly one. A ``ResultsError`` lists the folders there are otherwise."""
    if (root / name).is_dir() and any((root / name).glob("seed_*.json")):
        return [root / name]
    held = folders_of_runs(root) if root.is_dir() else []
    found = [p for p in held if folder_identity(p).method == name]
    if found and (len(found) == 1 or not one):
        return found
    if found:
        raise ResultsError(f"{root}: {name} names {len(found)} folders of runs, "
                           f"{', '.join(p.name for p in found)}: name one of them")
    there = ", ".join(p.name for p in held) or "none"
    raise ResultsError(f"{root}: no runs of {name}; the folders of runs there: {there}")


def load_results(results_dir: Path, env_id: str, algorithms: list[str] | None = None) -> list[AlgorithmRuns]:
    """The runs of each of ``algorithms`` that has a folder under ``<results_dir>/<env_id>`` (None:
    every folder of runs there, the catalogue's methods first, in its order, each followed by its
    folders of other flags, then the others by name)."""
    root = results_dir / env_id
    if not root.is_dir():
        raise ResultsError(f"{root}: no such results folder")
    if algorithms is None:
        held = [load_algorithm(p) for p in folders_of_runs(root)]
        order = list(ALGORITHMS)

        def place(alg: AlgorithmRuns) -> tuple:
            method = alg.identity.method
            return (order.index(method) if method in order else len(order), method, bool(alg.identity.flags),
                    alg.name)

        found = sorted(held, key=place)
    else:
        found = [load_algorithm(p) for p in dict.fromkeys(p for a in algorithms for p in select(root, a))]
    if not found:
        raise ResultsError(f"{root}: no runs")
    return found


def seed_of(run: RunData) -> int:
    """The seed of a run, from its file's name (``seed_42.csv.gz``: 42)."""
    return int(run.path.name.split(".")[0].removeprefix("seed_"))


def first_seeds(alg: AlgorithmRuns, n: int) -> AlgorithmRuns:
    """The completed runs of the ``n`` lowest seeds (the report's protocol: seeds 42-46)."""
    return AlgorithmRuns(alg.name, sorted(alg.runs, key=seed_of)[:n], alg.incomplete, alg.identity)


def by_length(algorithms: list[AlgorithmRuns]) -> dict[int | None, list[str]]:
    """The methods with completed runs grouped by their runs' ``--total-steps``, the longest first:
    total -> names. (A folder's runs share one; ``mixed_totals`` says when they do not.)"""
    groups: dict[int | None, list[str]] = {}
    for alg in algorithms:
        if alg.runs:
            groups.setdefault(alg.runs[0].total_steps, []).append(alg.name)
    return dict(sorted(groups.items(), key=lambda item: -(item[0] or 0)))


def mixed_totals(runs: list[RunData]) -> str | None:
    """Why runs of different ``--total-steps`` cannot share a figure (their curves would all be cut
    to the shortest), naming them; None when they agree."""
    by_total: dict[int | None, dict[str, list[str]]] = {}
    for run in runs:
        seeds = by_total.setdefault(run.total_steps, {}).setdefault(run.path.parent.name, [])
        seeds.append(str(seed_of(run)))
    if len(by_total) < 2:
        return None
    listed = "; ".join(f"--total-steps {total}: " + ", ".join(f"{folder} seed {' '.join(seeds)}"
                                                              for folder, seeds in folders.items())
                       for total, folders in by_total.items())
    return f"the runs do not share one --total-steps ({listed}); plot them apart or rerun them"


@dataclass
class Sweep:
    """A sweep folder written by sweep.py: one set of runs per setting of the swept flags."""

    name: str  # the folder's name
    description: dict  # the sweep's sweep.json
    settings: list[AlgorithmRuns]  # in the grid's order

    @property
    def variant(self) -> Identity:
        """What the sweep's fixed flags make of its script (``a2c``, ``a2c, total_steps=20000``); a
        sweep written before sweep.json recorded it: its ``variant`` folder's name, or its method."""
        return Identity.recorded(self.description.get("variant"), self.description["results_name"])

    @property
    def label(self) -> str:
        return label(self.variant)


def load_sweep(folder: Path) -> Sweep:
    """A sweep folder written by sweep.py; settings without any run count as incomplete."""
    try:
        description = json.loads((folder / "sweep.json").read_text())
        env_id, names = description["env_id"], description["settings"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResultsError(f"{folder / 'sweep.json'}: not a sweep written by sweep.py ({exc})") from None
    root = folder / env_id
    settings = [load_algorithm(root / n) if (root / n).is_dir() else AlgorithmRuns(n, [], ["no runs"])
                for n in names]
    return Sweep(folder.name, description, settings)
