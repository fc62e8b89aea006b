"""``python -m streamrl_world.null [--obs N] [--act M]``: a world without physics, for measuring the
bridge itself (``streamrl bench bridge``). Its ``step`` only hands back arrays it made once, so a
round trip through it is the bridge's own cost: the request and reply over iceoryx2 and what
``serve`` does per step (action rescaling, copying the observation into the reply)."""

import argparse
import sys

import numpy as np


class _Box:
    """The part of gymnasium's Box that ``serve`` reads (no gymnasium needed)."""

    def __init__(self, n, low, high):
        self.shape = (n,)
        self.low = np.full(n, low, dtype=np.float32)
        self.high = np.full(n, high, dtype=np.float32)
        self.dtype = np.float32


class NullEnv:
    """Observation and reward constant, episodes never end."""

    def __init__(self, obs_dim=35, act_dim=12):
        self.observation_space = _Box(obs_dim, -np.inf, np.inf)
        self.action_space = _Box(act_dim, -1.0, 1.0)
        self._obs = np.linspace(-1.0, 1.0, obs_dim, dtype=np.float32)
        self._info = {}

    def reset(self, seed=None):
        return self._obs, self._info

    def step(self, action):
        return self._obs, 0.0, False, False, self._info


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m streamrl_world.null", description=__doc__)
    p.add_argument("--obs", type=int, default=35, help="observation size (default: the quadruped's)")
    p.add_argument("--act", type=int, default=12, help="action size (default: the quadruped's)")
    a = p.parse_args(argv)
    from .world import serve

    serve(NullEnv(a.obs, a.act), name="null")
    return 0


if __name__ == "__main__":
    sys.exit(main())
