//! The paper's tasks, each a world + robot + episode logic with ManiSkill3's semantics (docs/tasks/).

pub mod push_cube;
pub mod quadruped_reach;
pub mod transport_box;

pub use push_cube::PushCube;
pub use quadruped_reach::QuadrupedReach;
pub use transport_box::TransportBox;

use rapier3d::prelude::*;

use crate::error::SimError;
use crate::world::{PhysicsState, World};

/// The evolving state every task has: rapier's state and the episode's joint and observation buffers
/// (each task's state adds its goal, counters and reward terms). For resume checkpoints.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct EpisodeState {
    /// rapier's evolving state.
    pub physics: PhysicsState,
    /// rapier quarantined a body.
    pub world_diverged: bool,
    /// Joint positions, joint velocities, drive targets and the observation, in that order.
    pub buffers: [Vec<f32>; 4],
}

impl EpisodeState {
    /// Copy of a world's state and a task's buffers.
    pub fn save(world: &World, buffers: [&[f32]; 4]) -> Self {
        let (physics, world_diverged) = world.resume_state();
        Self { physics, world_diverged, buffers: buffers.map(<[f32]>::to_vec) }
    }

    /// Put it back into a task built from the same config; errors (naming `task`) if a buffer has
    /// another size.
    pub fn restore(&self, task: &str, world: &mut World, buffers: [&mut [f32]; 4]) -> Result<(), SimError> {
        const NAMES: [&str; 4] = ["joint positions", "joint velocities", "drive targets", "observation"];
        for ((saved, now), name) in self.buffers.iter().zip(&buffers).zip(NAMES) {
            if saved.len() != now.len() {
                return Err(SimError::State(format!(
                    "{task}: {} saved {name}, this task has {}",
                    saved.len(),
                    now.len()
                )));
            }
        }
        world.restore_resume_state(&self.physics, self.world_diverged);
        for (saved, now) in self.buffers.iter().zip(buffers) {
            now.copy_from_slice(saved);
        }
        Ok(())
    }
}

/// One of the simulated tasks.
pub enum Task {
    /// ManiSkill3 AnymalC-Reach-v1.
    QuadrupedReach(Box<QuadrupedReach>),
    /// ManiSkill3 PushCube-v1.
    PushCube(Box<PushCube>),
    /// ManiSkill3 UnitreeG1TransportBox-v1.
    TransportBox(Box<TransportBox>),
    /// A world in another process ([`crate::external`]).
    External(Box<crate::external::ExternalWorld>),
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
