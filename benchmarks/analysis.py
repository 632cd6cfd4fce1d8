"""What the analysis costs: ``plot_results.py`` on the committed results/, and the analysis part of
``reproduce.py`` (the plot_results commands it runs when it writes results/: the main experiment,
the ten ablation sweeps and the two environments beyond CartPole, figures included), each timed with
the statistics as ``lab.analysis.statistics`` computes them (all resamples at once) and, for
reference, by rliable's own bootstrap (the IQM, the mean, the profile and ``mannwhitneyu`` called
once per resample, as the analysis did before), back to back in this process. The outputs go to a
temporary folder; the two ways' tables are checked to be the same.

    python -m benchmarks.analysis                    # print the times
    python -m benchmarks.analysis --doc docs/speed.md  # and write them into its block
"""

from lab import numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.analysis import statistics

import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np

import plot_results
import reproduce
from benchmarks.printed import Printed, printed_parser

RESULTS = Path(__file__).resolve().parent.parent / "results"


class Rliable:
    """The reference: the statistics by rliable's own bootstrap (through arch, the statistic called
    once per resample), seeded as the analysis seeds it; how the analysis computed them before."""

    @staticmethod
    def _estimates(scores: dict, func, reps: int, seed: int) -> tuple[dict, dict]:
        from rliable import library

        saved = np.random.get_state()
        np.random.seed(seed)  # rliable's resamples draw from NumPy's global generator
        try:
            return library.get_interval_estimates(scores, func, reps=reps)
        finally:
            np.random.set_state(saved)

    @staticmethod
    def aggregates(scores: dict, seed: int = 0, reps: int = statistics.REPS) -> dict:
        from rliable import metrics

        both = lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])  # noqa: E731
        points, intervals = Rliable._estimates({k: statistics.as_matrix(v) for k, v in scores.items()},
                                               both, reps, seed)
        return {k: statistics.Aggregates(*((float(points[k][i]), *(float(v) for v in intervals[k][:, i]))
                                           for i in range(2))) for k in scores}

    @staticmethod
    def probability_of_improvement(x, y, seed: int = 0, reps: int = statistics.REPS) -> tuple:
        from rliable import metrics

        points, intervals = Rliable._estimates({"x,y": (statistics.as_matrix(x), statistics.as_matrix(y))},
                                               metrics.probability_of_improvement, reps, seed)
        return float(points["x,y"]), *(float(v) for v in intervals["x,y"][:, 0])

    @staticmethod
    def performance_profiles(scores: dict, taus, seed: int = 0, reps: int = statistics.REPS) -> dict:
        from rliable import library

        profile = lambda x: library.score_distributions(x, taus)  # noqa: E731
        points, intervals = Rliable._estimates({k: statistics.as_matrix(v) for k, v in scores.items()},
                                               profile, reps, seed)
        return {k: (points[k], intervals[k][0], intervals[k][1]) for k in scores}


STATISTICS = ("aggregates", "probability_of_improvement", "performance_profiles")


def commands() -> dict[str, list[list[str]]]:
    """plot_results' arguments: of plot_results.py on results/, and of all of reproduce's analysis."""
    main = [["--results-dir", str(RESULTS)]]
    rest = reproduce.ablation_plots(RESULTS) + [reproduce.beyond_cartpole_plot(RESULTS, env_id)
                                                for env_id in reproduce.BEYOND_CARTPOLE]
    return {"plot_results.py on results/": main, "reproduce.py's analysis": main + rest}


def timed(arguments: list[list[str]], out: Path) -> tuple[float, str]:
    """Seconds to run the commands, and the tables they wrote (claims and summaries)."""
    started = time.perf_counter()
    for i, args in enumerate(arguments):
        with contextlib.redirect_stdout(io.StringIO()):  # its "wrote N files" lines
            assert plot_results.main([*args, "--out-dir", str(out / str(i))]) == 0
    seconds = time.perf_counter() - started
    written = sorted(p for p in out.rglob("*.csv") if p.name.startswith(("claims", "summary")))
    return seconds, "".join(p.read_text() for p in written)


def main() -> None:
    parser = printed_parser(__doc__, "analysis-cost")
    args = parser.parse_args()
    ours = {name: getattr(statistics, name) for name in STATISTICS}
    Rliable.probability_of_improvement(np.arange(5.0), np.arange(5.0), reps=10)  # loaded before the clock
    printed = Printed(f"{numerics.cpu_model()}, one process, the statistics by rliable's bootstrap (the "
                      "statistic called once per resample) and then computed for all resamples at once, back "
                      "to back:", "")
    for name, arguments in commands().items():
        seconds, tables = {}, {}
        for way, functions in (("rliable", {n: getattr(Rliable, n) for n in STATISTICS}), ("at once", ours)):
            for statistic, function in functions.items():
                setattr(statistics, statistic, function)
            with tempfile.TemporaryDirectory() as tmp:
                seconds[way], tables[way] = timed(arguments, Path(tmp))
        assert tables["rliable"] == tables["at once"], f"{name}: the two ways' tables differ"
        printed.add(f"- {name} ({len(arguments)} command{'s' if len(arguments) > 1 else ''}): "
                    f"{seconds['rliable']:.1f} s by rliable's bootstrap, {seconds['at once']:.1f} s at "
                    f"once: {seconds['rliable'] / seconds['at once']:.1f}x faster, the same tables")
    printed.write(args.doc, "analysis-cost")


if __name__ == "__main__":
    main()
