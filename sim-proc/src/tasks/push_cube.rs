//! `push-cube`: ManiSkill3's PushCube-v1 (docs/tasks/push-cube.md) on our Panda URDF.
//!
//! Push a 4 cm cube lying on a table into a goal region 0.2 m in front of it (+x) with a fixed-base Franka
//! Panda. 35 observations, 8 actions (7 arm joint deltas + 1 absolute gripper target), 50 control steps
//! as registered.

use std::path::Path;

use rand::RngExt;
use rapier3d::prelude::*;

use libm::tanhf as tanh;
use nn::rng::standard_normal;

use super::{
    EpisodeState, JointDriven, MANIPULATION_DIVERGED_SPEED, Setup, StepOutcome, Task, TaskState, pose_to_obs,
    sanitize_obs,
};
use crate::error::SimError;
use crate::robot::{JointModel, PdGains, Robot, RobotSpec};
use crate::scenario::{Effects, clip_action};
use crate::world::{World, WorldSettings};
use common::config::TaskName;
use nn::rng::StreamRng;

/// The robot description, embedded so the binaries need no asset path at run time.
pub const URDF: &str = include_str!("../../assets/panda.urdf");
/// Where [`URDF`] lives in the repository (named in errors).
pub const URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/panda.urdf");

/// Driven joints in qpos order (docs/tasks/push-cube.md): the 7 arm joints, then both fingers.
pub const JOINT_NAMES: [&str; DOF] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
    "panda_finger_joint1",
    "panda_finger_joint2",
];
/// Driven joints (qpos/qvel entries): 7 arm + 2 fingers.
pub const DOF: usize = 9;
/// Number of actions: 7 arm deltas, then 1 gripper target shared by both fingers (docs/tasks/push-cube.md).
pub const ACT_DIM: usize = 8;
/// Number of observations (docs/tasks/push-cube.md).
pub const OBS_DIM: usize = 35;
/// Arm joints (action indices 0–6).
pub const ARM_DOF: usize = 7;
/// The reset keyframe (docs/tasks/push-cube.md): arm `[0, π/8, 0, −5π/8, 0, 3π/4, π/4]`, fingers open at 0.04 m.
pub const REST_QPOS: [f32; DOF] = [
    0.0,
    std::f32::consts::PI / 8.0,
    0.0,
    -5.0 * std::f32::consts::PI / 8.0,
    0.0,
    3.0 * std::f32::consts::PI / 4.0,
    std::f32::consts::PI / 4.0,
    0.04,
    0.04,
];
/// Standard deviation of the per-joint reset noise, rad (`robot_init_qpos_noise`, docs/tasks/push-cube.md).
pub const QPOS_NOISE_STD: f32 = 0.02;
/// Robot base position, m; identity rotation (docs/tasks/push-cube.md).
pub const BASE_POSITION: [f32; 3] = [-0.615, 0.0, 0.0];
/// Arm Δq per unit action, rad (`pd_joint_delta_pos`, ±0.1, docs/tasks/push-cube.md).
pub const ARM_ACTION_SCALE: f32 = 0.1;
/// Gripper target = `GRIPPER_TARGET[0] + GRIPPER_TARGET[1]·a` m, i.e. 0.5·(0.04 + (−0.01)) +
/// 0.5·(0.04 − (−0.01))·a ∈ [−0.01, 0.04], for both fingers (mimic; docs/tasks/push-cube.md; docs/tasks/common.md,
/// "Pitfalls" 3).
pub const GRIPPER_TARGET: [f32; 2] = [0.015, 0.025];
/// Drive gains of all 9 joints: stiffness 1e3, damping 1e2, force limit 100 (docs/tasks/push-cube.md).
pub const DRIVE_GAINS: PdGains = PdGains { stiffness: 1e3, damping: 1e2, force_limit: 100.0 };
/// Physics steps per control step: 100 Hz / 20 Hz (docs/tasks/push-cube.md).
pub const SUBSTEPS: usize = 5;
/// Physics step, s (docs/tasks/push-cube.md).
pub const DT: f32 = 0.01;
/// Finger material friction (docs/tasks/push-cube.md).
pub const FINGER_FRICTION: f32 = 2.0;
/// Every other material: table, cube, ground, other links (ManiSkill default, docs/tasks/common.md;
/// docs/tasks/push-cube.md).
pub const DEFAULT_FRICTION: f32 = 0.3;
/// Cube half size, m (docs/tasks/push-cube.md).
pub const CUBE_HALF_SIZE: f32 = 0.02;
/// Cube density, kg/m³ (PhysX default; 0.04³ m³ → 0.064 kg, docs/tasks/common.md; docs/tasks/push-cube.md).
pub const CUBE_DENSITY: f32 = 1000.0;
/// Cube x and y are drawn from U(−0.1, 0.1) each (docs/tasks/push-cube.md).
pub const CUBE_XY_RANGE: [f32; 2] = [-0.1, 0.1];
/// Goal = cube xy + (0.1 + goal radius, 0) (docs/tasks/push-cube.md).
pub const GOAL_FROM_CUBE: [f32; 2] = [0.2, 0.0];
/// Goal-region radius = success distance, m (docs/tasks/push-cube.md).
pub const GOAL_RADIUS: f32 = 0.1;
/// Height of the (visual-only) goal region, the third `goal_pos` entry (docs/tasks/push-cube.md).
pub const GOAL_Z: f32 = 1e-3;
/// The table box in world axes (the 90°-rotated ManiSkill table, docs/tasks/push-cube.md): half extents ...
pub const TABLE_HALF_EXTENTS: [f32; 3] = [0.6045, 1.209, 0.4598];
/// ... and centre, so it spans x ∈ [−0.7245, 0.4845], y ∈ [−1.209, 1.209], z ∈ [−0.9196, 0].
pub const TABLE_CENTRE: [f32; 3] = [-0.12, 0.0, -0.4598];
/// The floor under the table, m (docs/tasks/push-cube.md).
pub const GROUND_ALTITUDE: f32 = -0.919_642_9;
/// The push point relative to the cube centre: 2.5 cm behind it (−x) (docs/tasks/push-cube.md).
pub const PUSH_OFFSET: [f32; 3] = [-CUBE_HALF_SIZE - 0.005, 0.0, 0.0];
/// The TCP is "at the push point" within this distance, m (docs/tasks/push-cube.md).
pub const REACHED_DISTANCE: f32 = 0.01;
/// Success needs the cube no higher than this, m: ManiSkill's 0.02 + 0.005, kept unchanged (rapier's cube
/// rests 5 mm below it; docs/tasks/push-cube.md, "The success height").
pub const SUCCESS_MAX_CUBE_Z: f32 = CUBE_HALF_SIZE + 0.005;
/// A cube spinning faster than this, rad/s, is a solver blow-up (a 4 cm cube flicked by a finger
/// moving at 1 m/s spins at about 50 rad/s).
pub const DIVERGED_CUBE_SPIN: f32 = 1000.0;
/// The dense reward at success (docs/tasks/push-cube.md: the code uses 4) and its normaliser.
pub const MAX_REWARD: f32 = 4.0;
/// The TCP frame `panda_hand_tcp` in the `panda_link7` body: T(0 0 0.107)·Rz(−π/4)·T(0 0 0.1034)
/// (docs/tasks/push-cube.md, "Robot model"): translation ...
pub const TCP_IN_LINK7: [f32; 3] = [0.0, 0.0, 0.107 + 0.1034];
/// ... and the rotation angle about z, rad.
pub const TCP_YAW_IN_LINK7: f32 = -std::f32::consts::FRAC_PI_4;

