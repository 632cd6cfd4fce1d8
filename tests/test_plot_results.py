"""plot_results on synthetic runs whose statistics are known by construction, and end to end."""

from lab.analysis import catalogue, loading, metrics

import csv
import json
import re

import numpy as np
import pytest
from helpers import run_in_process, write_run

import a2c
import plot_results as pr
import reinforce

FEW = ["--bootstrap-reps", "200"]  # resamples enough for the intervals these tests check


def test_smooth_is_a_trailing_mean():
    np.testing.assert_allclose(metrics.smooth(np.array([1.0, 2.0, 3.0, 4.0]), 2), [1.0, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(metrics.smooth(np.array([1.0, 2.0, 3.0, 4.0]), 10), [1.0, 1.5, 2.0, 2.5])


def test_grid_interpolates_between_episode_ends():
    run = loading.RunData(None, np.array([10, 20, 30]), np.array([0.0, 10.0, 20.0]))
    np.testing.assert_allclose(metrics.on_grid(run, np.array([0, 10, 15, 20, 25, 30]), window=1),
                               [0, 0, 5, 10, 15, 20])


def test_bootstrap_interval_of_two_runs_spans_them():
    # resampling two runs gives means 0, 5 or 10 with probabilities 1/4, 1/2, 1/4
    mean, low, high = metrics.mean_and_ci(np.array([[0.0, 7.0], [10.0, 7.0]]))
    np.testing.assert_allclose(mean, [5.0, 7.0])
    np.testing.assert_allclose(low, [0.0, 7.0])
    np.testing.assert_allclose(high, [10.0, 7.0])


def test_bootstrap_interval_is_inside_the_range_and_around_the_mean():
    samples = np.random.default_rng(0).normal(100, 10, size=(40, 1))
    mean, low, high = metrics.mean_and_ci(samples)
    sem = samples.std(ddof=1) / np.sqrt(40)
    assert low[0] < mean[0] < high[0]
    assert high[0] - low[0] == pytest.approx(2 * 1.96 * sem, rel=0.25)


def test_steps_to_threshold_by_construction():
    # 50 episodes of 100, then 500s: episodes 45..144 hold six 100s, mean (6*100 + 94*500)/100 = 476
    returns = np.array([100.0] * 50 + [500.0] * 120)
    run = loading.RunData(None, np.cumsum(returns).astype(int), returns)
    assert metrics.steps_to_threshold(run, 475.0) == 50 * 100 + 94 * 500
    never = loading.RunData(None, np.cumsum(returns[:60]).astype(int), returns[:60])
    assert metrics.steps_to_threshold(never, 475.0) == float("inf")


def read_summary(out_dir):
    with (out_dir / "summary.csv").open() as f:
        return {row["algorithm"]: row for row in csv.DictReader(f)}


def test_summary_and_figures_from_known_runs(tmp_path):
    write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    write_run(tmp_path, "a2c", 1, [300.0] * 20, 6000, gz=True)  # gzipped CSVs are read too
    write_run(tmp_path, "reinforce", 0, [50.0] * 130, 6000)
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--window", "5"]) == 0
    summary = read_summary(out)
    assert set(summary) == {"reinforce", "a2c"}
    assert float(summary["a2c"]["final_return_mean"]) == pytest.approx(200.0)
    assert float(summary["a2c"]["auc_mean"]) == pytest.approx(200.0)
    assert float(summary["reinforce"]["final_return_mean"]) == pytest.approx(50.0)
    assert summary["a2c"]["runs"] == "2" and summary["a2c"]["runs_never_threshold"] == "2"
    for name in ("figure1_comparison", "figure3_reinforce", "figure5_a2c"):
        assert (out / f"{name}.png").stat().st_size > 1000 and (out / f"{name}.pdf").exists()
    assert "A2C" in (out / "summary.md").read_text()


def test_incomplete_runs_are_left_out_and_counted(tmp_path):
    write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    write_run(tmp_path, "a2c", 1, [500.0] * 5, 6000, status="interrupted")
    write_run(tmp_path, "a2c", 2, [500.0] * 5, 6000, status="completed")  # stops short of 6000
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out)]) == 0
    row = read_summary(out)["a2c"]
    assert row["runs"] == "1" and row["incomplete"] == "2"
    assert float(row["final_return_mean"]) == pytest.approx(100.0)  # the 500s are not in it


