"""Running the scripts as a user would (a subprocess, or the same call in this process), and
reading what they write."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cli
import engine

ROOT = Path(__file__).resolve().parent.parent


def run_script(script: str, *args: str, timeout: float = 240, env: dict | None = None
               ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / script), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def run_in_process(script, *flags: str) -> int:
    """What ``python <script>.py <flags>`` does, in this process: the exit status (2 for bad flags)."""
    try:
        return cli.run(script.train, script.parser(), list(flags))
    except SystemExit as exc:
        return exc.code


def make_runs(script, results: Path, *flags: str, should_stop=lambda: False) -> engine.Runs:
    """The batch of runs of ``script`` with these flags, started, for a test to step by hand."""
    parser = script.parser()
    args = parser.parse_args([*flags, "--results-dir", str(results)])
    runs = engine.Runs(parser.jobs(script.train, args), should_stop, lambda steps, returns: None)
    runs.start()
    return runs


def read_rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in rows]


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())
