"""The committed results: the runs that must be equal are, every number the prose of the README and
of the docs/ pages states about them is what the runs say, and every generated table on those pages
is the one the runs give when it is written anew. Probabilities of improvement are checked against
a count of their own, not against the code that wrote them; the few settings a sentence states are
checked apart (SETTINGS), as settings."""

from lab.analysis import catalogue, compare, loading, metrics

import json
import re
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
PEERS = RESULTS / "peers" / "CartPole-v1" / "ppo-total_steps=500000"  # the comparison with CleanRL's ppo.py
PAGES = {name: (ROOT / name).read_text()  # where the prose about the runs is
         for name in ("README.md", "docs/results.md", "docs/beyond-cartpole.md")}


@cache
def method(name: str) -> loading.AlgorithmRuns:
    return loading.load_algorithm(RESULTS / "CartPole-v1" / name)


@cache
def beyond(env_id: str, name: str) -> loading.AlgorithmRuns:
    return loading.load_algorithm(RESULTS / env_id / name)


def acrobot(name: str) -> loading.AlgorithmRuns:
    return beyond("Acrobot-v1", name)


def pendulum(name: str) -> loading.AlgorithmRuns:
    return beyond("Pendulum-v1", name)


def env_claims(env_id: str) -> dict[str, str]:
    """The committed claims.csv of an environment beyond CartPole: claim -> reading."""
    import csv

    with (RESULTS / env_id / "figures" / "claims.csv").open() as f:
        return {row["claim"]: row["reading"] for row in csv.DictReader(f)}


def evaluations(runs: loading.AlgorithmRuns) -> np.ndarray:
    """Each run's final evaluation: the mean return of its 100 greedy episodes."""
    return np.array([r.final_evaluation for r in runs.runs])


@cache
def setting(sweep: str, name: str) -> loading.AlgorithmRuns:
    return loading.load_algorithm(RESULTS / "sweeps" / sweep / "CartPole-v1" / name)


def n_step(name: str, n: int) -> loading.AlgorithmRuns:
    return setting(f"{name}-n_step", f"n_step={n}")


def sweep_setting(sweep: str, value) -> loading.AlgorithmRuns:
    flag = sweep.split("-", 1)[1]
    return setting(sweep, f"{flag}={value}")


def sweep_final(sweep: str, value) -> float:
    """The mean final return of one setting of a sweep."""
    return float(finals(sweep_setting(sweep, value)).mean())


def sweep_auc(sweep: str, value) -> float:
    grid = np.linspace(0, 1_000_000, 500)
    return float(np.mean([metrics.on_grid(r, grid, 50).mean() for r in sweep_setting(sweep, value).runs]))


def lowest_after(runs: loading.AlgorithmRuns, steps: int = 400_000) -> np.ndarray:
    """Each run's lowest 50-episode mean return after ``steps`` environment steps."""
    return np.array([metrics.smooth(r.returns, 50)[r.env_steps > steps].min() for r in runs.runs])


def collapsed(runs: loading.AlgorithmRuns) -> int:
    """Runs whose 50-episode mean falls below 100 after 0.4M steps: the pages' count of collapses."""
    return int((lowest_after(runs) < 100).sum())


def most_collapse_elsewhere() -> bool:
    """In every setting of the loss-reduction, clipping, entropy-coefficient, episodes-per-update and
    temperature-rate sweeps, and at each target entropy that lets runs reach 475, most runs collapse."""
    settings = [sweep_setting(f"{m}-loss_reduction", r) for m in ("a2c", "a2c_entropy") for r in REDUCTIONS]
    settings += [sweep_setting(CLIPPED, c) for c in ("0", "0.5", "5")]
    settings += [sweep_setting(ENTROPY, b) for b in BETAS] + [sweep_setting(EPISODES, m) for m in (1, 4, 16)]
    settings += [sweep_setting(RATE, r) for r in RATES] + [sweep_setting(TARGET, t) for t in TARGETS[:-1]]
    return all(collapsed(s) > len(s.runs) / 2 for s in settings)


def mean_at(runs: loading.AlgorithmRuns, steps: int) -> np.ndarray:
    """Each run's mean return over its last 100 episodes that end at or before ``steps``."""
    return np.array([r.returns[:np.searchsorted(r.env_steps, steps, side="right")][-100:].mean()
                     for r in runs.runs])


@cache
def peers() -> loading.AlgorithmRuns:
    """The runs of the comparison with CleanRL's ppo.py (results/peers)."""
    return loading.load_algorithm(PEERS)


def steps_per_core(folder: Path) -> float:
    """All the runs' env steps over the core-seconds they took: each of the two processes trained 10
    of them together (--runs 20 --workers 2, as the page says), and a run's wall time is its
    process's."""
    infos, together = [json.loads(p.read_text()) for p in folder.glob("seed_*.json")], 10
    return sum(i["env_steps"] for i in infos) / (sum(i["wall_seconds"] for i in infos) / together)


def sample_std(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1))


def never(runs: loading.AlgorithmRuns, threshold: float = 475.0) -> int:
    """Runs whose 100-episode mean never reaches ``threshold``."""
    return sum(np.isinf(metrics.steps_to_threshold(r, threshold)) for r in runs.runs)


@pytest.mark.parametrize("sweep, name, main", [
    ("actor_critic-n_step", "n_step=1", "actor_critic"),
    ("a2c-n_step", "n_step=1", "a2c"),
    ("a2c_entropy-entropy_coef", "entropy_coef=0.01", "a2c_entropy"),
    ("a2c_entropy-entropy_coef", "entropy_coef=0", "a2c"),
    ("a2c_entropy-episodes_per_update", "episodes_per_update=1", "a2c_entropy"),
    ("a2c-loss_reduction", "loss_reduction=sum", "a2c"),
    ("a2c_entropy-loss_reduction", "loss_reduction=sum", "a2c_entropy"),
    ("a2c-max_grad_norm", "max_grad_norm=0", "a2c"),
    ("a2c_adaptive_entropy-target_entropy", "target_entropy=0.5", "a2c_adaptive_entropy"),
    ("a2c_adaptive_entropy-beta_lr", "beta_lr=0.01", "a2c_adaptive_entropy"),
])
def test_a_sweep_setting_equals_the_main_experiments_runs_row_for_row(sweep, name, main):
    """They trained in other batches (mixed settings, against the 20 seeds of one method)."""
    for seed in range(42, 52):
        mine = RESULTS / "sweeps" / sweep / "CartPole-v1" / name / f"seed_{seed}.csv.gz"
        theirs = RESULTS / "CartPole-v1" / main / f"seed_{seed}.csv.gz"
        assert compare.rows(mine)[1:] == compare.rows(theirs)[1:]


def finals(runs):
    return metrics.final_returns(runs)


def reproduce():
    return __import__("reproduce")


def committed_runs() -> int:
    """The committed runs of the main experiment: their JSONs."""
    return len(list((RESULTS / "CartPole-v1").glob("*/seed_*.json")))


@cache
def committed_methods() -> tuple[str, ...]:
    """The folders of the committed methods on CartPole-v1 (the catalogue's names them)."""
    return tuple(sorted(p.name for p in (RESULTS / "CartPole-v1").iterdir() if list(p.glob("seed_*.json"))))


@cache
def configured(env_id: str, name: str | None, flag: str) -> set:
    """The values of ``flag`` in the configurations of the committed runs of ``name`` on ``env_id``
    (None: of every method there that has the flag)."""
    names = [name] if name else sorted(folder.name for folder in (RESULTS / env_id).iterdir())
    return {c[flag] for each in names for c in configs(env_id, each) if flag in c}


def configs(env_id: str, name: str) -> list[dict]:
    """The configurations of the committed runs of ``name`` on ``env_id``."""
    return [json.loads(p.read_text())["config"] for p in (RESULTS / env_id / name).glob("seed_*.json")]


def default(command: str, flag: str):
    """The default of ``flag`` (its dest) in the parser of ``command`` (a script, or reproduce)."""
    module = __import__(command)
    return (module.parser() if hasattr(module, "parser") else module.build_parser()).get_default(flag)


def iqm(name: str) -> float:
    from lab.analysis import statistics as reliable_statistics

    return reliable_statistics.aggregates({name: finals(method(name))}, reps=10)[name].iqm[0]