/// Joint model, chosen by measurement: multibody (docs/tasks/push-cube.md, "Joint model and solver").
pub const JOINT_MODEL: JointModel = JointModel::Multibody;

/// The world's physics settings: one TGS substep per 10 ms step with 16 PGS passes, chosen by measurement
/// (docs/tasks/push-cube.md, "Joint model and solver").
pub const SOLVER: WorldSettings = WorldSettings {
    dt: DT,
    solver_iterations: 1,
    internal_pgs_iterations: 16,
    stabilization_iterations: 1,
    ground_friction: DEFAULT_FRICTION,
    max_corrective_velocity: crate::world::RAPIER_MAX_CORRECTIVE_VELOCITY,
};

/// Candidate settings closer to ManiSkill's arm speed (issue 22; **not** the task's: adopting them changes
/// the world the shipped checkpoints were trained in): [`SOLVER`] with two substeps per 10 ms step
/// (docs/tasks/push-cube.md, "A closer match, not adopted").
pub const MANISKILL_MATCHED_SOLVER: WorldSettings = WorldSettings { solver_iterations: 2, ..SOLVER };

/// The Panda SRDF's `disable_collisions` pairs (`mani_skill/assets/robots/panda/panda_v2.srdf`, 38
/// pairs; docs/tasks/push-cube.md), with `panda_hand` read as `panda_link7` (merged into it in our URDF): the
/// two link7–hand pairs vanish and link6–hand repeats link6–link7, leaving these 35. Pairs of links
/// joined by a joint are disabled by the loader anyway.
pub const DISABLED_SELF_COLLISIONS: [(&str, &str); 35] = [
    ("panda_link7", "panda_leftfinger"),
    ("panda_link7", "panda_link3"),
    ("panda_link7", "panda_link4"),
    ("panda_link7", "panda_link5"),
    ("panda_link7", "panda_link6"),
    ("panda_link7", "panda_rightfinger"),
    ("panda_leftfinger", "panda_link3"),
    ("panda_leftfinger", "panda_link4"),
    ("panda_leftfinger", "panda_link6"),
    ("panda_leftfinger", "panda_link7"),
    ("panda_leftfinger", "panda_rightfinger"),
    ("panda_link0", "panda_link1"),
    ("panda_link0", "panda_link2"),
    ("panda_link0", "panda_link3"),
    ("panda_link0", "panda_link4"),
    ("panda_link1", "panda_link2"),
    ("panda_link1", "panda_link3"),
    ("panda_link1", "panda_link4"),
    ("panda_link2", "panda_link3"),
    ("panda_link2", "panda_link4"),
    ("panda_link2", "panda_link6"),
    ("panda_link3", "panda_link4"),
    ("panda_link3", "panda_link5"),
    ("panda_link3", "panda_link6"),
    ("panda_link3", "panda_link7"),
    ("panda_link3", "panda_rightfinger"),
    ("panda_link4", "panda_link5"),
    ("panda_link4", "panda_link6"),
    ("panda_link4", "panda_link7"),
    ("panda_link4", "panda_rightfinger"),
    ("panda_link5", "panda_link6"),
    ("panda_link5", "panda_link7"),
    ("panda_link6", "panda_link7"),
    ("panda_link6", "panda_rightfinger"),
    ("panda_link7", "panda_rightfinger"),
];

