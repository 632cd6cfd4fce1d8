"""compare.py: identical runs, runs that differ but agree, runs that differ clearly; and what
Welch's test can detect with 5 and with 20 runs a side."""

from lab.analysis import compare
from lab.naming import Identity

import json
import shutil

import numpy as np
import pytest
from helpers import ROOT, run_in_process, write_run

import a2c


def runs(root, name, finals, seeds=(42, 43, 44, 45, 46), noise_seed=0):
    """Five runs whose final returns (the mean of their last 100 episodes) are ``finals``."""
    rng = np.random.default_rng(noise_seed)
    for seed, final in zip(seeds, finals, strict=True):
        early = rng.integers(10, 60, size=150).astype(float)
        late = np.full(100, float(final))
        write_run(root, name, seed, [*early, *late], total_steps=1)


@pytest.mark.parametrize("text, expected", [
    ("episode,return,wall_seconds\n1,10.0,0.512\n2,12.0,0.734\n", ["episode,return", "1,10.0", "2,12.0"]),
    ("episode,wall_seconds,return\n1,0.512,10.0\n", ["episode,return", "1,10.0"]),  # not last
    ("episode,return,wall_seconds\n1,10.0,0.512,7\n", ["episode,return", "1,10.0,7"]),  # a field too many
    ("episode,return,wall_seconds\n1,10.0,0.512,7\n2,12.0\n",  # one too many, one short: as many in all
     ["episode,return", "1,10.0,7", "2,12.0"]),
    ("episode,return\n1,10.0\n", ["episode,return", "1,10.0"]),  # no wall time
])
def test_rows_leave_out_the_wall_time_and_nothing_else(tmp_path, text, expected):
    path = tmp_path / "seed_42.csv"
    path.write_text(text)
    assert compare.rows(path) == expected


def test_identical_runs_are_identical(tmp_path):
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305])
    shutil.copytree(tmp_path / "committed", tmp_path / "reproduced")
    (v,) = compare.compare(tmp_path / "reproduced", tmp_path / "committed", "CartPole-v1")
    assert v.identical and v.verdict == "identical" and v.p_value == 1.0 and v.runs == (5, 5)


def test_a_reproduction_of_the_first_seeds_is_compared_with_those_seeds(tmp_path):
    """The report's 5 seeds against 8 committed ones: identical to the first 5; other rows for
    them are tested against those 5 alone."""
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305, 100, 110, 120], seeds=range(42, 50))
    runs(tmp_path / "reproduced", "a2c", [300, 320, 310, 290, 305])
    (v,) = compare.compare(tmp_path / "reproduced", tmp_path / "committed", "CartPole-v1")
    assert v.identical and v.runs == (5, 5)
    runs(tmp_path / "other", "a2c", [305, 298, 315, 311, 296], noise_seed=1)
    (v,) = compare.compare(tmp_path / "other", tmp_path / "committed", "CartPole-v1")
    assert v.verdict == "agrees" and v.committed[0] == np.mean([300, 320, 310, 290, 305])


def test_other_rows_from_the_same_distribution_agree(tmp_path):
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305], noise_seed=0)
    runs(tmp_path / "reproduced", "a2c", [305, 298, 315, 311, 296], noise_seed=1)
    (v,) = compare.compare(tmp_path / "reproduced", tmp_path / "committed", "CartPole-v1")
    assert not v.identical and v.verdict == "agrees" and v.p_value > 0.05
    assert v.committed[0] == np.mean([300, 320, 310, 290, 305])


def test_a_shifted_mean_differs(tmp_path):
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305])
    runs(tmp_path / "reproduced", "a2c", [450, 470, 460, 440, 455], noise_seed=1)
    (v,) = compare.compare(tmp_path / "reproduced", tmp_path / "committed", "CartPole-v1")
    assert v.verdict == "differs" and v.p_value < 0.001
    table = compare.table([v])
    assert "| A2C | 5 / 5 | differ |" in table and "differs |" in table