DQN_CLAIM = catalogue.CLAIMS[3].text
ENTROPY, EPISODES = "a2c_entropy-entropy_coef", "a2c_entropy-episodes_per_update"  # sweeps
CLIPPED = "a2c-max_grad_norm"
TARGET, RATE = "a2c_adaptive_entropy-target_entropy", "a2c_adaptive_entropy-beta_lr"
TARGETS, RATES = ("0.2", "0.3", "0.4", "0.5", "0.6"), ("0.001", "0.01", "0.1")
REDUCTIONS = ("sum", "mean")
GAE, LAMBDAS = "a2c-gae_lambda", ("0.9", "0.95", "0.99", "1.0")
A2C_METHODS = ("a2c", "a2c_entropy", "a2c_adaptive_entropy")
BETAS = ("0", "0.001", "0.01", "0.05", "0.1")
POLICY_GRADIENT = tuple(m for m in catalogue.ALGORITHMS if not catalogue.ALGORITHMS[m].dqn)
REPORTS_FOUR = ("reinforce", "actor_critic", "a2c", "a2c_entropy")  # the report's policy-gradient methods


def held(runs: loading.AlgorithmRuns) -> int:
    """Runs whose final return (the mean of their last 100 episodes) is 500."""
    return int((np.round(finals(runs), 1) >= 500).sum())


@cache
def claims() -> dict[tuple[str, str], tuple[float, float, float, str]]:
    """The committed claims.csv: (claim, runs of X) -> P(X > Y), its CI, and the reading."""
    import csv

    with (RESULTS / "CartPole-v1" / "figures" / "claims.csv").open() as f:
        return {(row["claim"], row["runs_x"]): (float(row["p_x_better"]), float(row["ci_low"]),
                                                 float(row["ci_high"]), row["reading"])
                for row in csv.DictReader(f)}


def reading(claim: str, seeds: int) -> str:
    return claims()[(claim, str(seeds))][3]


def median_steps(name: str) -> float:
    return float(np.median([metrics.steps_to_threshold(r, 475.0) for r in method(name).runs]))


def auc(name: str) -> float:
    grid = np.linspace(0, 1_000_000, 500)
    return float(np.mean([metrics.on_grid(r, grid, 50).mean() for r in method(name).runs]))


def auc_by_hand(name: str, runs: loading.AlgorithmRuns | None = None, steps: int = 1_000_000) -> float:
    """A method's area as the summary states it, counted apart from lab.analysis.metrics: each run's
    trailing 50-episode mean, episode by episode, read at 500 evenly spaced steps of ``steps``
    (the runs of ``name`` on CartPole-v1 unless ``runs`` are given)."""
    grid, areas = np.linspace(0, steps, 500), []
    for r in (runs or method(name)).runs:
        areas.append(np.interp(grid, r.env_steps, trailing_means(r.returns, 50)).mean())
    return float(np.mean(areas))


def trailing_means(returns: np.ndarray, window: int) -> np.ndarray:
    """Entry i: the mean of episodes max(0, i - window + 1) .. i, each window's own mean (NumPy's
    sliding windows; lab.analysis.metrics differences a running sum)."""
    head = [returns[:i + 1].mean() for i in range(min(window - 1, len(returns)))]
    full = sliding_window_view(returns, window).mean(axis=1) if len(returns) >= window else []
    return np.concatenate([head, full])


ORDERED = [c.text for c in catalogue.CLAIMS if c.ordered and c.report]


def pairs_better(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) counted over all pairs of final returns (a run of X against a run of Y), ties a half:
    plain NumPy, not rliable's code."""
    d = np.subtract.outer(x, y)
    return float(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size)


BOOTSTRAP_REPS = 20_000
QUANTILE_ERROR = 0.01  # rliable's 2,000 resamples place its 2.5% point within about 3 x 0.0035 of the
# true 2.5% quantile (sqrt(0.025 x 0.975 / 2000)); so with the 97.5% point. P(X > Y) takes only the
# values k / (runs_x x runs_y), so the bounds are compared as quantile levels, not as distances


@cache
def bootstrap_distribution(x: tuple[float, ...], y: tuple[float, ...]) -> np.ndarray:
    """``pairs_better`` of BOOTSTRAP_REPS resamples ``(BOOTSTRAP_REPS,)``, each method's runs drawn
    with replacement: plain NumPy, its own seed, ten times rliable's resamples."""
    x, y = np.array(x), np.array(y)
    rng = np.random.default_rng(20240601)
    xs = x[rng.integers(0, len(x), size=(BOOTSTRAP_REPS, len(x)))]
    ys = y[rng.integers(0, len(y), size=(BOOTSTRAP_REPS, len(y)))]
    d = xs[:, :, None] - ys[:, None, :]
    return ((d > 0).sum((1, 2)) + 0.5 * (d == 0).sum((1, 2))) / (len(x) * len(y))


def is_quantile(bound: float, level: float, distribution: np.ndarray, digits: int) -> bool:
    """Whether ``bound``, rounded to ``digits`` decimals, can be the ``level`` quantile of the
    distribution that ``distribution`` samples: some value within the rounding of ``bound`` lies
    between its quantiles at ``level`` -/+ QUANTILE_ERROR."""
    low, high = np.quantile(distribution, [level - QUANTILE_ERROR, level + QUANTILE_ERROR])
    half = 0.5 * 10.0 ** -digits
    return low - half <= bound <= high + half


def agrees(estimate: tuple[float, float, float], x: np.ndarray, y: np.ndarray, digits: int) -> bool:
    """Whether P(X > Y) and its 95% CI, as ``digits`` decimals state them, are the count over all
    pairs (exactly, to those decimals) and the 2.5% and 97.5% points of an independent bootstrap."""
    p, low, high = estimate
    distribution = bootstrap_distribution(tuple(x), tuple(y))
    return (round(pairs_better(x, y), digits) == round(p, digits)
            and is_quantile(low, 0.025, distribution, digits)
            and is_quantile(high, 0.975, distribution, digits))


def p_better(x: str, y: str, stated: str) -> bool:
    """Whether ``stated``, "P [low, high]" as a page writes P(X > Y) of two methods' final returns
    over all their runs, is what the runs give, counted independently of the claims table."""
    p, low, high = (float(v) for v in stated.replace("[", "").replace("]", "").replace(",", "").split())
    return agrees((p, low, high), finals(method(x)), finals(method(y)), 2)


