//! `transport-box` on real rapier physics: the G1's kinematics and masses against ManiSkill's
//! (docs/tasks/transport-box.md), observation and action layout, reset distributions, the staged reward and success by
//! hand, resting heights, a scripted grasp–turn–place that succeeds, self-collision groups, determinism and blow-up
//! handling.

mod support;

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use nn::rng::{Role, rng_for};
use rapier3d::prelude::*;
use sim_proc::Env;
use sim_proc::Task;
use sim_proc::tasks::transport_box::{
    ACT_DIM, BODY_DOF, LEFT_GRASP_POINT, OBS_DIM, REST_QPOS, RIGHT_GRASP_POINT, ResetOptions, RewardTerms,
    SELF_COLLISION_GROUPS, SUCCESS_BOX_Z, TransportBox, box_at_destination, grasp_force, tcp_poses_at,
};

fn task(steps: Option<u32>) -> TaskConfig {
    TaskConfig { max_episode_steps: steps, ..TaskConfig::named(TaskName::TransportBox) }
}

fn env_with(steps: Option<u32>) -> Env {
    Env::new(&task(steps), &ScenarioConfig::default()).expect("transport-box world")
}

fn tb(env: &mut Env) -> &mut TransportBox {
    env.transport_box_mut().expect("transport-box task")
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

fn box_at(x: f32, y: f32, yaw: f32) -> ResetOptions {
    ResetOptions {
        qpos: None,
        box_pose: Some(Pose::from_parts(Vector::new(x, y, 0.7508), Rotation::from_rotation_z(yaw))),
    }
}

/// Observation layout (docs/tasks/transport-box.md) at reset: qpos = the reset pose, zero qvel, the TCPs where
/// ManiSkill verified them ((0.184, ∓0.3245, 0.9436), q = (0.811, ∓0.585, 0, 0); right first), the box
/// pose, and box − TCP for right then left. Fails if a joint frame, a TCP offset or the order is wrong.
#[test]
fn observation_layout_at_reset() {
    let mut env = env_with(None);
    assert_eq!((env.obs_dim(), env.act_dim()), (OBS_DIM, ACT_DIM));
    assert_eq!((OBS_DIM, ACT_DIM), TaskName::TransportBox.dims());
    tb(&mut env).reset_with(&mut rng_for(0, Role::Sim, 0), &box_at(0.02, -0.37, 0.3));
    let o = env.obs().to_vec();
    assert_eq!(o.len(), 77);
    assert!(close(&o[0..25], &REST_QPOS, 1e-6), "qpos {:?}", &o[0..25]);
    assert!(o[25..50].iter().all(|v| v.abs() < 1e-6), "qvel {:?}", &o[25..50]);
    assert!(close(&o[50..57], &[0.184, -0.3245, 0.9436, 0.811, -0.585, 0.0, 0.0], 6e-4), "right TCP {:?}", &o[50..57]);
    assert!(close(&o[57..64], &[0.184, 0.3245, 0.9436, 0.811, 0.585, 0.0, 0.0], 6e-4), "left TCP {:?}", &o[57..64]);
    let (c, s) = ((0.15f32).cos(), (0.15f32).sin());
    assert!(close(&o[64..71], &[0.02, -0.37, 0.7508, c, 0.0, 0.0, s], 1e-6), "box {:?}", &o[64..71]);
    for (i, tcp) in [(71, 50), (74, 57)] {
        let want: Vec<f32> = (0..3).map(|k| o[64 + k] - o[tcp + k]).collect();
        assert!(close(&o[i..i + 3], &want, 1e-6), "box − TCP at {i}: {:?}", &o[i..i + 3]);
    }
    let t = env.transport_box().unwrap();
    let fk = tcp_poses_at(&t.core().robot, &REST_QPOS);
    for (a, b) in fk.iter().zip(t.tcp_poses()) {
        assert!((a.translation - b.translation).length() < 1e-5, "FK and the placed bodies agree");
    }
    assert_eq!(env.base_position(), [-0.1, 0.0, 0.755]);
}

/// Masses against ManiSkill's URDF (docs/tasks/transport-box.md, "Robot model"): the merged torso (+ head, logo)
/// 7.52036 kg, each arm link,
/// the merged elbow-roll + palm 0.50826 kg, the fingers, 14.35 kg moving in all; their centres of mass
/// at q = 0; the box 4.1472 kg. Fails on a wrong inertial or origin.
#[test]
fn masses_and_centres_of_mass_match_appendix_b() {
    let mut env = env_with(None);
    // rapier folds the URDF inertials into the bodies' mass properties at the first step.
    let a = env.hold_action();
    env.step(&a);
    let t = env.transport_box().unwrap();
    let robot = &t.core().robot;
    let poses = robot.link_poses(Pose::IDENTITY, &[0.0; ACT_DIM]);
    let bodies = &t.core().world.state.bodies;
    let mass_com = |name: &str| {
        let i = robot.links().iter().position(|l| l.name == name).unwrap_or_else(|| panic!("link {name}"));
        let mp = bodies[robot.links()[i].body].mass_properties().local_mprops;
        (mp.mass(), poses[i] * mp.local_com)
    };
    let appendix: [(&str, f32, [f32; 3]); 8] = [
        ("torso_link", 7.52036, [0.00188, 0.00229, 0.20875]),
        ("left_shoulder_pitch_link", 0.713, [-0.00393, 0.15052, 0.27399]),
        ("right_shoulder_roll_link", 0.642, [-0.00592, -0.1609, 0.20902]),
        ("left_shoulder_yaw_link", 0.713, [-0.00567, 0.15575, 0.09804]),
        ("right_elbow_pitch_link", 0.601, [0.05846, -0.16495, 0.08491]),
        ("left_elbow_roll_link", 0.50826, [0.22777, 0.16355, 0.08518]),
        ("right_zero_link", 0.05099, [0.23791, -0.1533, 0.08492]),
        ("left_two_link", 0.01386, [0.23608, 0.07642, 0.08474]),
    ];
    for (name, mass, com) in appendix {
        let (m, c) = mass_com(name);
        assert!((m - mass).abs() < 1e-4, "{name}: mass {m} vs {mass}");
        assert!((c - Vector::from(com)).length() < 2e-5, "{name}: COM {c:?} vs {com:?}");
    }
    let moving: f32 = robot.links().iter().filter(|l| l.name != "pelvis").map(|l| mass_com(&l.name).0).sum();
    assert!((moving - 14.351).abs() < 2e-3, "moving mass {moving} (spec: 14.35 kg)");
    assert!((t.box_mass() - 4.1472).abs() < 1e-4, "box mass {}", t.box_mass());
}

/// 400 resets: the robot exactly at the reset pose, the box at x ∈ [−0.15, 0.10], y ∈ [−0.42, −0.32],
/// z = 0.7508, yaw ∈ [0, π/6] about z only, each uniform. Fails if a draw is missing, biased or
/// mis-scaled.
#[test]
fn reset_distributions() {
    let mut env = env_with(None);
    let mut rng = rng_for(5, Role::Sim, 0);
    let n = 400;
    let mut draws = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..n {
        let o = env.reset(&mut rng).to_vec();
        assert_eq!(&o[0..25], &REST_QPOS, "no qpos noise");
        let (x, y, z) = (o[64], o[65], o[66]);
        let (qw, qx, qy, qz) = (o[67], o[68], o[69], o[70]);
        assert!(qx == 0.0 && qy == 0.0 && (z - 0.7508).abs() < 1e-6, "box pose {:?}", &o[64..71]);
        let yaw = 2.0 * qz.atan2(qw);
        draws[0].push(x);
        draws[1].push(y);
        draws[2].push(yaw);
    }
    for (v, [lo, hi]) in draws.iter().zip([[-0.15f32, 0.10], [-0.42, -0.32], [0.0, std::f32::consts::FRAC_PI_6]]) {
        let mean = v.iter().sum::<f32>() / n as f32;
        let (a, b) = v.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        let span = hi - lo;
        assert!(a >= lo - 1e-6 && b <= hi + 1e-6, "draws {a}..{b} outside [{lo}, {hi}]");
        assert!(a < lo + 0.03 * span && b > hi - 0.03 * span, "draws {a}..{b} do not fill [{lo}, {hi}]");
        assert!((mean - (lo + hi) / 2.0).abs() < 0.05 * span, "mean {mean} for [{lo}, {hi}]");
    }
}

/// Action semantics (docs/tasks/transport-box.md): targets = current q + 0.2·clip(a) for the torso and arms
/// (0–10), + 0.5·clip(a) for the hand joints (11–24); zero actions hold the weightless robot still.
#[test]
fn actions_set_delta_targets_with_two_scales() {
    let mut env = env_with(None);
    env.reset(&mut rng_for(0, Role::Sim, 0));
    let a: [f32; ACT_DIM] = std::array::from_fn(|i| ((i as f32) * 0.37).sin() * 1.3);
    let before = env.joint_positions();
    env.step(&a);
    let targets = env.transport_box().unwrap().core().targets;
    for i in 0..ACT_DIM {
        let scale = if i < BODY_DOF { 0.2 } else { 0.5 };
        let want = before[i] + scale * a[i].clamp(-1.0, 1.0);
        assert!((targets[i] - want).abs() < 1e-6, "joint {i}: target {} vs {want}", targets[i]);
    }
    env.reset(&mut rng_for(0, Role::Sim, 0));
    for _ in 0..30 {
        env.step(&[0.0; ACT_DIM]);
    }
    let q = env.joint_positions();
    assert!(close(&q, &REST_QPOS, 2e-3), "no gravity on the robot: zero actions hold it, q {q:?}");
}

/// The staged reward term by term against hand-computed values (docs/tasks/transport-box.md), and the success,
/// grasp-force and destination rules (docs/tasks/transport-box.md).
#[test]
fn staged_reward_and_success_by_hand() {
    let base = RewardTerms {
        torso_yaw: 0.0,
        left_shoulder_roll: 1.25,
        right_shoulder_roll: -1.25,
        right_grasp_distance: 0.5,
        left_grasp_distance: 0.4,
        grasped: false,
        at_table_xy: false,
        at_table_z: false,
    };
    // Stage 1: 1 − tanh(|0 + 1.4|).
    assert!((base.dense() - (1.0 - 0.885_351)).abs() < 1e-5, "{}", base.dense());
    // Stage 2, facing (q0 = −1.5): 1 + (1 − tanh 0.2)/4 + (1 − tanh 0.1)/4 + (1 − tanh 0.3)/4 + (1 − tanh 0.15)/4.
    let facing = RewardTerms {
        torso_yaw: -1.5,
        left_shoulder_roll: 0.2,
        right_shoulder_roll: -0.1,
        right_grasp_distance: 0.1,
        left_grasp_distance: 0.05,
        ..base
    };
    let by_hand = 1.0 + (4.0 - 0.197_375_3 - 0.099_667_99 - 0.291_312_6 - 0.148_885_2) / 4.0;
    assert!(facing.facing_start_table() && (facing.dense() - by_hand).abs() < 1e-5, "{} vs {by_hand}", facing.dense());
    // Stage 3, grasped (q0 = 0.4): 2 + 1 − tanh(|0.4 − 1.4| / 5).
    let grasped = RewardTerms { torso_yaw: 0.4, grasped: true, ..facing };
    assert!((grasped.dense() - (3.0 - 0.197_375_3)).abs() < 1e-5, "{}", grasped.dense());
    // Stage 4, over the destination (still held): 3 + (1 − tanh|0.2 − 1.25|)/2 + (1 − tanh|−0.1 + 1.25|)/2.
    let over = RewardTerms { at_table_xy: true, ..grasped };
    let by_hand = 3.0 + (1.0 - 0.781_806_5) / 2.0 + (1.0 - 0.817_754_3) / 2.0;
    assert!((over.dense() - by_hand).abs() < 1e-5 && !over.success(), "{} vs {by_hand}", over.dense());
    let placed = RewardTerms { grasped: false, at_table_z: true, ..over };
    assert!(placed.success() && placed.dense() == 5.0 && placed.normalized() == 1.0);
    assert!(!RewardTerms { at_table_z: true, ..grasped }.success(), "held boxes are no success");

    assert_eq!(box_at_destination([0.0, 0.5, 0.7505]), (true, true));
    assert_eq!(box_at_destination([0.0, 0.5, SUCCESS_BOX_Z[1] + 1e-4]), (true, false));
    assert_eq!(box_at_destination([0.0, 0.5, SUCCESS_BOX_Z[0] - 1e-4]), (true, false));
    assert_eq!(box_at_destination([0.79, 0.5, 0.7505]), (false, true));
    assert_eq!(box_at_destination([0.0, 0.29, 0.7505]), (false, true));
    assert_eq!(box_at_destination([0.0, -0.5, 0.7505]), (false, true), "the start table is not the destination");
    // L1 norm of the vector sum: opposite pushes cancel.
    let f = grasp_force(&[Vector::new(3.0, -4.0, 1.0), Vector::new(-1.0, 0.0, 2.0), Vector::new(0.0, 1.0, 0.0)]);
    assert!((f - (2.0 + 3.0 + 3.0)).abs() < 1e-6, "{f}");
}

/// Resting heights (docs/tasks/common.md, "Pitfalls" 5): on either table, at yaws up to π/2, the box settles at
/// z ∈ (0.75050, 0.75056), inside ManiSkill's (0.750, 0.751) window with ≥ 0.4 mm to spare, without
/// jitter, and the table carries its weight; on the destination table, untouched, that is a success
/// (which terminates), on the start table it is not.
#[test]
fn box_rests_inside_the_success_window() {
    let mut env = env_with(None);
    let mut rng = rng_for(2, Role::Sim, 0);
    let weight = 4.1472 * 9.81;
    for (x, y, yaw) in [
        (0.0, 0.4, 0.0),
        (0.5, 0.6, 0.3),
        (-0.5, 0.9, 0.52),
        (0.2, 0.35, 1.57),
        (0.0, -0.37, 0.0),
        (-0.15, -0.42, 0.52),
    ] {
        tb(&mut env).reset_with(&mut rng, &box_at(x, y, yaw));
        let mut zs = Vec::new();
        let mut first_success = None;
        for k in 1..=40 {
            let a = env.hold_action();
            let o = env.step(&a);
            assert!(!o.fail);
            if o.success && first_success.is_none() {
                assert!(o.terminated && (o.reward - 1.0).abs() < 1e-6, "{o:?}");
                first_success = Some(k);
            }
            zs.push(env.transport_box().unwrap().box_pose().translation.z);
        }
        let (lo, hi) = zs[10..].iter().fold((1.0f32, 0.0f32), |(a, b), &z| (a.min(z), b.max(z)));
        assert!(lo > 0.7505 && hi < 0.75056 && hi - lo < 1e-5, "box at ({x}, {y}, {yaw}) rests at {lo}..{hi}");
        assert!(lo > SUCCESS_BOX_Z[0] + 4e-4 && hi < SUCCESS_BOX_Z[1] - 4e-4);
        let [dest, start] = env.transport_box().unwrap().table_box_forces();
        let on = if y > 0.0 { dest } else { start };
        assert!((on.z - weight).abs() < 0.03 * weight, "table force {on:?} vs weight {weight}");
        assert_eq!(first_success.is_some(), y > 0.0, "box at ({x}, {y}): success at {first_success:?}");
    }
}

/// Self-collision groups (docs/tasks/transport-box.md): within a hand group (one, three–six, palm + elbow roll) and
/// the torso group (torso, both shoulder rolls) nothing collides; the `two` links still hit the palm
/// and the other fingers; the two hands collide with each other, everything collides with the box;
/// hand–box friction is 1.15, arm–box 0.3 (docs/tasks/transport-box.md).
#[test]
fn self_collision_groups_follow_maniskill() {
    let mut env = env_with(None);
    env.reset(&mut rng_for(0, Role::Sim, 0));
    let t = env.transport_box().unwrap();
    let colliders = &t.core().world.state.colliders;
    let groups = |link: &str| colliders[t.core().robot.link(link).unwrap().colliders[0].1].collision_groups();
    for group in SELF_COLLISION_GROUPS {
        for a in group {
            for b in group {
                assert!(a == b || !groups(a).test(groups(b)), "{a} – {b} share a group");
            }
        }
    }
    for side in ["left", "right"] {
        for other in ["three", "four", "five", "six", "elbow_roll"] {
            let (a, b) = (format!("{side}_two_link"), format!("{side}_{other}_link"));
            assert!(groups(&a).test(groups(&b)), "{a} – {b} collide");
        }
    }
    assert!(groups("left_three_link").test(groups("right_three_link")), "the hands collide with each other");
    assert!(groups("left_elbow_roll_link").test(groups("right_elbow_roll_link")));
    assert!(groups("torso_link").test(groups("left_elbow_pitch_link")), "torso – elbow collide");
    let box_groups = colliders[t.box_collider()].collision_groups();
    assert!(
        &t.core().robot.links().iter().filter(|l| !l.colliders.is_empty()).all(|l| groups(&l.name).test(box_groups))
    );
    let palm = t.core().robot.collider("left_palm").unwrap();
    assert!((t.core().world.pair_friction(palm, t.box_collider()) - 1.15).abs() < 1e-6, "palm–box friction 1.15");
    let arm = t.core().robot.collider("left_elbow_pitch").unwrap();
    assert!((t.core().world.pair_friction(arm, t.box_collider()) - 0.3).abs() < 1e-6, "arm–box friction 0.3");
}

/// A scripted transport: turn to the start table, bring both TCPs (position IK, damped least squares
/// on the robot's own joint frames) outside the box ends, lower them to the grasp points, squeeze 5 cm
/// inward, lift 5 cm, turn to the destination holding the arm pose, lower 5 cm, then open the arms.
struct ScriptedTransporter {
    phase: usize,
    since: usize,
    goals: [Vector; 2],
    hold: [f32; ACT_DIM],
}

impl ScriptedTransporter {
    const SQUEEZE: f32 = 0.05;
    const START: f32 = -std::f32::consts::FRAC_PI_2;
    const DESTINATION: f32 = std::f32::consts::FRAC_PI_2;

    fn new() -> Self {
        Self { phase: 0, since: 0, goals: [Vector::ZERO; 2], hold: REST_QPOS }
    }

    /// Arm joint targets (indices 1–10) that bring the left and right TCPs to `goals`.
    fn ik(task: &TransportBox, q: &[f32; ACT_DIM], goals: [Vector; 2]) -> [f32; ACT_DIM] {
        let mut q = *q;
        for _ in 0..10 {
            let here = tcp_poses_at(&task.core().robot, &q);
            let e: Vec<f64> = (0..2).flat_map(|h| (goals[h] - here[h].translation).to_array().map(f64::from)).collect();
            let columns: Vec<Vec<f64>> = (1..=10)
                .map(|j| {
                    let mut qj = q;
                    qj[j] += 1e-3;
                    let p = tcp_poses_at(&task.core().robot, &qj);
                    (0..2)
                        .flat_map(|h| ((p[h].translation - here[h].translation) / 1e-3).to_array().map(f64::from))
                        .collect()
                })
                .collect();
            let dq = support::dls_step(&columns, &e, 1e-3);
            for (j, d) in (1..=10).zip(dq) {
                q[j] += (d as f32).clamp(-0.1, 0.1);
            }
        }
        q
    }

    fn action(&mut self, task: &TransportBox) -> [f32; ACT_DIM] {
        let q: [f32; ACT_DIM] = task.joint_positions().try_into().expect("25 joints");
        let b = task.box_pose();
        let (lg, rg) = (b * Vector::from(LEFT_GRASP_POINT), b * Vector::from(RIGHT_GRASP_POINT));
        let along = b.rotation * Vector::X;
        let tcp = task.tcp_poses();
        let reached = |g: [Vector; 2], tol: f32| (0..2).all(|h| (tcp[h].translation - g[h]).length() < tol);
        let before = self.phase;
        let mut target: [f32; ACT_DIM];
        match self.phase {
            0 => {
                target = REST_QPOS;
                target[0] = Self::START;
                if (q[0] - Self::START).abs() < 0.02 {
                    self.phase = 1;
                }
            }
            1 | 2 => {
                let lift = if self.phase == 1 { 0.12 } else { 0.0 };
                self.goals = [lg + along * 0.08 + Vector::Z * lift, rg - along * 0.08 + Vector::Z * lift];
                target = Self::ik(task, &q, self.goals);
                target[0] = Self::START;
                if reached(self.goals, if self.phase == 1 { 0.015 } else { 0.01 }) || self.since > 30 {
                    self.phase += 1;
                    if self.phase == 3 {
                        self.goals = [lg - along * Self::SQUEEZE, rg + along * Self::SQUEEZE];
                    }
                }
            }
            3 | 4 => {
                target = Self::ik(task, &q, self.goals);
                target[0] = Self::START;
                if self.since > if self.phase == 3 { 6 } else { 8 } {
                    self.phase += 1;
                    self.goals = self.goals.map(|g| g + Vector::Z * 0.05);
                    self.hold = target;
                }
            }
            5 => {
                target = self.hold;
                target[0] = (q[0] + 0.1).min(Self::DESTINATION);
                if (q[0] - Self::DESTINATION).abs() < 0.03 {
                    self.phase = 6;
                }
            }
            6 => {
                target = Self::ik(
                    task,
                    &q,
                    [lg - along * Self::SQUEEZE - Vector::Z * 0.05, rg + along * Self::SQUEEZE - Vector::Z * 0.05],
                );
                target[0] = Self::DESTINATION;
                if self.since > 6 {
                    self.phase = 7;
                }
            }
            _ => {
                target = REST_QPOS;
                target[0] = Self::DESTINATION;
            }
        }
        self.since = if self.phase == before { self.since + 1 } else { 0 };
        std::array::from_fn(|i| ((target[i] - q[i]) / if i < BODY_DOF { 0.2 } else { 0.5 }).clamp(-1.0, 1.0))
    }
}

/// The scripted transport brings the box to the destination table and lets go (success) in at least
/// 4 of 8 episodes of 200 steps (the SEED runner's length) from the task's own reset distribution; on
/// the way both hands' grasp forces exceed 10 N with the TCPs low enough (grasped), the staged reward
/// reaches stage 3 (≥ 0.4) while the box is held, and the box is lifted clear of the table. Fails if
/// friction, contact forces, the drives, the grasp rule or the height window make the task impossible.
#[test]
fn scripted_transport_reaches_success() {
    let mut env = env_with(Some(200));
    let mut rng = rng_for(0, Role::Sim, 0);
    let (mut successes, mut lengths, mut grasped_episodes) = (0, Vec::new(), 0);
    for _ in 0..8 {
        env.reset(&mut rng);
        let mut script = ScriptedTransporter::new();
        let (mut held, mut max_z) = (false, 0.0f32);
        for k in 1..=200 {
            let a = script.action(env.transport_box().unwrap());
            let o = env.step(&a);
            assert!(!o.fail, "no blow-up while transporting");
            let t = env.transport_box().unwrap();
            if t.reward_terms().grasped {
                held = true;
                assert!(t.hand_forces().iter().all(|&f| f > 10.0));
                assert!(o.reward >= 0.4, "stage 3 or later while grasped: {}", o.reward);
                max_z = max_z.max(t.box_pose().translation.z);
            }
            if o.terminated {
                assert!(o.success && (o.reward - 1.0).abs() < 1e-6, "{o:?}");
                let z = t.box_pose().translation.z;
                assert!(SUCCESS_BOX_Z[0] < z && z < SUCCESS_BOX_Z[1]);
                successes += 1;
                lengths.push(k);
                break;
            }
        }
        if held {
            grasped_episodes += 1;
            assert!(max_z > 0.77, "a held box is lifted off the table (max z {max_z})");
        }
    }
    println!("scripted transport: {successes}/8 successes ({lengths:?}), {grasped_episodes}/8 grasped");
    assert!(successes >= 4, "{successes}/8 scripted transports succeeded");
}

/// Same seed and actions: bit-identical trajectories, also after a different history; another seed
/// differs.
#[test]
fn same_seed_gives_bit_identical_trajectories() {
    support::assert_reproducible::<ACT_DIM>(|| env_with(None), 220);
}

/// Random, huge, NaN and infinite actions never produce a non-finite observation or reward and never
/// blow the world up; episodes truncate at exactly 100 steps.
#[test]
fn wild_actions_never_emit_nan() {
    let episodes = support::play_wild_actions::<ACT_DIM>(&mut env_with(None), 800, 100);
    assert!(episodes >= 8, "800 steps are at least 8 episodes, got {episodes}");
}

/// A world that blew up (a NaN joint position forced in by a reset) is a terminal fail with reward 0
/// and a finite observation; the next reset recovers.
#[test]
fn blow_up_is_a_terminal_fail_with_finite_observations() {
    let mut env = env_with(None);
    let mut rng = rng_for(3, Role::Sim, 0);
    let mut qpos = REST_QPOS;
    qpos[7] = f32::NAN;
    tb(&mut env).reset_with(&mut rng, &ResetOptions { qpos: Some(qpos), box_pose: None });
    let o = env.step(&[0.0; ACT_DIM]);
    assert!(o.fail && o.terminated && !o.success && o.reward == 0.0, "{o:?}");
    assert!(env.obs().iter().all(|x| x.is_finite()), "{:?}", env.obs());
    env.reset(&mut rng);
    let o = env.step(&[0.0; ACT_DIM]);
    assert!(!o.fail && !env.transport_box().unwrap().core().diverged);
}
