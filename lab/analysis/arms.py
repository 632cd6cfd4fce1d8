"""The tables of the experiment on MuJoCo's arms (docs/beyond-cartpole.md): the report's closing
claim, each policy-gradient method against DQN on each arm beside the same pair on CartPole-v1, and
PPO's returns on the arms beside CartPole's peer's published ones (CleanRL's)."""

from __future__ import annotations

from lab.analysis import statistics as reliable_statistics
from lab.analysis.catalogue import ALGORITHMS, method_label
from lab.analysis.claims import MIN_RUNS, TOO_FEW
from lab.analysis.loading import AlgorithmRuns, load_algorithm
from lab.analysis.metrics import FINAL_EPISODES, final_returns
from lab.analysis.readme import replace_block
from lab.analysis.tables import fmt_ci

from dataclasses import dataclass
from pathlib import Path

import numpy as np

DQN = "dqn_replay_target"  # the variant dqn.py runs at its defaults, on the arms on its grid
POLICY_GRADIENT = tuple(m.folder for m in ALGORITHMS.values() if not m.dqn)
BESIDE = "CartPole-v1"  # the report's environment: its two actions, where DQN is "like A2C"
NO_RUNS = "no runs"
CLAIMS_BLOCK, PPO_BLOCK, COST_BLOCK = "arm-claims", "arm-ppo", "arm-cost"
# CleanRL's published PPO returns on the arms (ppo_continuous_action.py, on the v4 arms, whose
# rewards have the v5 terms and weights): mean and std over seeds of its training episodes'
# returns, at steps; the sources are the plan's table of docs/beyond-cartpole.md
PUBLISHED = {
    "Reacher-v5": [(8_000_000, -4.65, 0.96)],
    "Pusher-v5": [(1_000_000, -40.38, 7.15), (8_000_000, -30.35, 6.43)],
}


@dataclass
class ArmClaim:
    """One policy-gradient method X against DQN (Y) on one environment."""

    env_id: str
    x: str  # the method folder of X
    runs: tuple[int, int]  # runs of X and of DQN (0: none there)
    estimate: tuple[float, float, float]  # P(X > DQN), CI low, CI high (NaN: no runs)
    reading: str  # supported / not shown / contradicted, TOO_FEW or NO_RUNS


def runs_of(results_dir: Path, env_id: str, method: str) -> AlgorithmRuns | None:
    """The runs of ``method`` at its defaults in ``<results_dir>/<env_id>/<method>``; None if none."""
    folder = results_dir / env_id / method
    if not any(folder.glob("seed_*.json")):
        return None
    found = load_algorithm(folder)
    return found if found.runs and found.identity.at_defaults else None


def against_dqn(results_dir: Path, arms: list[str], reps: int = reliable_statistics.REPS) -> list[ArmClaim]:
    """Each policy-gradient method against DQN, P(X > Y) of their final returns over all their
    runs, on each of ``arms`` and on CartPole-v1; by method, then by environment. Runs of two
    lengths are not compared (their reading: NO_RUNS)."""
    claims = []
    for x in POLICY_GRADIENT:
        for env_id in [*arms, BESIDE]:
            mine, dqn = runs_of(results_dir, env_id, x), runs_of(results_dir, env_id, DQN)
            if mine is None or dqn is None or mine.runs[0].total_steps != dqn.runs[0].total_steps:
                runs = (len(mine.runs) if mine else 0, len(dqn.runs) if dqn else 0)
                claims.append(ArmClaim(env_id, x, runs, (np.nan,) * 3, NO_RUNS))
                continue
            xs, ys = final_returns(mine), final_returns(dqn)
            estimate = reliable_statistics.probability_of_improvement(xs, ys, reps=reps)
            reading = (TOO_FEW if min(len(xs), len(ys)) < MIN_RUNS
                       else reliable_statistics.verdict(True, estimate))
            claims.append(ArmClaim(env_id, x, (len(xs), len(ys)), estimate, reading))
    return claims


