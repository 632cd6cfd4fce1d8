"""Reproduce the report: the four policy-gradient algorithms, the adaptive entropy bonus of its
closing question, PPO (the step after A2C, which the report lacks) and the four DQN variants of its
Figure 2 with their seeds, then the figures and the summary, and a verdict against the committed runs.

    python reproduce.py --total-steps 20000 --results-dir runs/quick   # a quick try: 10 methods x 5 seeds
    python reproduce.py              # the report's protocol: 10 x 5 runs x 1M steps, into runs/reproduction
    python reproduce.py --seeds 20            # 10 x 20 runs, as committed (the first 5 seeds are kept)
    python reproduce.py --ablations           # and then the ablation sweeps
    python reproduce.py --beyond-cartpole     # and the policy-gradient methods on Acrobot and Pendulum
    python reproduce.py --robot-arm --skip-main   # MuJoCo's arms: policy gradients against DQN's grid
    python reproduce.py --robot-arm Reacher-v5 --skip-main   # one of them
    python reproduce.py --results-dir results --seeds 20 --ablations --force   # regenerate results/

Every run is an ordinary run of its script with the report's defaults (the same files, the same
rules: completed runs are skipped, interrupted ones resume, nothing is overwritten without --force),
trained in batches (the seeds of each script together) by --workers processes behind one progress
bar. CSVs are always gzipped when their run completes.

The committed results/ are written only when --results-dir names them; then the tables and timing
lines in README.md and docs/ are regenerated too.

The ablations are sweeps (sweep.py), each setting with --ablation-seeds seeds, drawn by
plot_results.py --sweep: the n-step depth of AC and of A2C; the entropy coefficient and the episodes
per update of A2C + entropy; the loss reduction of A2C and of A2C + entropy, A2C's gradient
clipping and its GAE(lambda) targets (what removes the collapses); and the adaptive entropy's target
and temperature rate.

--beyond-cartpole runs the six policy-gradient scripts on Acrobot-v1 and Pendulum-v1 with the
flags of BEYOND_CARTPOLE (docs/beyond-cartpole.md says why each; PPO keeps its own learning rate,
KEEPS_ITS_OWN), and draws each environment's figures.

--robot-arm runs the report's closing claim on MuJoCo's arms (ROBOT_ARM): the six policy-gradient
scripts and DQN on a grid of --action-bins values a torque, at each script's defaults, 10 seeds on
Reacher-v5 and 5 on Pusher-v5, 1M steps a run (docs/beyond-cartpole.md says why), then draws each
arm's figures and claims, each policy-gradient method against DQN on each arm beside the same
pair on CartPole-v1, and PPO's returns beside CleanRL's published ones (lab.analysis.arms).

A reproduction elsewhere than results/ ends with a verdict per method against the committed runs
(python -m lab.analysis.compare): identical rows, or final returns that agree statistically, or that
differ.
"""

from lab import cli, launch, numerics  # first: importing lab pins torch's and NumPy's code paths
from lab.analysis import arms, compare
from lab.analysis.readme import replace_block
from lab.defaults import DEFAULT_RESULTS
from lab.files.writing import now
from lab.naming import Identity
from lab.planning import COMMITTED
from lab.wording import command, plural

import datetime as dt
import json
import sys
from pathlib import Path

import a2c
import a2c_adaptive_entropy
import a2c_entropy
import actor_critic
import dqn
import evaluate
import plot_results
import ppo
import reinforce
import sweep

EXPERIMENTS = [  # (script, its flags beyond the shared ones)
    (reinforce, []), (actor_critic, []), (a2c, []), (a2c_entropy, []), (a2c_adaptive_entropy, []), (ppo, []),
    (dqn, ["--no-replay", "--no-target-network"]), (dqn, ["--replay", "--no-target-network"]),
    (dqn, ["--no-replay", "--target-network"]), (dqn, ["--replay", "--target-network"]),
]

