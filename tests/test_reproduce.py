"""reproduce.py's report of its own time, and its verdicts, on small synthetic results; and where it
writes its runs: the committed layout."""

from lab.analysis import catalogue, compare

import json
import shlex
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
from helpers import ROOT, write_run

import reproduce
import sweep


def fake_job(tmp_path, script: str, seed: int, start: str, end: str, process: int = 7) -> SimpleNamespace:
    folder = tmp_path / script / str(seed)
    folder.mkdir(parents=True)
    (folder / "seed.json").write_text(json.dumps({"start_time": start, "end_time": end, "host": "vm",
                                                  "process": process}))
    return SimpleNamespace(script=script, files=SimpleNamespace(json=folder / "seed.json"))


def test_the_timing_line_says_when_each_group_of_methods_was_done(tmp_path):
    day, before = "2026-01-01T10:", "2025-12-31T09:"
    jobs = [fake_job(tmp_path, "a2c.py", 1, day + "00:05+00:00", day + "01:35+00:00", 11),
            fake_job(tmp_path, "reinforce.py", 2, day + "00:05+00:00", day + "02:00+00:00", 12),
            fake_job(tmp_path, "dqn.py", 3, day + "00:06+00:00", day + "05:30+00:00", 12),
            fake_job(tmp_path, "dqn.py", 4, before + "00:00+00:00", before + "10:00+00:00", 11)]
    line = reproduce.timing(jobs, "2026-01-01T10:00:00+00:00", 333.0, 2)
    assert "2 workers: 3 of 4 runs trained now, in 5 min 33 s" in line
    assert "the 2 policy-gradient runs were done after 2 min 00 s" in line  # the fourth ran earlier
    assert "the 1 DQN run was done after 5 min 30 s" in line
    # process 11 trained only the first run this time (the fourth is older); 12 the second and third
    assert line.endswith("its 2 worker processes were done after 1 min 35 s and 5 min 30 s.")


def test_one_worker_process_has_no_line_of_its_own(tmp_path):
    jobs = [fake_job(tmp_path, "a2c.py", 1, "2026-01-01T10:00:05+00:00", "2026-01-01T10:01:35+00:00"),
            fake_job(tmp_path, "dqn.py", 3, "2026-01-01T10:00:06+00:00", "2026-01-01T10:05:30+00:00")]
    line = reproduce.timing(jobs, "2026-01-01T10:00:00+00:00", 333.0, 1)
    assert line.endswith("the 1 DQN run was done after 5 min 30 s.")


def test_a_part_whose_runs_were_all_skipped_trained_nothing(tmp_path):
    """The ablations' and the other environments' timing lines are written only when the command
    trained some of their runs: runs skipped as completed took no time of it."""
    for setting, start in (("n_step=1", "2026-01-01T09:00:00+00:00"),
                           ("n_step=5", "2026-01-01T10:30:00+00:00")):
        folder = tmp_path / "sweeps" / "a2c-n_step" / "CartPole-v1" / setting
        folder.mkdir(parents=True)
        (folder / "seed_42.json").write_text(json.dumps({"start_time": start}))
    (tmp_path / "sweeps" / "a2c-n_step" / "sweep.json").write_text("{}")  # not a run
    assert reproduce.trained_in([tmp_path / "sweeps"], "2026-01-01T10:00:00+00:00")
    assert not reproduce.trained_in([tmp_path / "sweeps"], "2026-01-01T11:00:00+00:00")
    assert not reproduce.trained_in([tmp_path / "nothing here"], "2026-01-01T08:00:00+00:00")


def test_verdicts_compare_the_main_experiment_with_the_committed_runs(tmp_path, capsys):
    for seed, final in zip((42, 43), (300, 320), strict=True):
        write_run(tmp_path / "committed", "a2c", seed, [20.0] * 150 + [float(final)] * 100, total_steps=1)
    shutil.copytree(tmp_path / "committed", tmp_path / "reproduced")
    args = SimpleNamespace(results_dir=tmp_path / "reproduced", ablations=False, skip_main=False)
    assert reproduce.verdicts(args, tmp_path / "committed") == 0
    out = capsys.readouterr().out
    assert "| A2C | 2 / 2 | identical |" in out and "| identical |" in out


