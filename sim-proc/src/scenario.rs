//! Scenarios: a schedule of [`Perturbation`]s, each from its start step, and what they make the robot
//! and its world at a given stream step.
//!
//! The training world (sim-proc) and every evaluation world (eval-proc) evaluate the same schedule at
//! the step they are told, through [`Scenario::effects_at`], so they change identically.

use common::config::{PAPER_WARM_START, Perturbation, ScenarioConfig, TaskName, preset_perturbations};
use common::wire::Phase;

use crate::error::SimError;
use crate::tasks::Task;

/// A run's perturbations, checked against the task's action size.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    perturbations: Vec<Perturbation>,
    act_dim: usize,
}

/// What the active perturbations do at one stream step. Combination rules: masks and scales multiply
/// per index, motor-strength factors multiply per joint, payloads and goal offsets add up, and of
/// several active ground frictions the one listed last wins.
#[derive(Clone, Debug, PartialEq)]
pub struct Effects {
    /// Per action index, the factor applied to the intended action (0 = masked, 1 = untouched).
    pub action_gain: Vec<f32>,
    /// Ground material friction (PhysX-style, may be negative), or the task's own when none.
    pub ground_friction: Option<f32>,
    /// Goal-distribution offset (x, y), m. Latched by the next reset, not applied mid-episode.
    pub goal_offset: [f32; 2],
    /// Extra mass carried by the robot's base, kg.
    pub payload_mass: f32,
    /// Per joint, the factor on drive stiffness, damping and torque limit.
    pub motor_strength: Vec<f32>,
}

impl Effects {
    /// The unchanged task.
    pub fn none(act_dim: usize) -> Self {
        Self {
            action_gain: vec![1.0; act_dim],
            ground_friction: None,
            goal_offset: [0.0, 0.0],
            payload_mass: 0.0,
            motor_strength: vec![1.0; act_dim],
        }
    }

    /// Write the action that reaches the robot: the intended action clipped to [−1, 1] (the paper's
    /// runner clips before `env.step`, docs/algorithms/stream-ac.md (S2)), times the per-index gain.
    pub fn apply_to_action(&self, intended: &[f32], out: &mut [f32]) {
        for ((o, &a), &g) in out.iter_mut().zip(intended).zip(&self.action_gain) {
            *o = clip_action(a) * g;
        }
    }
}

/// Clip one action entry to [−1, 1]; NaN becomes 0 (no motion) so it can never reach a drive.
pub fn clip_action(a: f32) -> f32 {
    if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) }
}

impl Scenario {
    /// The scenario of `config` for a task with `act_dim` actions. An unexpanded `preset` is expanded
    /// as [`common::config::RunConfig::resolve`] would (start default 500,000).
    pub fn new(config: &ScenarioConfig, task: TaskName, act_dim: usize) -> Result<Self, SimError> {
        let mut perturbations = Vec::new();
        if let Some(preset) = &config.preset {
            let start = config.start.unwrap_or(PAPER_WARM_START);
            perturbations = preset_perturbations(task, preset, start)
                .map_err(|message| SimError::Scenario { index: 0, message: format!("preset: {message}") })?;
        }
        perturbations.extend(config.perturbations.iter().cloned());
        for (index, p) in perturbations.iter().enumerate() {
            let bad = |message: String| SimError::Scenario { index, message };
            if let Perturbation::ActionMask { indices, .. }
            | Perturbation::ActionScale { indices, .. }
            | Perturbation::MotorStrength { indices, .. } = p
                && let Some(i) = indices.iter().find(|&&i| i >= act_dim)
            {
                return Err(bad(format!("index {i} is out of range: the task has {act_dim} actions")));
            }
            match p {
                Perturbation::ActionScale { factor, .. } | Perturbation::MotorStrength { factor, .. }
                    if !(factor.is_finite() && *factor >= 0.0) =>
                {
                    return Err(bad(format!("factor {factor}: expected a finite factor >= 0")));
                }
                Perturbation::GroundFriction { friction, .. } if !friction.is_finite() => {
                    return Err(bad(format!("friction {friction}: expected a finite coefficient")));
                }
                Perturbation::PayloadMass { mass, .. } if !(mass.is_finite() && *mass >= 0.0) => {
                    return Err(bad(format!("mass {mass}: expected a mass >= 0 kg")));
                }
                Perturbation::GoalOffset { offset, .. } if !offset.iter().all(|v| v.is_finite()) => {
                    return Err(bad("offset: expected finite [x, y]".into()));
                }
                _ => {}
            }
        }
        Ok(Self { perturbations, act_dim })
    }

