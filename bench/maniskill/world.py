#!/usr/bin/env python3
"""The real ManiSkill3 AnymalC-Reach-v1 (CPU PhysX, as registered; `ms.py`'s `make_env`) served as a
streamrl external world, so that our learners stream through the bridge into the paper's own
simulator (configs/quadruped/maniskill/, docs/protocol.md "External worlds").

Observation: ManiSkill's 35 state values; action: 12 values in [-1, 1] (ManiSkill's normalised
`pd_joint_delta_pos`); reward: `normalized_dense`; episodes end on success or fall (terminated) or at
200 steps (truncated), and `info["success"]` is passed on. Every reset is seeded by the run.

Run from the repository root with the ManiSkill venv's python first on PATH and MS_ASSET_DIR set
(README.md in this directory, "Setup"):

    PATH=/work/venv-ms/bin:$PATH MS_ASSET_DIR=/work/venv-ms/ms_assets streamrl run configs/quadruped/maniskill/broken-leg-obgd.toml
"""

import gymnasium as gym
import numpy as np
import torch

from ms import make_env
from streamrl_world import serve


class AnymalReach:
    """One CPU env of AnymalC-Reach-v1 with gymnasium's unbatched numpy interface."""

    def __init__(self):
        self.env = make_env()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (35,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)

    def reset(self, *, seed=None, options=None):
        # ManiSkill seeds numpy's legacy RandomState, which takes 32 bits; the run's seeds have 63.
        obs, _ = self.env.reset(seed=None if seed is None else seed % 2**32)
        return obs[0].cpu().numpy().astype(np.float32), {}

    def step(self, action):
        a = torch.as_tensor(np.asarray(action, dtype=np.float32))[None]
        obs, reward, terminated, truncated, info = self.env.step(a)
        return (obs[0].cpu().numpy().astype(np.float32), float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), {"success": bool(info["success"][0])})

    def close(self):
        self.env.close()


if __name__ == "__main__":
    serve(AnymalReach(), name="AnymalC-Reach-v1 (ManiSkill3 CPU)")