@pytest.mark.parametrize("damage, problem", [
    (lambda text: text[:-5], "cut off"),
    (lambda text: "", "empty"),
    (lambda text: text.replace("\n3,300,", "\n3,301,"), "running sum"),
    (lambda text: text.replace("\n2,200,100.0,", "\n2,200,abc,"), "line 3 has a value that is not a number"),
    (lambda text: text.replace("\n2,200,100.0,", "\n2,200,100.0,7,"), "line 3 has 7 fields, the header 6"),
    (lambda text: text.replace("\n5,500,", "\n#5,500,"), "line 6 has a value that is not a number"),
    (lambda text: text.replace("episode,env_steps", "ep,steps"), "header"),
])
def test_malformed_csv_stops_with_file_and_problem(tmp_path, capsys, damage, problem):
    folder = write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    path = folder / "seed_0.csv"
    path.write_text(damage(path.read_text()))
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out)]) == 1
    err = capsys.readouterr().err
    assert str(path) in err and problem in err
    assert not out.exists()  # no figure from a damaged run


def test_missing_results_dir_is_a_usage_error(tmp_path, capsys):
    assert pr.main([*FEW, "--results-dir", str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_end_to_end_two_algorithms_then_plot(tmp_path):
    """Two scripts train (gzipped CSVs), then plot_results draws them, each run as its command line
    would, in this process (tests/test_quickstart.py runs the same steps as fresh interpreters)."""
    for script in (reinforce, a2c):
        assert run_in_process(script, "--total-steps", "3000", "--runs", "2", "--results-dir", str(tmp_path),
                              "--quiet", "--gzip", "--workers", "1") == 0
    assert pr.main([*FEW, "--results-dir", str(tmp_path)]) == 0
    figures = tmp_path / "CartPole-v1" / "figures"
    summary = read_summary(figures)
    # each in the folder its flags name (issue 32), and so in the summary
    assert set(summary) == {"reinforce-total_steps=3000", "a2c-total_steps=3000"}
    assert summary["a2c-total_steps=3000"]["runs"] == "2"
    assert (figures / "figure1_comparison.png").exists()
    assert (figures / "runs_a2c-total_steps=3000.pdf").exists()  # not the report's figure 5 of A2C


def test_runs_evaluated_only_at_their_end_draw_no_evaluation_curve(tmp_path):
    """--eval-every beyond --total-steps: one evaluation per run, no curve to draw (figure 7 goes)."""
    for seed in (0, 1):
        folder = write_run(tmp_path, "a2c", seed, [100.0] * 60, 6000)
        (folder / f"seed_{seed}.eval.csv").write_text("env_steps,mean_return\n6000,120.0\n")
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--formats", "png"]) == 0
    assert (out / "figure1_comparison.png").exists() and not (out / "figure7_evaluation.png").exists()
    (tmp_path / "CartPole-v1" / "a2c" / "seed_0.eval.csv").write_text("env_steps,mean_return\n3000,90.0\n"
                                                                       "6000,120.0\n")
    (tmp_path / "CartPole-v1" / "a2c" / "seed_1.eval.csv").write_text("env_steps,mean_return\n3000,80.0\n"
                                                                       "6000,110.0\n")
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--formats", "png"]) == 0
    assert (out / "figure7_evaluation.png").exists()  # two evaluations a run: a curve


def test_readme_block_is_replaced_by_the_generated_summary(tmp_path):
    write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- summary:start -->\nold table\n<!-- summary:end -->\nrest\n")
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out),
                    "--readme", str(readme)]) == 0
    text = readme.read_text()
    summary = (out / "summary.md").read_text()
    table = "\n".join(line for line in summary.splitlines() if line.startswith("|"))
    assert "old table" not in text and table in text
    assert summary.startswith("How to read the summary.") and "How to read" not in text  # said once a page
    assert text.startswith("intro\n") and text.endswith("rest\n")


def test_dqn_figures_and_the_best_variant(tmp_path):
    write_run(tmp_path, "dqn_naive", 0, [100.0] * 60, 6000)
    write_run(tmp_path, "dqn_replay_target", 0, [300.0] * 20, 6000)
    write_run(tmp_path, "a2c", 0, [200.0] * 30, 6000)
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--formats", "png"]) == 0
    for name in ("figure1_comparison", "figure2_dqn", "figure2b_dqn_vs_a2c", "runs_dqn_naive", "figure5_a2c"):
        assert (out / f"{name}.png").stat().st_size > 1000
    summary = read_summary(out)
    assert float(summary["dqn_replay_target"]["final_return_mean"]) == pytest.approx(300.0)
    grid = np.linspace(0, 6000, 10)
    summaries = [metrics.summarize(loading.load_algorithm(tmp_path / "CartPole-v1" / n), grid, 5, 475.0)
                 for n in ("dqn_naive", "dqn_replay_target", "a2c")]
    assert metrics.best_dqn(summaries) == "dqn_replay_target"
    assert metrics.best_dqn(summaries[::2]) == "dqn_naive"


