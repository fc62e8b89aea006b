//! Each scenario changes exactly what it should from its start step on, in a training world (driven
//! step by step) and in an evaluation world (set to `world_step_for_eval(k)` and then run).

mod support;

use common::config::{Perturbation, ScenarioConfig, TaskConfig, TaskName};
use common::wire::Phase;
use nn::rng::{Role, rng_for};
use sim_proc::tasks::quadruped_reach::{ACT_DIM, BASE_LINK_MASS, QuadrupedReach};
use sim_proc::{Env, SimError};

const START: u64 = 50;

fn task() -> TaskConfig {
    TaskConfig { max_episode_steps: None, ..TaskConfig::named(TaskName::QuadrupedReach) }
}

fn preset(name: &str) -> ScenarioConfig {
    ScenarioConfig { preset: Some(name.into()), name: None, start: Some(START), perturbations: vec![] }
}

fn quad(env: &Env) -> &QuadrupedReach {
    env.quadruped().expect("quadruped task")
}

/// A training world at stream step `t` (set before the reset, as sim-proc does for transition `t`).
fn training_world(scenario: &ScenarioConfig, t: u64) -> Env {
    support::training_world(Env::new(&task(), scenario).unwrap(), t)
}

/// An evaluation world for the weights after `k` updates: a fresh world at `world_step_for_eval(k)`.
fn eval_world(scenario: &ScenarioConfig, k: u64) -> Env {
    let mut env = Env::new(&task(), scenario).unwrap();
    env.set_stream_step(ScenarioConfig::world_step_for_eval(k));
    env.reset(&mut rng_for(0, Role::Eval, 0));
    env
}

const PROBE: [f32; ACT_DIM] = [0.3, -0.2, 0.5, 0.1, 0.4, -0.4, -0.7, 0.2, 1.5, -0.6, 0.9, 0.3];

fn clipped(a: &[f32]) -> Vec<f32> {
    a.iter().map(|x| x.clamp(-1.0, 1.0)).collect()
}

/// Broken leg: from the start step, action indices 2, 6, 10 reach the drives as 0 (so those joints'
/// targets are their current angles); all others pass unchanged.
#[test]
fn broken_leg_masks_the_left_hind_leg_from_its_start() {
    let s = preset("broken-leg");
    let check = |env: &mut Env, masked: bool, what: &str| {
        let q_before = env.joint_positions();
        env.step(&PROBE);
        let applied = env.applied_action().to_vec();
        let targets = quad(env).core().targets;
        for i in 0..ACT_DIM {
            let want = if masked && [2, 6, 10].contains(&i) { 0.0 } else { PROBE[i].clamp(-1.0, 1.0) };
            assert_eq!(applied[i], want, "{what}: index {i}");
            let dq = targets[i] - q_before[i];
            assert!((dq - 0.225 * want).abs() < 1e-5, "{what}: joint {i} target moved {dq}");
        }
        assert_eq!(env.phase(), if masked { Phase::Adaptation } else { Phase::WarmStart }, "{what}");
    };
    check(&mut training_world(&s, START - 1), false, "training t = start − 1");
    check(&mut training_world(&s, START), true, "training t = start");
    check(&mut eval_world(&s, START), false, "eval k = start");
    check(&mut eval_world(&s, START + 1), true, "eval k = start + 1");
    assert_eq!(clipped(&PROBE)[8], 1.0);
}

/// Slippery floor: ground material 0.3 → −1.8, so the foot–ground coefficient the solver uses drops
/// from (2.0 + 0.3)/2 = 1.15 to (2.0 − 1.8)/2 = 0.1, and no pair ever gets a negative one — also after
/// resets, which restore the initial physics state.
#[test]
fn slippery_floor_changes_the_friction_the_solver_sees() {
    let s = preset("slippery-floor");
    let expect = |env: &mut Env, mu: f32, what: &str| {
        for episode in 0..2 {
            if episode == 1 {
                env.reset(&mut rng_for(1, Role::Sim, 0));
            }
            assert!((quad(env).ground_foot_friction() - mu).abs() < 1e-6, "{what}");
            for _ in 0..3 {
                let a = env.hold_action();
                env.step(&a);
            }
            let feet = quad(env).solver_foot_frictions();
            assert!(!feet.is_empty(), "{what}: feet on the ground");
            assert!(feet.iter().all(|f| (f - mu).abs() < 1e-6), "{what}: solver foot friction {feet:?}, want {mu}");
            let all = quad(env).solver_ground_frictions();
            assert!(all.iter().all(|&f| f >= 0.0), "{what}: a negative coefficient reached the solver: {all:?}");
        }
    };
    expect(&mut training_world(&s, START - 1), 1.15, "training before");
    expect(&mut training_world(&s, START), 0.1, "training after");
    expect(&mut eval_world(&s, START), 1.15, "eval k = start");
    expect(&mut eval_world(&s, START + 10), 0.1, "eval after");
    // The base–ground pair averages to −0.75 in PhysX terms; the world clamps it to 0.
    let env = training_world(&s, START);
    let q = quad(&env);
    let base = q.core().robot.collider("base").unwrap();
    assert_eq!(q.core().world.pair_friction(q.core().world.ground(), base), 0.0);
    assert_eq!(q.core().world.ground_friction(), -1.8);
}