ABLATIONS = [  # (script, --grid); sweeps over the same flag share one figure
    ("actor_critic", "n_step=1,2,5,10,20"),
    ("a2c", "n_step=1,2,5,10,20"),
    ("a2c_entropy", "entropy_coef=0,0.001,0.01,0.05,0.1"),
    ("a2c_entropy", "episodes_per_update=1,4,16"),
    # what removes the collapses: the losses' scale over an episode, and clipping the gradient
    ("a2c", "loss_reduction=sum,mean"),
    ("a2c_entropy", "loss_reduction=sum,mean"),
    ("a2c", "max_grad_norm=0,0.5,5"),
    # GAE(lambda): the n-step family's weighted average, against the n-step targets that remove them
    ("a2c", "gae_lambda=0.9,0.95,0.99,1.0"),
    # the report's open question: an entropy bonus that adapts to a target entropy
    ("a2c_adaptive_entropy", "target_entropy=0.2,0.3,0.4,0.5,0.6"),
    ("a2c_adaptive_entropy", "beta_lr=0.001,0.01,0.1"),
]


BEYOND_CARTPOLE = {  # env: (steps per run, flags of the scripts that have them); why: docs/beyond-cartpole.md
    "Acrobot-v1": (300_000, {"--lr": "0.002", "--n-step": "5"}),
    "Pendulum-v1": (2_000_000, {"--gamma": "0.9", "--lr": "0.003", "--n-step": "20"}),
}
# flags of BEYOND_CARTPOLE that a script keeps at its own default: PPO's learning rate is CleanRL's
# for 16 minibatch steps a batch, not the A2C scripts' for one update an episode
KEEPS_ITS_OWN = {"ppo": ("--lr",)}
POLICY_GRADIENT = [script for script, _ in EXPERIMENTS if script is not dqn]  # the methods of Figure 1
ROBOT_ARM = {  # env: (steps per run, seeds, DQN's --action-bins); why: docs/beyond-cartpole.md
    "Reacher-v5": (1_000_000, 10, 5),
    "Pusher-v5": (1_000_000, 5, 3),
}
ROOT = Path(__file__).resolve().parent
# the pages of the generated blocks, regenerated when --results-dir is the committed results/
README, RESULTS_PAGE, BEYOND_PAGE = (ROOT / "README.md", ROOT / "docs" / "results.md",
                                     ROOT / "docs" / "beyond-cartpole.md")
TIMING_PAGES = {"reproduce-time": README, "ablations-time": RESULTS_PAGE, "beyond-time": BEYOND_PAGE,
                "arm-time": BEYOND_PAGE}
TIME_DOC_BLOCK = "reproduction-time"  # --time-doc's block: the main experiment of any reproduction


def running_flags(args) -> list[str]:
    """How every run of the reproduction runs: where, with which checkpoints, gzipped."""
    return ["--results-dir", str(args.results_dir), "--checkpoint-every", str(args.checkpoint_every),
            "--gzip", *(["--tensorboard"] if args.tensorboard else [])]


def ablation_name(script: str, grid: str) -> str:
    return f"{script}-{grid.split('=')[0]}"  # the results page's blocks are named after it


def ablation_folder(results_dir: Path, script: str, grid: str) -> Path:
    """Where sweep.py writes the ablation sweep of ``script`` over ``grid``."""
    return results_dir / "sweeps" / ablation_name(script, grid)


def ablation_plots(results_dir: Path) -> list[list[str]]:
    """plot_results' arguments that draw the ablation sweeps in ``results_dir``: one command per
    swept flag, with every sweep over it (they share a figure)."""
    folders: dict[str, list[str]] = {}
    for script, grid in ABLATIONS:
        folder = ablation_folder(results_dir, script, grid)
        folders.setdefault(grid.split("=")[0], []).append(str(folder))
    return [["--sweep", *sweep_folders] for sweep_folders in folders.values()]


def beyond_cartpole_plot(results_dir: Path, env_id: str) -> list[str]:
    """plot_results' arguments that draw the policy-gradient methods' runs on ``env_id`` (and on an
    arm, DQN's)."""
    methods = [s.__name__ for s in POLICY_GRADIENT] + (["dqn_replay_target"] if env_id in ROBOT_ARM else [])
    return ["--results-dir", str(results_dir), "--env-id", env_id, "--algorithms", *methods]