const FINGER_COLLIDERS: [&str; 8] = [
    "leftfinger_base",
    "leftfinger_base_inner",
    "leftfinger_slope",
    "leftfinger_pad",
    "rightfinger_base",
    "rightfinger_base_inner",
    "rightfinger_slope",
    "rightfinger_pad",
];

/// How to start an episode other than from the noisy keyframe with a random cube (tests, diagnostics).
/// The random draws still happen, so the rng advances alike.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ResetOptions {
    /// Use these joint positions (qpos order) instead of the keyframe plus noise.
    pub qpos: Option<[f32; DOF]>,
    /// Put the cube centre here instead of at the drawn (x, y, 0.02); identity rotation.
    pub cube_position: Option<[f32; 3]>,
    /// Use this goal (x, y) instead of cube xy + (0.2, 0) + offset.
    pub goal: Option<[f32; 2]>,
}

/// The terms of the dense reward (docs/tasks/push-cube.md), as computed for the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardTerms {
    /// ‖push point − TCP‖, 3-D, m.
    pub push_distance: f32,
    /// ‖cube_xy − goal_xy‖, m.
    pub goal_distance: f32,
    /// |cube_z − 0.02|, m.
    pub z_deviation: f32,
    /// Success (cube in the goal region, not lifted).
    pub success: bool,
}

