//! `quadruped-reach`: ManiSkill3's AnymalC-Reach-v1 (docs/tasks/quadruped-reach.md) on our ANYmal C URDF.
//!
//! Walk the robot's base to within 0.35 m of a goal 2–3 m ahead within 200 control steps (10 s),
//! without the base touching anything. 35 observations, 12 delta-position actions.
//!
//! Dynamics against the real ManiSkill3 task (issue 22, `bench/maniskill/`): masses, inertias, collider
//! shapes, materials, observation, reward and reset match; [`SOLVER`] is chosen so that the impulse
//! joints respond to their drives as PhysX's articulation does (world version [`WORLD_VERSION`]).

use std::path::Path;

use rand::RngExt;
use rapier3d::prelude::*;

use super::{EpisodeState, JointDriven, Setup, StepOutcome, Task, TaskState};
use crate::error::SimError;
use crate::robot::{JointModel, PdGains, Robot, RobotSpec};
use crate::scenario::{Effects, clip_action};
use crate::world::{PointWeight, World, WorldSettings};
use common::config::TaskName;
use nn::rng::StreamRng;

/// The robot description, embedded so the binaries need no asset path at run time.
pub const URDF: &str = include_str!("../../assets/anymal_c.urdf");
/// Where [`URDF`] lives in the repository (named in errors; the MuJoCo benchmark loads the same file).
pub const URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/anymal_c.urdf");

/// Actuated joints in action/qpos order (docs/tasks/quadruped-reach.md): indices 2, 6, 10 are the left-hind leg.
pub const JOINT_NAMES: [&str; 12] = [
    "LF_HAA", "RF_HAA", "LH_HAA", "RH_HAA", "LF_HFE", "RF_HFE", "LH_HFE", "RH_HFE", "LF_KFE", "RF_KFE", "LH_KFE",
    "RH_KFE",
];
/// Number of actions.
pub const ACT_DIM: usize = 12;
/// Number of observations (docs/tasks/quadruped-reach.md).
pub const OBS_DIM: usize = 35;
/// The "standing" keyframe's joint positions (docs/tasks/quadruped-reach.md).
pub const STANDING_QPOS: [f32; 12] = [0.03, -0.03, 0.03, -0.03, 0.4, 0.4, -0.4, -0.4, -0.8, -0.8, 0.8, 0.8];
/// The keyframe's base height, m (docs/tasks/quadruped-reach.md).
pub const STANDING_HEIGHT: f32 = 0.545;
/// Δq per unit action, rad (`pd_joint_delta_pos`, ±0.225, docs/tasks/quadruped-reach.md).
pub const ACTION_SCALE: f32 = 0.225;
/// Drive gains, all 12 joints (docs/tasks/quadruped-reach.md).
pub const DRIVE_GAINS: PdGains = PdGains { stiffness: 80.0, damping: 2.0, force_limit: 100.0 };
/// Physics steps per control step: 100 Hz / 20 Hz (docs/tasks/quadruped-reach.md).
pub const SUBSTEPS: usize = 5;
/// Physics step, s.
pub const DT: f32 = 0.01;
/// Foot material friction (docs/tasks/quadruped-reach.md).
pub const FOOT_FRICTION: f32 = 2.0;
/// Every other material, including the ground (ManiSkill default, docs/tasks/common.md).
pub const DEFAULT_FRICTION: f32 = 0.3;
/// The only mass that feels gravity: ManiSkill's `base` link (docs/tasks/quadruped-reach.md; docs/tasks/common.md,
/// "Pitfalls" 1) ...
pub const BASE_LINK_MASS: f32 = 6.222;
/// ... at that link's own COM, in the base frame (docs/tasks/quadruped-reach.md, "Robot model").
pub const BASE_LINK_COM: [f32; 3] = [-0.018, -0.002, 0.024];
/// Success radius, m (docs/tasks/quadruped-reach.md).
pub const SUCCESS_RADIUS: f32 = 0.35;
/// Net contact force above which the base has fallen / a knee touches, N (docs/tasks/quadruped-reach.md).
pub const CONTACT_FORCE_THRESHOLD: f32 = 1.0;
/// Goal x ~ U(GOAL_X) (docs/tasks/quadruped-reach.md).
pub const GOAL_X: [f32; 2] = [2.0, 3.0];
/// Goal y ~ U(GOAL_Y).
pub const GOAL_Y: [f32; 2] = [-1.0, 1.0];
/// Base speeds beyond this (m/s) are no longer a walking robot but a solver blow-up; the step is then
/// reported as a fail.
pub const DIVERGED_SPEED: f32 = 50.0;

