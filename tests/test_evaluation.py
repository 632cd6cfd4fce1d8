"""Evaluation during training, saved models and evaluate.py: what they write, that they repeat,
and that they leave training alone."""

from lab import envs, evaluation, streams
from lab.engine.evaluation_schedule import EvaluationSchedule

import os
import sys

import numpy as np
import pytest
import torch
from helpers import folder_of, read_json, read_rows, run_in_process, run_script, without_wall_time
from torch import nn

import a2c
import dqn
import evaluate
from common import StackedMLP

RUN = ["--total-steps", "3000", "--runs", "2", "--eval-every", "1000", "--quiet"]
DQN_RUN = ["--learning-starts", "500", "--train-freq", "4"]
WITHOUT = ["--eval-every", "0", "--final-eval-episodes", "0"]  # no evaluation
FLAGS = {"a2c": (a2c, RUN), "dqn_replay_target": (dqn, [*RUN, *DQN_RUN])}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A2C and DQN runs with evaluations every 1000 steps, and the same without any evaluation."""
    root = tmp_path_factory.mktemp("evaluated")
    for module, flags in FLAGS.values():
        assert run_in_process(module, *flags, "--results-dir", str(root / "with")) == 0
        assert run_in_process(module, *flags, *WITHOUT, "--results-dir", str(root / "without")) == 0
    return root


def folder(root, where, algorithm):
    """The folder of ``algorithm``'s runs of the fixture, made with evaluations or ``without``."""
    module, flags = FLAGS[algorithm]
    return folder_of(module, root / where, *flags, *(WITHOUT if where == "without" else []))


@pytest.mark.parametrize("algorithm", ["a2c", "dqn_replay_target"])
def test_evaluation_rows_one_per_eval_every_and_the_final_one(trained, algorithm):
    runs = folder(trained, "with", algorithm)
    for seed in (42, 43):
        rows = read_rows(runs / f"seed_{seed}.eval.csv")
        steps = [int(r["env_steps"]) for r in rows]
        training = read_rows(runs / f"seed_{seed}.csv")
        assert len(rows) == 3  # after 1000 and 2000 steps, then the final one
        assert 1000 <= steps[0] < 2000 <= steps[1] < 3000 <= steps[2] == int(training[-1]["env_steps"])
        info = read_json(runs / f"seed_{seed}.json")
        final = info["final_evaluation"]
        assert final["episodes"] == 100 and final["env_steps"] == steps[2]
        assert float(rows[-1]["mean_return"]) == final["mean_return"]
        assert min(float(r["min_return"]) for r in rows) >= 1  # CartPole: at least one step


@pytest.mark.parametrize("algorithm", ["a2c", "dqn_replay_target"])
def test_evaluation_leaves_the_training_rows_alone(trained, algorithm):
    for seed in (42, 43):
        with_eval = read_rows(folder(trained, "with", algorithm) / f"seed_{seed}.csv")
        without = read_rows(folder(trained, "without", algorithm) / f"seed_{seed}.csv")
        assert without_wall_time(with_eval) == without_wall_time(without)
    assert not (folder(trained, "without", algorithm) / "seed_42.eval.csv").exists()


def test_evaluation_is_deterministic_whatever_the_batch(tmp_path, monkeypatch):
    """Seed 43 alone gives the evaluation rows it gave as the second of two runs trained in one
    batch (``--workers 1``) and evaluated together: evaluated after every update (``--eval-every
    1``), the two are due together until one of them completes, and they act in one pool, each
    beside the other."""
    together = []
    evaluate = EvaluationSchedule.evaluate

    def counted(self, runs, *args):
        together.append(len(runs) > 1)
        return evaluate(self, runs, *args)

    monkeypatch.setattr(EvaluationSchedule, "evaluate", counted)
    flags = ["--total-steps", "300", "--eval-every", "1", "--eval-episodes", "3",
             "--final-eval-episodes", "5", "--workers", "1", "--quiet"]
    assert run_in_process(a2c, *flags, "--runs", "2", "--results-dir", str(tmp_path / "two")) == 0
    assert sum(together) >= 10  # the two runs' evaluations, side by side
    assert run_in_process(a2c, *flags, "--runs", "1", "--seed", "43",
                          "--results-dir", str(tmp_path / "one")) == 0
    two, one = (folder_of(a2c, tmp_path / where, *flags) for where in ("two", "one"))
    alone = (one / "seed_43.eval.csv").read_text()
    assert alone == (two / "seed_43.eval.csv").read_text()
    assert alone.count("\n") > 10 and len(set(alone.splitlines()[1:])) > 1  # many evaluations, not all alike