def write_sweep(root, name, results_name, axis, values, returns_of):
    """A sweep folder as sweep.py writes it; ``returns_of[value]`` lists each seed's returns."""
    folder = root / "sweeps" / name
    settings = [f"{axis}={v}" for v in values]
    for setting, value in zip(settings, values, strict=True):
        for seed, returns in enumerate(returns_of.get(value, [])):
            write_run(folder, setting, seed, returns, 6000)
    (folder / "sweep.json").write_text(json.dumps({
        "algorithm": results_name, "results_name": results_name, "env_id": "CartPole-v1",
        "axes": {axis: values}, "settings": settings}))
    return folder


def test_sweep_summary_and_ablation_figure_from_known_runs(tmp_path, capsys):
    ac = write_sweep(tmp_path, "actor_critic-n_step", "actor_critic", "n_step", ["1", "5", "20"],
                     {"1": [[100.0] * 60, [300.0] * 20], "5": [[500.0] * 12]})  # "20" has no runs
    a2c = write_sweep(tmp_path, "a2c-n_step", "a2c", "n_step", ["1", "5"],
                      {"1": [[50.0] * 120], "5": [[200.0] * 30]})
    readme = tmp_path / "README.md"
    readme.write_text("<!-- sweep-a2c-n_step:start -->\nold\n<!-- sweep-a2c-n_step:end -->\n"
                      "<!-- sweep-actor_critic-n_step:start -->\n<!-- sweep-actor_critic-n_step:end -->\n")
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--sweep", str(ac), str(a2c), "--out-dir", str(out), "--window", "5",
                    "--formats", "png", "--readme", str(readme)]) == 0
    assert (out / "ablation_n_step.png").stat().st_size > 1000
    assert (out / "curves_actor_critic-n_step.png").exists() and (out / "curves_a2c-n_step.png").exists()
    with (out / "summary_actor_critic-n_step.csv").open() as f:
        rows = {row["setting"]: row for row in csv.DictReader(f)}
    assert list(rows) == ["n_step=1", "n_step=5", "n_step=20"]
    assert float(rows["n_step=1"]["final_return_mean"]) == pytest.approx(200.0)
    assert rows["n_step=1"]["runs"] == "2" and float(rows["n_step=5"]["final_return_mean"]) == 500.0
    assert rows["n_step=20"]["runs"] == "0" and rows["n_step=20"]["incomplete"] == "1"
    assert "n_step=20: left out, no runs" in capsys.readouterr().err
    text = readme.read_text()
    assert "old" not in text and "| n_step=5 | 1 (0) | 200.0" in text and "| n_step=20 | 0 (1) |" in text


def test_sweeps_over_different_flags_are_refused(tmp_path, capsys):
    one = write_sweep(tmp_path, "a", "a2c", "n_step", ["1"], {"1": [[100.0] * 60]})
    other = write_sweep(tmp_path, "b", "a2c", "lr", ["0.1"], {"0.1": [[100.0] * 60]})
    assert pr.main([*FEW, "--sweep", str(one), str(other), "--out-dir", str(tmp_path / "figs")]) == 2
    assert "same flags" in capsys.readouterr().err
    assert pr.main([*FEW, "--sweep", str(tmp_path / "nowhere")]) == 2
    assert "sweep.json" in capsys.readouterr().err


