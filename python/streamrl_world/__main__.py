"""``python -m streamrl_world ENV_ID [--kwargs JSON] [--max-episode-steps N]``: serve a registered
gymnasium environment; ``python -m streamrl_world --layout``: print the wire mirrors' layout as JSON
(tests/python_world.rs compares it with the Rust types)."""

import argparse
import json
import sys

from . import wire


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m streamrl_world", description=__doc__)
    p.add_argument("env_id", nargs="?", help="gymnasium environment id, e.g. Pendulum-v1")
    p.add_argument("--kwargs", default="{}", help="JSON keyword arguments for gymnasium.make")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--import", dest="modules", action="append", default=[], help="module that registers env_id")
    p.add_argument("--layout", action="store_true", help="print the wire layout as JSON and exit")
    a = p.parse_args(argv)
    if a.layout:
        json.dump(wire.layout(), sys.stdout, indent=1, sort_keys=True)
        print()
        return 0
    if not a.env_id:
        p.error("an environment id is required")
    import importlib

    import gymnasium as gym

    from .world import serve

    for m in a.modules:
        importlib.import_module(m)
    kwargs = json.loads(a.kwargs)
    if a.max_episode_steps is not None:
        kwargs["max_episode_steps"] = a.max_episode_steps
    serve(gym.make(a.env_id, **kwargs), name=a.env_id)
    return 0


if __name__ == "__main__":
    sys.exit(main())
