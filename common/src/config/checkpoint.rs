//! `[checkpoint]`: how often the run's resume state is written, and how much of it is kept.

use serde::{Deserialize, Serialize};

/// Resume checkpoints: every process's complete state, written atomically into
/// `<run-dir>/checkpoints/` (see [`crate::resume`]). A field left out takes its value from [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointConfig {
    /// Write one after every this many updates (0: never; a clean shutdown still writes one).
    pub every: u64,
    /// Complete checkpoints kept, the newest (each process keeps one more of its own part, as one
    /// may be a checkpoint ahead of the other); older ones are deleted.
    pub keep: usize,
}

impl Default for CheckpointConfig {
    fn default() -> Self {
        Self { every: 100_000, keep: 2 }
    }
}
