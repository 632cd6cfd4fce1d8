"""sweep.py: the grid, the runs it writes, and the same rows on Ray as here."""

import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import launch_command, read_json, read_rows, run_in_process, run_python, without_wall_time

import a2c_entropy
import sweep

GRID = ["a2c_entropy", "--grid", "entropy_coef=0,0.1", "--runs", "2", "--total-steps", "2000", "--quiet"]
SETTINGS = ["entropy_coef=0", "entropy_coef=0.1"]
SWEEP = "a2c_entropy-total_steps=2000-entropy_coef"  # the folder the fixed flags name, then the swept flag
SEEDS = [42, 43]


def sweep_rows(results) -> dict:
    root = results / "sweeps" / SWEEP / "CartPole-v1"
    return {(s, seed): without_wall_time(read_rows(root / s / f"seed_{seed}.csv"))
            for s in SETTINGS for seed in SEEDS}


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """The sweep ``GRID`` on two worker processes (sweep.py's in this process)."""
    results = tmp_path_factory.mktemp("local")
    assert sweep.main([*GRID, "--results-dir", str(results), "--workers", "2"]) == 0
    return results


def test_a_local_sweep_writes_ordinary_runs_of_each_setting(local_sweep, tmp_path):
    root = local_sweep / "sweeps" / SWEEP
    description = read_json(root / "sweep.json")
    assert description["axes"] == {"entropy_coef": ["0", "0.1"]} and description["settings"] == SETTINGS
    for setting, coef in zip(SETTINGS, (0.0, 0.1), strict=True):
        for seed in SEEDS:
            info = read_json(root / "CartPole-v1" / setting / f"seed_{seed}.json")
            assert info["status"] == "completed" and info["algorithm"] == setting
            assert info["config"]["entropy_coef"] == coef and info["config"]["total_steps"] == 2000
            assert info["process"] != os.getpid()  # the worker process that trained it (reproduce.timing)
    rows = sweep_rows(local_sweep)
    assert rows[SETTINGS[0], 42] != rows[SETTINGS[1], 42]  # the bonus changes the updates
    # a setting's run is the run of the script with that flag
    assert run_in_process(a2c_entropy, "--entropy-coef", "0.1", "--total-steps", "2000", "--runs", "1",
                          "--results-dir", str(tmp_path), "--quiet") == 0
    direct = tmp_path / "CartPole-v1" / "a2c_entropy-entropy_coef=0.1,total_steps=2000" / "seed_42.csv"
    direct_rows = without_wall_time(read_rows(direct))
    assert direct_rows == rows[SETTINGS[1], 42]


def test_the_same_sweep_again_skips_its_completed_runs(local_sweep, capsys):
    before = sweep_rows(local_sweep)
    capsys.readouterr()
    assert sweep.main([*GRID, "--results-dir", str(local_sweep)]) == 0
    stderr = capsys.readouterr().err
    assert "4 runs already completed" in stderr, stderr
    assert sweep_rows(local_sweep) == before


def require_ray() -> None:
    if not os.environ.get("REQUIRE_RAY"):  # CI sets it, so that a missing Ray fails there
        pytest.importorskip("ray")


SLOW_GRID = ["a2c", "--grid", "lr=5e-4,1e-3", "--env-id", "tests.slow_env:SlowCartPole-v0", "--runs", "2",
             "--total-steps", "1000", "--eval-every", "0", "--final-eval-episodes", "0",  # slow too
             "--quiet"]  # each batch of two runs takes about 2 s, asleep


