"""ctypes mirrors of the Rust wire types in common/src/wire.rs.

iceoryx2 checks only a type's name, size and alignment, so a field moved on one side and not the
other would pass unnoticed; tests/python_world.rs compares every field offset against the Rust
layout (`python -m streamrl_world --layout`) and fails on any drift.
"""

import ctypes

#: Version of every message layout and of the stream protocol (common/src/wire.rs).
PROTOCOL_VERSION = 3
#: Largest observation a Step carries.
MAX_OBS = 384
#: Largest action a request carries.
MAX_ACT = 32

# Step.flags
TERMINATED = 1
TRUNCATED = 1 << 1
SUCCESS = 1 << 2
FIRST = 1 << 3

# WorldRequest.kind and .flags
HELLO = 0
RESET = 1
STEP = 2
CLOSE = 3
SEEDED = 1

# WorldInfo.flags
HAS_SUCCESS = 1


class Step(ctypes.Structure):
    """A world's answer to a reset (FIRST) or a step."""

    _fields_ = [
        ("protocol", ctypes.c_uint32),
        ("obs_len", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("step", ctypes.c_uint64),
        ("episode", ctypes.c_uint64),
        ("reward", ctypes.c_float),
        ("flags", ctypes.c_uint32),
        ("phase", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("obs", ctypes.c_float * MAX_OBS),
    ]

    @staticmethod
    def type_name():
        return "streamrl::Step"


class Action(ctypes.Structure):
    """learner-proc's answer to a Step (mirrored for completeness; worlds receive WorldRequest)."""

    _fields_ = [
        ("protocol", ctypes.c_uint32),
        ("act_len", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("act", ctypes.c_float * MAX_ACT),
    ]

    @staticmethod
    def type_name():
        return "streamrl::Action"


class WorldRequest(ctypes.Structure):
    """sim-proc or eval-proc asking its world for a hello, reset, step or close."""

    _fields_ = [
        ("protocol", ctypes.c_uint32),
        ("kind", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("seed", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("act_len", ctypes.c_uint32),
        ("act", ctypes.c_float * MAX_ACT),
    ]

    @staticmethod
    def type_name():
        return "streamrl::WorldRequest"


class WorldInfo(ctypes.Structure):
    """The handshake: protocol version, sizes and name of a world."""

    _fields_ = [
        ("protocol", ctypes.c_uint32),
        ("obs_dim", ctypes.c_uint32),
        ("act_dim", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("name", ctypes.c_uint8 * 64),
    ]

    @staticmethod
    def type_name():
        return "streamrl::WorldInfo"


TYPES = [Step, Action, WorldRequest, WorldInfo]


def layout():
    """{type name: {"size", "align", "fields": {field: offset}}} of every mirrored type."""
    out = {}
    for t in TYPES:
        out[t.type_name()] = {
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
    return out