def test_welch_p_value_by_hand_and_constant_samples():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0])
    # by hand: means 2 and 4, variances 1 and 4, se = sqrt(1/3 + 4/3), t = -2 / se, Welch df 2.94
    se = np.sqrt(1 / 3 + 4 / 3)
    df = (1 / 3 + 4 / 3) ** 2 / ((1 / 3) ** 2 / 2 + (4 / 3) ** 2 / 2)
    from scipy import stats
    assert compare.welch_p_value(a, b) == 2 * stats.t.sf(2 / se, df)
    assert compare.welch_p_value(np.full(5, 500.0), np.full(5, 500.0)) == 1.0
    assert compare.welch_p_value(np.full(5, 500.0), np.full(5, 499.0)) == 0.0


@pytest.mark.parametrize("n, low, high", [(5, 1.9, 2.2), (20, 0.85, 0.97)])  # the committed 5 and 20 seeds
def test_the_detectable_difference_is_what_a_simulation_detects(n, low, high):
    """With n runs a side, a shift of d standard deviations is rejected about 80% of the time."""
    d = compare.detectable_difference(n)
    assert low < d < high
    rng = np.random.default_rng(0)
    trials = 4000
    rejected = sum(compare.welch_p_value(rng.normal(d, 1, n), rng.normal(0, 1, n)) < 0.05
                   for _ in range(trials))
    # Welch's test is slightly less powerful than the pooled test the formula assumes
    assert 0.72 < rejected / trials < 0.82


def set_config(root, name, **flags) -> None:
    """Give every run of ``root``'s folder ``name`` these flags in its JSON's configuration."""
    for meta in (root / "CartPole-v1" / name).glob("seed_*.json"):
        info = json.loads(meta.read_text())
        info["config"].update(flags)
        meta.write_text(json.dumps(info))


def test_runs_of_other_flags_are_refused_in_one_line_naming_each_flag(tmp_path, capsys):
    """The issue's case: n-step 5 runs, shorter, against n-step 1 runs (50k and 1M steps there; 20k
    and 30k here, which these runs reach). Not a verdict, but one line naming both flags;
    --allow-different-flags compares them, and says so."""
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305])
    runs(tmp_path / "reproduced", "a2c", [305, 298, 315, 311, 296], noise_seed=1)
    set_config(tmp_path / "committed", "a2c", n_step=1, total_steps=30_000, lr=5e-4, seed=1,
               results_dir="results", gzip=True)
    set_config(tmp_path / "reproduced", "a2c", n_step=5, total_steps=20_000, lr=5e-4, seed=2,
               results_dir="runs", gzip=False)  # the seed and where they are: not flags of the runs
    folders = [str(tmp_path / "reproduced"), str(tmp_path / "committed")]
    assert compare.main(folders) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and not captured.out, lines
    # these two alone, in order: not lr (the same), nor gzip, results_dir or seed (not flags of the runs)
    assert ("A2C: n_step 5 reproduced, 1 committed, total_steps 20000 reproduced, 30000 committed; "
            "compare runs of the same flags, or --allow-different-flags") in lines[0]
    assert compare.main([*folders, "--allow-different-flags"]) == 0
    out = capsys.readouterr().out
    assert "| A2C | 5 / 5 | differ |" in out and "agrees |" in out
    assert out.strip().endswith("Not like with like, compared as asked (--allow-different-flags): A2C: "
                                "n_step 5 reproduced, 1 committed, total_steps 20000 reproduced, 30000 "
                                "committed.")


def test_runs_of_the_same_flags_but_the_seed_are_compared(tmp_path, capsys):
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305])
    shutil.copytree(tmp_path / "committed", tmp_path / "reproduced")
    set_config(tmp_path / "committed", "a2c", n_step=1, results_dir="results")
    set_config(tmp_path / "reproduced", "a2c", n_step=1, results_dir="runs/reproduction")
    assert compare.main([str(tmp_path / "reproduced"), str(tmp_path / "committed")]) == 0
    assert "Not like with like" not in capsys.readouterr().out


