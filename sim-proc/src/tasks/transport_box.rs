//! `transport-box`: ManiSkill3's UnitreeG1TransportBox-v1 (docs/tasks/transport-box.md) on our G1 upper-body URDF.
//!
//! A G1 upper body welded at the pelvis turns to the table behind its right side (−y), grasps a
//! 4.147 kg box between both hands, turns to the other table (+y), puts the box down and lets go.
//! 77 observations, 25 delta-position actions, 100 control steps as registered.

use std::path::Path;

use libm::tanhf as tanh;
use rand::RngExt;
use rapier3d::prelude::*;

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
pub const URDF: &str = include_str!("../../assets/g1_upper_body.urdf");
/// Where [`URDF`] lives in the repository (named in errors).
pub const URDF_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/g1_upper_body.urdf");

/// Actuated joints in action/qpos order (docs/tasks/transport-box.md): torso, the arms interleaved left/right, then
/// the hands breadth-first.
pub const JOINT_NAMES: [&str; ACT_DIM] = [
    "torso_joint",
    "left_shoulder_pitch_joint",
    "right_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "right_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "right_shoulder_yaw_joint",
    "left_elbow_pitch_joint",
    "right_elbow_pitch_joint",
    "left_elbow_roll_joint",
    "right_elbow_roll_joint",
    "left_zero_joint",
    "left_three_joint",
    "left_five_joint",
    "right_zero_joint",
    "right_three_joint",
    "right_five_joint",
    "left_one_joint",
    "left_four_joint",
    "left_six_joint",
    "right_one_joint",
    "right_four_joint",
    "right_six_joint",
    "left_two_joint",
    "right_two_joint",
];
/// Number of actions = actuated joints (docs/tasks/transport-box.md).
pub const ACT_DIM: usize = 25;
/// Number of observations (docs/tasks/transport-box.md).
pub const OBS_DIM: usize = 77;
/// Action indices 0–10 (torso and arms) move Δq = 0.2·a rad, 11–24 (hand joints) Δq = 0.5·a rad
/// (docs/tasks/transport-box.md).
pub const BODY_DOF: usize = 11;
/// Torso and arm Δq per unit action, rad.
pub const BODY_ACTION_SCALE: f32 = 0.2;
/// Hand-joint Δq per unit action, rad.
pub const HAND_ACTION_SCALE: f32 = 0.5;
/// Drive gains of all 25 joints: stiffness 1e3, damping 1e2, force limit 100 (docs/tasks/transport-box.md).
pub const DRIVE_GAINS: PdGains = PdGains { stiffness: 1e3, damping: 1e2, force_limit: 100.0 };
/// The reset pose: all zero except the shoulder rolls, left +1.25, right −1.25 (arms raised sideways;
/// docs/tasks/transport-box.md). No noise.
pub const REST_QPOS: [f32; ACT_DIM] = {
    let mut q = [0.0; ACT_DIM];
    q[3] = 1.25;
    q[4] = -1.25;
    q
};
/// Pelvis position, m; identity rotation, welded (docs/tasks/transport-box.md).
pub const PELVIS_POSITION: [f32; 3] = [-0.1, 0.0, 0.755];
/// Physics steps per control step: 100 Hz / 20 Hz (docs/tasks/transport-box.md).
pub const SUBSTEPS: usize = 5;
/// Physics step, s (docs/tasks/transport-box.md).
pub const DT: f32 = 0.01;
/// Finger and palm material friction (docs/tasks/transport-box.md).
pub const HAND_FRICTION: f32 = 2.0;
/// Every other material: box, tables, ground, other links (docs/tasks/common.md; docs/tasks/transport-box.md).
pub const DEFAULT_FRICTION: f32 = 0.3;
/// Each table is a box of these half extents (docs/tasks/transport-box.md) ...
pub const TABLE_HALF_EXTENTS: [f32; 3] = [0.829_028_6, 0.414_514_3, 0.315_306_14];
/// ... standing on the ground, so its top is at z = 0.630612274.
pub const TABLE_TOP: f32 = 2.0 * TABLE_HALF_EXTENTS[2];
/// Centre xy of `table-1`, the destination (+y) ...
pub const DESTINATION_TABLE_XY: [f32; 2] = [0.0, 0.66];
/// ... and of `table-2`, where the box starts (−y).
pub const START_TABLE_XY: [f32; 2] = [0.0, -0.66];
/// Box half extents, m (docs/tasks/transport-box.md).
pub const BOX_HALF_EXTENTS: [f32; 3] = [0.18, 0.12, 0.12];
/// Box density, kg/m³: 0.36 × 0.24 × 0.24 m³ × 200 = 4.1472 kg (docs/tasks/transport-box.md).
pub const BOX_DENSITY: f32 = 200.0;
/// Box x ~ U(−0.05, 0.2) − 0.1 (docs/tasks/transport-box.md; the code, not the docstring).
pub const BOX_X_RANGE: [f32; 2] = [-0.15, 0.10];
/// Box y ~ U(−0.05, 0.05) − 0.37.
pub const BOX_Y_RANGE: [f32; 2] = [-0.42, -0.32];
/// Box spawn height, m (0.2 mm above where it rests in PhysX).
pub const BOX_SPAWN_Z: f32 = 0.7508;
/// Box yaw ~ U(0, π/6) about z (`random_quaternions(lock_x, lock_y, bounds=(0, π/6))`).
pub const BOX_YAW_RANGE: [f32; 2] = [0.0, std::f32::consts::FRAC_PI_6];
/// The right hand's grasp point in the box frame (docs/tasks/transport-box.md) ...
pub const RIGHT_GRASP_POINT: [f32; 3] = [-0.165, 0.07, 0.05];
/// ... and the left hand's.
pub const LEFT_GRASP_POINT: [f32; 3] = [0.165, 0.07, 0.05];
/// A hand holds the box when the L1 norm of its links' summed contact force exceeds this, N
/// (docs/tasks/transport-box.md; docs/tasks/common.md, "Pitfalls" 4).
pub const GRASP_FORCE: f32 = 10.0;
/// ... and its TCP is below its grasp point + this, m.
pub const GRASP_TCP_Z_MARGIN: f32 = 0.04;
/// The box is "at the correct table" in height when its centre is in this open window, m: ManiSkill's,
/// unchanged, since rapier's box rests inside it with PhysX's margins (docs/tasks/transport-box.md,
/// "The success height").
pub const SUCCESS_BOX_Z: [f32; 2] = [0.750, 0.751];
/// The box is over the destination table when −0.78 < x < 0.78 and 0.3 < y < 1.0 (docs/tasks/transport-box.md).
pub const SUCCESS_BOX_XY: [[f32; 2]; 2] = [[-0.78, 0.78], [0.3, 1.0]];
/// The torso faces the start table when −1.7 < q₀ < −1.4 (docs/tasks/transport-box.md).
pub const FACING_START_TABLE: [f32; 2] = [-1.7, -1.4];
/// The dense reward at success (docs/tasks/transport-box.md) and its normaliser.
pub const MAX_REWARD: f32 = 5.0;
/// The TCP frames in the merged elbow-roll bodies: palm (+0.12 x) then tcp (+0.07 x, ∓0.035 y)
/// (docs/tasks/transport-box.md, "Robot model"): left ...
pub const LEFT_TCP_IN_ELBOW_ROLL: [f32; 3] = [0.19, -0.035, 0.0];
/// ... and right.
pub const RIGHT_TCP_IN_ELBOW_ROLL: [f32; 3] = [0.19, 0.035, 0.0];

