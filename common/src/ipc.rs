//! iceoryx2 plumbing shared by the processes: a per-run namespace, the services of the stream with their
//! QoS in one place, zero-copy send helpers and the waiting strategies.
//!
//! Knows the wire types, nothing of physics or learning. iceoryx2 notes and measured latencies:
//! docs/architecture.md, "iceoryx2: what was measured".

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::config::WaitMode;
use crate::wire::{Action, EvalReport, SnapshotHeader, Status, Step};

/// The iceoryx2 service flavour used between processes.
pub type Ipc = ipc::Service;

/// A node of a run's namespace ([`Namespace::node`]).
pub type IpcNode = Node<Ipc>;

/// An IPC failure, with what was being done.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {context}: {message}")]
    Iceoryx {
        /// What we were doing (service name, port).
        context: String,
        /// iceoryx2's error.
        message: String,
    },
    /// The peer did not show up in time.
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, String),
    /// A termination request (SIGTERM/SIGINT) arrived while waiting.
    #[error("interrupted by a termination request")]
    Interrupted,
    /// Preparing or cleaning up the namespace's files failed.
    #[error("iceoryx2 files {path}: {source}")]
    Files {
        /// File or directory.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
}

fn iox<E: core::fmt::Debug>(context: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let context = context.into();
    move |e| IpcError::Iceoryx { context, message: format!("{e:?}") }
}

/// Service names inside a namespace.
pub mod names {
    /// sim-proc → learner-proc steps (and its event).
    pub const STEP: &str = "streamrl/step";
    /// learner-proc → sim-proc actions (and its event).
    pub const ACTION: &str = "streamrl/action";
    /// learner-proc → eval-proc actor snapshots (and its event).
    pub const SNAPSHOT: &str = "streamrl/snapshot";
    /// eval-proc → learner-proc / supervisor evaluation results (and its event).
    pub const EVAL_REPORT: &str = "streamrl/eval-report";
    /// learner-proc → supervisor progress.
    pub const STATUS: &str = "streamrl/status";

    /// An external world's link (docs/protocol.md, "External worlds"): requests to the world of `role`
    /// (`train` or `eval`), its `Step` replies and its `WorldInfo` handshake.
    pub fn world(role: &str) -> [String; 3] {
        ["request", "reply", "info"].map(|s| format!("streamrl/world/{role}/{s}"))
    }
}

/// The iceoryx2 namespace of one run: its own root directory and shared-memory prefix, so several runs
/// can share a machine and a run's leftovers can be found and removed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Namespace {
    /// Short identifier, `[a-z0-9]`, also the shm file prefix stem.
    pub id: String,
}

/// Directory under which every namespace keeps its iceoryx2 management files: one per user, created
/// `0700`, so another user can neither read a run's service files nor block its creation.
pub fn iox_root() -> PathBuf {
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    PathBuf::from(format!("/tmp/streamrl-iox2-{uid}"))
}

/// Create `dir` (and missing parents) readable, writable and searchable by this user only.
fn private_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir)?;
    // An existing directory keeps its mode through `create`; make sure it is ours alone.
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
}

