//! Side-by-side harness, our side for the manipulation tasks (`push-cube`, `transport-box`): evaluate a
//! shipped checkpoint in the unchanged world, replay given actions from given states, or time a control
//! step, and write JSON in the layout `bench/maniskill/ms.py` writes for ManiSkill3's PushCube-v1 and
//! UnitreeG1TransportBox-v1.
//!
//! ```text
//! cargo run --release -p sim-proc --example arms -- request.json [out.json]
//! ```
//!
//! The request is one JSON object with `task` ("push-cube" | "transport-box") and:
//! * `world` (optional): `solver_iterations`, `internal_pgs_iterations`, `stabilization_iterations`
//!   (defaults: the task's `SOLVER`), `joint_model` ("multibody", the task's, | "impulse");
//! * then one of
//!   * `policy`: `{checkpoint, layer_norm, mean_actions, seed, episodes, inits}` — what the project's
//!     evaluator (`eval-proc`) and the pretraining sidecars do: the [`Env`] of the unchanged task, resets
//!     drawn from `rng_for(seed, Eval, 0)`, actions the actor's mean or Gaussian samples from
//!     `rng_for(seed, Eval, 1)`, episodes ending on success or truncation; per-episode success, fail,
//!     return and length (with `record`, also each step's reward and, for the box, its stage flags
//!     [facing the start table, grasped, over the destination], torso angle and whether a hand touches
//!     the box). With `inits` (a list of `episodes`-style start states, e.g. ManiSkill's) one
//!     episode starts from each instead of the drawn resets;
//!   * `episodes`: a list of `{qpos, object: {p, q [w,x,y,z]}, goal, actions}` (`object` is the cube or
//!     the box, `goal` push-cube only; all optional) — each from that state, every step recorded
//!     (qpos, qvel, observation, reward, success and the task's reward terms);
//!   * `time_hold_steps`: n — µs per control step under the hold policy (best of 3 runs of n steps).

use std::any::Any;
use std::path::Path;

use common::config::{ScenarioConfig, TaskName};
use nn::rng::{Role, rng_for};
use nn::{Arch, Isa, PolicyEval, load_checkpoint, log_std_of, sample_gaussian};
use rapier3d::prelude::*;
use serde_json::{Value, json};
use sim_proc::Env;
use sim_proc::robot::JointModel;
use sim_proc::tasks::{PushCube, Setup, Task, TransportBox, push_cube, transport_box};
use sim_proc::world::WorldSettings;

type Error = Box<dyn std::error::Error>;

fn floats(v: &Value, key: &str) -> Result<Option<Vec<f32>>, Error> {
    let Some(a) = v.get(key) else { return Ok(None) };
    let a = a.as_array().ok_or_else(|| format!("`{key}` is not an array"))?;
    Ok(Some(a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN) as f32).collect()))
}

fn fixed<const N: usize>(v: &Value, key: &str) -> Result<Option<[f32; N]>, Error> {
    match floats(v, key)? {
        None => Ok(None),
        Some(f) => {
            Ok(Some(f.try_into().map_err(|f: Vec<f32>| format!("`{key}` has {} values, expected {N}", f.len()))?))
        }
    }
}

/// An object pose `{p: [x, y, z], q: [w, x, y, z]}`.
fn pose(v: &Value) -> Result<Option<Pose>, Error> {
    let Some(o) = v.get("object") else { return Ok(None) };
    let p = fixed::<3>(o, "p")?.ok_or("object without `p`")?;
    let [w, x, y, z] = fixed::<4>(o, "q")?.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    Ok(Some(Pose::from_parts(Vector::from(p), Rotation::from_xyzw(x, y, z, w).normalize())))
}

/// The task's world, with the request's settings.
fn build(name: TaskName, world: &Value) -> Result<Box<dyn Task>, Error> {
    let base = match name {
        TaskName::PushCube => push_cube::SOLVER,
        TaskName::TransportBox => transport_box::SOLVER,
        TaskName::QuadrupedReach => return Err("quadruped-reach: use the `replay` example".into()),
        TaskName::External => return Err("external: not a rapier world".into()),
    };
    let int = |key: &str, default: usize| world.get(key).and_then(Value::as_u64).map_or(default, |x| x as usize);
    let settings = WorldSettings {
        solver_iterations: int("solver_iterations", base.solver_iterations),
        internal_pgs_iterations: int("internal_pgs_iterations", base.internal_pgs_iterations),
        stabilization_iterations: int("stabilization_iterations", base.stabilization_iterations),
        ..base
    };
    let model = match world.get("joint_model").and_then(Value::as_str).unwrap_or("multibody") {
        "impulse" => JointModel::Impulse,
        "multibody" => JointModel::Multibody,
        other => return Err(format!("unknown joint_model {other}").into()),
    };
    let steps = name.default_max_episode_steps();
    Ok(match name {
        TaskName::PushCube => {
            Box::new(PushCube::build(Setup { joint_model: model, physics: settings, ..PushCube::setup() }, steps)?)
        }
        _ => Box::new(TransportBox::build(
            Setup { joint_model: model, physics: settings, ..TransportBox::setup() },
            steps,
        )?),
    })
}

