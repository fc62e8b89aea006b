//! `sweep --status`: each run's state from its directory, joined with `squeue`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::*;
use crate::sweep::Job;

/// Where a submitted run stands in Slurm.
#[derive(Debug, Clone)]
pub(super) struct Submitted {
    /// `<array job id>_<task id>`, as squeue names it.
    pub(super) slurm_id: String,
    /// Slurm's output file of the task.
    pub(super) output: PathBuf,
}

/// Every run a sweep's submissions named, the newest submission's entry for each.
pub(super) fn submissions(stem: &str, dir: &Path) -> BTreeMap<PathBuf, Submitted> {
    let mut bases: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let name = p.file_name()?.to_str()?.strip_suffix(".jobs")?.to_string();
            let stamp = name.strip_prefix(stem)?.strip_prefix('-')?.parse().ok()?;
            Some((stamp, dir.join(name)))
        })
        .collect();
    bases.sort();
    let mut runs = BTreeMap::new();
    for (_, base) in bases {
        let (Ok(tasks), Ok(jobs)) =
            (std::fs::read_to_string(with_suffix(&base, "tasks")), std::fs::read_to_string(with_suffix(&base, "jobs")))
        else {
            continue;
        };
        let tasks: Vec<&str> = tasks.lines().collect();
        for line in jobs.lines().filter(|l| !l.starts_with('#')) {
            let f: Vec<&str> = line.split_whitespace().collect();
            let [id, first, count] = f[..] else { continue };
            let (Ok(first), Ok(count)) = (first.parse::<usize>(), count.parse::<usize>()) else { continue };
            for k in 0..count {
                let Some(run) = tasks.get(first + k) else { continue };
                let name = format!("{}-{id}_{k}.out", base.file_name().unwrap_or_default().to_string_lossy());
                runs.insert(
                    PathBuf::from(run),
                    Submitted { slurm_id: format!("{id}_{k}"), output: base.with_file_name(name) },
                );
            }
        }
    }
    runs
}

/// A task in `squeue`.
#[derive(Debug, Clone)]
pub(super) struct Queued {
    state: String,
    reason: String,
}

/// This user's array tasks in the queue, by `<array job id>_<task id>`.
pub(super) fn queue() -> Result<BTreeMap<String, Queued>, SlurmError> {
    let text = slurm_ok("squeue", &["--me", "--array", "--noheader", "--format=%F|%K|%T|%R"])?;
    let mut q = BTreeMap::new();
    for l in text.lines() {
        let f: Vec<&str> = l.trim().split('|').collect();
        if let [array, task, state, reason] = f[..] {
            q.insert(format!("{array}_{task}"), Queued { state: state.to_string(), reason: reason.to_string() });
        }
    }
    Ok(q)
}

/// The newest attempt of a run: the step it started from and when (the marker the supervisor writes
/// into each process's log, [`crate::supervisor`]).
pub(super) fn attempt_start(run: &Path) -> Option<(u64, u64)> {
    let log = std::fs::read_to_string(run.join("logs/learner-proc.log")).ok()?;
    let marker = log.lines().rev().find(|l| l.starts_with("==== streamrl: attempt"))?;
    let step = marker.split("resuming at step ").nth(1).and_then(|r| r.split(',').next()?.parse().ok()).unwrap_or(0);
    let time = marker.split("unix time ").nth(1)?.split_whitespace().next()?.parse().ok()?;
    Some((step, time))
}

/// Step of the last evaluation in a run's `eval.csv` and when the file was written (unix seconds).
pub(super) fn last_evaluation(run: &Path) -> Option<(u64, f64)> {
    let path = run.join("eval.csv");
    let text = std::fs::read_to_string(&path).ok()?;
    let step = text.lines().skip(1).filter(|l| !l.is_empty()).last()?.split(',').next()?.parse().ok()?;
    let written = std::fs::metadata(&path).ok()?.modified().ok()?;
    Some((step, written.duration_since(std::time::UNIX_EPOCH).ok()?.as_secs_f64()))
}