    /// Refuse perturbations `task` has no counterpart for, naming the first: the fixed-base arms have no
    /// floor under their feet to make slippery and no base to load (ground friction, payload), and
    /// transport-box has no goal to move (goal offset). Action masks, action scales and motor strength
    /// apply to every rapier task ([`Task::supported_perturbations`]).
    pub fn check_supported(&self, task: &dyn Task) -> Result<(), SimError> {
        crate::tasks::check_supported(task, &self.perturbations)
    }

    /// The perturbations, presets expanded.
    pub fn perturbations(&self) -> &[Perturbation] {
        &self.perturbations
    }

    /// Which perturbations act on transition `t` (one flag per perturbation).
    pub fn active_at(&self, t: u64) -> impl Iterator<Item = bool> + '_ {
        self.perturbations.iter().map(move |p| p.active_at(t))
    }

    /// Adaptation iff any perturbation acts on transition `t`.
    pub fn phase_at(&self, t: u64) -> Phase {
        if self.perturbations.iter().any(|p| p.active_at(t)) { Phase::Adaptation } else { Phase::WarmStart }
    }

    /// What the world is for transition `t`.
    pub fn effects_at(&self, t: u64) -> Effects {
        let mut e = Effects::none(self.act_dim);
        for p in self.perturbations.iter().filter(|p| p.active_at(t)) {
            match p {
                Perturbation::ActionMask { indices, .. } => indices.iter().for_each(|&i| e.action_gain[i] = 0.0),
                Perturbation::ActionScale { indices, factor, .. } => {
                    indices.iter().for_each(|&i| e.action_gain[i] *= factor)
                }
                Perturbation::GroundFriction { friction, .. } => e.ground_friction = Some(*friction),
                Perturbation::GoalOffset { offset, .. } => {
                    e.goal_offset[0] += offset[0];
                    e.goal_offset[1] += offset[1];
                }
                Perturbation::PayloadMass { mass, .. } => e.payload_mass += mass,
                Perturbation::MotorStrength { indices, factor, .. } => {
                    if indices.is_empty() {
                        e.motor_strength.iter_mut().for_each(|s| *s *= factor);
                    } else {
                        indices.iter().for_each(|&i| e.motor_strength[i] *= factor);
                    }
                }
            }
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn effects_combine_per_their_rules() {
        let config = ScenarioConfig {
            preset: Some("broken-leg".into()),
            name: None,
            start: Some(10),
            perturbations: vec![
                Perturbation::ActionScale { start: 20, end: None, indices: vec![0, 2], factor: 0.5 },
                Perturbation::GroundFriction { start: 20, end: Some(30), friction: -1.8 },
                Perturbation::GroundFriction { start: 25, end: None, friction: 0.05 },
                Perturbation::GoalOffset { start: 0, end: None, offset: [1.0, 0.0] },
                Perturbation::GoalOffset { start: 20, end: None, offset: [0.0, 3.0] },
                Perturbation::PayloadMass { start: 20, end: None, mass: 2.0 },
                Perturbation::MotorStrength { start: 20, end: None, indices: vec![], factor: 0.5 },
                Perturbation::MotorStrength { start: 20, end: None, indices: vec![3], factor: 0.5 },
            ],
        };
        let s = Scenario::new(&config, TaskName::QuadrupedReach, 12).unwrap();
        assert_eq!(s.perturbations().len(), 9, "preset expanded in front of the explicit list");
        let e = s.effects_at(9);
        assert_eq!(e.action_gain, vec![1.0; 12]);
        assert_eq!((e.goal_offset, e.ground_friction), ([1.0, 0.0], None));
        let e = s.effects_at(27);
        assert_eq!(&e.action_gain[..4], &[0.5, 1.0, 0.0, 1.0]);
        assert_eq!(e.action_gain[6], 0.0);
        assert_eq!(e.ground_friction, Some(0.05), "the one listed last wins");
        assert_eq!(s.effects_at(22).ground_friction, Some(-1.8));
        assert_eq!(e.goal_offset, [1.0, 3.0]);
        assert_eq!(e.payload_mass, 2.0);
        assert_eq!((e.motor_strength[0], e.motor_strength[3]), (0.5, 0.25));
        let mut out = [0.0; 12];
        e.apply_to_action(&[2.0, 0.5, 0.7, f32::NAN, -3.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.9, 0.0], &mut out);
        assert_eq!(&out[..5], &[0.5, 0.5, 0.0, 0.0, -1.0]);
        assert_eq!(s.phase_at(0), Phase::Adaptation, "an active goal offset is a perturbation");
    }
}