/// The version of this world's dynamics, written into every checkpoint trained in it and every run's
/// provenance: a policy is only comparable with results of the world it was trained in.
/// Version 1 was [`SOLVER_V1`]; version 2 (issue 22) is [`SOLVER`].
pub const WORLD_VERSION: u32 = 2;

/// The first world's physics settings (world version 1), chosen for speed with the hold policy (issue 3):
/// rapier's defaults (4 iterations, 1 PGS, 1 stabilisation) let the impulse joints creep (max joint
/// error 0.094 rad, yaw drift 0.087 rad, base 0.521 m) at ≈ 200 µs per control step; 3 iterations of 2
/// PGS passes without the stabilisation pass hold the pose like the multibody model does (0.034 rad,
/// 0.0005 rad, 0.537 m) at ≈ 160 µs. Measured against the real AnymalC-Reach-v1 from identical states
/// (`docs/tasks/quadruped-reach.md`), these joints are under-converged: a +1 action moves a hip joint in
/// the air up to 38 % less than PhysX does in one control step, and joints go up to 0.8 rad past their
/// limits in closed loop because rapier caps the bias that pushes a limit back at 3 rad/s. Kept for
/// the cross-simulator comparisons.
pub const SOLVER_V1: WorldSettings = WorldSettings {
    dt: DT,
    solver_iterations: 3,
    internal_pgs_iterations: 2,
    stabilization_iterations: 0,
    ground_friction: DEFAULT_FRICTION,
    max_corrective_velocity: crate::world::RAPIER_MAX_CORRECTIVE_VELOCITY,
};

/// The task's physics settings (world version 2, issue 22): eight PGS passes per solver iteration bring
/// the impulse joints' drive response within 3 % of PhysX's articulation, and lifting rapier's
/// corrective-velocity cap to 100 holds the joint limits within 0.06 rad. The joint-velocity error of
/// one control step from ManiSkill's states falls from 1.10 to 0.82 rad/s RMS (multibody joints: 0.59,
/// at 2× this cost). Cost: 1.86× [`SOLVER_V1`] per control step, ≈ 2,700 control steps/s on one core
/// (measured in `docs/tasks/quadruped-reach.md`).
pub const SOLVER: WorldSettings =
    WorldSettings { internal_pgs_iterations: 8, max_corrective_velocity: 100.0, ..SOLVER_V1 };

const LEGS: [&str; 4] = ["LF", "RF", "LH", "RH"];

/// How to start an episode other than from the keyframe with a random goal (tests, diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ResetOptions {
    /// Put the base here instead of at (0, 0, 0.545) upright; the legs keep the standing keyframe.
    pub base_pose: Option<Pose>,
    /// Use this goal (x, y) instead of the drawn one (the draw still happens, so the rng advances alike).
    pub goal: Option<[f32; 2]>,
}

/// A full robot state for [`QuadrupedReach::set_state`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// Base frame pose (world).
    pub base_pose: Pose,
    /// Linear velocity of the base link's COM (ManiSkill's `root_linear_velocity`), world, m/s.
    pub base_linvel: Vector,
    /// Base angular velocity, world, rad/s.
    pub base_angvel: Vector,
    /// Joint positions, action order, rad.
    pub qpos: [f32; ACT_DIM],
    /// Joint velocities, action order, rad/s.
    pub qvel: [f32; ACT_DIM],
}

/// The terms of the dense reward (docs/tasks/quadruped-reach.md), as computed for the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardTerms {
    /// ‖goal_xy − base_xy‖, m.
    pub distance: f32,
    /// Base vertical velocity, m/s (world).
    pub vel_z: f32,
    /// Base roll and pitch rates ω_x, ω_y, rad/s (world).
    pub angvel_xy: [f32; 2],
    /// Some knee collider's net contact force exceeds 1 N.
    pub knee_contact: bool,
    /// ‖q − q_standing‖₂, rad.
    pub pose_deviation: f32,
    /// The base has fallen (reward 0).
    pub fail: bool,
}

