//! The paper's tasks, each a world + robot + episode logic with ManiSkill3's semantics (docs/tasks/),
//! behind one trait, [`Task`], which [`crate::Env`] drives.
//!
//! A task is one file: a struct holding a [`JointDriven`] core (or, like [`crate::external`], its own
//! link to a world), an `impl Task`, and a line in [`build`].

pub mod joint_driven;
pub mod push_cube;
pub mod quadruped_reach;
pub mod transport_box;

pub use joint_driven::{EpisodeState, JointDriven};
pub use push_cube::PushCube;
pub use quadruped_reach::QuadrupedReach;
pub use transport_box::TransportBox;

use std::any::Any;
use std::path::Path;

use common::config::{Perturbation, TaskConfig, TaskName};
use nn::rng::StreamRng;
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::robot::JointModel;
use crate::scenario::Effects;
use rapier3d::prelude::*;

use crate::error::SimError;
use crate::world::WorldSettings;

/// What a rapier task is built from: its robot's URDF (and the path its errors name), the joint model
/// and the world's physics settings. Each task's `setup()` gives its own; comparisons change a field.
#[derive(Clone, Copy, Debug)]
pub struct Setup<'a> {
    /// URDF text.
    pub urdf: &'a str,
    /// Where the URDF came from, for error messages.
    pub source: &'a Path,
    /// How the joints are simulated.
    pub joint_model: JointModel,
    /// Physics settings.
    pub physics: WorldSettings,
}

/// The result of one control step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// The task's normalised dense reward.
    pub reward: f32,
    /// The episode ended by success or fail (ManiSkill: `terminated = success | fail`).
    pub terminated: bool,
    /// The episode reached its step limit (may coincide with `terminated`).
    pub truncated: bool,
    /// The task's success condition holds after this step.
    pub success: bool,
    /// The task's fail condition holds after this step (also set if the simulation diverged).
    pub fail: bool,
}

/// One world a stream runs in, as [`crate::Env`] drives it. Random draws come only from the rng handed
/// to [`Task::reset`], so equal seeds and actions give bit-identical episodes.
pub trait Task: Any + Send {
    /// Which task this is.
    fn name(&self) -> TaskName;
    /// Observation size.
    fn obs_dim(&self) -> usize;
    /// Action size.
    fn act_dim(&self) -> usize;
    /// The perturbation kinds this task has a counterpart for (docs/tasks/scenarios.md), in the order
    /// an error message lists them.
    fn supported_perturbations(&self) -> &'static [&'static str];
    /// Make the world what `effects` say (those acting on the world; masks and scales act on the
    /// action before [`Task::step`]). Goal offsets are latched by the next reset.
    fn set_effects(&mut self, effects: &Effects);
    /// Start an episode in place, drawing from `rng`; returns the first observation.
    fn reset(&mut self, rng: &mut StreamRng) -> &[f32];
    /// One control step with an action already through the scenario.
    fn step(&mut self, action: &[f32]) -> StepOutcome;
    /// One control step holding the current drive targets: what a world does while its action is late
    /// (`pipeline.action_deadline_ms`, docs/protocol.md). Not a transition: the episode's clock, reward
    /// and termination are untouched; the observation is brought up to date.
    fn hold_targets(&mut self);
    /// The current observation.
    fn obs(&self) -> &[f32];
    /// An action that drives the robot back to its rest pose.
    fn hold_action(&self) -> Vec<f32>;
    /// Base (root link) position, world, m.
    fn base_position(&self) -> [f32; 3];
    /// Driven joint positions in qpos order.
    fn joint_positions(&self) -> Vec<f32>;
    /// Everything that changes while the world runs (a resume checkpoint's task part).
    fn state(&self) -> TaskState;
    /// Continue from [`Task::state`] of a task built from the same config, with the scenario's effects
    /// at the saved stream step already set.
    fn restore_state(&mut self, saved: &TaskState) -> Result<(), SimError>;
    /// The failure the last reset or step kept, for worlds that can fail outside the physics (an
    /// external world's process); callers check after each reset and step.
    fn take_error(&mut self) -> Option<SimError> {
        None
    }
}

/// A task's evolving state, encoded by the task itself (postcard) and tagged with its name, so a
/// checkpoint of one task is never read into another.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct TaskState {
    /// [`TaskName::name`] of the task that saved it.
    pub task: String,
    /// The task's own state type, postcard-encoded; empty for a world whose state lives elsewhere.
    pub bytes: Vec<u8>,
}

impl TaskState {
    /// Encode `state` of `task`.
    pub fn encode<S: Serialize>(task: TaskName, state: &S) -> Self {
        // Our state types are plain structs of numbers and vectors: encoding them cannot fail.
        let bytes = postcard::to_allocvec(state).expect("a task state encodes");
        Self { task: task.name().to_string(), bytes }
    }

