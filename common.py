"""What the algorithm scripts (the four policy-gradient methods and DQN) share.

- networks: ``mlp``, ``policy_network``, ``value_network`` and ``FastPolicy`` (a NumPy copy-free view
  of a policy or Q-network, used only to choose actions while stepping the environment);
- return helpers: ``discounted_returns`` and ``n_step_targets`` (NumPy arrays in and out);
- ``collect_episode``: one whole episode with the current policy;
- the shared command line (``build_parser``) and ``main``, which checks the flags, plans the runs
  (skip completed, resume interrupted, never overwrite without ``--force``) and executes them in one
  process or in ``--workers`` processes behind a single progress bar;
- ``Run``: one seeded run, its CSV and JSON files, its checkpoint on interruption and its checks for
  numerical faults.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import multiprocessing as mp
import os
import platform
import queue
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from tqdm import tqdm

TrainFn = Callable[[argparse.Namespace, "Run"], None]
CSV_COLUMNS = ("episode", "env_steps", "return", "length")
EXIT_FAILED, EXIT_USAGE = 1, 2

# The logits come from our own networks, and NaNs are caught by Run.log; argument validation of
# every torch distribution would cost about a tenth of an update.
torch.distributions.Distribution.set_default_validate_args(False)


# --------------------------------------------------------------------------------------------------
# Networks
# --------------------------------------------------------------------------------------------------
def mlp(sizes: list[int], activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """Fully connected net ``sizes[0] -> sizes[1] -> ... -> sizes[-1]``, ``activation`` between
    layers and none after the last. Input ``(B, sizes[0])``, output ``(B, sizes[-1])``."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def policy_network(obs_dim: int, n_actions: int, hidden_size: int) -> nn.Sequential:
    """Policy MLP: ``(B, obs_dim) -> (B, n_actions)`` logits, one hidden ReLU layer."""
    return mlp([obs_dim, hidden_size, n_actions])


def value_network(obs_dim: int, hidden_size: int) -> nn.Sequential:
    """State-value MLP: ``(B, obs_dim) -> (B, 1)``, one hidden ReLU layer."""
    return mlp([obs_dim, hidden_size, 1])


