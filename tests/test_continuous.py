"""Gaussian policies for Box actions, the environments beyond CartPole, and the spaces refused."""

from lab import cli, evaluation
from lab.analysis import compare, loading, metrics

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import ROOT, folder_of, make_runs, read_json, read_rows, run_command, run_in_process
from torch.distributions import Normal

import a2c
import a2c_adaptive_entropy
import a2c_entropy
import actor_critic
import common
import dqn
import evaluate
import plot_results as pr
import reinforce
import reproduce

POLICY_GRADIENT = [reinforce, actor_critic, a2c, a2c_entropy, a2c_adaptive_entropy]


def gaussian(means: list[list[float]], stds: list[list[float]], obs_dim: int = 3) -> common.GaussianPolicy:
    """Gaussian policies whose mean is the same in every state: run r's are ``means[r]``."""
    policy = common.GaussianPolicy(obs_dim, len(means[0]), 8, [torch.Generator().manual_seed(r)
                                                              for r in range(len(means))])
    with torch.no_grad():
        for w in policy.mean.weights:
            w.zero_()
        policy.mean.biases[-1].copy_(torch.tensor(means))
        policy.log_std.copy_(torch.tensor(stds).log())
    return policy


def test_the_gaussian_log_probability_and_entropy_are_the_hand_worked_ones():
    # mu = (0.5, -1), sigma = (2, 0.5), a = (1.5, -1): log N(a_i; mu_i, sigma_i) =
    # -(a_i - mu_i)^2 / (2 sigma_i^2) - log sigma_i - log(2 pi) / 2
    policy = gaussian([[0.5, -1.0]], [[2.0, 0.5]])
    dist = common.distribution(policy, torch.zeros(1, 1, 3), None)
    log_2pi = math.log(2 * math.pi)
    by_hand = (-1 / 8 - math.log(2) - log_2pi / 2) + (0 - math.log(0.5) - log_2pi / 2)
    assert dist.log_prob(torch.tensor([[[1.5, -1.0]]])).item() == pytest.approx(by_hand, rel=1e-6)
    # the report's H = 1/2 log(2 pi e sigma^2), summed over the dimensions
    formula = sum(0.5 * math.log(2 * math.pi * math.e * s**2) for s in (2.0, 0.5))
    assert dist.entropy().item() == pytest.approx(formula, rel=1e-6)
    normal = Normal(torch.tensor([0.5, -1.0]), torch.tensor([2.0, 0.5]))
    assert dist.entropy().item() == pytest.approx(normal.entropy().sum().item(), rel=1e-6)
    assert dist.entropy().shape == (1, 1)  # one value per step, over the action's dimensions


def test_an_update_on_the_entropy_bonus_alone_raises_the_log_standard_deviation():
    policy = gaussian([[0.0, 0.0]], [[0.6, 0.6]])
    before = policy.log_std.detach().clone()
    optimizer = common.Adam([policy.log_std], lr=np.array([0.01]))
    observations = torch.randn(1, 10, 3)
    bonus = common.distribution(policy, observations, None).entropy().sum()
    optimizer.zero_grad()
    (-0.01 * bonus).backward()  # a2c_entropy's loss with no advantage term: - beta * sum_t H
    assert all(p.grad is None for p in policy.mean.parameters())  # H does not depend on the mean
    optimizer.step([0])
    assert torch.all(policy.log_std > before)
    np.testing.assert_allclose((policy.log_std.detach() - before).numpy(), 0.01, rtol=1e-4)  # first step: lr