@pytest.mark.parametrize("algorithm", ["a2c", "dqn_replay_target"])
def test_a_saved_model_reloads_and_acts_as_the_trained_networks(trained, algorithm, capsys):
    """evaluate.py, from the model alone, repeats the run's final evaluation (100 episodes, the
    run's seed): the same actions at every step. A plain nn.Sequential agrees with it."""
    path = folder(trained, "with", algorithm) / "seed_43.pt"
    model = torch.load(path, weights_only=True)
    assert model["env_id"] == "CartPole-v1" and model["seed"] == 43 and model["algorithm"] == path.parent.name
    assert evaluate.main([str(path)]) == 0
    printed = capsys.readouterr().out
    final = read_json(path.with_suffix(".json"))["final_evaluation"]
    assert f"{path}: mean {final['mean_return']:.1f} ± {final['std_return']:.1f} over 100 episodes (greedy)" \
        in printed
    layers = model["networks"][model["actor"]]
    hidden = layers["0.weight"].shape[0]
    plain = nn.Sequential(nn.Linear(4, hidden), nn.ReLU(), nn.Linear(hidden, 2))
    plain.load_state_dict(layers)
    obs = np.random.default_rng(0).normal(size=(1, 1000, 4)).astype(np.float32)
    stacked = StackedMLP.from_linear_states([layers]).outputs_of(obs, np.array([0]))
    np.testing.assert_allclose(plain(torch.from_numpy(obs)).detach().numpy(), stacked, rtol=1e-5, atol=1e-6)


def test_evaluate_json_and_sampling_repeat_for_a_seed(trained, tmp_path, capsys):
    runs = folder(trained, "with", "a2c")
    for name in ("a.json", "b.json"):
        assert evaluate.main([str(runs), "--episodes", "5", "--seed", "7", "--sample",
                              "--json", str(tmp_path / name)]) == 0
    assert (tmp_path / "a.json").read_text() == (tmp_path / "b.json").read_text()
    results = read_json(tmp_path / "a.json")
    assert [r["seed"] for r in results] == [7, 7] and all(r["actions"] == "sampled" for r in results)
    assert capsys.readouterr().out.count("over 5 episodes (sampled)") == 4


@pytest.mark.parametrize("episodes", [7, 20])  # 14 episodes stepped as a few, 40 as many (lab.cartpole)
def test_the_fast_cartpole_plays_the_episodes_of_the_envs_one_by_one(episodes, monkeypatch):
    net = StackedMLP([4, 16, 2], [torch.Generator().manual_seed(s) for s in (1, 2)])
    seeds = [streams.episode_seeds(s, 3, episodes) for s in (1, 2)]
    vector = evaluation.Evaluator("CartPole-v1")
    monkeypatch.setattr(envs, "is_plain_cartpole", lambda env: False)
    single = evaluation.Evaluator("CartPole-v1")
    results = [e.play(evaluation.chooser(net, np.arange(2), False), seeds) for e in (vector, single)]
    for a, b in zip(*results, strict=True):
        assert np.array_equal(a.returns, b.returns) and np.array_equal(a.lengths, b.lengths)
    assert results[0][0].returns.std() > 0  # the seeds give different episodes


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_has_a_frame_per_step(trained, tmp_path, suffix):
    """MP4: one frame per step. GIF: one frame's time per step (the GIF writer merges a frame into
    the one before when they are the same picture)."""
    import imageio.v2 as imageio
    from PIL import Image

    video = tmp_path / f"agent{suffix}"
    path = folder(trained, "with", "a2c") / "seed_42.pt"
    assert evaluate.main([str(path), "--episodes", "1", "--video", str(video), "--json",
                          str(tmp_path / "one.json"), "--video-scale", "0.5"]) == 0
    length = read_json(tmp_path / "one.json")[0]["mean_length"]
    assert length > 1
    if suffix == ".mp4":
        frames = imageio.mimread(video, memtest=False)
        assert len(frames) == length and frames[0].shape[:2] == (200, 300)  # CartPole renders 600 x 400
    else:
        with Image.open(video) as gif:
            durations = []
            for index in range(gif.n_frames):
                gif.seek(index)
                durations.append(gif.info["duration"])
        assert sum(durations) == pytest.approx(length * 1000 / 50, abs=gif.n_frames)  # 50 fps


