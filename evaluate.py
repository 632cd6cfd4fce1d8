"""Evaluate saved models (the seed_<seed>.pt a run writes when it completes), and watch one.

    python evaluate.py runs/CartPole-v1/a2c/seed_42.pt                     # 100 greedy episodes
    python evaluate.py runs/CartPole-v1 --episodes 20 --json runs/evaluation.json   # every model there
    python evaluate.py runs/CartPole-v1/a2c/seed_42.pt --video runs/agent.gif  # one episode, rendered
    python evaluate.py runs/CartPole-v1/a2c/seed_42.pt --initial --video runs/untrained.gif
    python evaluate.py results/CartPole-v1/a2c_entropy/seed_42.pt   # a committed model

Each model plays --episodes episodes in its environment, each from env.reset(seed=s) with seeds
drawn from --seed (as the runs' own evaluations draw them). By default a model acts greedily: the
most probable action of a policy (a Gaussian policy's mean), the highest Q-value of DQN. --sample
samples a policy's actions instead. With the defaults (100 episodes, each model's own run seed) a
model's result repeats the final evaluation in its run's JSON. One line per model:
    <path>: mean 500.0 ± 0.0 over 100 episodes (greedy)

--video renders the first of these episodes (the first episode of the run's final evaluation, with
the defaults); with --video, --episodes is 1 unless given.

Loading a model runs no training code: it is a dict of tensors and plain values (torch.load with
weights_only=True), whose networks are nn.Sequential(Linear, ReLU, Linear) state dicts (a Gaussian
policy's with its log_std beside them).
"""

from __future__ import annotations

from lab import cli
from lab.defaults import DEFAULT_RESULTS
from lab.wording import command, plural

import gc
import json
import os
import sys
from pathlib import Path

import numpy as np

VIDEO_SUFFIXES = (".gif", ".mp4")


class BadInput(Exception):
    """A model or a flag that cannot be used; the message says which and why."""


def find_models(paths: list[Path]) -> list[Path]:
    """The model files: each path given, or every ``*.pt`` under a folder."""
    models = []
    for path in paths:
        if path.is_dir():
            found = sorted(path.rglob("*.pt"))
            if not found:
                raise BadInput(f"{path}: no models (*.pt) in this folder")
            models += found
        elif path.exists():
            models.append(path)
        else:
            raise BadInput(f"{path}: no such file or folder")
    return models


def load_model(path: Path) -> dict:
    """A saved model, checked: its networks and what they were trained on."""
    import torch

    try:
        model = torch.load(path, weights_only=True)
        model["networks"][model["actor"]]["0.weight"]  # noqa: B018  (the parts evaluate needs)
        model["env_id"], model["seed"], model["algorithm"]  # noqa: B018
    except Exception:  # not a torch file, or not one of ours
        raise BadInput(f"{path}: not a model written by this project's runs (a seed_<seed>.pt)") from None
    return model


def actor(model: dict, initial: bool):
    """The acting network of ``model`` as a one-run ``StackedMLP`` (or ``GaussianPolicy``); with
    ``initial``, the one its run started from (the same seed's initial weights)."""
    import torch

    import common

    state, config = model["networks"][model["actor"]], model.get("config", {})
    kind = common.GaussianPolicy if is_gaussian(model) else common.StackedMLP
    activation = config.get("activation", "relu")  # a model of before the flag: the report's ReLU
    net = kind.from_linear_states([state], activation)
    if initial:
        init = [torch.Generator().manual_seed(model["seed"])]
        sizes = net.mean.sizes if kind is common.GaussianPolicy else net.sizes
        network = common.Network(sizes[1], len(sizes) - 2, activation, config.get("init", "torch"))
        if kind is common.GaussianPolicy:
            return common.GaussianPolicy(sizes[0], sizes[-1], network, init)
        return common.StackedMLP(sizes, init, activation, network.init, head_gain=common.POLICY_HEAD_GAIN)
    return net


def is_gaussian(model: dict) -> bool:
    """Whether the model's acting network is a Gaussian policy (for Box actions)."""
    return "log_std" in model["networks"][model["actor"]]


def action_bins(model: dict) -> int | None:
    """The grid of Box actions a DQN model was trained on (its ``--action-bins``), if any."""
    return model.get("config", {}).get("action_bins")


