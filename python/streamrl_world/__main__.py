"""``python -m streamrl_world ENV_ID [--kwargs JSON] [--max-episode-steps N] [--time-feature]``: serve a
registered gymnasium environment (``--time-feature`` appends the streaming-drl time feature,
``streamrl_world.time_feature``); ``python -m streamrl_world --layout``: print the wire mirrors' layout as JSON
(tests/python_world.rs compares it with the Rust types)."""

import argparse
import json
import sys

from . import wire


def parser():
    p = argparse.ArgumentParser(prog="python -m streamrl_world", description=__doc__)
    p.add_argument("env_id", nargs="?", help="gymnasium environment id, e.g. Pendulum-v1")
    p.add_argument("--kwargs", default="{}", help="JSON keyword arguments for gymnasium.make")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--import", dest="modules", action="append", default=[], help="module that registers env_id")
    p.add_argument("--layout", action="store_true", help="print the wire layout as JSON and exit")
    p.add_argument(
        "--time-feature",
        action="store_true",
        help="append the time feature (-0.5 at reset, +1/T per step, T the time limit) to every observation",
    )
    return p


def make_env(a):
    """The environment the parsed arguments ``a`` describe, with the time feature if asked for."""
    import importlib

    import gymnasium as gym

    for m in a.modules:
        importlib.import_module(m)
    kwargs = json.loads(a.kwargs)
    if a.max_episode_steps is not None:
        kwargs["max_episode_steps"] = a.max_episode_steps
    env = gym.make(a.env_id, **kwargs)
    if a.time_feature:
        from .time_feature import AddTimeFeature, time_limit_of

        limit = time_limit_of(env, a.max_episode_steps)
        if limit is None:
            raise SystemExit(f"--time-feature: {a.env_id} has no time limit; give --max-episode-steps")
        env = AddTimeFeature(env, limit)
    return env


def main(argv=None):
    p = parser()
    a = p.parse_args(argv)
    if a.layout:
        json.dump(wire.layout(), sys.stdout, indent=1, sort_keys=True)
        print()
        return 0
    if not a.env_id:
        p.error("an environment id is required")
    from .world import serve

    serve(make_env(a), name=a.env_id)
    return 0


if __name__ == "__main__":
    sys.exit(main())