impl Namespace {
    /// The namespace of a run directory: a hash of its absolute path, so a restarted run finds (and
    /// cleans) the leftovers of an earlier killed run of the same directory.
    pub fn for_run_dir(run_dir: &Path) -> Self {
        let abs = std::path::absolute(run_dir).unwrap_or_else(|_| run_dir.to_path_buf());
        let mut h: u64 = 0xcbf2_9ce4_8422_2325; // FNV-1a
        for b in abs.as_os_str().as_encoded_bytes() {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        Self { id: format!("srl{:012x}", nn::rng::mix64(h) >> 16) }
    }

    /// A namespace with an explicit id (tests, benchmarks).
    pub fn named(id: &str) -> Self {
        Self { id: id.chars().filter(|c| c.is_ascii_alphanumeric()).collect::<String>().to_ascii_lowercase() }
    }

    /// Root directory of this namespace's iceoryx2 files.
    pub fn root_dir(&self) -> PathBuf {
        iox_root().join(&self.id)
    }

    /// Prefix of every file this namespace creates (in `/dev/shm` and under the root).
    pub fn prefix(&self) -> String {
        format!("{}_", self.id)
    }

    /// iceoryx2 config pointing at this namespace.
    pub fn iox_config(&self) -> Result<Config, IpcError> {
        // iceoryx2 would create these group-readable; make them private first (its shm files are 0600).
        let root = self.root_dir();
        private_dir(&iox_root())
            .and_then(|_| private_dir(&root))
            .map_err(|source| IpcError::Files { path: root.clone(), source })?;
        let mut c = Config::default();
        let mut root = self.root_dir().to_string_lossy().into_owned();
        root.push('/');
        c.global.set_root_path(&Path_::new(root.as_bytes()).map_err(iox("namespace root path"))?);
        c.global.prefix = FileName::new(self.prefix().as_bytes()).map_err(iox("namespace prefix"))?;
        Ok(c)
    }

    /// Files of this namespace currently in `/dev/shm` and under its root directory.
    pub fn leftover_files(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let prefix = self.prefix();
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    out.push(e.path());
                }
            }
        }
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            if let Ok(rd) = std::fs::read_dir(dir) {
                for e in rd.flatten() {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p, out);
                    } else {
                        out.push(p);
                    }
                }
            }
        }
        walk(&self.root_dir(), &mut out);
        let live = crate::liveness::Liveness::path(self);
        if live.exists() {
            out.push(live);
        }
        out
    }

    /// Remove every file of the namespace. Only call it when no process of the run is alive.
    pub fn remove_all(&self) -> Result<usize, IpcError> {
        let files = self.leftover_files();
        for f in &files {
            match std::fs::remove_file(f) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(IpcError::Files { path: f.clone(), source }),
            }
        }
        match std::fs::remove_dir_all(self.root_dir()) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(IpcError::Files { path: self.root_dir(), source }),
        }
        Ok(files.len())
    }

    /// A node of this namespace. Signal handling is ours (see [`termination_flag`]), not iceoryx2's.
    pub fn node(&self, name: &str) -> Result<Node<Ipc>, IpcError> {
        let cfg = self.iox_config()?;
        NodeBuilder::new()
            .name(&NodeName::new(name).map_err(iox("node name"))?)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(iox(format!("create node {name}")))
            .and_then(|node| {
                self.make_private()?;
                Ok(node)
            })
    }

    /// Restrict every file of the namespace to its owner. iceoryx2 opens the node's global management
    /// segment to everyone (0666, for monitoring across users); a run's processes share one user, so
    /// they need no more than 0600. Files created later (connections, data segments) are 0600 already.
    pub fn make_private(&self) -> Result<(), IpcError> {
        use std::os::unix::fs::PermissionsExt;
        for f in self.leftover_files() {
            let Ok(meta) = std::fs::metadata(&f) else { continue };
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                let private = std::fs::Permissions::from_mode(mode & 0o700);
                match std::fs::set_permissions(&f, private) {
                    Ok(()) => {}
                    // Another process of the run may have removed it meanwhile.
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                    Err(source) => return Err(IpcError::Files { path: f, source }),
                }
            }
        }
        Ok(())
    }
}

// `iceoryx2::prelude::Path` clashes with `std::path::Path`.
use iceoryx2::prelude::Path as Path_;

/// Per-service queue sizes; identical in every process, because `open_or_create` compares them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Snapshot payload length (actor parameters).
    pub snapshot_len: usize,
    /// Snapshots that may be outstanding at eval-proc.
    pub snapshot_queue: usize,
}

/// A publisher of fixed-size messages with its wake-up notifier.
pub struct Outbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> {
    /// The publisher port.
    pub publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    notify: bool,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
}

/// A subscriber of fixed-size messages with its wake-up listener.
pub struct Inbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> {
    /// The subscriber port.
    pub subscriber: Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
}

