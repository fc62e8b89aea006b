"""A one-dimensional reach task as a gymnasium.Env, served as a streamrl world (tests/python_world.rs).

Observation: the target t ~ U(-1, 1), drawn at reset from the seed streamrl passes. Action a in
[-1, 1]. Reward -|a - t| per step; the episode terminates with success when |a - t| < 0.1 and is
truncated after 20 steps. A random policy returns about -8, one that has learnt a = t about -0.05;
`--flip-reward` makes the training world reward moving away (what a learner with a sign-flipped
update does on the true reward) while evaluation keeps the true reward: success then falls to 0.
`--no-success` leaves `info["success"]` out: a world without a success signal, reported by its return.
`--horizon=N` truncates after N steps instead of 20; `--no-terminate` lets a success run on to the
truncation (every episode is then exactly N steps long); `--step-delay-ms=N` makes the training world
take at least N ms per step (a run that lasts long enough to be interrupted on any machine).
"""

import sys
import time

import gymnasium as gym
import numpy as np

from streamrl_world import serve


class Reach(gym.Env):
    def __init__(self, flip=False, obs_dim=1, act_dim=1, success_info=True, horizon=20, terminate=True, delay_s=0.0):
        # Extra observation entries are zero, extra actions ignored (`--obs-dim`/`--act-dim`: the wire at
        # a real task's sizes, e.g. Humanoid-v5's 348 and 17).
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        self.sign = -1.0 if flip else 1.0
        self.success_info = success_info
        self.horizon, self.terminate, self.delay_s = horizon, terminate, delay_s
        self.t = 0.0
        self.n = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = float(self.np_random.uniform(-1.0, 1.0))
        self.n = 0
        return self._obs(), {}

    def _obs(self):
        o = np.zeros(self.observation_space.shape, np.float32)
        o[0] = self.t
        return o

    def step(self, action):
        if self.delay_s:
            time.sleep(self.delay_s)
        err = abs(float(action[0]) - self.t)
        self.n += 1
        success = err < 0.1
        reward = self.sign * -err
        info = {"success": success} if self.success_info else {}
        return self._obs(), reward, success and self.terminate, self.n >= self.horizon, info


if __name__ == "__main__":
    import os

    # Only the training world flips: evaluation keeps measuring the true task.
    flip = "--flip-reward" in sys.argv and os.environ.get("STREAMRL_WORLD") == "train"
    def arg(name, default):
        hits = [a.split("=", 1)[1] for a in sys.argv if a.startswith(f"--{name}=")]
        return int(hits[0]) if hits else default

    env = Reach(
        flip=flip,
        obs_dim=arg("obs-dim", 1),
        act_dim=arg("act-dim", 1),
        success_info="--no-success" not in sys.argv,
        horizon=arg("horizon", 20),
        terminate="--no-terminate" not in sys.argv,
        delay_s=arg("step-delay-ms", 0) / 1000.0 if os.environ.get("STREAMRL_WORLD") == "train" else 0.0,
    )
    serve(env, name="Reach1D")
