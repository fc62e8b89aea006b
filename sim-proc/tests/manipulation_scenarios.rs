//! The manipulation tasks' scenarios change exactly what they should from their start step on, in a
//! training world (driven step by step) and in an evaluation world (set to `world_step_for_eval(k)`):
//! `goal-shift` on push-cube (goal offset (0, −0.15) from the next reset, docs/tasks/scenarios.md) and
//! `impaired-joints` on transport-box (action scales and stuck joints, docs/tasks/scenarios.md).

mod support;

use common::config::{Perturbation, ScenarioConfig, TaskConfig, TaskName};
use common::wire::Phase;
use nn::rng::{Role, rng_for};
use sim_proc::tasks::{push_cube, transport_box};
use sim_proc::{Env, SimError};

const START: u64 = 40;

fn preset(name: &str) -> ScenarioConfig {
    ScenarioConfig { preset: Some(name.into()), name: None, start: Some(START), perturbations: vec![] }
}

fn world(task: TaskName, scenario: &ScenarioConfig) -> Env {
    Env::new(&TaskConfig { max_episode_steps: None, ..TaskConfig::named(task) }, scenario).expect("world")
}

/// A training world at stream step `t`: steps 0..t driven by the hold policy with resets at episode ends
/// (as sim-proc drives transition `t`), then `set_stream_step(t)`.
fn training_world(task: TaskName, scenario: &ScenarioConfig, t: u64) -> Env {
    support::training_world(world(task, scenario), t)
}

/// An evaluation world for the weights after `k` updates.
fn eval_world(task: TaskName, scenario: &ScenarioConfig, k: u64) -> Env {
    let mut env = world(task, scenario);
    env.set_stream_step(ScenarioConfig::world_step_for_eval(k));
    env.reset(&mut rng_for(0, Role::Eval, 0));
    env
}

fn goal_from_cube(env: &Env) -> [f32; 2] {
    let p = env.push_cube().unwrap();
    let c = p.cube_pose().translation;
    let g = p.goal();
    [g[0] - c.x, g[1] - c.y]
}

/// Goal shift on push-cube: before the start step the goal is cube + (0.2, 0); from the first reset at
/// or after it, cube + (0.2, −0.15); an episode running when the step arrives keeps its goal until it
/// ends. Actions pass unchanged throughout.
#[test]
fn goal_shift_moves_the_push_cube_goal_from_the_next_reset() {
    let s = preset("goal-shift");
    let near = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5;
    let mut env = training_world(TaskName::PushCube, &s, START - 1);
    let mut rng = rng_for(1, Role::Sim, 0);
    env.reset(&mut rng);
    assert!(near(goal_from_cube(&env), [0.2, 0.0]) && env.phase() == Phase::WarmStart);
    env.set_stream_step(START);
    assert_eq!(env.phase(), Phase::Adaptation);
    assert!(near(goal_from_cube(&env), [0.2, 0.0]), "mid-episode the goal stays where it was");
    let a = [0.3, -0.2, 0.1, 0.5, -0.4, 0.2, 0.7, -0.5];
    env.step(&a);
    assert_eq!(env.applied_action(), &a, "goal shift does not touch the action");
    env.reset(&mut rng);
    assert!(near(goal_from_cube(&env), [0.2, -0.15]), "shifted goal {:?}", goal_from_cube(&env));
    assert_eq!(env.push_cube().unwrap().goal_offset(), [0.0, -0.15]);
    assert_eq!(&env.obs()[25..27], &env.push_cube().unwrap().goal(), "the observation carries the shifted goal");

    assert!(near(goal_from_cube(&eval_world(TaskName::PushCube, &s, START)), [0.2, 0.0]), "eval k = start");
    assert!(near(goal_from_cube(&eval_world(TaskName::PushCube, &s, START + 1)), [0.2, -0.15]), "eval k = start + 1");
}

const PROBE: [f32; transport_box::ACT_DIM] = [
    0.3, -0.8, 0.5, 0.1, -0.6, 0.4, -0.7, 0.2, 1.5, -0.6, 0.9, 0.3, -0.2, 0.5, -0.9, 0.8, -0.4, 0.6, -0.3, 0.45, -0.55,
    0.65, -0.75, 0.85, -0.95,
];

