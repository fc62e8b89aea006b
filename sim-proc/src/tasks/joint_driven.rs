//! [`JointDriven`]: the part every rapier task shares (docs/tasks/common.md, "Actions and drives"): a
//! world, a robot whose drives follow joint targets, the world at its reset keyframe, the drive gains
//! under the scenario's motor strength, and the episode's joint buffers, observation and clock.
//!
//! A task owns one and adds its own objects, reward and observation; the control step is always
//! "read q, set targets, hold them for the substeps, count the step, observe".

use rapier3d::prelude::Pose;

use super::StepOutcome;
use crate::error::SimError;
use crate::robot::{PdGains, Robot};
use crate::scenario::Effects;
use crate::world::{PhysicsState, World};

/// A world and a joint-driven robot with `DOF` driven joints and `OBS` observations.
pub struct JointDriven<const DOF: usize, const OBS: usize> {
    /// The rapier world.
    pub world: World,
    /// The robot in it.
    pub robot: Robot,
    /// The world at the keyframe, restored by every reset.
    initial: PhysicsState,
    substeps: usize,
    max_episode_steps: u32,
    /// The scenario's effects in force.
    pub effects: Effects,
    /// Drive gains in force (after any motor-strength perturbation), joint order.
    pub gains: [PdGains; DOF],
    /// Control steps since the reset.
    pub elapsed: u32,
    /// Joint positions.
    pub q: [f32; DOF],
    /// Joint velocities.
    pub qd: [f32; DOF],
    /// Drive targets of the last step.
    pub targets: [f32; DOF],
    /// The current observation.
    pub obs: [f32; OBS],
    /// The episode's simulation diverged.
    pub diverged: bool,
}

impl<const DOF: usize, const OBS: usize> JointDriven<DOF, OBS> {
    /// Put the robot at `rest` (root at `root_pose`) with drives of `gains` holding it there, and keep
    /// that world as the one every reset restores. `act_dim` is the task's action size (the scenario's
    /// effects are per action).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mut world: World,
        robot: Robot,
        root_pose: Pose,
        rest: [f32; DOF],
        gains: PdGains,
        act_dim: usize,
        substeps: usize,
        max_episode_steps: u32,
    ) -> Self {
        robot.place(&mut world, root_pose, &rest);
        robot.set_drive_targets(&mut world, &rest, &[gains; DOF]);
        let initial = world.snapshot();
        Self {
            world,
            robot,
            initial,
            substeps,
            max_episode_steps,
            effects: Effects::none(act_dim),
            gains: [gains; DOF],
            elapsed: 0,
            q: rest,
            qd: [0.0; DOF],
            targets: rest,
            obs: [0.0; OBS],
            diverged: false,
        }
    }

    /// Back to the keyframe world (so history never leaks into an episode). The task then re-applies
    /// its effects, draws its episode and calls [`Self::begin_episode`].
    pub fn restore_keyframe(&mut self) {
        self.world.restore(&self.initial);
    }

    /// The episode's clock and divergence flag start again.
    pub fn begin_episode(&mut self) {
        self.elapsed = 0;
        self.diverged = false;
    }

    /// Read joint positions into `q` (what a delta-position action adds to).
    pub fn read_positions(&mut self) {
        self.robot.joint_positions(&self.world, &mut self.q);
    }

    /// Read joint positions and velocities into `q` and `qd`.
    pub fn read_joints(&mut self) {
        self.robot.joint_positions(&self.world, &mut self.q);
        self.robot.joint_velocities(&self.world, &mut self.qd);
    }

    /// Hand `targets` to the drives under `gains`, run the substeps and count the control step.
    pub fn drive(&mut self) {
        self.robot.set_drive_targets(&mut self.world, &self.targets, &self.gains);
        self.simulate();
        self.elapsed += 1;
    }

    /// Run one control step's physics steps with the drive targets as they are.
    pub fn simulate(&mut self) {
        for _ in 0..self.substeps {
            self.world.step();
        }
    }

    /// The step's outcome: terminated on success or fail (ManiSkill's rule), truncated at the episode length.
    pub fn outcome(&self, reward: f32, success: bool, fail: bool) -> StepOutcome {
        StepOutcome {
            reward,
            terminated: success || fail,
            truncated: self.elapsed >= self.max_episode_steps,
            success,
            fail,
        }
    }

    /// Scale every joint's gains from `base` by the motor strength of the action that drives it
    /// (`action_of(joint)`).
    pub fn scale_gains(&mut self, base: PdGains, action_of: impl Fn(usize) -> usize) {
        for (j, g) in self.gains.iter_mut().enumerate() {
            *g = base.scaled(self.effects.motor_strength[action_of(j)]);
        }
    }

    /// The world's state, the joint and observation buffers and the episode's clock (a resume
    /// checkpoint's common part).
    pub fn save(&self) -> EpisodeState {
        let (physics, world_diverged) = self.world.resume_state();
        let buffers = [&self.q[..], &self.qd, &self.targets, &self.obs].map(<[f32]>::to_vec);
        EpisodeState { physics, world_diverged, buffers, elapsed: self.elapsed, diverged: self.diverged }
    }

    /// Put [`Self::save`] back into a task built from the same config; errors, naming `task`, if a
    /// buffer has another size.
    pub fn restore(&mut self, task: &str, saved: &EpisodeState) -> Result<(), SimError> {
        const NAMES: [&str; 4] = ["joint positions", "joint velocities", "drive targets", "observation"];
        let buffers = [&mut self.q[..], &mut self.qd[..], &mut self.targets[..], &mut self.obs[..]];
        for ((saved, now), name) in saved.buffers.iter().zip(&buffers).zip(NAMES) {
            if saved.len() != now.len() {
                let (saved, now) = (saved.len(), now.len());
                return Err(SimError::State(format!("{task}: {saved} saved {name}, this task has {now}")));
            }
        }
        for (now, saved) in buffers.into_iter().zip(&saved.buffers) {
            now.copy_from_slice(saved);
        }
        self.world.restore_resume_state(&saved.physics, saved.world_diverged);
        self.elapsed = saved.elapsed;
        self.diverged = saved.diverged;
        Ok(())
    }
}

/// The evolving state of a [`JointDriven`]: rapier's state, the episode's joint and observation
/// buffers, its clock and divergence flag (each task's state adds its goal and reward terms). For resume
/// checkpoints.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct EpisodeState {
    /// rapier's evolving state.
    pub physics: PhysicsState,
    /// rapier quarantined a body.
    pub world_diverged: bool,
    /// Joint positions, joint velocities, drive targets and the observation, in that order.
    pub buffers: [Vec<f32>; 4],
    /// Control steps of the running episode.
    pub elapsed: u32,
    /// The running episode diverged.
    pub diverged: bool,
}
