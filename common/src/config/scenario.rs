//! `[scenario]`: what changes in the world and when — a named preset of the paper's and/or explicit
//! perturbations.

use serde::{Deserialize, Serialize};

use super::{Perturbation, TaskName};

/// The scenario: a named preset and/or an explicit list of perturbations.
///
/// `preset = "broken-leg"` with `start = 500000` expands (in [`super::RunConfig::resolve`]) into the paper's
/// perturbation list for the configured task; explicit `[[scenario.perturbations]]` are appended. The
/// resolved config keeps the preset's name in `name`, which is what reports group runs by.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// One of [`SCENARIO_PRESETS`], or none for the unchanged task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The preset the perturbations were expanded from (`broken-leg`, …): set by
    /// [`super::RunConfig::resolve`], so that a saved config keeps it; none for the unchanged task or a
    /// list of perturbations that is no preset's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Stream step at which the preset's perturbations start (default 500,000, the paper's warm start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<u64>,
    /// Perturbations, each with its own start step.
    #[serde(default)]
    pub perturbations: Vec<Perturbation>,
}

impl ScenarioConfig {
    /// Perturbations active for transition `t`.
    pub fn active_at(&self, t: u64) -> impl Iterator<Item = &Perturbation> {
        self.perturbations.iter().filter(move |p| p.active_at(t))
    }

    /// Phase of transition `t`: adaptation once any perturbation is active.
    pub fn phase_at(&self, t: u64) -> crate::wire::Phase {
        if self.active_at(t).next().is_some() { crate::wire::Phase::Adaptation } else { crate::wire::Phase::WarmStart }
    }

    /// The stream step whose world an evaluation of the weights after `k` updates sees: `k − 1`, the
    /// last transition they learned from (0 for the initial weights), so the evaluation at
    /// `k = start` is still unperturbed, as in the paper (docs/experiment.md).
    pub fn world_step_for_eval(k: u64) -> u64 {
        k.saturating_sub(1)
    }
}

/// The preset whose expansion `perturbations` are, for `task` (the earliest start taken as the preset's
/// start); none for an empty list or one that is no preset's. Names saved configs from before
/// `scenario.name` was kept, and explicit lists that are a preset's.
pub fn preset_named_by(task: TaskName, perturbations: &[Perturbation]) -> Option<&'static str> {
    let start = perturbations.iter().map(Perturbation::start).min()?;
    SCENARIO_PRESETS.iter().find(|p| preset_perturbations(task, p, start).is_ok_and(|v| v == perturbations)).copied()
}

/// Names accepted by `scenario.preset`.
pub const SCENARIO_PRESETS: &[&str] = &["none", "broken-leg", "slippery-floor", "goal-shift", "impaired-joints"];

/// The paper's warm-start length (docs/experiment.md, "Phases").
pub const PAPER_WARM_START: u64 = 500_000;

/// Expand a scenario preset into the paper's perturbations for `task` (docs/tasks/scenarios.md).
pub fn preset_perturbations(task: TaskName, preset: &str, start: u64) -> Result<Vec<Perturbation>, String> {
    use Perturbation::*;
    let p = match (preset, task) {
        ("none", _) => vec![],
        ("broken-leg", TaskName::QuadrupedReach) => vec![ActionMask { start, end: None, indices: vec![2, 6, 10] }],
        ("slippery-floor", TaskName::QuadrupedReach) => vec![GroundFriction { start, end: None, friction: -1.8 }],
        ("goal-shift", TaskName::QuadrupedReach) => vec![GoalOffset { start, end: None, offset: [0.0, 3.0] }],
        ("goal-shift", TaskName::PushCube) => vec![GoalOffset { start, end: None, offset: [0.0, -0.15] }],
        ("impaired-joints", TaskName::TransportBox) => vec![
            ActionScale { start, end: None, indices: vec![2, 4, 6, 8, 10], factor: 0.93 },
            ActionScale { start, end: None, indices: vec![14, 15, 16, 20, 21, 22, 24], factor: 0.53 },
            ActionMask { start, end: None, indices: vec![1, 11, 19, 21] },
        ],
        ("broken-leg" | "slippery-floor" | "goal-shift" | "impaired-joints", _) => {
            return Err(format!("preset \"{preset}\" is not defined for task {task:?}"));
        }
        _ => return Err(format!("unknown preset \"{preset}\"; expected one of {SCENARIO_PRESETS:?}")),
    };
    Ok(p)
}
