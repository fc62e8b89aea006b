"""Serve a gymnasium-shaped environment as one world of a streamrl run.

The run's supervisor starts the world's command twice, once per role, with the run's iceoryx2
namespace in the environment:

* ``STREAMRL_WORLD``: ``train`` (sim-proc drives it) or ``eval`` (eval-proc drives it),
* ``STREAMRL_NAMESPACE``: the namespace id, ``STREAMRL_IOX_ROOT``: its root directory,
* ``STREAMRL_SPIN_US``: how long to spin for a request before blocking,
* ``STREAMRL_SUPERVISOR``, ``STREAMRL_STOPPING``: the supervisor's pid and the marker it writes
  before it signals the world itself (``_supervised_signals``).

The link (docs/protocol.md, "External worlds"): the world subscribes to WorldRequest on
``streamrl/world/<role>/request`` and answers each on ``.../reply`` (a Step of the same seq) or, for a
hello, on ``.../info`` (a WorldInfo). Actions arrive in [-1, 1] per entry and are rescaled to the
action space's bounds; ``terminated`` and ``truncated`` are kept apart, ``info["success"]`` is
reported when the environment gives one, and every reset passes ``seed=`` on to ``env.reset``.
"""

import ctypes
import os
import signal
import stat
import threading
import time

import numpy as np

from . import wire

# Queue sizes and limits of every service, identical to common/src/ipc.rs (whoever creates a service
# first fixes them, and an opener may ask for no more).
_BUFFER = 2


class WorldError(RuntimeError):
    """The world cannot be served (a space it cannot describe, a peer of another protocol)."""


def _die_with_parent():
    """SIGTERM when the supervisor dies, as the Rust processes ask for (prctl PR_SET_PDEATHSIG)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)
        if os.getppid() == 1:
            os.kill(os.getpid(), signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def _supervised_signals():
    """Take SIGTERM and SIGINT as the run's own processes do (docs/protocol.md, "Stopping an external
    world"): one sent by the supervisor, or one after the supervisor died, ends the world; one from
    anyone else (a batch system signalling every process of a job at once, a user killing this
    process) is passed on to the supervisor, which stops the whole run cleanly and then closes the
    world. A Python handler cannot see who sent a signal, so the supervisor writes the marker
    ``STREAMRL_STOPPING`` before it signals a world itself."""
    supervisor = os.environ.get("STREAMRL_SUPERVISOR", "")
    marker = os.environ.get("STREAMRL_STOPPING")
    if not supervisor.isdigit() or not marker or threading.current_thread() is not threading.main_thread():
        return  # not a supervisor's world (or not its main thread): Python's default handling stays
    supervisor, parent = int(supervisor), os.getppid()

    def on_signal(signum, _frame):
        if os.getppid() != parent or os.path.exists(marker):
            raise SystemExit(130)
        try:
            os.kill(supervisor, signum)
        except OSError:
            raise SystemExit(130) from None  # the supervisor is gone

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)


def _make_private(root, prefix):
    """Owner-only permissions on the namespace's files, as common/src/ipc.rs does (make_private)."""
    paths = []
    for d, _, files in os.walk(root):
        paths += [os.path.join(d, f) for f in files]
    try:
        paths += [os.path.join("/dev/shm", f) for f in os.listdir("/dev/shm") if f.startswith(prefix)]
    except OSError:
        pass
    for p in paths:
        try:
            mode = stat.S_IMODE(os.stat(p).st_mode)
            if mode & 0o077:
                os.chmod(p, mode & 0o700)
        except OSError:
            pass


