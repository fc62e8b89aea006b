//! `push-cube` on real rapier physics: the Panda's kinematics and masses against ManiSkill's (docs/tasks/push-cube.md),
//! observation and action layout, reset distributions, reward and success by hand, resting heights, a scripted
//! push that succeeds, determinism and blow-up handling.

mod support;

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use nn::rng::{Role, rng_for};
use rapier3d::prelude::*;
use sim_proc::Env;
use sim_proc::Task;
use sim_proc::tasks::push_cube::{
    ACT_DIM, ARM_DOF, CUBE_HALF_SIZE, DISABLED_SELF_COLLISIONS, DOF, OBS_DIM, PushCube, QPOS_NOISE_STD, REST_QPOS,
    ResetOptions, RewardTerms, SUCCESS_MAX_CUBE_Z, base_pose, is_success, tcp_pose_at,
};

fn task(steps: Option<u32>) -> TaskConfig {
    TaskConfig { max_episode_steps: steps, ..TaskConfig::named(TaskName::PushCube) }
}

fn env() -> Env {
    Env::new(&task(None), &ScenarioConfig::default()).expect("push-cube world")
}

fn push(env: &mut Env) -> &mut PushCube {
    env.push_cube_mut().expect("push-cube task")
}

/// The keyframe without noise and the cube at (x, y).
fn exact(x: f32, y: f32) -> ResetOptions {
    ResetOptions { qpos: Some(REST_QPOS), cube_position: Some([x, y, CUBE_HALF_SIZE]), goal: None }
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Observation layout (docs/tasks/push-cube.md) at the noise-free keyframe: qpos, zero qvel, the TCP where
/// ManiSkill verified it ((0, 0, 0.1698), pointing down, q = [0, 1, 0, 0]), goal = cube + (0.2, 0) at
/// z = 0.001, cube pose. Fails if a joint frame, the TCP offset, the base pose or the order is wrong.
#[test]
fn observation_layout_at_the_keyframe() {
    let mut env = env();
    assert_eq!((env.obs_dim(), env.act_dim()), (OBS_DIM, ACT_DIM));
    assert_eq!((OBS_DIM, ACT_DIM), TaskName::PushCube.dims());
    push(&mut env).reset_with(&mut rng_for(0, Role::Sim, 0), &exact(0.05, -0.03));
    let o = env.obs().to_vec();
    assert_eq!(o.len(), 35);
    assert!(close(&o[0..9], &REST_QPOS, 1e-6), "qpos {:?}", &o[0..9]);
    assert!(o[9..18].iter().all(|v| v.abs() < 1e-6), "qvel {:?}", &o[9..18]);
    assert!(close(&o[18..21], &[0.0, 0.0, 0.1698], 1e-4), "TCP position {:?}", &o[18..21]);
    assert!(close(&o[21..25], &[0.0, 1.0, 0.0, 0.0], 1e-4), "TCP quaternion (w, x, y, z) {:?}", &o[21..25]);
    assert!(close(&o[25..28], &[0.25, -0.03, 0.001], 1e-6), "goal {:?}", &o[25..28]);
    assert!(close(&o[28..35], &[0.05, -0.03, 0.02, 1.0, 0.0, 0.0, 0.0], 1e-6), "cube {:?}", &o[28..35]);
    let p = push(&mut env);
    let fk = tcp_pose_at(&p.core().robot, &REST_QPOS);
    assert!((fk.translation - p.tcp_pose().translation).length() < 1e-5, "FK and the placed bodies agree");
    assert_eq!(env.base_position(), [-0.615, 0.0, 0.0]);
}

/// Composite masses and centres of mass of the moving links at q = 0 (base at the origin) against
/// Appendix C, the merged
/// link7 + hand inertia in world axes, and the cube's 0.064 kg. Fails on a wrong inertial or origin.
#[test]
fn masses_and_centres_of_mass_match_appendix_c() {
    let mut env = env();
    // rapier folds the URDF inertials into the bodies' mass properties at the first step.
    let a = env.hold_action();
    env.step(&a);
    let p = env.push_cube().unwrap();
    let robot = &p.core().robot;
    let poses = robot.link_poses(Pose::IDENTITY, &[0.0; DOF]);
    let bodies = &p.core().world.state.bodies;
    // panda_link0 (0.62977 kg) is welded to the world: rapier gives fixed bodies no mass.
    let appendix: [(&str, f32, [f32; 3]); 9] = [
        ("panda_link1", 4.97068, [0.00388, 0.00208, 0.28538]),
        ("panda_link2", 0.64693, [-0.00314, 0.00349, 0.36172]),
        ("panda_link3", 3.22860, [0.02752, 0.03925, 0.5825]),
        ("panda_link4", 3.58790, [0.02933, -0.02745, 0.75342]),
        ("panda_link5", 1.22595, [-0.01195, 0.04106, 0.99456]),
        ("panda_link6", 1.66656, [0.06015, 0.01052, 1.01888]),
        ("panda_link7", 1.46552, [0.08976, -0.00139, 0.93384]),
        ("panda_leftfinger", 0.015, [0.088, 0.0, 0.8676]),
        ("panda_rightfinger", 0.015, [0.088, 0.0, 0.8676]),
    ];
    for (name, mass, com) in appendix {
        let i = robot.links().iter().position(|l| l.name == name).unwrap_or_else(|| panic!("link {name}"));
        let mp = bodies[robot.links()[i].body].mass_properties().local_mprops;
        assert!((mp.mass() - mass).abs() < 1e-4, "{name}: mass {} vs {mass}", mp.mass());
        let c = poses[i] * mp.local_com;
        assert!((c - Vector::from(com)).length() < 2e-5, "{name}: COM {c:?} vs {com:?}");
    }
    let i7 = robot.links().iter().position(|l| l.name == "panda_link7").unwrap();
    let mp = bodies[robot.links()[i7].body].mass_properties().local_mprops;
    // I_world[i][j] = Σ_k d_k (R e_k)_i (R e_k)_j with R the principal frame in world axes.
    let frame = poses[i7].rotation * mp.principal_inertia_local_frame;
    let d = mp.principal_inertia();
    let axes = [frame * Vector::X, frame * Vector::Y, frame * Vector::Z];
    let inertia = |i: usize, j: usize| (0..3).map(|k| d[k] * axes[k][i] * axes[k][j]).sum::<f32>();
    let want = [0.016396, 0.013973, 0.006675, -0.000395, 0.00071, -0.001054];
    let got = [inertia(0, 0), inertia(1, 1), inertia(2, 2), inertia(0, 1), inertia(0, 2), inertia(1, 2)];
    assert!(close(&got, &want, 2e-6), "link7 + hand inertia (world axes) {got:?} vs {want:?}");
    assert!((p.cube_mass() - 0.064).abs() < 1e-6, "cube mass {}", p.cube_mass());
}

/// 400 resets: qpos = keyframe + N(0, 0.02²) per arm joint with the fingers at 0.04; cube xy uniform
/// in [−0.1, 0.1]², z = 0.02; goal = cube xy + (0.2, 0). Fails if a draw is missing, biased, mis-scaled
/// or taken from anything but the rng.
#[test]
fn reset_distributions() {
    let mut env = env();
    let mut rng = rng_for(5, Role::Sim, 0);
    let n = 400;
    let (mut sum, mut sq) = ([0.0f64; ARM_DOF], [0.0f64; ARM_DOF]);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let o = env.reset(&mut rng).to_vec();
        for j in 0..ARM_DOF {
            let d = (o[j] - REST_QPOS[j]) as f64;
            sum[j] += d;
            sq[j] += d * d;
        }
        assert_eq!(&o[7..9], &[0.04, 0.04], "fingers reset open");
        let (x, y) = (o[28], o[29]);
        assert!((-0.1..=0.1).contains(&x) && (-0.1..=0.1).contains(&y), "cube at {x}, {y}");
        assert!((o[30] - 0.02).abs() < 1e-6 && close(&o[31..35], &[1.0, 0.0, 0.0, 0.0], 1e-6));
        assert!(close(&o[25..28], &[x + 0.2, y, 0.001], 1e-6), "goal {:?} for cube {x}, {y}", &o[25..28]);
        xs.push(x);
        ys.push(y);
    }
    for j in 0..ARM_DOF {
        let mean = sum[j] / n as f64;
        let std = (sq[j] / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 0.004, "joint {j}: noise mean {mean}");
        assert!((std - QPOS_NOISE_STD as f64).abs() < 0.003, "joint {j}: noise std {std}");
    }
    for v in [&xs, &ys] {
        let mean = v.iter().sum::<f32>() / n as f32;
        let (lo, hi) = v.iter().fold((1.0f32, -1.0f32), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(mean.abs() < 0.01 && lo < -0.095 && hi > 0.095, "cube coordinate mean {mean}, range {lo}..{hi}");
    }
    let first = env.reset(&mut rng_for(6, Role::Sim, 0)).to_vec();
    assert_eq!(first, env.reset(&mut rng_for(6, Role::Sim, 0)).to_vec(), "the same seed draws the same episode");
    assert_ne!(first, env.reset(&mut rng_for(7, Role::Sim, 0)).to_vec());
}

/// Action semantics (docs/tasks/push-cube.md): arm targets = current q + 0.1·clip(a), both finger targets =
/// 0.015 + 0.025·clip(a₇) (absolute, mimic). A zero gripper action half-closes the fingers to 0.015
/// (as ManiSkill verified); −1 closes them onto the 0 limit.
#[test]
fn actions_set_delta_arm_and_absolute_gripper_targets() {
    let mut env = env();
    push(&mut env).reset_with(&mut rng_for(0, Role::Sim, 0), &exact(0.05, 0.0));
    let a = [0.5, -2.0, 0.3, 1.0, -0.7, 0.2, 3.0, 0.4];
    let before = env.joint_positions();
    env.step(&a);
    let targets = env.push_cube().unwrap().core().targets;
    for j in 0..ARM_DOF {
        let want = before[j] + 0.1 * a[j].clamp(-1.0, 1.0);
        assert!((targets[j] - want).abs() < 1e-6, "joint {j}: target {} vs {want}", targets[j]);
    }
    assert!((targets[7] - 0.025).abs() < 1e-6 && targets[7] == targets[8], "gripper targets {:?}", &targets[7..]);

    push(&mut env).reset_with(&mut rng_for(0, Role::Sim, 0), &exact(0.05, 0.0));
    let mut zero = [0.0; ACT_DIM];
    for _ in 0..20 {
        env.step(&zero);
    }
    let q = env.joint_positions();
    assert!(close(&q[7..9], &[0.015, 0.015], 5e-4), "zero action fingers at {:?}", &q[7..9]);
    // No gravity on the arm (balance_passive_force): "hold where you are" really holds.
    assert!(close(&q[..ARM_DOF], &REST_QPOS[..ARM_DOF], 1e-4), "arm drifted to {:?}", &q[..ARM_DOF]);
    zero[7] = -1.0;
    for _ in 0..20 {
        env.step(&zero);
    }
    let q = env.joint_positions();
    assert!(q[7].abs() < 2e-3 && q[8].abs() < 2e-3, "closed fingers at {:?} (limit 0)", &q[7..9]);
}

/// The reward formula term by term against hand-computed values (docs/tasks/push-cube.md), and the success
/// rule's boundaries (docs/tasks/push-cube.md).
#[test]
fn reward_and_success_by_hand() {
    let far = RewardTerms { push_distance: 0.1, goal_distance: 0.2, z_deviation: 0.0, success: false };
    // Not at the push point: reach only, 1 − tanh(0.5).
    assert!((far.dense() - (1.0 - 0.462_117_16)).abs() < 1e-6, "{}", far.dense());
    let near = RewardTerms { push_distance: 0.005, goal_distance: 0.2, z_deviation: 0.002, success: false };
    let (reach, place, z) = (1.0 - 0.024_994_79f32, 1.0 - 0.761_594_2f32, 1.0 - 0.009_999_667f32);
    let by_hand = reach + place + place * z;
    assert!((near.dense() - by_hand).abs() < 1e-5, "{} vs {by_hand}", near.dense());
    assert!((near.normalized() - by_hand / 4.0).abs() < 1e-6);
    let at_boundary = RewardTerms { push_distance: 0.01, ..near };
    assert!((at_boundary.dense() - (1.0 - 0.049_958_35)).abs() < 1e-6, "d1 = 0.01 is not yet reached");
    assert_eq!(RewardTerms { success: true, ..far }.dense(), 4.0);
    assert_eq!(RewardTerms { success: true, ..far }.normalized(), 1.0);

    assert!(is_success([0.0, 0.0, 0.02], [0.099, 0.0]));
    assert!(!is_success([0.0, 0.0, 0.02], [0.101, 0.0]));
    assert!(is_success([0.0, 0.0, SUCCESS_MAX_CUBE_Z - 1e-4], [0.0, 0.05]));
    assert!(!is_success([0.0, 0.0, SUCCESS_MAX_CUBE_Z + 1e-4], [0.0, 0.05]), "a lifted cube is no success");
}

/// The env's reward is the formula applied to its own observation (TCP and cube from the obs), and the
/// reach term grows as the TCP approaches the push point.
#[test]
fn reward_follows_the_observation() {
    let mut env = env();
    let mut rewards = Vec::new();
    for x in [0.1f32, 0.06, 0.025] {
        push(&mut env).reset_with(&mut rng_for(1, Role::Sim, 0), &exact(x, 0.0));
        let a = env.hold_action();
        let o = env.step(&a);
        let obs = env.obs();
        let push_point = Vector::new(obs[28] - 0.025, obs[29], obs[30]);
        let d1 = (push_point - Vector::new(obs[18], obs[19], obs[20])).length();
        let d2 = ((obs[28] - obs[25]).powi(2) + (obs[29] - obs[26]).powi(2)).sqrt();
        let terms =
            RewardTerms { push_distance: d1, goal_distance: d2, z_deviation: (obs[30] - 0.02).abs(), success: false };
        assert!((o.reward - terms.normalized()).abs() < 1e-5, "{} vs {}", o.reward, terms.normalized());
        assert!(!o.success && !o.terminated && !o.fail);
        rewards.push((d1, o.reward));
    }
    assert!(rewards.windows(2).all(|w| w[1].0 < w[0].0 && w[1].1 > w[0].1), "closer pays more: {rewards:?}");
}

/// Resting heights (docs/tasks/common.md, "Pitfalls" 5): anywhere on the table the cube settles at z ∈ (0.0199, 0.0200)
/// without jitter, well under the 0.025 bound; a cube whose centre is in the goal region succeeds (and
/// terminates) at the first step, one dropped from 0.1 m does not while it is in the air.
#[test]
fn cube_rests_below_the_success_height() {
    let mut env = env();
    let mut rng = rng_for(2, Role::Sim, 0);
    for (x, y) in [(-0.1, -0.1), (0.1, 0.1), (0.0, 0.0), (0.3, -0.2), (-0.3, 0.5)] {
        push(&mut env).reset_with(&mut rng, &exact(x, y));
        let mut zs = Vec::new();
        for _ in 0..40 {
            let a = env.hold_action();
            env.step(&a);
            zs.push(env.push_cube().unwrap().cube_pose().translation.z);
        }
        let (lo, hi) = zs[10..].iter().fold((1.0f32, 0.0f32), |(a, b), &z| (a.min(z), b.max(z)));
        assert!(lo > 0.0199 && hi < 0.0200 && hi - lo < 1e-5, "cube at ({x}, {y}) rests at {lo}..{hi}");
        let weight = env.push_cube().unwrap().table_cube_force();
        assert!((weight.z - 0.064 * 9.81).abs() < 0.01, "the table carries the cube's weight: {weight:?}");
    }
    let on_goal = ResetOptions { goal: Some([0.02, 0.05]), ..exact(0.0, 0.0) };
    push(&mut env).reset_with(&mut rng, &on_goal);
    let a = env.hold_action();
    let o = env.step(&a);
    assert!(o.success && o.terminated && !o.fail && (o.reward - 1.0).abs() < 1e-6, "{o:?}");
    let dropped = ResetOptions { cube_position: Some([0.0, 0.0, 0.1]), goal: Some([0.0, 0.0]), ..exact(0.0, 0.0) };
    push(&mut env).reset_with(&mut rng, &dropped);
    let a = env.hold_action();
    let o = env.step(&a);
    assert!(!o.success, "a falling cube at z = {} is no success", env.obs()[30]);
    for _ in 0..20 {
        let a = env.hold_action();
        env.step(&a);
    }
    let z = env.obs()[30];
    assert!((0.0199..0.0200).contains(&z), "gravity acts on the cube: it landed at {z}");
}

/// A scripted pusher: resolved-rate IK (damped least squares on the FK of the robot's own joint
/// frames) moves the TCP behind the cube, down to 2.8 cm, then pushes through the goal with the gripper
/// closed, keeping the TCP pointing down.
struct ScriptedPusher {
    phase: usize,
}

impl ScriptedPusher {
    fn action(&mut self, task: &PushCube, down: Rotation) -> [f32; ACT_DIM] {
        let c = task.cube_pose().translation;
        let g = task.goal();
        let tcp = task.tcp_pose().translation;
        let waypoint = match self.phase {
            0 => Vector::new(c.x - 0.06, c.y, 0.06),
            1 => Vector::new(c.x - 0.05, c.y, 0.02),
            _ => Vector::new(g[0] + 0.05, g[1], 0.028),
        };
        if self.phase < 2 && (waypoint - tcp).length() < 0.015 {
            self.phase += 1;
        }
        let d = waypoint - tcp;
        let goal = Pose::from_parts(tcp + if d.length() > 0.03 { d * (0.03 / d.length()) } else { d }, down);
        let q: [f32; DOF] = task.joint_positions().try_into().expect("9 joints");
        let err = |from: &Pose| {
            let dp = goal.translation - from.translation;
            let mut dr = goal.rotation * from.rotation.inverse();
            if dr.w < 0.0 {
                dr = -dr;
            }
            let (axis, angle) = dr.to_axis_angle();
            let rv = axis * angle;
            [dp.x, dp.y, dp.z, rv.x, rv.y, rv.z].map(f64::from)
        };
        let here = tcp_pose_at(&task.core().robot, &q);
        let e0 = err(&here);
        let columns: Vec<Vec<f64>> = (0..ARM_DOF)
            .map(|j| {
                let mut qj = q;
                qj[j] += 1e-3;
                let ej = err(&tcp_pose_at(&task.core().robot, &qj));
                e0.iter().zip(ej).map(|(a, b)| (a - b) / 1e-3).collect()
            })
            .collect();
        let dq = support::dls_step(&columns, &e0, 1e-3);
        let mut a = [-1.0; ACT_DIM];
        for j in 0..ARM_DOF {
            a[j] = (dq[j] as f32 / 0.1).clamp(-1.0, 1.0);
        }
        a
    }
}

/// The scripted pusher succeeds within the registered 50 steps in at least 8 of 10 episodes from the
/// task's own reset distribution, each success terminating its episode with reward 1, and the cube
/// stays on the table (z < 0.0205) while it is pushed. Fails if contacts, friction, the drives or the
/// success rule make pushing the cube into the goal impossible in the episode length.
#[test]
fn scripted_push_reaches_success() {
    let mut env = env();
    let mut rng = rng_for(0, Role::Sim, 0);
    let (mut successes, mut lengths, mut max_z) = (0, Vec::new(), 0.0f32);
    for _ in 0..10 {
        env.reset(&mut rng);
        let down = env.push_cube().unwrap().tcp_pose().rotation;
        let mut pusher = ScriptedPusher { phase: 0 };
        for k in 1..=50 {
            let a = pusher.action(env.push_cube().unwrap(), down);
            let o = env.step(&a);
            max_z = max_z.max(env.obs()[30]);
            assert!(!o.fail, "no blow-up while pushing");
            assert_eq!(o.truncated, k == 50);
            if o.terminated {
                assert!(o.success && (o.reward - 1.0).abs() < 1e-6, "{o:?}");
                successes += 1;
                lengths.push(k);
                break;
            }
        }
    }
    println!("scripted push: {successes}/10 successes, episode lengths {lengths:?}, max cube z {max_z:.5}");
    assert!(successes >= 8, "{successes}/10 scripted pushes succeeded ({lengths:?})");
    assert!(max_z < 0.0205, "the pushed cube left the table top: z {max_z}");
}

/// Self-collisions (docs/tasks/push-cube.md): the SRDF's disabled pairs never interact, the other link pairs
/// do (e.g. the hand with the base, a finger with link 5), every link collides with the scene, and at the
/// keyframe nothing of the robot touches anything.
#[test]
fn self_collision_filter_follows_the_srdf() {
    let mut env = env();
    push(&mut env).reset_with(&mut rng_for(0, Role::Sim, 0), &exact(0.05, 0.0));
    let a = env.hold_action();
    env.step(&a);
    let p = env.push_cube().unwrap();
    let colliders = &p.core().world.state.colliders;
    let groups = |link: &str| colliders[p.core().robot.link(link).unwrap().colliders[0].1].collision_groups();
    for (a, b) in DISABLED_SELF_COLLISIONS {
        assert!(!groups(a).test(groups(b)), "{a} – {b} is disabled in the SRDF");
    }
    for (a, b) in [("panda_link7", "panda_link0"), ("panda_leftfinger", "panda_link5"), ("panda_link6", "panda_link1")]
    {
        assert!(groups(a).test(groups(b)), "{a} – {b} collide");
    }
    let table = colliders[p.table_collider()].collision_groups();
    assert!(&p.core().robot.links().iter().filter(|l| !l.colliders.is_empty()).all(|l| groups(&l.name).test(table)));
    let robot: Vec<ColliderHandle> =
        p.core().robot.links().iter().flat_map(|l| l.colliders.iter().map(|c| c.1)).collect();
    for pair in p.core().world.state.narrow_phase.contact_pairs() {
        let touches_robot = robot.contains(&pair.collider1) || robot.contains(&pair.collider2);
        assert!(!(touches_robot && pair.has_any_active_contact()), "robot contact at the keyframe");
    }
    assert!((p.finger_cube_friction() - 1.15).abs() < 1e-6, "finger–cube friction: PhysX average of 2.0 and 0.3");
}

/// Same seed and actions: bit-identical trajectories, also after a different history; another seed
/// differs. `Env` is `Send`, so batches of worlds can run on rayon threads.
#[test]
fn same_seed_gives_bit_identical_trajectories() {
    fn assert_send<T: Send>() {}
    assert_send::<Env>();
    support::assert_reproducible::<ACT_DIM>(env, 300);
}

/// Random, huge, NaN and infinite actions never produce a non-finite observation or reward; episodes
/// truncate at exactly 50 steps.
#[test]
fn wild_actions_never_emit_nan() {
    let episodes = support::play_wild_actions::<ACT_DIM>(&mut env(), 2000, 50);
    assert!(episodes >= 40, "2000 steps are at least 40 episodes, got {episodes}");
}

/// A world that blew up (here: a NaN joint position forced in by a reset) is reported as a terminal
/// fail with reward 0 and a finite observation; the next reset recovers.
#[test]
fn blow_up_is_a_terminal_fail_with_finite_observations() {
    let mut env = env();
    let mut rng = rng_for(3, Role::Sim, 0);
    let mut qpos = REST_QPOS;
    qpos[3] = f32::NAN;
    push(&mut env).reset_with(&mut rng, &ResetOptions { qpos: Some(qpos), ..Default::default() });
    assert!(env.obs().iter().all(|x| x.is_finite()));
    let o = env.step(&[0.0; ACT_DIM]);
    assert!(o.fail && o.terminated && !o.success && o.reward == 0.0, "{o:?}");
    assert!(env.obs().iter().all(|x| x.is_finite()), "{:?}", env.obs());
    env.reset(&mut rng);
    let o = env.step(&[0.0; ACT_DIM]);
    assert!(!o.fail && !env.push_cube().unwrap().core().diverged, "the reset world is sound again");
    assert!((env.base_position()[0] - base_pose().translation.x).abs() < 1e-6);
}
