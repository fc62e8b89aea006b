//! `streamrl sweep --slurm` against a real Slurm (a one-host cluster, tests/support/slurm.rs): a sweep of
//! 2 configs × 2 seeds submitted as job arrays (split in two by `MaxArraySize = 3`), one task requeued by
//! `scontrol requeue` and one stopped by the time-limit signal mid-run, both resuming from their
//! checkpoints; `--status` followed throughout; the report's tables equal a local sweep's, byte for byte.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

mod support;
use support::slurm::Cluster;
use support::{deterministic_columns, scratch, streamrl};

// Long enough that a requeue or signal sent after the first checkpoint still lands before the
// learner is done, on an idle host (≈ 2000 steps/s: 20,000 steps were done before the requeue landed)
// as on a loaded one, where slurmd may take seconds to deliver it.
const STEPS: u64 = 40_000;
const EVERY: u64 = 1000;
const METHODS: [&str; 2] = ["obgd", "adaptive-obgd"];

fn write_config(dir: &Path, method: &str) {
    let text = format!(
        "experiment = \"sl-broken-leg-{method}\"\nseed = 0\nsteps = {STEPS}\n\n[task]\nname = \"quadruped-reach\"\n\n\
         [scenario]\npreset = \"broken-leg\"\nstart = 3000\n\n[learner]\nmethod = \"{method}\"\n\n\
         [eval]\nevery = {EVERY}\nepisodes = 2\n\n[checkpoint]\nevery = 500\n"
    );
    std::fs::write(dir.join(format!("broken-leg-{method}.toml")), text).unwrap();
}