/// "at step N of T, R steps/s, eta E" of a running run, from its run directory (which the login node
/// sees: the processes' own progress counters are in the node's shared memory).
pub(super) fn progress(job: &Job) -> String {
    if job.kind == JobKind::Evaluate {
        return "evaluating".into();
    }
    let total = job.stream_steps();
    let Some((step, written)) = last_evaluation(&job.dir) else { return format!("starting (of {total} steps)") };
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
    let rate = attempt_start(&job.dir)
        .filter(|&(from, t)| step > from && written > t as f64)
        .map(|(from, t)| (step - from) as f64 / (written - t as f64));
    match rate {
        Some(r) => {
            let eta = (total.saturating_sub(step) as f64 / r - (now - written)).max(0.0);
            format!("at step {step} of {total}, {r:.0} steps/s, eta {}", format_duration(eta))
        }
        None => format!("at step {step} of {total}, steps/s after its next evaluation"),
    }
}

/// The last `n` non-empty lines of a file, joined with " | ".
pub(super) fn last_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

/// One line per run of the sweep: complete; running at step N with steps/s and ETA; pending (Slurm's
/// reason); failed with the last lines of its Slurm output; or not submitted. From the run directories,
/// the sweep's submissions in `<root>/slurm/` and `squeue`; a summary line first.
pub fn status(sweep_path: &Path, out: &Path, jobs: &[Job]) -> Vec<String> {
    let stem = sweep_path.file_stem().map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let submitted = submissions(&stem, &slurm_dir(out));
    let (queued, note) = match queue() {
        Ok(q) => (q, None),
        Err(e) => (BTreeMap::new(), Some(format!("(squeue not asked: {e})"))),
    };
    let width = jobs.iter().map(|j| j.label().len()).max().unwrap_or(0);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut lines = Vec::new();
    for job in jobs {
        let state = sweep::run_state(job);
        let sub = submitted.get(&job.dir);
        let q = sub.and_then(|s| queued.get(&s.slurm_id));
        let (kind, text) = match (&state, sub, q) {
            (RunState::Complete, ..) => ("complete", "complete".to_string()),
            (_, Some(s), Some(q)) if q.state == "RUNNING" || q.state == "COMPLETING" => {
                ("running", format!("running {} (slurm job {} on {})", progress(job), s.slurm_id, q.reason))
            }
            (_, Some(s), Some(q)) if q.state == "PENDING" => {
                let resumes = match sweep_resume_step(job) {
                    Some(k) => format!(", resumes from step {k}"),
                    None => String::new(),
                };
                ("pending", format!("pending {}{resumes} (slurm job {})", q.reason, s.slurm_id))
            }
            (_, Some(s), Some(q)) => {
                ("other", format!("{} {} (slurm job {})", q.state.to_lowercase(), q.reason, s.slurm_id))
            }
            (_, Some(s), None) => (
                "failed",
                format!(
                    "failed: {} (slurm job {}, no longer queued); {}: {}",
                    if state == RunState::Absent { "no run directory".to_string() } else { state.to_string() },
                    s.slurm_id,
                    s.output.display(),
                    last_lines(&s.output, 3)
                ),
            ),
            (RunState::Absent, None, _) => ("not submitted", "not submitted".to_string()),
            (_, None, _) => ("not submitted", format!("{state}, not submitted")),
        };
        *counts.entry(kind).or_default() += 1;
        lines.push(format!("{:<width$}  {text}", job.label()));
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let mut head = format!("{} runs: {}", jobs.len(), summary.join(", "));
    if let Some(n) = note {
        head = format!("{head} {n}");
    }
    lines.insert(0, head);
    lines
}

/// The step a queued run will resume from (its newest valid checkpoint).
pub(super) fn sweep_resume_step(job: &Job) -> Option<u64> {
    common::resume::newest_valid(&job.dir).step
}
