"""The time feature of Elsayed et al.'s streaming-drl code (docs/algorithms/stream-ac.md, "Time feature"):
one more observation entry that tells the learner how far into its time limit the episode is.

The entry is ``-0.5`` on the reset observation and on the first step's, then grows by ``1/T`` per step
(``T`` the time limit), so the observation of step ``k >= 1`` carries ``-0.5 + (k - 1)/T`` and the last
one of a full episode ``0.5 - 1/T``. That the first step repeats the reset's value is how the
reference wrapper counts (it appends the current value, then advances it); it is kept so that runs
compare with the reference's.
"""

import numpy as np

import gymnasium as gym

#: The value on the reset observation.
START = -0.5


class AddTimeFeature(gym.Wrapper):
    """Append the time feature to every observation of ``env`` (time limit ``time_limit`` steps)."""

    def __init__(self, env, time_limit):
        super().__init__(env)
        if time_limit is None or int(time_limit) < 1:
            raise ValueError(f"the time feature needs a time limit of at least one step, got {time_limit!r}")
        self.time_limit = int(time_limit)
        self.epi_time = START
        n = int(np.prod(env.observation_space.shape)) + 1
        self.observation_space = gym.spaces.Box(low=-np.inf, high=np.inf, shape=(n,), dtype=np.float32)

    def _with_time(self, obs):
        flat = np.asarray(obs, dtype=np.float32).reshape(-1)
        return np.concatenate((flat, np.array([self.epi_time], dtype=np.float32)))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.epi_time = START
        return self._with_time(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs = self._with_time(obs)
        self.epi_time += 1.0 / self.time_limit
        return obs, reward, terminated, truncated, info


def time_limit_of(env, max_episode_steps=None):
    """The time limit the feature counts to: ``max_episode_steps`` if given, else the env spec's."""
    if max_episode_steps is not None:
        return max_episode_steps
    spec = getattr(env, "spec", None)
    return getattr(spec, "max_episode_steps", None)
