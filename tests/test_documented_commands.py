"""Every command the README and docs/ give, in the order a new user meets them, in one copy of the
project: the README's quick start, then each command of docs/usage.md and of docs/extending.md,
and then each distinct command that the last line of one of them suggests (``plot them: python
plot_results.py``, ``evaluate a model: ...``, ``watch it: ...``), once, when runs/ holds what all of
them wrote (most commands suggest the same ``python plot_results.py``, which meets there every kind
of run the pages make). Each must exit 0, whatever the ones before it left in runs/: runs of other
flags and lengths beside one another, figures of earlier plots.

The README's first command runs as a user runs it, a fresh interpreter in the copy (so does the
whole quick start in tests/test_quickstart.py); the others run in this process, each as ``python``
would run it (``runpy``: the copy's file as ``__main__``, its folder first on ``sys.path``, its
``sys.argv``, the copy as the working folder), which spares about 3.5 s of imports (torch, numba) a
command. What a command imports from the copy (docs/extending.md's new script) is forgotten after it.

The runs are cut short, all by the same factor, so that they keep their differences of length:
every ``--total-steps N`` (and ``total_steps=N`` in a path) becomes N / SHRINK, and the scripts'
default 1M steps too (so that ``python a2c.py`` still writes the report's folder, ``a2c``): in the
copy's lab/cli.py for the fresh interpreter, in the parsers that ``lab.cli.build_parser`` makes in
this process. The default ``--workers`` is 1, in the copy and in this process (tests/conftest.py;
the rows do not depend on it): no worker processes to start for runs this short. ``--ray auto``
needs a running Ray cluster, which the test has not: that sweep runs here (tests/test_sweep.py runs
sweeps on Ray). The committed models that docs/usage.md evaluates are copied into the copy's
results/."""

from lab import cli

import contextlib
import io
import os
import re
import runpy
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from quickstart import ROOT, copy_project, steps

SHRINK = 500
DEFAULT_STEPS = 'parser.add_argument("--total-steps", type=positive_int, default=1_000_000,'
DEFAULT_WORKERS = 'parser.add_argument("--workers", type=positive_int, default=cores.available(),'
HINT = re.compile(r": (python \S+\.py(?: .*)?)$")  # "...; plot it: python plot_results.py"


def blocks(page: str) -> list[tuple[str, list[str]]]:
    """A page's code blocks, in order: (language, lines)."""
    found, inside = [], None
    for line in (ROOT / "docs" / page).read_text().splitlines():
        if line.startswith("```") and inside is None:
            inside = (line[3:].strip(), [])
        elif line.startswith("```"):
            found.append(inside)
            inside = None
        elif inside is not None:
            inside[1].append(line)
    return found


def page_commands(page: str) -> list[str]:
    """The commands of a page's shell blocks (```, not ```python), comments left out."""
    return [line.split("  #")[0].strip() for language, lines in blocks(page) if not language
            for line in lines if line.startswith("python ")]


def example_script() -> str:
    """docs/extending.md's new script: its ```python block."""
    return "\n".join(next(lines for language, lines in blocks("extending.md") if language == "python")) + "\n"


def shrunk(command: str) -> str:
    """The documented command with its runs' lengths cut SHRINK-fold, and without --ray auto."""
    command = re.sub(r"(--total-steps |total_steps=)(\d+)", lambda m: f"{m[1]}{int(m[2]) // SHRINK}", command)
    return command.replace(" --ray auto", "")


def run(command: str, folder: Path) -> subprocess.CompletedProcess:
    """Run ``command`` in ``folder`` as a user would, a fresh interpreter (``python`` is this one)."""
    words = [sys.executable if word == "python" else word for word in shlex.split(command)]
    return subprocess.run(words, cwd=folder, capture_output=True, text=True, timeout=900)