def test_every_probability_of_improvement_of_the_claims_table_is_the_count_over_all_pairs():
    """claims.csv (rliable's bootstrap), row by row, against the plain count and bootstrap: the
    readings of every claim below rest on it."""
    import csv

    with (RESULTS / "CartPole-v1" / "figures" / "claims.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(catalogue.CLAIMS)
    for row in rows:
        x, y = (finals(loading.first_seeds(method(row[k]), int(row[f"runs_{k}"]))) for k in ("x", "y"))
        assert len(x) == int(row["runs_x"]) and len(y) == int(row["runs_y"])
        estimate = tuple(float(row[k]) for k in ("p_x_better", "ci_low", "ci_high"))
        assert agrees(estimate, x, y, 4), (row["claim"], row["runs_x"], estimate, pairs_better(x, y),
                                            np.quantile(bootstrap_distribution(tuple(x), tuple(y)),
                                                        [0.025, 0.975]))


def run_columns(name: str, column: str) -> list[np.ndarray]:
    """A column of each of a method's training CSVs."""
    import csv
    import gzip

    folder = RESULTS / "CartPole-v1" / name
    out = []
    for path in sorted(folder.glob("seed_*.csv.gz")):
        if not path.name.endswith(".eval.csv.gz"):
            with gzip.open(path, "rt") as f:
                out.append(np.array([float(row[column]) for row in csv.DictReader(f)]))
    return out


def reacher(name: str) -> loading.AlgorithmRuns:
    return beyond("Reacher-v5", name)


def pusher(name: str) -> loading.AlgorithmRuns:
    return beyond("Pusher-v5", name)


@cache
def zero_torque(env_id: str, episodes: int) -> float:
    """The mean return of an arm that holds still (zero torque), reset with seeds 0, 1, 2, ..."""
    import gymnasium as gym

    env, total = gym.make(env_id), 0.0
    for seed in range(episodes):
        env.reset(seed=seed)
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
            total, done = total + float(reward), terminated or truncated
    return total / episodes


def spread(values: np.ndarray) -> str:
    """mean ± std (NumPy's, ddof 0), two decimals, worked out here from the values."""
    return f"{values.sum() / len(values):.2f} ± {np.sqrt(((values - values.mean()) ** 2).mean()):.2f}"


def cleanrl_pusher_1m() -> tuple[float, float]:
    """CleanRL's published PPO return on Pusher at 1M steps, mean and std (checked against the page
    by test_the_published_returns_beside_ppo_are_the_ones_the_page_cites)."""
    from lab.analysis import arms as arm_tables

    return next((mean, std) for steps, mean, std in arm_tables.PUBLISHED["Pusher-v5"] if steps == 1_000_000)


def grid_actions(env_id: str) -> int:
    """The actions of DQN's grid on ``env_id`` at the --action-bins its committed runs took."""
    from lab import envs

    (bins,) = configured(env_id, "dqn_replay_target", "action_bins")
    return envs.make(env_id, bins).action_space.n


PUSHER_PG = ("reinforce", "a2c", "a2c_entropy", "a2c_adaptive_entropy", "ppo")  # above DQN on Pusher


def arm_readings(env_id: str) -> dict[str, str]:
    """The readings of the table of the closing claim on ``env_id``: X's label -> reading."""
    return {row[0].split(" > ")[0]: row[4] for row in arm_rows() if row[1] == env_id}


CLAIMS = [  # (what a page says, whether the runs say it)
    ("The report's claim is not borne out on Reacher: no\npolicy-gradient method ends above DQN on its "
     "5 x 5 grid",
     lambda: "supported" not in arm_readings("Reacher-v5").values()
     and reproduce().ROBOT_ARM["Reacher-v5"][2] == 5
     and configured("Reacher-v5", "dqn_replay_target", "action_bins") == {5}),
    ("REINFORCE, AC, A2C with adaptive entropy and PPO against DQN contradicted, A2C and A2C with "
     "entropy\nnot shown",
     lambda: arm_readings("Reacher-v5") == {
         "REINFORCE": "contradicted", "AC": "contradicted", "A2C": "not shown",
         "A2C with entropy": "not shown",
         "A2C with adaptive entropy": "contradicted", "PPO": "contradicted"}),
    ("DQN's greedy evaluations are the best of the seven, every one of its 10 runs\nbetween -7.7 and "
     "-5.6",
     lambda: len(evaluations(reacher("dqn_replay_target"))) == 10
     and [round(float(f(evaluations(reacher("dqn_replay_target")))), 1)
          for f in (np.min, np.max)] == [-7.7, -5.6]
     and all(evaluations(reacher(m)).mean() < evaluations(reacher("dqn_replay_target")).mean()
             for m in ("reinforce", "actor_critic", "a2c", "a2c_entropy", "a2c_adaptive_entropy", "ppo"))),
    ("all 20 of their runs end below -12 over their last 100\ntraining episodes",
     lambda: [int((finals(reacher(m)) < -12).sum()) for m in ("reinforce", "actor_critic")] == [10, 10]),
    ("A2C, A2C with entropy and PPO end level with DQN (-9.2 to -8.5 while they\ntrain)",
     lambda: [f(round(float(finals(reacher(m)).mean()), 1) for m in ("a2c", "a2c_entropy", "ppo",
                                                                  "dqn_replay_target"))
              for f in (min, max)] == [-9.2, -8.5]),
    ("A2C with adaptive entropy trains at -25.7 but evaluates at -8.4 greedy",
     lambda: round(float(finals(reacher("a2c_adaptive_entropy")).mean()), 1) == -25.7
     and round(float(evaluations(reacher("a2c_adaptive_entropy")).mean()), 1) == -8.4),
    ("No run of any\nmethod reaches gymnasium's threshold of -3.75 in 1M steps",
     lambda: __import__("gymnasium").spec("Reacher-v5").reward_threshold == -3.75
     and all(max(np.convolve(r.returns, np.ones(100) / 100, "valid").max() for r in reacher(m).runs) < -3.75
             for m in ("reinforce", "actor_critic", "a2c", "a2c_entropy", "a2c_adaptive_entropy", "ppo",
                       "dqn_replay_target"))),
    ("zero torque: -12.0 over 100 Reacher episodes, -55.4 over 30 of Pusher's,\nreset with seeds 0, 1, "
     "2, ...",
     lambda: [round(zero_torque("Reacher-v5", 100), 1), round(zero_torque("Pusher-v5", 30), 1)]
     == [-12.0, -55.4]),
    ("REINFORCE, A2C, A2C with entropy, A2C with adaptive entropy and PPO\neach end above DQN on its 3^7 "
     "grid in every pair of runs (the table of the closing claim below:\nsupported), and AC is "
     "contradicted",
     lambda: arm_readings("Pusher-v5") == {**{m: "supported" for m in (
         "REINFORCE", "A2C", "A2C with entropy", "A2C with adaptive entropy", "PPO")}, "AC": "contradicted"}
     and all(finals(pusher(m)).min() > finals(pusher("dqn_replay_target")).max() for m in PUSHER_PG)
     and configured("Pusher-v5", "dqn_replay_target", "action_bins") == {3}),
    ("DQN trains at -118.0 and evaluates at -129.7 greedy, worse than\nan arm that holds still (-55.4): "
     "its actions are each torque at -2, 0 or 2",
     lambda: round(float(finals(pusher("dqn_replay_target")).mean()), 1) == -118.0
     and round(float(evaluations(pusher("dqn_replay_target")).mean()), 1) == -129.7
     and list(__import__("gymnasium").make("Pusher-v5").action_space.high) == [2.0] * 7
     and max(finals(pusher("dqn_replay_target")).mean(), evaluations(pusher("dqn_replay_target")).mean())
     < zero_torque("Pusher-v5", 30)),
    ("its greedy evaluations (every 50,000\nsteps, the mean over its runs) are -85.3 at their best",
     lambda: all(list(r.evaluations[:, 0]) == [50_000 * k for k in range(1, 21)]
                 for r in pusher("dqn_replay_target").runs)
     and round(float(np.mean([r.evaluations[:, 1] for r in pusher("dqn_replay_target").runs], axis=0).max()),
               1) == -85.3),
    ("A2C, A2C with entropy and PPO end between -49.4 and\n-45.4 while they train, above the arm that "
     "holds still",
     lambda: [f(round(float(finals(pusher(m)).mean()), 1) for m in ("a2c", "a2c_entropy", "ppo"))
              for f in (min, max)] == [-49.4, -45.4]
     and all(finals(pusher(m)).mean() > zero_torque("Pusher-v5", 30) for m in ("a2c", "a2c_entropy", "ppo"))),
    ("REINFORCE, one of\nthe five, trains at -84.8, below holding still",
     lambda: [m for m in PUSHER_PG if finals(pusher(m)).mean() < zero_torque("Pusher-v5", 30)]
     == ["reinforce"] and round(float(finals(pusher("reinforce")).mean()), 1) == -84.8),
    ("the DQN runs were interrupted and resumed (their JSONs'\n`resumed_at_episode`)",
     lambda: sorted({p.parent.name for arm in reproduce().ROBOT_ARM
                     for p in (RESULTS / arm).glob("*/seed_*.json")
                     if __import__("json").loads(p.read_text())["resumed_at_episode"]})
     == ["dqn_replay_target"]),
    ("but for Pusher's DQN, whose last 774,200 steps\ntrained as two batches",
     lambda: {tuple(__import__("json").loads(p.read_text())["resumed_at_episode"])
              for p in (RESULTS / "Pusher-v5" / "dqn_replay_target").glob("seed_*.json")} == {(377, 2258)}
     and all(int(r.env_steps[2258 - 1]) == 1_000_000 - 774_200 for r in pusher("dqn_replay_target").runs)),
    ("its 5 runs end between -293.0 and -111.5",
     lambda: len(pusher("actor_critic").runs) == 5
     and [round(float(f(finals(pusher("actor_critic")))), 1) for f in (np.min, np.max)] == [-293.0, -111.5]),
    ("PPO's greedy evaluation,\n-40.36 ± 3.70, is level with CleanRL's training return at 1M (-40.38 ± "
     "7.15), and its training\nepisodes' -45.42 ± 2.65 are within one of CleanRL's standard deviations "
     "of it",
     lambda: spread(evaluations(pusher("ppo"))) == "-40.36 ± 3.70"
     and spread(finals(pusher("ppo"))) == "-45.42 ± 2.65"
     and abs(finals(pusher("ppo")).mean() - cleanrl_pusher_1m()[0]) < cleanrl_pusher_1m()[1]
     and all(r.total_steps == 1_000_000 for r in pusher("ppo").runs)),
    # the README's summary
    ("on MuJoCo's Pusher-v5,\n  where DQN's grid has 2,187 actions, five of the six policy-gradient "
     "methods end above DQN in\n  every pair of runs, and on Reacher-v5 (25 actions) none does",
     lambda: list(arm_readings("Pusher-v5").values()).count("supported") == 5
     and sum(finals(pusher(m)).min() > finals(pusher("dqn_replay_target")).max()
             for m in (*PUSHER_PG, "actor_critic")) == 5
     and grid_actions("Pusher-v5") == 2187 and grid_actions("Reacher-v5") == 25
     and "supported" not in arm_readings("Reacher-v5").values()),
    ("**At 20 seeds one of the report's orderings of the policy-gradient methods is supported, A2C >\n"
     "  AC**, and AC > REINFORCE is contradicted: REINFORCE ends above AC in nearly every pair. A2C with\n"
     "  entropy > A2C is not shown, and at the report's 5 seeds no ordering is supported",
     lambda: [c for c in ORDERED if reading(c, 20) == "supported"] == ["A2C > AC"]
     and reading("A2C with entropy > A2C", 20) == "not shown"
     and all(reading(c, 5) != "supported" for c in ORDERED)
     and reading("AC > REINFORCE", 5) == reading("AC > REINFORCE", 20) == "contradicted"
     and claims()[("AC > REINFORCE", "20")][0] < 0.1),
    ("**REINFORCE is the strongest of the report's four here**, not the weakest: every one of its 20\n"
     "  runs reaches a 100-episode mean of 475, and its area under the curve is the largest of all ten\n"
     "  methods but PPO's",
     lambda: len(method("reinforce").runs) == 20 and never(method("reinforce")) == 0
     and max(REPORTS_FOUR, key=lambda m: finals(method(m)).mean()) == "reinforce"
     and sorted(committed_methods(), key=auc)[-2:] == ["reinforce", "ppo"]
     and len(committed_methods()) == 10),
    ("After 0.4M steps the 50-episode mean of\n  every one of the 20 runs of each falls below 100 at some "
     "point",
     lambda: [int((lowest_after(method(m)) < 100).sum()) for m in ("a2c", "a2c_entropy")] == [20, 20]),
    ("ends above A2C, P(X > Y) = 0.75 [0.63, 0.88], and above a fixed bonus too,\n  0.75 [0.61, 0.87]",
     lambda: p_better("a2c_adaptive_entropy", "a2c", "0.75 [0.63, 0.88]")
     and p_better("a2c_adaptive_entropy", "a2c_entropy", "0.75 [0.61, 0.87]")),
    ("Its beta\n  rises when the entropy falls, but 18 of its 20 runs still collapse",
     lambda: all(b[0] == 0.01 and b.max() > 1 for b in run_columns("a2c_adaptive_entropy", "beta"))
     and int((lowest_after(method("a2c_adaptive_entropy")) < 100).sum()) == 18),
    ("**DQN with replay and a target network does better than A2C**, not about as well: its\n"
     "  probability of improvement over A2C lies above 0.5 at 20 seeds and at the report's 5",
     lambda: all(claims()[(DQN_CLAIM, n)][1] > 0.5 and "DQN + replay + target network is better"
                 in reading(DQN_CLAIM, int(n)) for n in ("5", "20"))),
    ("three readings of the claims\n  moved: A2C > AC at 20 seeds from not shown to supported, and at 5 "
     "seeds A2C with entropy > A2C\n  from supported to not shown and DQN + replay + target network ~ A2C "
     "from consistent to\n  contradicted",  # what these runs read; the earlier runs' are in git (9afe1e5)
     lambda: reading("A2C > AC", 20) == "supported" and reading("A2C with entropy > A2C", 5) == "not shown"
     and reading(DQN_CLAIM, 5).startswith("contradicted")),
    ("**PPO** (`ppo.py`, the step after A2C, with CleanRL's defaults) does best of all ten methods:\n"
     "  every one of its 20 runs ends at 500 over its last 100 episodes, and after 0.4M steps its\n"
     "  50-episode mean stays above 490 in every run. It ends above A2C, REINFORCE and DQN + replay +\n"
     "  target network (all three supported at 20 seeds), its area under the curve is the largest, and\n"
     "  its greedy evaluation scores 500 in every run; at CleanRL's 500k steps every run already holds\n"
     "  500, above CleanRL's published 492.40",
     lambda: len(method("ppo").runs) == 20 and held(method("ppo")) == 20
     and max(committed_methods(), key=lambda m: finals(method(m)).mean()) == "ppo"
     and all(lowest_after(method("ppo")) > 490) and list(evaluations(method("ppo"))) == [500.0] * 20
     and [reading(c, 20) for c in ("PPO > A2C (ours)", "PPO > REINFORCE (ours)",
                                   "PPO > DQN + replay + target network (ours)")] == ["supported"] * 3
     and max(committed_methods(), key=auc_by_hand) == "ppo"
     and list(mean_at(method("ppo"), 500_000)) == [500.0] * 20),
    ("the 10 methods x 5 seeds x 1M steps (the report's protocol, the adaptive entropy and\nPPO: 50 runs)",
     lambda: len(reproduce().EXPERIMENTS) == 10 and default("reproduce", "seeds") == 5
     and default("reproduce", "total_steps") == 1_000_000),
    ("How long\nthe committed 200 runs took",
     lambda: committed_runs() == 200 == 20 * len(reproduce().EXPERIMENTS)),
    # docs/results.md
    ("*At 20 seeds one ordering of the report's is supported, A2C > AC*: its interval lies above 0.5.\n"
     "  A2C with entropy > A2C is not shown at 20 seeds: its interval holds 0.5. At the report's 5 seeds\n"
     "  neither is shown",
     lambda: [c for c in ORDERED if reading(c, 20) == "supported"] == ["A2C > AC"]
     and claims()[("A2C > AC", "20")][1] > 0.5
     and reading("A2C with entropy > A2C", 20) == "not shown"
     and reading("A2C with entropy > A2C", 5) == reading("A2C > AC", 5) == "not shown"),
    ("*AC > REINFORCE is contradicted*, at 5 seeds and at 20",
     lambda: reading("AC > REINFORCE", 5) == reading("AC > REINFORCE", 20) == "contradicted"),
    ("every one of its 20 runs reaches a 100-episode mean of\n  475",
     lambda: len(method("reinforce").runs) == 20 and never(method("reinforce")) == 0),
    ("after 0.4M steps its 50-episode mean never falls below 100 in any run",
     lambda: all(lowest_after(method("reinforce")) >= 100)),
    ("its median number of steps to a 100-episode mean of 475 is\n  larger than REINFORCE's, and its "
     "area under the curve is below REINFORCE's",
     lambda: median_steps("a2c_entropy") > median_steps("reinforce")
     and auc("a2c_entropy") < auc("reinforce")),
    ("falls below 100 at some point in all 20 A2C runs, all 20 A2C-with-entropy runs and\n  15 of the 20 "
     "AC runs",
     lambda: [int((lowest_after(method(m)) < 100).sum()) for m in ("a2c", "a2c_entropy", "actor_critic")]
     == [20, 20, 15]),
    ("about as many of its runs come back (8 of its 20 runs hold 500 over their\n  last 100 episodes, "
     "against 7 of A2C's)",
     lambda: (held(method("a2c_entropy")), held(method("a2c"))) == (8, 7)),
    ("(8 of its 20 runs never reach 475)", lambda: never(method("a2c_entropy")) == 8),
    ("IQM lies 50 above its mean (the summary)",
     lambda: round(float(iqm("a2c_entropy") - finals(method("a2c_entropy")).mean())) == 50),
    ("4 of the first 5 A2C-with-entropy runs hold 500\n  over their last 100 episodes, but over 20 seeds 8 "
     "do, and A2C > AC, not shown at 5 seeds, is\n  supported at 20",
     lambda: held(loading.first_seeds(method("a2c_entropy"), 5)) == 4 and held(method("a2c_entropy")) == 8
     and reading("A2C > AC", 5) == "not shown" and reading("A2C > AC", 20) == "supported"),
    ("It ends\n  above A2C, P(X > Y) = 0.75 [0.63, 0.88], and above the fixed bonus of A2C with entropy "
     "too, 0.75\n  [0.61, 0.87]; all but one of its runs reach 475, and its area under the curve is the "
     "largest of\n  the policy-gradient methods but REINFORCE's and PPO's",
     lambda: p_better("a2c_adaptive_entropy", "a2c", "0.75 [0.63, 0.88]")
     and p_better("a2c_adaptive_entropy", "a2c_entropy", "0.75 [0.61, 0.87]")
     and never(method("a2c_adaptive_entropy")) == 1
     and sorted(POLICY_GRADIENT, key=auc)[-3:] == ["a2c_adaptive_entropy", "reinforce", "ppo"]),
    ("from 0.01 it rises\n  above 1 in every run while the entropy is below the 0.5 target, and over each "
     "run's last 100\n  episodes the entropy per step lies between 0.42 and 0.53",
     lambda: all(b[0] == 0.01 and b.max() > 1 for b in run_columns("a2c_adaptive_entropy", "beta"))
     and all(0.42 < e[-100:].mean() < 0.53 for e in run_columns("a2c_adaptive_entropy", "entropy"))
     and configured("CartPole-v1", "a2c_adaptive_entropy", "target_entropy") == {0.5}
     and len(run_columns("a2c_adaptive_entropy", "beta")) == 20),
    ("after\n  0.4M steps the 50-episode mean falls below 100 in 18 of its 20 runs",
     lambda: int((lowest_after(method("a2c_adaptive_entropy")) < 100).sum()) == 18),
    # DQN
    ("At 20 seeds it does better: its probability of improvement over A2C lies above\n0.5 (the claims "
     "table), so \"similar\" is contradicted in DQN's favour, and at the report's 5 seeds\ntoo, narrowly: "
     "that interval starts at 0.52",
     lambda: all(claims()[(DQN_CLAIM, n)][1] > 0.5 and "DQN + replay + target network is better"
                 in reading(DQN_CLAIM, int(n)) for n in ("5", "20"))
     and round(claims()[(DQN_CLAIM, "5")][1], 2) == 0.52),
    ("It is the best DQN variant at 20 seeds",
     lambda: max(catalogue.DQN_VARIANTS, key=lambda m: finals(method(m)).mean()) == "dqn_replay_target"),
    ("Every one of\nits 20 runs reaches a 100-episode mean of 475, while 6 of the 20 A2C runs never do",
     lambda: (never(method("dqn_replay_target")), never(method("a2c"))) == (0, 6)),
    ("its area\nunder the curve is the largest of all ten methods but REINFORCE's and PPO's",
     lambda: sorted(committed_methods(), key=auc)[-3:] == ["dqn_replay_target", "reinforce", "ppo"]
     and len(committed_methods()) == 10),
    # PPO
    ("It does not collapse: after 0.4M steps its 50-episode mean stays above 490 in every one of its\n"
     "  20 runs, where it falls below 100 in all 20 A2C runs",
     lambda: len(method("ppo").runs) == 20 and all(lowest_after(method("ppo")) > 490)
     and all(lowest_after(method("a2c")) < 100)),
    ("Its final return is above A2C's,\n  P(X > Y) = 0.82 [0.72, 0.93], above REINFORCE's, 1.00 [1.00, "
     "1.00], and above DQN + replay +\n  target network's, 0.68 [0.57, 0.78]: all three supported at 20 "
     "seeds (at 5 seeds the last is not\n  shown)",
     lambda: p_better("ppo", "a2c", "0.82 [0.72, 0.93]") and p_better("ppo", "reinforce", "1.00 [1.00, 1.00]")
     and p_better("ppo", "dqn_replay_target", "0.68 [0.57, 0.78]")
     and all(reading(f"PPO > {c} (ours)", 20) == "supported"
             for c in ("A2C", "REINFORCE", "DQN + replay + target network"))
     and reading("PPO > DQN + replay + target network (ours)", 5) == "not shown"),
    ("Every one of its runs holds exactly 500 while it trains (20 of 20 over their last 100\n  episodes)",
     lambda: held(method("ppo")) == 20 == len(method("ppo").runs)),
    ("the greedy evaluation\n  at the end scores 500 in every one of its 20 runs",
     lambda: list(evaluations(method("ppo"))) == [500.0] * 20),
    ("Its area under the curve is the largest of\n  the ten methods, 457 against REINFORCE's 414 "
     "(the summary)",
     lambda: sorted(committed_methods(), key=auc_by_hand)[-2:] == ["reinforce", "ppo"]
     and [round(auc_by_hand(m)) for m in ("ppo", "reinforce")] == [457, 414]),
    ("train for 1M steps\nwith CleanRL's other defaults, so their learning rate anneals over twice CleanRL's "
     "budget: at\nCleanRL's 500k steps every one of them already holds 500 over its last 100 training "
     "episodes,\nabove CleanRL's 492.40 ± 13.05, and still does at 1M",
     lambda: list(mean_at(method("ppo"), 500_000)) == [500.0] * 20 and held(method("ppo")) == 20
     and configured("CartPole-v1", "ppo", "total_steps") == {1_000_000}
     and configured("CartPole-v1", "ppo", "anneal_lr") == {True}),
    ("| 100-episode training mean at 500k (mean ± std over runs) | 500.00 ± 0.00 |",
     lambda: len(peers().runs) == 20 and [round(float(f(mean_at(peers(), 500_000))), 2)
                                          for f in (np.mean, sample_std)] == [500.0, 0.0]
     and {json.loads(p.read_text())["env_steps"] for p in PEERS.glob("seed_*.json")} == {977 * 512}),
    ("| runs whose 100-episode mean reaches 475 | 20 of 20 |", lambda: never(peers()) == 0),
    ("| median over runs of the first step where it does | 246,052 |",
     lambda: float(np.median([metrics.steps_to_threshold(r, 475.0) for r in peers().runs])) == 246_052),
    ("| steps/s per core | 10,196 |", lambda: round(steps_per_core(PEERS)) == 10_196),
    ("The two variants with replay have the two largest areas of the\n  four and reach 475 in every run; "
     "the two without have the two smallest areas, and some of their\n  runs never reach 475",
     lambda: sorted(catalogue.DQN_VARIANTS, key=auc)[2:] == ["dqn_replay", "dqn_replay_target"]
     and never(method("dqn_replay")) == never(method("dqn_replay_target")) == 0
     and never(method("dqn_naive")) > 0 and never(method("dqn_target")) > 0),
    ("Without replay it ends lowest of the four",
     lambda: min(catalogue.DQN_VARIANTS, key=lambda m: finals(method(m)).mean()) == "dqn_target"),
    ("DQN + replay + target network ends highest of the four, and after 0.4M steps the\n  50-episode mean "
     "falls below 100 in 13 of its 20 runs, against all 20 runs of DQN + replay",
     lambda: max(catalogue.DQN_VARIANTS, key=lambda m: finals(method(m)).mean()) == "dqn_replay_target"
     and [int((lowest_after(method(m)) < 100).sum()) for m in ("dqn_replay_target", "dqn_replay")]
     == [13, 20]),
    ("the 50-episode mean of 60 of the 80 DQN runs falls below 10",
     lambda: sum(int((lowest_after(method(m)) < 10).sum()) for m in catalogue.DQN_VARIANTS) == 60),
    ("the greedy final evaluations of all four variants (the\n  summary) are higher than their "
     "training returns; DQN + replay + target network's\n  runs mostly hold near 500 either way, and its two "
     "are within a few points",
     lambda: all(evaluations(method(m)).mean() > finals(method(m)).mean() for m in catalogue.DQN_VARIANTS)
     and len(catalogue.DQN_VARIANTS) == 4
     and abs(evaluations(method("dqn_replay_target")).mean() - finals(method("dqn_replay_target")).mean())
     < 5),
    # beyond CartPole
    ("The three A2C methods learn Acrobot in every run: each of their 5 runs reaches\ngymnasium's threshold "
     "of -100",
     lambda: all(len(acrobot(m).runs) == 5 and never(acrobot(m), -100.0) == 0 for m in A2C_METHODS)),
    ("2 of the 5 REINFORCE runs\nand 3 of the 5 AC runs never reach -100, and 2 of REINFORCE's and 1 of "
     "AC's still score -500 over\ntheir last 100 episodes",
     lambda: [never(acrobot(m), -100.0) for m in ("reinforce", "actor_critic")] == [2, 3]
     and [int((finals(acrobot(m)) == -500).sum()) for m in ("reinforce", "actor_critic")] == [2, 1]),
    ("Of the report's orderings, only A2C > AC is\nsupported (at 5 seeds)",
     lambda: [c for c, r in env_claims("Acrobot-v1").items() if r == "supported" and "(ours)" not in c]
     == ["A2C > AC"]),
    ("Of them, A2C with\nentropy ends highest, at a mean of -619 (the summary): 3 of its 5 runs end above "
     "-210, and one below -1550",
     lambda: max(A2C_METHODS, key=lambda m: finals(pendulum(m)).mean()) == "a2c_entropy"
     and round(float(finals(pendulum("a2c_entropy")).mean())) == -619
     and [int((finals(pendulum("a2c_entropy")) > v).sum()) for v in (-210, -1550)] == [3, 4]),
    ("A2C's\nbest run ends above -360 and its worst below -1330",
     lambda: finals(pendulum("a2c")).max() > -360 and finals(pendulum("a2c")).min() < -1330),
    ("A2C with adaptive entropy does no better than\nREINFORCE and AC here: none of the runs of those three "
     "ends above -750",
     lambda: all(finals(pendulum(m)).max() < -750
                 for m in ("reinforce", "actor_critic", "a2c_adaptive_entropy"))
     and all(finals(pendulum(m)).max() > -750 for m in ("a2c", "a2c_entropy"))),
    ("PPO learns Pendulum best of the six: every one of its 5\nruns ends above -240, and PPO > A2C and PPO > "
     "REINFORCE are supported at 5 seeds",
     lambda: max(POLICY_GRADIENT, key=lambda m: finals(pendulum(m)).mean()) == "ppo"
     and len(POLICY_GRADIENT) == 6
     and len(finals(pendulum("ppo"))) == 5 and all(finals(pendulum("ppo")) > -240)
     and [env_claims("Pendulum-v1")[f"PPO > {m} (ours)"] for m in ("A2C", "REINFORCE")] == ["supported"] * 2),
    ("PPO learns Acrobot in every one of its 5 runs, which end between -89\nand -82 (CleanRL publishes "
     "-89.93 ± 6.34 for its PPO at 500k steps), each in 586 rollouts of\n4 x 128 = 512 steps (300,032 "
     "steps)",
     lambda: len(acrobot("ppo").runs) == 5 and never(acrobot("ppo"), -100.0) == 0
     and all((finals(acrobot("ppo")) > -89) & (finals(acrobot("ppo")) < -82))
     and configured("Acrobot-v1", "ppo", "num_envs") == {4}
     and configured("Acrobot-v1", "ppo", "num_steps") == {128}
     and {json.loads(p.read_text())["env_steps"]
          for p in (RESULTS / "Acrobot-v1" / "ppo").glob("seed_*.json")} == {586 * 512}
     and configured("Acrobot-v1", "ppo", "total_steps") == {300_000}),
    ("Its area is the largest of the six and PPO > REINFORCE is\nsupported, but PPO > A2C is not shown: the "
     "two end level",
     lambda: max(POLICY_GRADIENT, key=lambda m: auc_by_hand(m, acrobot(m), 300_000)) == "ppo"
     and env_claims("Acrobot-v1")["PPO > REINFORCE (ours)"] == "supported"
     and env_claims("Acrobot-v1")["PPO > A2C (ours)"] == "not shown"
     and abs(finals(acrobot("ppo")).mean() - finals(acrobot("a2c")).mean()) < 1),
    ("PPO's committed\nruns on Pendulum take `ppo.py`'s defaults instead (CleanRL's `ppo.py` for CartPole: "
     "rollouts of\n4 x 128 steps, 4 epochs of 4 minibatches, 2.5e-4 annealed over the run, an entropy weight "
     "of\n0.01), with gamma = 0.9",
     lambda: all(configured("Pendulum-v1", "ppo", flag) == {default("ppo", flag)} == {value}
                 for flag, value in (("num_envs", 4), ("num_steps", 128), ("update_epochs", 4),
                                     ("num_minibatches", 4), ("lr", 2.5e-4), ("anneal_lr", True),
                                     ("ent_coef", 0.01)))
     and configured("Pendulum-v1", "ppo", "gamma") == {0.9}),
    ("PPO here makes 16 minibatch steps per rollout of 512 steps",
     lambda: {c["update_epochs"] * c["num_minibatches"] for c in configs("Pendulum-v1", "ppo")} == {16}
     and {c["num_envs"] * c["num_steps"] for c in configs("Pendulum-v1", "ppo")} == {512}),
    ("the median over its 5 runs of the first step at which its 100-episode mean reaches -250 is\n976,800",
     lambda: len(pendulum("ppo").runs) == 5
     and np.median([metrics.steps_to_threshold(r, -250.0) for r in pendulum("ppo").runs]) == 976_800),
    ("a mean of -198 over each run's last 100 training\nepisodes and of -210 over its 100 greedy episodes "
     "(the summary), both within one standard\ndeviation of the Zoo agent's mean",
     lambda: round(float(finals(pendulum("ppo")).mean())) == -198
     and round(float(evaluations(pendulum("ppo")).mean())) == -210
     and all(abs(v - -172.225) < 104.159 for v in (finals(pendulum("ppo")).mean(),
                                                  evaluations(pendulum("ppo")).mean()))
     and {json.loads(p.read_text())["final_evaluation"]["episodes"]
          for p in (RESULTS / "Pendulum-v1" / "ppo").glob("seed_*.json")} == {100}),
    ("The 5-seed claims table\nsupports none of the report's orderings",
     lambda: [r for c, r in env_claims("Pendulum-v1").items() if "(ours)" not in c] == ["not shown"] * 3),
    # ablations
    ("With n >= 5 A2C ends higher than\n  with n = 1 (see the table), its area rises with n from 5 to 20, "
     "and with n = 20 all ten runs reach\n  475",
     lambda: all(sweep_final("a2c-n_step", n) > sweep_final("a2c-n_step", 1) + 60 for n in (5, 10, 20))
     and sweep_auc("a2c-n_step", 5) < sweep_auc("a2c-n_step", 10) < sweep_auc("a2c-n_step", 20)
     and never(n_step("a2c", 20)) == 0 and len(n_step("a2c", 20).runs) == 10),
    ("no A2C run with n >= 5 falls below a 50-episode mean of 100, while with\n  n = 1 all ten do",
     lambda: all(lowest_after(n_step("a2c", n)).min() >= 100 for n in (5, 10, 20))
     and all(lowest_after(n_step("a2c", 1)) < 100)),
    ("Its area rises with n from\n  n = 1 to n = 20, and after 0.4M steps its 50-episode mean falls below "
     "100 in 6 of its 10 runs with\n  n = 1 and in none with n = 10 or 20; but with n = 5 it ends below "
     "n = 1, and at every n it ends\n  below A2C at the same n (at n = 2 by less than a point)",
     lambda: [sweep_auc("actor_critic-n_step", n) for n in (1, 2, 5, 10, 20)]
     == sorted(sweep_auc("actor_critic-n_step", n) for n in (1, 2, 5, 10, 20))
     and int((lowest_after(n_step("actor_critic", 1)) < 100).sum()) == 6
     and all(int((lowest_after(n_step("actor_critic", n)) < 100).sum()) == 0 for n in (10, 20))
     and sweep_final("actor_critic-n_step", 5) < sweep_final("actor_critic-n_step", 1)
     and all(sweep_final("actor_critic-n_step", n) < sweep_final("a2c-n_step", n) for n in (1, 2, 5, 10, 20))
     and sweep_final("a2c-n_step", 2) - sweep_final("actor_critic-n_step", 2) < 1),
    ("*n = 2 is worse than n = 1 for A2C* (9 of its 10 runs never reach 475), and no better for AC",
     lambda: sweep_final("a2c-n_step", 2) < sweep_final("a2c-n_step", 1) - 100
     and never(n_step("a2c", 2)) == 9
     and sweep_final("actor_critic-n_step", 2) <= sweep_final("actor_critic-n_step", 1)),
    ("The area under the\n  curve and the final return rise with beta from 0.001 to 0.1; with beta = 0.1 "
     "every run reaches\n  475. But after 0.4M steps the 50-episode mean falls below 100 in at least 8 of "
     "the 10 runs of\n  every beta",
     lambda: [sweep_auc(ENTROPY, b) for b in BETAS[1:]] == sorted(sweep_auc(ENTROPY, b) for b in BETAS[1:])
     and [sweep_final(ENTROPY, b) for b in BETAS[1:]] == sorted(sweep_final(ENTROPY, b) for b in BETAS[1:])
     and never(sweep_setting(ENTROPY, "0.1")) == 0
     and min(int((lowest_after(sweep_setting(ENTROPY, b)) < 100).sum()) for b in BETAS) == 8),
    ("*The default entropy coefficient stays 0.01*, the main experiment's setting. On CartPole, by this\n"
     "  sweep, 0.1 would have been the better choice",
     lambda: max(BETAS, key=lambda b: sweep_final(ENTROPY, b)) == "0.1"
     == max(BETAS, key=lambda b: sweep_auc(ENTROPY, b))
     and configured("CartPole-v1", "a2c_entropy", "entropy_coef") == {0.01}  # the main experiment's
     and default("a2c_entropy", "entropy_coef") == 0.01),  # the sentence states the default: a setting
    ("With M = 4 or 16 episodes\n  per update, A2C with entropy ends far below M = 1, most of its runs never "
     "reach 475, and after 0.4M\n  steps the 50-episode mean still falls below 100 in all 10 runs with M = 4 "
     "and in 8 of the 10\n  with M = 16",
     lambda: all(sweep_final(EPISODES, m) < sweep_final(EPISODES, 1) - 150
                 and never(sweep_setting(EPISODES, m)) > 5 for m in (4, 16))
     and [int((lowest_after(sweep_setting(EPISODES, m)) < 100).sum()) for m in (4, 16)] == [10, 8]),
    ("after 0.4M steps the\n  50-episode mean falls below 100 in all 10 runs of A2C and of A2C with entropy "
     "with either\n  reduction, and with the mean both end lower than with the sum",
     lambda: all(int((lowest_after(sweep_setting(f"{m}-loss_reduction", r)) < 100).sum()) == 10
                 for m in ("a2c", "a2c_entropy") for r in ("sum", "mean"))
     and all(sweep_final(f"{m}-loss_reduction", "mean") < sweep_final(f"{m}-loss_reduction", "sum")
             for m in ("a2c", "a2c_entropy"))),
    ("With `--max-grad-norm 0.5`\n  (Stable-Baselines3's A2C default) A2C ends higher than without clipping, "
     "430 against 335, but\n  with no more area, and with 5 it ends and gains within 5 of no clipping; after "
     "0.4M steps the\n  50-episode mean falls below 100 in all 10 runs of each",
     lambda: [round(sweep_final(CLIPPED, c)) for c in ("0.5", "0")] == [430, 335]
     and sweep_auc(CLIPPED, "0.5") <= sweep_auc(CLIPPED, "0")
     and abs(sweep_final(CLIPPED, "5") - sweep_final(CLIPPED, "0")) < 5
     and abs(sweep_auc(CLIPPED, "5") - sweep_auc(CLIPPED, "0")) < 5
     and all(collapsed(sweep_setting(CLIPPED, c)) == 10 for c in ("0", "0.5", "5"))),
    ("With targets of 0.2 to\n  0.5 nats per step, the 50-episode mean falls below 100 after 0.4M steps in "
     "39 of the 40 runs (all\n  10 at 0.2, 0.3 and 0.4, and 9 at 0.5); with 0.6, close to the uniform "
     "policy's log 2 = 0.69, no\n  run's does, but no run reaches 475 either",
     lambda: [collapsed(sweep_setting(TARGET, t)) for t in TARGETS] == [10, 10, 10, 9, 0]
     and never(sweep_setting(TARGET, "0.6")) == 10),
    ("Of the five targets, 0.5 (the default) ends\n  highest and has the largest area",
     lambda: max(TARGETS, key=lambda t: sweep_final(TARGET, t)) == "0.5"
     == max(TARGETS, key=lambda t: sweep_auc(TARGET, t))
     and default("a2c_adaptive_entropy", "target_entropy") == 0.5),  # "(the default)": a setting
    ("The three rates end between 438 and 485, the default\n  0.01 highest; 0.1 ends lowest, though with the "
     "largest area; and in every setting at least 9 of\n  the 10 runs collapse",
     lambda: [round(sweep_final(RATE, r)) for r in RATES] == [455, 485, 438]
     and sorted(RATES, key=lambda r: sweep_final(RATE, r)) == ["0.1", "0.001", "0.01"]
     and default("a2c_adaptive_entropy", "beta_lr") == 0.01  # "the default": a setting
     and max(RATES, key=lambda r: sweep_auc(RATE, r)) == "0.1"
     and min(collapsed(sweep_setting(RATE, r)) for r in RATES) == 9),
    ("only targets that lean less on the critic remove\nthem while the runs still learn: n-step targets (A2C "
     "with n >= 5 and AC with n >= 10) and GAE(lambda)\n(A2C with every lambda from 0.9 to 1.0) keep every "
     "run above 100",
     lambda: all(collapsed(n_step("a2c", n)) == 0 for n in (5, 10, 20))
     and all(collapsed(sweep_setting(GAE, v)) == 0 for v in LAMBDAS)
     and all(collapsed(n_step("actor_critic", n)) == 0 for n in (10, 20))
     and collapsed(n_step("actor_critic", 5)) > 0 and most_collapse_elsewhere()),
    ("Of the ablations, only targets that lean less on the critic remove the collapses while the runs\n"
     "  still learn (no A2C run with n >= 5, or with GAE(lambda) at any lambda from 0.9 to 1.0, falls\n  "
     "that low)",
     lambda: all(collapsed(n_step("a2c", n)) == 0 for n in (5, 10, 20))
     and all(collapsed(sweep_setting(GAE, v)) == 0 for v in LAMBDAS) and most_collapse_elsewhere()),
    ("With every lambda from 0.9 to 1.0, no\n  run's 50-episode mean falls below 100 after 0.4M steps (the "
     "lowest: 127, at lambda = 0.9), where\n  with the one-step target all ten do",
     lambda: [collapsed(sweep_setting(GAE, v)) for v in LAMBDAS] == [0] * 4
     and round(float(min(lowest_after(sweep_setting(GAE, v)).min() for v in LAMBDAS))) == 127
     and min(LAMBDAS, key=lambda v: lowest_after(sweep_setting(GAE, v)).min()) == "0.9"
     and collapsed(n_step("a2c", 1)) == 10),
    ("The area rises with lambda, from 299 at 0.9 to 448 at 1.0,\n  against 197 with the one-step target and "
     "351 with n = 20, and with lambda >= 0.95 every run\n  reaches 475",
     lambda: [sweep_auc(GAE, v) for v in LAMBDAS] == sorted(sweep_auc(GAE, v) for v in LAMBDAS)
     and [round(sweep_auc(GAE, v)) for v in ("0.9", "1.0")] == [299, 448]
     and [round(sweep_auc("a2c-n_step", n)) for n in (1, 20)] == [197, 351]
     and [never(sweep_setting(GAE, v)) for v in LAMBDAS[1:]] == [0] * 3
     and never(sweep_setting(GAE, "0.9")) > 0),
    ("and it has the largest area of the sweep",
     lambda: max(LAMBDAS, key=lambda v: sweep_auc(GAE, v)) == "1.0"),
    # the flags the runs beyond CartPole were made with: their configurations (and reproduce's)
    ("*Acrobot-v1, 300k steps, `--lr 0.002 --n-step 5`.*",
     lambda: configured("Acrobot-v1", None, "total_steps") == {300_000}
     and configured("Acrobot-v1", None, "lr") == {0.002, default("ppo", "lr")}
     and configured("Acrobot-v1", "ppo", "lr") == {default("ppo", "lr")}
     and configured("Acrobot-v1", None, "n_step") == {5}
     and reproduce().BEYOND_CARTPOLE["Acrobot-v1"] == (300_000, {"--lr": "0.002", "--n-step": "5"})),
    ("*Pendulum-v1, 2M steps, `--gamma 0.9 --lr 0.003 --n-step 20`.*",
     lambda: configured("Pendulum-v1", None, "total_steps") == {2_000_000}
     and configured("Pendulum-v1", None, "gamma") == {0.9}
     and configured("Pendulum-v1", None, "lr") == {0.003, default("ppo", "lr")}
     and configured("Pendulum-v1", "ppo", "lr") == {default("ppo", "lr")}
     and configured("Pendulum-v1", None, "n_step") == {20}
     and reproduce().BEYOND_CARTPOLE["Pendulum-v1"]
     == (2_000_000, {"--gamma": "0.9", "--lr": "0.003", "--n-step": "20"})),
]


@pytest.mark.parametrize("text, holds", CLAIMS, ids=[c[0][:40] for c in CLAIMS])
def test_what_the_pages_say_of_the_runs(text, holds):
    assert any(text in page for page in PAGES.values()), f"no page says any longer: {text!r}"
    assert holds(), f"the runs do not say: {text!r}"


SETTINGS = [  # (what a page says, whether the code says it)
    # Not readings of the runs: each of these sentences states a setting of the code (the
    # reproduction's protocol, an initial value, a pinned package), and its check is that the code
    # has that setting still. Only sentences that state a setting are here.
    ("the 10 methods x 5 seeds x 1M steps (the report's protocol, the adaptive entropy and\nPPO: 50 runs)",
     lambda: len(reproduce().EXPERIMENTS) == 10
     and reproduce().build_parser().get_default("seeds") == 5
     and reproduce().build_parser().get_default("total_steps") == 1_000_000
     and {"a2c_adaptive_entropy", "ppo"} <= {script.__name__ for script, _ in reproduce().EXPERIMENTS}),
    ("starts at -0.5 (sigma = 0.61)",
     lambda: __import__("common").LOG_STD_INIT == -0.5
     and round(float(np.exp(__import__("common").LOG_STD_INIT)), 2) == 0.61),
    ("`box2d==2.3.10` in\n  `requirements.txt`",
     lambda: "box2d==2.3.10" in (ROOT / "requirements.txt").read_text().splitlines()),
]


@pytest.mark.parametrize("text, holds", SETTINGS, ids=[c[0][:40] for c in SETTINGS])
def test_the_settings_the_pages_state_are_the_codes(text, holds):
    """Restatements, kept only where the page's sentence states the setting (see SETTINGS)."""
    assert any(text in page for page in PAGES.values()), f"no page says any longer: {text!r}"
    assert holds(), f"the code does not say: {text!r}"


BLOCK = re.compile(r"<!-- ([\w.-]+):start -->\n(.*?)\n?<!-- \1:end -->", re.S)  # an empty block too
TIMING = ("reproduce-time", "ablations-time", "beyond-time")  # how long a command took: not of the runs


def regenerated(page: str, tmp_path: Path, monkeypatch) -> str:
    """``page`` with its blocks of the runs written anew from the committed runs, in a copy: by the
    plot_results commands reproduce.py runs when it writes results/ (its figures left out)."""
    import shutil

    import plot_results

    for figures in ("results_figures", "evidence_figures", "sweep_figures"):
        monkeypatch.setattr(plot_results, figures, lambda *args, **kwargs: [])
    # the arms' figures and blocks are drawn once their runs are committed (until then, empty)
    arms = [env_id for env_id in reproduce().ROBOT_ARM if (RESULTS / env_id).is_dir()]
    commands = {"docs/results.md": [["--results-dir", str(RESULTS)], *reproduce().ablation_plots(RESULTS)],
                "docs/beyond-cartpole.md": [reproduce().beyond_cartpole_plot(RESULTS, env_id)
                                            for env_id in [*reproduce().BEYOND_CARTPOLE, *arms]]}[page]
    copy = tmp_path / Path(page).name
    shutil.copy(ROOT / page, copy)
    for command in commands:
        assert plot_results.main([*command, "--readme", str(copy), "--out-dir", str(tmp_path / "out")]) == 0
    if page == "docs/beyond-cartpole.md":  # reproduce.py --robot-arm's tables of the arms against DQN
        from lab.analysis import arms as arm_tables

        arm_tables.write_blocks(RESULTS, copy, list(reproduce().ROBOT_ARM))
    return copy.read_text()


@pytest.mark.parametrize("page, names", [
    ("docs/results.md", ["how-to-read", "summary", "claims",
                         *(f"sweep-{reproduce().ablation_name(script, grid)}"
                           for script, grid in reproduce().ABLATIONS)]),
    ("docs/beyond-cartpole.md", ["summary-Acrobot-v1", "claims-Acrobot-v1", "summary-Pendulum-v1",
                                 "claims-Pendulum-v1", "arm-claims", "arm-ppo", "arm-cost",
                                 *(f"{kind}-{env_id}" for env_id in reproduce().ROBOT_ARM
                                   for kind in ("summary", "claims"))]),
])
def test_every_generated_table_of_the_runs_is_what_the_runs_give(page, names, tmp_path, monkeypatch):
    """Each block of the runs, written anew from the committed runs by the code that wrote it, is the
    page's: a stale table (or a changed number in one) fails here."""
    text = PAGES[page]
    assert all(text.count(f"<!-- {name}:start -->") == 1 for name in names), page
    mine, anew = dict(BLOCK.findall(text)), dict(BLOCK.findall(regenerated(page, tmp_path, monkeypatch)))
    assert set(names) <= set(mine) and set(anew) == set(mine)
    assert [name for name in mine if anew[name] != mine[name]] == []


def arm_rows() -> list[list[str]]:
    """The cells of each row of docs/beyond-cartpole.md's table of the arms against DQN."""
    block = dict(BLOCK.findall(PAGES["docs/beyond-cartpole.md"]))["arm-claims"]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in block.splitlines()[2:]]


