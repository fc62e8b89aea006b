//! Side-by-side harness, our side: run the `quadruped-reach` world from given states with given actions
//! (or a policy checkpoint) and write what happened at every control step as JSON, in the same layout as
//! `bench/maniskill/ms_runner.py` writes for ManiSkill3's AnymalC-Reach-v1.
//!
//! ```text
//! cargo run --release -p sim-proc --example replay -- request.json [out.json]
//! ```
//!
//! The request is one JSON object:
//! * `world` (optional): `preset` ("task": the task's settings, default; "v1": world version 1's
//!   settings, before issue 22; "matched" is an old name of "task"), `joint_model` ("impulse" | "multibody"), `solver_iterations`,
//!   `internal_pgs_iterations`, `stabilization_iterations` (defaults: the task's), `clamp_targets`
//!   (clip each drive target to its joint's limits), `foot_friction` (the foot material; ManiSkill 2.0),
//!   `contact_hz`, `contact_damping_ratio` (rapier's contact softness), `warmstart_coefficient`, `max_corrective_velocity` (rapier's cap on the
//!   bias velocity that pushes contacts and joint limits back, default 3 m/s or rad/s),
//!   `joint_hz`, `joint_damping_ratio` (softness of the impulse joints' constraints and limits).
//! * either `episodes`: a list of `{init, goal, actions, stop_on_terminate}` with `init` =
//!   `{base_pos, base_quat [w,x,y,z], base_linvel, base_angvel, qpos, qvel}` (ManiSkill's conventions:
//!   linear velocity of the base link's COM, world frame) — each episode starts from that state;
//! * or `time_hold_steps`: n — time n hold-policy control steps (µs per step, best of 3);
//! * or `policy`: `{checkpoint, layer_norm, mean_actions, seed, goals: [[x, y], …], record}` — one
//!   episode per goal from the standing keyframe, actions from the checkpoint's actor (its mean, or
//!   samples from our rng), with per-episode success, fall and final distance, and the actions taken.

use std::path::Path;

use nn::rng::{Role, rng_for};
use nn::{Arch, Isa, PolicyEval, load_checkpoint, log_std_of, sample_gaussian};
use rapier3d::prelude::*;
use serde_json::{Value, json};
use sim_proc::robot::JointModel;
use sim_proc::tasks::quadruped_reach::{
    self, ACT_DIM, ACTION_SCALE, JOINT_NAMES, QuadrupedReach, RobotState, SOLVER, SOLVER_V1, STANDING_HEIGHT,
    STANDING_QPOS,
};
use sim_proc::world::WorldSettings;
use sim_proc::{Setup, Task};

type Error = Box<dyn std::error::Error>;

fn floats(v: &Value, key: &str) -> Result<Vec<f32>, Error> {
    let a = v.get(key).and_then(Value::as_array).ok_or_else(|| format!("missing array `{key}`"))?;
    Ok(a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN) as f32).collect())
}

fn fixed<const N: usize>(v: &Value, key: &str) -> Result<[f32; N], Error> {
    let f = floats(v, key)?;
    f.try_into().map_err(|f: Vec<f32>| format!("`{key}` has {} values, expected {N}", f.len()).into())
}

/// World knobs of a request.
struct Knobs {
    clamp_targets: bool,
    /// Softness of every impulse joint's locked axes and limits (rapier's default 1e6 Hz, ζ = 1).
    joint_softness: Option<SpringCoefficients<f32>>,
}

impl Knobs {
    /// Apply what a reset undoes (the joints are part of the restored snapshot).
    fn apply(&self, task: &mut QuadrupedReach) {
        if let Some(soft) = self.joint_softness {
            for (_, j) in task.world_mut().state.impulse_joints.iter_mut() {
                j.data.softness = soft;
            }
        }
    }
}

