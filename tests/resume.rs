//! End-to-end tests of long-stream survival with the real binaries: checkpoint and `--resume` after a
//! kill or a clean shutdown, damaged checkpoints, the supervisor's restart policy and the divergence
//! guard. Every interrupted run must end bit-identical to an uninterrupted run of the same config.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

use common::resume::{Part, list_steps, part_path};

mod support;
use support::{pids_named, scratch, streamrl};

/// A 6000-step quadruped run, broken leg from 1500, evaluations and checkpoints every 1000 steps.
fn config(dir: &Path, name: &str, overlap: bool, extra: &str) -> PathBuf {
    config_with(dir, name, "adaptive-obgd", overlap, extra)
}

fn config_with(dir: &Path, name: &str, method: &str, overlap: bool, extra: &str) -> PathBuf {
    let tables = format!("[pipeline]\noverlap = {overlap}\n\n{extra}");
    support::broken_leg_config(dir, name, 5, 6000, &format!("method = \"{method}\""), &tables)
}

fn run(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(streamrl());
    cmd.args(args).stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("running streamrl")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every column of eval.csv but the trailing wall time.
fn deterministic_columns(eval_csv: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(eval_csv).unwrap_or_else(|e| panic!("{}: {e}", eval_csv.display()));
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// An uninterrupted run of `cfg` into `<dir>/reference`; returns its run directory.
fn reference(dir: &Path, cfg: &Path, name: &str) -> PathBuf {
    let out = dir.join("reference");
    let r = run(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"], &[]);
    assert!(r.status.success(), "reference run failed: {}", stderr(&r));
    let d = out.join(name).join("5");
    assert_eq!(deterministic_columns(&d.join("eval.csv")).len(), 1 + 7, "reference has every evaluation");
    assert!(!d.join("checkpoints").exists(), "a complete run keeps no resume checkpoints");
    d
}

/// The run in `got` ended exactly as the reference: same evaluations (each once), episodes, weights.
fn assert_same_as(got: &Path, reference: &Path) {
    assert_eq!(
        deterministic_columns(&got.join("eval.csv")),
        deterministic_columns(&reference.join("eval.csv")),
        "eval.csv differs from the uninterrupted run"
    );
    assert_eq!(
        std::fs::read(got.join("episodes.csv")).unwrap(),
        std::fs::read(reference.join("episodes.csv")).unwrap(),
        "episodes.csv differs from the uninterrupted run"
    );
    assert_eq!(
        std::fs::read(got.join("final.safetensors")).unwrap(),
        std::fs::read(reference.join("final.safetensors")).unwrap(),
        "final weights differ from the uninterrupted run"
    );
    let summary = std::fs::read_to_string(got.join("run.json")).unwrap();
    assert!(summary.contains("\"complete\""), "{summary}");
}

/// PID of the process `name` running for `run_dir`.
fn pid_of(name: &str, run_dir: &Path) -> Option<i32> {
    pids_named(name, run_dir).first().copied()
}

/// Wait until the run has a learner checkpoint at or after `step`.
fn wait_for_checkpoint(run_dir: &Path, step: u64, child: &mut Child) {
    let t0 = Instant::now();
    while list_steps(run_dir, Part::Learner).last().is_none_or(|&s| s < step) {
        assert!(child.try_wait().unwrap().is_none(), "run ended before its checkpoint at {step}");
        assert!(t0.elapsed() < Duration::from_secs(120), "no checkpoint at {step}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Who is told to stop a run.
#[derive(Clone, Copy)]
enum Stop {
    /// Ctrl-C to the supervisor.
    Supervisor,
    /// SIGTERM to the supervisor and each of its processes at once, as a batch system cancels a job.
    EveryProcess,
}

/// Wait until eval.csv has `rows` rows, then stop the run: it must stop cleanly (exit 130).
fn interrupt_after_evaluations(run_dir: &Path, rows: usize, mut sup: Child, how: Stop) {
    let t0 = Instant::now();
    while std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count() <= rows).unwrap_or(true) {
        assert!(sup.try_wait().unwrap().is_none(), "run ended before {rows} evaluations");
        assert!(t0.elapsed() < Duration::from_secs(120), "no evaluations written");
        std::thread::sleep(Duration::from_millis(5));
    }
    match how {
        Stop::Supervisor => kill(sup.id() as i32, libc::SIGINT),
        Stop::EveryProcess => {
            let children = ["sim-proc", "learner-proc", "eval-proc"]
                .map(|n| pid_of(n, run_dir).unwrap_or_else(|| panic!("{n} not running")));
            for pid in children.into_iter().chain([sup.id() as i32]) {
                kill(pid, libc::SIGTERM);
            }
        }
    }
    let o = sup.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
}

/// A step in 1000..=4000 that differs from run to run (printed, so a failure can be replayed by hand).
fn random_step() -> u64 {
    let nanos = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap().subsec_nanos() as u64;
    let step = 1000 + nanos % 3001;
    eprintln!("interrupting after step {step}");
    step
}

fn kill(pid: i32, sig: i32) {
    // SAFETY: signalling a process of this test's own run.
    unsafe { libc::kill(pid, sig) };
}

/// Kill -9 learner-proc at a random step (no restart policy: the run fails), then `--resume`.
fn killed_run_resumes_exactly(overlap: bool, damage_newest: bool) {
    let name = if overlap { "kill-overlap" } else { "kill-lockstep" };
    let dir = scratch(name);
    let cfg = config(&dir, name, overlap, "[checkpoint]\nevery = 1000");
    let reference = reference(&dir, &cfg, name);
    let out = dir.join("runs");
    let mut sup = support::spawn_run(&cfg, &out);
    let run_dir = out.join(name).join("5");
    let at = random_step();
    // To fall back past a damaged checkpoint there must be an older one.
    let first = if damage_newest { (at / 1000 * 1000).max(2000) } else { at / 1000 * 1000 };
    wait_for_checkpoint(&run_dir, first, &mut sup);
    // Somewhere in the next few hundred steps (≈ 2000 steps/s here).
    std::thread::sleep(Duration::from_millis(at % 1000 / 3));
    let Some(pid) = pid_of("learner-proc", &run_dir) else {
        panic!("learner-proc not running (the run finished before it could be killed)")
    };
    kill(pid, libc::SIGKILL);
    let o = sup.wait_with_output().unwrap();
    assert!(!o.status.success() && stderr(&o).contains("learner-proc died"), "{}", stderr(&o));
    let newest = *list_steps(&run_dir, Part::Learner).last().unwrap();
    if damage_newest {
        let p = part_path(&run_dir, newest, Part::Learner);
        let mut bytes = std::fs::read(&p).unwrap();
        let i = bytes.len() / 2;
        bytes[i] ^= 0x10;
        std::fs::write(&p, bytes).unwrap();
    }
    let r = run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"], &[]);
    let err = stderr(&r);
    assert!(r.status.success(), "resumed run failed: {err}");
    if damage_newest {
        assert!(err.contains("checksum") && err.contains("using an older one"), "no warning about the damage: {err}");
    }
    assert!(err.contains("resuming") && err.contains("from step"), "{err}");
    assert_same_as(&run_dir, &reference);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn killed_lockstep_run_resumes_bit_for_bit() {
    killed_run_resumes_exactly(false, false);
}

#[test]
fn killed_overlapped_run_resumes_bit_for_bit_past_a_damaged_checkpoint() {
    killed_run_resumes_exactly(true, true);
}

/// Stop a run, check that it checkpointed the current step in both learner and world, resume it.
fn clean_shutdown_resumes_exactly(name: &str, how: Stop) {
    let dir = scratch(name);
    // No periodic checkpoints: only the one the shutdown writes.
    let cfg = config(&dir, name, false, "[checkpoint]\nevery = 0");
    let reference = reference(&dir, &cfg, name);
    let out = dir.join("runs");
    let sup = support::spawn_run(&cfg, &out);
    let run_dir = out.join(name).join("5");
    interrupt_after_evaluations(&run_dir, 2, sup, how);
    let steps = list_steps(&run_dir, Part::Learner);
    assert_eq!(steps.len(), 1, "one shutdown checkpoint: {steps:?}");
    assert_eq!(list_steps(&run_dir, Part::Sim), steps, "the world saved the same step");
    let r = run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"], &[]);
    assert!(r.status.success(), "resumed run failed: {}", stderr(&r));
    assert!(stderr(&r).contains(&format!("from step {}", steps[0])), "{}", stderr(&r));
    assert_same_as(&run_dir, &reference);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn clean_shutdown_checkpoints_the_current_step_and_resumes_exactly() {
    clean_shutdown_resumes_exactly("shutdown", Stop::Supervisor);
}

/// The children leave the stopping to the supervisor, so a signal to every process (a Slurm cancel or
/// preemption) is the same clean shutdown, not a sim-proc that exits before saving the world's state.
#[test]
fn signalling_every_process_at_once_is_a_clean_shutdown() {
    clean_shutdown_resumes_exactly("shutdown-all", Stop::EveryProcess);
}

#[test]
fn on_failure_policy_restarts_after_a_kill_and_finishes_exactly() {
    let dir = scratch("restart");
    let extra = "[checkpoint]\nevery = 1000\n\n[supervisor]\nrestart = \"on-failure\"\nbackoff_ms = 100";
    let cfg = config(&dir, "restart", false, extra);
    let reference = reference(&dir, &cfg, "restart");
    let out = dir.join("runs");
    let mut sup = support::spawn_run(&cfg, &out);
    let run_dir = out.join("restart/5");
    wait_for_checkpoint(&run_dir, random_step() / 1000 * 1000, &mut sup);
    let names = ["sim-proc", "learner-proc", "eval-proc"];
    let pipeline = || names.map(|n| pid_of(n, &run_dir));
    for victim in 0..names.len() {
        let before = pipeline();
        let pid = before[victim].unwrap_or_else(|| panic!("{} not running", names[victim]));
        kill(pid, libc::SIGKILL);
        // The next victim belongs to the restarted pipeline: wait for three new processes.
        let t0 = Instant::now();
        while !pipeline().iter().zip(&before).all(|(now, old)| now.is_some() && now != old) {
            assert!(t0.elapsed() < Duration::from_secs(30), "the pipeline was not restarted after {}", names[victim]);
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let o = sup.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "restarted run failed: {err}");
    assert!(err.contains("sim-proc died") && err.contains("restart 1 of 3"), "{err}");
    assert!(err.contains("learner-proc died") && err.contains("restart 2 of 3"), "{err}");
    assert!(err.contains("eval-proc died") && err.contains("restart 3 of 3"), "{err}");
    assert_same_as(&run_dir, &reference);
    let summary = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(summary.contains("\"restarts\": 3"), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn divergence_stops_the_learner_naming_step_and_quantity_and_is_not_restarted() {
    let dir = scratch("diverge");
    let extra = "[checkpoint]\nevery = 1000\n\n[supervisor]\nrestart = \"on-failure\"\nbackoff_ms = 100";
    let cfg = config(&dir, "diverge", false, extra);
    let out = dir.join("runs");
    let args = ["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    let r = run(&args, &[("STREAMRL_INJECT_NAN_AT", "2500")]);
    let err = stderr(&r);
    assert!(!r.status.success(), "a diverged run succeeded");
    assert!(err.contains("learner-proc died (exit code 3)") && !err.contains("restart 1"), "{err}");
    assert!(err.contains("step 2501: non-finite TD error"), "the error does not name step and quantity: {err}");
    let run_dir = out.join("diverge/5");
    // Nothing non-finite reached the results; the last good checkpoint is intact.
    let evals = std::fs::read_to_string(run_dir.join("eval.csv")).unwrap();
    assert!(!evals.to_lowercase().contains("nan"), "{evals}");
    assert_eq!(list_steps(&run_dir, Part::Learner).last(), Some(&2000));
    assert_eq!(common::resume::newest_valid(&run_dir).step, Some(2000));
    // With every checkpoint damaged, --resume refuses (a long run's progress is never dropped silently).
    let saved: Vec<(PathBuf, Vec<u8>)> = list_steps(&run_dir, Part::Learner)
        .into_iter()
        .map(|k| part_path(&run_dir, k, Part::Learner))
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    for (p, bytes) in &saved {
        std::fs::write(p, &bytes[..bytes.len() - 1]).unwrap();
    }
    let r = run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"], &[]);
    assert!(!r.status.success() && stderr(&r).contains("no usable checkpoint"), "{}", stderr(&r));
    for (p, bytes) in &saved {
        std::fs::write(p, bytes).unwrap();
    }
    // Resumed without the fault, it finishes as an uninterrupted run.
    let reference = reference(&dir, &cfg, "diverge");
    let r = run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"], &[]);
    assert!(r.status.success(), "resumed run failed: {}", stderr(&r));
    assert_same_as(&run_dir, &reference);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C a run of `method` after its second evaluation, `--resume` it, compare with an uninterrupted run.
fn interrupted_method_resumes_exactly(method: &str) {
    let name = format!("method-{}", method.replace('+', "-"));
    let dir = scratch(&name);
    let cfg = config_with(&dir, &name, method, false, "");
    let reference = reference(&dir, &cfg, &name);
    let out = dir.join("runs");
    let sup = support::spawn_run(&cfg, &out);
    let run_dir = out.join(&name).join("5");
    interrupt_after_evaluations(&run_dir, 2, sup, Stop::Supervisor);
    assert!(run_dir.join("interrupted.safetensors").exists(), "{method}: no weights saved at the interruption");
    let r = run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"], &[]);
    assert!(r.status.success(), "{method}: resumed run failed: {}", stderr(&r));
    assert_same_as(&run_dir, &reference);
    // The complete run keeps no stale weights of its interruption, and each process's log keeps the
    // lines of both attempts.
    assert!(!run_dir.join("interrupted.safetensors").exists(), "{method}: stale interrupted.safetensors");
    for p in ["sim-proc", "learner-proc", "eval-proc"] {
        let log = std::fs::read_to_string(run_dir.join("logs").join(format!("{p}.log"))).unwrap();
        assert!(
            log.contains("attempt 1, from the beginning") && log.contains("attempt 1, resuming at step"),
            "{method}: {p}.log lost an attempt:\n{log}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_method_resumes_exactly_cbp_ln_adam_ppo() {
    // CBP (unit ages, utilities, its RNG), LayerNorm parameters, Adam's moments and factored gradient,
    // and PPO's half-filled rollout must all survive the checkpoint.
    for method in ["adaptive-obgd+cbp", "adaptive-obgd+ln", "adam", "ppo"] {
        interrupted_method_resumes_exactly(method);
    }
}
