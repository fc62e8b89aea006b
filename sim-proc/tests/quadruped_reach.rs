//! `quadruped-reach` on real rapier physics: standing, sagging, falling, reaching, reward, seeding.

mod support;

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use nn::rng::{Role, rng_for};
use rand::RngExt;
use std::path::Path;

use rapier3d::prelude::*;
use sim_proc::robot::JointModel;
use sim_proc::tasks::quadruped_reach::{
    ACT_DIM, BASE_LINK_MASS, GOAL_X, GOAL_Y, OBS_DIM, QuadrupedReach, RewardTerms, STANDING_QPOS,
};
use sim_proc::{Env, ResetOptions, SimError};
use sim_proc::{Setup, Task};

fn task() -> TaskConfig {
    TaskConfig { max_episode_steps: None, ..TaskConfig::named(TaskName::QuadrupedReach) }
}

fn env() -> Env {
    Env::new(&task(), &ScenarioConfig::default()).expect("quadruped world")
}

fn quad(env: &Env) -> &QuadrupedReach {
    env.quadruped().expect("quadruped task")
}

/// Hold the keyframe for a whole episode: the base stays up, nothing touches it, the episode ends by
/// truncation at exactly 200 steps. Fails if gravity, drives or joint creep let the robot sink or tip.
fn holds_standing(model: JointModel) {
    let mut env = Env::with_joint_model(&task(), &ScenarioConfig::default(), model).unwrap();
    let mut rng = rng_for(0, Role::Sim, 0);
    env.reset(&mut rng);
    let (mut zmin, mut tilt) = (f32::MAX, 0.0f32);
    for i in 1..=200 {
        let a = env.hold_action();
        let o = env.step(&a);
        let q = quad(&env);
        let [roll, pitch, _] = q.base_roll_pitch_yaw();
        zmin = zmin.min(q.base_position()[2]);
        tilt = tilt.max(roll.abs()).max(pitch.abs());
        assert!(!o.fail && !o.success, "{model:?} step {i}: {o:?}");
        assert_eq!(o.truncated, i == 200, "{model:?} step {i}: truncation only at the limit");
        assert!(q.base_position()[2] > 0.4, "{model:?} step {i}: base sank to {:?}", q.base_position());
    }
    assert!(tilt < 0.1, "{model:?}: base tilted {tilt} rad");
    // Joint creep: rapier's default solver settings let impulse joints drift 0.094 rad (and the base
    // yaw 0.09 rad) in these 10 s; the task's settings keep both small.
    let q = quad(&env);
    let creep = q.joint_positions().iter().zip(STANDING_QPOS).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(creep < 0.06, "{model:?}: joints {creep} rad from the keyframe");
    assert!(q.base_roll_pitch_yaw()[2].abs() < 0.02, "{model:?}: yaw drifted {:?}", q.base_roll_pitch_yaw());
    println!("{model:?}: min base z {zmin:.4}, max |roll|,|pitch| {tilt:.4}, final q {:?}", env.joint_positions());
}

#[test]
fn hold_policy_keeps_standing_impulse_joints() {
    holds_standing(JointModel::Impulse);
}

#[test]
fn hold_policy_keeps_standing_multibody() {
    holds_standing(JointModel::Multibody);
}

/// Zero actions mean "hold wherever you are now", so the robot sags: ManiSkill's base sinks to
/// z ≈ 0.432 in 60 steps with the knees at their ±1.30 limits (docs/tasks/quadruped-reach.md).
#[test]
fn zero_actions_sag_to_the_knee_limits() {
    let mut env = env();
    env.reset(&mut rng_for(0, Role::Sim, 0));
    for _ in 0..60 {
        let o = env.step(&[0.0; ACT_DIM]);
        assert!(!o.fail, "sagging must not put the base on the ground");
        assert!(env.obs().iter().all(|x| x.is_finite()));
    }
    let z = env.base_position()[2];
    assert!((0.41..0.46).contains(&z), "base at {z}, ManiSkill 0.432");
    let q = env.joint_positions();
    for (i, limit) in [(8, -1.3), (9, -1.3), (10, 1.3), (11, 1.3)] {
        assert!((q[i] - limit).abs() < 0.02, "knee {i} at {}, expected its limit {limit}", q[i]);
    }
    println!("zero actions, 60 steps: base z {z:.4}, knees {:?}", &q[8..12]);
}