fn build(world: &Value) -> Result<(QuadrupedReach, Knobs), Error> {
    let model = match world.get("joint_model").and_then(Value::as_str).unwrap_or("impulse") {
        "impulse" => JointModel::Impulse,
        "multibody" => JointModel::Multibody,
        other => return Err(format!("unknown joint_model {other}").into()),
    };
    let int = |key: &str, default: usize| world.get(key).and_then(Value::as_u64).map_or(default, |x| x as usize);
    let base = match world.get("preset").and_then(Value::as_str).unwrap_or("task") {
        "task" | "matched" => SOLVER,
        "v1" => SOLVER_V1,
        other => return Err(format!("unknown preset {other} (task | v1)").into()),
    };
    let float = |key: &str| world.get(key).and_then(Value::as_f64).map(|x| x as f32);
    let settings = WorldSettings {
        solver_iterations: int("solver_iterations", base.solver_iterations),
        internal_pgs_iterations: int("internal_pgs_iterations", base.internal_pgs_iterations),
        stabilization_iterations: int("stabilization_iterations", base.stabilization_iterations),
        max_corrective_velocity: float("max_corrective_velocity").unwrap_or(base.max_corrective_velocity),
        ..base
    };
    let mut task =
        QuadrupedReach::build(Setup { joint_model: model, physics: settings, ..QuadrupedReach::setup() }, 200)?;
    if let Some(mu) = world.get("foot_friction").and_then(Value::as_f64) {
        task.set_foot_friction(mu as f32);
    }
    let clamp_targets = world.get("clamp_targets").and_then(Value::as_bool).unwrap_or(false);
    let params = &mut task.world_mut().params;
    if let Some(hz) = float("contact_hz") {
        params.contact_softness.natural_frequency = hz;
        params.static_contact_softness.natural_frequency = 2.0 * hz;
    }
    if let Some(z) = float("contact_damping_ratio") {
        params.contact_softness.damping_ratio = z;
        params.static_contact_softness.damping_ratio = z;
    }
    if let Some(w) = float("warmstart_coefficient") {
        params.warmstart_coefficient = w;
    }
    let joint_softness =
        float("joint_hz").map(|hz| SpringCoefficients::new(hz, float("joint_damping_ratio").unwrap_or(1.0)));
    Ok((task, Knobs { clamp_targets, joint_softness }))
}

/// The action that makes the task's target `q + 0.225·a` land inside the joint limits.
fn clamped(task: &QuadrupedReach, action: &[f32]) -> [f32; ACT_DIM] {
    let q = task.joint_positions();
    std::array::from_fn(|i| {
        let a = action[i].clamp(-1.0, 1.0);
        match task.core().robot.joint(JOINT_NAMES[i]).and_then(|j| j.limits) {
            Some([lo, hi]) => ((q[i] + ACTION_SCALE * a).clamp(lo, hi) - q[i]) / ACTION_SCALE,
            None => a,
        }
    })
}

fn record(task: &QuadrupedReach, reward: f32, success: bool, fail: bool) -> Value {
    let (v, w) = task.base_velocity();
    let t = task.reward_terms();
    json!({
        "qpos": task.joint_positions(),
        "qvel": task.core().qd,
        "base_pos": task.base_position(),
        "base_quat": task.base_quaternion(),
        "base_linvel": v,
        "base_angvel": w,
        "foot_forces": task.foot_contact_forces(),
        "base_force": task.base_contact_force(),
        "knee_contact": t.knee_contact,
        "distance": t.distance,
        "pose_deviation": t.pose_deviation,
        "reward": reward,
        "success": success,
        "fail": fail,
    })
}

fn replay(task: &mut QuadrupedReach, knobs: &Knobs, episodes: &[Value]) -> Result<Value, Error> {
    let mut out = Vec::new();
    let mut rng = rng_for(0, Role::Sim, 0);
    for ep in episodes {
        let init = ep.get("init").ok_or("episode without `init`")?;
        let [w, x, y, z] = fixed::<4>(init, "base_quat")?;
        let state = RobotState {
            base_pose: Pose::from_parts(
                Vector::from(fixed::<3>(init, "base_pos")?),
                Rotation::from_xyzw(x, y, z, w).normalize(),
            ),
            base_linvel: Vector::from(fixed::<3>(init, "base_linvel")?),
            base_angvel: Vector::from(fixed::<3>(init, "base_angvel")?),
            qpos: fixed(init, "qpos")?,
            qvel: fixed(init, "qvel")?,
        };
        let goal = fixed::<2>(ep, "goal")?;
        let stop = ep.get("stop_on_terminate").and_then(Value::as_bool).unwrap_or(false);
        task.reset(&mut rng);
        task.set_state(&state, goal);
        knobs.apply(task);
        let mut steps = vec![record(task, 0.0, false, false)];
        for a in ep.get("actions").and_then(Value::as_array).ok_or("episode without `actions`")? {
            let a: Vec<f32> = a
                .as_array()
                .ok_or("an action is not an array")?
                .iter()
                .map(|x| x.as_f64().unwrap_or(0.0) as f32)
                .collect();
            if a.len() != ACT_DIM {
                return Err(format!("action of {} values, expected {ACT_DIM}", a.len()).into());
            }
            let a = if knobs.clamp_targets { clamped(task, &a) } else { std::array::from_fn(|i| a[i]) };
            let r = task.step(&a);
            steps.push(record(task, r.reward, r.success, r.fail));
            if stop && r.terminated {
                break;
            }
        }
        out.push(json!({ "steps": steps }));
    }
    Ok(json!({ "episodes": out }))
}

