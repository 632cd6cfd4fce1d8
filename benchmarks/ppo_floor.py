"""PPO's floor against the common way: how much of the engine's PPO is its updates, the work the
common way does too, and so how far the engine's ratio in ``benchmarks.throughput`` can go.

    python -m benchmarks.ppo_floor [--runs 10] [--steps 60000] [--reference-steps 20000] [--doc docs/speed.md]

In this process (one core, one torch thread), one after the other:
- the engine: one batch of --runs runs of ppo.py at its defaults, timed phase by phase with
  ``benchmarks.breakdown``'s timers, and the time in the products of ``lab/kernels.py`` (the
  networks' matrix products, forward and backward, wherever they run) summed apart;
- the common way (``benchmarks/reference.py``): one run of PPO of --reference-steps steps, its
  acting (environments and a forward pass of its 4 environments a step, without a graph) and its
  updates (4 epochs of 4 minibatches) timed apart.
Both make the same updates: for each step of a rollout, 4 forward and backward passes of the same
two networks. So however little the engine's acting costs, its ratio to the common way cannot
exceed the common way's time a step over the engine's updates' time a step, nor, however little
the rest of an update costs, over its products' time a step.
"""

from __future__ import annotations

from lab import kernels, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.engine.lifecycle import Lifecycle
from lab.engine.rollouts import RolloutSampler

import collections
import time

import torch

import common
import ppo
from benchmarks.breakdown import timed_run
from benchmarks.printed import Printed, printed_parser

COLLECTING = "collecting rollouts (environments, NumPy forward, noise)"
CHECKS = "checks, rows and evaluations"
UPDATES = ["losses (forward passes)", "backward", "gradient clipping", "Adam"]
PHASES = [(RolloutSampler, "collect", COLLECTING), (ppo, "losses", UPDATES[0]),
          (torch.Tensor, "backward", UPDATES[1]), (common, "clip_gradients", UPDATES[2]),
          (common.Adam, "step", UPDATES[3]), (Lifecycle, "episodes_ended", CHECKS)]
PRODUCTS = "products"
PRODUCT_LOOPS = [(kernels, "_dense", PRODUCTS), (kernels, "_accumulate", PRODUCTS)]  # layer's and product's


def engine(runs: int, steps: int) -> tuple[collections.Counter, float]:
    """Each phase's seconds, the products' among them, and the whole batch's, for ``runs`` runs of
    ``steps`` steps."""
    return timed_run(ppo, [*PHASES, *PRODUCT_LOOPS], runs, steps)


def common_way(steps: int) -> dict:
    """One run of the common way's PPO: its steps, and its seconds acting, updating and in all."""
    from benchmarks import reference

    start = time.perf_counter()
    out = reference.train("ppo", steps, 42)
    out["seconds"] = time.perf_counter() - start
    return out


def main() -> None:
    parser = printed_parser(__doc__, "ppo-floor")
    parser.add_argument("--runs", type=int, default=10, help="runs in the engine's batch")
    parser.add_argument("--steps", type=int, default=60_000, help="steps of each engine run")
    parser.add_argument("--reference-steps", type=int, default=20_000, help="steps of the common way's run")
    args = parser.parse_args()
    torch.set_num_threads(1)
    pinned = "pinned numerics" if numerics.requested() else "native numerics"
    totals, total = engine(args.runs, args.steps)
    ref = common_way(args.reference_steps)
    env_steps = args.runs * args.steps
    per_step = {"engine": total / env_steps, "updates": sum(totals[p] for p in UPDATES) / env_steps,
                "products": totals[PRODUCTS] / env_steps, "reference": ref["seconds"] / ref["steps"]}
    printed = Printed(f"{numerics.cpu_model()}, one core, {pinned}; in one process, one after the other: "
                      f"ppo.py at its defaults, one batch of {args.runs} runs x {args.steps:,} steps, and "
                      f"the common way's PPO, one run of {ref['steps']:,} steps.", "",
                      "| the engine's phase | seconds | share | us per env step |",
                      "| --- | ---: | ---: | ---: |")
    timed_phases = [(phase, totals[phase]) for _, _, phase in PHASES]
    rest = ("the rest (the rollouts' passes and GAE, minibatches, the loops)",
            total - sum(seconds for _, seconds in timed_phases))
    for name, seconds in [*timed_phases, rest, ("all", total)]:
        printed.add(f"| {name} | {seconds:.1f} | {seconds / total:.0%} | {seconds / env_steps * 1e6:.1f} |")
    us = {name: seconds * 1e6 for name, seconds in per_step.items()}
    printed.add("")
    printed.add(f"- The engine's products (lab/kernels.py, in acting, in the rollouts' passes and in the "
                f"updates' forward and backward passes): {totals[PRODUCTS]:.1f} s, {us['products']:.1f} us "
                f"per env step; its updates (the four phases from the losses to Adam, products included): "
                f"{us['updates']:.1f} us per env step.")
    acting, updating = (ref[part] / ref["steps"] * 1e6 for part in ("collect_s", "update_s"))
    printed.add(f"- The common way: {us['reference']:.1f} us per env step in all, of which acting "
                f"{acting:.1f} and updates {updating:.1f} (the rest its start).")
    steady, whole = acting + updating, us["reference"]  # the common way's time a step without, with its start
    printed.add(f"- engine / common way here: {whole / us['engine']:.1f}x with the common way's start, as "
                f"benchmarks.throughput counts it, {steady / us['engine']:.1f}x without. It cannot exceed "
                f"{steady / us['updates']:.1f}x ({whole / us['updates']:.1f}x with the start) were the "
                f"engine's acting and bookkeeping free, nor {steady / us['products']:.1f}x "
                f"({whole / us['products']:.1f}x) were its updates only their products.")
    printed.write(args.doc, "ppo-floor")


if __name__ == "__main__":
    main()