/// Only the base link's 6.222 kg feel gravity (docs/tasks/common.md, "Pitfalls" 1), so standing still the four
/// feet carry 61 N, not the robot's 52 kg × g.
#[test]
fn feet_carry_only_the_base_link_weight() {
    let mut env = env();
    env.reset(&mut rng_for(0, Role::Sim, 0));
    for _ in 0..40 {
        let a = env.hold_action();
        env.step(&a);
    }
    let total: f32 = quad(&env).foot_contact_forces().iter().sum();
    let weight = BASE_LINK_MASS * 9.81;
    assert!((total - weight).abs() < 0.1 * weight, "feet carry {total} N, base link weighs {weight} N");
}

/// On its side, the base lands on the ground: fail within 20 steps (base net contact force > 1 N).
#[test]
fn tipped_over_robot_fails_within_20_steps() {
    let mut env = env();
    let mut rng = rng_for(0, Role::Sim, 0);
    for roll in [std::f32::consts::FRAC_PI_2, -std::f32::consts::FRAC_PI_2, std::f32::consts::PI] {
        let pose = Pose::from_parts(Vector::new(0.0, 0.0, 0.35), Rotation::from_axis_angle(Vector::X, roll));
        env.reset_with(&mut rng, &ResetOptions { base_pose: Some(pose), goal: None });
        assert_eq!(env.obs()[30], 0.0);
        let step = (1..=20).find(|_| {
            let a = env.hold_action();
            let o = env.step(&a);
            assert!(!o.fail || (o.terminated && !o.success), "a fail terminates and is no success: {o:?}");
            o.fail
        });
        assert!(step.is_some(), "roll {roll}: no fail in 20 steps, base {:?}", env.base_position());
        assert!(quad(&env).base_contact_force() > 1.0);
    }
}

/// With the base within 0.35 m of the goal the episode succeeds (and terminates); at 0.5 m it does not.
#[test]
fn base_near_goal_succeeds() {
    let mut env = env();
    let mut rng = rng_for(3, Role::Sim, 0);
    env.reset(&mut rng);
    let g = quad(&env).goal();
    let near = Pose::from_translation(Vector::new(g[0] - 0.25, g[1], 0.545));
    env.reset_with(&mut rng, &ResetOptions { base_pose: Some(near), goal: Some(g) });
    assert_eq!(env.obs()[30], 1.0, "reached_goal in the reset observation");
    let a = env.hold_action();
    let o = env.step(&a);
    assert!(o.success && o.terminated && !o.fail, "{o:?}");
    assert_eq!(env.obs()[30], 1.0);

    let far = Pose::from_translation(Vector::new(g[0] - 0.5, g[1], 0.545));
    env.reset_with(&mut rng, &ResetOptions { base_pose: Some(far), goal: Some(g) });
    let a = env.hold_action();
    let o = env.step(&a);
    assert!(!o.success && !o.terminated, "{o:?}");
    assert_eq!(env.obs()[30], 0.0);
}

/// Observation layout (docs/tasks/quadruped-reach.md) and the goal distribution (docs/tasks/quadruped-reach.md).
#[test]
fn observation_layout_and_goal_distribution() {
    let mut env = env();
    assert_eq!((env.obs_dim(), env.act_dim()), (OBS_DIM, ACT_DIM));
    let mut rng = rng_for(5, Role::Sim, 0);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let o = env.reset(&mut rng).to_vec();
        assert_eq!(o.len(), 35);
        for (a, b) in o[0..12].iter().zip(STANDING_QPOS) {
            assert!((a - b).abs() < 1e-5, "qpos at reset {:?}", &o[0..12]);
        }
        assert!(o[12..30].iter().all(|v| v.abs() < 1e-6), "velocities at reset {:?}", &o[12..30]);
        let g = quad(&env).goal();
        assert_eq!(&o[31..33], &g);
        assert!((GOAL_X[0]..GOAL_X[1]).contains(&g[0]) && (GOAL_Y[0]..GOAL_Y[1]).contains(&g[1]), "{g:?}");
        let p = env.base_position();
        assert_eq!(&o[33..35], &[g[0] - p[0], g[1] - p[1]]);
        xs.push(g[0]);
        ys.push(g[1]);
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!((mean(&xs) - 2.5).abs() < 0.1 && mean(&ys).abs() < 0.2, "goal means {} {}", mean(&xs), mean(&ys));
    // A step moves the joints and the observation follows them.
    let mut a = [0.0; ACT_DIM];
    a[4] = 1.0;
    env.step(&a);
    assert_eq!(&env.obs()[0..12], &env.joint_positions()[..]);
    assert!(env.obs()[12 + 4] > 0.1, "LF_HFE velocity after a +1 action: {}", env.obs()[16]);
}

