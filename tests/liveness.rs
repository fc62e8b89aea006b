//! Liveness: a stopped (SIGSTOP) process of a run is detected within `supervisor.stall_timeout`,
//! named with what it was doing, and nothing is left behind; with `restart = "on-failure"` the run
//! resumes from its newest checkpoint and ends with the evaluations of an uninterrupted run; a long
//! legitimate phase (a batch-PPO update) is not taken for a stall.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{deterministic_columns, pids_named, scratch, streamrl};

fn config(dir: &Path, name: &str, steps: u64, learner: &str, extra: &str) -> PathBuf {
    support::broken_leg_config(dir, name, 5, steps, learner, &format!("[checkpoint]\nevery = 1000\n\n{extra}"))
}

/// Interrupts the supervisor (and so its children) if a test fails while it runs.
struct Guard(Option<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            // SAFETY: signalling our own child process.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            let _ = child.wait();
        }
    }
}

fn start(cfg: &Path, out: &Path) -> Guard {
    let child = support::spawn_run(cfg, out);
    Guard(Some(child))
}

fn evaluations(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count().saturating_sub(1)).unwrap_or(0)
}

/// The pid of `victim` once the run has written `rows` evaluations.
fn victim_pid(victim: &str, run_dir: &Path, rows: usize) -> i32 {
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(120), "the run did not get going");
        if evaluations(run_dir) >= rows
            && let Some(&pid) = pids_named(victim, run_dir).first()
        {
            return pid;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stopped_process_is_detected(victim: &str) {
    let dir = scratch(&format!("stall-{victim}"));
    let cfg = config(&dir, "stall", 5_000_000, "method = \"adaptive-obgd\"", "[supervisor]\nstall_timeout = 2");
    let out = dir.join("runs");
    let mut sup = start(&cfg, &out);
    let run_dir = out.join("stall/5");
    let pid = victim_pid(victim, &run_dir, 2);
    // SAFETY: stopping a process of our own test run.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let t0 = Instant::now();
    let child = sup.0.take().unwrap();
    let r = child.wait_with_output().unwrap();
    let took = t0.elapsed();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "the run succeeded with {victim} stopped");
    assert!(stderr.contains(&format!("{victim} stalled")), "the error does not name {victim}: {stderr}");
    assert!(stderr.contains("while "), "the error does not say what {victim} was doing: {stderr}");
    // 2 s of silence, then a kill and a clean stop of the others (≤ 3 s), with slack for a busy machine.
    assert!(took < Duration::from_secs(12), "detected only after {took:?}");
    assert!(pids_named(victim, &run_dir).is_empty(), "the stopped {victim} was left behind");
    let files = common::ipc::Namespace::for_run_dir(&run_dir).leftover_files();
    assert!(files.is_empty(), "files left behind: {files:?}");
    let summary = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(summary.contains("\"failed\""), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stopped_sim_proc_is_detected_and_named() {
    stopped_process_is_detected("sim-proc");
}

#[test]
fn a_stopped_learner_proc_is_detected_and_named() {
    stopped_process_is_detected("learner-proc");
}

#[test]
fn a_stopped_eval_proc_is_detected_and_named() {
    stopped_process_is_detected("eval-proc");
}

#[test]
fn a_stall_with_restart_on_failure_resumes_and_ends_as_an_uninterrupted_run() {
    let dir = scratch("stall-restart");
    let steps = 6000;
    let plain = config(&dir, "plain", steps, "method = \"adaptive-obgd\"", "");
    let restart = config(
        &dir,
        "restart",
        steps,
        "method = \"adaptive-obgd\"",
        "[supervisor]\nstall_timeout = 2\nrestart = \"on-failure\"\nbackoff_ms = 100",
    );
    let r = Command::new(streamrl())
        .args(["run", plain.to_str().unwrap(), "--out", dir.join("a").to_str().unwrap(), "--quiet"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let out = dir.join("b");
    let mut sup = start(&restart, &out);
    let run_dir = out.join("restart/5");
    let pid = victim_pid("learner-proc", &run_dir, 3);
    // SAFETY: stopping a process of our own test run.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let r = sup.0.take().unwrap().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "the restarted run failed: {stderr}");
    assert!(stderr.contains("learner-proc stalled") && stderr.contains("restart 1"), "{stderr}");
    assert_eq!(
        deterministic_columns(&run_dir.join("eval.csv")),
        deterministic_columns(&dir.join("a/plain/5/eval.csv")),
        "eval.csv differs from the uninterrupted run's"
    );
    let summary = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(summary.contains("\"restarts\": 1"), "{summary}");
    let log = std::fs::read_to_string(run_dir.join("logs/learner-proc.log")).unwrap();
    assert!(log.contains("attempt 1, from the beginning") && log.contains("attempt 2, resuming at step"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_long_batch_ppo_update_is_not_a_stall() {
    // One update of 4,096 samples × 10 epochs in 2 minibatches takes seconds, far above the 1 s
    // deadline; it counts progress per minibatch, so the run completes.
    let dir = scratch("stall-ppo");
    let cfg = config(
        &dir,
        "ppo",
        4200,
        "method = \"ppo\"\n\n[learner.ppo]\nnum_steps = 4096\nnum_minibatches = 2\nupdate_epochs = 10",
        "[supervisor]\nstall_timeout = 1",
    );
    let t0 = Instant::now();
    let r = Command::new(streamrl())
        .args(["run", cfg.to_str().unwrap(), "--out", dir.join("runs").to_str().unwrap(), "--quiet"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(r.status.success(), "a batch-PPO run was stopped: {}", String::from_utf8_lossy(&r.stderr));
    let latency = std::fs::read_to_string(dir.join("runs/ppo/5/latency-learner.csv")).unwrap();
    eprintln!("ppo run took {:?}; learner latencies:\n{latency}", t0.elapsed());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_late_action_makes_the_world_hold_its_targets_and_the_run_goes_on() {
    // `pipeline.action_deadline_ms`: with the learner stopped for 1.5 s, sim-proc holds the joint
    // targets once per 20 ms deadline, says so, and the run completes once the learner is back.
    let dir = scratch("late-action");
    let cfg = config(&dir, "late", 4000, "method = \"adaptive-obgd\"", "[pipeline]\naction_deadline_ms = 20");
    let out = dir.join("runs");
    let mut sup = start(&cfg, &out);
    let run_dir = out.join("late/5");
    let pid = victim_pid("learner-proc", &run_dir, 2);
    // SAFETY: stopping and continuing a process of our own test run.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(1500));
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let r = sup.0.take().unwrap().wait_with_output().unwrap();
    assert!(r.status.success(), "the run failed: {}", String::from_utf8_lossy(&r.stderr));
    let log = std::fs::read_to_string(run_dir.join("logs/sim-proc.log")).unwrap();
    assert!(log.contains("within 20 ms; holding the joint targets"), "sim-proc did not say it held: {log}");
    let latency = std::fs::read_to_string(run_dir.join("latency-sim.csv")).unwrap();
    let held: u64 = latency
        .lines()
        .find(|l| l.starts_with("sim,held_step,"))
        .and_then(|l| l.split(',').nth(2))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no held_step row in latency-sim.csv:\n{latency}"));
    // 1.5 s at one hold per ≥ 20 ms gives some tens (at most 75). Holding without waiting for the
    // deadline would give thousands (a control step is ≈ 0.4 ms). The upper bound leaves room for holds
    // a loaded host adds outside the stop.
    assert!((20..=400).contains(&held), "{held} held control steps in 1.5 s with a 20 ms deadline");
    let episodes = std::fs::read_to_string(run_dir.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() > 1, "no episodes recorded");
    let _ = std::fs::remove_dir_all(&dir);
}