def ablation_commands(args, run_flags: list[str]) -> list[list[str]]:
    """sweep.py's command line of each ablation sweep (each run with ``run_flags``, as in the main
    experiment), named as the committed sweeps are (``ablation_name``), whatever the flags."""
    flags = [*run_flags, "--runs", str(args.ablation_seeds), "--workers", str(args.workers),
             *(["--force"] if args.force else []), *(["--quiet"] if args.quiet else [])]
    return [[script, "--grid", grid, "--name", ablation_name(script, grid), *flags]
            for script, grid in ABLATIONS]


def run_ablations(args, run_flags: list[str], readme: list[str]) -> int:
    """The ablation sweeps, then their figures; returns the exit status."""
    for argv in ablation_commands(args, run_flags):
        status = sweep.main(argv)
        if status != 0:
            return status
    for plot in ablation_plots(args.results_dir):
        status = plot_results.main([*plot, *readme])
        if status != 0:
            return status
    return 0


def method_jobs(script, argv: list[str], script_parser=None) -> list:
    """The jobs of ``script`` run with ``argv``, in its method's folder whatever the flags (the
    committed layout: <env-id>/<method>/, not the folder the flags that differ would name);
    ``script_parser`` is ``script.parser()`` if the caller has made it."""
    script_parser = script_parser or script.parser()
    script_args = script_parser.parse_args(argv)
    identity = Identity(script_parser.results_name(script_args))
    return script_parser.jobs(script.train, script_args, identity=identity)


def beyond_cartpole_jobs(args) -> dict[str, list]:
    """The jobs of each environment beyond CartPole: the policy-gradient scripts, --seeds seeds."""
    jobs = {}
    for env_id, (steps, extra) in BEYOND_CARTPOLE.items():
        jobs[env_id] = []
        for script in POLICY_GRADIENT:
            script_parser = script.parser()
            kept = KEEPS_ITS_OWN.get(script.__name__, ())
            known = [item for flag, value in extra.items() if script_parser.takes(flag) and flag not in kept
                     for item in (flag, value)]
            # the environment's flags for every method: a folder per method, as on CartPole
            jobs[env_id] += method_jobs(script, [
                "--env-id", env_id, "--total-steps", str(steps), "--runs", str(args.seeds), "--seed",
                str(args.seed), *running_flags(args), *known], script_parser)
    return jobs


def robot_arm_jobs(args) -> dict[str, list]:
    """The jobs of each arm of ROBOT_ARM that --robot-arm names (all, if it names none): the
    policy-gradient scripts and DQN on its grid, each at its defaults, with the arm's steps and seeds."""
    jobs = {}
    for env_id in args.robot_arm or ROBOT_ARM:
        steps, seeds, bins = ROBOT_ARM[env_id]
        jobs[env_id] = []
        for script in [*POLICY_GRADIENT, dqn]:
            grid = ["--action-bins", str(bins)] if script is dqn else []
            jobs[env_id] += method_jobs(script, [
                "--env-id", env_id, "--total-steps", str(steps), "--runs", str(seeds), "--seed",
                str(args.seed), *running_flags(args), *grid])
    return jobs


def run_beyond_cartpole(args, parser, readme: list[str], jobs: dict[str, list]) -> int:
    """Train the runs beyond CartPole, ``jobs`` (all environments behind one progress bar), then draw
    each environment's figures and summary."""
    status = launch.launch([job for env_jobs in jobs.values() for job in env_jobs], args, parser)
    for env_id in jobs:
        if status == 0:
            status = plot_results.main([*beyond_cartpole_plot(args.results_dir, env_id), *readme])
    return status


def arm_tables(results_dir: Path, in_repo: bool) -> None:
    """The arms' claims against DQN beside CartPole's, and PPO's returns beside the published ones
    (``lab.analysis.arms``): into docs/beyond-cartpole.md's blocks for this project's results/,
    else printed."""
    if in_repo:
        arms.write_blocks(results_dir, BEYOND_PAGE, list(ROBOT_ARM))
    else:
        against = arms.against_dqn(results_dir, list(ROBOT_ARM))
        print(f"{arms.claims_table(against)}\n\n{arms.ppo_table(results_dir, list(ROBOT_ARM))}")


