//! Liveness of a run's processes: each one counts its progress in a shared-memory slot, and the
//! supervisor declares a process stalled when its count has not moved for `supervisor.stall_timeout`.
//!
//! The count moves on every loop iteration and every tick of a wait (`ipc::wait_for`), and inside
//! every long phase (a batch-PPO update per minibatch, an evaluation per world step, a checkpoint per
//! part), so a process that waits for a peer or works through a long phase keeps beating, and only a
//! stopped (`SIGSTOP`), hung or deadlocked one goes quiet. Each slot also says what its process was
//! doing ([`Activity`]) and at which step, for the supervisor's message.
//!
//! The region is a small file in `/dev/shm` of the run's namespace, created by the supervisor before
//! it starts the processes and removed with the namespace. A process that finds none (run by hand,
//! `--in-process`) beats into nothing.

use std::path::PathBuf;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use memmap2::MmapMut;

use crate::ipc::Namespace;

/// What a process is doing, for the supervisor's stall message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Activity {
    /// Not reported yet (starting: loading the config, building the world or networks).
    Starting = 0,
    /// Waiting for a peer to subscribe or answer.
    WaitingForPeer = 1,
    /// sim-proc: waiting for the learner's action.
    WaitingForAction = 2,
    /// sim-proc: stepping the world.
    Stepping = 3,
    /// learner-proc: waiting for the world's next step.
    WaitingForStep = 4,
    /// learner-proc: a stream update.
    Updating = 5,
    /// learner-proc: a batch-PPO update.
    PpoUpdate = 6,
    /// eval-proc: waiting for a snapshot.
    WaitingForSnapshot = 7,
    /// eval-proc: evaluating a snapshot.
    Evaluating = 8,
    /// Writing a checkpoint.
    Checkpoint = 9,
    /// sim-proc or eval-proc: waiting for its external world's answer.
    WaitingForWorld = 10,
}

impl Activity {
    /// In words.
    pub fn describe(self) -> &'static str {
        match self {
            Activity::Starting => "starting",
            Activity::WaitingForPeer => "waiting for a peer",
            Activity::WaitingForAction => "waiting for the learner's action",
            Activity::Stepping => "stepping the world",
            Activity::WaitingForStep => "waiting for the world's step",
            Activity::Updating => "updating",
            Activity::PpoUpdate => "a batch-PPO update",
            Activity::WaitingForSnapshot => "waiting for a snapshot",
            Activity::Evaluating => "evaluating a snapshot",
            Activity::Checkpoint => "writing a checkpoint",
            Activity::WaitingForWorld => "waiting for its external world",
        }
    }

    fn from_u64(v: u64) -> Activity {
        use Activity::*;
        [
            Starting,
            WaitingForPeer,
            WaitingForAction,
            Stepping,
            WaitingForStep,
            Updating,
            PpoUpdate,
            WaitingForSnapshot,
            Evaluating,
            Checkpoint,
            WaitingForWorld,
        ]
        .into_iter()
        .find(|a| *a as u64 == v)
        .unwrap_or(Starting)
    }
}

/// Slots in the region: one per process of a run.
pub const SLOTS: usize = 3;
/// u64 words per slot: beats, activity, step.
const WORDS: usize = 3;

/// One process's slot as the supervisor reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Beat {
    /// Progress count (moves while the process is alive and not stuck).
    pub beats: u64,
    /// What it was doing when it last said.
    pub activity: Activity,
    /// At which step.
    pub step: u64,
}

/// The shared region of a run.
pub struct Liveness {
    map: MmapMut,
}

impl Liveness {
    /// The region's file for a namespace.
    pub fn path(ns: &Namespace) -> PathBuf {
        PathBuf::from(format!("/dev/shm/{}-liveness", ns.id))
    }

    /// Create (or reset) the region: the supervisor, before it starts the processes.
    pub fn create(ns: &Namespace) -> std::io::Result<Self> {
        use std::os::unix::fs::OpenOptionsExt;
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(Self::path(ns))?;
        file.set_len((SLOTS * WORDS * 8) as u64)?;
        Self::map(&file)
    }

    /// Open an existing region: a process of the run.
    pub fn open(ns: &Namespace) -> std::io::Result<Self> {
        let file = std::fs::OpenOptions::new().read(true).write(true).open(Self::path(ns))?;
        if file.metadata()?.len() < (SLOTS * WORDS * 8) as u64 {
            return Err(std::io::Error::other("liveness region too small"));
        }
        Self::map(&file)
    }

    fn map(file: &std::fs::File) -> std::io::Result<Self> {
        // SAFETY: the file is ours (0600, named after the run's namespace); other processes touch it only
        // through the atomics below, so no Rust reference sees a torn or changing value.
        let map = unsafe { MmapMut::map_mut(file)? };
        Ok(Self { map })
    }

    fn word(&self, slot: usize, word: usize) -> &AtomicU64 {
        assert!(slot < SLOTS && word < WORDS);
        let i = (slot * WORDS + word) * 8;
        // SAFETY: the map is page-aligned and at least SLOTS·WORDS·8 bytes long, so this is an aligned,
        // in-bounds u64 that lives as long as `self`; AtomicU64 has u64's layout.
        unsafe { &*(self.map.as_ptr().add(i) as *const AtomicU64) }
    }

    /// Read a slot.
    pub fn read(&self, slot: usize) -> Beat {
        Beat {
            beats: self.word(slot, 0).load(Ordering::Relaxed),
            activity: Activity::from_u64(self.word(slot, 1).load(Ordering::Relaxed)),
            step: self.word(slot, 2).load(Ordering::Relaxed),
        }
    }
}

static MINE: OnceLock<(Liveness, usize)> = OnceLock::new();

/// Beat into `slot` of the run's region from now on (a process at start; a missing region, as in
/// runs started by hand, leaves beating a no-op).
pub fn register(ns: &Namespace, slot: usize) {
    match Liveness::open(ns) {
        Ok(l) => {
            let _ = MINE.set((l, slot));
            // The long batch updates of `nn` count progress too.
            nn::progress::set_hook(beat);
        }
        Err(e) => tracing::debug!("no liveness region for {} ({e}); not reporting progress", ns.id),
    }
}

/// Count progress.
#[inline]
pub fn beat() {
    if let Some((l, slot)) = MINE.get() {
        l.word(*slot, 0).fetch_add(1, Ordering::Relaxed);
    }
}

/// Say what this process is doing, and count progress.
#[inline]
pub fn doing(activity: Activity, step: u64) {
    if let Some((l, slot)) = MINE.get() {
        l.word(*slot, 1).store(activity as u64, Ordering::Relaxed);
        l.word(*slot, 2).store(step, Ordering::Relaxed);
        l.word(*slot, 0).fetch_add(1, Ordering::Relaxed);
    }
}