class FastPolicy:
    """Evaluates a ReLU ``mlp`` (a policy or a Q-network) with NumPy, one observation at a time,
    and samples a policy's actions.

    Why: a torch forward per environment step costs more than the step itself, and keeping its
    autograd graph costs more again. The update recomputes the log-probabilities of the whole episode
    in one batched torch pass, so collection needs no graph at all. The arrays here are views of the
    torch parameters (no copy), so they follow every optimiser step and checkpoint load.

    Sampling uses the Gumbel-max trick: ``argmax(logits + g)`` with ``g ~ Gumbel(0, 1)`` i.i.d. is an
    exact sample of ``Categorical(logits=logits)``, and the noise can be drawn in blocks.
    """

    def __init__(self, policy: nn.Sequential) -> None:
        linears = [m for m in policy if isinstance(m, nn.Linear)]
        if not all(isinstance(m, (nn.Linear, nn.ReLU)) for m in policy) or len(linears) < 1:
            raise TypeError("FastPolicy needs an mlp() of Linear layers with ReLU between them")
        views = [(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in linears]
        # (weight, bias, zeros) per hidden layer; the zeros make ReLU faster than the scalar 0 does
        self.hidden = [(w, b, np.zeros_like(b)) for w, b in views[:-1]]
        self.out_weight, self.out_bias = views[-1]
        self.n_actions = linears[-1].out_features

    def outputs(self, obs: np.ndarray) -> np.ndarray:
        """The torch net's outputs ``(n_actions,)`` for one observation ``(obs_dim,)``: a policy's
        logits, a Q-network's action values."""
        x = obs
        for weight, bias, zeros in self.hidden:
            x = np.dot(weight, x)  # np.dot has less call overhead than @ on tiny arrays
            x += bias
            np.maximum(x, zeros, out=x)
        x = np.dot(self.out_weight, x)
        x += self.out_bias
        return x

    def act(self, obs: np.ndarray, gumbel_noise: np.ndarray) -> int:
        """One action sampled with the given Gumbel noise ``(n_actions,)``."""
        logits = self.outputs(obs)
        logits += gumbel_noise
        return int(logits.argmax())


# --------------------------------------------------------------------------------------------------
# Return helpers
# --------------------------------------------------------------------------------------------------
def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Reward-to-go ``G_t = sum_{k>=0} gamma^k r_{t+k}`` for ``t = 0..T-1``.

    ``rewards``: ``(T,)``; returns ``(T,)`` float64. Nothing is bootstrapped past the last reward.
    """
    returns, g = [], 0.0
    for r in reversed(np.asarray(rewards, dtype=np.float64).tolist()):
        g = r + gamma * g  # G_t = r_t + gamma * G_{t+1}, backwards in time
        returns.append(g)
    return np.array(returns[::-1])


def n_step_targets(
    rewards: np.ndarray, values: np.ndarray, gamma: float, n: int, terminated: bool
) -> np.ndarray:
    """n-step targets ``Q_n(s_t, a_t) = sum_{k<m} gamma^k r_{t+k} + gamma^m V(s_{t+m})``,
    ``m = min(n, T - t)``, for ``t = 0..T-1``.

    ``rewards``: ``(T,)``. ``values``: ``(T + 1,)``, ``V(s_0) .. V(s_T)`` with ``s_T`` the state after
    the last step; ``V(s_T)`` counts as 0 when ``terminated`` (a true terminal state) and is
    bootstrapped otherwise (time-limit truncation). Returns ``(T,)`` float64.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    bootstrap = np.array(values, dtype=np.float64)
    T = len(rewards)
    if bootstrap.shape != (T + 1,):
        raise ValueError(f"values must have shape ({T + 1},), got {bootstrap.shape}")
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    if terminated:
        bootstrap[T] = 0.0
    targets = np.zeros(T)
    for k in range(min(n, T)):  # r_{t+k} counts for every t with t + k < T
        targets[: T - k] += gamma**k * rewards[k:]
    t = np.arange(T)
    horizon = np.minimum(n, T - t)
    return targets + gamma**horizon * bootstrap[t + horizon]


# --------------------------------------------------------------------------------------------------
# Episodes
# --------------------------------------------------------------------------------------------------
@dataclass
class Episode:
    """One finished episode ``s_0, a_0, r_0, ..., s_T``."""

    observations: np.ndarray  # (T + 1, obs_dim) float32: s_0 .. s_T, s_T the state after the last step
    actions: np.ndarray  # (T,) int64
    rewards: np.ndarray  # (T,) float32
    terminated: bool  # True: s_T is terminal; False: the episode was truncated (time limit)

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def total_reward(self) -> float:
        return float(self.rewards.sum())


NOISE_BLOCK = 128  # Gumbel noise is drawn this many steps at a time


def collect_episode(
    env: gym.Env, policy: FastPolicy, rng: np.random.Generator, seed: int | None = None
) -> Episode:
    """Run one whole episode with ``policy`` (no autograd), resetting ``env`` with ``seed``."""
    obs, _ = env.reset(seed=seed)
    observations, actions, rewards = [obs], [], []
    step = env.step
    t, done, terminated = 0, False, False
    while not done:
        if t % NOISE_BLOCK == 0:
            noise = rng.gumbel(size=(NOISE_BLOCK, policy.n_actions)).astype(np.float32)
        action = policy.act(obs, noise[t % NOISE_BLOCK])
        obs, reward, terminated, truncated, _ = step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        done = terminated or truncated
        t += 1
    return Episode(
        observations=np.asarray(observations, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float32),
        terminated=bool(terminated),
    )


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------
class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows each flag's default and keeps the description's line breaks."""


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr and exit status 2.

    ``algorithm`` names the script the parser belongs to and, unless ``variant`` names it from the
    flags (DQN's four variants, for example), the results folder of its runs."""

    algorithm = ""
    variant: Callable[[argparse.Namespace], str] | None = None

    def results_name(self, args: argparse.Namespace) -> str:
        """The folder under ``<results-dir>/<env-id>/`` that holds the runs of these flags."""
        return self.variant(args) if self.variant is not None else self.algorithm

    def error(self, message: str):  # noqa: D102
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _checked(kind: type, allowed: str, ok: Callable[[float], bool]) -> Callable[[str], float]:
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {allowed}, got {text!r}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {allowed}, got {text}")
        return value

    return parse


positive_int = _checked(int, "an integer >= 1", lambda v: v >= 1)
positive_float = _checked(float, "a number > 0", lambda v: v > 0 and math.isfinite(v))
nonnegative_float = _checked(float, "a number >= 0", lambda v: v >= 0 and math.isfinite(v))
nonnegative_int = _checked(int, "an integer >= 0", lambda v: v >= 0)
unit_interval = _checked(float, "a number in (0, 1]", lambda v: 0 < v <= 1)
probability = _checked(float, "a number in [0, 1]", lambda v: 0 <= v <= 1)


def add_run_flags(parser: argparse.ArgumentParser) -> None:
    """The flags about running, shared by every entry point that trains."""
    parser.add_argument("--results-dir", type=Path, default=Path("results"),
                        help="root of the results: <results-dir>/<env-id>/<algorithm>/seed_<seed>.csv")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help="processes that run the seeds in parallel, each with one torch thread; "
                             "results do not depend on it")
    parser.add_argument("--force", action="store_true",
                        help="delete and rerun runs whose results already exist")
    parser.add_argument("--gzip", action="store_true",
                        help="compress each CSV to seed_<seed>.csv.gz when its run completes")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser(
    algorithm: str, description: str, n_step: bool = False, entropy_coef: float | None = None,
    lr: float = 5e-4,
) -> ArgumentParser:
    """The command line of one algorithm script. Defaults are the report's experiment."""
    parser = ArgumentParser(
        prog=f"{algorithm}.py", description=description, formatter_class=HelpFormatter,
    )
    parser.add_argument("--env-id", default="CartPole-v1",
                        help="gymnasium environment (discrete actions, flat Box observations)")
    parser.add_argument("--total-steps", type=positive_int, default=1_000_000,
                        help="environment steps per run; a run ends with the first episode that "
                             "finishes at or after this many steps")
    parser.add_argument("--seed", type=nonnegative_int, default=42,
                        help="seed of the first run; run i uses seed + i")
    parser.add_argument("--runs", type=positive_int, default=5, help="number of seeded runs")
    parser.add_argument("--hidden-size", type=positive_int, default=128,
                        help="units in the hidden layer of each network")
    parser.add_argument("--lr", type=positive_float, default=lr,
                        help="Adam learning rate of each network")
    parser.add_argument("--gamma", type=unit_interval, default=0.99, help="discount factor")
    if n_step:
        parser.add_argument("--n-step", type=positive_int, default=1,
                            help="estimation depth n of the critic's n-step target")
    if entropy_coef is not None:
        parser.add_argument("--entropy-coef", type=nonnegative_float, default=entropy_coef,
                            help="weight beta of the entropy bonus")
    add_run_flags(parser)
    parser.algorithm = algorithm
    return parser