def build_parser() -> cli.ArgumentParser:
    """The command line of reproduce.py."""
    parser = cli.ArgumentParser(prog="reproduce.py", description=__doc__)
    parser.add_argument("--total-steps", type=cli.positive_int, default=1_000_000,
                        help="environment steps per run")
    parser.add_argument("--seeds", type=cli.positive_int, default=5,
                        help="seeded runs per method (the report's protocol: 5; the committed results: 20)")
    parser.add_argument("--seed", type=cli.nonnegative_int, default=42, help="seed of the first run")
    parser.add_argument("--ablations", action="store_true",
                        help=f"then run and draw the ablation sweeps ({len(ABLATIONS)} sweeps, "
                             f"{sum(len(grid.split('=')[1].split(',')) for _, grid in ABLATIONS)} settings)")
    parser.add_argument("--ablation-seeds", type=cli.positive_int, default=10,
                        help="seeded runs per setting of each ablation sweep")
    parser.add_argument("--beyond-cartpole", action="store_true",
                        help="then run and draw the policy-gradient methods on "
                             f"{' and '.join(BEYOND_CARTPOLE)} (--seeds seeds each)")
    parser.add_argument("--robot-arm", nargs="*", choices=list(ROBOT_ARM), default=None, metavar="ARM",
                        help="then run and draw the policy-gradient methods and DQN on MuJoCo's "
                             f"{' and '.join(ROBOT_ARM)}, or on the arms named (seeds: "
                             f"{', '.join(f'{seeds} on {env}' for env, (_, seeds, _) in ROBOT_ARM.items())})")
    parser.add_argument("--skip-main", action="store_true",
                        help="leave out the main experiment "
                             "(with --ablations, --beyond-cartpole or --robot-arm)")
    parser.add_argument("--compare", type=Path, default=None, metavar="DIR",
                        help="end with a verdict on each method against the runs in DIR "
                             "(default: this project's results/, unless --results-dir is results/ itself)")
    parser.add_argument("--time-doc", type=Path, default=None, metavar="FILE",
                        help=f"also put the main experiment's timing line into FILE's {TIME_DOC_BLOCK} block "
                             "(how README.md's time of the command that reproduces the report is made)")
    cli.add_run_flags(parser, gzip=False, results=DEFAULT_RESULTS / "reproduction", layout=(
        "root of the reproduction: <results-dir>/<env-id>/<algorithm>/seed_<seed>.csv and its .json, the "
        "sweeps in <results-dir>/sweeps/ (apart from the scripts' runs/; the committed runs are in results/, "
        "written only when named)"))
    return parser


def main_flags(args) -> list[str]:
    """The flags of every run of the main experiment (and of the ablations), beyond each script's own."""
    return ["--total-steps", str(args.total_steps), "--seed", str(args.seed), *running_flags(args)]


def main_jobs(args) -> list:
    """The jobs of the main experiment: each method of EXPERIMENTS, --seeds seeds."""
    jobs = []
    for script, extra in EXPERIMENTS:
        # one folder per method, whatever --total-steps: the report's layout, and the committed one
        jobs += method_jobs(script, [*main_flags(args), "--runs", str(args.seeds), *extra])
    return jobs