def main_experiment(args) -> dict[str, tuple[list, set[str]]]:
    """Where the part writes (under --results-dir): its jobs, and the folders they must be in."""
    return {"CartPole-v1": (reproduce.main_jobs(args), set(catalogue.ALGORITHMS))}


def beyond_cartpole(args) -> dict[str, tuple[list, set[str]]]:  # each environment with flags of its own
    methods = {script.__name__ for script in reproduce.POLICY_GRADIENT}
    return {env_id: (jobs, methods) for env_id, jobs in reproduce.beyond_cartpole_jobs(args).items()}


def robot_arm(args) -> dict[str, tuple[list, set[str]]]:  # each arm's methods, DQN on its grid among them
    methods = {script.__name__ for script in reproduce.POLICY_GRADIENT} | {"dqn_replay_target"}
    return {env_id: (jobs, methods) for env_id, jobs in reproduce.robot_arm_jobs(args).items()}


def ablations(args) -> dict[str, tuple[list, set[str]]]:
    parts = {}
    for argv in reproduce.ablation_commands(args, reproduce.main_flags(args)):
        parser = sweep.build_parser()
        sweep_args, fixed = parser.parse_known_args(argv)
        jobs, folder, _ = sweep.build_jobs(sweep_args, fixed, parser)
        flag, values = sweep_args.grid[0].split("=")
        parts[f"sweeps/{folder.name}/CartPole-v1"] = (jobs, {f"{flag}={v}" for v in values.split(",")})
    return parts


def runs_folders(root: Path) -> set[str]:
    """The names of the folders of runs in ``root`` (figures are not runs)."""
    return {p.name for p in root.iterdir() if p.is_dir() and p.name != "figures"}


COMMITTED = {  # where each part's committed runs are, under results/
    "main_experiment": ["CartPole-v1"],
    "beyond_cartpole": list(reproduce.BEYOND_CARTPOLE),
    "robot_arm": ["Reacher-v5", "Pusher-v5"],
    "ablations": [f"sweeps/{name}/CartPole-v1" for name in runs_folders(ROOT / "results" / "sweeps")],
}


@pytest.mark.parametrize("part", [main_experiment, beyond_cartpole, robot_arm, ablations],
                         ids=lambda f: f.__name__)
def test_reproduce_writes_the_committed_layout_whatever_its_flags(tmp_path, part):
    """The committed runs are results/<env-id>/<method>/seed_N.* and
    results/sweeps/<name>/CartPole-v1/<setting>/seed_N.*: reproduce.py writes there (a quick
    reproduction, of another --total-steps, into the same layout), not into the folders that the
    flags which differ from a script's defaults name, <method>-<flag=value,...>. Every committed
    folder is one it writes, so it finds (and skips) the committed runs."""
    args = reproduce.build_parser().parse_args(["--results-dir", str(tmp_path), "--total-steps", "20000",
                                                "--seeds", "2", "--ablation-seeds", "2"])
    written = {}
    for where, (jobs, expected) in part(args).items():
        written[where] = {job.folder.relative_to(tmp_path / where).as_posix() for job in jobs}
        assert written[where] == expected, where  # a method's folder (a sweep's: its setting), no more
    committed = COMMITTED[part.__name__]
    assert committed and set(committed) <= set(written)
    for where in committed:
        assert runs_folders(ROOT / "results" / where) <= written[where], where