def claims_table(claims: list[ArmClaim]) -> str:
    """The Markdown table of ``against_dqn``: a row per method and environment."""
    lines = ["| claim | environment | runs each | P(X > Y) [95% CI] | reading |", "|" + " --- |" * 5]
    for c in claims:
        runs = str(c.runs[0]) if c.runs[0] == c.runs[1] else f"{c.runs[0]} and {c.runs[1]}"
        lines.append(f"| {method_label(c.x)} > {method_label(DQN)} | {c.env_id} | {runs} | "
                     f"{fmt_ci(c.estimate, 2)} | {c.reading} |")
    return "\n".join(lines)


def mean_std(values: np.ndarray) -> str:
    """``mean ± std`` over seeds (NumPy's std, ddof 0), or ``-`` for none."""
    return f"{np.mean(values):.2f} ± {np.std(values):.2f}" if len(values) else "-"


def ppo_table(results_dir: Path, arms: list[str]) -> str:
    """PPO's returns on each arm at its runs' steps: its training episodes' (the sampling policy's:
    each run's last 100, as the final return) and its final greedy evaluation's, mean ± std over
    seeds, beside CleanRL's published ones (``PUBLISHED``)."""
    lines = [f"| environment | steps | PPO here (seeds): training episodes, the last "
             f"{FINAL_EPISODES} of each run | "
             "PPO here: final greedy evaluation (the mean action) | CleanRL's PPO: training episodes |",
             "| --- | ---: | ---: | ---: | ---: |"]
    for env_id in arms:
        ppo = runs_of(results_dir, env_id, "ppo")
        steps = ppo.runs[0].total_steps if ppo else None
        published = "; ".join(f"{ret:.2f} ± {std:.2f} at {at / 1e6:g}M" for at, ret, std in PUBLISHED[env_id])
        if ppo is None:
            lines.append(f"| {env_id} | - | {NO_RUNS} | {NO_RUNS} | {published} |")
            continue
        evaluated = [r.final_evaluation for r in ppo.runs if r.final_evaluation is not None]
        episodes = sorted({r.config.get("final_eval_episodes") for r in ppo.runs}, key=str)
        lines.append(f"| {env_id} | {steps:,} | {mean_std(final_returns(ppo))} ({len(ppo.runs)}) | "
                     f"{mean_std(np.array(evaluated))} ({len(evaluated)}, "
                     f"{'/'.join(map(str, episodes))} episodes each) | {published} |")
    return "\n".join(lines)


def training_hours(results_dir: Path, env_id: str, method: str) -> tuple[int, float] | None:
    """The runs of ``method`` on ``env_id`` and the hours they trained: the longest run's
    ``wall_seconds`` (its JSON's; the time between an interruption and its resume left out). A
    method's runs train together, in one batch on one core, unless the planner splits them across
    the workers; so these are about a core's hours. None without runs."""
    found = runs_of(results_dir, env_id, method)
    if found is None:
        return None
    return len(found.runs), max(r.wall_seconds for r in found.runs) / 3600


def cost_table(results_dir: Path, arms: list[str]) -> str:
    """The hours each method's runs trained on each arm (``training_hours``: the longest run's), and
    each arm's sum."""
    methods = [*POLICY_GRADIENT, DQN]
    lines = ["| environment | " + " | ".join(method_label(m) for m in methods) + " | sum |",
             "| --- |" + " ---: |" * (len(methods) + 1)]
    for env_id in arms:
        cells, total = [], 0.0
        for method in methods:
            trained = training_hours(results_dir, env_id, method)
            cells.append(NO_RUNS if trained is None else f"{trained[1]:.2f} ({trained[0]} runs)")
            total += 0.0 if trained is None else trained[1]
        lines.append(f"| {env_id} | " + " | ".join(cells) + f" | {total:.1f} |")
    return "\n".join(lines)


def write_blocks(results_dir: Path, page: Path, arms: list[str],
                 reps: int = reliable_statistics.REPS) -> None:
    """Put the tables into ``page``'s CLAIMS_BLOCK, PPO_BLOCK and COST_BLOCK."""
    replace_block(page, CLAIMS_BLOCK, claims_table(against_dqn(results_dir, arms, reps)))
    replace_block(page, PPO_BLOCK, ppo_table(results_dir, arms))
    replace_block(page, COST_BLOCK, cost_table(results_dir, arms))