def run_here(command: str, folder: Path) -> subprocess.CompletedProcess:
    """Run ``python FILE.py ARGS`` or ``python -m MODULE ARGS`` in ``folder`` as ``python`` would,
    but in this process: its exit status (SystemExit's, 0 if none) and what it printed."""
    words = shlex.split(command)
    assert words[0] == "python", command
    module = words[2] if words[1] == "-m" else None
    argv = words[2:] if module else words[1:]
    saved = sys.argv, sys.path[:], set(sys.modules), Path.cwd()
    imported = sys.modules.pop(module, None) if module else None  # python -m imports it afresh
    out, err = io.StringIO(), io.StringIO()
    try:
        os.chdir(folder)
        sys.path.insert(0, str(folder))  # python puts the script's folder (-m: the working one) first
        sys.argv = [str(folder / argv[0]) if not module else module, *argv[1:]]
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                if module:
                    runpy.run_module(module, run_name="__main__", alter_sys=True)
                else:
                    runpy.run_path(str(folder / argv[0]), run_name="__main__")
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
                if isinstance(exc.code, str):
                    print(exc.code, file=sys.stderr)
    finally:
        sys.argv, sys.path[:] = saved[0], saved[1]
        os.chdir(saved[3])
        if imported is not None:
            sys.modules[module] = imported
        for name in set(sys.modules) - saved[2]:  # what it imported from the copy, forgotten
            if Path(getattr(sys.modules[name], "__file__", None) or "/").is_relative_to(folder):
                del sys.modules[name]
    return subprocess.CompletedProcess(words, code, out.getvalue(), err.getvalue())


def hint(stdout: str) -> str | None:
    """The command that a command's output suggests running next, if any (its last)."""
    found = [m[1] for line in stdout.splitlines() for m in [HINT.search(line)] if m]
    return found[-1] if found else None


def test_the_documented_commands_in_order_and_each_ones_hint_exit_0(tmp_path, monkeypatch):
    folder = copy_project(tmp_path / "project")
    copied_cli = folder / "lab" / "cli.py"
    text = copied_cli.read_text()
    assert text.count(DEFAULT_STEPS) == 1 and text.count(DEFAULT_WORKERS) == 1
    text = text.replace(DEFAULT_STEPS, DEFAULT_STEPS.replace("1_000_000", str(1_000_000 // SHRINK)))
    copied_cli.write_text(text.replace(DEFAULT_WORKERS, DEFAULT_WORKERS.replace("cores.available()", "1")))
    (folder / "reinforce_normalised.py").write_text(example_script())  # extending.md: "Copy reinforce.py ..."
    commands = [s.command for s in steps((ROOT / "README.md").read_text())]
    commands += page_commands("usage.md") + page_commands("extending.md")
    for model in {word for command in commands for word in command.split() if word.startswith("results/")}:
        (folder / model).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / model, folder / model)
    assert len(commands) >= 20 and any("--ray auto" in c for c in commands)
    hints: dict[str, str] = {}  # each distinct hint -> the first command that gave it
    suggesting = 0
    build = cli.build_parser

    def build_shrunk(*args, **kwargs) -> cli.ScriptParser:  # in this process, the copy's default length
        parser = build(*args, **kwargs)
        parser.set_defaults(total_steps=parser.get_default("total_steps") // SHRINK)
        return parser

    monkeypatch.setattr(cli, "build_parser", build_shrunk)
    for i, command in enumerate(commands):
        result = (run if i == 0 else run_here)(shrunk(command), folder)  # the first, as from a fresh shell
        assert result.returncode == 0, (command, result.returncode, result.stderr[-1000:])
        then = hint(result.stdout)  # as the shortened runs print it
        if then is not None:
            hints.setdefault(then, command)
            suggesting += 1
    assert suggesting >= 15  # every command that trains, plots or evaluates suggests the next
    for then, command in hints.items():
        followed = run_here(then, folder)
        assert followed.returncode == 0, (f"{then} (the hint of {command})", followed.returncode,
                                          followed.stderr[-1000:])
