"""What a DQN step costs against its number of actions: the per-action term of dqn.work_per_step.

    python -m benchmarks.dqn_actions [--steps 8000] [--repeats 3] [--doc docs/speed.md]

One DQN run at a time in this process (one core, one torch thread), with replay and a target
network at their defaults, learning from its 500th step, no evaluations, on grids of actions of
MuJoCo's arms (``--action-bins``: Reacher-v5's 3^2 and 5^2, Pusher-v5's 2^7 and 3^7) and on
CartPole-v1's 2; then A2C on Reacher-v5, the policy-gradient step of an arm. A line through the DQN
runs' microseconds a step, t = a + b n, gives what each action adds to a step (the Q-network's output
layer in acting, in each minibatch's forward passes of s and s', in their backward pass and Adam):
b, and b over A2C's step on Reacher-v5, the share of a policy-gradient step an action costs
(``dqn.WORK_PER_ACTION`` is that of docs/speed.md's run). That is a ratio of two times of one
invocation, so it carries over better than the times. Each run is timed --repeats times, the runs
taking turns, and its least time kept: the one least slowed by whatever else the machine runs.
"""

from __future__ import annotations

from lab import launch, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.analysis.readme import replace_block

import tempfile
import time

import numpy as np
import torch

import a2c
import dqn
from benchmarks.printed import printed_parser

GRIDS = [("CartPole-v1", None, 2), ("Reacher-v5", 3, 9), ("Reacher-v5", 5, 25), ("Pusher-v5", 2, 128),
         ("Pusher-v5", 3, 2187)]  # (environment, --action-bins, actions)


def us_per_step(module, flags: list[str], steps: int) -> float:
    """Microseconds a step of one run of ``module`` with ``flags``, start and end included."""
    with tempfile.TemporaryDirectory() as results:
        start = time.perf_counter()
        status = launch.run(module.train, module.parser(), [
            "--total-steps", str(steps), "--runs", "1", "--workers", "1", "--quiet", "--results-dir", results,
            "--eval-every", "0", "--final-eval-episodes", "0", *flags])
        assert status == 0
        return (time.perf_counter() - start) / steps * 1e6


def main() -> None:
    parser = printed_parser(__doc__, "dqn-actions")
    parser.add_argument("--steps", type=int, default=8000, help="steps of each run")
    parser.add_argument("--repeats", type=int, default=3, help="times each run is timed (the least kept)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    lines = [f"{numerics.cpu_model()}, one core; one run at a time, {args.steps:,} steps each, learning "
             f"from step 500, no evaluations; the least of {args.repeats} times.", "",
             "| run | actions | us per step |", "| --- | ---: | ---: |"]
    runs = [(dqn, ["--env-id", env_id, "--learning-starts", "500",
                   *([] if bins is None else ["--action-bins", str(bins)])]) for env_id, bins, _ in GRIDS]
    runs.append((a2c, ["--env-id", "Reacher-v5"]))
    times = np.full((args.repeats, len(runs)), np.inf)
    for repeat in range(args.repeats):
        for i, (module, flags) in enumerate(runs):
            times[repeat, i] = us_per_step(module, flags, args.steps)
        print(f"round {repeat + 1}: " + ", ".join(f"{t:.0f}" for t in times[repeat]), flush=True)
    *steps, reference = times.min(axis=0)
    actions = [count for _, _, count in GRIDS]
    for (env_id, bins, count), cost in zip(GRIDS, steps, strict=True):
        lines.append(f"| DQN on {env_id}{'' if bins is None else f', --action-bins {bins}'} | {count:,} | "
                     f"{cost:.0f} |")
    lines.append(f"| A2C on Reacher-v5, for scale | | {reference:.0f} |")
    slope, intercept = np.polyfit(actions, steps, 1)
    lines += ["", f"The line through the DQN runs: {intercept:.0f} us + {slope:.3f} us an action; an "
              f"action costs {slope / reference:.4f} of A2C's step on Reacher-v5."]
    print("\n".join(lines))
    if args.doc is not None:
        replace_block(args.doc, "dqn-actions", "\n".join(lines))


if __name__ == "__main__":
    main()