def _spaces(env):
    """(obs_dim, act_dim, low, high) of a Box observation and action space."""
    obs_space, act_space = env.observation_space, env.action_space
    for what, space in (("observation", obs_space), ("action", act_space)):
        if getattr(space, "shape", None) is None or not hasattr(space, "low"):
            raise WorldError(f"the {what} space {space!r} is not a Box; streamrl streams continuous vectors")
    obs_dim = int(np.prod(obs_space.shape))
    act_dim = int(np.prod(act_space.shape))
    if not 1 <= obs_dim <= wire.MAX_OBS:
        raise WorldError(f"observation size {obs_dim} is outside 1..{wire.MAX_OBS} (the wire's limit)")
    if not 1 <= act_dim <= wire.MAX_ACT:
        raise WorldError(f"action size {act_dim} is outside 1..{wire.MAX_ACT} (the wire's limit)")
    low = np.asarray(act_space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(act_space.high, dtype=np.float64).reshape(-1)
    return obs_dim, act_dim, low, high, act_space


class _Link:
    """The world's iceoryx2 ports in the run's namespace."""

    def __init__(self, role, namespace, root):
        import iceoryx2 as iox2

        self.iox2 = iox2
        if not root.endswith("/"):
            root += "/"
        os.makedirs(root, mode=0o700, exist_ok=True)
        cfg = iox2.config.default()
        cfg.global_cfg.root_path = iox2.Path.new(root)
        cfg.global_cfg.prefix = iox2.FileName.new(f"{namespace}_")
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(f"{role}-world"))
            .config(cfg)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        base = f"streamrl/world/{role}"
        self.requests = self._pubsub(f"{base}/request", wire.WorldRequest).subscriber_builder().buffer_size(_BUFFER).create()
        self.listener = self._event(f"{base}/request").listener_builder().create()
        self.replies = self._pubsub(f"{base}/reply", wire.Step).publisher_builder().max_loaned_samples(2).create()
        self.reply_notifier = self._event(f"{base}/reply").notifier_builder().create()
        self.infos = self._pubsub(f"{base}/info", wire.WorldInfo).publisher_builder().max_loaned_samples(2).create()
        self.info_notifier = self._event(f"{base}/info").notifier_builder().create()
        _make_private(root, f"{namespace}_")

    def _pubsub(self, name, t):
        return (
            self.node.service_builder(self.iox2.ServiceName.new(name))
            .publish_subscribe(t)
            .max_publishers(1)
            .max_subscribers(4)
            .max_nodes(8)
            .subscriber_max_buffer_size(_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    def _event(self, name):
        return (
            self.node.service_builder(self.iox2.ServiceName.new(name))
            .event()
            .max_notifiers(2)
            .max_listeners(4)
            .max_nodes(8)
            .open_or_create()
        )

    def receive(self, spin_s):
        """The next request (a copy), spinning up to spin_s seconds, then blocking on the event."""
        t0 = time.perf_counter()
        spins = 0
        while True:
            sample = self.requests.receive()
            if sample is not None:
                req = wire.WorldRequest()
                ctypes.memmove(ctypes.byref(req), sample.payload_ptr, ctypes.sizeof(req))
                sample.delete()
                self.listener.try_wait()  # drain the wake-up (docs/architecture.md, the pitfall)
                return req
            spins += 1
            if time.perf_counter() - t0 < spin_s:
                if spins % 32 == 0:
                    os.sched_yield()
                continue
            try:
                self.listener.timed_wait(self.iox2.Duration.from_millis(50))
            except self.iox2.ListenerWaitError as e:
                # A signal cut the wait short; its handler (_supervised_signals) has run by now.
                if "InterruptSignal" not in str(e):
                    raise

    def close(self):
        # Ports before the node, the node last (iceoryx2 warns otherwise).
        for port in ("requests", "listener", "replies", "reply_notifier", "infos", "info_notifier"):
            obj = getattr(self, port, None)
            if obj is not None and hasattr(obj, "delete"):
                obj.delete()
            setattr(self, port, None)
        self.node = None


def serve(env, *, name=None, role=None, namespace=None, root=None):
    """Serve ``env`` (a gymnasium.Env, a callable returning one, or any object with gymnasium's
    ``reset(seed=...)``/``step(action)`` and Box ``observation_space``/``action_space``) until the run
    closes it. Role and namespace default to what the supervisor put in the environment."""
    if callable(env) and not hasattr(env, "step"):
        env = env()
    role = role or os.environ.get("STREAMRL_WORLD", "train")
    namespace = namespace or os.environ.get("STREAMRL_NAMESPACE")
    root = root or os.environ.get("STREAMRL_IOX_ROOT")
    if not namespace or not root:
        raise WorldError("no run to serve: STREAMRL_NAMESPACE and STREAMRL_IOX_ROOT are unset (streamrl run sets them)")
    spin_s = float(os.environ.get("STREAMRL_SPIN_US", "1000")) * 1e-6
    if name is None:
        spec = getattr(env, "spec", None)
        name = getattr(spec, "id", None) or type(env).__name__
    obs_dim, act_dim, low, high, act_space = _spaces(env)
    bounded = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
    scale, mid = (high - low) / 2.0, (high + low) / 2.0
    act_dtype = getattr(act_space, "dtype", np.float32)
    act_shape = act_space.shape
    has_success = False

    _supervised_signals()
    _die_with_parent()
    link = _Link(role, namespace, root)
    step = wire.Step()
    step.protocol = wire.PROTOCOL_VERSION
    step.obs_len = obs_dim
    obs_view = np.ctypeslib.as_array(step.obs)
    try:
        while True:
            req = link.receive(spin_s)
            if req.protocol != wire.PROTOCOL_VERSION:
                raise WorldError(
                    f"protocol version mismatch: the run sent v{req.protocol}, this streamrl_world speaks "
                    f"v{wire.PROTOCOL_VERSION} (install the python/ package of the same checkout)"
                )
            if req.kind == wire.HELLO:
                info = wire.WorldInfo()
                info.protocol = wire.PROTOCOL_VERSION
                info.obs_dim, info.act_dim, info.seq = obs_dim, act_dim, req.seq
                info.flags = wire.HAS_SUCCESS if has_success else 0
                raw = name.encode()[:63]
                ctypes.memmove(info.name, raw, len(raw))
                link.infos.send_copy(info)
                link.info_notifier.notify()
                continue
            if req.kind == wire.CLOSE:
                return
            if req.kind == wire.RESET:
                seed = int(req.seed) if req.flags & wire.SEEDED else None
                obs, info = env.reset(seed=seed)
                reward, flags = 0.0, wire.FIRST
            elif req.kind == wire.STEP:
                if req.act_len != act_dim:
                    raise WorldError(f"step {req.seq}: {req.act_len} action values, this world takes {act_dim}")
                a = np.clip(np.ctypeslib.as_array(req.act)[:act_dim].astype(np.float64), -1.0, 1.0)
                if bounded:
                    a = mid + scale * a
                obs, reward, terminated, truncated, info = env.step(a.astype(act_dtype).reshape(act_shape))
                flags = (wire.TERMINATED if terminated else 0) | (wire.TRUNCATED if truncated else 0)
                if isinstance(info, dict) and "success" in info:
                    has_success = True
                    if bool(np.any(info["success"])):
                        flags |= wire.SUCCESS
            else:
                raise WorldError(f"request {req.seq}: unknown kind {req.kind}")
            obs_view[:obs_dim] = np.asarray(obs, dtype=np.float32).reshape(-1)
            step.seq, step.reward, step.flags = req.seq, float(reward), flags
            link.replies.send_copy(step)
            link.reply_notifier.notify()
    finally:
        link.close()
        close = getattr(env, "close", None)
        if close is not None:
            close()
