//! `[pipeline]`: how the three processes wait for each other.

use serde::{Deserialize, Serialize};

/// How a process waits for its peer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Block on iceoryx2 events only.
    Block,
    /// Spin for `spin_us`, then block (default).
    SpinThenBlock,
    /// Busy-poll (latency runs; needs a free core per spinning process).
    Spin,
}

/// Pipeline options. A field left out takes its value from [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Send the next action (sampled with the pre-update weights) before updating, so simulation and
    /// learning overlap. This adds a one-step policy lag; off reproduces the paper.
    pub overlap: bool,
    /// Waiting strategy.
    pub wait: WaitMode,
    /// Spin budget before blocking, in µs. It should cover the peer's turn (a sim step or an update,
    /// ≈ 200–300 µs here): a wait that ends in a block costs a vCPU wake-up (≈ 30–75 µs on these VMs),
    /// which made the three-process stream 0.64× in-process with 50 µs and 1.02× with 1000 µs
    /// (`streamrl bench pipeline`). An idle pipeline still sleeps after this budget.
    pub spin_us: u32,
    /// For a world that cannot wait (a real robot): when the learner's action has not arrived this
    /// many ms after a step was published, sim-proc holds the drive targets for one control step (the
    /// safe action), says so, and keeps waiting. 0 (default) waits without end: in simulation lockstep
    /// is the point, and holding would change the numbers.
    pub action_deadline_ms: u32,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self { overlap: false, wait: WaitMode::SpinThenBlock, spin_us: 1000, action_deadline_ms: 0 }
    }
}