def ray_tasks_on(node) -> list[int]:
    """The processes of ``node`` (a ``ray.cluster_utils`` node) that run a sweep's task."""
    raylet = node.all_processes["raylet"][0].process.pid
    table = subprocess.run(["ps", "-eo", "pid=,ppid=,args="], capture_output=True, text=True).stdout
    return [int(pid) for pid, ppid, args in (line.split(None, 2) for line in table.splitlines())
            if int(ppid) == raylet and args.startswith("ray::run_remote")]


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    """A real two-node Ray cluster on this machine (two raylets and object stores, one CPU each),
    shared by the tests on Ray; its nodes, and so their tasks, keep their temporary folders in the
    third item (they inherit TMPDIR). Yields (cluster, worker node, that folder)."""
    require_ray()
    from ray.cluster_utils import Cluster

    node = tmp_path_factory.mktemp("node")
    with pytest.MonkeyPatch.context() as environment:  # for the nodes started here
        environment.setenv("TMPDIR", str(node))
        environment.setenv("RAY_TMPDIR", "/tmp")  # Ray's own files stay where they were
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        worker = cluster.add_node(num_cpus=1)
    yield cluster, worker, node
    cluster.shutdown()


def test_ray_interrupted_sweep_keeps_its_runs_and_the_rerun_resumes_exactly(tmp_path, ray_cluster, capsys):
    cluster, _, node = ray_cluster  # node: the Ray tasks' temporary folders, where runs write until they end
    # on the slow environment (episodes of 500 steps, about 0.6 s each, spent in time.sleep, not on a
    # CPU), 16 episodes a run: the SIGINT lands once each run has two episodes, about 7 s before the
    # first could end even when one node's task starts seconds before the other's (they started 0.6
    # to 0.8 s apart here; on CartPole, a run of 30,000 steps once ended before the other had its
    # 20 episodes, on an idle machine)
    flags = ["a2c", "--grid", "n_step=1,5", "--env-id", "tests.slow_env:SlowCartPole-v0", "--runs", "1",
             "--total-steps", "8000", "--eval-every", "0", "--final-eval-episodes", "1", "--quiet"]
    # the same sweep here, never interrupted, beside it (asleep too): the rows to resume to
    never_interrupted = launch_command(["sweep.py", *flags, "--results-dir", str(tmp_path / "local"),
                                        "--workers", "2"])
    proc = launch_command(["sweep.py", *flags, "--ray", cluster.address, "--results-dir",
                           str(tmp_path / "ray")])  # a command of its own, to interrupt
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        csvs = list(node.glob("*/tests.slow_env:SlowCartPole-v0/*/seed_42.csv"))
        if len(csvs) == 2 and all(p.read_text().count("\n") > 2 for p in csvs):
            break
        if proc.poll() is not None:  # a run ended (its task's folder gone) before the other had two
            pytest.fail(f"the sweep ended before both runs had two episodes: {proc.stderr.read()}")
        time.sleep(0.1)
    else:
        pytest.fail(f"not both runs had two episodes after 300 s: {[str(p) for p in csvs]}")
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    stderr = proc.stderr.read()
    assert proc.returncode == 130, stderr
    name = "a2c-eval_every=0,final_eval_episodes=1,total_steps=8000-n_step"
    root = tmp_path / "ray" / "sweeps" / name / "tests.slow_env:SlowCartPole-v0"
    interrupted_at = {}
    for setting in ("n_step=1", "n_step=5"):
        info = read_json(root / setting / "seed_42.json")
        interrupted_at[setting] = info["episodes"]
        assert info["status"] == "interrupted" and (root / setting / "seed_42.ckpt").exists()
        assert info["numerics"]["kernels_compiled"] == []  # from the cache shipped with the project
        rows = read_rows(root / setting / "seed_42.csv")
        assert len(rows) == info["episodes"] >= 2 and int(rows[-1]["env_steps"]) < 8000
    # the same command (here, in this process) resumes on Ray; the rows are those of the local sweep
    capsys.readouterr()
    assert sweep.main([*flags, "--ray", cluster.address, "--results-dir", str(tmp_path / "ray")]) == 0
    resumed = capsys.readouterr().err
    assert "resuming" in resumed, resumed
    assert never_interrupted.wait(timeout=120) == 0, never_interrupted.stderr.read()
    for setting in ("n_step=1", "n_step=5"):
        info = read_json(root / setting / "seed_42.json")  # resumed where it stopped, not begun again
        assert info["status"] == "completed" and info["resumed_at_episode"] == [interrupted_at[setting]]
        assert not (root / setting / "seed_42.ckpt").exists()
        ray_rows = read_rows(root / setting / "seed_42.csv")
        local = tmp_path / "local" / "sweeps" / name / root.name / setting
        assert len(ray_rows) == 16
        assert without_wall_time(ray_rows) == without_wall_time(read_rows(local / "seed_42.csv"))
        evaluation = read_rows(root / setting / "seed_42.eval.csv")  # the final one, shipped back too
        assert len(evaluation) == 1 and evaluation == read_rows(local / "seed_42.eval.csv")