/// `streamrl <args>` in `cwd` with the cluster's clients; (success, stdout, stderr).
fn streamrl_in(cluster: &Cluster, cwd: &Path, args: &[&str]) -> (bool, String, String) {
    let out = cluster.command(streamrl()).args(args).current_dir(cwd).output().expect("running streamrl");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn streamrl_ok(cluster: &Cluster, cwd: &Path, args: &[&str]) -> (String, String) {
    let (ok, stdout, stderr) = streamrl_in(cluster, cwd, args);
    assert!(ok, "streamrl {args:?} failed:\n{stderr}");
    (stdout, stderr)
}

fn complete(run: &Path) -> bool {
    std::fs::read_to_string(run.join("run.json")).is_ok_and(|t| t.contains("\"complete\""))
}

fn eval_rows(run: &Path) -> usize {
    std::fs::read_to_string(run.join("eval.csv")).map_or(0, |t| t.lines().count().saturating_sub(1))
}

/// The Slurm state of one array task (empty once it left the queue).
fn task_state(cluster: &Cluster, id: &str) -> String {
    let out = cluster.command("squeue").args(["--noheader", "--array", "--format=%i %T %A %r"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.lines().find(|l| l.split_whitespace().next() == Some(id)).unwrap_or_default().to_string()
}

/// A requeued task waits out Slurm's requeue delay (BeginTime, two minutes) unless told to start now,
/// which the sweep loop does as soon as Slurm allows it, without holding up the loop's other checks.
struct Restart {
    id: String,
    asked: Instant,
    /// The second at which the task was first seen pending after its requeue.
    pending_since: Option<u64>,
}

impl Restart {
    fn new(id: String) -> Self {
        Restart { id, asked: Instant::now(), pending_since: None }
    }

    /// Start the task now if it may start (true when done). Not before its last attempt has ended
    /// (its slurmstepd gone) and a second has passed since it was seen pending: slurmd revokes the
    /// job's credential at the requeue, with a time in whole seconds, and refuses a launch whose
    /// credential is not newer ("Job credential revoked"; the task then leaves the queue).
    fn try_start(&mut self, cluster: &Cluster) -> bool {
        let now = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap().as_secs();
        let state = task_state(cluster, &self.id);
        assert!(self.asked.elapsed() < Duration::from_secs(120), "{} was not requeued: {state:?}", self.id);
        if !(state.contains("PENDING") && state.contains("BeginTime")) {
            return false;
        }
        let since = *self.pending_since.get_or_insert(now);
        let job = state.split_whitespace().nth(2).unwrap_or_default();
        if now <= since || slurmstepd_of(job) {
            return false;
        }
        cluster.run("scontrol", &["update", &format!("JobId={}", self.id), "StartTime=now"]);
        eprintln!("started {} again", self.id);
        true
    }
}

/// Whether a slurmstepd of job `job` (Slurm's numeric id) is running.
fn slurmstepd_of(job: &str) -> bool {
    let needle = format!("[{job}.");
    std::fs::read_dir("/proc").unwrap().flatten().any(|e| {
        std::fs::read(e.path().join("cmdline")).is_ok_and(|c| {
            String::from_utf8_lossy(&c).starts_with("slurmstepd: ") && String::from_utf8_lossy(&c).contains(&needle)
        })
    })
}

#[test]
fn a_sweep_on_slurm_survives_requeues_reports_its_status_and_matches_the_local_sweep() {
    let dir = scratch("slurm");
    // MaxArraySize 3: the four runs go out as two arrays.
    let cluster = Cluster::start(&dir.join("cluster"), "MaxArraySize=3\nKillWait=30\n");
    for m in METHODS {
        write_config(&dir, m);
    }
    let d = dir.display();
    std::fs::write(
        dir.join("tiny.toml"),
        format!(
            "seeds = [0, 1]\nscenarios = [\"broken-leg\"]\n\
             runs = [\"{d}/{{scenario}}-obgd.toml\", \"{d}/{{scenario}}-adaptive-obgd.toml\"]\n\
             [slurm]\ncpus_per_task = 1\nmax_running = 2\n"
        ),
    )
    .unwrap();
    let (local, remote) = (dir.join("local"), dir.join("cluster-out"));
    let runs: Vec<PathBuf> =
        [0, 1].iter().flat_map(|s| METHODS.map(|m| format!("sl-broken-leg-{m}/{s}"))).map(PathBuf::from).collect();

    // The same sweep on this machine, the reference.
    let t0 = Instant::now();
    streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "local", "--jobs", "2", "--quiet"]);
    eprintln!("local sweep: {:.1}s", t0.elapsed().as_secs_f64());

    // A dry run prints the batch script and submits nothing.
    let (script, _) =
        streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--slurm", "--dry-run"]);
    assert!(script.starts_with("#!/bin/bash\n") && script.contains("#SBATCH --cpus-per-task=1\n"), "{script}");
    assert!(!remote.join("slurm").exists(), "a dry run wrote {}", remote.join("slurm").display());
    assert!(cluster.run("squeue", &["--noheader"]).is_empty(), "a dry run submitted");

    // Errors that name their cause: Slurm's own message for a rejected submission; an out directory
    // that cannot be created (a file where a directory should be: root may write anywhere else).
    let (ok, _, err) =
        streamrl_in(&cluster, &dir, &["sweep", "tiny.toml", "--out", "rejected", "--slurm", "--partition", "nosuch"]);
    assert!(!ok && err.contains("sbatch rejected the submission of") && err.contains("invalid partition"), "{err}");
    let (status, _) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "rejected", "--status"]);
    assert!(status.starts_with("4 runs: 4 not submitted\n"), "{status}");
    std::fs::write(dir.join("a-file"), "").unwrap();
    let (ok, _, err) = streamrl_in(&cluster, &dir, &["sweep", "tiny.toml", "--out", "a-file/out", "--slurm"]);
    assert!(!ok && err.contains("out directory a-file/out is not writable"), "{err}");
    assert!(cluster.run("squeue", &["--noheader"]).is_empty(), "a failed submission left jobs");

    let t0 = Instant::now();
    let (_, err) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--slurm"]);
    let arrays: Vec<String> =
        err.lines().filter_map(|l| l.split("as Slurm job array ").nth(1)).map(|id| id.trim().to_string()).collect();
    assert_eq!(arrays.len(), 2, "MaxArraySize 3 splits four runs in two arrays:\n{err}");
    assert!(err.contains("tasks 0..2 as Slurm job array") && err.contains("tasks 3..3 as Slurm job array"), "{err}");
    let written: Vec<PathBuf> = std::fs::read_dir(remote.join("slurm")).unwrap().map(|e| e.unwrap().path()).collect();
    let script_path = written.iter().find(|p| p.extension().is_some_and(|e| e == "sh")).expect("the batch script");
    let submitted = std::fs::read_to_string(script_path).unwrap();
    assert!(submitted.contains("#SBATCH --cpus-per-task=1\n#SBATCH --requeue\n"), "{submitted}");
    let tasks = std::fs::read_to_string(script_path.with_extension("tasks")).unwrap();
    let listed: Vec<PathBuf> = runs.iter().map(|r| PathBuf::from("cluster-out").join(r)).collect();
    assert_eq!(tasks.lines().map(PathBuf::from).collect::<Vec<_>>(), listed, "the task list, in plan order");
    let (a, b) = (&arrays[0], &arrays[1]);
    // Submitting again at once leaves every run to its queued (or running, or complete) task.
    let (_, again) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--slurm"]);
    assert!(again.contains(", 0 to submit") && !again.contains("as Slurm job array"), "{again}");

    // Follow the sweep with --status; requeue task 0 and send task 1 the time-limit signal mid-run.
    let (requeued, signalled) = (remote.join(&runs[0]), remote.join(&runs[1]));
    let (mut did_requeue, mut did_signal) = (false, false);
    let mut seen: BTreeSet<&str> = BTreeSet::new();
    let mut restarts: Vec<Restart> = Vec::new();
    loop {
        // Run directories only move forward: what was complete before --status must be complete in
        // it, and what it calls complete must be complete after it.
        let before: Vec<bool> = runs.iter().map(|r| complete(&remote.join(r))).collect();
        let (stdout, _) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--status"]);
        let lines: Vec<&str> = stdout.lines().collect();
        assert_eq!(lines.len(), 5, "a summary and one line per run:\n{stdout}");
        for ((run, line), was_complete) in runs.iter().zip(&lines[1..]).zip(before) {
            let label = run.to_str().unwrap();
            assert!(line.starts_with(label), "runs in plan order: {line:?}");
            let state = line[label.len()..].trim_start();
            let path = remote.join(run);
            assert!(!was_complete || state == "complete", "{line}");
            if state == "complete" {
                assert!(complete(&path), "{line}");
                seen.insert("complete");
            } else if let Some(rest) = state.strip_prefix("running at step ") {
                let step: u64 = rest.split_whitespace().next().unwrap().parse().unwrap();
                assert!(step <= STEPS && step.is_multiple_of(EVERY), "an evaluation's step: {line}");
                assert!(state.contains(&format!("of {STEPS}, ")) && state.contains(" on "), "{line}");
                // A rate once the attempt has evaluated something of its own.
                if state.contains(" steps/s, eta ") {
                    seen.insert("running");
                } else {
                    assert!(state.contains("steps/s after its next evaluation"), "{line}");
                }
            } else if state.starts_with("running") {
                assert!(state.contains("(slurm job "), "{line}");
            } else if state.starts_with("pending ") {
                assert!(state.contains("(slurm job "), "{line}");
                if label == runs[3].to_str().unwrap() && state.starts_with("pending (Dependency)") {
                    // The second array waits for the first, so that max_running holds overall.
                    assert!(state.ends_with(&format!("(slurm job {b}_0)")), "{line}");
                    seen.insert("pending");
                }
                if did_requeue && path == requeued && state.contains("resumes from step") {
                    seen.insert("pending requeued");
                }
            } else if did_requeue && path == requeued && state.contains("DUE TO JOB REQUEUE") {
                // Between the requeue's cancel and its return to the queue, squeue does not list the
                // task for a moment, so its interrupted run shows as failed; the loop goes on to see
                // it pending and resumed.
                assert!(state.starts_with("failed: incomplete (status interrupted)"), "{line}");
            } else {
                panic!("unexpected status {line:?}:\n{stdout}");
            }
        }
        if !did_requeue
            && common::resume::newest_valid(&requeued).step.is_some_and(|k| k >= 1000)
            && !complete(&requeued)
        {
            // A requeue (as a preemption would): every process of the job gets SIGTERM at once; the
            // children pass theirs on to the supervisor, which stops the run cleanly.
            cluster.run("scontrol", &["requeue", &format!("{a}_0")]);
            eprintln!("{:.1}s: requeued {a}_0", t0.elapsed().as_secs_f64());
            restarts.push(Restart::new(format!("{a}_0")));
            did_requeue = true;
        }
        if !did_signal && eval_rows(&signalled) >= 2 && !complete(&signalled) {
            // What `--signal=B:USR1@…` sends before the time limit: the batch shell alone.
            cluster.run("scancel", &["--batch", "--signal=USR1", &format!("{a}_1")]);
            eprintln!("{:.1}s: sent USR1 to {a}_1", t0.elapsed().as_secs_f64());
            restarts.push(Restart::new(format!("{a}_1")));
            did_signal = true;
        }
        restarts.retain_mut(|r| !r.try_start(&cluster));
        if runs.iter().all(|r| complete(&remote.join(r))) && task_state(&cluster, &format!("{b}_0")).is_empty() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "the Slurm sweep did not finish:\n{stdout}\n{}",
            cluster.logs()
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    eprintln!("slurm sweep: {:.1}s", t0.elapsed().as_secs_f64());
    assert!(did_requeue && did_signal, "a run finished before it could be interrupted; raise STEPS");
    for s in ["pending", "running", "complete"] {
        assert!(seen.contains(s), "--status never showed a {s} run (saw {seen:?})");
    }
    let (stdout, _) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--status"]);
    assert!(stdout.starts_with("4 runs: 4 complete\n"), "{stdout}");

    // Both interrupted runs stopped cleanly and resumed from the checkpoint of that clean shutdown
    // (not from a periodic one, nor from scratch): the signalled one because only its batch shell was
    // signalled, the requeued one although Slurm signalled each of its processes at once.
    for run in [&requeued, &signalled] {
        let log = std::fs::read_to_string(run.join("logs/learner-proc.log")).unwrap();
        let clean: u64 = log
            .split("clean shutdown at update ")
            .nth(1)
            .and_then(|r| r.split(';').next()?.parse().ok())
            .unwrap_or_else(|| panic!("no clean shutdown in {}:\n{log}", run.display()));
        let attempts: Vec<_> = log.lines().filter(|l| l.starts_with("==== streamrl: attempt")).collect();
        assert!(
            attempts.len() == 2 && attempts[1].contains(&format!("resuming at step {clean},")),
            "{}: {attempts:?}",
            run.display()
        );
    }
    let outs: String = std::fs::read_dir(remote.join("slurm"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(&format!("-{a}_1.out")))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    assert!(outs.contains("stopped before the time limit; requeueing") && outs.contains("restart 1"), "{outs}");

    // Every run, interrupted or not, has the local run's evaluations; the reports are the same.
    for r in &runs {
        assert_eq!(
            deterministic_columns(&remote.join(r).join("eval.csv")),
            deterministic_columns(&local.join(r).join("eval.csv")),
            "{}",
            r.display()
        );
    }
    for (out, report) in [("local", "report-local"), ("cluster-out", "report-cluster")] {
        let (_, err) = streamrl_ok(&cluster, &dir, &["report", out, "--out", report]);
        assert!(err.contains("report of 4 runs") && !err.contains("left out"), "{err}");
    }
    for f in ["table1.md", "table1.csv", "table2.md", "table2.csv"] {
        let read = |d: &str| std::fs::read(dir.join(d).join(f)).unwrap_or_else(|e| panic!("{d}/{f}: {e}"));
        assert_eq!(read("report-cluster"), read("report-local"), "{f} differs");
    }

    // Resubmitting a complete sweep submits nothing.
    let (_, err) = streamrl_ok(&cluster, &dir, &["sweep", "tiny.toml", "--out", "cluster-out", "--slurm"]);
    assert!(
        err.contains("4 complete (skipped), 0 queued or running (left to their tasks), 0 to submit")
            && !err.contains("as Slurm job array"),
        "{err}"
    );
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_sbatch_on_path_the_submission_says_so() {
    let dir = scratch("slurm-no-sbatch");
    write_config(&dir, "obgd");
    std::fs::write(dir.join("s.toml"), format!("seeds = [0]\nruns = [\"{}/broken-leg-obgd.toml\"]\n", dir.display()))
        .unwrap();
    let out = Command::new(streamrl())
        .args(["sweep", "s.toml", "--out", "r", "--slurm"])
        .current_dir(&dir)
        .env("PATH", "/nonexistent")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("`sbatch` not found on PATH (/nonexistent)") && err.contains("slurm-client"), "{err}");
    assert!(!dir.join("r/slurm").exists(), "nothing is written without a Slurm to submit to");
    let _ = std::fs::remove_dir_all(&dir);
}
