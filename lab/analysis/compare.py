"""Two sets of runs compared: are they the same runs, row for row, and if not, do their final
returns differ?

    python -m lab.analysis.compare runs results   # a reproduction: each folder of runs/<env-id>/
                                                  # against the one of the same name in results/
    python -m lab.analysis.compare runs/CartPole-v1/a2c-n_step=5 results/CartPole-v1/a2c
                                                  # two folders of runs: a variant against a method
    python reproduce.py                           # ends with the first kind (--compare results)

A folder of runs may be named by its method (``runs/CartPole-v1/a2c``: the folder of A2C runs
there, whatever its flags); when there are several, the error lists them.

For each pair of folders: "identical" when every run of the second has a run of the same seed in
the first with the same rows (but for wall_seconds; runs of some of the second's seeds are compared
with those alone); otherwise the final returns (each run's mean over its last 100 episodes) of the
two sets of runs, with 95% bootstrap intervals, and Welch's two-sample t-test of equal means: a
reproduction "agrees" when it does not reject them at the 5% level and "differs" when it does; of
two folders, one is "higher" when the test rejects, else no difference is found. With the report's 5
runs a side, the test detects reliably only large differences: the table's note says how large.

Each flag whose values differ between the two sets of runs (their JSONs' configurations, but for the
seed and where they were written) is named. Two folders are compared for what sets them apart; a
reproduction is compared like with like: it stops on a flag that differs, unless
--allow-different-flags, and then the table says under it which flags differ.
"""

from __future__ import annotations

from lab.analysis.catalogue import ALGORITHMS
from lab.analysis.loading import (
    AlgorithmRuns,
    ResultsError,
    folders_of_runs,
    load_algorithm,
    read_csv_text,
    select,
)
from lab.analysis.metrics import final_returns, mean_and_ci
from lab.analysis.tables import fmt_ci
from lab.defaults import BEFORE_ITS_FLAG, DEFAULT_ENV

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

ALPHA, POWER = 0.05, 0.8
# what tells runs apart and where they are kept (the folder's name, "algorithm"): not compared
NOT_FLAGS = ("seed", "results_dir", "gzip", "algorithm")


@dataclass
class Verdict:
    """The verdict on one folder of runs (or sweep setting) against another."""

    label: str  # what is compared (``A2C``, ``A2C, n_step=5``)
    runs: tuple[int, int]  # completed runs: reproduced, committed
    identical: bool
    reproduced: tuple[float, float, float]  # final return: mean, 95% CI low, high
    committed: tuple[float, float, float]
    p_value: float
    verdict: str  # identical, agrees, differs
    flags: list[str] = field(default_factory=list)  # the flags that differ, each with its two values


def rows(path: Path) -> list[str]:
    """A run's CSV lines, the header first, each without its wall_seconds field (the only field
    that may differ). The field is the last (``lab.files.record``): each line is cut at its last
    comma, where every line has the header's fields, rather than split whole (a run has thousands
    of lines; the count and the cut take a third of the split's time)."""
    text = read_csv_text(path)
    lines = text.splitlines()
    header = lines[0].split(",") if lines else []
    if "wall_seconds" not in header:
        return lines
    wall = header.index("wall_seconds")
    if wall == len(header) - 1 and all(line.count(",") == wall for line in lines):
        return [line.rpartition(",")[0] for line in lines]
    return [",".join(f for i, f in enumerate(line.split(",")) if i != wall) for line in lines]


