"""Tiny environments with the spaces the scripts refuse, registered on import:
``--env-id tests.odd_spaces:ImageObservations-v0`` (and ``DictObservations-v0``,
``TupleObservations-v0``, ``MultiDiscreteActions-v0``)."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

FLAT = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


class OneStep(gym.Env):
    """An episode of one step, with the spaces it is given."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


SPACES = {
    "ImageObservations-v0": (spaces.Box(0, 255, shape=(8, 8, 3), dtype=np.uint8), spaces.Discrete(2)),
    "DictObservations-v0": (spaces.Dict({"position": FLAT}), spaces.Discrete(2)),
    "TupleObservations-v0": (spaces.Tuple((FLAT, FLAT)), spaces.Discrete(2)),
    "MultiDiscreteActions-v0": (FLAT, spaces.MultiDiscrete([2, 3])),
}

for name, (observations, actions) in SPACES.items():
    if name not in gym.registry:
        gym.register(name, entry_point=OneStep,
                     kwargs={"observation_space": observations, "action_space": actions})