def test_ppos_rollouts_on_ray_give_the_local_rows(tmp_path, ray_cluster):
    """PPO's runs step in rollouts, each environment of a run seeded from its own stream: on Ray's
    workers their rows are those of the same sweep run locally (both sweeps in this process)."""
    cluster, _, _ = ray_cluster
    flags = ["ppo", "--grid", "clip_coef=0.1,0.3", "--runs", "2", "--total-steps", "1024",
             "--eval-every", "0", "--final-eval-episodes", "0", "--quiet"]
    assert sweep.main([*flags, "--results-dir", str(tmp_path / "local"), "--workers", "1"]) == 0
    assert sweep.main([*flags, "--ray", cluster.address, "--results-dir", str(tmp_path / "ray")]) == 0
    name = "ppo-eval_every=0,final_eval_episodes=0,total_steps=1024-clip_coef"
    for setting in ("clip_coef=0.1", "clip_coef=0.3"):
        for seed in (42, 43):
            rows = [without_wall_time(read_rows(tmp_path / where / "sweeps" / name / "CartPole-v1" / setting
                                                / f"seed_{seed}.csv")) for where in ("local", "ray")]
            assert rows[0] == rows[1] and len(rows[0]) > 10
            # the task loaded the kernels from numba's cache, shipped with the project, not compiling
            # them again on its node
            info = read_json(tmp_path / "ray" / "sweeps" / name / "CartPole-v1" / setting
                             / f"seed_{seed}.json")
            assert info["numerics"]["kernels_compiled"] == []


def test_a_sweep_on_two_nodes_survives_losing_one_and_gives_the_local_rows(tmp_path, ray_cluster):
    """One batch runs on each node of the cluster; the worker node is killed while its task runs,
    Ray reruns that task on the head, and every run's rows are those of the same sweep run locally.
    (The last test of the cluster: it loses its worker node.)"""
    cluster, worker, _ = ray_cluster
    assert sweep.main([*SLOW_GRID, "--results-dir", str(tmp_path / "local"), "--workers", "2"]) == 0
    proc = launch_command(["sweep.py", *SLOW_GRID, "--ray", cluster.address, "--results-dir",
                           str(tmp_path / "ray")])
    deadline = time.monotonic() + 300
    while not ray_tasks_on(worker) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert ray_tasks_on(worker), "no task ever ran on the worker node"
    cluster.remove_node(worker, allow_graceful=False)
    proc.wait(timeout=300)
    stderr = proc.stderr.read()
    assert proc.returncode == 0, stderr
    assert "WARNING" not in stderr, stderr  # none of Ray's warnings reaches the user
    name = "a2c-eval_every=0,final_eval_episodes=0,total_steps=1000-lr"  # what SLOW_GRID's fixed flags name
    root = tmp_path / "ray" / "sweeps" / name / "tests.slow_env:SlowCartPole-v0"
    local = tmp_path / "local" / "sweeps" / name / "tests.slow_env:SlowCartPole-v0"
    for setting in ("lr=5e-4", "lr=1e-3"):
        for seed in (42, 43):
            info = read_json(root / setting / f"seed_{seed}.json")
            assert info["status"] == "completed" and info["ray"]["node_id"] != worker.node_id
            assert info["config"]["results_dir"] == str(tmp_path / "ray" / "sweeps" / name)
            numerics = info["numerics"]  # the Ray task's process was pinned too, through its runtime env
            assert numerics["pinned"] and numerics["loaded_before_pinning"] == []
            assert numerics["kernels_compiled"] == []  # loaded from the cache shipped with the project
            assert (numerics["torch_capability"], numerics["mkl_branch"], numerics["openblas_core"]) == \
                ("AVX2", "COMPATIBLE", "Nehalem")
            assert without_wall_time(read_rows(root / setting / f"seed_{seed}.csv")) == \
                without_wall_time(read_rows(local / setting / f"seed_{seed}.csv"))
    assert not list((tmp_path / "ray").rglob("*.tmp")) and not list((tmp_path / "ray").rglob("*.ckpt"))


