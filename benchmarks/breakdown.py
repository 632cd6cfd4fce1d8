"""Where the time goes: one batch of runs of A2C and one of DQN (or of PPO), timed phase by phase.

    python -m benchmarks.breakdown [--runs 5] [--a2c-steps 300000] [--dqn-steps 200000] [--doc docs/speed.md]
    python -m benchmarks.breakdown --env-id Reacher-v5 --algorithms a2c ppo --a2c-steps 50000 \
        --ppo-steps 50000 --doc docs/speed.md

Each batch trains in this process (one core, one torch thread) with the engine's own code; timers
wrap the engine's and the script's phases. Printed per algorithm: seconds and share of each phase,
and its cost per environment step in microseconds; and, for scale, what one step of gymnasium's
CartPole-v1 costs alone. On another environment than CartPole (``--env-id``, A2C and PPO; no
evaluations, which would step environments outside the phases), collecting episodes (PPO's
rollouts) is split three ways: the environments' own step and reset (for MuJoCo's arms, its
physics, ``mj_step`` through ``do_simulation``, apart from the rest of gymnasium's step and reset:
reward, observation, wrappers) and the engine's share around it (the NumPy forward pass, the noise,
the episodes' bookkeeping).
"""

from __future__ import annotations

from lab import engine, launch, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.engine.lifecycle import Lifecycle
from lab.engine.rollouts import RolloutSampler
from lab.engine.sampler import EpisodeSampler
from lab.engine.stepper import StepDriver
from lab.envs import EnvPool

import collections
import contextlib
import io
import tempfile
import time

import gymnasium as gym
import torch

import a2c
import common
import dqn
import ppo
from benchmarks.printed import printed_parser


def timed(owner, name: str, phase: str, totals: collections.Counter) -> None:
    """Wrap ``owner.name`` so that its time adds to ``totals[phase]``."""
    original = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[phase] += time.perf_counter() - start

    setattr(owner, name, wrapper)


PHASES = {
    "a2c": [(EpisodeSampler, "collect", "collecting episodes (environments, NumPy forward, noise)"),
            (a2c, "losses", "losses (forward passes, targets)"),
            (torch.Tensor, "backward", "backward"),
            (common.Adam, "step", "Adam"),
            (Lifecycle, "episodes_ended", "checks and rows")],
    "dqn": [(StepDriver, "step", "environment steps"),
            (common.StackedMLP, "outputs", "acting: NumPy forward"),
            (dqn.ReplayBuffer, "add", "replay: storing"),
            (dqn.ReplayBuffer, "sample", "replay: sampling"),
            (dqn, "q_loss", "TD loss (forward passes)"),
            (torch.Tensor, "backward", "backward"),
            (common.Adam, "step", "Adam"),
            (engine.Runs, "next_episodes", "episode ends: checks, rows, resets")],
    "ppo": [(RolloutSampler, "collect", "collecting rollouts (environments, NumPy forward, noise)"),
            (common, "rollout_gae", "GAE(lambda) over the rollout"),
            (ppo, "losses", "losses (forward passes of the minibatches)"),
            (torch.Tensor, "backward", "backward"),
            (common, "clip_gradients", "gradient clipping"),
            (common.Adam, "step", "Adam"),
            (Lifecycle, "episodes_ended", "checks and rows")],
}
REST = {"ppo": "the rest (the rollout's values and log-probabilities, its minibatches, the loops)"}
STEPS = {"a2c": 300_000, "dqn": 200_000, "ppo": 200_000}  # each run's, by default


ENV_STEP, PHYSICS = "environments' step", "MuJoCo's physics"


def env_timers(env_id: str) -> list[tuple[object, str, str]]:
    """The timers inside A2C's and PPO's collecting on ``env_id``: its environments' step and reset,
    and for MuJoCo's environments the physics within them."""
    timers = [(EnvPool, "step", ENV_STEP), (EnvPool, "reset", ENV_STEP)]
    if "mujoco" in gym.spec(env_id).entry_point:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

        timers.append((MujocoEnv, "do_simulation", PHYSICS))
    return timers


def split_collecting(phases: list[tuple[str, float]], totals: collections.Counter,
                     mujoco: bool) -> list[tuple[str, float]]:
    """A2C's or PPO's phases with collecting (the first) split into its environments' share and the
    engine's (the timers nest: the physics within the environments' step within collecting)."""
    collecting = phases[0][0]
    physics = totals[PHYSICS] if mujoco else 0.0
    inside = ([("collecting: MuJoCo's physics (mj_step, through do_simulation)", physics),
               ("collecting: the rest of gymnasium's step and reset (reward, observation, wrappers)",
                totals[ENV_STEP] - physics)] if mujoco else
              [("collecting: the environments' step and reset", totals[ENV_STEP])])
    engine_share = ("collecting: the engine's (NumPy forward, noise, the episodes' bookkeeping)",
                    totals[collecting] - totals[ENV_STEP])
    return [*inside, engine_share, *phases[1:]]