/// The formula term by term against hand-computed values (docs/tasks/quadruped-reach.md).
#[test]
fn reward_terms_by_hand() {
    let t = RewardTerms {
        distance: 1.0,
        vel_z: 0.1,
        angvel_xy: [0.2, -0.3],
        knee_contact: true,
        pose_deviation: 0.5,
        fail: false,
    };
    // 1 + 2·(1 − tanh 1) − 2·0.01 − 0.05·(0.04 + 0.09) − 1 − 0.05·0.5
    let by_hand = 1.0 + 2.0 * (1.0 - 0.761_594_2) - 0.02 - 0.0065 - 1.0 - 0.025;
    assert!((t.dense() - by_hand).abs() < 1e-6, "{} vs {by_hand}", t.dense());
    assert!((t.normalized() - by_hand / 3.0).abs() < 1e-6);
    let no_contact = RewardTerms { knee_contact: false, ..t };
    assert!((no_contact.dense() - (by_hand + 1.0)).abs() < 1e-6);
    let at_goal = RewardTerms {
        distance: 0.0,
        vel_z: 0.0,
        angvel_xy: [0.0; 2],
        knee_contact: false,
        pose_deviation: 0.0,
        fail: false,
    };
    assert_eq!(at_goal.dense(), 3.0, "the maximum is 3 (normalised 1)");
    assert_eq!(RewardTerms { fail: true, ..at_goal }.dense(), 0.0, "0 on a fall");
}

/// The env's reward is that formula applied to its own observation, and it rises as the base gets
/// closer to the goal by exactly the reach term.
#[test]
fn reward_follows_the_observation_and_rises_toward_the_goal() {
    let mut env = env();
    let mut rng = rng_for(1, Role::Sim, 0);
    env.reset(&mut rng);
    let mut rewards = Vec::new();
    for x in [0.0f32, 1.0, 2.0] {
        let pose = Pose::from_translation(Vector::new(x, 0.0, 0.545));
        env.reset_with(&mut rng, &ResetOptions { base_pose: Some(pose), goal: Some([3.0, 0.0]) });
        let a = env.hold_action();
        let o = env.step(&a);
        let obs = env.obs();
        let terms = quad(&env).reward_terms();
        let d = (obs[33] * obs[33] + obs[34] * obs[34]).sqrt();
        let dev = obs[0..12].iter().zip(STANDING_QPOS).map(|(q, s)| (q - s) * (q - s)).sum::<f32>().sqrt();
        let recomputed = RewardTerms {
            distance: d,
            vel_z: obs[26],
            angvel_xy: [obs[27], obs[28]],
            knee_contact: terms.knee_contact,
            pose_deviation: dev,
            fail: o.fail,
        };
        assert!((o.reward - recomputed.normalized()).abs() < 1e-5, "{} vs {}", o.reward, recomputed.normalized());
        rewards.push((o.reward, d));
    }
    for w in rewards.windows(2) {
        let ((r_far, d_far), (r_near, d_near)) = (w[0], w[1]);
        assert!(r_near > r_far, "closer must pay more: {rewards:?}");
        let reach_gain = 2.0 / 3.0 * (d_far.tanh() - d_near.tanh());
        assert!((r_near - r_far - reach_gain).abs() < 0.01, "gain {} vs reach term {reach_gain}", r_near - r_far);
    }
}

/// Same seed, same actions: bit-identical trajectories, also for a world with a different history
/// (every reset restores the same physics state).
#[test]
fn same_seed_gives_bit_identical_trajectories() {
    support::assert_reproducible::<ACT_DIM>(env, 450);
}

