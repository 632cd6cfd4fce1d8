"""Lockstep rounds or runs on their own: which schedule of the policy-gradient episodes is faster?

    python -m benchmarks.schedule [--runs 5] [--steps 300000] [--method a2c] [--doc docs/speed.md]

Lockstep rounds (the engine's): every run plays one episode, then one batched update serves all, so
a round lasts as long as its longest episode. Runs on their own: a run that ends its episode updates
at once and starts the next, so runs that end together share an update and the others go on.
Either way each run is exactly its own run; only the wall time differs.

The two are compared on the episodes that the committed runs really played (their lengths, the
first --steps steps of --runs seeds of --method), with the costs measured here, on this machine:
- a batched step, against the number of runs still stepping (the acting forward pass, the noise,
  CartPole's dynamics, the buffers: ``EpisodeSampler``'s loop);
- an update of k runs on episodes padded to P steps (``Episodes.of``, the script's losses, the
  backward pass, Adam), for k = 1 .. --runs and the powers of two P.
Printed: each schedule's batched steps, updates and predicted seconds.
"""

from __future__ import annotations

from lab import numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.analysis.loading import read_csv_text
from lab.analysis.readme import replace_block
from lab.cartpole import FewCartPoles
from lab.episodes import Episodes, padded_length

import importlib
import time
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import torch

import common
from benchmarks.printed import printed_parser


def step_cost(runs: int, repeats: int = 3000) -> np.ndarray:
    """Seconds of one batched step with 1 .. ``runs`` runs stepping, ``(runs,)``."""
    policy = common.policy_network(4, gym.spaces.Discrete(2), 128,
                                   [torch.Generator().manual_seed(k) for k in range(runs)])
    poles = FewCartPoles(gym.make("CartPole-v1"), runs)
    x, noise = np.zeros((runs, 4), dtype=np.float32), np.zeros((runs, 128, 2), dtype=np.float32)
    buffers = np.zeros((runs, 501, 4), dtype=np.float32), np.zeros((runs, 500), dtype=np.int64)
    costs = []
    for active in range(1, runs + 1):
        stepping = list(range(active))
        start = time.perf_counter()
        for t in range(repeats):
            for k in stepping:
                poles.states[k], poles.steps[k] = [0.0, 0.0, 0.01, 0.0], 0  # never ends
            scores = policy.outputs(x)
            scores += noise[:, t % 128]
            actions = scores.argmax(1)
            x, _, _ = poles.step(actions, stepping)
            buffers[0][:, t % 500 + 1], buffers[1][:, t % 500] = x, actions
        costs.append((time.perf_counter() - start) / repeats)
    return np.array(costs)


def update_cost(script, runs: int, lengths: list[int], repeats: int = 30) -> np.ndarray:
    """Seconds of one update of k = 1 .. ``runs`` runs on episodes padded to each of ``lengths``,
    ``(runs, len(lengths))``."""
    rng = np.random.default_rng(0)
    init = [torch.Generator().manual_seed(k) for k in range(runs)]
    nets = [common.policy_network(4, gym.spaces.Discrete(2), 128, init)]
    if script.__name__ != "reinforce":
        nets.append(common.value_network(4, 128, init))
    optimizer = common.Adam([p for net in nets for p in net.parameters()], lr=np.full(runs, 5e-4))
    costs = np.zeros((runs, len(lengths)))
    for k in range(1, runs + 1):
        for j, P in enumerate(lengths):
            T = P // 2 + 1  # an episode that pads to P
            data = [(rng.normal(size=(T + 1, 4)).astype(np.float32), rng.integers(0, 2, size=T),
                     np.ones(T, np.float32), True)] * k
            args = SimpleNamespace(gamma=np.full(k, 0.99), n_step=np.ones(k, dtype=np.int64),
                                   entropy_coef=np.full(k, 0.01), gae_lambda=np.full(k, None))
            start = time.perf_counter()
            for _ in range(repeats):
                episodes = Episodes.of(list(range(k)), runs, *map(list, zip(*data, strict=True)), args)
                out = script.losses(*nets, episodes)
                optimizer.zero_grad()
                (out[0] if len(out) == 2 else out[0] + out[1]).sum().backward()
                optimizer.step(list(range(k)))
            costs[k - 1, j] = (time.perf_counter() - start) / repeats
    return costs