impl RewardTerms {
    /// ManiSkill's dense reward: 1 + 2·(1 − tanh d) − 2·v_z² − 0.05·(ω_x² + ω_y²) − 1·contact
    /// − 0.05·‖q − q_stand‖, and 0 on a fall (docs/tasks/quadruped-reach.md).
    pub fn dense(&self) -> f32 {
        if self.fail {
            return 0.0;
        }
        let reach = 1.0 - libm::tanhf(self.distance);
        let [wx, wy] = self.angvel_xy;
        let penalty = -2.0 * self.vel_z * self.vel_z
            - 0.05 * (wx * wx + wy * wy)
            - if self.knee_contact { 1.0 } else { 0.0 }
            - 0.05 * self.pose_deviation;
        1.0 + 2.0 * reach + penalty
    }

    /// `normalized_dense` = dense / 3, the reward the paper trains on.
    pub fn normalized(&self) -> f32 {
        self.dense() / 3.0
    }
}

/// The task's world, robot and episode state.
pub struct QuadrupedReach {
    /// World and robot, the standing keyframe restored by every reset, the episode's buffers.
    core: JointDriven<ACT_DIM, OBS_DIM>,
    base: RigidBodyHandle,
    base_collider: ColliderHandle,
    knees: [ColliderHandle; 4],
    feet: [ColliderHandle; 4],
    base_mass: MassProperties,
    goal: [f32; 2],
    goal_offset: [f32; 2],
    terms: RewardTerms,
    base_force: f32,
    foot_friction: f32,
}

impl QuadrupedReach {
    /// The task on the embedded URDF, with its joint model and physics ([`Self::setup`]).
    pub fn new(max_episode_steps: u32) -> Result<Self, SimError> {
        Self::build(Self::setup(), max_episode_steps)
    }