/// Random, huge and NaN actions never produce a non-finite observation or reward.
#[test]
fn wild_actions_never_emit_nan() {
    let mut env = env();
    let mut rng = rng_for(11, Role::Sim, 0);
    let mut act = rng_for(12, Role::Learner, 0);
    env.reset(&mut rng);
    let mut episodes = 0;
    for i in 0..3000 {
        let mut a: [f32; ACT_DIM] = std::array::from_fn(|_| (act.random::<f32>() * 2.0 - 1.0) * 5.0);
        if i % 97 == 0 {
            a[i % ACT_DIM] = f32::NAN;
        }
        if i % 89 == 0 {
            a[(i + 3) % ACT_DIM] = f32::INFINITY;
        }
        let o = env.step(&a);
        assert!(o.reward.is_finite() && env.obs().iter().all(|x| x.is_finite()), "step {i}: {o:?}");
        assert!(env.applied_action().iter().all(|x| x.abs() <= 1.0));
        if o.terminated || o.truncated {
            episodes += 1;
            env.reset(&mut rng);
        }
    }
    assert!(episodes >= 15, "3000 steps are at least 15 episodes, got {episodes}");
}

/// A malformed URDF names the file and the element; a missing joint and an unsupported joint type are
/// named too.
#[test]
fn robot_errors_name_file_and_element() {
    let bad = r#"<robot name="x"><link name="base"><inertial><mass value="heavy"/></inertial></link></robot>"#;
    let e = QuadrupedReach::build(Setup { urdf: bad, source: Path::new("bad.urdf"), ..QuadrupedReach::setup() }, 200)
        .err()
        .expect("malformed URDF");
    assert!(matches!(e, SimError::Urdf { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("bad.urdf") && msg.contains("link \"base\""), "{msg}");

    let urdf = sim_proc::tasks::quadruped_reach::URDF.replace("\"LF_HAA\"", "\"LF_HIP_JOINT\"");
    let e =
        QuadrupedReach::build(Setup { urdf: &urdf, source: Path::new("renamed.urdf"), ..QuadrupedReach::setup() }, 200)
            .err()
            .expect("missing joint");
    let msg = e.to_string();
    assert!(msg.contains("renamed.urdf") && msg.contains("joint \"LF_HAA\""), "{msg}");

    let urdf = sim_proc::tasks::quadruped_reach::URDF.replacen("type=\"revolute\"", "type=\"floating\"", 1);
    let e = QuadrupedReach::build(
        Setup { urdf: &urdf, source: Path::new("floating.urdf"), ..QuadrupedReach::setup() },
        200,
    )
    .err()
    .expect("unsupported joint type");
    let msg = e.to_string();
    assert!(msg.contains("floating.urdf") && msg.contains("joint \"LF_HAA\"") && msg.contains("Floating"), "{msg}");
}

/// `set_state` (the cross-simulator harness's entry point) reproduces a moving robot: a world set to
/// another's mid-episode state (poses, base-link velocities, joint velocities) takes the next steps as
/// that world does, up to the contact and joint warm-start impulses a state copy cannot carry.
#[test]
fn set_state_reproduces_a_moving_robot() {
    use sim_proc::tasks::quadruped_reach::RobotState;
    for model in [JointModel::Impulse, JointModel::Multibody] {
        let mut a = Env::with_joint_model(&task(), &ScenarioConfig::default(), model).unwrap();
        let mut b = Env::with_joint_model(&task(), &ScenarioConfig::default(), model).unwrap();
        let actions = support::random_actions::<ACT_DIM>(&mut rng_for(21, Role::Learner, 0), 33);
        a.reset(&mut rng_for(3, Role::Sim, 0));
        for act in &actions[..30] {
            a.step(act);
        }
        let qa = quad(&a);
        let [w, x, y, z] = qa.base_quaternion();
        let (v, om) = qa.base_velocity();
        let state = RobotState {
            base_pose: Pose::from_parts(Vector::from(qa.base_position()), Rotation::from_xyzw(x, y, z, w)),
            base_linvel: Vector::from(v),
            base_angvel: Vector::from(om),
            qpos: qa.joint_positions().try_into().expect("12 joints"),
            qvel: qa.core().qd,
        };
        let goal = qa.goal();
        b.reset(&mut rng_for(4, Role::Sim, 0));
        b.quadruped_mut().expect("quadruped task").set_state(&state, goal);
        // Forward kinematics re-places the links exactly on their joints; the copied robot's impulse joints
        // held them to within float rounding.
        let obs_err = a.obs()[..30].iter().zip(&b.obs()[..30]).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max);
        assert!(obs_err < 1e-4, "{model:?}: observation of the copied state off by {obs_err}");
        for act in &actions[30..] {
            a.step(act);
            b.step(act);
        }
        let err = a.joint_positions().iter().zip(b.joint_positions()).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max);
        assert!(err < 0.03, "{model:?}: joints {err} rad apart after 3 steps from the copied state");
    }
}
