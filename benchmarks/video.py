"""What writing a video costs: the frames of one CartPole episode (random actions until ``--frames``,
resetting as needed), encoded as a GIF by ``evaluate.write_video`` (PIL's fast octree, a palette
per frame) and by imageio's GIF writer at its defaults (PIL's median cut), alternately, in this
process. Prints each way's seconds (the median of ``--repeats``) and their ratio.

    python -m benchmarks.video --doc docs/speed.md
"""

from __future__ import annotations

from lab import numerics  # first: importing lab pins torch's and NumPy's code paths

import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np

import evaluate
from benchmarks.printed import Printed, printed_parser


def frames_of_cartpole(count: int) -> list[np.ndarray]:
    env = gym.make("CartPole-v1", render_mode="rgb_array")
    env.reset(seed=0)
    frames = []
    for step in range(count):
        frames.append(env.render())
        _, _, terminated, truncated, _ = env.step(step % 2)
        if terminated or truncated:
            env.reset()
    env.close()
    return frames


def main(argv: list[str] | None = None) -> None:
    parser = printed_parser(__doc__, "video-encoding")
    parser.add_argument("--frames", type=int, default=500,
                        help="frames of the video (CartPole's longest episode)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    frames = frames_of_cartpole(args.frames)
    ways = {"evaluate.write_video (PIL's fast octree)": lambda path: evaluate.write_video(path, frames, 50),
            "imageio's GIF writer (median cut)":
                lambda path: imageio.mimsave(path, frames, duration=20, loop=0)}
    seconds: dict[str, list[float]] = {name: [] for name in ways}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.repeats):
            for name, write in ways.items():
                start = time.perf_counter()
                write(Path(folder) / "video.gif")
                seconds[name].append(time.perf_counter() - start)
    ours, theirs = (statistics.median(s) for s in seconds.values())
    height, width = frames[0].shape[:2]
    printed = Printed(f"{numerics.cpu_model()}: {args.frames} CartPole frames of {width} x {height} to a "
                      f"GIF, the median of {args.repeats}:", "")
    for name, s in seconds.items():
        printed.add(f"- {name}: {statistics.median(s):.2f} s")
    printed.add(f"- imageio's way takes {theirs / ours:.1f} times as long")
    printed.write(args.doc, "video-encoding")


if __name__ == "__main__":
    main()