    /// Decode a state saved by `task`; errors if another task saved it or the bytes do not decode.
    pub fn decode<S: DeserializeOwned>(&self, task: TaskName) -> Result<S, SimError> {
        if self.task != task.name() {
            return Err(SimError::State(format!(
                "the saved world is of task {}, this one is {}",
                self.task,
                task.name()
            )));
        }
        postcard::from_bytes(&self.bytes).map_err(|e| SimError::State(format!("{}: {e}", task.name())))
    }
}

/// The joint model each task uses by default, chosen by measurement: impulse joints for the
/// free-floating quadruped, multibody joints for the fixed-base arms ([`push_cube::JOINT_MODEL`],
/// [`transport_box::JOINT_MODEL`]).
pub fn default_joint_model(task: TaskName) -> JointModel {
    match task {
        TaskName::QuadrupedReach | TaskName::External => JointModel::Impulse,
        TaskName::PushCube => push_cube::JOINT_MODEL,
        TaskName::TransportBox => transport_box::JOINT_MODEL,
    }
}

/// The built-in task of `config` on its embedded URDF with `joint_model`. An external world is not
/// built here: it runs in its own process ([`crate::external`]).
pub fn build(config: &TaskConfig, joint_model: JointModel) -> Result<Box<dyn Task>, SimError> {
    let steps = config.max_episode_steps();
    Ok(match config.name {
        TaskName::QuadrupedReach => {
            Box::new(QuadrupedReach::build(Setup { joint_model, ..QuadrupedReach::setup() }, steps)?)
        }
        TaskName::PushCube => Box::new(PushCube::build(Setup { joint_model, ..PushCube::setup() }, steps)?),
        TaskName::TransportBox => Box::new(TransportBox::build(Setup { joint_model, ..TransportBox::setup() }, steps)?),
        TaskName::External => {
            return Err(SimError::External {
                world: "external".into(),
                message:
                    "an external world runs in its own process (three-process runs only, not --in-process or evaluate)"
                        .into(),
            });
        }
    })
}

/// Refuse the first of `perturbations` that `task` has no counterpart for, naming its kind, the task
/// and what the task supports.
pub fn check_supported(task: &dyn Task, perturbations: &[Perturbation]) -> Result<(), SimError> {
    let supported = task.supported_perturbations();
    for (index, p) in perturbations.iter().enumerate() {
        let kind = p.kind();
        if !supported.contains(&kind) {
            return Err(SimError::Scenario {
                index,
                message: format!(
                    "kind \"{kind}\" is not supported by task {} (supported: {})",
                    task.name().name(),
                    supported.join(", ")
                ),
            });
        }
    }
    Ok(())
}

/// The version of a task's world dynamics, as `"<task>/<version>"` (e.g. `"quadruped-reach/2"`): written
/// into checkpoints and run provenance, because a policy's numbers belong to the world it ran in.
pub fn world_version(task: common::config::TaskName) -> String {
    use common::config::TaskName;
    let version = match task {
        TaskName::QuadrupedReach => quadruped_reach::WORLD_VERSION,
        TaskName::PushCube | TaskName::TransportBox | TaskName::External => 1,
    };
    format!("{}/{version}", task.name())
}

/// A pose as ManiSkill flattens it into observations: `[x, y, z, qw, qx, qy, qz]` (docs/tasks/push-cube.md;
/// docs/tasks/transport-box.md).
pub fn pose_to_obs(pose: &Pose) -> [f32; 7] {
    let (p, q) = (pose.translation, pose.rotation);
    [p.x, p.y, p.z, q.w, q.x, q.y, q.z]
}

/// Speeds (m/s or rad/s) beyond which a manipulation world is no longer the physics we simulate but a
/// solver blow-up; the step is then reported as a terminal fail with finite observations. PhysX caps
/// every joint at 100 rad/s (docs/tasks/common.md), so no ManiSkill joint, or object it pushes, goes faster.
/// (rapier has no such cap, and the drives never come near it: under 1,500 steps of uniformly random
/// actions the fastest joint reached 1.3 rad/s on the Panda and 6.0 rad/s on the G1.)
pub const MANIPULATION_DIVERGED_SPEED: f32 = 100.0;

/// Replace non-finite observation entries by 0 and clamp the rest to ±`limit`, so a blown-up world
/// never hands NaN or huge values to a learner.
pub fn sanitize_obs(obs: &mut [f32], limit: f32) {
    for x in obs.iter_mut() {
        *x = if x.is_finite() { x.clamp(-limit, limit) } else { 0.0 };
    }
}