@pytest.mark.parametrize("total_steps", [1_000_000, 20_000])
def test_the_last_lines_compare_command_compares(tmp_path, capsys, total_steps):
    """The hint after a reproduction runs as printed: a quick one (another --total-steps than the
    committed runs') is compared as its verdicts were, with --allow-different-flags, which
    compare.py needs for runs of other flags."""
    for root, total in (("committed", 1_000_000), ("reproduced", total_steps)):
        for seed in (42, 43):  # runs that reach their --total-steps (else compare leaves them out)
            returns = [20.0] * 150 + [300.0 + seed] * (total // 300 + 1)
            write_run(tmp_path / root, "a2c", seed, returns, total_steps=total)
    args = reproduce.build_parser().parse_args(["--results-dir", str(tmp_path / "reproduced"),
                                                "--total-steps", str(total_steps)])
    hint = reproduce.ending(args, tmp_path / "committed").split("compare it again: ")[1]
    words = shlex.split(hint)
    assert words[:3] == ["python", "-m", "lab.analysis.compare"]
    assert ("--allow-different-flags" in words) == (total_steps != 1_000_000)
    assert compare.main(words[3:]) == 0, capsys.readouterr().err
    assert "| A2C | 2 / 2 |" in capsys.readouterr().out


def test_time_doc_gets_the_main_experiments_line_after_its_command(tmp_path, monkeypatch):
    """--time-doc writes the line into that page's block, and only there: a reproduction outside
    results/ writes none of the committed pages."""
    page = tmp_path / "page.md"
    page.write_text("before\n<!-- reproduction-time:start -->\nold\n<!-- reproduction-time:end -->\nafter\n")
    pages = {path: path.read_text() for path in reproduce.TIMING_PAGES.values()}
    monkeypatch.setattr("sys.argv", ["reproduce.py", "--time-doc", str(page)])
    reproduce.report_time("reproduce-time", "CPU X, 2 workers: 3 of 3 runs trained now, in 1 min 02 s.",
                          False, page)
    assert page.read_text() == ("before\n<!-- reproduction-time:start -->\n`python reproduce.py --time-doc "
                                f"{page}` on CPU X, 2 workers: 3 of 3 runs trained now, in 1 min 02 s.\n"
                                "<!-- reproduction-time:end -->\nafter\n")
    assert {path: path.read_text() for path in pages} == pages


@pytest.mark.parametrize("text, problem", [(None, "cannot read it"), ("no block here\n", "has no <!--")])
def test_a_time_doc_that_cannot_take_the_line_stops_before_any_run(tmp_path, capsys, monkeypatch, text,
                                                                   problem):
    page = tmp_path / "page.md"
    if text is not None:
        page.write_text(text)
    monkeypatch.setattr("sys.argv", ["reproduce.py", "--time-doc", str(page), "--results-dir",
                                     str(tmp_path / "runs"), "--seeds", "1", "--total-steps", "500"])
    with pytest.raises(SystemExit) as stop:
        reproduce.main()
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1 and problem in err[0], err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("named, arms", [([], {"Reacher-v5": 10, "Pusher-v5": 5}),
                                        (["Pusher-v5"], {"Pusher-v5": 5})])
def test_the_arms_run_seven_methods_at_their_defaults_and_dqn_on_its_grid(tmp_path, named, arms):
    """--robot-arm trains, on each arm it names (both when it names none), the six policy-gradient
    methods and DQN with replay and a target network, each at its script's defaults, 1M steps a run,
    seeds from 42 (10 on Reacher, 5 on Pusher); DQN on 5 values a torque on Reacher, 3 on Pusher."""
    args = reproduce.build_parser().parse_args(["--results-dir", str(tmp_path), "--robot-arm", *named])
    jobs = reproduce.robot_arm_jobs(args)
    assert list(jobs) == list(arms)
    methods = {"reinforce", "actor_critic", "a2c", "a2c_entropy", "a2c_adaptive_entropy", "ppo",
               "dqn_replay_target"}
    for env_id, seeds in arms.items():
        by_method: dict[str, list[int]] = {}
        for job in jobs[env_id]:
            by_method.setdefault(job.algorithm, []).append(job.seed)
            assert job.folder == tmp_path / env_id / job.algorithm and job.args.total_steps == 1_000_000
            bins = {"Reacher-v5": 5, "Pusher-v5": 3}[env_id] if job.script == "dqn.py" else None
            assert getattr(job.args, "action_bins", None) == bins
            flags = [name for name, _ in getattr(reproduce, job.script[:-3]).parser().differing(job.args)]
            assert set(flags) <= {"total_steps", "action_bins"}, (job.algorithm, flags)
        assert by_method == {method: list(range(42, 42 + seeds)) for method in methods}, env_id