def test_each_hint_names_a_video_of_its_own_and_a_replaced_video_says_so(trained, tmp_path, capsys):
    """Every model's hint named runs/agent.gif, and a second video replaced the first without a word."""
    runs = folder(trained, "with", "a2c")
    for seed in (42, 43):
        assert evaluate.main([str(runs / f"seed_{seed}.pt"), "--episodes", "1"]) == 0
    hints = [line for line in capsys.readouterr().out.splitlines() if line.startswith("watch it: ")]
    assert hints == [f"watch it: python evaluate.py {runs / f'seed_{seed}.pt'} --video "
                     f"runs/videos/CartPole-v1/{runs.name}/seed_{seed}.gif" for seed in (42, 43)]
    video = tmp_path / "agent.gif"
    assert evaluate.main([str(runs / "seed_42.pt"), "--video", str(video), "--video-scale", "0.2"]) == 0
    assert f"\nwrote {video}: the first" in capsys.readouterr().out  # a new file: nothing replaced
    assert evaluate.main([str(runs / "seed_43.pt"), "--video", str(video), "--video-scale", "0.2"]) == 0
    assert f"\nwrote {video} (it replaces the file that was there): the first" in capsys.readouterr().out


@pytest.mark.parametrize("make_args, named", [
    (lambda root: ["/no/such/model.pt"], "no such file"),
    (lambda root: [str(root / "seed_42.json")], "not a model"),
    (lambda root: [str(root / "seed_42.pt"), "--env-id", "Acrobot-v1"], "trained on CartPole-v1, not on"),
    (lambda root: [str(root / "seed_42.pt"), "--video", "agent.avi"], ".gif or .mp4"),
    (lambda root: [str(root), "--video", "agent.gif"], "renders one model, not 2"),
])
def test_bad_input_is_one_line_and_exit_2(trained, capsys, make_args, named):
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main(make_args(folder(trained, "with", "a2c")))
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], lines
    assert "Error" not in lines[0], lines  # no exception's class name


def test_bad_input_through_the_command_line_has_no_traceback(trained):
    result = run_script("evaluate.py", str(folder(trained, "with", "a2c") / "seed_42.json"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_tensorboard_gets_the_rows_and_the_evaluations(trained, tmp_path):
    if not os.environ.get("REQUIRE_RAY"):  # CI sets it: the optional requirements are there
        pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    assert run_in_process(a2c, *RUN, "--tensorboard", "--results-dir", str(tmp_path)) == 0
    runs = folder_of(a2c, tmp_path, *RUN)
    board = EventAccumulator(str(runs / "tensorboard" / "seed_42"))
    board.Reload()
    rows = read_rows(runs / "seed_42.csv")
    returns = board.Scalars("train/episode_return")
    assert [e.step for e in returns] == [int(r["env_steps"]) for r in rows]
    assert [e.value for e in returns] == pytest.approx([float(r["return"]) for r in rows])
    assert len(board.Scalars("eval/mean_return")) == 2 and len(board.Scalars("eval/final_mean_return")) == 1
    alone = read_rows(folder(trained, "with", "a2c") / "seed_42.csv")
    assert without_wall_time(rows) == without_wall_time(alone)  # the same training


def test_tensorboard_missing_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)
    assert run_in_process(a2c, *RUN, "--tensorboard", "--results-dir", str(tmp_path / "r")) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "requirements-tensorboard.txt" in lines[0]
    assert not (tmp_path / "r").exists()
