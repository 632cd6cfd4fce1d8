"""Running the scripts as a user would (a subprocess, or the same call in this process), and
reading what they write."""

from lab import engine, launch

import csv
import gzip
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_script(script: str, *args: str, timeout: float = 240, env: dict | None = None
               ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / script), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def run_python(code: str, env: dict | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    """``python -c code`` in the project's folder."""
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


def run_in_process(script, *flags: str) -> int:
    """What ``python <script>.py <flags>`` does, in this process: the exit status (2 for bad flags)."""
    try:
        return launch.run(script.train, script.parser(), list(flags))
    except SystemExit as exc:
        return exc.code


def folder_of(script, results: Path, *flags: str) -> Path:
    """The folder under ``results`` that ``python <script>.py <flags>`` writes its runs to: the one
    its flags name (``a2c-total_steps=3000``; ``lab.cli.ScriptParser.folder_name``)."""
    parser = script.parser()
    args = parser.parse_args(list(flags))
    return Path(results) / args.env_id / parser.folder_name(args)


def make_runs(script, results: Path, *flags: str, should_stop=lambda: False) -> engine.Runs:
    """The batch of runs of ``script`` with these flags, started, for a test to step by hand."""
    parser = script.parser()
    args = parser.parse_args([*flags, "--results-dir", str(results), "--eval-every", "0",
                              "--final-eval-episodes", "0"])  # nothing learned, nothing to evaluate
    runs = engine.Runs(parser.jobs(script.train, args), should_stop, lambda steps, returns: None)
    runs.lifecycle.start()
    runs.track()  # the test's policy learns nothing: a checkpoint holds only the random streams
    return runs


def read_rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in rows]


def children(pid: int, named: str) -> list[int]:
    """The child processes of ``pid`` whose command line holds ``named``."""
    pids = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(child) for child in pids if named in Path(f"/proc/{child}/cmdline").read_text()]


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def write_run(root, algorithm, seed, returns, total_steps, status="completed", gz=False, identity=None):
    """A run in the scripts' format; CartPole-like: each episode's length equals its return. Its JSON
    records ``identity`` (``lab.naming.Identity.record``) if given, as a run's does; without it, it is
    one written before runs recorded theirs."""
    folder = root / "CartPole-v1" / algorithm
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["episode,env_steps,return,length,policy_loss,wall_seconds"]
    steps = 0
    for i, r in enumerate(returns, start=1):
        steps += int(r)
        lines.append(f"{i},{steps},{r},{int(r)},0.5,{i * 0.01:.3f}")
    text = "\n".join(lines) + "\n"
    if gz:
        with gzip.open(folder / f"seed_{seed}.csv.gz", "wt") as f:
            f.write(text)
    else:
        (folder / f"seed_{seed}.csv").write_text(text)
    info = {"status": status, "config": {"total_steps": total_steps}, "env_steps": steps,
            **({"identity": identity} if identity else {})}
    (folder / f"seed_{seed}.json").write_text(json.dumps(info))
    return folder


def start(script: str, results: Path, *extra: str, new_session: bool = False) -> subprocess.Popen:
    """``python <script> --results-dir results --quiet extra...`` in the background. With
    ``new_session``, in a process group of its own (to signal it and its workers, as a terminal does)."""
    return subprocess.Popen([sys.executable, str(ROOT / script), "--results-dir", str(results), "--quiet",
                             *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=new_session)


def wait_for_rows(csv_paths: list[Path], rows: int, timeout: float = 120) -> None:
    """Until every CSV has more than ``rows`` lines (a header and ``rows`` episodes)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.exists() and p.read_text().count("\n") > rows for p in csv_paths):
            return
        time.sleep(0.05)
    raise AssertionError(f"no {rows} rows in {csv_paths} after {timeout} s")


def stop(proc: subprocess.Popen, sig: int) -> int:
    """Send ``sig``; the exit status. (How soon it stops is not timed: the runs' counters show that
    they stopped early, at an episode's end.)"""
    proc.send_signal(sig)
    proc.wait(timeout=120)
    return proc.returncode
