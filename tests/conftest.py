"""Pins the numerics before any test module imports torch or NumPy (as every entry point does).
A script run in a test's process takes one worker unless given ``--workers`` (``one_worker``), and
the committed runs' CSVs are parsed once per test process (``committed_runs_parsed_once``).
With TESTS_TIME_DOC=FILE (and REQUIRE_RAY=1, the README's command), a whole suite that passes writes
how long it took into FILE's <!-- tests-time --> block."""

from lab import cli, cores, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.analysis import loading
from lab.analysis.readme import replace_block

import os
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

STARTED = time.monotonic()
COMMITTED = Path(__file__).resolve().parent.parent / "results"  # the committed runs: only read
# the longest modules (pytest --durations), first: pytest-xdist hands whole modules to its workers
# in this order (pyproject's --no-loadscope-reorder), so that they finish together rather than one
# waiting on a long module dealt last
LONGEST_FIRST = ("test_sweep", "test_crashes", "test_results", "test_documented_commands", "test_scripts",
                 "test_quickstart", "test_forkserver", "test_plot_results", "test_numerics",
                 "test_reliability", "test_dqn", "test_durability", "test_continuous", "test_evaluation")


@pytest.fixture(scope="session", autouse=True)
def one_worker():
    """``--workers`` defaults to 1 in this process, not to the cores it may use: a run's rows do not
    depend on it, and runs as short as the tests' need no worker processes (each starts a fresh
    interpreter). A test about workers gives ``--workers``; one about the default itself is marked
    ``all_cores`` (``all_cores_when_marked``). Session-wide, so module fixtures that train have it too."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cli, "cores", SimpleNamespace(available=lambda: 1))
        yield


@pytest.fixture(scope="session", autouse=True)
def committed_runs_parsed_once():
    """A CSV of the committed runs (results/, which no test writes) is parsed once in this process:
    ``lab.analysis.loading.parse_run_csv`` gives every later reader (the tests of results/, and
    plot_results run in this process on them) copies of the first parse's columns. Other CSVs, and
    files that fail to parse, are read each time."""
    parse = loading.parse_run_csv
    parsed: dict[tuple[Path, int | None], tuple] = {}

    def parse_once(path: Path, environments: int | None = None) -> tuple:
        where = Path(path).resolve()
        if not where.is_relative_to(COMMITTED):
            return parse(path, environments)
        if (where, environments) not in parsed:
            parsed[where, environments] = parse(path, environments)
        return tuple(column.copy() for column in parsed[where, environments])

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(loading, "parse_run_csv", parse_once)
        yield


@pytest.fixture(autouse=True)
def all_cores_when_marked(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A test marked ``all_cores`` has the scripts' real default: the cores (``lab.cores.available``)."""
    if request.node.get_closest_marker("all_cores") is not None:
        monkeypatch.setattr(cli, "cores", cores)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: the rest keep their order


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    doc = os.environ.get("TESTS_TIME_DOC")
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the controller reports the whole
        return
    whole = (config.args_source == pytest.Config.ArgsSource.TESTPATHS and not config.option.keyword
             and not config.option.markexpr and os.environ.get("REQUIRE_RAY") == "1")
    if not doc or exitstatus != 0 or not whole:
        return
    seconds = time.monotonic() - STARTED
    passed, skipped = (len(terminalreporter.stats.get(kind, [])) for kind in ("passed", "skipped"))
    took = f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    line = (f"{numerics.cpu_model()}, {os.cpu_count()} cores: {passed} tests passed"
            f"{f', {skipped} skipped' if skipped else ''}, in {took}.")
    replace_block(Path(doc), "tests-time", line)
    terminalreporter.write_line(f"wrote the suite's time into {doc}: {line}")