/// Joint model, chosen by measurement: multibody (docs/tasks/transport-box.md, "Joint model and solver").
pub const JOINT_MODEL: JointModel = JointModel::Multibody;

/// The world's physics settings: one TGS substep per 10 ms step with 64 PGS passes, chosen by measurement
/// (docs/tasks/transport-box.md, "Joint model and solver").
pub const SOLVER: WorldSettings = WorldSettings {
    dt: DT,
    solver_iterations: 1,
    internal_pgs_iterations: 64,
    stabilization_iterations: 1,
    ground_friction: DEFAULT_FRICTION,
    max_corrective_velocity: crate::world::RAPIER_MAX_CORRECTIVE_VELOCITY,
};

/// ManiSkill's self-collision groups (`g1_upper_body.py` `_after_init`, docs/tasks/transport-box.md): links that share
/// a group never collide. The left (right) hand group holds fingers one, three–six, the palm and the
/// elbow-roll link (merged into one body in our URDF); the `two` links are left out on purpose. The
/// torso group holds the torso and both shoulder-roll links.
pub const SELF_COLLISION_GROUPS: [&[&str]; 3] = [
    &["left_one_link", "left_three_link", "left_four_link", "left_five_link", "left_six_link", "left_elbow_roll_link"],
    &[
        "right_one_link",
        "right_three_link",
        "right_four_link",
        "right_five_link",
        "right_six_link",
        "right_elbow_roll_link",
    ],
    &["torso_link", "left_shoulder_roll_link", "right_shoulder_roll_link"],
];

