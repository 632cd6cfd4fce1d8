"""docs/extending.md's example, as written: a new script that trains, is swept by name and is
plotted, registered nowhere."""

import csv
import importlib
import importlib.util
import sys

from helpers import run_in_process
from quickstart import ROOT

import a2c
import plot_results
import sweep

PAGE = (ROOT / "docs" / "extending.md").read_text()


def example() -> str:
    """The page's example script: its ```python block."""
    start = PAGE.index("```python\n") + len("```python\n")
    return PAGE[start:PAGE.index("```", start)]


def test_the_example_trains_sweeps_and_plots_without_registration(tmp_path, monkeypatch, capsys):
    """The page's script in a folder, with sweep.py taken to be there too (in this process;
    tests/test_documented_commands.py runs the page's commands, each as python runs it, in a copy of
    the project): it trains, sweep.py finds it beside itself and sweeps it by name, and it is plotted."""
    (tmp_path / "reinforce_normalised.py").write_text(example())
    monkeypatch.chdir(tmp_path)  # runs/ is here
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sweep, "__file__", str(tmp_path / "sweep.py"))  # it offers the scripts beside it
    try:
        script = importlib.import_module("reinforce_normalised")
        assert run_in_process(script, "--total-steps", "3000", "--runs", "2", "--quiet") == 0
        trained = capsys.readouterr().out
        assert "wrote 2 runs to runs/CartPole-v1/reinforce_normalised-total_steps=3000" in trained
        assert sweep.main(["reinforce_normalised", "--grid", "lr=0.0005,0.002", "--runs", "1",
                           "--total-steps", "3000", "--quiet"]) == 0
    finally:
        sys.modules.pop("reinforce_normalised", None)
    name = "runs/sweeps/reinforce_normalised-total_steps=3000-lr"
    assert f"plot them: python plot_results.py --sweep {name}" in capsys.readouterr().out
    assert (tmp_path / name / "CartPole-v1/lr=0.002/seed_42.json").exists()
    assert plot_results.main(["--bootstrap-reps", "200", "--formats", "png"]) == 0
    figures = tmp_path / "runs" / "CartPole-v1" / "figures"
    assert (figures / "runs_reinforce_normalised-total_steps=3000.png").exists()
    with (figures / "summary.csv").open() as f:
        assert [row["algorithm"] for row in csv.DictReader(f)] == ["reinforce_normalised-total_steps=3000"]


def test_the_example_refuses_the_shared_flags_it_does_not_implement(tmp_path, capsys):
    """The example sums its loss itself and does not clip its gradients: ``--loss-reduction`` and
    ``--max-grad-norm`` would change nothing in its runs but their JSON, so it refuses each in one
    line and writes nothing. The scripts that implement them take them."""
    path = tmp_path / "reinforce_normalised.py"
    path.write_text(example())
    spec = importlib.util.spec_from_file_location("reinforce_normalised", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    results = tmp_path / "runs"
    for flag, value in (("--loss-reduction", "mean"), ("--max-grad-norm", "1")):
        assert run_in_process(script, flag, value, "--total-steps", "300", "--runs", "1", "--workers", "1",
                              "--eval-every", "0", "--final-eval-episodes", "0", "--quiet",
                              "--results-dir", str(results)) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        prog = "reinforce_normalised.py"
        assert len(lines) == 1 and lines[0].startswith(
            f"{prog}: error: argument {flag}: {prog} does not implement it"), lines
    assert not results.exists()
    assert "--loss-reduction" not in script.parser().format_help()
    assert not {"loss_reduction", "max_grad_norm"} & set(script.parser().hyperparameters)  # nothing to sweep
    args = a2c.parser().parse_args(["--loss-reduction", "mean", "--max-grad-norm", "0.5"])
    assert (args.loss_reduction, args.max_grad_norm) == ("mean", 0.5)
