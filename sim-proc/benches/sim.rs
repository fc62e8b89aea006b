//! Control steps per second of one `quadruped-reach` world on one core under the hold policy, next to
//! MuJoCo simulating the same URDF (`bench/mujoco_quadruped.py`) in the same command.
//!
//! `cargo bench -p sim-proc` runs criterion on both joint models, then the MuJoCo script (if `python3`
//! with `mujoco` is available; set `MUJOCO_PYTHON` to pick another interpreter), and prints a table:
//! µs per control step (median over criterion's samples), control steps/s, and the rapier/MuJoCo cost
//! ratio. Targets (issue 3): ≥ 4,000 control steps/s per core, and within 3× of MuJoCo.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::config::{ScenarioConfig, TaskConfig, TaskName};
use common::rng::{Role, rng_for};
use criterion::Criterion;
use sim_proc::Env;
use sim_proc::robot::JointModel;

/// Per-sample µs per control step, as criterion measured them, by benchmark.
static SAMPLES: Mutex<Vec<(&'static str, f64)>> = Mutex::new(Vec::new());

fn env(model: JointModel) -> Env {
    let task = TaskConfig { name: TaskName::QuadrupedReach, max_episode_steps: None };
    Env::with_joint_model(&task, &ScenarioConfig::default(), model).expect("quadruped world")
}

/// Hold-policy control steps, resetting every 200 (the episode length) as training does.
fn bench_model(c: &mut Criterion, name: &'static str, model: JointModel) {
    let mut env = env(model);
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
    c.final_summary();

    let samples = std::mem::take(&mut *SAMPLES.lock().unwrap());
    let us = |name: &str| median(samples.iter().filter(|(n, _)| *n == name).map(|(_, v)| *v).collect());
    let impulse = us("quadruped_reach/hold/impulse");
    let multibody = us("quadruped_reach/hold/multibody");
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
}