/// The colliders whose contact force with the box makes a hand's grasp force: five, three and the
/// palm (docs/tasks/transport-box.md), left then right.
pub const GRASP_COLLIDERS: [[&str; 3]; 2] =
    [["left_five", "left_three", "left_palm"], ["right_five", "right_three", "right_palm"]];

const HAND_FRICTION_COLLIDERS: [&str; 14] = [
    "left_one",
    "left_two",
    "left_three",
    "left_four",
    "left_five",
    "left_six",
    "left_palm",
    "right_one",
    "right_two",
    "right_three",
    "right_four",
    "right_five",
    "right_six",
    "right_palm",
];

/// How to start an episode other than from the reset pose with a random box (tests, diagnostics). The
/// random draws still happen, so the rng advances alike.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ResetOptions {
    /// Use these joint positions (action order) instead of the reset pose.
    pub qpos: Option<[f32; ACT_DIM]>,
    /// Put the box here instead of the drawn pose.
    pub box_pose: Option<Pose>,
}

/// What the staged reward and success are computed from (docs/tasks/transport-box.md), for the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardTerms {
    /// Torso yaw q₀, rad.
    pub torso_yaw: f32,
    /// Left shoulder roll q₃, rad.
    pub left_shoulder_roll: f32,
    /// Right shoulder roll q₄, rad.
    pub right_shoulder_roll: f32,
    /// ‖right TCP − right grasp point‖, m.
    pub right_grasp_distance: f32,
    /// ‖left TCP − left grasp point‖, m.
    pub left_grasp_distance: f32,
    /// Both hands hold the box (forces > 10 N, TCPs below their grasp points + 0.04).
    pub grasped: bool,
    /// Box centre over the destination table's region.
    pub at_table_xy: bool,
    /// Box centre in the resting-height window.
    pub at_table_z: bool,
}

impl RewardTerms {
    /// −1.7 < q₀ < −1.4.
    pub fn facing_start_table(&self) -> bool {
        FACING_START_TABLE[0] < self.torso_yaw && self.torso_yaw < FACING_START_TABLE[1]
    }

    /// Not grasped, on the destination table in xy and resting in z (docs/tasks/transport-box.md).
    pub fn success(&self) -> bool {
        !self.grasped && self.at_table_xy && self.at_table_z
    }

    /// ManiSkill's staged dense reward, later stages overwriting earlier ones (docs/tasks/transport-box.md):
    /// turn to −1.4; facing: arms down and TCPs to the grasp points; grasped: turn to +1.4; over the
    /// destination: open the arms; success: 5.
    pub fn dense(&self) -> f32 {
        let q0 = self.torso_yaw;
        let (q3, q4) = (self.left_shoulder_roll, self.right_shoulder_roll);
        let mut r = 1.0 - tanh((q0 + 1.4).abs());
        if self.facing_start_table() {
            r = 1.0
                + (1.0 - tanh(q3.abs())) / 4.0
                + (1.0 - tanh(q4.abs())) / 4.0
                + (1.0 - tanh(3.0 * self.right_grasp_distance)) / 4.0
                + (1.0 - tanh(3.0 * self.left_grasp_distance)) / 4.0;
        }
        if self.grasped {
            r = 2.0 + 1.0 - tanh((q0 - 1.4).abs() / 5.0);
        }
        if self.at_table_xy {
            r = 3.0 + (1.0 - tanh((q3 - 1.25).abs())) / 2.0 + (1.0 - tanh((q4 + 1.25).abs())) / 2.0;
        }
        if self.success() {
            r = MAX_REWARD;
        }
        r
    }