def episode_lengths(results: Path, method: str, seeds: range, steps: int) -> list[list[int]]:
    """Each seed's episode lengths over its first ``steps`` steps, from its committed CSV."""
    lengths = []
    for seed in seeds:
        rows = read_csv_text(results / "CartPole-v1" / method / f"seed_{seed}.csv.gz").splitlines()[1:]
        played = [int(row.split(",")[3]) for row in rows]
        lengths.append(played[: int(np.searchsorted(np.cumsum(played), steps)) + 1])
    return lengths


def lockstep(lengths: list[list[int]], step: np.ndarray, update) -> tuple[int, int, float]:
    """Batched steps, updates and seconds of rounds: every run one episode, then one update."""
    steps = updates = 0
    seconds = 0.0
    for r in range(max(map(len, lengths))):
        played = [run[r] for run in lengths if r < len(run)]
        for t in range(max(played)):
            seconds += step[sum(length > t for length in played) - 1]
        steps, updates = steps + max(played), updates + 1
        seconds += update(len(played), max(played))
    return steps, updates, seconds


def on_their_own(lengths: list[list[int]], step: np.ndarray, update) -> tuple[int, int, float]:
    """The same, each run starting its next episode once its own update is done: the runs whose
    episodes end at the same step share one update."""
    episode, left = [0] * len(lengths), [run[0] for run in lengths]
    steps = updates = 0
    seconds = 0.0
    while any(e < len(run) for e, run in zip(episode, lengths, strict=True)):
        stepping = [k for k in range(len(lengths)) if episode[k] < len(lengths[k])]
        steps += 1
        seconds += step[len(stepping) - 1]
        ended = []
        for k in stepping:
            left[k] -= 1
            if left[k] == 0:
                ended.append(k)
        if ended:
            updates += 1
            seconds += update(len(ended), max(lengths[k][episode[k]] for k in ended))
        for k in ended:
            episode[k] += 1
            left[k] = lengths[k][episode[k]] if episode[k] < len(lengths[k]) else 0
    return steps, updates, seconds


def main() -> None:
    parser = printed_parser(__doc__, "schedule-<runs>")
    parser.add_argument("--runs", type=int, default=5, help="runs in the batch (seeds 42 on)")
    parser.add_argument("--steps", type=int, default=300_000, help="steps of each run to replay")
    parser.add_argument("--method", default="a2c",
                        choices=["reinforce", "actor_critic", "a2c", "a2c_entropy"])
    parser.add_argument("--results-dir", type=Path, default=Path("results"), help="the committed runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    lengths = episode_lengths(args.results_dir, args.method, range(42, 42 + args.runs), args.steps)
    pads = [padded_length(T) for T in (16, 32, 64, 128, 256, 512)]
    step = step_cost(args.runs)
    updates = update_cost(importlib.import_module(args.method), args.runs, pads)

    def update(k: int, longest: int) -> float:
        return float(updates[k - 1, pads.index(padded_length(longest))])

    played = sum(map(sum, lengths))
    lines = [f"{numerics.cpu_model()}; {args.method}, {args.runs} runs x their first {args.steps:,} steps as "
             f"committed ({played:,} steps). A batched step: {step[-1] * 1e6:.1f} us with all {args.runs} "
             f"runs stepping, {step[0] * 1e6:.1f} us with one; an update of all: {updates[-1, 2] * 1e3:.2f} "
             f"ms (episodes padded to 64), of one: {updates[0, 2] * 1e3:.2f} ms.", "",
             "| schedule | batched steps | updates | predicted seconds | us per env step |",
             "| --- | ---: | ---: | ---: | ---: |"]
    for name, schedule in (("lockstep rounds", lockstep), ("runs on their own", on_their_own)):
        steps, count, seconds = schedule(lengths, step, update)
        lines.append(f"| {name} | {steps:,} | {count:,} | {seconds:.1f} | {seconds / played * 1e6:.2f} |")
    print("\n".join(lines))
    if args.doc is not None:
        replace_block(args.doc, f"schedule-{args.runs}", "\n".join(lines))


if __name__ == "__main__":
    main()