/// The checkpoint's actor in the unchanged task, as `eval-proc`'s `Evaluator` runs it.
fn evaluate(env: &mut Env, p: &Value) -> Result<Value, Error> {
    let path = p.get("checkpoint").and_then(Value::as_str).ok_or("policy without `checkpoint`")?;
    let ln = p.get("layer_norm").and_then(Value::as_bool).unwrap_or(false);
    let mean_actions = p.get("mean_actions").and_then(Value::as_bool).unwrap_or(false);
    let seed = p.get("seed").and_then(Value::as_u64).unwrap_or(0);
    let keep = p.get("record").and_then(Value::as_bool).unwrap_or(false);
    let episodes = p.get("episodes").and_then(Value::as_u64).unwrap_or(100);
    let arch = Arch::paper(env.obs_dim(), env.act_dim(), ln);
    let actor = load_checkpoint(Path::new(path), &arch)?.actor;
    let log_std = log_std_of(&arch, &actor).to_vec();
    let mut policy = PolicyEval::new(arch, Isa::default_for_runs())?;
    let mut world_rng = rng_for(seed, Role::Eval, 0);
    let mut action_rng = rng_for(seed, Role::Eval, 1);
    let inits = p.get("inits").and_then(Value::as_array);
    let episodes = inits.map_or(episodes, |i| i.len() as u64);
    let mut action = vec![0.0f32; env.act_dim()];
    let mut rows = Vec::new();
    for i in 0..episodes {
        let mut obs = match inits {
            None => env.reset(&mut world_rng).to_vec(),
            Some(inits) => reset_to(env, &mut world_rng, &inits[i as usize])?,
        };
        let (mut ret, mut n) = (0.0f64, 0u32);
        let (mut rewards, mut stages, mut torso, mut touch) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (success, fail) = loop {
            let mean = policy.mean(&actor, &obs);
            if mean_actions {
                action.copy_from_slice(mean);
            } else {
                sample_gaussian(mean, &log_std, &mut action_rng, &mut action);
            }
            let o = env.step(&action);
            ret += o.reward as f64;
            n += 1;
            if keep {
                rewards.push(o.reward);
                if let Some(t) = env.transport_box() {
                    let terms = t.reward_terms();
                    stages.push([terms.facing_start_table(), terms.grasped, terms.at_table_xy]);
                    torso.push(terms.torso_yaw);
                    touch.push(t.hand_forces().iter().any(|&f| f > 0.0));
                }
            }
            if o.terminated || o.truncated {
                break (o.success, o.fail);
            }
            obs.copy_from_slice(env.obs());
        };
        let mut row = json!({ "success": success, "fail": fail, "return": ret, "steps": n });
        if keep {
            row["rewards"] = json!(rewards);
            row["stages"] = json!(stages);
            row["torso"] = json!(torso);
            row["hand_touches_box"] = json!(touch);
        }
        rows.push(row);
    }
    Ok(summary(rows))
}

/// Reset `env`'s task to the start state `init` (`{qpos, object, goal}`, each optional).
fn reset_to(env: &mut Env, rng: &mut nn::rng::StreamRng, init: &Value) -> Result<Vec<f32>, Error> {
    if let Some(t) = env.push_cube_mut() {
        let options = push_cube::ResetOptions {
            qpos: fixed(init, "qpos")?,
            cube_position: pose(init)?.map(|p| p.translation.into()),
            goal: fixed(init, "goal")?,
        };
        return Ok(t.reset_with(rng, &options).to_vec());
    }
    let t = env.transport_box_mut().ok_or("reset_to: not an arm task")?;
    let options = transport_box::ResetOptions { qpos: fixed(init, "qpos")?, box_pose: pose(init)? };
    Ok(t.reset_with(rng, &options).to_vec())
}