def test_the_arms_claims_against_dqn_are_the_count_over_all_pairs_of_the_runs():
    """Each row of the arms' table, P(X > DQN) on Reacher-v5, Pusher-v5 and CartPole-v1, against the
    plain count and bootstrap of the committed runs' final returns; a row without runs has none."""
    labels = {m.label: m.folder for m in catalogue.ALGORITHMS.values()}
    rows = arm_rows()
    envs = [*reproduce().ROBOT_ARM, "CartPole-v1"]
    assert [(row[0], row[1]) for row in rows] == [
        (f"{m.label} > DQN + replay + target network", env_id)
        for m in catalogue.ALGORITHMS.values() if not m.dqn for env_id in envs]
    for claim, env_id, runs, stated, reading in rows:
        x = labels[claim.split(" > ")[0]]
        held = [RESULTS / env_id / name for name in (x, "dqn_replay_target")]
        if not all(any(folder.glob("seed_*.json")) for folder in held):
            assert (stated, reading) == ("-", "no runs"), (claim, env_id)
            continue
        mine, dqn = (finals(beyond(env_id, folder.name)) for folder in held)
        assert runs == (str(len(mine)) if len(mine) == len(dqn) else f"{len(mine)} and {len(dqn)}")
        p, low, high = (float(v) for v in stated.replace("[", "").replace("]", "").replace(",", "").split())
        assert agrees((p, low, high), mine, dqn, 2), (claim, env_id, stated, pairs_better(mine, dqn))
        assert reading == ("supported" if low > 0.5 else "contradicted" if high < 0.5 else "not shown")