    /// `normalized_dense` = dense / 5, the reward the paper trains on.
    pub fn normalized(&self) -> f32 {
        self.dense() / MAX_REWARD
    }
}

/// Whether a box centre is over the destination table's region and in the resting-height window.
pub fn box_at_destination(p: [f32; 3]) -> (bool, bool) {
    let [[x0, x1], [y0, y1]] = SUCCESS_BOX_XY;
    let xy = x0 < p[0] && p[0] < x1 && y0 < p[1] && p[1] < y1;
    let z = SUCCESS_BOX_Z[0] < p[2] && p[2] < SUCCESS_BOX_Z[1];
    (xy, z)
}

/// A hand's grasp force: the L1 norm of the vector sum of its links' contact forces with the box.
pub fn grasp_force(forces: &[Vector]) -> f32 {
    let f: Vector = forces.iter().copied().sum();
    f.x.abs() + f.y.abs() + f.z.abs()
}

/// The task's world, robot and episode state.
pub struct TransportBox {
    /// World and robot, the reset pose with the box on the start table restored by every reset, the
    /// episode's buffers.
    core: JointDriven<ACT_DIM, OBS_DIM>,
    elbow_rolls: [RigidBodyHandle; 2],
    box_body: RigidBodyHandle,
    box_collider: ColliderHandle,
    tables: [ColliderHandle; 2],
    grasp_colliders: [[ColliderHandle; 3]; 2],
    terms: RewardTerms,
    hand_forces: [f32; 2],
}

impl TransportBox {
    /// The task on the embedded URDF, with its joint model and physics ([`Self::setup`]).
    pub fn new(max_episode_steps: u32) -> Result<Self, SimError> {
        Self::build(Self::setup(), max_episode_steps)
    }