/// Impaired joints on transport-box: from the start step the applied action is the intended one
/// (clipped) × 0.93 on [2, 4, 6, 8, 10], × 0.53 on [14, 15, 16, 20, 21, 22, 24], and 0 on [1, 11, 19, 21];
/// every other index passes unchanged; the drives' targets follow the applied action; the intended
/// action the learner holds is never modified.
#[test]
fn impaired_joints_scale_and_stick_transport_box_actions_from_their_start() {
    let s = preset("impaired-joints");
    let expected = |impaired: bool, i: usize| {
        let a = PROBE[i].clamp(-1.0, 1.0);
        if !impaired {
            return a;
        }
        if [1, 11, 19, 21].contains(&i) {
            return 0.0;
        }
        let mut g = 1.0;
        if [2, 4, 6, 8, 10].contains(&i) {
            g *= 0.93;
        }
        if [14, 15, 16, 20, 21, 22, 24].contains(&i) {
            g *= 0.53;
        }
        a * g
    };
    let check = |env: &mut Env, impaired: bool, what: &str| {
        let intended = PROBE;
        let q = env.joint_positions();
        env.step(&intended);
        assert_eq!(intended, PROBE, "{what}: the intended action is untouched");
        let applied = env.applied_action().to_vec();
        let targets = env.transport_box().unwrap().core().targets;
        for i in 0..transport_box::ACT_DIM {
            let want = expected(impaired, i);
            assert!((applied[i] - want).abs() < 1e-6, "{what}: index {i} applied {} vs {want}", applied[i]);
            let scale = if i < transport_box::BODY_DOF { 0.2 } else { 0.5 };
            assert!((targets[i] - q[i] - scale * want).abs() < 1e-5, "{what}: joint {i} target");
        }
        assert_eq!(env.phase(), if impaired { Phase::Adaptation } else { Phase::WarmStart }, "{what}");
    };
    check(&mut training_world(TaskName::TransportBox, &s, START - 1), false, "training t = start − 1");
    check(&mut training_world(TaskName::TransportBox, &s, START), true, "training t = start");
    check(&mut eval_world(TaskName::TransportBox, &s, START), false, "eval k = start");
    check(&mut eval_world(TaskName::TransportBox, &s, START + 1), true, "eval k = start + 1");
}

/// Presets that belong to other tasks and perturbations the arms have no counterpart for are refused
/// with the offending entry named; action-level ones apply to every task.
#[test]
fn unsupported_perturbations_are_refused() {
    let refuse = |task: TaskName, p: Perturbation, kind: &str| {
        let s = ScenarioConfig { preset: None, name: None, start: None, perturbations: vec![p] };
        let e =
            Env::new(&TaskConfig { max_episode_steps: None, ..TaskConfig::named(task) }, &s).err().expect("refused");
        assert!(matches!(e, SimError::Scenario { index: 0, .. }) && e.to_string().contains(kind), "{e}");
    };
    refuse(TaskName::PushCube, Perturbation::GroundFriction { start: 0, end: None, friction: -1.8 }, "ground-friction");
    refuse(TaskName::PushCube, Perturbation::PayloadMass { start: 0, end: None, mass: 1.0 }, "payload-mass");
    refuse(TaskName::TransportBox, Perturbation::GoalOffset { start: 0, end: None, offset: [0.0, 1.0] }, "goal-offset");
    assert!(
        Env::new(
            &TaskConfig { max_episode_steps: None, ..TaskConfig::named(TaskName::PushCube) },
            &preset("impaired-joints")
        )
        .is_err()
    );
    let s = ScenarioConfig {
        preset: None,
        name: None,
        start: None,
        perturbations: vec![Perturbation::MotorStrength { start: 0, end: None, indices: vec![7], factor: 0.5 }],
    };
    let env = world(TaskName::PushCube, &s);
    let g = env.push_cube().unwrap().core().gains;
    assert_eq!((g[6].stiffness, g[7].stiffness, g[8].stiffness), (1e3, 500.0, 500.0), "action 7 drives both fingers");
    let e = Env::new(
        &TaskConfig { max_episode_steps: None, ..TaskConfig::named(TaskName::PushCube) },
        &ScenarioConfig {
            preset: None,
            name: None,
            start: None,
            perturbations: vec![Perturbation::ActionMask { start: 0, end: None, indices: vec![push_cube::ACT_DIM] }],
        },
    )
    .err()
    .expect("index out of range");
    assert!(e.to_string().contains("out of range"), "{e}");
}