def test_the_ray_actors_module_loads_no_torch():
    """A sweep's actor process loads its class's module: that must not wait on torch's import, as the
    tasks' processes do (a fresh interpreter; this one has torch)."""
    code = "import sys, lab.running.ray_coordinator; print(sorted({'torch', 'numba'} & set(sys.modules)))"
    assert run_python(code).stdout.strip() == "[]"


def test_ray_address_where_nothing_listens_is_a_quick_one_line_error(tmp_path, capsys, monkeypatch):
    """Found before Ray is asked to connect (whose retries take minutes): no wall clock needed."""
    require_ray()
    import ray

    def connect(*args, **kwargs):
        raise AssertionError("ray.init was called")

    monkeypatch.setattr(ray, "init", connect)
    status = sweep.main([*GRID, "--results-dir", str(tmp_path), "--ray", "127.0.0.1:1"])
    assert status == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "nothing answers at 127.0.0.1:1" in lines[0], lines


def test_ray_missing_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails as if it were not installed
    with pytest.raises(SystemExit) as exit_info:
        sweep.main([*GRID, "--results-dir", str(tmp_path), "--ray", "local"])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "pip install -r requirements-ray.txt" in lines[0]
    assert not any(tmp_path.iterdir())


def test_several_grids_form_a_product(tmp_path):
    parser = sweep.build_parser()
    args, fixed = parser.parse_known_args(["dqn", "--grid", "replay=true,false",
                                           "--grid", "lr=1e-3,1e-4,1e-5", "--runs", "2",
                                           "--no-target-network", "--results-dir", str(tmp_path)])
    jobs, folder, description = sweep.build_jobs(args, fixed, parser)
    assert folder == tmp_path / "sweeps" / "dqn_replay-replay-lr"
    assert len(description["settings"]) == 6 and len(jobs) == 12
    seen = {(j.algorithm, j.seed): (j.args.replay, j.args.lr, j.args.target_network) for j in jobs}
    assert seen["replay=false,lr=1e-4", 43] == (False, 1e-4, False)
    assert seen["replay=true,lr=1e-3", 42] == (True, 1e-3, False)
    assert all(j.folder == folder / "CartPole-v1" / j.algorithm for j in jobs)


@pytest.mark.parametrize("flags, named", [
    (["--grid", "entropy_coef"], "NAME=V1"),
    (["--grid", "no_such_flag=1,2"], "no_such_flag"),
    (["--grid", "runs=1,2"], "runs"),
    (["--grid", "entropy_coef=0.1,0.1"], "repeated"),
    (["--grid", "entropy_coef=-1"], "--entropy-coef"),
    (["--grid", "entropy_coef=0.1", "--entropy-coef", "0.2"], "swept"),
    (["--grid", "lr=1e-3", "--grid", "lr=1e-4"], "twice"),
])
def test_bad_grid_one_line_exit_2_nothing_written(tmp_path, capsys, flags, named):
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["a2c_entropy", *flags, "--results-dir", str(tmp_path / "results")])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], lines
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("flags, says", [
    (["--grid", "n_step=1,x"],
     "argument --grid: n_step=x: argument --n-step: must be an integer >= 1, got 'x'"),
    (["--grid", "n_step=1,5", "--lr", "abc"], "argument --lr: must be a number > 0, got 'abc'"),
])
def test_a_value_the_script_refuses_is_sweep_pys_error(tmp_path, capsys, flags, says):
    """The grid and the fixed flags are sweep.py's command line: its error names sweep.py (and the
    setting), not the script's parser."""
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["a2c", *flags, "--results-dir", str(tmp_path / "results")])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"sweep.py: error: {says}"], lines
    assert not (tmp_path / "results").exists()
