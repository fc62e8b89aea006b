//! Progress of long computations, for the supervisor's stall detection: a batch-PPO update over a
//! large batch takes seconds, and its process must keep counting progress meanwhile. The counting
//! itself lives with the processes (`common::liveness`); it registers here as a hook, so the maths
//! pulls in no IPC.

use std::sync::OnceLock;

static HOOK: OnceLock<fn()> = OnceLock::new();

/// Call `hook` at every progress point from now on (once per process; later calls are ignored).
pub fn set_hook(hook: fn()) {
    let _ = HOOK.set(hook);
}

/// Count progress (nothing without a hook).
#[inline]
pub fn beat() {
    if let Some(hook) = HOOK.get() {
        hook();
    }
}
