"""What evaluation costs training: the same batch of runs with the default evaluation flags and
with evaluation off, alternately in this process, several times; prints the time ratio.

    python -m benchmarks.evaluation_cost --doc docs/speed.md   # A2C and DQN, 5 runs x 300k steps
    python -m benchmarks.evaluation_cost --scripts a2c --steps 1000000 --repeats 3
"""

from lab import engine, numerics  # first: importing lab pins torch's and NumPy's code paths

import importlib
import statistics
import tempfile
import time

from benchmarks.printed import Printed, printed_parser


def seconds(script: str, steps: int, runs: int, evaluate: bool) -> float:
    module = importlib.import_module(script)
    parser = module.parser()
    off = [] if evaluate else ["--eval-every", "0", "--final-eval-episodes", "0"]
    with tempfile.TemporaryDirectory() as tmp:
        args = parser.parse_args(["--total-steps", str(steps), "--runs", str(runs), "--results-dir", tmp,
                                  "--quiet", *off])
        started = time.perf_counter()
        ended = engine.execute(parser.jobs(module.train, args), lambda: False, lambda steps, returns: None)
        took = time.perf_counter() - started
    assert all(status == "completed" for status, _ in ended), ended
    return took


def main() -> None:
    parser = printed_parser(__doc__, "evaluation-cost")
    parser.add_argument("--scripts", nargs="+", default=["a2c", "dqn"])
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    printed = Printed(f"{numerics.cpu_model()}, {args.runs} runs x {args.steps:,} steps in one process, the "
                      f"median of {args.repeats} alternating repeats, evaluation at the defaults (every "
                      "50,000 steps 10 episodes, 100 at the end) against none:", "")
    for script in args.scripts:
        with_eval, without = [], []
        for _ in range(args.repeats):
            without.append(seconds(script, args.steps, args.runs, evaluate=False))
            with_eval.append(seconds(script, args.steps, args.runs, evaluate=True))
        ratio = statistics.median(with_eval) / statistics.median(without)
        printed.add(f"- {script}: {statistics.median(without):.1f} s without, "
                    f"{statistics.median(with_eval):.1f} s with evaluation: {ratio:.3f}x")
    printed.write(args.doc, "evaluation-cost")


if __name__ == "__main__":
    main()