def check_env(model: dict, path: Path, env_id: str | None) -> None:
    """``model`` can play its environment, which is ``env_id`` if one is asked for."""
    import gymnasium as gym

    if env_id is not None and env_id != model["env_id"]:
        raise BadInput(f"{path}: trained on {model['env_id']}, not on {env_id}")
    from lab import envs

    try:
        env = envs.make(model["env_id"], action_bins(model))
    except Exception as exc:
        raise BadInput(f"{path}: cannot make its environment {model['env_id']!r}: {exc}") from None
    box = isinstance(env.action_space, gym.spaces.Box)
    shape = env.observation_space.shape
    actions = env.action_space.shape[0] if box else getattr(env.action_space, "n", None)
    env.close()
    state = model["networks"][model["actor"]]
    layers = {k: v for k, v in state.items() if k != "log_std"}
    inputs, outputs = layers["0.weight"].shape[1], layers[f"{len(layers) - 2}.weight"].shape[0]
    if shape != (inputs,) or actions != outputs or box != ("log_std" in state):
        raise BadInput(f"{path}: its networks do not fit {model['env_id']} "
                       f"(observations {shape}, actions {actions})")


def evaluate(model: dict, net, episodes: int, seed: int, sample: bool) -> dict:
    """``episodes`` episodes of ``net`` from the resets of ``seed``: their summary."""
    from lab import evaluation, streams

    seeds = [streams.episode_seeds(seed, 0, episodes)]
    rngs = [np.random.default_rng([seed, 1])] if sample else None
    evaluator = evaluation.Evaluator(model["env_id"], action_bins(model))
    try:
        result = evaluator.play(evaluation.chooser(net, np.array([0]), is_gaussian(model), rngs), seeds)[0]
    finally:
        evaluator.close()
    return result.summary()


# What MuJoCo's rendering needs where it has no OpenGL (Debian's and Ubuntu's package names)
OPENGL_PACKAGES = "libegl1 libegl-mesa0"