class Recorder(gym.Wrapper):
    """Keeps the actions the environment receives."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.received = []

    def step(self, action):
        self.received.append(np.array(action, copy=True))
        return super().step(action)


def test_box_actions_are_sampled_around_the_mean_and_clipped_to_the_bounds(tmp_path):
    runs = make_runs(a2c, tmp_path, "--env-id", "Pendulum-v1", "--runs", "2", "--total-steps", "400")
    runs.envs.envs = [Recorder(env) for env in runs.envs.envs]
    policy = gaussian([[100.0], [0.0]], [[0.1], [0.5]])  # run 0 far above Pendulum's bound of 2
    episodes = next(runs.episodes(policy))
    sampled = episodes.actions.numpy()  # (2, 256, 1): what log pi is taken of
    assert episodes.actions.dtype == torch.float32 and sampled.shape == (2, 256, 1)
    assert np.all(np.abs(sampled[0, :200] - 100.0) < 1.0)  # the sample itself, not clipped
    received = [np.concatenate(env.received) for env in runs.envs.envs]
    assert np.all(received[0] == 2.0)  # clipped to the Box's high bound
    assert np.array_equal(received[1], np.clip(sampled[1, :200, 0], -2, 2))
    assert 0.4 < sampled[1, :200].std() < 0.6  # sigma = 0.5
    evaluator = evaluation.Evaluator("Pendulum-v1")
    evaluator.pool.envs = [Recorder(gym.make("Pendulum-v1"))]
    low = gaussian([[-9.0]], [[0.5]])
    evaluator.play(evaluation.chooser(low, np.array([0]), True), [[1]])
    assert np.all(np.concatenate(evaluator.pool.envs[0].received) == -2.0)  # greedy: the mean, clipped


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "Acrobot-v1"])
@pytest.mark.parametrize("script", POLICY_GRADIENT, ids=lambda s: s.__name__)
def test_each_policy_gradient_script_runs_on(tmp_path, script, env_id):
    flags = ["--env-id", env_id, "--runs", "2", "--total-steps", "600", "--hidden-size", "16",
             "--final-eval-episodes", "2"]
    assert run_in_process(script, *flags, "--quiet", "--workers", "1", "--results-dir", str(tmp_path)) == 0
    folder = folder_of(script, tmp_path, *flags)
    for seed in (42, 43):
        info = read_json(folder / f"seed_{seed}.json")
        assert info["status"] == "completed" and info["final_evaluation"]["episodes"] == 2
        assert int(read_rows(folder / f"seed_{seed}.csv")[-1]["env_steps"]) >= 600


@pytest.mark.parametrize("env_id", ["MountainCar-v0", "MountainCarContinuous-v0", "LunarLander-v3"])
def test_a2c_with_entropy_runs_on_the_other_supported_environments(tmp_path, env_id):
    flags = ["--env-id", env_id, "--runs", "1", "--total-steps", "1000", "--hidden-size", "16",
             "--final-eval-episodes", "1"]
    assert run_in_process(a2c_entropy, *flags, "--quiet", "--results-dir", str(tmp_path)) == 0
    assert read_json(folder_of(a2c_entropy, tmp_path, *flags) / "seed_42.json")["status"] == "completed"


def test_a2c_with_entropy_runs_on_lunarlandercontinuous_from_the_command_line(tmp_path):
    done = run_command("a2c_entropy.py", "--env-id", "LunarLanderContinuous-v3", "--runs", "1",
                      "--total-steps", "1000", "--hidden-size", "16", "--quiet", "--final-eval-episodes", "1",
                      "--results-dir", str(tmp_path))
    assert done.returncode == 0, done.stderr
    folder = "a2c_entropy-final_eval_episodes=1,hidden_size=16,total_steps=1000"  # the flags that differ
    info = read_json(tmp_path / "LunarLanderContinuous-v3" / folder / "seed_42.json")
    assert info["status"] == "completed" and info["final_evaluation"]["episodes"] == 1


def test_a_gaussian_model_reloads_and_repeats_its_final_evaluation(tmp_path, capsys):
    flags = ["--env-id", "Pendulum-v1", "--runs", "1", "--total-steps", "1000", "--hidden-size", "16",
             "--final-eval-episodes", "5"]
    assert run_in_process(a2c, *flags, "--quiet", "--results-dir", str(tmp_path)) == 0
    path = folder_of(a2c, tmp_path, *flags) / "seed_42.pt"
    assert "log_std" in torch.load(path, weights_only=True)["networks"]["actor"]
    assert evaluate.main([str(path), "--episodes", "5"]) == 0
    final = read_json(path.with_suffix(".json"))["final_evaluation"]
    printed = capsys.readouterr().out
    assert f"mean {final['mean_return']:.1f} ± {final['std_return']:.1f} over 5 episodes" in printed
    assert evaluate.main([str(path), "--episodes", "2", "--sample"]) == 0
    assert evaluate.main([str(path), "--episodes", "1", "--initial"]) == 0


def test_pendulum_runs_of_a2c_improve_clearly_on_their_first_episodes(tmp_path):
    """With reproduce.py's Pendulum flags, seeds 42-44. A 10k-step run gives exactly the first rows of
    the committed 2M-step runs (a run's rows do not depend on its --total-steps), so those runs are
    this code's; over their first 150k steps (750 episodes), the last 50 episodes score far above
    the first 50. A random policy scores about -1200 to -1500 an episode; a 50-episode mean varies
    by about 40 from seed to seed, so a mean over three by about 25, and 150 is six times that."""
    flags = [item for pair in reproduce.BEYOND_CARTPOLE["Pendulum-v1"][1].items() for item in pair]
    flags = ["--env-id", "Pendulum-v1", *flags, "--total-steps", "10000", "--runs", "3", "--eval-every", "0",
             "--final-eval-episodes", "0"]
    assert run_in_process(a2c, *flags, "--quiet", "--results-dir", str(tmp_path)) == 0
    committed = ROOT / "results" / "Pendulum-v1" / "a2c"
    for seed in (42, 43, 44):
        short = compare.rows(folder_of(a2c, tmp_path, *flags) / f"seed_{seed}.csv")
        assert len(short) == 51 and short == compare.rows(committed / f"seed_{seed}.csv.gz")[:51]
    returns = [loading.parse_run_csv(committed / f"seed_{s}.csv.gz")[2][:750] for s in (42, 43, 44)]
    first, last = np.mean([r[:50] for r in returns]), np.mean([r[-50:] for r in returns])
    assert last > first + 150, (first, last)


def test_the_thresholds_are_the_environments_own():
    assert metrics.reward_threshold("CartPole-v1") == 475.0
    assert metrics.reward_threshold("Acrobot-v1") == -100.0
    assert metrics.reward_threshold("Pendulum-v1") is None


def write_pendulum_run(root, algorithm, seed, returns):
    folder = root / "Pendulum-v1" / algorithm
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["episode,env_steps,return,length"] + [f"{i},{200 * i},{r},200" for i, r in enumerate(returns, 1)]
    (folder / f"seed_{seed}.csv").write_text("\n".join(lines) + "\n")
    (folder / f"seed_{seed}.json").write_text('{"status": "completed", "config": {"total_steps": 30000}}')


def test_a_summary_of_an_environment_without_a_threshold_has_no_steps_to_reach_it(tmp_path):
    for seed in (1, 2):
        write_pendulum_run(tmp_path, "a2c", seed, [-1200.0] * 50 + [-200.0 * seed] * 100)
    out = tmp_path / "figs"
    assert pr.main(["--bootstrap-reps", "100", "--results-dir", str(tmp_path), "--env-id", "Pendulum-v1",
                    "--out-dir", str(out), "--formats", "png"]) == 0
    table = (out / "summary.md").read_text()
    assert "steps to" not in table and "the report's level" not in table
    assert "| A2C | 2 (0) | -300.0 [-400.0, -200.0] |" in table  # negative returns
    assert (out / "figure1_comparison.png").exists()


@pytest.mark.parametrize("script, env_id, says", [
    (dqn, "Pendulum-v1", "continuous actions Box"),
    (dqn, "MountainCarContinuous-v0", "this script needs Discrete actions"),
    (a2c, "tests.odd_spaces:ImageObservations-v0", "image-like observations"),
    (a2c, "tests.odd_spaces:DictObservations-v0", "observations Dict"),
    (reinforce, "tests.odd_spaces:TupleObservations-v0", "observations Tuple"),
    (a2c_entropy, "tests.odd_spaces:MultiDiscreteActions-v0", "actions MultiDiscrete"),
])
def test_each_refused_space_is_one_line_naming_env_id_and_writes_nothing(tmp_path, capsys, script, env_id,
                                                                         says):
    assert run_in_process(script, "--env-id", env_id, "--results-dir", str(tmp_path)) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "argument --env-id" in err and says in err, err
    assert not any(tmp_path.iterdir())