def check_env_id(parser: ArgumentParser, env_id: str) -> None:
    """Stop with a usage error unless ``env_id`` is known and has spaces the scripts support."""
    try:
        gym.spec(env_id)
    except gym.error.Error:
        parser.error(f"argument --env-id: unknown environment {env_id!r} (see gymnasium.pprint_registry())")
    try:
        env = gym.make(env_id)
    except Exception as exc:  # a registered env whose dependencies are missing, for example
        parser.error(f"argument --env-id: cannot create {env_id!r}: {exc}")
    obs_space, act_space = env.observation_space, env.action_space
    env.close()
    if not isinstance(act_space, gym.spaces.Discrete):
        parser.error(f"argument --env-id: {env_id} has actions {act_space}; only Discrete is supported")
    if not (isinstance(obs_space, gym.spaces.Box) and len(obs_space.shape) == 1):
        parser.error(f"argument --env-id: {env_id} has observations {obs_space}; "
                     "only a flat (1-D) Box is supported")


# --------------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------------
@dataclass
class Job:
    """One seeded run of one algorithm with its full configuration."""

    algorithm: str  # names the results folder
    train: TrainFn  # the script's train(args, run); a module-level function, so workers can load it
    args: argparse.Namespace
    seed: int

    @property
    def folder(self) -> Path:
        return Path(self.args.results_dir) / self.args.env_id / self.algorithm

    def path(self, suffix: str) -> Path:
        return self.folder / f"seed_{self.seed}{suffix}"

    def config(self) -> dict:
        config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(self.args).items()}
        config.update(seed=self.seed, algorithm=self.algorithm)
        for key in ("runs", "workers", "force", "quiet"):  # how to run several, not what one computes
            config.pop(key, None)
        return config


