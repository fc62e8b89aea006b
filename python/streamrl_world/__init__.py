"""streamrl_world: serve any gymnasium environment as a world of a streamrl run, over iceoryx2 shared
memory, with the official iceoryx2 Python bindings.

    import gymnasium as gym
    from streamrl_world import serve
    serve(gym.make("Pendulum-v1"))
"""

from . import wire
from .world import WorldError, serve

__all__ = ["serve", "WorldError", "wire"]