def test_a_flag_added_since_the_committed_runs_and_left_off_is_no_difference(tmp_path, capsys):
    """The committed A2C runs were made before --gae-lambda existed: their JSONs do not record it. A
    reproduction at the same flags records it as off (null), which is what those runs did, so they
    compare; planning's check of a run's configuration takes a missing flag and null alike too. Set
    to a value, it is a flag that differs."""
    committed = json.loads((ROOT / "results" / "CartPole-v1" / "a2c" / "seed_42.json").read_text())["config"]
    assert "gae_lambda" not in committed  # made before the flag
    parser = a2c.parser()
    fresh = parser.jobs(a2c.train, parser.parse_args(["--results-dir", "runs/reproduction", "--gzip"]),
                        identity=Identity("a2c"))[0].config()  # what reproduce.py's A2C run records
    assert fresh["gae_lambda"] is None
    runs(tmp_path / "committed", "a2c", [300, 320, 310, 290, 305])
    runs(tmp_path / "reproduced", "a2c", [305, 298, 315, 311, 296], noise_seed=1)
    for root, config in (("committed", committed), ("reproduced", fresh)):  # of runs as long as these
        set_config(tmp_path / root, "a2c", **{**config, "total_steps": 1})
    folders = [str(tmp_path / "reproduced"), str(tmp_path / "committed")]
    assert compare.main(folders) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "| A2C | 5 / 5 | differ |" in out and "Not like with like" not in out
    set_config(tmp_path / "reproduced", "a2c", gae_lambda=0.95)
    assert compare.main(folders) == 1
    assert "A2C: gae_lambda 0.95 reproduced, not recorded committed" in capsys.readouterr().err


def test_two_variants_compare_from_their_default_folders(tmp_path, capsys):
    """a2c.py and a2c.py --n-step 5, each into the folder its flags name: compare.py takes the two
    folders, names the one flag that sets them apart, and words the table for them (their labels,
    not "reproduced / committed"). A method's name selects its folder, or the error lists them."""
    flags = ["--total-steps", "1500", "--runs", "2", "--quiet", "--results-dir", str(tmp_path),
             "--final-eval-episodes", "0", "--workers", "1"]
    assert run_in_process(a2c, *flags) == 0 and run_in_process(a2c, *flags, "--n-step", "5") == 0
    root = tmp_path / "CartPole-v1"
    variant = root / "a2c-final_eval_episodes=0,n_step=5,total_steps=1500"
    default = root / "a2c-final_eval_episodes=0,total_steps=1500"
    capsys.readouterr()
    assert compare.main([str(variant), str(default)]) == 0
    out = capsys.readouterr().out.splitlines()
    a = "A2C, final_eval_episodes=0, n_step=5, total_steps=1500"
    b = "A2C, final_eval_episodes=0, total_steps=1500"
    assert out[0] == f"{a} ({variant}) against {b} ({default}); the flags that differ: n_step 5 against 1."
    assert out[2] == (f"| runs ({a} / {b}) | rows | final return, {a} [95% CI] | final return, {b} [95% CI] "
                      "| Welch's t-test p | verdict |")
    assert out[4].startswith("| 2 / 2 | differ | ")
    assert "reproduced" not in "\n".join(out) and "committed" not in "\n".join(out)
    assert compare.main([str(root / "a2c"), str(default)]) == 2  # a2c names both folders
    assert capsys.readouterr().err == (f"compare.py: error: {root}: a2c names 2 folders of runs, "
                                       f"{variant.name}, {default.name}: name one of them\n")
    assert compare.main([str(root / "ppo"), str(default)]) == 2
    assert capsys.readouterr().err == (f"compare.py: error: {root}: no runs of ppo; the folders of runs "
                                       f"there: {variant.name}, {default.name}\n")