/// Publisher of actor snapshots (`[f32]` payload with a [`SnapshotHeader`]).
pub struct SnapshotOutbox {
    /// The publisher port.
    pub publisher: Publisher<Ipc, [f32], SnapshotHeader>,
    notifier: Notifier<Ipc>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [f32], SnapshotHeader>,
}

/// Subscriber of actor snapshots.
pub struct SnapshotInbox {
    /// The subscriber port.
    pub subscriber: Subscriber<Ipc, [f32], SnapshotHeader>,
    listener: Listener<Ipc>,
}

/// Open (or create) the pub-sub service `name`.
fn pubsub<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
    buffer: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, IpcError> {
    node.service_builder(&ServiceName::new(name).map_err(iox(name))?)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(4)
        .max_nodes(8)
        .subscriber_max_buffer_size(buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox(format!("open service {name}")))
}

/// Open (or create) the event service `name` that wakes the subscribers of the pub-sub service `name`.
fn event(node: &Node<Ipc>, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    node.service_builder(&ServiceName::new(name).map_err(iox(name))?)
        .event()
        .max_notifiers(2)
        .max_listeners(4)
        .max_nodes(8)
        .open_or_create()
        .map_err(iox(format!("open event {name}")))
}

/// Publisher side of a fixed-size message service; `notify = false` skips the wake-up syscall (spin mode).
pub fn outbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
    buffer: usize,
    notify: bool,
) -> Result<Outbox<T>, IpcError> {
    let service = pubsub::<T>(node, name, buffer)?;
    let publisher =
        service.publisher_builder().max_loaned_samples(2).create().map_err(iox(format!("publisher {name}")))?;
    let notifier = event(node, name)?.notifier_builder().create().map_err(iox(format!("notifier {name}")))?;
    Ok(Outbox { publisher, notifier, notify, service })
}

/// Subscriber side of a fixed-size message service.
pub fn inbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
    buffer: usize,
) -> Result<Inbox<T>, IpcError> {
    let service = pubsub::<T>(node, name, buffer)?;
    let subscriber =
        service.subscriber_builder().buffer_size(buffer).create().map_err(iox(format!("subscriber {name}")))?;
    let listener = event(node, name)?.listener_builder().create().map_err(iox(format!("listener {name}")))?;
    Ok(Inbox { subscriber, listener })
}

