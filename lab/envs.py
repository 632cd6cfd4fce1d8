"""The environments of a batch: one gymnasium environment per run (or per evaluation episode),
stepped together, each reset from its own stream.

Every reset goes through the run's own environment (``env.reset``), whose generator, in training, is
the run's reset stream (``lab.streams.RESETS``); in evaluation each reset names its seed. CartPole's
steps are computed by ``lab.cartpole`` (the same float64 operations as ``CartPoleEnv``, to the bit,
for all environments at once: a fraction of what gymnasium's wrapped step costs); other
environments step one by one through their own ``step``. This is the only module that touches
gymnasium's internals: the state a ``CartPoleEnv`` reset to, and an environment's generator.

``make`` is how the project makes an environment: ``gym.make``, and for DQN on Box actions
(``--action-bins K``) gymnasium's ``DiscretizeAction``, whose ``Discrete(K^d)`` actions are the points
of a grid of K values on each of the d dimensions (the centres of K equal bins between the bounds).
"""

from __future__ import annotations

from lab import streams
from lab.cartpole import CartPoles, Step, cartpoles, is_plain_cartpole

import pickle
from functools import cache

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import DiscretizeAction


def make(env_id: str, action_bins: int | None = None, **kwargs) -> gym.Env:
    """``gym.make(env_id, **kwargs)``; with ``action_bins`` K, its Box actions made the K^d points of
    a grid (``DiscretizeAction``: point i takes, on dimension j, the centre of bin
    ``np.unravel_index(i, (K,) * d)[j]`` of K equal bins between the bounds)."""
    env = gym.make(env_id, **kwargs)
    return env if action_bins is None else DiscretizeAction(env, bins=action_bins)


@cache
def discrete_actions(env_id: str, action_bins: int | None = None) -> int:
    """How many actions a DQN run of ``env_id`` chooses from: its Discrete actions, or the points of
    its grid of ``action_bins`` values a dimension (``make``)."""
    env = make(env_id, action_bins)
    try:
        return int(env.action_space.n)
    finally:
        env.close()