fn evaluate(task: &mut QuadrupedReach, knobs: &Knobs, p: &Value) -> Result<Value, Error> {
    let path = p.get("checkpoint").and_then(Value::as_str).ok_or("policy without `checkpoint`")?;
    let ln = p.get("layer_norm").and_then(Value::as_bool).unwrap_or(false);
    let mean_actions = p.get("mean_actions").and_then(Value::as_bool).unwrap_or(false);
    let keep = p.get("record").and_then(Value::as_bool).unwrap_or(false);
    let seed = p.get("seed").and_then(Value::as_u64).unwrap_or(0);
    let arch = Arch::paper(quadruped_reach::OBS_DIM, ACT_DIM, ln);
    let actor = load_checkpoint(Path::new(path), &arch)?.actor;
    let log_std = log_std_of(&arch, &actor).to_vec();
    let mut policy = PolicyEval::new(arch, Isa::Portable)?;
    let goals = p.get("goals").and_then(Value::as_array).ok_or("policy without `goals`")?;
    let mut rng = rng_for(seed, Role::Eval, 0);
    let mut action_rng = rng_for(seed, Role::Eval, 1);
    let standing = RobotState {
        base_pose: Pose::from_translation(Vector::new(0.0, 0.0, STANDING_HEIGHT)),
        base_linvel: Vector::ZERO,
        base_angvel: Vector::ZERO,
        qpos: STANDING_QPOS,
        qvel: [0.0; ACT_DIM],
    };
    let mut episodes = Vec::new();
    let (mut successes, mut falls, mut dist_sum) = (0u32, 0u32, 0.0f64);
    for g in goals {
        let goal: [f32; 2] = serde_json::from_value(g.clone())?;
        task.reset(&mut rng);
        task.set_state(&standing, goal);
        knobs.apply(task);
        let mut action = [0.0f32; ACT_DIM];
        let (mut actions, mut steps) = (Vec::new(), vec![record(task, 0.0, false, false)]);
        let mut n = 0;
        let (success, fail) = loop {
            let obs = task.obs().to_vec();
            let mean = policy.mean(&actor, &obs).to_vec();
            if mean_actions {
                action.copy_from_slice(&mean);
            } else {
                sample_gaussian(&mean, &log_std, &mut action_rng, &mut action);
            }
            let a = if knobs.clamp_targets { clamped(task, &action) } else { action };
            let r = task.step(&a);
            n += 1;
            if keep {
                actions.push(action.to_vec());
                steps.push(record(task, r.reward, r.success, r.fail));
            }
            if r.terminated || r.truncated {
                break (r.success, r.fail);
            }
        };
        successes += success as u32;
        falls += fail as u32;
        let d = task.reward_terms().distance;
        dist_sum += d as f64;
        let mut e = json!({
            "goal": goal, "success": success, "fail": fail, "diverged": task.core().diverged, "steps": n, "final_distance": d,
            "final_base_z": task.base_position()[2],
        });
        if keep {
            e["actions"] = json!(actions);
            e["trajectory"] = json!(steps);
        }
        episodes.push(e);
    }
    let n = goals.len().max(1) as f64;
    Ok(json!({
        "success_rate": successes as f64 / n,
        "fall_rate": falls as f64 / n,
        "mean_final_distance": dist_sum / n,
        "episodes": episodes,
    }))
}

/// µs per control step under the hold policy with a reset every 200 steps (what `cargo bench -p sim-proc`
/// times for the task's own settings), for comparing world settings; best of 3 runs of `n` steps.
fn time_hold(task: &mut QuadrupedReach, knobs: &Knobs, n: u64) -> Value {
    let mut rng = rng_for(0, Role::Sim, 0);
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        task.reset(&mut rng);
        knobs.apply(task);
        let t0 = std::time::Instant::now();
        for i in 0..n {
            let a = task.hold_action();
            let r = task.step(&a);
            if r.terminated || r.truncated || (i + 1) % 200 == 0 {
                task.reset(&mut rng);
                knobs.apply(task);
            }
        }
        best = best.min(t0.elapsed().as_secs_f64() * 1e6 / n as f64);
    }
    json!({ "us_per_control_step": best, "control_steps_per_s": 1e6 / best })
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let input = args.first().ok_or("usage: replay request.json [out.json]")?;
    let request: Value = serde_json::from_str(&std::fs::read_to_string(input)?)?;
    let (mut task, knobs) = build(request.get("world").unwrap_or(&Value::Null))?;
    let result = if let Some(n) = request.get("time_hold_steps").and_then(Value::as_u64) {
        time_hold(&mut task, &knobs, n)
    } else if let Some(p) = request.get("policy") {
        evaluate(&mut task, &knobs, p)?
    } else {
        let episodes =
            request.get("episodes").and_then(Value::as_array).ok_or("request without `episodes` or `policy`")?;
        replay(&mut task, &knobs, episodes)?
    };
    let text = serde_json::to_string(&result)?;
    match args.get(1) {
        Some(path) => std::fs::write(path, text)?,
        None => println!("{text}"),
    }
    Ok(())
}