def timed_run(module, timers: list[tuple[object, str, str]], runs: int, steps: int,
              flags: tuple[str, ...] = ()) -> tuple[collections.Counter, float]:
    """Train ``runs`` runs of ``steps`` steps of ``module``'s script (and its ``flags``) in this
    process, one worker, with each ``(owner, name, phase)`` of ``timers`` timed: each phase's
    seconds, and the whole batch's."""
    totals: collections.Counter = collections.Counter()
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in timers]
    for owner, name, phase in timers:
        timed(owner, name, phase, totals)
    try:
        with tempfile.TemporaryDirectory() as results, contextlib.redirect_stdout(io.StringIO()):
            argv = ["--total-steps", str(steps), "--runs", str(runs), "--workers", "1", "--quiet",
                    "--results-dir", results, *flags]
            start = time.perf_counter()
            status = launch.run(module.train, module.parser(), argv)
            total = time.perf_counter() - start
        assert status == 0
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)
    return totals, total


def breakdown(algorithm: str, runs: int, steps: int,
              env_id: str = "CartPole-v1") -> tuple[list[tuple[str, float]], float, int]:
    other_env = env_id != "CartPole-v1"
    nested = env_timers(env_id) if other_env else []
    flags = ("--env-id", env_id, "--eval-every", "0", "--final-eval-episodes", "0") if other_env else ()
    module = {"a2c": a2c, "dqn": dqn, "ppo": ppo}[algorithm]
    totals, total = timed_run(module, [*PHASES[algorithm], *nested], runs, steps, flags)
    phases = [(phase, totals[phase]) for _, _, phase in PHASES[algorithm]]
    rest = (REST.get(algorithm, "the rest (the loops, bookkeeping)"),
            total - sum(seconds for _, seconds in phases))
    if other_env:
        phases = split_collecting(phases, totals, any(phase == PHYSICS for _, _, phase in nested))
    return [*phases, rest], total, runs * steps


def env_step_cost(steps: int = 100_000) -> float:
    """Seconds per step of gymnasium's CartPole-v1 (gym.make, its wrappers) alone, alternate actions."""
    import gymnasium as gym

    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(i & 1)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = printed_parser(__doc__, "breakdown-<where><runs>")
    parser.add_argument("--runs", type=int, default=5, help="runs in each batch")
    parser.add_argument("--a2c-steps", type=int, default=STEPS["a2c"], help="steps of each A2C run")
    parser.add_argument("--dqn-steps", type=int, default=STEPS["dqn"], help="steps of each DQN run")
    parser.add_argument("--ppo-steps", type=int, default=STEPS["ppo"], help="steps of each PPO run")
    parser.add_argument("--algorithms", nargs="+", choices=list(PHASES), default=["a2c", "dqn"])
    parser.add_argument("--env-id", default="CartPole-v1",
                        help="environment of the runs (another than CartPole-v1: A2C and PPO only)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    pinned = "pinned numerics" if numerics.requested() else "native numerics"
    if args.env_id != "CartPole-v1" and "dqn" in args.algorithms:
        parser.error("argument --env-id: another environment than CartPole-v1 is for --algorithms a2c ppo")
    lines = [f"{numerics.cpu_model()}, one core, {pinned}; one batch of {args.runs} runs per algorithm. "
             f"For scale: gymnasium's CartPole-v1 step alone takes {env_step_cost() * 1e6:.1f} us.", ""]
    for algorithm, steps in (("a2c", args.a2c_steps), ("dqn", args.dqn_steps), ("ppo", args.ppo_steps)):
        if algorithm not in args.algorithms:
            continue
        phases, total, env_steps = breakdown(algorithm, args.runs, steps, args.env_id)
        on = "" if args.env_id == "CartPole-v1" else f" on {args.env_id}, no evaluations"
        lines += [f"{algorithm}{on}, {args.runs} runs x {steps:,} steps: {total:.1f} s, "
                  f"{env_steps / total:,.0f} steps/s", "",
                  "| phase | seconds | share | us per env step |", "| --- | ---: | ---: | ---: |"]
        lines += [f"| {name} | {seconds:.1f} | {seconds / total:.0%} | {seconds / env_steps * 1e6:.1f} |"
                  for name, seconds in phases]
        lines.append("")
        print("\n".join(lines[-len(phases) - 5:]), flush=True)
    if args.doc is not None:
        from lab.analysis.readme import replace_block

        where = "" if args.env_id == "CartPole-v1" else f"{args.env_id}-"
        replace_block(args.doc, f"breakdown-{where}{args.runs}", "\n".join(lines))


if __name__ == "__main__":
    main()