def render_headless() -> None:
    """Rendering without a display: pygame's dummy video driver, and MuJoCo through EGL (its
    default, GLFW, needs a window) unless ``MUJOCO_GL`` names another backend."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("MUJOCO_GL", "egl")


def check_rendering(model: dict) -> None:
    """``model``'s environment renders a frame here; for MuJoCo's, whose rendering needs OpenGL, a
    ``BadInput`` naming the system packages it takes when it does not."""
    from lab import envs

    render_headless()
    env = envs.make(model["env_id"], action_bins(model), render_mode="rgb_array")
    if not hasattr(env.unwrapped, "mujoco_renderer"):
        env.close()
        return
    problem, hook = None, sys.unraisablehook
    sys.unraisablehook = lambda _: None  # a context that failed half-made complains as it goes
    try:
        env.reset(seed=0)
        env.render()
    except Exception as exc:
        problem = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    finally:
        env.close()
        gc.collect()
        sys.unraisablehook = hook
    if problem:
        backend = os.environ.get("MUJOCO_GL", "not set")
        raise BadInput(f"argument --video: {model['env_id']} renders through OpenGL, which failed "
                       f"(MUJOCO_GL={backend}, {problem}); install {OPENGL_PACKAGES} "
                       f"(apt-get install {OPENGL_PACKAGES}), or libosmesa6 and set MUJOCO_GL=osmesa")


def record_video(model: dict, net, seed: int, sample: bool, path: Path, scale: float) -> tuple[int, float]:
    """One episode, rendered headless, a frame per step, to ``path`` (GIF or MP4): the first episode
    of an evaluation with ``seed``. Returns its number of frames and its return."""
    render_headless()
    from lab import envs, evaluation, streams

    import gymnasium as gym
    from PIL import Image

    env = envs.make(model["env_id"], action_bins(model), render_mode="rgb_array")
    obs, _ = env.reset(seed=streams.episode_seeds(seed, 0, 1)[0])
    act = evaluation.chooser(net, np.array([0]), is_gaussian(model),
                             [np.random.default_rng([seed, 1])] if sample else None)
    box = isinstance(env.action_space, gym.spaces.Box)
    frames, done, total = [], False, 0.0
    while not done:
        frame = env.render()
        if scale != 1:
            height, width = frame.shape[:2]
            size = (max(1, round(width * scale)), max(1, round(height * scale)))
            frame = np.asarray(Image.fromarray(frame).resize(size, Image.LANCZOS))
        frames.append(frame)
        action = act(np.asarray(obs, dtype=np.float32)[None, None])[0, 0]
        action = np.clip(action, env.action_space.low, env.action_space.high) if box else int(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        done, total = terminated or truncated, total + float(reward)
    env.close()
    write_video(path, frames, env.metadata.get("render_fps", 50))
    return len(frames), total


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """``frames`` (height x width x 3, uint8) to ``path``, a GIF or an MP4 (imageio's ffmpeg). A GIF's
    frames are each given their palette by PIL's fast octree: imageio's GIF writer takes PIL's
    default, median cut, about 5 times as long for a CartPole episode (``python -m
    benchmarks.video``), for frames of a few hundred colours where the two look alike."""
    import imageio.v2 as imageio
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        images = [Image.fromarray(frame).quantize(method=Image.Quantize.FASTOCTREE) for frame in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=1000 / fps, loop=0)
    else:
        imageio.mimsave(path, frames, fps=fps, macro_block_size=1)


def build_parser() -> cli.ArgumentParser:
    """The command line of evaluate.py."""
    parser = cli.ArgumentParser(prog="evaluate.py", description=__doc__)
    parser.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                        help="model files (seed_<seed>.pt), or folders: every model under them")
    parser.add_argument("--episodes", type=cli.positive_int, default=None,
                        help="episodes per model (default: 100; with --video, 1: the rendered one)")
    parser.add_argument("--seed", type=cli.nonnegative_int, default=None,
                        help="seed of the episodes' resets (default: each model's own run seed, "
                             "which repeats the run's final evaluation)")
    parser.add_argument("--sample", action="store_true",
                        help="sample the policy's actions instead of taking the most probable "
                             "(policy-gradient models only)")
    parser.add_argument("--initial", action="store_true",
                        help="the network the run started from (its seed's initial weights): an "
                             "untrained agent")
    parser.add_argument("--env-id", default=None,
                        help="check that the models were trained on this environment (default: each "
                             "model's own)")
    parser.add_argument("--video", type=Path, default=None, metavar="FILE",
                        help="also render the first episode of the (one) model to FILE, a .gif or .mp4")
    parser.add_argument("--video-scale", type=cli.positive_float, default=1.0,
                        help="size of the video's frames relative to the environment's rendering")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the results to FILE")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.video is not None and args.video.suffix not in VIDEO_SUFFIXES:
            raise BadInput(f"argument --video: {args.video.name}: the video must be a "
                           f"{' or '.join(VIDEO_SUFFIXES)} file")
        models = [(path, load_model(path)) for path in find_models(args.paths)]
        if args.video is not None and len(models) != 1:
            raise BadInput(f"argument --video: renders one model, not {len(models)}")
        for path, model in models:
            check_env(model, path, args.env_id)
            if args.sample and model["script"] == "dqn.py":
                raise BadInput(f"{path}: --sample: a DQN model has no policy to sample (it acts "
                               "greedily in its Q-values)")
        if args.video is not None:
            check_rendering(models[0][1])
    except BadInput as exc:
        parser.error(str(exc))
    cli.check_numerics(parser)
    episodes = args.episodes or (1 if args.video is not None else 100)
    how = "sampled" if args.sample else "greedy"
    results = []
    for path, model in models:
        seed = model["seed"] if args.seed is None else args.seed
        net = actor(model, args.initial)
        summary = evaluate(model, net, episodes, seed, args.sample)
        print(f"{path}: mean {summary['mean_return']:.1f} ± {summary['std_return']:.1f} over "
              f"{plural(episodes, 'episode')} ({how}{', initial weights' if args.initial else ''})")
        results.append({"path": str(path), "env_id": model["env_id"], "algorithm": model["algorithm"],
                        "seed": seed, "actions": how, "initial": args.initial, **summary})
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.json}")
    path, model = models[0]
    if args.video is None:
        watch = command("python", "evaluate.py", path, "--video", video_of(model))
        print(f"watch {'it' if len(models) == 1 else 'one'}: {watch}")
        return 0
    seed = model["seed"] if args.seed is None else args.seed
    replaced = " (it replaces the file that was there)" if args.video.exists() else ""
    frames, total = record_video(model, actor(model, args.initial), seed, args.sample, args.video,
                                 args.video_scale)
    print(f"wrote {args.video}{replaced}: the first of those episodes, return {total:.1f}, "
          f"{plural(frames, 'frame')} (one per step); open it in a browser or an image viewer")
    return 0


def video_of(model: dict) -> Path:
    """The video a hint suggests for ``model``, a file of its own: ``runs/videos/<env-id>/<its
    folder>/seed_<seed>.gif``, so that watching another model does not replace it."""
    return DEFAULT_RESULTS / "videos" / model["env_id"] / model["algorithm"] / f"seed_{model['seed']}.gif"


if __name__ == "__main__":
    sys.exit(main())
