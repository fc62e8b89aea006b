//! `[[scenario.perturbations]]`: one change to the robot or its world, and how a table of it is read.

use serde::{Deserialize, Serialize};

/// One change to the robot or its world, active for stream steps `start <= t < end`.
///
/// Stream step `t` is the 0-based index of a transition: the perturbation acts on transition `t` iff
/// it is active at `t`. An evaluation of the weights after `k` updates sees the world as transition
/// `k − 1` saw it (so the evaluation at `k = start` is still unperturbed, as in the paper, docs/experiment.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", try_from = "PerturbationTable")]
pub enum Perturbation {
    /// Zero these action indices before they reach the drives (the learner still learns from the
    /// action it intended). Broken leg: `[2, 6, 10]` (docs/tasks/scenarios.md).
    ActionMask {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Action indices to zero.
        indices: Vec<usize>,
    },
    /// Multiply these action indices by `factor` before they reach the drives.
    ActionScale {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Action indices to scale.
        indices: Vec<usize>,
        /// Scale factor.
        factor: f32,
    },
    /// Set the ground material's friction coefficient, as the paper does in PhysX terms (0.3 → −1.8).
    /// Pair friction is the PhysX average of the two materials, clamped at 0 before it reaches the solver.
    GroundFriction {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Ground material friction (static = dynamic).
        friction: f32,
    },
    /// Offset the goal distribution's centre, from the first reset at or after `start`.
    GoalOffset {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// (x, y) offset in metres.
        offset: [f32; 2],
    },
    /// Add a payload of this mass (kg) to the robot's base (or end effector on fixed-base robots).
    PayloadMass {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Added mass in kg.
        mass: f32,
    },
    /// Scale the drives' torque limit and stiffness (all joints, or only `indices`).
    MotorStrength {
        /// First active stream step.
        start: u64,
        /// First inactive stream step (none = forever).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        end: Option<u64>,
        /// Joint (= action) indices; empty means all.
        #[serde(default)]
        indices: Vec<usize>,
        /// Scale factor on stiffness, damping and force limit.
        factor: f32,
    },
}

/// A `[[scenario.perturbations]]` table as written: one flat struct, so that TOML reports a bad value
/// at its key (a tagged enum would be buffered first and every error would point at the table header).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PerturbationTable {
    kind: PerturbationKind,
    start: u64,
    #[serde(default)]
    end: Option<u64>,
    #[serde(default)]
    indices: Option<Vec<usize>>,
    #[serde(default)]
    factor: Option<f32>,
    #[serde(default)]
    friction: Option<f32>,
    #[serde(default)]
    offset: Option<[f32; 2]>,
    #[serde(default)]
    mass: Option<f32>,
}

#[derive(Clone, Copy, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum PerturbationKind {
    ActionMask,
    ActionScale,
    GroundFriction,
    GoalOffset,
    PayloadMass,
    MotorStrength,
}

impl TryFrom<PerturbationTable> for Perturbation {
    type Error = String;

    fn try_from(t: PerturbationTable) -> Result<Self, String> {
        use PerturbationKind as K;
        let (kind, needs, allows): (&str, &[&str], &[&str]) = match t.kind {
            K::ActionMask => ("action-mask", &["indices"], &["indices"]),
            K::ActionScale => ("action-scale", &["indices", "factor"], &["indices", "factor"]),
            K::GroundFriction => ("ground-friction", &["friction"], &["friction"]),
            K::GoalOffset => ("goal-offset", &["offset"], &["offset"]),
            K::PayloadMass => ("payload-mass", &["mass"], &["mass"]),
            K::MotorStrength => ("motor-strength", &["factor"], &["indices", "factor"]),
        };
        let given = [
            ("indices", t.indices.is_some()),
            ("factor", t.factor.is_some()),
            ("friction", t.friction.is_some()),
            ("offset", t.offset.is_some()),
            ("mass", t.mass.is_some()),
        ];
        for (key, set) in given {
            if set && !allows.contains(&key) {
                return Err(format!(
                    "`{key}` does not apply to kind \"{kind}\" (its keys: start, end, {})",
                    allows.join(", ")
                ));
            }
            if !set && needs.contains(&key) {
                return Err(format!("missing `{key}` for kind \"{kind}\""));
            }
        }
        let (start, end) = (t.start, t.end);
        Ok(match t.kind {
            K::ActionMask => Perturbation::ActionMask { start, end, indices: t.indices.unwrap_or_default() },
            K::ActionScale => Perturbation::ActionScale {
                start,
                end,
                indices: t.indices.unwrap_or_default(),
                factor: t.factor.unwrap_or_default(),
            },
            K::GroundFriction => Perturbation::GroundFriction { start, end, friction: t.friction.unwrap_or_default() },
            K::GoalOffset => Perturbation::GoalOffset { start, end, offset: t.offset.unwrap_or_default() },
            K::PayloadMass => Perturbation::PayloadMass { start, end, mass: t.mass.unwrap_or_default() },
            K::MotorStrength => Perturbation::MotorStrength {
                start,
                end,
                indices: t.indices.unwrap_or_default(),
                factor: t.factor.unwrap_or_default(),
            },
        })
    }
}

impl Perturbation {
    /// The `kind` as written in a config (`"action-mask"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::ActionMask { .. } => "action-mask",
            Self::ActionScale { .. } => "action-scale",
            Self::GroundFriction { .. } => "ground-friction",
            Self::GoalOffset { .. } => "goal-offset",
            Self::PayloadMass { .. } => "payload-mass",
            Self::MotorStrength { .. } => "motor-strength",
        }
    }

    /// First active stream step.
    pub fn start(&self) -> u64 {
        match self {
            Perturbation::ActionMask { start, .. }
            | Perturbation::ActionScale { start, .. }
            | Perturbation::GroundFriction { start, .. }
            | Perturbation::GoalOffset { start, .. }
            | Perturbation::PayloadMass { start, .. }
            | Perturbation::MotorStrength { start, .. } => *start,
        }
    }
    /// First inactive stream step, if any.
    pub fn end(&self) -> Option<u64> {
        match self {
            Perturbation::ActionMask { end, .. }
            | Perturbation::ActionScale { end, .. }
            | Perturbation::GroundFriction { end, .. }
            | Perturbation::GoalOffset { end, .. }
            | Perturbation::PayloadMass { end, .. }
            | Perturbation::MotorStrength { end, .. } => *end,
        }
    }
    /// Whether the perturbation acts on transition `t`.
    pub fn active_at(&self, t: u64) -> bool {
        t >= self.start() && self.end().is_none_or(|e| t < e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activity_window() {
        let p = Perturbation::GroundFriction { start: 10, end: Some(20), friction: -1.8 };
        assert!(!p.active_at(9) && p.active_at(10) && p.active_at(19) && !p.active_at(20));
    }
}