RUN_ONLY = ("results_dir", "gzip")  # recorded in the JSON, but a run may continue under other values


class Interrupted(Exception):
    """A stop was requested (SIGINT or SIGTERM)."""


class NumericalError(Exception):
    """A loss or a parameter became NaN or infinite."""


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` atomically: a temporary file in the same folder, then a rename."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def versions() -> dict:
    return {"python": platform.python_version(), "torch": torch.__version__,
            "gymnasium": gym.__version__, "numpy": np.__version__, "platform": platform.platform()}


class Run:
    """One seeded training run: its environment, its random generators and its files.

    The training script builds its networks, registers them with ``track`` (which restores them when
    the run resumes), iterates over ``episodes`` (whole episodes, for methods that update after each)
    or over ``episode_starts`` with ``step`` (for methods that learn within an episode), and calls
    ``log`` once at the end of each episode.
    """

    def __init__(self, job: Job, should_stop: Callable[[], bool],
                 report: Callable[[int, list[float]], None]) -> None:
        self.job, self.args, self.seed = job, job.args, job.seed
        self.metrics: tuple[str, ...] | None = None  # the extra CSV columns, fixed by the first log()
        self._should_stop, self._report = should_stop, report
        self.env = gym.make(self.args.env_id)
        self.obs_dim = int(self.env.observation_space.shape[0])
        self.n_actions = int(self.env.action_space.n)
        self.rng = np.random.default_rng(self.seed)
        self.episode = self.env_steps = 0
        self._logged = 0
        self._reset_seed: int | None = self.seed  # the first reset seeds the environment
        self._tracked: dict[str, nn.Module | torch.optim.Optimizer] = {}
        self._parameters: list[torch.Tensor] = []
        self._checkpoint = torch.load(job.path(".ckpt")) if job.path(".ckpt").exists() else None
        self._wall_before = self._checkpoint["wall_seconds"] if self._checkpoint else 0.0
        self._reported_steps, self._pending_returns, self._last_report = 0, [], time.monotonic()
        self._return, self._length = 0.0, 0  # of the current episode
        torch.manual_seed(self.seed)
        np.random.seed(self.seed)
        self.env.action_space.seed(self.seed)

    # -- the calls a training script makes ------------------------------------------------------
    def track(self, **objects) -> None:
        """Register what a run learns (networks, optimisers, a replay buffer: anything with
        ``state_dict`` and ``load_state_dict``): checkpointed on interruption, restored on resume.
        The parameters of the networks are checked for non-finite values at every ``log``."""
        self._tracked = objects
        self._parameters = [p for o in objects.values() if isinstance(o, nn.Module) for p in o.parameters()]
        if self._checkpoint is not None:
            self._restore(self._checkpoint)

    def episodes(self, policy: FastPolicy) -> Iterator[Episode]:
        """Whole episodes sampled with ``policy`` until the run has taken ``--total-steps`` steps."""
        for reset_seed in self._episode_seeds():
            episode = collect_episode(self.env, policy, self.rng, seed=reset_seed)
            self.env_steps += episode.length
            self._return, self._length = episode.total_reward, episode.length
            yield episode

    def episode_starts(self) -> Iterator[np.ndarray]:
        """The first observation ``(obs_dim,)`` of each episode until the run has taken
        ``--total-steps`` steps; the script then takes the episode's steps with ``step``."""
        for reset_seed in self._episode_seeds():
            obs, _ = self.env.reset(seed=reset_seed)
            self._return, self._length = 0.0, 0
            yield obs

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        """One environment step: ``(next_obs, reward, terminated, truncated)``, counted in the run."""
        obs, reward, terminated, truncated, _ = self.env.step(action)
        self.env_steps += 1
        self._return += reward
        self._length += 1
        return obs, reward, terminated, truncated

    def log(self, **metrics: float | None) -> None:
        """Check the update for NaN/inf, then append the finished episode's CSV row and flush it.
        A metric of ``None`` (nothing to report in this episode) is an empty field."""
        for name, value in metrics.items():
            if value is not None and not math.isfinite(value):
                raise NumericalError(f"{name} is {value} at episode {self.episode} "
                                     f"(env step {self.env_steps})")
        if not math.isfinite(sum(p.detach().sum().item() for p in self._parameters)):
            raise NumericalError(f"a network parameter is not finite after the update of episode "
                                 f"{self.episode} (env step {self.env_steps})")
        if self.metrics is None:
            self.metrics = tuple(metrics)
            if self.episode == 1:
                self._csv.write(",".join(CSV_COLUMNS + self.metrics + ("wall_seconds",)) + "\n")
        elif tuple(metrics) != self.metrics:
            raise ValueError(f"run.log() got metrics {tuple(metrics)}, expected {self.metrics}")
        fields = "".join("," if v is None else f"{v:.6g}," for v in metrics.values())
        self._csv.write(f"{self.episode},{self.env_steps},{self._return:g},{self._length},{fields}"
                        f"{self.wall_seconds():.3f}\n")
        self._csv.flush()
        self._logged = self.episode
        self._pending_returns.append(self._return)
        if time.monotonic() - self._last_report > 0.2:
            self._flush_report()

    def _episode_seeds(self) -> Iterator[int | None]:
        """Counts the episodes and stops the run: yields the seed of each episode's reset (the
        run's seed the first time, then None) until ``--total-steps``; raises ``Interrupted``
        between episodes when a stop was requested."""
        while self.env_steps < self.args.total_steps:
            if self._should_stop():
                raise Interrupted
            reset_seed, self._reset_seed = self._reset_seed, None
            self.episode += 1
            yield reset_seed
            if self._logged != self.episode:
                raise RuntimeError("the training loop must call run.log() once per episode")
        self._flush_report()

    # -- lifecycle, driven by execute() ---------------------------------------------------------
    def wall_seconds(self) -> float:
        return self._wall_before + time.monotonic() - self._started

    def start(self) -> None:
        self.job.folder.mkdir(parents=True, exist_ok=True)
        self._started = time.monotonic()
        self._info = {"algorithm": self.job.algorithm, "env_id": self.args.env_id, "seed": self.seed,
                      "config": self.job.config(), "versions": versions(), "host": platform.node(),
                      "status": "running",
                      "start_time": _now(), "end_time": None, "wall_seconds": None,
                      "env_steps": 0, "episodes": 0, "error": None, "resumed_at_episode": []}
        csv_path = self.job.path(".csv")
        if self._checkpoint is not None:
            old = json.loads(self.job.path(".json").read_text())
            resumed = old.get("resumed_at_episode", []) + [self._checkpoint["episode"]]
            self._info.update(start_time=old["start_time"], resumed_at_episode=resumed)
            # Keep exactly the rows up to the checkpoint, then append.
            lines = csv_path.read_text().splitlines(keepends=True)[: 1 + self._checkpoint["episode"]]
            csv_path.write_text("".join(lines))
            self._csv = csv_path.open("a")
        else:
            self._csv = csv_path.open("w")  # the header comes with the first row (see log)
        self._write_info()

    def finish(self, status: str, error: str | None = None) -> None:
        self._flush_report()
        self._csv.close()
        self.env.close()
        if status == "interrupted":
            self._save_checkpoint()
        else:
            self.job.path(".ckpt").unlink(missing_ok=True)
        if status == "completed" and self.args.gzip:
            gzip_file(self.job.path(".csv"))
        self._info.update(status=status, error=error, end_time=_now())
        self._write_info()

    # -- internals --------------------------------------------------------------------------------
    def _write_info(self) -> None:
        self._info.update(env_steps=self.env_steps, episodes=self.episode,
                          wall_seconds=round(self.wall_seconds(), 3))
        write_json(self.job.path(".json"), self._info)

    def _flush_report(self) -> None:
        """Tell the progress display how far the run got (capped at --total-steps)."""
        steps = min(self.env_steps, self.args.total_steps) - self._reported_steps
        if steps or self._pending_returns:
            self._report(steps, self._pending_returns)
        self._reported_steps += steps
        self._pending_returns, self._last_report = [], time.monotonic()

    def _save_checkpoint(self) -> None:
        """Everything needed to continue exactly where the run stopped (between two episodes)."""
        state = {
            "episode": self.episode, "env_steps": self.env_steps, "wall_seconds": self.wall_seconds(),
            "objects": {name: obj.state_dict() for name, obj in self._tracked.items()},
            "rng": self.rng.bit_generator.state,
            "env_rng": self.env.unwrapped.np_random.bit_generator.state,
            "action_space_rng": self.env.action_space.np_random.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "first_reset_done": self._reset_seed is None,
        }
        tmp = self.job.path(".ckpt.tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.job.path(".ckpt"))

    def _restore(self, state: dict) -> None:
        for name, obj in self._tracked.items():
            obj.load_state_dict(state["objects"][name])  # in place: FastPolicy's views stay valid
        self.episode, self.env_steps = state["episode"], state["env_steps"]
        self._logged = self.episode
        self.rng.bit_generator.state = state["rng"]
        if state["first_reset_done"]:
            self.env.reset(seed=self.seed)  # creates the env's generator, then set it to where it was
            self.env.unwrapped.np_random.bit_generator.state = state["env_rng"]
            self._reset_seed = None
        self.env.action_space.np_random.bit_generator.state = state["action_space_rng"]
        torch.set_rng_state(state["torch_rng"])


def replace_block(path: Path, name: str, text: str) -> None:
    """Replace what stands between ``<!-- name:start -->`` and ``<!-- name:end -->`` in ``path``
    (a README whose tables are generated, not typed)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    content = path.read_text()
    if start not in content or end not in content:
        raise ValueError(f"{path} has no {start} ... {end} block")
    head, rest = content.split(start, 1)
    _, tail = rest.split(end, 1)
    path.write_text(f"{head}{start}\n{text.rstrip()}\n{end}{tail}")


def gzip_file(path: Path) -> None:
    """Replace ``path`` by ``path.gz`` (written atomically)."""
    import gzip
    import shutil

    tmp = path.with_name(path.name + ".gz.tmp")
    with path.open("rb") as src, gzip.open(tmp, "wb") as dst:
        shutil.copyfileobj(src, dst)
    os.replace(tmp, path.with_name(path.name + ".gz"))
    path.unlink()


def execute(job: Job, should_stop: Callable[[], bool],
            report: Callable[[int, list[float]], None]) -> tuple[str, str | None]:
    """Run one job to its end and record how it ended: completed, interrupted or failed."""
    torch.set_num_threads(1)
    run = Run(job, should_stop, report)
    run.start()
    try:
        job.train(job.args, run)
    except Interrupted:
        run.finish("interrupted")
        return "interrupted", None
    except Exception as exc:  # recorded in the JSON; the other runs go on
        error = str(exc) if isinstance(exc, NumericalError) else f"{type(exc).__name__}: {exc}"
        run.finish("failed", error)
        return "failed", error
    run.finish("completed")
    return "completed", None


# --------------------------------------------------------------------------------------------------
# Planning and executing runs
# --------------------------------------------------------------------------------------------------
def existing_status(job: Job) -> str | None:
    """``None`` when the job has no files yet, else what stands there: the status its JSON records,
    or why it cannot be continued."""
    files = [job.path(s) for s in (".json", ".csv", ".csv.gz", ".ckpt")]
    if not any(f.exists() for f in files):
        return None
    try:
        info = json.loads(job.path(".json").read_text())
        status, config = info["status"], info["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return "unreadable"
    wanted = job.config()
    changed = sorted(k for k in set(config) | set(wanted)
                     if k not in RUN_ONLY and config.get(k) != wanted.get(k))
    if changed:
        return "a different configuration: " + ", ".join(
            f"{k} {config.get(k)} there, {wanted.get(k)} now" for k in changed)
    if status == "interrupted" and not job.path(".ckpt").exists():
        return "interrupted without checkpoint"
    return status


def remove_results(job: Job) -> None:
    for suffix in (".json", ".csv", ".csv.gz", ".ckpt", ".ckpt.tmp", ".json.tmp", ".csv.gz.tmp"):
        job.path(suffix).unlink(missing_ok=True)


def plan(jobs: list[Job], force: bool) -> tuple[list[Job], list[str], str | None]:
    """Which jobs to run. Returns (jobs to run, notes, error). Nothing is written or deleted here."""
    todo, notes, skipped = [], [], []
    for job in jobs:
        where = f"{job.algorithm} seed {job.seed}"
        status = None if force else existing_status(job)
        if status is None:
            todo.append(job)
        elif status == "completed":
            skipped.append(f"{where}: already completed in {job.folder}, skipped (--force reruns it)")
        elif status == "interrupted":
            todo.append(job)
            notes.append(f"{where}: resuming the interrupted run in {job.folder}")
        else:
            return [], notes, (f"results for {where} already exist in {job.folder} ({status}); "
                               "rerun with --force to replace them, or use another --results-dir")
    if len(skipped) > 3:  # one line for many
        skipped = [f"{len(skipped)} runs already completed, skipped (--force reruns them)"]
    return todo, skipped + notes, None


class Progress:
    """One progress bar over the environment steps of all runs."""

    def __init__(self, jobs: list[Job], quiet: bool) -> None:
        total = sum(j.args.total_steps for j in jobs)
        self.runs, self.done = len(jobs), 0
        self.returns: deque[float] = deque(maxlen=100)
        self.bar = tqdm(total=total, unit="step", unit_scale=True, disable=quiet, dynamic_ncols=True,
                        smoothing=0.05, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                        "[{elapsed}<{remaining}, {rate_fmt}{postfix}]")
        self._postfix()

    def advance(self, steps: int, returns: list[float]) -> None:
        self.returns.extend(returns)
        self.bar.update(steps)
        self._postfix()

    def run_finished(self) -> None:
        self.done += 1
        self._postfix()

    def _postfix(self) -> None:
        mean = f"{np.mean(self.returns):.1f}" if self.returns else "-"
        self.bar.set_postfix_str(f"runs {self.done}/{self.runs}, return(100) {mean}", refresh=False)

    def close(self) -> None:
        self.bar.close()


class StopFlag:
    """Set by SIGINT or SIGTERM; runs check it between episodes."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.on_signal: Callable[[int], None] | None = None

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, _frame) -> None:
        self.signal = signum
        if self.on_signal is not None:
            self.on_signal(signum)

    def __call__(self) -> bool:
        return self.signal is not None


@dataclass
class Outcome:
    job: Job
    status: str
    error: str | None = None


def _worker(jobs: mp.Queue, events: mp.Queue) -> None:
    """A worker process: runs jobs from ``jobs`` until it gets None or is asked to stop."""
    stop = StopFlag()
    stop.install()
    while not stop():
        index, job = jobs.get()
        if job is None:
            break
        def report(steps: int, returns: list[float], index: int = index) -> None:
            events.put(("progress", index, steps, returns))

        events.put(("start", index, os.getpid()))
        status, error = execute(job, stop, report)
        events.put(("done", index, status, error))


def run_jobs(jobs: list[Job], workers: int, quiet: bool, stop: StopFlag) -> list[Outcome]:
    """Execute ``jobs`` in this process (one worker) or in ``workers`` processes, until ``stop``."""
    progress = Progress(jobs, quiet)
    outcomes: list[Outcome] = []
    try:
        if min(workers, len(jobs)) <= 1:
            for job in jobs:
                if stop():
                    break
                status, error = execute(job, stop, progress.advance)
                outcomes.append(Outcome(job, status, error))
                progress.run_finished()
        else:
            outcomes = _run_in_processes(jobs, min(workers, len(jobs)), stop, progress)
    finally:
        progress.close()
    return outcomes


def _run_in_processes(jobs: list[Job], workers: int, stop: StopFlag, progress: Progress) -> list[Outcome]:
    ctx = mp.get_context("spawn")  # a fresh interpreter: no torch or OpenMP state inherited
    job_queue, events = ctx.Queue(), ctx.Queue()
    for item in enumerate(jobs):
        job_queue.put(item)
    for _ in range(workers):
        job_queue.put((-1, None))
    procs = [ctx.Process(target=_worker, args=(job_queue, events), daemon=True) for _ in range(workers)]
    for p in procs:
        p.start()

    def forward(signum: int) -> None:  # a SIGTERM to this process stops the workers too
        for p in procs:
            if p.is_alive() and p.pid is not None:
                os.kill(p.pid, signal.SIGTERM)

    stop.on_signal = forward
    results: dict[int, Outcome] = {}
    running: dict[int, int] = {}  # job index: pid of the worker running it
    while len(results) < len(jobs):
        try:
            event = events.get(timeout=0.5)
        except queue.Empty:
            if not any(p.is_alive() for p in procs):
                break  # stopped early (interrupted) or the workers died
            continue
        if event[0] == "start":
            running[event[1]] = event[2]
        elif event[0] == "progress":
            progress.advance(event[2], event[3])
        else:
            results[event[1]] = Outcome(jobs[event[1]], event[2], event[3])
            progress.run_finished()
    for p in procs:
        p.join(timeout=5)
    if not stop():  # not interrupted, yet runs are missing: their worker died (killed, out of memory)
        exit_codes = {p.pid: p.exitcode for p in procs}
        for i, job in enumerate(jobs):
            if i in results:
                continue
            if i in running:
                error = f"its worker process died (exit code {exit_codes.get(running[i])})"
                mark_failed(job, error)
            else:
                error = "not run: the worker processes died"
            results[i] = Outcome(job, "failed", error)
    return [results[i] for i in sorted(results)]


def mark_failed(job: Job, error: str) -> None:
    """Record in a run's JSON that it failed without ending itself (its process was killed)."""
    try:
        info = json.loads(job.path(".json").read_text())
    except (OSError, ValueError):
        return
    info.update(status="failed", error=error, end_time=_now())
    write_json(job.path(".json"), info)


def summarize(outcomes: list[Outcome], interrupted: bool, signum: int | None) -> int:
    """Print one line per run that did not complete; return the exit status."""
    for o in outcomes:
        if o.status == "failed":
            print(f"{o.job.algorithm} seed {o.job.seed}: failed: {o.error} "
                  f"(details in {o.job.path('.json')})", file=sys.stderr)
        elif o.status == "interrupted":
            print(f"{o.job.algorithm} seed {o.job.seed}: interrupted at {o.job.path('.csv')}; "
                  "run the same command again to resume", file=sys.stderr)
    if interrupted or any(o.status == "interrupted" for o in outcomes):
        return 128 + (signum or signal.SIGINT)
    return EXIT_FAILED if any(o.status == "failed" for o in outcomes) else 0


JobRunner = Callable[[list[Job], "StopFlag"], list["Outcome"]]


def launch(jobs: list[Job], args: argparse.Namespace, parser: ArgumentParser,
           runner: JobRunner | None = None) -> int:
    """Plan ``jobs`` (skip, resume, refuse to overwrite), run them, and return the exit status.

    ``runner`` executes the jobs to run; by default ``run_jobs`` with ``--workers`` processes."""
    stop = StopFlag()
    stop.install()
    todo, notes, error = plan(jobs, args.force)
    if error:
        parser.error(error)
    for note in notes:
        print(note, file=sys.stderr)
    if args.force:
        for job in todo:
            remove_results(job)
    if not todo:
        return 0
    if runner is None:
        outcomes = run_jobs(todo, args.workers, args.quiet, stop)
    else:
        outcomes = runner(todo, stop)
    return summarize(outcomes, interrupted=len(outcomes) < len(todo), signum=stop.signal)


def main(train: TrainFn, parser: ArgumentParser) -> None:
    """Entry point of an algorithm script: parse and check the flags, then run the seeds."""
    args = parser.parse_args()
    check_env_id(parser, args.env_id)
    name = parser.results_name(args)
    jobs = [Job(name, train, args, seed) for seed in range(args.seed, args.seed + args.runs)]
    sys.exit(launch(jobs, args, parser))