def test_the_arms_hours_are_the_longest_runs_wall_seconds():
    """Each cell of the arms' table of hours, from the runs' JSONs read here: the largest
    wall_seconds of the method's folder, in hours; the row's last cell, their sum."""
    import json

    block = dict(BLOCK.findall(PAGES["docs/beyond-cartpole.md"]))["arm-cost"]
    rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in block.splitlines()[2:]]
    folders = [m.folder for m in catalogue.ALGORITHMS.values() if not m.dqn] + ["dqn_replay_target"]
    assert [row[0] for row in rows] == list(reproduce().ROBOT_ARM)
    for env_id, *cells, total in rows:
        hours = []
        for folder, cell in zip(folders, cells, strict=True):
            infos = [json.loads(p.read_text()) for p in (RESULTS / env_id / folder).glob("seed_*.json")]
            if not infos:
                assert cell == "no runs", (env_id, folder)
                continue
            hours.append(max(info["wall_seconds"] for info in infos) / 3600)
            assert cell == f"{hours[-1]:.2f} ({len(infos)} runs)", (env_id, folder, cell)
        assert total == f"{sum(hours):.1f}", (env_id, total)


def test_the_published_returns_beside_ppo_are_the_ones_the_page_cites():
    """lab.analysis.arms.PUBLISHED, which the table of PPO against published results prints, is
    the plan's table of sources: each return at its steps on the v4 arm CleanRL ran."""
    from lab.analysis import arms as arm_tables

    cited = [line for line in PAGES["docs/beyond-cartpole.md"].splitlines() if line.startswith("| [CleanRL")
             or line.startswith("| the same |")]
    for env_id, published in arm_tables.PUBLISHED.items():
        for steps, mean, std in published:
            v4 = f"| {env_id.replace('-v5', '-v4')} | {steps / 1e6:g}M"
            stated = f"| {mean:.2f} ± {std:.2f} |"
            assert any(v4 in line and stated in line for line in cited), (env_id, steps)