    /// The embedded URDF, the chosen joint model ([`JOINT_MODEL`]) and the task's physics ([`SOLVER`]).
    pub fn setup() -> Setup<'static> {
        Setup { urdf: URDF, source: Path::new(URDF_PATH), joint_model: JOINT_MODEL, physics: SOLVER }
    }

    /// The task on another G1-like URDF (same joint, link and collider names), joint model or physics (for comparisons).
    pub fn build(setup: Setup<'_>, max_episode_steps: u32) -> Result<Self, SimError> {
        let Setup { urdf, source, joint_model, physics } = setup;
        let mut world = World::new(&physics);
        let half = Vector::from(TABLE_HALF_EXTENTS);
        let table_at = |xy: [f32; 2]| Pose::from_translation(Vector::new(xy[0], xy[1], half.z));
        let destination = world.add_fixed_box(half, table_at(DESTINATION_TABLE_XY), DEFAULT_FRICTION);
        let start = world.add_fixed_box(half, table_at(START_TABLE_XY), DEFAULT_FRICTION);
        let spawn = Pose::from_translation(Vector::new(
            0.5 * (BOX_X_RANGE[0] + BOX_X_RANGE[1]),
            0.5 * (BOX_Y_RANGE[0] + BOX_Y_RANGE[1]),
            BOX_SPAWN_Z,
        ));
        let (box_body, box_collider) =
            world.add_dynamic_box(BOX_HALF_EXTENTS.into(), BOX_DENSITY, spawn, DEFAULT_FRICTION);
        let friction: Vec<(&str, f32)> = HAND_FRICTION_COLLIDERS.iter().map(|&n| (n, HAND_FRICTION)).collect();
        let spec = RobotSpec {
            urdf,
            source,
            actuated: &JOINT_NAMES,
            joint_model,
            root_pose: pelvis_pose(),
            fixed_root: true,
            default_friction: DEFAULT_FRICTION,
            friction_by_collider: &friction,
        };
        let robot = Robot::insert(&mut world, &spec)?;
        let mut disabled = Vec::new();
        for group in SELF_COLLISION_GROUPS {
            for (i, a) in group.iter().enumerate() {
                disabled.extend(group[i + 1..].iter().map(|b| (*a, *b)));
            }
        }
        robot.enable_self_collisions(&mut world, &disabled)?;
        let missing = |element: String, what: &str| SimError::Robot {
            path: source.to_path_buf(),
            element,
            message: format!("missing (the task {what})"),
        };
        let link_body = |name: &str| {
            robot.link(name).map(|l| l.body).ok_or_else(|| missing(format!("link \"{name}\""), "carries a TCP on it"))
        };
        let elbow_rolls = [link_body("left_elbow_roll_link")?, link_body("right_elbow_roll_link")?];
        let mut grasp_colliders = [[ColliderHandle::invalid(); 3]; 2];
        for (hand, names) in grasp_colliders.iter_mut().zip(GRASP_COLLIDERS) {
            for (c, name) in hand.iter_mut().zip(names) {
                *c = robot
                    .collider(name)
                    .ok_or_else(|| missing(format!("collision \"{name}\""), "reads its contacts"))?;
            }
        }
        let core =
            JointDriven::new(world, robot, pelvis_pose(), REST_QPOS, DRIVE_GAINS, ACT_DIM, SUBSTEPS, max_episode_steps);
        let mut task = Self {
            core,
            elbow_rolls,
            box_body,
            box_collider,
            tables: [destination, start],
            grasp_colliders,
            terms: RewardTerms::default(),
            hand_forces: [0.0; 2],
        };
        task.apply_world_effects();
        task.observe();
        Ok(task)
    }

    fn apply_world_effects(&mut self) {
        self.core.scale_gains(DRIVE_GAINS, |joint| joint);
    }

    /// [`Task::reset`] with overrides.
    pub fn reset_with(&mut self, rng: &mut StreamRng, options: &ResetOptions) -> &[f32] {
        self.core.restore_keyframe();
        self.apply_world_effects();
        let draw = |rng: &mut StreamRng, [lo, hi]: [f32; 2]| lo + (hi - lo) * rng.random::<f32>();
        let x = draw(rng, BOX_X_RANGE);
        let y = draw(rng, BOX_Y_RANGE);
        let yaw = draw(rng, BOX_YAW_RANGE);
        let box_pose = options
            .box_pose
            .unwrap_or(Pose::from_parts(Vector::new(x, y, BOX_SPAWN_Z), Rotation::from_rotation_z(yaw)));
        let qpos = options.qpos.unwrap_or(REST_QPOS);
        self.core.robot.place(&mut self.core.world, pelvis_pose(), &qpos);
        // ManiSkill's controller reset: targets = the current qpos (docs/tasks/common.md).
        self.core.targets = qpos;
        self.core.robot.set_drive_targets(&mut self.core.world, &self.core.targets, &self.core.gains);
        self.core.world.place_body_at_rest(self.box_body, box_pose);
        self.core.begin_episode();
        self.observe();
        &self.core.obs
    }

    /// Target = current q + 0.2·a (torso, arms) or + 0.5·a (hands) (the action already through the
    /// scenario, clipped again here).
    fn set_targets(&mut self, action: &[f32]) {
        let c = &mut self.core;
        for (i, ((t, &q), &a)) in c.targets.iter_mut().zip(&c.q).zip(action).enumerate() {
            let scale = if i < BODY_DOF { BODY_ACTION_SCALE } else { HAND_ACTION_SCALE };
            *t = q + scale * clip_action(a);
        }
    }

    /// Read the state; compute grasp, success, the reward terms and the observation.
    fn observe(&mut self) {
        self.core.read_joints();
        let [left_tcp, right_tcp] = self.tcp_poses();
        let box_rb = &self.core.world.state.bodies[self.box_body];
        let box_pose = *box_rb.position();
        let (box_v, box_w) = (box_rb.linvel(), box_rb.angvel());
        let b = box_pose.translation;
        let right_grasp = box_pose * Vector::from(RIGHT_GRASP_POINT);
        let left_grasp = box_pose * Vector::from(LEFT_GRASP_POINT);
        for (f, hand) in self.hand_forces.iter_mut().zip(&self.grasp_colliders) {
            let forces = hand.map(|c| self.core.world.pair_contact_force(c, self.box_collider));
            *f = grasp_force(&forces);
        }
        let grasped = self.hand_forces.iter().all(|&f| f > GRASP_FORCE)
            && right_tcp.translation.z < right_grasp.z + GRASP_TCP_Z_MARGIN
            && left_tcp.translation.z < left_grasp.z + GRASP_TCP_Z_MARGIN;

        let o = &mut self.core.obs;
        o[0..25].copy_from_slice(&self.core.q);
        o[25..50].copy_from_slice(&self.core.qd);
        o[50..57].copy_from_slice(&pose_to_obs(&right_tcp));
        o[57..64].copy_from_slice(&pose_to_obs(&left_tcp));
        o[64..71].copy_from_slice(&pose_to_obs(&box_pose));
        o[71..74].copy_from_slice(&(b - right_tcp.translation).to_array());
        o[74..77].copy_from_slice(&(b - left_tcp.translation).to_array());

        let fast = self.core.qd.iter().any(|v| v.abs() > MANIPULATION_DIVERGED_SPEED)
            || box_v.length() > MANIPULATION_DIVERGED_SPEED
            || box_w.length() > MANIPULATION_DIVERGED_SPEED;
        self.core.diverged |= self.core.world.diverged() || fast || !o.iter().all(|x| x.is_finite());
        if self.core.diverged {
            sanitize_obs(o, MANIPULATION_DIVERGED_SPEED);
            self.terms = RewardTerms::default();
            return;
        }
        let (at_table_xy, at_table_z) = box_at_destination(b.into());
        self.terms = RewardTerms {
            torso_yaw: self.core.q[0],
            left_shoulder_roll: self.core.q[3],
            right_shoulder_roll: self.core.q[4],
            right_grasp_distance: (right_tcp.translation - right_grasp).length(),
            left_grasp_distance: (left_tcp.translation - left_grasp).length(),
            grasped,
            at_table_xy,
            at_table_z,
        };
    }

    /// The left and right TCP (`left_tcp_link`, `right_tcp_link`) poses, world.
    pub fn tcp_poses(&self) -> [Pose; 2] {
        let body = |i: usize| *self.core.world.state.bodies[self.elbow_rolls[i]].position();
        [body(0) * left_tcp_in_elbow_roll(), body(1) * right_tcp_in_elbow_roll()]
    }

    /// The world, the robot, its drives and the episode's joint buffers and clock.
    pub fn core(&self) -> &JointDriven<ACT_DIM, OBS_DIM> {
        &self.core
    }

    /// The reward terms of the last step (or of the reset state).
    pub fn reward_terms(&self) -> RewardTerms {
        self.terms
    }

    /// The left and right hands' grasp forces in the last physics step (L1 norm of the summed five,
    /// three and palm contact forces with the box), N.
    pub fn hand_forces(&self) -> [f32; 2] {
        self.hand_forces
    }

    /// The box's pose, world.
    pub fn box_pose(&self) -> Pose {
        *self.core.world.state.bodies[self.box_body].position()
    }

    /// The box's mass, kg.
    pub fn box_mass(&self) -> f32 {
        self.core.world.state.bodies[self.box_body].mass()
    }

    /// Contact force on the box from the destination and the start table in the last physics step, N.
    pub fn table_box_forces(&self) -> [Vector; 2] {
        self.tables.map(|t| self.core.world.pair_contact_force(self.box_collider, t))
    }

    /// The box's collider.
    pub fn box_collider(&self) -> ColliderHandle {
        self.box_collider
    }
}