/// Goal shift: the goal distribution's centre moves by (0, +3) from the first reset at or after the
/// start step; an episode already running keeps its goal.
#[test]
fn goal_shift_moves_the_goal_from_the_next_reset() {
    let s = preset("goal-shift");
    let mut env = training_world(&s, START - 1);
    let mut rng = rng_for(2, Role::Sim, 0);
    env.reset(&mut rng);
    let before = quad(&env).goal();
    assert!((-1.0..1.0).contains(&before[1]), "{before:?}");
    env.set_stream_step(START);
    assert_eq!(env.phase(), Phase::Adaptation);
    let a = env.hold_action();
    env.step(&a);
    assert_eq!(quad(&env).goal(), before, "no mid-episode goal change");
    assert_eq!(&env.obs()[31..33], &before);
    for _ in 0..50 {
        env.reset(&mut rng);
        let g = quad(&env).goal();
        assert!((2.0..3.0).contains(&g[0]) && (2.0..4.0).contains(&g[1]), "shifted goal {g:?}");
        assert_eq!(quad(&env).goal_offset(), [0.0, 3.0]);
    }
    let unshifted = eval_world(&s, START);
    assert!((-1.0..1.0).contains(&quad(&unshifted).goal()[1]));
    let shifted = eval_world(&s, START + 1);
    assert!((2.0..4.0).contains(&quad(&shifted).goal()[1]));
    // The shift is a pure offset: the same eval stream draws the same goal, 3 m to the left.
    let (a, b) = (quad(&unshifted).goal(), quad(&shifted).goal());
    assert_eq!(a[0], b[0]);
    assert!((b[1] - a[1] - 3.0).abs() < 1e-6);
}

/// Payload and motor strength (generic kinds): the base gets heavier and the feet carry its weight;
/// the drives' gains scale, only on the listed joints.
#[test]
fn payload_and_motor_strength_take_effect_at_their_start() {
    let s = ScenarioConfig {
        preset: None,
        name: None,
        start: None,
        perturbations: vec![
            Perturbation::PayloadMass { start: START, end: None, mass: 4.0 },
            Perturbation::MotorStrength { start: START, end: Some(START + 100), indices: vec![1, 5], factor: 0.5 },
            Perturbation::ActionScale { start: START, end: None, indices: vec![0], factor: 0.5 },
        ],
    };
    let mut env = training_world(&s, START - 1);
    let m0 = quad(&env).base_mass();
    assert_eq!(quad(&env).core().gains[1].stiffness, 80.0);
    env.set_stream_step(START);
    assert!((quad(&env).base_mass() - m0 - 4.0).abs() < 1e-3, "{} vs {m0} + 4", quad(&env).base_mass());
    let g = quad(&env).core().gains;
    assert_eq!((g[1].stiffness, g[1].damping, g[1].force_limit), (40.0, 1.0, 50.0));
    assert_eq!((g[5].stiffness, g[0].stiffness), (40.0, 80.0));
    env.step(&[0.8; ACT_DIM]);
    assert_eq!(env.applied_action()[0], 0.4);
    assert_eq!(env.applied_action()[1], 0.8);
    let mut env = eval_world(&s, START + 1);
    for _ in 0..40 {
        let a = env.hold_action();
        env.step(&a);
    }
    let total: f32 = quad(&env).foot_contact_forces().iter().sum();
    let weight = (BASE_LINK_MASS + 4.0) * 9.81;
    assert!((total - weight).abs() < 0.1 * weight, "feet carry {total} N, want {weight}");
    env.set_stream_step(START + 100);
    assert_eq!(quad(&env).core().gains[1].stiffness, 80.0, "motor strength ends at `end`");
}

/// Perturbations that cannot apply to the task are refused with their position.
#[test]
fn out_of_range_perturbations_are_refused() {
    let s = ScenarioConfig {
        preset: None,
        name: None,
        start: None,
        perturbations: vec![
            Perturbation::ActionMask { start: 0, end: None, indices: vec![2] },
            Perturbation::ActionMask { start: 0, end: None, indices: vec![12] },
        ],
    };
    let e = Env::new(&task(), &s).err().expect("index 12 of 12 actions");
    assert!(matches!(e, SimError::Scenario { index: 1, .. }), "{e}");
    assert!(e.to_string().contains("scenario.perturbations[1]") && e.to_string().contains("12"), "{e}");
}