def main() -> None:
    parser = build_parser()
    args = parser.parse_args()
    cli.check_numerics(parser)
    cli.check_tensorboard(parser, args)
    if args.time_doc is not None:  # before the runs, not after an hour of them
        check_time_doc(parser, args.time_doc)
    flags = main_flags(args)
    jobs = main_jobs(args)
    in_repo = args.results_dir.resolve() == COMMITTED

    def readme(page: Path) -> list[str]:  # plot_results' flags that regenerate the page's tables
        return ["--readme", str(page)] if in_repo else []

    started = now()
    status = 0 if args.skip_main else launch.launch(jobs, args, parser)
    if status == 0 and not args.skip_main and any(trained_since(job, started) for job in jobs):
        report_time("reproduce-time", timing(jobs, started, seconds_since(started), args.workers), in_repo,
                    args.time_doc)
        status = plot_results.main(["--results-dir", str(args.results_dir), *readme(RESULTS_PAGE)])
    if status == 0 and not args.skip_main:
        status = agent_videos(args.results_dir, args.seed)
    if status == 0 and args.ablations:
        clock = now()
        status = run_ablations(args, flags, readme(RESULTS_PAGE))
        sweeps = [ablation_folder(args.results_dir, script, grid) for script, grid in ABLATIONS]
        if status == 0 and trained_in(sweeps, clock):  # no time for runs only skipped as completed
            report_time("ablations-time", f"{numerics.cpu_model()}, {args.workers} workers: the "
                        f"{len(ABLATIONS)} sweeps trained and were drawn in {minutes(seconds_since(clock))}.",
                        in_repo)
    if status == 0 and args.beyond_cartpole:
        clock = now()
        beyond = beyond_cartpole_jobs(args)
        status = run_beyond_cartpole(args, parser, readme(BEYOND_PAGE), beyond)
        if status == 0 and any(trained_since(job, clock) for env_jobs in beyond.values() for job in env_jobs):
            report_time("beyond-time", f"{numerics.cpu_model()}, {args.workers} workers: the runs on "
                        f"{' and '.join(BEYOND_CARTPOLE)} trained and were drawn in "
                        f"{minutes(seconds_since(clock))}.", in_repo)
    if status == 0 and args.robot_arm is not None:
        clock = now()
        arm_jobs = robot_arm_jobs(args)
        status = run_beyond_cartpole(args, parser, readme(BEYOND_PAGE), arm_jobs)
        if status == 0:
            arm_tables(args.results_dir, in_repo)
        if status == 0 and any(trained_since(job, clock) for jobs_of in arm_jobs.values() for job in jobs_of):
            report_time("arm-time", f"{numerics.cpu_model()}, {args.workers} workers: the runs on "
                        f"{' and '.join(arm_jobs)} trained and were drawn in "
                        f"{minutes(seconds_since(clock))}.", in_repo)
    against = args.compare or (None if in_repo else COMMITTED)
    if status == 0 and against is not None:
        status = verdicts(args, against)
    if status == 0:
        print(ending(args, against))
    launch.exit_with(status)


def ending(args, against: Path | None) -> str:
    """The last line of a reproduction: where it is, and what to run next. A reproduction of another
    --total-steps than the committed runs' is compared as ``verdicts`` compares it, with
    --allow-different-flags: without it compare.py refuses runs of other flags."""
    results_dir = args.results_dir
    summary = results_dir / "CartPole-v1" / "figures" / "summary.md"
    if against is None:
        return f"the committed runs are regenerated in {results_dir}, their summary in {summary}"
    shown = against.relative_to(Path.cwd()) if against.is_relative_to(Path.cwd()) else against
    other_length = args.total_steps != build_parser().get_default("total_steps")
    unlike = ["--allow-different-flags"] if other_length else []
    return (f"the reproduction is in {results_dir}, its summary in {summary}; compare it again: "
            f"{command('python', '-m', 'lab.analysis.compare', results_dir, shown, *unlike)}")


def agent_videos(results_dir: Path, seed: int) -> int:
    """The pictures of docs/usage.md: one greedy episode of the trained A2C-with-entropy agent of the first
    seed, and one of the same network before training (its seed's initial weights)."""
    model = results_dir / "CartPole-v1" / "a2c_entropy" / f"seed_{seed}.pt"
    figures = results_dir / "CartPole-v1" / "figures"
    for name, extra in (("agent_trained.gif", []), ("agent_untrained.gif", ["--initial"])):
        status = evaluate.main([str(model), "--episodes", "1", "--video", str(figures / name),
                                "--video-scale", "0.4", *extra])
        if status != 0:
            return status
    return 0


def minutes(seconds: float) -> str:
    return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"


def seconds_since(started: str) -> float:
    """Seconds since ``started`` (an ISO time from ``now()``): the clock of the runs' JSONs, so that a
    part of a command never seems to end after the whole."""
    return (dt.datetime.fromisoformat(now()) - dt.datetime.fromisoformat(started)).total_seconds()


def trained_since(job, started: str) -> bool:
    """Whether ``job``'s run was trained by the command that started at ``started``."""
    return started_since(job.files.json, started)