    /// The embedded URDF, the chosen joint model (impulse joints) and the task's physics ([`SOLVER`]).
    pub fn setup() -> Setup<'static> {
        Setup { urdf: URDF, source: Path::new(URDF_PATH), joint_model: JointModel::Impulse, physics: SOLVER }
    }

    /// The task on another ANYmal-like URDF (same joint and collider names), joint model or physics (for comparisons).
    pub fn build(setup: Setup<'_>, max_episode_steps: u32) -> Result<Self, SimError> {
        let Setup { urdf, source, joint_model, physics } = setup;
        let mut world = World::new(&physics);
        let feet_names: Vec<String> = LEGS.iter().map(|l| format!("{l}_FOOT")).collect();
        let friction: Vec<(&str, f32)> = feet_names.iter().map(|n| (n.as_str(), FOOT_FRICTION)).collect();
        let root_pose = standing_pose();
        let spec = RobotSpec {
            urdf,
            source,
            actuated: &JOINT_NAMES,
            joint_model,
            root_pose,
            fixed_root: false,
            default_friction: DEFAULT_FRICTION,
            friction_by_collider: &friction,
        };
        let robot = Robot::insert(&mut world, &spec)?;
        let need = |name: &str| {
            robot.collider(name).ok_or_else(|| SimError::Robot {
                path: source.to_path_buf(),
                element: format!("collision \"{name}\""),
                message: "missing (the task reads its contacts)".into(),
            })
        };
        let base_collider = need("base")?;
        let knees = [need("LF_KNEE")?, need("RF_KNEE")?, need("LH_KNEE")?, need("RH_KNEE")?];
        let feet = [need("LF_FOOT")?, need("RF_FOOT")?, need("LH_FOOT")?, need("RH_FOOT")?];
        let base = robot.root().body;
        let base_mass = {
            let b = &mut world.state.bodies[base];
            b.recompute_mass_properties_from_colliders(&world.state.colliders);
            b.mass_properties().local_mprops
        };
        let core =
            JointDriven::new(world, robot, root_pose, STANDING_QPOS, DRIVE_GAINS, ACT_DIM, SUBSTEPS, max_episode_steps);
        let mut task = Self {
            core,
            base,
            base_collider,
            knees,
            feet,
            base_mass,
            goal: [2.5, 0.0],
            goal_offset: [0.0, 0.0],
            terms: RewardTerms::default(),
            base_force: 0.0,
            foot_friction: FOOT_FRICTION,
        };
        task.apply_world_effects();
        task.observe();
        Ok(task)
    }

    fn apply_world_effects(&mut self) {
        let e = &self.core.effects;
        self.core.world.set_ground_friction(e.ground_friction.unwrap_or(DEFAULT_FRICTION));
        if self.foot_friction != FOOT_FRICTION {
            for &f in &self.feet {
                self.core.world.friction.set_material(&mut self.core.world.state.colliders, f, self.foot_friction);
            }
        }
        self.core.scale_gains(DRIVE_GAINS, |joint| joint);
        let payload = self.core.effects.payload_mass;
        let base_link = Vector::from(BASE_LINK_COM);
        self.core.world.weights.clear();
        self.core.world.weights.push(PointWeight { body: self.base, mass: BASE_LINK_MASS, local_point: base_link });
        let body = &mut self.core.world.state.bodies[self.base];
        let mut mass = self.base_mass;
        if payload > 0.0 {
            // A point mass at the base frame's origin, carried and weighed like the base link.
            mass += MassProperties::new(Vector::ZERO, payload, Vector::ZERO);
            self.core.world.weights.push(PointWeight { body: self.base, mass: payload, local_point: Vector::ZERO });
        }
        if body.mass_properties().local_mprops != mass {
            body.set_additional_mass_properties(mass, false);
            body.recompute_mass_properties_from_colliders(&self.core.world.state.colliders);
        }
    }

    /// Give the feet another material friction coefficient (ManiSkill's is [`FOOT_FRICTION`]), for
    /// sensitivity studies; it holds across resets.
    pub fn set_foot_friction(&mut self, coefficient: f32) {
        self.foot_friction = coefficient;
        for &f in &self.feet {
            self.core.world.friction.set_material(&mut self.core.world.state.colliders, f, coefficient);
        }
    }

    /// [`Task::reset`] with overrides.
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        self.core.restore_keyframe();
        self.apply_world_effects();
        if let Some(pose) = options.base_pose {
            self.core.robot.place(&mut self.core.world, pose, &STANDING_QPOS);
        }
        self.goal_offset = self.core.effects.goal_offset;
        // Same draw order as ManiSkill: x first, then y (docs/tasks/quadruped-reach.md).
        let ux: f32 = rng.random();
        let uy: f32 = rng.random();
        self.goal = [
            GOAL_X[0] + (GOAL_X[1] - GOAL_X[0]) * ux + self.goal_offset[0],
            GOAL_Y[0] + (GOAL_Y[1] - GOAL_Y[0]) * uy + self.goal_offset[1],
        ];
        if let Some(goal) = options.goal {
            self.goal = goal;
        }
        self.core.begin_episode();
        self.observe();
        &self.core.obs
    }

    /// Put the robot into an arbitrary state (another simulator's, for side-by-side replays): base frame
    /// pose, base-link velocities as ManiSkill reports them (linear at the base link's COM, angular;
    /// world frame), joint positions and velocities (action order) and the goal. Drive targets become
    /// the joint positions (ManiSkill's controller reset); the step counter restarts at 0.
    pub fn set_state(&mut self, state: &RobotState, goal: [f32; 2]) {
        let com = state.base_pose.rotation * Vector::from(BASE_LINK_COM);
        let origin_linvel = state.base_linvel - state.base_angvel.cross(com);
        self.core.robot.place(&mut self.core.world, state.base_pose, &state.qpos);
        self.core.robot.set_velocities(&mut self.core.world, origin_linvel, state.base_angvel, &state.qvel);
        self.core.targets = state.qpos;
        self.core.robot.set_drive_targets(&mut self.core.world, &self.core.targets, &self.core.gains);
        self.goal = goal;
        self.core.begin_episode();
        self.observe();
    }

    /// Target = current q + 0.225·a (the action already through the scenario, clipped again here).
    fn set_targets(&mut self, action: &[f32]) {
        let c = &mut self.core;
        for ((t, &q), &a) in c.targets.iter_mut().zip(&c.q).zip(action) {
            *t = q + ACTION_SCALE * clip_action(a);
        }
    }

    /// Read the state; compute success, fail, the reward terms and the observation.
    fn observe(&mut self) {
        self.core.read_joints();
        let body = &self.core.world.state.bodies[self.base];
        let p = body.translation();
        // ManiSkill's root velocity is that of the base link's COM (PhysX link velocity).
        let com = body.position() * Vector::from(BASE_LINK_COM);
        let v = body.velocity_at_point(com);
        let w = body.angvel();
        self.base_force = self.core.world.net_contact_force(self.base_collider).length();
        let knee_contact =
            self.knees.iter().any(|&k| self.core.world.net_contact_force(k).length() > CONTACT_FORCE_THRESHOLD);
        let to_goal = [self.goal[0] - p.x, self.goal[1] - p.y];
        let distance = (to_goal[0] * to_goal[0] + to_goal[1] * to_goal[1]).sqrt();
        let pose_deviation = self.core.q.iter().zip(&STANDING_QPOS).map(|(q, s)| (q - s) * (q - s)).sum::<f32>().sqrt();

        let o = &mut self.core.obs;
        o[0..12].copy_from_slice(&self.core.q);
        o[12..24].copy_from_slice(&self.core.qd);
        o[24..27].copy_from_slice(&[v.x, v.y, v.z]);
        o[27..30].copy_from_slice(&[w.x, w.y, w.z]);
        o[31..33].copy_from_slice(&self.goal);
        o[33..35].copy_from_slice(&to_goal);

        self.core.diverged |= self.core.world.diverged()
            || !o.iter().all(|x| x.is_finite())
            || !p.is_finite()
            || v.length() > DIVERGED_SPEED;
        if self.core.diverged {
            // Never hand NaN or a blown-up state to a learner: report a fall and a neutral observation.
            for x in o.iter_mut() {
                *x = if x.is_finite() { x.clamp(-DIVERGED_SPEED, DIVERGED_SPEED) } else { 0.0 };
            }
        }
        let fail = self.core.diverged || self.base_force > CONTACT_FORCE_THRESHOLD;
        let success = distance < SUCCESS_RADIUS && !fail;
        o[30] = if success { 1.0 } else { 0.0 };
        self.terms = RewardTerms { distance, vel_z: v.z, angvel_xy: [w.x, w.y], knee_contact, pose_deviation, fail };
        if self.core.diverged {
            self.terms = RewardTerms { fail: true, ..Default::default() };
        }
    }

    /// The world, the robot, its drives and the episode's joint buffers and clock.
    pub fn core(&self) -> &JointDriven<ACT_DIM, OBS_DIM> {
        &self.core
    }

    /// The reward terms of the last step (or of the reset state).
    pub fn reward_terms(&self) -> RewardTerms {
        self.terms
    }

    /// Base orientation as (roll, pitch, yaw), rad.
    pub fn base_roll_pitch_yaw(&self) -> [f32; 3] {
        let (yaw, pitch, roll) =
            self.core.world.state.bodies[self.base].rotation().to_euler(rapier3d::glamx::EulerRot::ZYX);
        [roll, pitch, yaw]
    }

    /// The goal (x, y), m.
    pub fn goal(&self) -> [f32; 2] {
        self.goal
    }

    /// The goal offset latched at the last reset.
    pub fn goal_offset(&self) -> [f32; 2] {
        self.goal_offset
    }

    /// Net contact force on the base collider in the last physics step, N.
    pub fn base_contact_force(&self) -> f32 {
        self.base_force
    }

    /// Net contact force on each foot sphere in the last physics step, N (LF, RF, LH, RH).
    pub fn foot_contact_forces(&self) -> [f32; 4] {
        self.feet.map(|f| self.core.world.net_contact_force(f).length())
    }

    /// The foot–ground friction coefficient the world gives the solver: PhysX's average of the foot
    /// material (2.0) and the ground material, clamped at 0 (1.15 normally, 0.1 on the slippery floor).
    pub fn ground_foot_friction(&self) -> f32 {
        self.core.world.pair_friction(self.core.world.ground(), self.feet[0])
    }

    /// The friction coefficients in the solver's foot–ground contact manifolds of the last physics step
    /// (read back from rapier's narrow phase; empty for feet in the air).
    pub fn solver_foot_frictions(&self) -> Vec<f32> {
        self.feet.iter().flat_map(|&f| self.core.world.solver_frictions(self.core.world.ground(), f)).collect()
    }

    /// The friction coefficients in every solver manifold touching the ground in the last physics step.
    pub fn solver_ground_frictions(&self) -> Vec<f32> {
        let ground = self.core.world.ground();
        self.core
            .world
            .state
            .narrow_phase
            .contact_pairs_with(ground)
            .flat_map(|p| {
                p.solver_manifolds().iter().filter(|m| !m.data.solver_contacts.is_empty()).map(|m| m.data.friction)
            })
            .collect()
    }

    /// Total mass of the base body (composite + payload), kg.
    pub fn base_mass(&self) -> f32 {
        self.core.world.state.bodies[self.base].mass()
    }

    /// The world, mutable, for experiments on its physics (joint softness, solver parameters). Changes
    /// to the evolving state are undone by the next reset, which restores the initial snapshot.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.core.world
    }

    /// Base linear velocity at the base link's COM and angular velocity, world (observation 24..30).
    pub fn base_velocity(&self) -> ([f32; 3], [f32; 3]) {
        let o = &self.core.obs;
        ([o[24], o[25], o[26]], [o[27], o[28], o[29]])
    }

    /// Base orientation as a quaternion [w, x, y, z].
    pub fn base_quaternion(&self) -> [f32; 4] {
        let q = self.core.world.state.bodies[self.base].rotation();
        [q.w, q.x, q.y, q.z]
    }
}

