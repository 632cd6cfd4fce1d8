"""A CartPole whose episodes are long and slow (a stop waits long for an episode's end), registered
as ``SlowCartPole-v0`` on import: ``--env-id tests.slow_env:SlowCartPole-v0``, from the project's
folder (and on Ray, whose tasks run in a copy of it)."""

import time

import gymnasium as gym
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

STEP_SECONDS = 0.001
EPISODE_STEPS = 500  # about 0.5 s an episode, 1 s a round of two runs


class SlowCartPole(CartPoleEnv):
    """CartPole that never falls (the pole's state still moves) and takes ``STEP_SECONDS`` a step."""

    def step(self, action):
        time.sleep(STEP_SECONDS)
        obs, reward, _, truncated, info = super().step(action)
        return obs, reward, False, truncated, info


if "SlowCartPole-v0" not in gym.registry:
    gym.register("SlowCartPole-v0", entry_point=SlowCartPole, max_episode_steps=EPISODE_STEPS)