def test_runs_of_one_folder_of_different_total_steps_are_refused_naming_them(tmp_path, capsys):
    """The scripts never write such a folder (its flags name its runs' length); one put together by
    hand is refused."""
    write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    write_run(tmp_path, "a2c", 1, [100.0] * 30, 3000)
    assert pr.main([*FEW, "--results-dir", str(tmp_path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "--total-steps 6000: a2c seed 0" in lines[0] and "--total-steps 3000: a2c seed 1" in lines[0]
    assert not (tmp_path / "CartPole-v1" / "figures").exists()


def test_runs_of_different_lengths_are_each_drawn_over_their_own_steps(tmp_path, capsys, drawn):
    """The quick start's REINFORCE and a shorter run of docs/usage.md: one plot, each curve to its
    own end, the summary by length saying which is which, and claims only between runs of one length."""
    for name, seeds, total in (("a2c", 3, 6000), ("a2c_entropy", 3, 6000), ("actor_critic", 3, 3000),
                               ("reinforce", 3, 3000)):
        for seed in range(seeds):
            write_run(tmp_path, name, seed, [100.0 + seed] * (total // 100), total)
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--formats", "png"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0] == ("the runs are of 2 lengths, each drawn over its own steps; the summary's rows and the "
                      "claims compare runs of one length only: 6,000 steps: a2c, a2c_entropy; "
                      "3,000 steps: reinforce, actor_critic"), out
    ends = {name: end for name, _, end in drawn["figure1_comparison"]}
    assert ends == {"A2C (3 runs)": 6000, "A2C with entropy (3 runs)": 6000, "AC (3 runs)": 3000,
                    "REINFORCE (3 runs)": 3000}
    figures = tmp_path / "CartPole-v1" / "figures"
    summary = (figures / "summary.md").read_text()
    assert ("These runs are of 2 lengths (6,000 steps a run: A2C, A2C with entropy; 3,000 steps a run: "
            "REINFORCE, AC).") in summary
    assert "| algorithm | steps per run | runs (incomplete) |" in summary
    assert "| A2C | 6,000 | 3 (0) |" in summary and "| REINFORCE | 3,000 | 3 (0) |" in summary
    assert [row["total_steps"] for row in read_summary(figures).values()] == ["6000", "6000", "3000", "3000"]
    claims = (figures / "claims.md").read_text()
    assert "| A2C with entropy > A2C |" in claims and "| AC > REINFORCE |" in claims
    assert "| A2C > AC |" not in claims  # 6,000 steps against 3,000: not tested


def test_one_plot_one_set_of_figures(tmp_path, capsys):
    """A plot of fewer methods, or of runs without evaluation curves, leaves no figure of an earlier
    plot in the folder (nor its summary or claims); files it does not make stay."""
    for name in ("a2c", "a2c_entropy", "reinforce"):
        for seed in (0, 1):
            folder = write_run(tmp_path, name, seed, [100.0 + seed] * 60, 6000)
            (folder / f"seed_{seed}.eval.csv").write_text("env_steps,mean_return\n3000,90.0\n6000,120.0\n")
    write_run(tmp_path, "dqn_naive", 0, [100.0] * 60, 6000)
    figures = tmp_path / "CartPole-v1" / "figures"
    assert pr.main([*FEW, "--results-dir", str(tmp_path)]) == 0
    before = {p.name for p in figures.iterdir()}
    assert {"figure3_reinforce.png", "figure7_evaluation.pdf", "claims.md", "figure2_dqn.png"} <= before
    (figures / "agent_trained.gif").write_bytes(b"GIF89a")  # reproduce.py's, not a plot's
    capsys.readouterr()
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--algorithms", "a2c", "--formats", "png"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    after = {p.name for p in figures.iterdir()}
    assert after == {"figure1_comparison.png", "figure5_a2c.png", "figure7_evaluation.png", "summary.md",
                     "summary.csv", "performance_profiles.png", "agent_trained.gif"}
    assert last.startswith(f"wrote 6 files to {figures} (and removed {len(before) - 6} files an earlier plot "
                           "left there: claims.csv, claims.md, figure1_comparison.pdf, ")
    assert list(read_summary(figures)) == ["a2c"]
    for seed in (0, 1):  # no evaluation curve now: figure 7 goes too
        (tmp_path / "CartPole-v1" / "a2c" / f"seed_{seed}.eval.csv").unlink()
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--algorithms", "a2c", "--formats", "png"]) == 0
    assert "figure7_evaluation.png" not in {p.name for p in figures.iterdir()}


@pytest.fixture
def drawn(monkeypatch):
    """What each figure of plot_results draws, as it is saved: stem -> [(curve's label, colour, its
    last x)]."""
    from lab.analysis import figures

    from matplotlib.colors import to_hex

    class Drawn(dict):
        figures: dict = {}  # stem -> the figure itself

    seen = Drawn()
    original = figures.saver

    def saver(out_dir, formats, written):
        save = original(out_dir, formats, written)

        def recording(fig, stem):
            seen.figures[stem] = fig
            lines = [line for ax in fig.axes for line in ax.get_lines()
                     if not line.get_label().startswith("_")]  # those with a legend's entry
            seen[stem] = [(line.get_label(), to_hex(line.get_color()), line.get_xdata()[-1])
                          for line in lines]
            save(fig, stem)

        return recording

    monkeypatch.setattr(figures, "saver", saver)
    return seen


def test_every_curve_of_a_figure_has_its_own_colour_registered_or_not(tmp_path, drawn):
    """REINFORCE is tab:blue, matplotlib's first colour: a new script's folder (docs/extending.md's)
    and a folder of other flags get colours that no other curve of the figure has."""
    for name in ("reinforce", "reinforce_normalised", "a2c", "a2c-n_step=5", "zzz"):
        for seed in (0, 1):
            write_run(tmp_path, name, seed, [100.0 + seed] * 60, 6000)
    out = tmp_path / "figs"
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--formats", "png"]) == 0
    for stem in ("figure1_comparison", "performance_profiles"):
        colours = {name: colour for name, colour, _ in drawn[stem]}
        assert len(colours) == 5 and len(set(colours.values())) == 5, drawn[stem]
        assert colours["REINFORCE (2 runs)"] == "#1f77b4"  # the report's own, tab:blue
        assert colours == {name: colour for name, colour, _ in drawn["figure1_comparison"]}  # in each figure
    assert drawn["runs_reinforce_normalised"][0][1] == colours["reinforce_normalised (2 runs)"]


def test_no_spare_colour_is_a_methods_own():
    """A folder the catalogue does not know gets a spare colour: none may be a method's, or a new
    script drawn without that method looks like it (PPO, added later, took what was then the first spare)."""
    from lab.naming import Identity

    from matplotlib.colors import to_hex

    own = {to_hex(m.colour) for m in catalogue.ALGORITHMS.values()}
    assert not own & {to_hex(c) for c in catalogue.SPARE_COLOURS}
    assert to_hex(catalogue.colours([Identity("reinforce_normalised")])[0]) not in own


def test_a_folder_of_one_run_says_1_run(tmp_path, drawn):
    write_run(tmp_path, "a2c", 0, [100.0] * 60, 6000)
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--formats", "png"]) == 0
    assert [name for name, _, _ in drawn["figure1_comparison"]] == ["A2C (1 run)"]
    assert [name for name, _, _ in drawn["figure5_a2c"]] == ["each run", "the mean of 1 run"]


def test_a_folders_label_and_place_are_what_its_runs_json_records_never_its_name(tmp_path):
    """A folder is labelled, placed and coloured by the identity its runs' JSON records, whatever the
    folder is called; a folder whose JSONs record none (written before they did) is labelled by its
    name, whole: a name is never parsed back into a method and flags."""
    n_step = {"method": "a2c", "flags": {"n_step": "5"}, "setting": False}
    write_run(tmp_path, "zz-mine", 42, [20.0] * 30, 500, identity=n_step)
    write_run(tmp_path, "a2c-n_step=5", 42, [20.0] * 30, 500)  # a name, and no identity recorded
    write_run(tmp_path, "b", 42, [20.0] * 30, 500, identity={"method": "reinforce", "flags": {}})
    found = loading.load_results(tmp_path, "CartPole-v1")
    assert [(a.name, a.label) for a in found] == [
        ("b", "REINFORCE"), ("zz-mine", "A2C, n_step=5"), ("a2c-n_step=5", "a2c-n_step=5")]
    assert catalogue.colours([a.identity for a in found])[:2] == ["tab:blue", "tab:orange"]


def test_a_methods_name_selects_its_folders_or_the_error_lists_them(tmp_path, capsys):
    """--algorithms a2c where runs/ holds a2c-total_steps=10000 (the issue's case) and another A2C
    folder reads both, by name; a method with no folder there gets the folders there are."""
    short, n_step = {"total_steps": "10000"}, {"n_step": "5", "total_steps": "10000"}
    for folder, method, flags in (("a2c-total_steps=10000", "a2c", short),
                                  ("a2c-n_step=5,total_steps=10000", "a2c", n_step),
                                  ("ppo-total_steps=10000", "ppo", short)):
        write_run(tmp_path, folder, 42, [20.0] * 30, 500, identity={"method": method, "flags": flags})
    found = loading.load_results(tmp_path, "CartPole-v1", ["a2c"])
    assert [a.name for a in found] == ["a2c-n_step=5,total_steps=10000", "a2c-total_steps=10000"]
    assert pr.main(["--results-dir", str(tmp_path), "--algorithms", "dqn_target"]) == 1
    assert capsys.readouterr().err == (
        f"plot_results.py: error: {tmp_path / 'CartPole-v1'}: no runs of dqn_target; the folders of runs "
        "there: a2c-n_step=5,total_steps=10000, a2c-total_steps=10000, ppo-total_steps=10000\n")


def test_two_a2c_variants_in_their_default_folders_plot_together_told_apart(tmp_path, drawn):
    """a2c.py and a2c.py --n-step 5 into the folders their flags name, then one plot: a curve each,
    labelled by what differs, in colours of their own, and a row each in the summary."""
    flags = ["--total-steps", "2000", "--runs", "2", "--quiet", "--results-dir", str(tmp_path)]
    assert run_in_process(a2c, *flags) == 0
    assert run_in_process(a2c, *flags, "--n-step", "5") == 0  # not refused: a folder of its own
    held = sorted(p.name for p in (tmp_path / "CartPole-v1").iterdir())
    assert held == ["a2c-n_step=5,total_steps=2000", "a2c-total_steps=2000"]
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--formats", "png"]) == 0
    curves = {name: colour for name, colour, _ in drawn["figure1_comparison"]}
    assert list(curves) == ["A2C, n_step=5, total_steps=2000 (2 runs)", "A2C, total_steps=2000 (2 runs)"]
    assert list(curves.values()) == ["#ff7f0e", "#000000"]  # A2C's orange, then one no method has
    summary = (tmp_path / "CartPole-v1" / "figures" / "summary.md").read_text()
    assert "| A2C, total_steps=2000 | 2 (0) |" in summary
    assert "| A2C, n_step=5, total_steps=2000 | 2 (0) |" in summary


def test_too_few_runs_give_too_few_runs_never_a_verdict(tmp_path):
    """1 run of A2C with entropy, ending below 2 of A2C: P(X > Y) is 0, its interval [0, 0], but 1
    run against 2 is no evidence. With 3 a side the claim has a reading."""
    write_run(tmp_path, "a2c_entropy", 0, [100.0] * 60, 6000)
    for seed in (0, 1):
        write_run(tmp_path, "a2c", seed, [300.0 + seed] * 20, 6000)
    out = tmp_path / "figs"

    def reading() -> str:
        assert pr.main([*FEW, "--results-dir", str(tmp_path), "--out-dir", str(out), "--formats", "png"]) == 0
        with (out / "claims.csv").open() as f:
            return {row["claim"]: row["reading"] for row in csv.DictReader(f)}["A2C with entropy > A2C"]

    assert reading() == "too few runs"
    row = "| A2C with entropy > A2C | 1 and 2 | A2C with entropy vs A2C | 0.00 [0.00, 0.00] | too few runs |"
    assert row in (out / "claims.md").read_text()
    for seed in (1, 2):
        write_run(tmp_path, "a2c_entropy", seed, [100.0 + seed] * 60, 6000)
    write_run(tmp_path, "a2c", 2, [302.0] * 20, 6000)
    assert reading() == "contradicted"


def test_figure_7_marks_each_round_of_evaluations_not_each_point_of_the_interpolation(tmp_path, drawn):
    """Five runs evaluated 3 times each, at steps a little apart: 3 markers (each round's mean step
    and mean return), not one at each of the 11 steps the mean curve is interpolated over."""
    for seed in range(5):
        folder = write_run(tmp_path, "a2c", seed, [100.0] * 60, 6000)
        (folder / f"seed_{seed}.eval.csv").write_text(
            f"env_steps,mean_return\n{2000 + 10 * seed},50.0\n{4000 + 10 * seed},80.0\n6000,{100.0 + seed}\n")
    assert pr.main([*FEW, "--results-dir", str(tmp_path), "--formats", "png"]) == 0
    (ax,) = drawn.figures["figure7_evaluation"].axes
    marked = [line for line in ax.get_lines() if line.get_marker() not in (None, "None", "")]
    assert len(marked) == 1 and marked[0].get_linestyle() == "None"
    np.testing.assert_allclose(marked[0].get_xdata(), [2020, 4020, 6000])
    np.testing.assert_allclose(marked[0].get_ydata(), [50, 80, 102])
    (curve,) = [line for line in ax.get_lines() if line.get_label() == "A2C (5 runs)"]
    assert curve.get_marker() in (None, "None", "") and curve.get_xdata()[-1] == 6000


def contrast_with_white(colour) -> float:
    """WCAG's contrast ratio of a colour against white, from its relative luminance."""
    from matplotlib.colors import to_rgb

    linear = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in to_rgb(colour)]
    return 1.05 / (0.2126 * linear[0] + 0.7152 * linear[1] + 0.0722 * linear[2] + 0.05)


def test_every_colour_shows_on_white():
    """No pale yellow: every method's colour, the spare ones and the hues made for many folders have
    the contrast with white of the report's orange at least (2.5:1; the issue's tab:olive had 2.0)."""
    from lab.naming import Identity

    assert 2.5 < contrast_with_white("tab:orange") < 2.6 and contrast_with_white("tab:olive") < 2.1
    many = catalogue.colours([Identity(f"new_script_{i}") for i in range(40)])
    for colour in [m.colour for m in catalogue.ALGORITHMS.values()] + many:
        assert contrast_with_white(colour) >= catalogue.MIN_CONTRAST, colour


SEVEN = {  # folder: (its identity, episodes, each episode's return, evaluated along the way)
    "a2c": ({"method": "a2c", "flags": {}}, 150, 60.0, True),
    "a2c-n_step=5,total_steps=8000": ({"method": "a2c", "flags": {"n_step": "5", "total_steps": "8000"}},
                                      100, 80.0, True),
    "reinforce-total_steps=5000": ({"method": "reinforce", "flags": {"total_steps": "5000"}},
                                   100, 50.0, False),
    "actor_critic": ({"method": "actor_critic", "flags": {}}, 150, 40.0, False),
    "a2c_entropy": ({"method": "a2c_entropy", "flags": {}}, 150, 70.0, False),
    "a2c_adaptive_entropy": ({"method": "a2c_adaptive_entropy", "flags": {}}, 150, 30.0, False),
    "ppo-total_steps=15000": ({"method": "ppo", "flags": {"total_steps": "15000"}}, 150, 100.0, True),
}


def test_figures_read_at_seven_curves_of_mixed_lengths(tmp_path, drawn, capsys):
    """A new user's plot of 7 folders of 3 lengths: figure 1's legend is off the data, titles are
    short, figure 7 names the folders it leaves out (evaluated only at their end), every file the
    plot writes is one --help names, and the hint names the folder whose model it suggests."""
    for folder, (identity, episodes, value, evaluated) in SEVEN.items():
        for seed in (42, 43):
            path = write_run(tmp_path, folder, seed, [value] * episodes, int(value) * episodes,
                             identity=identity)
            if evaluated:
                (path / f"seed_{seed}.eval.csv").write_text(f"env_steps,mean_return\n10,1\n{episodes},2\n")
    (tmp_path / "CartPole-v1" / "ppo-total_steps=15000" / "seed_42.pt").write_bytes(b"")  # a model
    cheap = ["--bootstrap-reps", "20", "--grid-points", "50"]  # no interval is checked here
    assert pr.main([*cheap, "--results-dir", str(tmp_path), "--formats", "png"]) == 0
    figure = drawn.figures["figure1_comparison"]
    figure.canvas.draw()
    (ax,) = figure.axes
    assert len(drawn["figure1_comparison"]) == 7
    assert not ax.get_legend().get_window_extent().overlaps(ax.get_window_extent())
    for fig in drawn.figures.values():
        for axes in fig.axes:
            assert all(len(line) <= 70 for line in axes.get_title().splitlines()), axes.get_title()
    heading = drawn.figures["figure7_evaluation"].axes[0].get_legend().get_title().get_text()
    left_out = " ".join(heading.split("left out")[1].split())
    for name in ("REINFORCE, total_steps=5000", "AC", "A2C with entropy", "A2C with adaptive entropy"):
        assert name in left_out, (name, heading)
    assert [label for label, _, _ in drawn["figure7_evaluation"]] == [
        "A2C (2 runs)", "A2C, n_step=5, total_steps=8000 (2 runs)", "PPO, total_steps=15000 (2 runs)"]
    helped = [pattern for line in pr.__doc__.splitlines() if line.startswith("  ")
              for pattern in files_named(line.split("  ")[1])]
    for written in (tmp_path / "CartPole-v1" / "figures").iterdir():
        assert any(re.fullmatch(p, written.name) for p in helped), written.name
    model = tmp_path / "CartPole-v1" / "ppo-total_steps=15000" / "seed_42.pt"
    assert capsys.readouterr().out.strip().endswith(
        f"evaluate a model of PPO, total_steps=15000 (the highest final return of the 7 plotted): "
        f"python evaluate.py {model}")


def files_named(entry: str) -> list[str]:
    """The file names a --help entry (``figure<N>_<method>.{png,pdf}``, ``summary.md, summary.csv``,
    ``summary_<sweep>.md, .csv``) stands for, as regular expressions."""
    names, stem = [], ""
    for name in entry.split(", "):
        name = stem + name if name.startswith(".") else name
        stem = name.rsplit(".", 1)[0]
        pattern = re.escape(name).replace(r"\{png,pdf\}", "(png|pdf|svg)")
        names.append(re.sub(r"<[^>]+>", ".+", pattern.replace("\\<", "<").replace("\\>", ">")))
    return names


def arm_run(root, env_id: str, method: str, seed: int, returns: list[float],
            final_evaluation: float | None = None, total_steps: int = 5_000, length: int = 50) -> None:
    """A completed run of ``method`` at its defaults on ``env_id``: episodes of ``length`` steps."""
    folder = root / env_id / method
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["episode,env_steps,return,length"] + [f"{i},{i * length},{r},{length}"
                                                   for i, r in enumerate(returns, start=1)]
    (folder / f"seed_{seed}.csv").write_text("\n".join(lines) + "\n")
    evaluated = {} if final_evaluation is None else {"final_evaluation": {"mean_return": final_evaluation}}
    info = {"status": "completed", "env_steps": len(returns) * length,
            "config": {"total_steps": total_steps, "final_eval_episodes": 100},
            "identity": {"method": method, "flags": {}, "setting": False}, **evaluated}
    (folder / f"seed_{seed}.json").write_text(json.dumps(info))


def test_the_arms_tables_read_each_method_against_dqn_and_ppo_against_published(tmp_path):
    """Runs whose answers are known by hand: on Reacher every A2C run ends above every DQN run
    (P = 1, its interval [1, 1]: supported); on CartPole every one below (0: contradicted); 2 PPO
    runs against 3 of DQN are too few; Pusher has no runs. PPO's table: the mean and std of the last
    100 episodes (-8 and -6: -7 ± 1) and of the final evaluations (-5 and -3: -4 ± 1)."""
    from lab.analysis import arms

    for seed in range(3):
        arm_run(tmp_path, "Reacher-v5", "a2c", seed, [-50.0] * 10 + [-5.0 - seed] * 100)  # the last 100 count
        arm_run(tmp_path, "Reacher-v5", "dqn_replay_target", seed, [-10.0 - seed] * 100)
        arm_run(tmp_path, "CartPole-v1", "a2c", seed, [100.0 + seed] * 100)
        arm_run(tmp_path, "CartPole-v1", "dqn_replay_target", seed, [300.0] * 100)
    for seed, (last, evaluated) in enumerate([(-8.0, -5.0), (-6.0, -3.0)]):  # of 150 episodes, 100 count
        arm_run(tmp_path, "Reacher-v5", "ppo", seed, [-40.0] * 50 + [last] * 100, evaluated, 7_500)
    claims = {(c.x, c.env_id): c for c in arms.against_dqn(tmp_path, ["Reacher-v5", "Pusher-v5"], reps=200)}
    assert len(claims) == 6 * 3
    assert claims["a2c", "Reacher-v5"].estimate == (1.0, 1.0, 1.0)
    assert claims["a2c", "Reacher-v5"].reading == "supported" and claims["a2c", "Reacher-v5"].runs == (3, 3)
    assert claims["a2c", "CartPole-v1"].estimate == (0.0, 0.0, 0.0)
    assert claims["a2c", "CartPole-v1"].reading == "contradicted"
    # PPO's runs are of another length than DQN's: not compared
    assert claims["ppo", "Reacher-v5"].reading == "no runs" and claims["ppo", "Reacher-v5"].runs == (2, 3)
    assert claims["a2c", "Pusher-v5"].reading == claims["reinforce", "CartPole-v1"].reading == "no runs"
    table = arms.claims_table(list(claims.values()))
    assert "| A2C > DQN + replay + target network | Reacher-v5 | 3 | 1.00 [1.00, 1.00] | supported |" in table
    assert "| A2C > DQN + replay + target network | Pusher-v5 | 0 | - | no runs |" in table
    for seed in range(3):  # PPO of DQN's length, 2 runs: a value, but too few for a reading
        arm_run(tmp_path, "Reacher-v5", "dqn_replay_target", seed, [-10.0 - seed] * 150, total_steps=7_500)
    ppo = next(c for c in arms.against_dqn(tmp_path, ["Reacher-v5"], reps=200) if c.x == "ppo")
    assert ppo.estimate[0] == 1.0 and ppo.reading == "too few runs"
    ppo_rows = arms.ppo_table(tmp_path, ["Reacher-v5", "Pusher-v5"]).splitlines()
    assert ppo_rows[2] == ("| Reacher-v5 | 7,500 | -7.00 ± 1.00 (2) | -4.00 ± 1.00 (2, 100 episodes each) | "
                           "-4.65 ± 0.96 at 8M |")
    assert ppo_rows[3] == "| Pusher-v5 | - | no runs | no runs | -40.38 ± 7.15 at 1M; -30.35 ± 6.43 at 8M |"