impl RewardTerms {
    /// ManiSkill's dense reward: reach = 1 − tanh(5·d_push); once the TCP is within 1 cm of the push
    /// point, + place = 1 − tanh(5·d_goal) and + place·(1 − tanh(5·z_dev)); 4 on success (docs/tasks/push-cube.md).
    pub fn dense(&self) -> f32 {
        if self.success {
            return MAX_REWARD;
        }
        let mut reward = 1.0 - tanh(5.0 * self.push_distance);
        if self.push_distance < REACHED_DISTANCE {
            let place = 1.0 - tanh(5.0 * self.goal_distance);
            reward += place + place * (1.0 - tanh(5.0 * self.z_deviation));
        }
        reward
    }

    /// `normalized_dense` = dense / 4, the reward the paper trains on.
    pub fn normalized(&self) -> f32 {
        self.dense() / MAX_REWARD
    }
}

/// Success by ManiSkill's rule (docs/tasks/push-cube.md): the cube's xy within 0.1 m of the goal and the cube
/// not above 0.025 m.
pub fn is_success(cube: [f32; 3], goal: [f32; 2]) -> bool {
    let (dx, dy) = (cube[0] - goal[0], cube[1] - goal[1]);
    (dx * dx + dy * dy).sqrt() < GOAL_RADIUS && cube[2] < SUCCESS_MAX_CUBE_Z
}

/// The task's world, robot and episode state.
pub struct PushCube {
    /// World and robot, the keyframe with the cube at the origin restored by every reset, the
    /// episode's buffers (9 joints: 7 arm joints, 2 fingers).
    core: JointDriven<DOF, OBS_DIM>,
    link7: RigidBodyHandle,
    cube: RigidBodyHandle,
    cube_collider: ColliderHandle,
    table: ColliderHandle,
    fingers: [ColliderHandle; 8],
    goal: [f32; 2],
    goal_offset: [f32; 2],
    terms: RewardTerms,
}

impl PushCube {
    /// The task on the embedded URDF, with its joint model and physics ([`Self::setup`]).
    pub fn new(max_episode_steps: u32) -> Result<Self, SimError> {
        Self::build(Self::setup(), max_episode_steps)
    }