def test_the_timing_lines_count_the_committed_runs():
    """The timing blocks are how long a command took, which the runs do not hold; what they say of
    the runs, how many and which, they do."""
    import json

    blocks = {}
    for page in PAGES.values():
        for name in TIMING:
            if f"<!-- {name}:start -->" in page:
                assert page.count(f"<!-- {name}:start -->") == 1 and name not in blocks, name
                blocks[name] = dict(BLOCK.findall(page))[name]
    assert set(blocks) == set(TIMING)
    runs = [json.loads(p.read_text()) for p in (RESULTS / "CartPole-v1").glob("*/seed_*.json")]
    # a command that trained n of them (the others skipped as completed) trained the n that ended last
    trained, of = map(int, re.search(r"(\d+) of (\d+) runs trained now", blocks["reproduce-time"]).groups())
    last = [run["script"] for run in sorted(runs, key=lambda run: run["end_time"])[len(runs) - trained:]]
    groups = {"policy-gradient": sum(s != "dqn.py" for s in last), "DQN": last.count("dqn.py")}
    assert of == len(runs) and 0 < trained <= of
    said = {group: f"the {n} {group} run{'s were' if n > 1 else ' was'} done" in blocks["reproduce-time"]
            for group, n in groups.items()}
    assert said == {group: n > 0 for group, n in groups.items()}, (blocks["reproduce-time"], groups)
    # the committed sweeps were trained in parts, and the page says so where no line stands
    assert (f"the {len(reproduce().ABLATIONS)} sweeps trained" in blocks["ablations-time"]
            or (blocks["ablations-time"].strip() == ""
                and "no one command's time stands here" in PAGES["docs/results.md"]))
    assert f"the runs on {' and '.join(reproduce().BEYOND_CARTPOLE)} trained" in blocks["beyond-time"]