/// The pelvis pose: (−0.1, 0, 0.755), identity rotation (docs/tasks/transport-box.md).
pub fn pelvis_pose() -> Pose {
    Pose::from_translation(PELVIS_POSITION.into())
}

/// `left_tcp_link` in the left elbow-roll body.
pub fn left_tcp_in_elbow_roll() -> Pose {
    Pose::from_translation(LEFT_TCP_IN_ELBOW_ROLL.into())
}

/// `right_tcp_link` in the right elbow-roll body.
pub fn right_tcp_in_elbow_roll() -> Pose {
    Pose::from_translation(RIGHT_TCP_IN_ELBOW_ROLL.into())
}

/// The left and right TCP poses for joint positions `q` (action order), by forward kinematics on
/// `robot`'s joint frames (no world needed).
pub fn tcp_poses_at(robot: &Robot, q: &[f32]) -> [Pose; 2] {
    let poses = robot.link_poses(pelvis_pose(), q);
    let at = |name: &str| poses[robot.links().iter().position(|l| l.name == name).expect("elbow-roll link")];
    [at("left_elbow_roll_link") * left_tcp_in_elbow_roll(), at("right_elbow_roll_link") * right_tcp_in_elbow_roll()]
}

/// Everything of a [`TransportBox`] that changes while it runs; the rest is rebuilt from the config (resume
/// checkpoints, `common::resume`).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct TransportBoxState {
    /// rapier's state, the joint and observation buffers and the episode's clock.
    pub episode: EpisodeState,
    /// Reward terms of the last step.
    pub terms: RewardTerms,
    /// Contact forces on the hands in the last step.
    pub hand_forces: [f32; 2],
}