def welch_p_value(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided p-value of Welch's t-test of equal means; 1 or 0 when both samples are constant."""
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def detectable_difference(n: int, alpha: float = ALPHA, power: float = POWER) -> float:
    """The difference of means, in standard deviations of one run's final return, that a two-sided
    t-test with ``n`` runs a side detects with probability ``power`` at level ``alpha``
    (equal variances; the noncentral t distribution)."""
    df, scale = 2 * n - 2, np.sqrt(n / 2)
    critical = stats.t.ppf(1 - alpha / 2, df)

    def shortfall(d: float) -> float:
        nc = d * scale
        return stats.nct.sf(critical, df, nc) + stats.nct.cdf(-critical, df, nc) - power

    from scipy.optimize import brentq

    upper = 0.5  # the power rises with d; widen until it passes (nct gives NaN far beyond)
    while not shortfall(upper) > 0:
        upper *= 2
    return float(brentq(shortfall, 0.01, upper))


@dataclass(frozen=True)
class Sides:
    """What the table calls the two sets of runs: a reproduction's, or two folders' labels."""

    first: str
    second: str
    reproduction: bool = True  # a reproduction: a row per folder, "agrees" or "differs"


REPRODUCTION = Sides("reproduced", "committed")


def differing_flags(reproduced: AlgorithmRuns, committed: AlgorithmRuns,
                    sides: Sides = REPRODUCTION) -> list[str]:
    """Each flag whose values differ between the two sets of runs (but for ``NOT_FLAGS``), as
    ``n_step 5 reproduced, 1 committed`` (two folders': ``n_step 5 against 1``); a flag a run does
    not record counts as a value of its own. A flag recorded as null (off, as ``--gae-lambda`` is by
    default) is one not recorded: runs made before the flag existed ran as it does off, and
    ``lab.planning`` takes the two alike too; so is one at the value that runs made before it ran
    with (``BEFORE_ITS_FLAG``: the report's network)."""
    def values(alg: AlgorithmRuns) -> dict[str, set[str]]:
        found: dict[str, set[str]] = {}
        for run in alg.runs:
            for flag, value in {**BEFORE_ITS_FLAG, **(run.config or {})}.items():  # a flag added since
                if flag not in NOT_FLAGS and value is not None:
                    found.setdefault(flag, set()).add(value if isinstance(value, str) else json.dumps(value))
        return found

    def shown(found: set[str] | None) -> str:
        return " and ".join(sorted(found)) if found else "not recorded"

    mine, theirs = values(reproduced), values(committed)
    flags = [flag for flag in sorted(set(mine) | set(theirs)) if mine.get(flag) != theirs.get(flag)]
    if sides.reproduction:
        return [f"{flag} {shown(mine.get(flag))} {sides.first}, {shown(theirs.get(flag))} {sides.second}"
                for flag in flags]
    return [f"{flag} {shown(mine.get(flag))} against {shown(theirs.get(flag))}" for flag in flags]


def compare_method(reproduced: AlgorithmRuns, committed: AlgorithmRuns,
                   sides: Sides = REPRODUCTION) -> Verdict:
    """The verdict on one folder of runs against another. Runs of some of the second's seeds (a
    reproduction of the report's 5 of the committed 20) are compared with those seeds only."""
    mine = {r.path.name.split(".")[0]: r for r in reproduced.runs}
    theirs = {r.path.name.split(".")[0]: r for r in committed.runs}
    if mine and mine.keys() <= theirs.keys():
        committed = AlgorithmRuns(committed.name, [theirs[s] for s in theirs if s in mine],
                                  committed.incomplete, committed.identity)
    identical = bool(committed.runs) and all(
        r.path.name.split(".")[0] in mine and rows(mine[r.path.name.split(".")[0]].path) == rows(r.path)
        for r in committed.runs)
    a, b = final_returns(reproduced), final_returns(committed)
    nan3 = (float("nan"),) * 3
    ci = {name: tuple(float(v) for v in mean_and_ci(x)) if len(x) else nan3
          for name, x in (("a", a), ("b", b))}
    if identical:
        p, verdict = 1.0, "identical"
    elif len(a) < 2 or len(b) < 2:
        p, verdict = float("nan"), "too few runs"
    else:
        p = welch_p_value(a, b)
        verdict = "agrees" if p >= ALPHA else "differs"
    return Verdict(committed.label, (len(a), len(b)), identical, ci["a"], ci["b"], p, verdict,
                   differing_flags(reproduced, committed, sides))


def compare(reproduced_dir: Path, committed_dir: Path, env_id: str) -> list[Verdict]:
    """A verdict for every folder of runs (or sweep setting) under both ``<dir>/<env_id>``, by name."""
    mine, theirs = reproduced_dir / env_id, committed_dir / env_id
    found = {p.name for p in mine.glob("*") if p.is_dir()} & {p.name for p in theirs.glob("*") if p.is_dir()}
    order = list(ALGORITHMS)
    names = sorted(found - {"figures"}, key=lambda n: (order.index(n) if n in order else len(order), n))
    if not names:
        raise ResultsError(f"no folder of runs is under both {mine} and {theirs}")
    return [compare_method(load_algorithm(reproduced_dir / env_id / n),
                           load_algorithm(committed_dir / env_id / n)) for n in names]


def table(verdicts: list[Verdict], sides: Sides = REPRODUCTION) -> str:
    """The verdicts as a Markdown table, its columns named for ``sides``, with a note on how large a
    difference the test detects."""
    n = min(min(v.runs) for v in verdicts)
    lines = [f"| {'method | ' if sides.reproduction else ''}runs ({sides.first} / {sides.second}) | rows | "
             f"final return, {sides.first} [95% CI] | final return, {sides.second} [95% CI] | "
             "Welch's t-test p | verdict |",
             "|" + " --- |" * (7 if sides.reproduction else 6)]
    for v in verdicts:
        p = "-" if np.isnan(v.p_value) else f"{v.p_value:.3f}"
        lines.append(f"| {f'{v.label} | ' if sides.reproduction else ''}{v.runs[0]} / {v.runs[1]} | "
                     f"{'identical' if v.identical else 'differ'} | {fmt_ci(v.reproduced)} | "
                     f"{fmt_ci(v.committed)} | {p} | {worded(v, sides)} |")
    if n >= 2:
        lines += ["", f"Welch's test at the {ALPHA:.0%} level, with {n} runs a side, detects a difference "
                      f"of the mean final returns {POWER:.0%} of the time when it is "
                      f"{detectable_difference(n):.1f} standard deviations of one run's final return; "
                      + ("smaller ones mostly pass as agreeing." if sides.reproduction else
                         "smaller ones mostly go unfound.")]
    unlike = flags_line(verdicts)
    if unlike and sides.reproduction:
        lines += ["", f"Not like with like, compared as asked (--allow-different-flags): {unlike}."]
    return "\n".join(lines)


def worded(v: Verdict, sides: Sides) -> str:
    """A verdict in the table's words: a reproduction's as it is; of two folders, which is higher."""
    if sides.reproduction or v.verdict not in ("agrees", "differs"):
        return v.verdict
    if v.verdict == "agrees":
        return "no difference found"
    return f"{sides.first if v.reproduced[0] > v.committed[0] else sides.second} higher"


def flags_line(verdicts: list[Verdict]) -> str:
    """``A2C: n_step 5 reproduced, 1 committed; ...``: the flags that differ, method by method."""
    return "; ".join(f"{v.label}: {', '.join(v.flags)}" for v in verdicts if v.flags)


def two_folders(first: Path, second: Path) -> str:
    """Two folders of runs compared: what sets them apart, then the table."""
    a, b = load_algorithm(first), load_algorithm(second)
    same = a.label == b.label
    sides = Sides(str(first) if same else a.label, str(second) if same else b.label, reproduction=False)
    verdict = compare_method(a, b, sides)
    what = (f"{a.label}: {first} against {second}" if same else
            f"{a.label} ({first}) against {b.label} ({second})")
    flags = (f"the flags that differ: {', '.join(verdict.flags)}" if verdict.flags else
             "the same flags but the seed")
    return f"{what}; {flags}.\n\n{table([verdict], sides)}"


def folder_of_runs(path: Path, env_id: str) -> Path | None:
    """``path`` as a folder of runs: itself if it holds runs, or the one folder under its parent of
    the method it names (``runs/CartPole-v1/a2c``: the A2C runs there); None for a results folder
    (``runs``: ``runs/<env_id>`` is in it). A ``ResultsError`` lists the folders there are when the
    name selects none or several."""
    if path.is_dir() and any(path.glob("seed_*.json")):
        return path
    if (path / env_id).is_dir():
        return None
    if path.is_dir() or not path.parent.is_dir() or not folders_of_runs(path.parent):
        raise ResultsError(f"{path / env_id if path.is_dir() else path}: no such folder")
    return select(path.parent, path.name, one=True)[0]


def main(argv: list[str] | None = None) -> int:
    """python -m lab.analysis.compare: print the table of verdicts; 2 when a folder is missing, 1 when
    the folders cannot be used."""
    parser = argparse.ArgumentParser(prog="compare.py", description=__doc__, allow_abbrev=False,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("first", type=Path, metavar="A",
                        help="a results folder (runs: a reproduction), or a folder of runs, or a method's")
    parser.add_argument("second", type=Path, metavar="B",
                        help="the same kind of folder to compare with (results; results/CartPole-v1/a2c)")
    parser.add_argument("--env-id", default=DEFAULT_ENV, help="environment whose runs to compare (results "
                                                              "folders)")
    parser.add_argument("--allow-different-flags", action="store_true",
                        help="compare a reproduction's folder even when its runs ran with other flags "
                             "(the table names them); without it, that stops the comparison")
    args = parser.parse_args(argv)
    try:
        folders = [folder_of_runs(path, args.env_id) for path in (args.first, args.second)]
    except ResultsError as exc:
        print(f"compare.py: error: {exc}", file=sys.stderr)
        return 2
    if (folders[0] is None) != (folders[1] is None):
        root = args.first if folders[0] is None else args.second
        print(f"compare.py: error: {root} is a results folder and the other a folder of runs: compare two "
              f"results folders (runs results) or two folders of runs ({root / args.env_id}/<folder>)",
              file=sys.stderr)
        return 2
    try:
        if folders[0] is not None:
            print(two_folders(folders[0], folders[1]))
            return 0
        verdicts = compare(args.first, args.second, args.env_id)
    except ResultsError as exc:
        print(f"compare.py: error: {exc}", file=sys.stderr)
        return 1
    unlike = flags_line(verdicts)
    if unlike and not args.allow_different_flags:
        print(f"compare.py: error: the runs ran with other flags than the seed, not like with like: "
              f"{unlike}; compare runs of the same flags, or --allow-different-flags to compare them "
              "anyway", file=sys.stderr)
        return 1
    print(table(verdicts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