class EnvPool:
    """``size`` environments of ``env_id``. With ``seeds`` (training), environment k resets from run
    ``seeds[k]``'s reset stream (``lab.streams``), given to it before its first reset; without
    (evaluation), every reset names its seed. With ``action_bins``, Box actions are a grid (``make``).

    With ``per_run`` E (rollouts), each run owns E environments: environment ``k * E + e`` is run
    k's e-th, ``seeds`` has one seed per run, and environment e resets from the run's stream
    ``(RESETS, e)``. A run's checkpoint then holds its environments mid-episode (``run_state``):
    CartPole's as the state and step count of ``lab.cartpole``'s simulator, any other environment
    pickled whole (its wrappers' counters, its physics state and its generator)."""

    def __init__(self, env_id: str, size: int, seeds: list[int] | None = None,
                 per_run: int | None = None, action_bins: int | None = None) -> None:
        self.env_id, self.per_run, self.action_bins = env_id, per_run, action_bins
        self._seeds = seeds if per_run is None else [s for s in seeds for _ in range(per_run)]
        self._keys = [(streams.RESETS,)] * size if per_run is None else [
            (streams.RESETS, e) for _ in seeds for e in range(per_run)]
        size = size if per_run is None else size * per_run
        self.envs = [make(env_id, action_bins) for _ in range(size)]
        first = self.envs[0]
        self.observation_space, self.action_space = first.observation_space, first.action_space
        self.obs_dim = int(self.observation_space.shape[0])
        self.continuous = isinstance(self.action_space, gym.spaces.Box)  # else Discrete
        self.n_actions = None if self.continuous else int(self.action_space.n)
        self.max_episode_steps = first.spec.max_episode_steps if first.spec else None
        self._seeded = [False] * size  # whether environment k has its generator
        self._cartpoles: CartPoles | None = cartpoles(first, size) if is_plain_cartpole(first) else None
        # each one's last observation, for the environments that step one by one (CartPole's steps
        # give them all): never an array that step returned, which is its caller's
        self._obs = np.zeros((size, self.obs_dim), dtype=np.float32)

    def resize(self, size: int) -> None:
        """Exactly ``size`` environments (an evaluation of another number of episodes than before)."""
        while len(self.envs) < size:
            self.envs.append(make(self.env_id, self.action_bins))
            self._seeded.append(False)
        for env in self.envs[size:]:
            env.close()
        del self.envs[size:], self._seeded[size:]
        if self._cartpoles is not None:
            self._cartpoles = cartpoles(self.envs[0], size)
        self._obs = np.zeros((size, self.obs_dim), dtype=np.float32)

    def reset(self, k: int, seed: int | None = None) -> np.ndarray:
        """Start a new episode of environment k (from ``seed`` if given); its first observation."""
        if seed is None and self._seeds is not None and not self._seeded[k]:
            self.envs[k].unwrapped.np_random = self._reset_stream(k)
        obs, _ = self.envs[k].reset(seed=seed)
        self._seeded[k] = True
        if self._cartpoles is not None:
            self._cartpoles.start(k, self.envs[k].unwrapped.state)
        self._obs[k] = obs
        return obs

    def step(self, actions: np.ndarray, active: list[int]) -> Step:
        """One step of each environment of ``active`` (indices, in order) with its action from
        ``actions`` (``(n,)``, Box: ``(n, act_dim)``). Returns the observations ``(n, obs_dim)``
        float32 (a new array, the caller's: the pool does not write it again, a reset included; the
        other environments' rows are their last), the rewards ``(n,)`` (zeros for the others), and
        the environments whose episode ended: ``(k, terminated, truncated)``."""
        if self._cartpoles is not None:
            return self._cartpoles.step(np.asarray(actions), active)
        obs, rewards, ended = self._obs.copy(), np.zeros(len(self.envs)), []
        sent = actions[active] if self.continuous else np.asarray(actions)[active].tolist()  # ints
        for k, action in zip(active, sent, strict=True):
            obs[k], rewards[k], terminated, truncated, _ = self.envs[k].step(action)
            if terminated or truncated:
                ended.append((k, bool(terminated), bool(truncated)))
        self._obs = obs.copy()
        return obs, rewards, ended

    def clip(self, actions: np.ndarray) -> np.ndarray:
        """Box actions clipped to the bounds (what the environment receives); others as they are."""
        if not self.continuous:
            return actions
        return np.clip(actions, self.action_space.low, self.action_space.high)

    def run_state(self, k: int) -> dict:
        """Run k's piece of a checkpoint: its environment's generator (None before its first reset),
        taken between two episodes; with ``per_run``, each of its environments as it stands."""
        if self.per_run is None:
            generator = self.envs[k].unwrapped.np_random
            return {"env_rng": generator.bit_generator.state if self._seeded[k] else None}
        return {"envs": [self._mid_episode(j) for j in self._owned(k)]}

    def load_run_state(self, k: int, state: dict) -> None:
        if self.per_run is not None:
            for j, saved in zip(self._owned(k), state["envs"], strict=True):
                self._restore(j, saved)
        elif state["env_rng"] is not None:
            generator = streams.generator(self._seeds[k], streams.RESETS)
            generator.bit_generator.state = state["env_rng"]
            self.envs[k].unwrapped.np_random = generator
            self._seeded[k] = True

    def _reset_stream(self, k: int) -> np.random.Generator:
        """Environment k's reset stream, as it starts."""
        return np.random.default_rng(streams.child(self._seeds[k], *self._keys[k]))

    def _owned(self, k: int) -> range:
        return range(k * self.per_run, (k + 1) * self.per_run)

    def _mid_episode(self, j: int) -> dict:
        """Environment j as it stands: CartPole's simulated state, or the environment pickled."""
        if not self._seeded[j]:
            return {"started": False}
        if self._cartpoles is not None:
            return {"started": True, "rng": self.envs[j].unwrapped.np_random.bit_generator.state,
                    "cartpole": self._cartpoles.saved(j)}
        return {"started": True, "pickled": pickle.dumps(self.envs[j])}

    def _restore(self, j: int, saved: dict) -> None:
        if not saved["started"]:
            return
        if "pickled" in saved:
            self.envs[j].close()
            self.envs[j] = pickle.loads(saved["pickled"])
        else:
            generator = self._reset_stream(j)
            generator.bit_generator.state = saved["rng"]
            self.envs[j].unwrapped.np_random = generator
            self._cartpoles.restore(j, *saved["cartpole"])
        self._seeded[j] = True

    def close(self) -> None:
        for env in self.envs:
            env.close()