impl Task for TransportBox {
    fn name(&self) -> TaskName {
        TaskName::TransportBox
    }

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn supported_perturbations(&self) -> &'static [&'static str] {
        &["action-mask", "action-scale", "motor-strength"]
    }

    /// Motor strength, at once.
    fn set_effects(&mut self, effects: &Effects) {
        self.core.effects.clone_from(effects);
        self.apply_world_effects();
    }

    /// The reset pose without noise, the box at x ~ U(−0.15, 0.10), y ~ U(−0.42, −0.32), z = 0.7508,
    /// yaw ~ U(0, π/6), drawn in that order.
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
        let success = !diverged && self.terms.success();
        self.core.outcome(if diverged { 0.0 } else { self.terms.normalized() }, success, diverged)
    }

    fn hold_targets(&mut self) {
        self.core.simulate();
        self.observe();
    }

    /// The 77 observations, in the order of docs/tasks/transport-box.md.
    fn obs(&self) -> &[f32] {
        &self.core.obs
    }

    /// The action that drives every joint back to the reset pose: (q_rest − q)/scale, clipped.
    fn hold_action(&self) -> Vec<f32> {
        let mut q = [0.0; ACT_DIM];
        self.core.robot.joint_positions(&self.core.world, &mut q);
        (0..ACT_DIM)
            .map(|i| {
                let scale = if i < BODY_DOF { BODY_ACTION_SCALE } else { HAND_ACTION_SCALE };
                ((REST_QPOS[i] - q[i]) / scale).clamp(-1.0, 1.0)
            })
            .collect()
    }

    /// Pelvis position.
    fn base_position(&self) -> [f32; 3] {
        self.core.world.state.bodies[self.core.robot.root().body].translation().into()
    }

    /// Joint positions (action order), rad.
    fn joint_positions(&self) -> Vec<f32> {
        self.core.q.to_vec()
    }

    fn state(&self) -> TaskState {
        TaskState::encode(
            TaskName::TransportBox,
            &TransportBoxState { episode: self.core.save(), terms: self.terms, hand_forces: self.hand_forces },
        )
    }

    fn restore_state(&mut self, saved: &TaskState) -> Result<(), SimError> {
        let s: TransportBoxState = saved.decode(TaskName::TransportBox)?;
        self.core.restore("transport-box", &s.episode)?;
        self.terms = s.terms;
        self.hand_forces = s.hand_forces;
        Ok(())
    }
}
