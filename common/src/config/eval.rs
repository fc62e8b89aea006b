//! `[eval]`: the periodic frozen-weight evaluation.

use serde::{Deserialize, Serialize};

/// How evaluation episodes pick actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EvalActions {
    /// Sample from the Gaussian policy, as the paper does.
    Stochastic,
    /// Use the mean action.
    Mean,
}

/// Frozen-weight evaluation (docs/experiment.md, "Evaluation"). A field left out takes its value from
/// [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Evaluate after every this many updates.
    pub every: u64,
    /// Episodes per evaluation.
    pub episodes: u32,
    /// Stochastic (paper) or mean actions.
    pub actions: EvalActions,
    /// Also evaluate the initial weights (step 0).
    pub at_start: bool,
    /// Snapshots that may wait for eval-proc before the learner blocks.
    pub queue: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self { every: 10_000, episodes: 50, actions: EvalActions::Stochastic, at_start: true, queue: 4 }
    }
}

impl EvalConfig {
    /// The update counts at which snapshots are evaluated in a run of `steps` updates.
    pub fn eval_steps(&self, steps: u64) -> Vec<u64> {
        let mut v = Vec::new();
        if self.at_start {
            v.push(0);
        }
        if let Some(n) = steps.checked_div(self.every) {
            v.extend((1..=n).map(|i| i * self.every));
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_schedule() {
        let e = EvalConfig { every: 10, ..Default::default() };
        assert_eq!(e.eval_steps(35), vec![0, 10, 20, 30]);
        let e = EvalConfig { every: 10, at_start: false, ..Default::default() };
        assert_eq!(e.eval_steps(30), vec![10, 20, 30]);
    }
}
