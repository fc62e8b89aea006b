//! `[supervisor]`: what the supervisor does when a process dies or stalls.

use serde::{Deserialize, Serialize};

/// What the supervisor does when a child process dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Stop the others and fail, naming the process (default).
    Never,
    /// Stop the others and resume the whole pipeline from the newest checkpoint.
    OnFailure,
}

/// Supervisor options. A field left out takes its value from [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Restarts allowed in one run before it fails.
    pub max_restarts: u32,
    /// Wait before the first restart, ms; doubled for each further one.
    pub backoff_ms: u64,
    /// Seconds a process's progress count may stand still before the supervisor declares it stalled
    /// (stopped, hung or deadlocked), stops the run and, with `restart = "on-failure"`, resumes it
    /// from the newest checkpoint; 0 never. Waits for a peer, PPO updates, evaluations and checkpoints
    /// all count progress as they go, so only a process that does nothing at all stands still.
    pub stall_timeout: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self { restart: RestartPolicy::Never, max_restarts: 3, backoff_ms: 500, stall_timeout: 10.0 }
    }
}