    /// The embedded URDF, the chosen joint model ([`JOINT_MODEL`]) and the task's physics ([`SOLVER`]).
    pub fn setup() -> Setup<'static> {
        Setup { urdf: URDF, source: Path::new(URDF_PATH), joint_model: JOINT_MODEL, physics: SOLVER }
    }

    /// The task on another Panda-like URDF (same joint, link and collider names), joint model or physics (for comparisons).
    pub fn build(setup: Setup<'_>, max_episode_steps: u32) -> Result<Self, SimError> {
        let Setup { urdf, source, joint_model, physics } = setup;
        let mut world = World::new(&physics);
        world.set_ground_altitude(GROUND_ALTITUDE);
        let table = world.add_fixed_box(
            TABLE_HALF_EXTENTS.into(),
            Pose::from_translation(TABLE_CENTRE.into()),
            DEFAULT_FRICTION,
        );
        let cube_half = Vector::splat(CUBE_HALF_SIZE);
        let (cube, cube_collider) = world.add_dynamic_box(
            cube_half,
            CUBE_DENSITY,
            Pose::from_translation(Vector::new(0.0, 0.0, CUBE_HALF_SIZE)),
            DEFAULT_FRICTION,
        );
        let friction: Vec<(&str, f32)> = FINGER_COLLIDERS.iter().map(|&n| (n, FINGER_FRICTION)).collect();
        let spec = RobotSpec {
            urdf,
            source,
            actuated: &JOINT_NAMES,
            joint_model,
            root_pose: base_pose(),
            fixed_root: true,
            default_friction: DEFAULT_FRICTION,
            friction_by_collider: &friction,
        };
        let robot = Robot::insert(&mut world, &spec)?;
        robot.enable_self_collisions(&mut world, &DISABLED_SELF_COLLISIONS)?;
        let missing = |element: String, what: &str| SimError::Robot {
            path: source.to_path_buf(),
            element,
            message: format!("missing (the task {what})"),
        };
        let link7 = robot
            .link("panda_link7")
            .ok_or_else(|| missing("link \"panda_link7\"".into(), "carries the TCP on it"))?
            .body;
        let mut fingers = [ColliderHandle::invalid(); 8];
        for (f, name) in fingers.iter_mut().zip(FINGER_COLLIDERS) {
            *f = robot.collider(name).ok_or_else(|| missing(format!("collision \"{name}\""), "reads its contacts"))?;
        }
        let core =
            JointDriven::new(world, robot, base_pose(), REST_QPOS, DRIVE_GAINS, ACT_DIM, SUBSTEPS, max_episode_steps);
        let mut task = Self {
            core,
            link7,
            cube,
            cube_collider,
            table,
            fingers,
            goal: GOAL_FROM_CUBE,
            goal_offset: [0.0, 0.0],
            terms: RewardTerms::default(),
        };
        task.apply_world_effects();
        task.observe();
        Ok(task)
    }

    fn apply_world_effects(&mut self) {
        // Action index i drives joint i; the gripper action (7) drives both fingers (7 and 8).
        self.core.scale_gains(DRIVE_GAINS, |joint| joint.min(ACT_DIM - 1));
    }

    /// [`Task::reset`] with overrides.
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        self.core.restore_keyframe();
        self.apply_world_effects();
        let mut qpos = REST_QPOS;
        for q in qpos.iter_mut() {
            *q += QPOS_NOISE_STD * standard_normal(rng);
        }
        qpos[7] = REST_QPOS[7];
        qpos[8] = REST_QPOS[8];
        let span = CUBE_XY_RANGE[1] - CUBE_XY_RANGE[0];
        let ux: f32 = rng.random();
        let uy: f32 = rng.random();
        let mut cube = [CUBE_XY_RANGE[0] + span * ux, CUBE_XY_RANGE[0] + span * uy, CUBE_HALF_SIZE];
        if let Some(q) = options.qpos {
            qpos = q;
        }
        if let Some(p) = options.cube_position {
            cube = p;
        }
        self.goal_offset = self.core.effects.goal_offset;
        self.goal =
            [cube[0] + GOAL_FROM_CUBE[0] + self.goal_offset[0], cube[1] + GOAL_FROM_CUBE[1] + self.goal_offset[1]];
        if let Some(goal) = options.goal {
            self.goal = goal;
        }
        self.core.robot.place(&mut self.core.world, base_pose(), &qpos);
        // ManiSkill's controller reset: targets = the current qpos (docs/tasks/common.md).
        self.core.targets = qpos;
        self.core.robot.set_drive_targets(&mut self.core.world, &self.core.targets, &self.core.gains);
        self.core.world.place_body_at_rest(self.cube, Pose::from_translation(cube.into()));
        self.core.begin_episode();
        self.observe();
        &self.core.obs
    }

    /// Arm target = current q + 0.1·a, finger targets = 0.015 + 0.025·a₇ (the action already through
    /// the scenario, clipped again here).
    fn set_targets(&mut self, action: &[f32]) {
        let c = &mut self.core;
        for ((t, &q), &a) in c.targets.iter_mut().zip(&c.q).zip(action).take(ARM_DOF) {
            *t = q + ARM_ACTION_SCALE * clip_action(a);
        }
        let gripper = GRIPPER_TARGET[0] + GRIPPER_TARGET[1] * clip_action(action[ARM_DOF]);
        c.targets[7] = gripper;
        c.targets[8] = gripper;
    }

    /// Read the state; compute success, the reward terms and the observation.
    fn observe(&mut self) {
        self.core.read_joints();
        let tcp = self.tcp_pose();
        let cube_body = &self.core.world.state.bodies[self.cube];
        let cube_pose = *cube_body.position();
        let (cube_v, cube_w) = (cube_body.linvel(), cube_body.angvel());
        let c = cube_pose.translation;
        let push = c + Vector::from(PUSH_OFFSET);
        let (gx, gy) = (self.goal[0] - c.x, self.goal[1] - c.y);

        let o = &mut self.core.obs;
        o[0..9].copy_from_slice(&self.core.q);
        o[9..18].copy_from_slice(&self.core.qd);
        o[18..25].copy_from_slice(&pose_to_obs(&tcp));
        o[25..28].copy_from_slice(&[self.goal[0], self.goal[1], GOAL_Z]);
        o[28..35].copy_from_slice(&pose_to_obs(&cube_pose));

        let fast = self.core.qd.iter().any(|v| v.abs() > MANIPULATION_DIVERGED_SPEED)
            || cube_v.length() > MANIPULATION_DIVERGED_SPEED
            || cube_w.length() > DIVERGED_CUBE_SPIN;
        self.core.diverged |= self.core.world.diverged() || fast || !o.iter().all(|x| x.is_finite());
        if self.core.diverged {
            sanitize_obs(o, MANIPULATION_DIVERGED_SPEED);
            self.terms = RewardTerms { push_distance: f32::INFINITY, ..Default::default() };
            return;
        }
        self.terms = RewardTerms {
            push_distance: (push - tcp.translation).length(),
            goal_distance: (gx * gx + gy * gy).sqrt(),
            z_deviation: (c.z - CUBE_HALF_SIZE).abs(),
            success: is_success(c.into(), self.goal),
        };
    }

    /// The TCP (`panda_hand_tcp`) pose, world.
    pub fn tcp_pose(&self) -> Pose {
        *self.core.world.state.bodies[self.link7].position() * tcp_in_link7()
    }

    /// The world, the robot, its drives and the episode's joint buffers and clock.
    pub fn core(&self) -> &JointDriven<DOF, OBS_DIM> {
        &self.core
    }

    /// The reward terms of the last step (or of the reset state).
    pub fn reward_terms(&self) -> RewardTerms {
        self.terms
    }

    /// The cube's pose, world.
    pub fn cube_pose(&self) -> Pose {
        *self.core.world.state.bodies[self.cube].position()
    }

    /// The cube's mass, kg.
    pub fn cube_mass(&self) -> f32 {
        self.core.world.state.bodies[self.cube].mass()
    }

    /// The goal (x, y), m.
    pub fn goal(&self) -> [f32; 2] {
        self.goal
    }

    /// The goal offset latched at the last reset.
    pub fn goal_offset(&self) -> [f32; 2] {
        self.goal_offset
    }

    /// Contact force on the cube from the table in the last physics step, N.
    pub fn table_cube_force(&self) -> Vector {
        self.core.world.pair_contact_force(self.cube_collider, self.table)
    }

    /// The friction coefficient the solver uses between a finger and the cube: PhysX's average of 2.0
    /// and 0.3 = 1.15.
    pub fn finger_cube_friction(&self) -> f32 {
        self.core.world.pair_friction(self.fingers[3], self.cube_collider)
    }

    /// The cube's collider.
    pub fn cube_collider(&self) -> ColliderHandle {
        self.cube_collider
    }

    /// The table's collider.
    pub fn table_collider(&self) -> ColliderHandle {
        self.table
    }
}