/// Success / fail rates and return mean ± std of per-episode rows.
fn summary(rows: Vec<Value>) -> Value {
    let n = rows.len().max(1) as f64;
    let rate = |k: &str| rows.iter().filter(|r| r[k].as_bool() == Some(true)).count() as f64 / n;
    let rets: Vec<f64> = rows.iter().map(|r| r["return"].as_f64().unwrap_or(0.0)).collect();
    let mean = rets.iter().sum::<f64>() / n;
    let std = (rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    json!({
        "success_rate": rate("success"), "fail_rate": rate("fail"), "mean_return": mean, "std_return": std,
        "episodes": rows,
    })
}

fn record(task: &dyn Task, reward: f32, success: bool, fail: bool) -> Value {
    let task = task as &dyn Any;
    if let Some(t) = task.downcast_ref::<PushCube>() {
        let obs = t.obs();
        json!({
            "qpos": &obs[0..9], "qvel": &obs[9..18], "obs": obs, "reward": reward, "success": success,
            "fail": fail, "terms": t.reward_terms(), "targets": t.core().targets,
        })
    } else if let Some(t) = task.downcast_ref::<TransportBox>() {
        let obs = t.obs();
        let terms = t.reward_terms();
        json!({
            "qpos": &obs[0..25], "qvel": &obs[25..50], "obs": obs, "reward": reward, "success": success,
            "fail": fail, "terms": terms, "facing": terms.facing_start_table(), "hand_forces": t.hand_forces(),
        })
    } else {
        Value::Null
    }
}

fn replay(task: &mut dyn Task, episodes: &[Value]) -> Result<Value, Error> {
    let mut rng = rng_for(0, Role::Sim, 0);
    let mut out = Vec::new();
    for ep in episodes {
        let arm = &mut *task as &mut dyn Any;
        if let Some(t) = arm.downcast_mut::<PushCube>() {
            let options = push_cube::ResetOptions {
                qpos: fixed(ep, "qpos")?,
                cube_position: pose(ep)?.map(|p| p.translation.into()),
                goal: fixed(ep, "goal")?,
            };
            t.reset_with(&mut rng, &options);
        } else if let Some(t) = arm.downcast_mut::<TransportBox>() {
            let options = transport_box::ResetOptions { qpos: fixed(ep, "qpos")?, box_pose: pose(ep)? };
            t.reset_with(&mut rng, &options);
        }
        let mut steps = vec![record(task, 0.0, false, false)];
        for a in ep.get("actions").and_then(Value::as_array).map(Vec::as_slice).unwrap_or_default() {
            let a: Vec<f32> = a
                .as_array()
                .ok_or("an action is not an array")?
                .iter()
                .map(|x| x.as_f64().unwrap_or(0.0) as f32)
                .collect();
            let r = task.step(&a);
            steps.push(record(task, r.reward, r.success, r.fail));
        }
        out.push(json!({ "steps": steps }));
    }
    Ok(json!({ "episodes": out }))
}

/// µs per control step under the hold policy with a reset every episode length, best of 3 runs of `n`.
fn time_hold(env: &mut Env, n: u64) -> Value {
    let mut rng = rng_for(0, Role::Sim, 0);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        env.reset(&mut rng);
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            let a = env.hold_action();
            let o = env.step(&a);
            if o.terminated || o.truncated {
                env.reset(&mut rng);
            }
        }
        best = best.min(t0.elapsed().as_secs_f64() * 1e6 / n as f64);
    }
    json!({ "us_per_control_step": best, "control_steps_per_s": 1e6 / best })
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let input = args.first().ok_or("usage: arms request.json [out.json]")?;
    let request: Value = serde_json::from_str(&std::fs::read_to_string(input)?)?;
    let name: TaskName = serde_json::from_value(request.get("task").cloned().ok_or("request without `task`")?)?;
    let mut task = build(name, request.get("world").unwrap_or(&Value::Null))?;
    let result = if let Some(n) = request.get("time_hold_steps").and_then(Value::as_u64) {
        time_hold(&mut Env::from_task(task, &ScenarioConfig::default())?, n)
    } else if let Some(p) = request.get("policy") {
        evaluate(&mut Env::from_task(task, &ScenarioConfig::default())?, p)?
    } else {
        let episodes = request
            .get("episodes")
            .and_then(Value::as_array)
            .ok_or("request without `episodes`, `policy` or `time_hold_steps`")?;
        replay(task.as_mut(), episodes)?
    };
    let text = serde_json::to_string(&result)?;
    match args.get(1) {
        Some(path) => std::fs::write(path, text)?,
        None => println!("{text}"),
    }
    Ok(())
}