fn snapshot_service(
    node: &Node<Ipc>,
    qos: &Qos,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [f32], SnapshotHeader>, IpcError> {
    node.service_builder(&ServiceName::new(names::SNAPSHOT).map_err(iox(names::SNAPSHOT))?)
        .publish_subscribe::<[f32]>()
        .user_header::<SnapshotHeader>()
        .max_publishers(1)
        .max_subscribers(2)
        .max_nodes(8)
        .subscriber_max_buffer_size(qos.snapshot_queue + 1)
        .subscriber_max_borrowed_samples(1)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(iox("open snapshot service"))
}

impl SnapshotOutbox {
    /// Open the snapshot publisher.
    pub fn open(node: &Node<Ipc>, qos: &Qos) -> Result<Self, IpcError> {
        let service = snapshot_service(node, qos)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(qos.snapshot_len.max(1))
            .max_loaned_samples(1)
            .create()
            .map_err(iox("snapshot publisher"))?;
        let notifier = event(node, names::SNAPSHOT)?.notifier_builder().create().map_err(iox("snapshot notifier"))?;
        Ok(Self { publisher, notifier, service })
    }

    /// Publish a snapshot: one memcpy of `params` into shared memory; the reader never copies.
    pub fn send(&self, header: SnapshotHeader, params: &[f32]) -> Result<(), IpcError> {
        let mut sample = self.publisher.loan_slice_uninit(params.len()).map_err(iox("loan snapshot"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(params);
        sample.send().map_err(iox("send snapshot"))?;
        self.notifier.notify().map_err(iox("notify snapshot"))?;
        Ok(())
    }

    /// Number of connected subscribers.
    pub fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Wait until at least `n` subscribers are connected.
    pub fn wait_for_subscribers(
        &self,
        n: usize,
        timeout: Duration,
        what: &str,
        stop: &AtomicBool,
    ) -> Result<(), IpcError> {
        wait_until(|| self.subscribers() >= n, timeout, what, stop)?;
        self.publisher.update_connections().map_err(iox("update connections"))
    }
}

impl SnapshotInbox {
    /// Open the snapshot subscriber.
    pub fn open(node: &Node<Ipc>, qos: &Qos) -> Result<Self, IpcError> {
        let service = snapshot_service(node, qos)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(qos.snapshot_queue + 1)
            .create()
            .map_err(iox("snapshot subscriber"))?;
        let listener = event(node, names::SNAPSHOT)?.listener_builder().create().map_err(iox("snapshot listener"))?;
        Ok(Self { subscriber, listener })
    }

    /// Wait for the next snapshot (blocking; snapshots are rare).
    pub fn receive_wait(
        &self,
        stop: &AtomicBool,
        timeout: Option<Duration>,
    ) -> Result<Sample<Ipc, [f32], SnapshotHeader>, IpcError> {
        let waiter = Waiter::new(WaitMode::Block, 0);
        wait_for(|| self.subscriber.receive().map_err(iox("receive snapshot")), &self.listener, &waiter, stop, timeout)
    }
}

fn wait_until(
    mut ready: impl FnMut() -> bool,
    timeout: Duration,
    what: &str,
    stop: &AtomicBool,
) -> Result<(), IpcError> {
    let t0 = Instant::now();
    crate::liveness::doing(crate::liveness::Activity::WaitingForPeer, 0);
    while !ready() {
        crate::liveness::beat();
        if stop.load(Ordering::Relaxed) {
            return Err(IpcError::Interrupted);
        }
        if t0.elapsed() > timeout {
            return Err(IpcError::Timeout(timeout, what.to_string()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// Zero-copy send: loan a shared-memory chunk, write `init` into it, let `fill` complete the message
    /// in place, publish, and wake the peer.
    pub fn send_with(&self, init: T, fill: impl FnOnce(&mut T)) -> Result<(), IpcError> {
        let sample = self.publisher.loan_uninit().map_err(iox("loan"))?;
        let mut sample = sample.write_payload(init);
        fill(sample.payload_mut());
        sample.send().map_err(iox("send"))?;
        if self.notify {
            self.notifier.notify().map_err(iox("notify"))?;
        }
        Ok(())
    }

    /// Like [`Self::send_with`], but `fill` decides: `Ok(true)` sends, `Ok(false)` drops the loan unsent,
    /// an error drops it and is returned. Returns whether a message was sent.
    pub fn try_send_with<E: From<IpcError>>(
        &self,
        init: T,
        fill: impl FnOnce(&mut T) -> Result<bool, E>,
    ) -> Result<bool, E> {
        let sample = self.publisher.loan_uninit().map_err(iox("loan"))?;
        let mut sample = sample.write_payload(init);
        if !fill(sample.payload_mut())? {
            return Ok(false);
        }
        sample.send().map_err(iox("send"))?;
        if self.notify {
            self.notifier.notify().map_err(iox("notify"))?;
        }
        Ok(true)
    }

    /// Number of subscribers currently connected.
    pub fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Wait until at least `n` subscribers are connected (peers start in any order).
    pub fn wait_for_subscribers(
        &self,
        n: usize,
        timeout: Duration,
        what: &str,
        stop: &AtomicBool,
    ) -> Result<(), IpcError> {
        wait_until(|| self.subscribers() >= n, timeout, what, stop)?;
        self.publisher.update_connections().map_err(iox("update connections"))
    }
}

/// How to wait for a message.
#[derive(Debug, Clone, Copy)]
pub struct Waiter {
    /// Strategy.
    pub mode: WaitMode,
    /// Spin budget before blocking.
    pub spin: Duration,
    /// Longest single block before re-checking the stop flag.
    pub tick: Duration,
}

impl Waiter {
    /// A waiter for `mode` with `spin_us` of spinning (spin-then-block).
    pub fn new(mode: WaitMode, spin_us: u32) -> Self {
        Self { mode, spin: Duration::from_micros(spin_us as u64), tick: Duration::from_millis(50) }
    }
}

/// Wait for a message: `try_receive` until it yields, spinning and/or blocking on `listener` per
/// `waiter`. Notifications are drained whenever a message is taken, so they never pile up in the
/// socket (the pitfall in docs/architecture.md, "iceoryx2: what was measured"). Returns `Interrupted` once
/// `stop` is set, `Timeout` after `timeout`.
fn wait_for<S>(
    try_receive: impl FnMut() -> Result<Option<S>, IpcError>,
    listener: &Listener<Ipc>,
    waiter: &Waiter,
    stop: &AtomicBool,
    timeout: Option<Duration>,
) -> Result<S, IpcError> {
    wait_beating(try_receive, listener, waiter, stop, timeout, true)
}

/// [`wait_for`]; `beat = false` counts no progress while waiting, so that a peer that hangs shows as
/// this process standing still (an external world, docs/protocol.md, "External worlds").
fn wait_beating<S>(
    mut try_receive: impl FnMut() -> Result<Option<S>, IpcError>,
    listener: &Listener<Ipc>,
    waiter: &Waiter,
    stop: &AtomicBool,
    timeout: Option<Duration>,
    beat: bool,
) -> Result<S, IpcError> {
    let t0 = Instant::now();
    let mut spins = 0u32;
    loop {
        if beat {
            crate::liveness::beat();
        }
        if let Some(s) = try_receive()? {
            if !matches!(waiter.mode, WaitMode::Spin) {
                listener.try_wait(|_| {}).map_err(iox("drain listener"))?;
            }
            return Ok(s);
        }
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(32) {
            // A spinning waiter must not starve other work of the run (eval-proc, the peer): offer the
            // core to anything runnable; this returns at once when nothing else wants it.
            std::thread::yield_now();
        }
        if stop.load(Ordering::Relaxed) {
            return Err(IpcError::Interrupted);
        }
        if let Some(t) = timeout
            && t0.elapsed() > t
        {
            return Err(IpcError::Timeout(t, "a message".into()));
        }
        match waiter.mode {
            WaitMode::Spin => core::hint::spin_loop(),
            WaitMode::SpinThenBlock if t0.elapsed() < waiter.spin => core::hint::spin_loop(),
            WaitMode::SpinThenBlock | WaitMode::Block => {
                // A signal wakes the wait early (SIGTERM of a clean shutdown does): the stop flag, checked
                // next, decides; only a real failure is an error.
                let tick = timeout.map_or(waiter.tick, |t| waiter.tick.min(t.saturating_sub(t0.elapsed())));
                match listener.timed_wait(|_| {}, tick.max(Duration::from_micros(100))) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(e) => return Err(iox("wait")(e)),
                }
            }
        }
    }
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// Take a message if one is there.
    pub fn try_receive(&self) -> Result<Option<Sample<Ipc, T, ()>>, IpcError> {
        self.subscriber.receive().map_err(iox("receive"))
    }

    /// Wait for the next message according to `waiter`.
    pub fn receive_wait(
        &self,
        waiter: &Waiter,
        stop: &AtomicBool,
        timeout: Option<Duration>,
    ) -> Result<Sample<Ipc, T, ()>, IpcError> {
        wait_for(|| self.try_receive(), &self.listener, waiter, stop, timeout)
    }

    /// [`Self::receive_wait`] without counting progress while waiting.
    pub fn receive_wait_quiet(
        &self,
        waiter: &Waiter,
        stop: &AtomicBool,
        timeout: Option<Duration>,
    ) -> Result<Sample<Ipc, T, ()>, IpcError> {
        wait_beating(|| self.try_receive(), &self.listener, waiter, stop, timeout, false)
    }
}

/// All ports the learner uses, opened on one node.
pub struct LearnerPorts {
    /// Steps from sim-proc.
    pub steps: Inbox<Step>,
    /// Actions to sim-proc.
    pub actions: Outbox<Action>,
    /// Snapshots to eval-proc.
    pub snapshots: SnapshotOutbox,
    /// Eval results (for the bounded snapshot queue).
    pub reports: Inbox<EvalReport>,
    /// Progress to the supervisor.
    pub status: Outbox<Status>,
}

/// Queue depth of the lockstep services (one in flight, one spare).
pub const STREAM_BUFFER: usize = 2;
/// Queue depth of report/status services.
pub const REPORT_BUFFER: usize = 16;

impl LearnerPorts {
    /// Open the learner's ports.
    pub fn open(node: &Node<Ipc>, qos: &Qos, notify: bool) -> Result<Self, IpcError> {
        Ok(Self {
            steps: inbox(node, names::STEP, STREAM_BUFFER)?,
            actions: outbox(node, names::ACTION, STREAM_BUFFER, notify)?,
            snapshots: SnapshotOutbox::open(node, qos)?,
            reports: inbox(node, names::EVAL_REPORT, REPORT_BUFFER)?,
            status: outbox(node, names::STATUS, REPORT_BUFFER, false)?,
        })
    }
}

/// Install SIGTERM/SIGINT handlers that set and return a shared flag (checked by every wait loop).
pub fn termination_flag() -> std::sync::Arc<AtomicBool> {
    let flag = std::sync::Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        // Registering can only fail for forbidden signals; these two are allowed.
        let _ = signal_hook::flag::register(sig, flag.clone());
    }
    flag
}

/// [`termination_flag`] for a process its supervisor (process `supervisor`) started: only the
/// supervisor stops it. A SIGTERM/SIGINT from the supervisor, or one that arrives after the supervisor
/// died ([`die_with_parent`]), sets the flag. One from anyone else is passed on to the supervisor and
/// otherwise ignored: a batch system that signals every process of a job at once (a Slurm cancel,
/// requeue or preemption), or a user who kills one child, then gets the whole run's clean shutdown, in
/// which learner-proc stops first and sim-proc saves the world's state at the same step
/// (docs/architecture.md, "Stopping"). A sim-proc that stopped on its own signal would leave no
/// checkpoint to resume from but the last periodic one.
pub fn supervised_termination_flag(supervisor: u32) -> std::sync::Arc<AtomicBool> {
    let flag = std::sync::Arc::new(AtomicBool::new(false));
    let supervisor = supervisor as libc::pid_t;
    for sig in [libc::SIGTERM, libc::SIGINT] {
        let flag = flag.clone();
        let action = move |info: &libc::siginfo_t| {
            // SAFETY: si_pid is set for signals sent by kill() and by the kernel's parent-death signal.
            let from = unsafe { info.si_pid() };
            // SAFETY: getppid and kill are async-signal-safe; kill only sends a signal.
            let orphaned = unsafe { libc::getppid() } != supervisor;
            if from == supervisor || orphaned {
                flag.store(true, Ordering::SeqCst);
            } else {
                unsafe { libc::kill(supervisor, sig) };
            }
        };
        // SAFETY: the action only reads its argument, stores an atomic and calls async-signal-safe
        // functions. Registering can only fail for forbidden signals; these two are allowed.
        let _ = unsafe { signal_hook_registry::register_sigaction(sig, action) };
    }
    flag
}

/// Ask the kernel to send SIGTERM to this process when its parent (the supervisor) dies, so a killed
/// supervisor never leaves children behind.
pub fn die_with_parent() {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag on the calling process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        // The parent may already be gone (reparented to init) before the prctl took effect.
        if libc::getppid() == 1 {
            libc::raise(libc::SIGTERM);
        }
    }
}