def started_since(run_json: Path, started: str) -> bool:
    """Whether the run of the JSON ``run_json`` started (not resumed) at ``started`` or later."""
    return began_since(json.loads(run_json.read_text()), started)


def began_since(info: dict, started: str) -> bool:
    """``started_since`` for a run's JSON already read: ``info``."""
    return dt.datetime.fromisoformat(info["start_time"]) >= dt.datetime.fromisoformat(started)


def trained_in(folders: list[Path], started: str) -> bool:
    """Whether the command that started at ``started`` trained any of the runs in ``folders``."""
    return any(started_since(run_json, started)
               for folder in folders for run_json in folder.rglob("seed_*.json"))


def timing(jobs: list, started: str, seconds: float, n_workers: int) -> str:
    """How long this command's training took, when its policy-gradient and its DQN runs were done,
    and when each worker process was (the last end among the runs it trained), from their JSONs'
    end times and processes, as one line."""
    start = dt.datetime.fromisoformat(started)
    done: dict[str, list[float]] = {"policy-gradient": [], "DQN": []}
    by_worker: dict[tuple, float] = {}
    for job in jobs:
        info = json.loads(job.files.json.read_text())
        if began_since(info, started):
            group = "DQN" if job.script == "dqn.py" else "policy-gradient"
            ended = (dt.datetime.fromisoformat(info["end_time"]) - start).total_seconds()
            done[group].append(ended)
            worker = (info.get("host"), info.get("process"))
            by_worker[worker] = max(ended, by_worker.get(worker, ended))
    trained = sum(map(len, done.values()))
    line = (f"{numerics.cpu_model()}, {n_workers} workers: {trained} of {len(jobs)} runs trained now, in "
            f"{minutes(seconds)}")
    parts = [f"the {plural(len(t), name + ' run')} {'was' if len(t) == 1 else 'were'} done after "
             f"{minutes(max(t))}" for name, t in done.items() if t]
    if len(by_worker) > 1:
        ends = [minutes(t) for t in sorted(by_worker.values())]
        parts.append(f"its {len(ends)} worker processes were done after {', '.join(ends[:-1])} and "
                     f"{ends[-1]}")
    return line + ("; " + ", ".join(parts) if parts else "") + "."


def report_time(block: str, line: str, in_repo: bool, time_doc: Path | None = None) -> None:
    """Print the timing line; in this project's results/, also into its page's block, and with
    ``time_doc`` (the main experiment's line) into that file's TIME_DOC_BLOCK, after the command
    that made it."""
    print(line, file=sys.stderr)
    made_by = f"`{command('python', 'reproduce.py', *sys.argv[1:])}` on {line}"
    if in_repo:
        replace_block(TIMING_PAGES[block], block, made_by)
    if time_doc is not None:
        replace_block(time_doc, TIME_DOC_BLOCK, made_by)


def check_time_doc(parser, path: Path) -> None:
    """Stop with one line unless ``path`` is a readable page with the TIME_DOC_BLOCK block."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        parser.error(f"--time-doc {path}: cannot read it ({exc.__class__.__name__})")
    if any(f"<!-- {TIME_DOC_BLOCK}:{end} -->" not in text for end in ("start", "end")):
        parser.error(f"--time-doc {path}: it has no <!-- {TIME_DOC_BLOCK}:start --> ... "
                     f"<!-- {TIME_DOC_BLOCK}:end --> block to write into")


def verdicts(args, against: Path) -> int:
    """Print compare.py's table for the main experiment, and for each ablation sweep run here."""
    folders = [] if args.skip_main else [("the main experiment", args.results_dir, against)]
    if args.ablations:
        folders += [(f"the sweep {ablation_name(script, grid)}",
                     ablation_folder(args.results_dir, script, grid), ablation_folder(against, script, grid))
                    for script, grid in ABLATIONS]
    for title, mine, theirs in folders:
        print(f"\nThis reproduction ({mine}) against {theirs}, {title}:\n", file=sys.stderr)
        # a reproduction of other flags (a quick --total-steps) is still compared: the table names them
        status = compare.main([str(mine), str(theirs), "--allow-different-flags"])
        if status != 0:
            return status
    return 0


if __name__ == "__main__":
    main()
