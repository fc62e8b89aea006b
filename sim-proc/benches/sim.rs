//! Control steps per second of one world on one core: `quadruped-reach` under the hold policy, next to
//! MuJoCo simulating the same URDF (`bench/mujoco_quadruped.py`) in the same command, and the
//! manipulation tasks `push-cube` and `transport-box` under the hold policy and under uniformly random
//! actions (what an untrained PPO policy sends; contacts with the cube or box happen), each as the task
//! is built (multibody joints) and, for the joint-model comparison, with impulse joints at rapier's
//! default solver settings (which do not hold these arms together; see the tasks' `JOINT_MODEL`).
//!
//! `cargo bench -p sim-proc` runs criterion on every configuration, then the MuJoCo script (if `python3`
//! with `mujoco` is available; set `MUJOCO_PYTHON` to pick another interpreter), and prints a table:
//! µs per control step (median over criterion's samples), control steps/s, and the rapier/MuJoCo cost
//! ratio for the quadruped. Targets (issue 3): ≥ 4,000 control steps/s per core for the quadruped, and
//! within 3× of MuJoCo.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use criterion::Criterion;
use nn::rng::{Role, StreamRng, rng_for};
use rand::RngExt;
use sim_proc::Env;
use sim_proc::robot::JointModel;
use sim_proc::tasks::{PushCube, QuadrupedReach, Setup, Task, TransportBox, quadruped_reach};
use sim_proc::world::WorldSettings;

/// Per-sample µs per control step, as criterion measured them, by benchmark.
static SAMPLES: Mutex<Vec<(&'static str, f64)>> = Mutex::new(Vec::new());

fn env(model: JointModel) -> Env {
    let task = TaskConfig { max_episode_steps: None, ..TaskConfig::named(TaskName::QuadrupedReach) };
    Env::with_joint_model(&task, &ScenarioConfig::default(), model).expect("quadruped world")
}

/// The quadruped with impulse joints at world version 1's solver settings (before issue 22).
fn v1_env() -> Env {
    let task = QuadrupedReach::build(
        Setup { joint_model: JointModel::Impulse, physics: quadruped_reach::SOLVER_V1, ..QuadrupedReach::setup() },
        200,
    )
    .expect("quadruped world");
    Env::from_task(Box::new(task), &ScenarioConfig::default()).expect("quadruped world")
}

/// Hold-policy control steps, resetting every 200 (the episode length) as training does.
fn bench_model(c: &mut Criterion, name: &'static str, model: JointModel) {
    bench_env(c, name, env(model));
}

fn bench_env(c: &mut Criterion, name: &'static str, mut env: Env) {
    let mut rng = rng_for(0, Role::Sim, 0);
    env.reset(&mut rng);
    let mut steps = 0u32;
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let t0 = Instant::now();
            for _ in 0..iters {
                let a = env.hold_action();
                let o = env.step(&a);
                steps += 1;
                if o.terminated || o.truncated || steps >= 200 {
                    env.reset(&mut rng);
                    steps = 0;
                }
            }
            let dt = t0.elapsed();
            SAMPLES.lock().unwrap().push((name, dt.as_secs_f64() * 1e6 / iters as f64));
            dt
        })
    });
}

/// What the manipulation benchmarks send.
#[derive(Clone, Copy)]
enum Policy {
    /// Drive back to the reset keyframe ([`Env::hold_action`]).
    Hold,
    /// Uniform in [−1, 1] per action entry.
    Random,
}

/// How a manipulation world is built.
#[derive(Clone, Copy)]
enum Build {
    /// As the task is ([`Env::new`]: multibody joints, the task's solver settings).
    Task,
    /// Impulse joints at rapier's default solver settings (4 substeps × 1 PGS pass), the joint-model
    /// alternative at its own best speed/accuracy point.
    Impulse,
}

fn manipulation_env(task: TaskName, build: Build) -> Env {
    let config = TaskConfig { max_episode_steps: None, ..TaskConfig::named(task) };
    let scenario = ScenarioConfig::default();
    let settings = WorldSettings::default();
    let steps = config.max_episode_steps();
    let built: Box<dyn Task> = match (build, task) {
        (Build::Task, _) => return Env::new(&config, &scenario).expect("world"),
        (Build::Impulse, TaskName::PushCube) => Box::new(
            PushCube::build(Setup { joint_model: JointModel::Impulse, physics: settings, ..PushCube::setup() }, steps)
                .expect("world"),
        ),
        (Build::Impulse, _) => Box::new(
            TransportBox::build(
                Setup { joint_model: JointModel::Impulse, physics: settings, ..TransportBox::setup() },
                steps,
            )
            .expect("world"),
        ),
    };
    Env::from_task(built, &scenario).expect("world")
}

/// Control steps of a manipulation task under `policy`, resetting at episode ends (its registered
/// length) as training does.
fn bench_task(c: &mut Criterion, name: &'static str, task: TaskName, build: Build, policy: Policy) {
    let mut env = manipulation_env(task, build);
    let mut rng = rng_for(0, Role::Sim, 0);
    let mut actions: StreamRng = rng_for(0, Role::Learner, 0);
    let mut a = vec![0.0f32; env.act_dim()];
    env.reset(&mut rng);
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let t0 = Instant::now();
            for _ in 0..iters {
                match policy {
                    Policy::Hold => a.copy_from_slice(&env.hold_action()),
                    Policy::Random => a.iter_mut().for_each(|x| *x = actions.random::<f32>() * 2.0 - 1.0),
                }
                let o = env.step(&a);
                if o.terminated || o.truncated {
                    env.reset(&mut rng);
                }
            }
            let dt = t0.elapsed();
            SAMPLES.lock().unwrap().push((name, dt.as_secs_f64() * 1e6 / iters as f64));
            dt
        })
    });
}

