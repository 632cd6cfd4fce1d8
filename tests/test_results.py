"""The committed results: the runs that must be equal are, and every number the README's prose
states about them is what the runs say (the tables are generated; these are the rest)."""

from functools import cache
from pathlib import Path

import numpy as np
import pytest

import compare
import plot_results as pr

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
README = (ROOT / "README.md").read_text()


@cache
def method(name: str) -> pr.AlgorithmRuns:
    return pr.load_algorithm(RESULTS / "CartPole-v1" / name)


@cache
def setting(sweep: str, name: str) -> pr.AlgorithmRuns:
    return pr.load_algorithm(RESULTS / "sweeps" / sweep / "CartPole-v1" / name)


def lowest_after(runs: pr.AlgorithmRuns, steps: int = 400_000) -> np.ndarray:
    """Each run's lowest 50-episode mean return after ``steps`` environment steps."""
    return np.array([pr.smooth(r.returns, 50)[r.env_steps > steps].min() for r in runs.runs])


def never(runs: pr.AlgorithmRuns) -> int:
    return sum(np.isinf(pr.steps_to_threshold(r, 475.0)) for r in runs.runs)


@pytest.mark.parametrize("sweep, name, main", [
    ("actor_critic-n_step", "n_step=1", "actor_critic"),
    ("a2c-n_step", "n_step=1", "a2c"),
    ("a2c_entropy-entropy_coef", "entropy_coef=0.01", "a2c_entropy"),
    ("a2c_entropy-entropy_coef", "entropy_coef=0", "a2c"),
])
def test_a_sweep_setting_equals_the_main_experiments_runs_row_for_row(sweep, name, main):
    """They trained in other batches (12-13 mixed settings against 5 seeds of one method)."""
    for seed in range(42, 47):
        mine = RESULTS / "sweeps" / sweep / "CartPole-v1" / name / f"seed_{seed}.csv.gz"
        theirs = RESULTS / "CartPole-v1" / main / f"seed_{seed}.csv.gz"
        assert compare.rows(mine)[1:] == compare.rows(theirs)[1:]


def finals(runs):
    return pr.final_returns(runs)


CLAIMS = [  # (what the README says, whether the runs say it)
    ("4 of its 5 runs hold 500 over their last 100\n  episodes, the fifth ends at 349",
     lambda: sorted(np.round(finals(method("a2c_entropy")), 1).tolist()) == [348.8, 500, 500, 500, 500]),
    ("3 of its\n  runs end above 440 and 2 below 90",
     lambda: (sum(finals(method("a2c")) > 440), sum(finals(method("a2c")) < 90)) == (3, 2)),
    ("every A2C run's 50-episode mean falls below 45", lambda: all(lowest_after(method("a2c")) < 45)),
    ("4 of the 5\n  AC runs (below 75)", lambda: sum(lowest_after(method("actor_critic")) < 75) == 4),
    ("4 of the 5 A2C-with-entropy runs (below 60)",
     lambda: sum(lowest_after(method("a2c_entropy")) < 60) == 4),
    ("every one of\n  its runs reaches 475", lambda: never(method("reinforce")) == 0),
    ("stays above 320 in every run", lambda: all(lowest_after(method("reinforce")) > 320)),
    ("every one of its runs reaches\na 100-episode mean of 475 (2 of the 5 A2C runs never do)",
     lambda: (never(method("dqn_replay_target")), never(method("a2c"))) == (0, 2)),
    ("at medians of 413k and 453k steps",
     lambda: [round(float(np.median([pr.steps_to_threshold(r, 475.0) for r in method(m).runs])) / 1000)
              for m in ("dqn_replay", "dqn_replay_target")] == [413, 453]),
    ("3 of its\n  runs never reach 475", lambda: never(method("dqn_target")) == 3),
    ("the 50-episode mean of 19 of the 20 DQN runs falls below 10",
     lambda: sum((lowest_after(method(m)) < 10).sum() for m in pr.DQN_VARIANTS) == 19),
    ("no A2C run with n >= 5 falls below a 50-episode mean of 100",
     lambda: all(lowest_after(setting("a2c-n_step", f"n_step={n}")).min() >= 100 for n in (5, 10, 20))),
    ("with n = 1 every run falls below 45",
     lambda: all(lowest_after(setting("a2c-n_step", "n_step=1")) < 45)),
    ("no run falls below 95 after 0.4M steps",
     lambda: all(lowest_after(setting("actor_critic-n_step", f"n_step={n}")).min() >= 95 for n in (10, 20))),
    ("for A2C, 4 of its 5 runs end below 90",
     lambda: sum(finals(setting("a2c-n_step", "n_step=2")) < 90) == 4),
    ("0.01, 0.05 and 0.1 have 4, 3 and 3 runs ending at 500 (the others between 338\n  and 500)",
     lambda: [sum(np.round(finals(setting("a2c_entropy-entropy_coef", f"entropy_coef={b}")), 1) == 500)
              for b in ("0.01", "0.05", "0.1")] == [4, 3, 3]
     and min(finals(setting("a2c_entropy-entropy_coef", f"entropy_coef={b}")).min()
             for b in ("0.01", "0.05", "0.1")) > 338),
    ("Every beta has runs whose 50-episode mean falls below 40",
     lambda: all(lowest_after(setting("a2c_entropy-entropy_coef", f"entropy_coef={b}")).min() < 40
                 for b in ("0", "0.001", "0.01", "0.05", "0.1"))),
]


@pytest.mark.parametrize("text, holds", CLAIMS, ids=[c[0][:40] for c in CLAIMS])
def test_what_the_readme_says_of_the_runs(text, holds):
    assert text in README, f"the README no longer says: {text!r}"
    assert holds(), f"the runs do not say: {text!r}"
