//! Where a job's run directory stands, read from its committed files, and what can be done with it:
//! skipped, resumed from a checkpoint, or cleared and restarted.

use std::fmt;
use std::fs::File;
use std::path::Path;

use anyhow::{Context, bail};
use common::config::RunConfig;

use super::{Job, JobKind};
use crate::metrics::read_eval_csv;
use crate::run_dir::{RunMode, RunRecord, RunStatus};

/// Where a job's run directory stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunState {
    /// No run directory yet.
    Absent,
    /// Complete with the same config: skipped.
    Complete,
    /// Started but not complete (why): cleared and rerun.
    Incomplete(String),
    /// Complete, but with another config than the sweep's now (the first difference): kept unless
    /// `--rerun-changed`.
    Changed(String),
}

impl fmt::Display for RunState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunState::Absent => write!(f, "new"),
            RunState::Complete => write!(f, "complete"),
            RunState::Incomplete(why) => write!(f, "incomplete ({why})"),
            RunState::Changed(why) => write!(f, "complete with another config ({why})"),
        }
    }
}

/// The first line where two resolved configs differ, for messages.
fn first_difference(saved: &str, now: &str) -> String {
    let strip = |t: &str| t.lines().filter(|l| !l.starts_with('#')).map(str::to_string).collect::<Vec<_>>();
    let (a, b) = (strip(saved), strip(now));
    for i in 0..a.len().max(b.len()) {
        let (x, y) = (a.get(i).map_or("", String::as_str), b.get(i).map_or("", String::as_str));
        if x != y {
            return format!("saved `{x}`, sweep `{y}`");
        }
    }
    "same text".into()
}

/// Classify `job`'s run directory from the files that are committed: `config.toml`, `run.json` and
/// `eval.csv`.
pub fn run_state(job: &Job) -> RunState {
    let dir = &job.dir;
    if !dir.exists() {
        return RunState::Absent;
    }
    let record = match RunRecord::read(dir) {
        Ok(Some(r)) => r,
        Ok(None) => return RunState::Incomplete("no run.json".into()),
        Err(e) => return RunState::Incomplete(format!("{e:#}")),
    };
    if record.status != RunStatus::Complete {
        return RunState::Incomplete(format!("status {}", record.status));
    }
    if (record.mode == RunMode::Evaluate) != (job.kind == JobKind::Evaluate) {
        return RunState::Incomplete(format!("run.json mode {} is not this job's", record.mode));
    }
    let expected = job.expected_steps();
    match read_eval_csv(&dir.join("eval.csv")) {
        Err(e) => return RunState::Incomplete(e.to_string()),
        Ok(rows) if rows.iter().map(|r| r.step).ne(expected.iter().copied()) => {
            return RunState::Incomplete(format!("eval.csv has {} of {} evaluations", rows.len(), expected.len()));
        }
        Ok(_) => {}
    }
    if let Some(why) = record.stale_world(job.cfg.task.name) {
        return RunState::Changed(why);
    }
    let now = job.cfg.to_toml();
    match std::fs::read_to_string(dir.join("config.toml")) {
        Err(_) => RunState::Incomplete("no config.toml".into()),
        Ok(saved) => match RunConfig::from_toml(&saved, &dir.join("config.toml")) {
            Ok(cfg) if cfg == job.cfg => RunState::Complete,
            Ok(_) => RunState::Changed(first_difference(&saved, &now)),
            Err(e) => RunState::Changed(format!("saved config.toml does not load: {e}")),
        },
    }
}

/// Remove everything in a run directory (but its lock file) so the run starts from scratch; refuses
/// when another streamrl holds the directory's lock.
pub fn clear_run_dir(dir: &Path) -> anyhow::Result<()> {
    let lock_path = dir.join("run.lock");
    let lock = File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    if lock.try_lock().is_err() {
        bail!("{} is in use by another streamrl run", dir.display());
    }
    // The status record goes last: until the results are gone, the directory still says whose they were
    // (so nobody sees the old eval.csv under a directory without its run.json).
    let status = dir.join("run.json");
    let mut entries = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        if p != lock_path && p != status {
            entries.push(p);
        }
    }
    entries.extend(Some(status).filter(|s| s.exists()));
    for p in entries {
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(())
}