/// The robot base pose: (−0.615, 0, 0), identity rotation (docs/tasks/push-cube.md).
pub fn base_pose() -> Pose {
    Pose::from_translation(BASE_POSITION.into())
}

/// The `panda_hand_tcp` frame in the `panda_link7` body ([`TCP_IN_LINK7`], [`TCP_YAW_IN_LINK7`]).
pub fn tcp_in_link7() -> Pose {
    Pose::from_parts(TCP_IN_LINK7.into(), Rotation::from_rotation_z(TCP_YAW_IN_LINK7))
}

/// The TCP pose for base pose [`base_pose`] and joint positions `q` (qpos order), by forward kinematics
/// on `robot`'s joint frames (no world needed; e.g. for a scripted controller's Jacobian).
pub fn tcp_pose_at(robot: &Robot, q: &[f32]) -> Pose {
    let link7 = robot.links().iter().position(|l| l.name == "panda_link7").expect("panda_link7");
    robot.link_poses(base_pose(), q)[link7] * tcp_in_link7()
}

/// Everything of a [`PushCube`] that changes while it runs; the rest is rebuilt from the config (resume
/// checkpoints, `common::resume`).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct PushCubeState {
    /// rapier's state, the joint and observation buffers and the episode's clock.
    pub episode: EpisodeState,
    /// Goal of the running episode.
    pub goal: [f32; 2],
    /// Goal offset latched at its reset.
    pub goal_offset: [f32; 2],
    /// Reward terms of the last step.
    pub terms: RewardTerms,
}

