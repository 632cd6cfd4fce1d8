"""Each script through its command line: what it writes, reproducibility, and learning."""

import numpy as np
import pytest
from helpers import read_json, read_rows, run_script, without_wall_time

SCRIPTS = ["reinforce", "actor_critic", "a2c", "a2c_entropy"]


@pytest.mark.parametrize("algorithm", SCRIPTS)
def test_smoke_run_writes_consistent_csv_and_json(tmp_path, algorithm):
    result = run_script(f"{algorithm}.py", "--total-steps", "3000", "--runs", "1", "--seed", "5",
                        "--results-dir", str(tmp_path), "--quiet")
    assert result.returncode == 0, result.stderr
    folder = tmp_path / "CartPole-v1" / algorithm
    rows = read_rows(folder / "seed_5.csv")
    assert list(rows[0])[:4] == ["episode", "env_steps", "return", "length"]
    lengths = np.array([int(r["length"]) for r in rows])
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    assert [int(r["env_steps"]) for r in rows] == list(np.cumsum(lengths))
    assert [float(r["return"]) for r in rows] == list(lengths.astype(float))  # CartPole: +1 per step
    # the run ends with the first episode that finishes at or after --total-steps
    assert int(rows[-1]["env_steps"]) >= 3000 > int(rows[-2]["env_steps"])
    info = read_json(folder / "seed_5.json")
    assert info["status"] == "completed"
    assert info["env_steps"] == int(rows[-1]["env_steps"]) and info["episodes"] == len(rows)
    assert info["config"]["seed"] == 5 and info["config"]["lr"] == 5e-4
    assert "torch" in info["versions"]


def test_same_seed_same_rows_different_seed_different_rows(tmp_path):
    common_args = ["--total-steps", "4000", "--runs", "1", "--quiet"]
    for name, seed in [("a", "1"), ("b", "1"), ("c", "2")]:
        result = run_script("a2c.py", *common_args, "--seed", seed, "--results-dir", str(tmp_path / name))
        assert result.returncode == 0, result.stderr
    a, b = (without_wall_time(read_rows(tmp_path / n / "CartPole-v1/a2c/seed_1.csv")) for n in "ab")
    c = without_wall_time(read_rows(tmp_path / "c" / "CartPole-v1/a2c/seed_2.csv"))
    assert a == b
    assert a != c


def test_rows_do_not_depend_on_the_number_of_workers(tmp_path):
    for workers in ("1", "2"):
        result = run_script("actor_critic.py", "--total-steps", "2000", "--runs", "2", "--workers", workers,
                            "--results-dir", str(tmp_path / workers), "--quiet")
        assert result.returncode == 0, result.stderr
    for seed in (42, 43):
        one, two = (without_wall_time(read_rows(tmp_path / w / f"CartPole-v1/actor_critic/seed_{seed}.csv"))
                    for w in ("1", "2"))
        assert one == two


def test_a2c_entropy_learns_clearly_above_random(tmp_path):
    """A random policy lasts about 22 steps on CartPole; 30k steps of A2C+entropy reach far more."""
    result = run_script("a2c_entropy.py", "--total-steps", "30000", "--runs", "1", "--results-dir",
                        str(tmp_path), "--quiet")
    assert result.returncode == 0, result.stderr
    returns = [float(r["return"]) for r in read_rows(tmp_path / "CartPole-v1/a2c_entropy/seed_42.csv")]
    assert np.mean(returns[-20:]) > 44
    assert np.mean(returns[-20:]) > 2 * np.mean(returns[:20])
