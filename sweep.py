"""Hyperparameter sweeps: a grid of settings x seeded runs of one algorithm, here or on a Ray cluster.

    python sweep.py a2c --grid n_step=1,5 --runs 2 --total-steps 20000   # a quick try: 2 settings x 2 seeds
    python sweep.py a2c_entropy --grid entropy_coef=0,0.001,0.01,0.05,0.1 --runs 5 --total-steps 300000
    python sweep.py a2c --grid n_step=1,5 --grid lr=1e-3,5e-4         # 2 x 2 settings x 5 seeds
    python sweep.py dqn --grid replay=true,false --no-target-network  # switches take true/false
    python sweep.py actor_critic --grid n_step=1,2,5,10,20 --ray auto  # on a running Ray cluster
    python plot_results.py --sweep runs/sweeps/a2c-total_steps=20000-n_step   # the quick try, drawn

--grid NAME=V1,V2,... takes any hyperparameter flag of the script, and several --grid form a
product. Flags that sweep.py does not know go to the script as they are, for every setting. The
algorithms are the scripts beside sweep.py that define train() and parser().

Each (setting, seed) is an ordinary run of the script, written to
<results-dir>/sweeps/<name>/<env-id>/<setting>/seed_<seed>.{csv,json}: <name> is the script's
folder name for the fixed flags (the script, then the flags that differ from its defaults), then
the swept flags (a2c-n_step, a2c-total_steps=20000-n_step); <setting> names the swept values
(n_step=5). So the usual rules hold:
completed runs are skipped, interrupted ones resume when the same command runs again, and nothing is
overwritten without --force. <results-dir>/sweeps/<name>/sweep.json records the grid for
`plot_results.py --sweep`.

The runs train in batches (settings whose networks have the same shapes, together), in --workers
processes. With --ray, each batch is a Ray task of one CPU; its runs' files come back to this machine
and are written here as the task ends. --ray local starts Ray on this machine (--workers CPUs). --ray auto or
--ray ADDRESS joins a running cluster: run `ray start --head` on one machine and
`ray start --address=HEAD_IP:6379` on the others, each with this project's requirements installed.
Ray is optional: pip install -r requirements-ray.txt. See docs/ray.md.
"""

from __future__ import annotations

from lab import cli, launch, sweep_grid  # first: importing lab pins torch's and NumPy's code paths
from lab.files.writing import write_json
from lab.naming import Identity, setting_name
from lab.planning import Job
from lab.running.ray_runner import RAY_MISSING, RayError, RayRunner
from lab.scripts import algorithm_scripts
from lab.wording import command

import argparse
import importlib
import sys
from pathlib import Path

LAYOUT = ("root of the sweeps: <results-dir>/sweeps/<name>/<env-id>/<setting>/seed_<seed>.csv and its "
          ".json, and <results-dir>/sweeps/<name>/sweep.json (the grid)")


def build_parser() -> cli.ArgumentParser:
    """The command line of sweep.py."""
    parser = cli.ArgumentParser(prog="sweep.py", description=__doc__)
    parser.add_argument("algorithm", choices=algorithm_scripts(Path(__file__).resolve().parent),
                        help="the algorithm script to sweep")
    parser.add_argument("--grid", action="append", required=True, metavar="NAME=V1,V2,...",
                        help="a hyperparameter flag of the script and its values (repeatable)")
    parser.add_argument("--name", default=None,
                        help="the sweep's folder under <results-dir>/sweeps "
                             "(default: the script's folder name for the other flags, then the swept "
                             "flags: a2c-n_step, a2c-total_steps=20000-n_step)")
    parser.add_argument("--ray", default=None, metavar="local|auto|ADDRESS",
                        help="run on Ray: a local instance, the cluster this machine belongs to, "
                             "or the cluster at ADDRESS")
    cli.add_run_flags(parser, layout=LAYOUT)
    return parser


def build_jobs(args: argparse.Namespace, fixed: list[str],
               parser: cli.ArgumentParser) -> tuple[list[Job], Path, dict]:
    """The runs of the sweep, its folder and its description (sweep.json)."""
    script = importlib.import_module(args.algorithm)
    script_parser = script.parser()
    script_parser.error = parser.error  # its flags are sweep.py's command line: sweep.py: error: ...
    axes = sweep_grid.parse_grid(args.grid, args.algorithm, script_parser, fixed, parser.error)
    base = script_parser.parse_args(fixed)
    env_swept = any(a.dest in ("env_id", "action_bins") for a in axes)  # checked setting by setting
    if not env_swept:
        cli.check_env_id(script_parser, base.env_id, getattr(base, "action_bins", None))
    # named as the fixed flags would name the script's runs, then the swept flags: a2c-n_step
    name = args.name or "-".join([script_parser.folder_name(base), *(a.dest for a in axes)])
    if "/" in name or name in (".", ".."):
        parser.error(f"argument --name: {name!r} is not a folder name")
    sweep_dir = args.results_dir / "sweeps" / name
    run_flags = ["--results-dir", str(sweep_dir), "--checkpoint-every", str(args.checkpoint_every),
                 *(["--gzip"] if args.gzip else []), *(["--tensorboard"] if args.tensorboard else [])]
    jobs = []
    for pairs, flags in sweep_grid.settings(axes):
        def error(message: str, setting: str = setting_name(pairs)) -> None:  # a value the flag refuses
            parser.error(f"argument --grid: {setting}: {message}")

        script_parser.error = error
        setting_args = script_parser.parse_args([*fixed, *flags, *run_flags])
        if env_swept:  # its environment, or DQN's grid of its actions
            cli.check_env_id(script_parser, setting_args.env_id, getattr(setting_args, "action_bins", None))
        identity = Identity(script_parser.results_name(setting_args), pairs, setting=True)
        jobs += script_parser.jobs(script.train, setting_args, identity=identity)
    script_parser.error = parser.error
    description = {"algorithm": args.algorithm, "results_name": script_parser.results_name(base),
                   "variant": script_parser.identity(base).record(),  # what the fixed flags make of it
                   "env_id": base.env_id, "axes": {a.dest: a.values for a in axes},
                   "settings": [setting_name(pairs) for pairs, _ in sweep_grid.settings(axes)],
                   "flags": fixed, "runs": base.runs, "seed": base.seed}
    return jobs, sweep_dir, description


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, fixed = parser.parse_known_args(argv)
    if args.ray is not None:
        try:
            import ray  # noqa: F401
        except ImportError:
            parser.error(RAY_MISSING)
    cli.check_numerics(parser)
    cli.check_tensorboard(parser, args)
    if args.tensorboard and args.ray is not None:
        parser.error("--tensorboard writes on the machine that trains; with --ray that is a node's "
                     "temporary folder, which is not shipped back")
    jobs, sweep_dir, description = build_jobs(args, fixed, parser)

    def write_description() -> None:  # once the plan stands: a refused sweep writes nothing
        sweep_dir.mkdir(parents=True, exist_ok=True)
        write_json(sweep_dir / "sweep.json", description)

    runner = None if args.ray is None else RayRunner(args.ray, args.workers, args.quiet)
    then = ("plot", command("python", "plot_results.py", "--sweep", sweep_dir))
    try:
        return launch.launch(jobs, args, parser, runner, prepare=write_description, then=then)
    except RayError as exc:
        print(f"sweep.py: error: {exc}", file=sys.stderr)
        return cli.EXIT_FAILED


if __name__ == "__main__":
    launch.exit_with(main())