/// The step an incomplete run in `dir` can continue from: its newest usable checkpoint, if its saved
/// config is this job's.
pub(super) fn resume_step(job: &Job) -> Option<u64> {
    let saved = std::fs::read_to_string(job.dir.join("config.toml")).ok()?;
    let same = RunConfig::from_toml(&saved, &job.dir.join("config.toml")).is_ok_and(|c| c == job.cfg);
    if !same || job.kind != JobKind::Learn {
        return None;
    }
    common::resume::newest_valid(&job.dir).step
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::{scratch, write_config};
    use crate::sweep::{SweepFile, plan};

    /// Write the three committed files of a finished run of `job` by hand.
    fn fake_run(job: &Job, status: &str, rows: &[u64]) {
        fake_run_in(job, status, rows, &sim_proc::tasks::world_version(job.cfg.task.name));
    }

    /// [`fake_run`] made in `world` ("" for a run.json without provenance).
    fn fake_run_in(job: &Job, status: &str, rows: &[u64], world: &str) {
        std::fs::create_dir_all(&job.dir).unwrap();
        std::fs::write(job.dir.join("config.toml"), format!("# resolved\n{}", job.cfg.to_toml())).unwrap();
        let mode = if job.kind == JobKind::Evaluate { "evaluate" } else { "three-process" };
        let provenance =
            if world.is_empty() { String::new() } else { format!(", \"provenance\": {{\"world\": \"{world}\"}}") };
        let record = format!(
            "{{\"status\": \"{status}\", \"steps\": 30, \"wall_seconds\": 1.0, \"mode\": \"{mode}\"{provenance}}}"
        );
        std::fs::write(job.dir.join("run.json"), record).unwrap();
        let mut csv = common::records::EVAL_HEADER.to_string() + "\n";
        for s in rows {
            csv.push_str(&format!("{s},warm-start,0.5,1,2,2,0.1\n"));
        }
        std::fs::write(job.dir.join("eval.csv"), csv).unwrap();
    }

    #[test]
    fn completeness_needs_status_every_row_and_the_same_config() {
        let dir = scratch("state");
        let cfg = write_config(&dir, "st", "obgd", "broken-leg");
        let sweep = SweepFile::from_toml(
            &format!("seeds = [0]\nruns = [\"{0}\"]\nevaluate = [\"{0}\"]\n", cfg.display()),
            Path::new("s"),
        )
        .unwrap();
        let jobs = plan(&sweep, Path::new("s"), &dir.join("out")).unwrap();
        let (eval, learn) = (&jobs[0], &jobs[1]);
        assert_eq!(run_state(learn), RunState::Absent);
        fake_run(learn, "complete", &[0, 10, 20, 30]);
        assert_eq!(run_state(learn), RunState::Complete);
        fake_run(learn, "complete", &[0, 10, 20]);
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("3 of 4")));
        fake_run(learn, "interrupted", &[0, 10, 20, 30]);
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("interrupted")));
        fake_run(learn, "complete", &[0, 10, 20, 30]);
        std::fs::remove_file(learn.dir.join("run.json")).unwrap();
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("run.json")));
        // The same config made in another world version, or before versions were recorded.
        fake_run_in(learn, "complete", &[0, 10, 20, 30], "quadruped-reach/1");
        assert!(matches!(run_state(learn), RunState::Changed(w) if w.contains("made in world quadruped-reach/1")));
        fake_run_in(learn, "complete", &[0, 10, 20, 30], "");
        assert!(matches!(run_state(learn), RunState::Changed(w) if w.contains("made in world quadruped-reach/1")));
        // The same files with another config: complete, but not this sweep's run.
        let mut other = learn.clone();
        other.cfg.eval.episodes = 3;
        fake_run(&other, "complete", &[0, 10, 20, 30]);
        assert!(
            matches!(run_state(learn), RunState::Changed(w) if w.contains("episodes = 3")),
            "{:?}",
            run_state(learn)
        );
        // An evaluate-only run: one row at start + 1, and run.json must say so.
        fake_run(eval, "complete", &[11]);
        assert_eq!(run_state(eval), RunState::Complete);
        let mut as_learn = eval.clone();
        as_learn.kind = JobKind::Learn;
        fake_run(&as_learn, "complete", &[11]);
        assert!(matches!(run_state(eval), RunState::Incomplete(w) if w.contains("mode")));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn clearing_keeps_only_the_lock_and_respects_it() {
        let dir = scratch("clear");
        let run = dir.join("x/0");
        std::fs::create_dir_all(run.join("logs")).unwrap();
        std::fs::write(run.join("eval.csv"), "x").unwrap();
        std::fs::write(run.join("logs/sim-proc.log"), "x").unwrap();
        clear_run_dir(&run).unwrap();
        let left: Vec<_> = std::fs::read_dir(&run).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["run.lock"]);
        std::fs::write(run.join("eval.csv"), "x").unwrap();
        let held = File::create(run.join("run.lock")).unwrap();
        held.try_lock().unwrap();
        let e = clear_run_dir(&run).unwrap_err().to_string();
        assert!(e.contains("in use"), "{e}");
        assert!(run.join("eval.csv").exists(), "a locked directory is not touched");
        drop(held);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