/// The keyframe's base pose: (0, 0, 0.545), upright.
pub fn standing_pose() -> Pose {
    Pose::from_translation(Vector::new(0.0, 0.0, STANDING_HEIGHT))
}

/// Everything of a [`QuadrupedReach`] that changes while it runs; the rest is rebuilt from the config (resume
/// checkpoints, `common::resume`).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct QuadrupedReachState {
    /// rapier's state, the joint and observation buffers and the episode's clock.
    pub episode: EpisodeState,
    /// Goal of the running episode.
    pub goal: [f32; 2],
    /// Goal offset latched at its reset.
    pub goal_offset: [f32; 2],
    /// Reward terms of the last step.
    pub terms: RewardTerms,
    /// Vertical contact force on the base in the last step.
    pub base_force: f32,
}

impl Task for QuadrupedReach {
    fn name(&self) -> TaskName {
        TaskName::QuadrupedReach
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn supported_perturbations(&self) -> &'static [&'static str] {
        &["action-mask", "action-scale", "motor-strength", "ground-friction", "payload-mass", "goal-offset"]
    }

    /// Ground friction, payload and motor strength at once; the goal offset is latched by the next reset.
    fn set_effects(&mut self, effects: &Effects) {
        self.core.effects.clone_from(effects);
        self.apply_world_effects();
    }