impl Task for PushCube {
    fn name(&self) -> TaskName {
        TaskName::PushCube
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn supported_perturbations(&self) -> &'static [&'static str] {
        &["action-mask", "action-scale", "motor-strength", "goal-offset"]
    }

    /// Motor strength at once; the goal offset is latched by the next reset.
    fn set_effects(&mut self, effects: &Effects) {
        self.core.effects.clone_from(effects);
        self.apply_world_effects();
    }

    /// qpos = keyframe + N(0, 0.02²) per joint, then the fingers reset to 0.04; cube xy ~ U(−0.1, 0.1)²
    /// at z = 0.02; goal = cube xy + (0.2, 0) + the goal offset in force. Draw order as ManiSkill's:
    /// the 9 qpos noises, then cube x, then cube y.
    fn reset(&mut self, rng: &mut StreamRng) -> &[f32] {
        self.reset_with(rng, &ResetOptions::default())
    }

    /// The targets held for 5 physics steps; then success, reward and observation.
    fn step(&mut self, action: &[f32]) -> StepOutcome {
        self.core.read_positions();
        self.set_targets(action);
        self.core.drive();
        self.observe();
        let diverged = self.core.diverged;
        self.core.outcome(if diverged { 0.0 } else { self.terms.normalized() }, self.terms.success, diverged)
    }

    fn hold_targets(&mut self) {
        self.core.simulate();
        self.observe();
    }

    /// The 35 observations, in the order of docs/tasks/push-cube.md.
    fn obs(&self) -> &[f32] {
        &self.core.obs
    }

    /// The action that drives the arm back to the keyframe, (q_rest − q)/0.1 clipped, with the gripper
    /// open (a₇ = 1 → 0.04 m).
    fn hold_action(&self) -> Vec<f32> {
        let mut q = [0.0; DOF];
        self.core.robot.joint_positions(&self.core.world, &mut q);
        (0..ACT_DIM)
            .map(|i| if i < ARM_DOF { ((REST_QPOS[i] - q[i]) / ARM_ACTION_SCALE).clamp(-1.0, 1.0) } else { 1.0 })
            .collect()
    }

    /// Base (`panda_link0`) position.
    fn base_position(&self) -> [f32; 3] {
        self.core.world.state.bodies[self.core.robot.root().body].translation().into()
    }

    /// Joint positions (qpos order: 7 arm joints, 2 fingers), rad and m.
    fn joint_positions(&self) -> Vec<f32> {
        self.core.q.to_vec()
    }

    fn state(&self) -> TaskState {
        TaskState::encode(
            TaskName::PushCube,
            &PushCubeState {
                episode: self.core.save(),
                goal: self.goal,
                goal_offset: self.goal_offset,
                terms: self.terms,
            },
        )
    }

    fn restore_state(&mut self, saved: &TaskState) -> Result<(), SimError> {
        let s: PushCubeState = saved.decode(TaskName::PushCube)?;
        self.core.restore("push-cube", &s.episode)?;
        self.goal = s.goal;
        self.goal_offset = s.goal_offset;
        self.terms = s.terms;
        Ok(())
    }
}
