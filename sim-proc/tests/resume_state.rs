//! A world's resume state (`Env::state` / `Env::restore_state`, serialised as checkpoints write it)
//! continues bit for bit, for every task, mid-episode and with its scenario active.

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use nn::rng::{Role, StreamRng, rng_for};
use rand::RngExt;
use sim_proc::Env;
use sim_proc::EnvState;

/// `n` transitions of seeded random actions from stream step `t0`, resetting at episode ends; returns
/// the bits of every observation and reward.
fn drive(env: &mut Env, rng: &mut StreamRng, actions: &mut StreamRng, t0: u64, n: u64) -> Vec<u32> {
    let mut bits = Vec::new();
    for t in t0..t0 + n {
        env.set_stream_step(t);
        let a: Vec<f32> = (0..env.act_dim()).map(|_| actions.random::<f32>() * 2.0 - 1.0).collect();
        let o = env.step(&a);
        bits.extend(env.obs().iter().map(|x| x.to_bits()));
        bits.push(o.reward.to_bits());
        if o.terminated || o.truncated {
            env.set_stream_step(t + 1);
            env.reset(rng);
        }
    }
    bits
}

#[test]
fn every_task_continues_bit_for_bit_from_its_saved_state() {
    for (name, preset) in [
        (TaskName::QuadrupedReach, "slippery-floor"),
        (TaskName::PushCube, "goal-shift"),
        (TaskName::TransportBox, "impaired-joints"),
    ] {
        let task = TaskConfig::named(name);
        let scenario =
            ScenarioConfig { preset: Some(preset.into()), name: None, start: Some(30), perturbations: vec![] };
        let mut env = Env::new(&task, &scenario).unwrap();
        let (mut rng, mut actions) = (rng_for(1, Role::Sim, 0), rng_for(1, Role::Learner, 0));
        env.reset(&mut rng);
        drive(&mut env, &mut rng, &mut actions, 0, 45);
        // Mid-episode, scenario active: save as a checkpoint would (serialised and read back).
        let bytes = postcard::to_stdvec(&env.state()).unwrap();
        let (rng_saved, actions_saved) = (rng.clone(), actions.clone());
        let expected = drive(&mut env, &mut rng, &mut actions, 45, 60);

        let mut resumed = Env::new(&task, &scenario).unwrap();
        let state: EnvState = postcard::from_bytes(&bytes).unwrap();
        resumed.restore_state(&state).unwrap();
        let (mut rng, mut actions) = (rng_saved, actions_saved);
        let got = drive(&mut resumed, &mut rng, &mut actions, 45, 60);
        assert!(got == expected, "{name:?}: the restored world diverges from the original");

        // A state of another task is refused with a clear error.
        let other =
            TaskConfig::named(if name == TaskName::PushCube { TaskName::TransportBox } else { TaskName::PushCube });
        let mut wrong = Env::new(&other, &ScenarioConfig::default()).unwrap();
        let e = wrong.restore_state(&state).unwrap_err().to_string();
        assert!(e.contains("resume state"), "{e}");
    }
}