const MANIPULATION: [(&str, TaskName, Build, Policy); 8] = [
    ("push_cube/hold/multibody", TaskName::PushCube, Build::Task, Policy::Hold),
    ("push_cube/hold/impulse-4it", TaskName::PushCube, Build::Impulse, Policy::Hold),
    ("push_cube/random/multibody", TaskName::PushCube, Build::Task, Policy::Random),
    ("push_cube/random/impulse-4it", TaskName::PushCube, Build::Impulse, Policy::Random),
    ("transport_box/hold/multibody", TaskName::TransportBox, Build::Task, Policy::Hold),
    ("transport_box/hold/impulse-4it", TaskName::TransportBox, Build::Impulse, Policy::Hold),
    ("transport_box/random/multibody", TaskName::TransportBox, Build::Task, Policy::Random),
    ("transport_box/random/impulse-4it", TaskName::TransportBox, Build::Impulse, Policy::Random),
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn mujoco_baseline() -> Result<serde_json::Value, String> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/mujoco_quadruped.py");
    let python = std::env::var("MUJOCO_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = std::process::Command::new(&python)
        .args([script, "--json"])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("{script} failed: {}", err.lines().last().unwrap_or("")));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).map_err(|e| format!("{script}: unreadable output ({e}): {text}"))
}

fn main() {
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(30)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(6));
    bench_model(&mut c, "quadruped_reach/hold/impulse", JointModel::Impulse);
    bench_model(&mut c, "quadruped_reach/hold/multibody", JointModel::Multibody);
    bench_env(&mut c, "quadruped_reach/hold/impulse-v1", v1_env());
    for (name, task, build, policy) in MANIPULATION {
        bench_task(&mut c, name, task, build, policy);
    }
    c.final_summary();

    let samples = std::mem::take(&mut *SAMPLES.lock().unwrap());
    let us = |name: &str| median(samples.iter().filter(|(n, _)| *n == name).map(|(_, v)| *v).collect());
    let impulse = us("quadruped_reach/hold/impulse");
    let multibody = us("quadruped_reach/hold/multibody");
    let v1 = us("quadruped_reach/hold/impulse-v1");
    println!("\nquadruped-reach, hold policy, one world, one core (median of criterion samples)");
    println!("{:<34} {:>14} {:>16} {:>12}", "engine", "µs/ctrl step", "ctrl steps/s", "vs MuJoCo");
    let mj = mujoco_baseline();
    let mj_us = mj.as_ref().ok().and_then(|v| v["us_per_control_step"].as_f64());
    let ratio = |x: f64| mj_us.map_or("-".to_string(), |m| format!("{:.2}×", x / m));
    if impulse.is_finite() {
        println!(
            "{:<34} {:>14.1} {:>16.0} {:>12}",
            "rapier 0.36, impulse joints",
            impulse,
            1e6 / impulse,
            ratio(impulse)
        );
    }
    if v1.is_finite() {
        println!("{:<34} {:>14.1} {:>16.0} {:>12}", "rapier 0.36, impulse, world v1", v1, 1e6 / v1, ratio(v1));
    }
    if multibody.is_finite() {
        println!(
            "{:<34} {:>14.1} {:>16.0} {:>12}",
            "rapier 0.36, multibody",
            multibody,
            1e6 / multibody,
            ratio(multibody)
        );
    }
    match &mj {
        Ok(v) => {
            let m = mj_us.unwrap_or(f64::NAN);
            let engine = v["engine"].as_str().unwrap_or("mujoco");
            println!("{:<34} {:>14.1} {:>16.0} {:>12}", format!("{engine} (Python loop)"), m, 1e6 / m, "1.00×");
            if let Some(e) = v["us_per_control_step_mj_step_only"].as_f64() {
                println!("{:<34} {:>14.1} {:>16.0} {:>12}", "  of which inside mj_step", e, 1e6 / e, "-");
                println!(
                    "rapier impulse / MuJoCo cost: {:.2}× (whole loop), {:.2}× (mj_step only)",
                    impulse / m,
                    impulse / e
                );
            }
        }
        Err(e) => println!("MuJoCo baseline unavailable: {e}"),
    }
    if impulse.is_finite() {
        let target = if 1e6 / impulse >= 4000.0 { "meets" } else { "MISSES" };
        println!("target ≥ 4,000 control steps/s per core: impulse joints {target} it");
    }

    println!("\nmanipulation tasks, one world, one core (median of criterion samples; multibody is the tasks' model)");
    println!("{:<34} {:>14} {:>16}", "task/policy/joints", "µs/ctrl step", "ctrl steps/s");
    for (name, ..) in MANIPULATION {
        let t = us(name);
        if t.is_finite() {
            println!("{name:<34} {t:>14.1} {:>16.0}", 1e6 / t);
        }
    }
}