    /// Start an episode from the standing keyframe with a goal drawn from `rng`: x ~ U(2, 3),
    /// y ~ U(−1, 1), plus the goal offset in force.
    fn reset(&mut self, rng: &mut StreamRng) -> &[f32] {
        self.reset_with(rng, &ResetOptions::default())
    }

    /// Target = current q + 0.225·a, held for 5 physics steps, then success, fail, reward and observation.
    fn step(&mut self, action: &[f32]) -> StepOutcome {
        self.core.read_positions();
        self.set_targets(action);
        self.core.drive();
        self.observe();
        let success = self.core.obs[30] > 0.5;
        self.core.outcome(self.terms.normalized(), success, self.terms.fail)
    }

    fn hold_targets(&mut self) {
        self.core.simulate();
        self.observe();
    }

    /// The 35 observations, in the order of docs/tasks/quadruped-reach.md.
    fn obs(&self) -> &[f32] {
        &self.core.obs
    }

    /// The action that drives every joint back to the standing keyframe: (q_stand − q)/0.225, clipped.
    fn hold_action(&self) -> Vec<f32> {
        let mut q = [0.0; ACT_DIM];
        self.core.robot.joint_positions(&self.core.world, &mut q);
        (0..ACT_DIM).map(|i| ((STANDING_QPOS[i] - q[i]) / ACTION_SCALE).clamp(-1.0, 1.0)).collect()
    }

    /// Base frame origin.
    fn base_position(&self) -> [f32; 3] {
        self.core.world.state.bodies[self.base].translation().into()
    }

    /// Joint positions (action order), rad.
    fn joint_positions(&self) -> Vec<f32> {
        self.core.q.to_vec()
    }

    fn state(&self) -> TaskState {
        TaskState::encode(
            TaskName::QuadrupedReach,
            &QuadrupedReachState {
                episode: self.core.save(),
                goal: self.goal,
                goal_offset: self.goal_offset,
                terms: self.terms,
                base_force: self.base_force,
            },
        )
    }

    fn restore_state(&mut self, saved: &TaskState) -> Result<(), SimError> {
        let s: QuadrupedReachState = saved.decode(TaskName::QuadrupedReach)?;
        self.core.restore("quadruped-reach", &s.episode)?;
        self.goal = s.goal;
        self.goal_offset = s.goal_offset;
        self.terms = s.terms;
        self.base_force = s.base_force;
        Ok(())
    }
}
