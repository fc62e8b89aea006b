//! `--stop-by`: how long a run is expected to take, from the runs the sweep has seen complete.

use common::config::{Method, TaskName};

use super::{Job, JobKind, RunState};
use crate::run_dir::RunRecord;

/// How long runs take, learned from the sweep's complete runs (their `run.json`) and from each run
/// it completes: seconds per stream step by (task, method), and seconds per evaluate-only run.
#[derive(Debug, Default)]
pub struct Durations {
    per_step: Vec<((TaskName, Method), f64)>,
    evaluations: Vec<f64>,
}

impl Durations {
    /// What the sweep's complete runs say (their `run.json`).
    pub fn of_complete(jobs: &[Job], states: &[RunState]) -> Self {
        let mut known = Durations::default();
        for (j, _) in jobs.iter().zip(states).filter(|(_, s)| **s == RunState::Complete) {
            if let Ok(Some(r)) = RunRecord::read(&j.dir) {
                match (j.kind, r.seconds_per_step()) {
                    (JobKind::Learn, Some(per_step)) => known.record(j, 1, per_step),
                    _ => known.record(j, r.steps, r.wall_seconds),
                }
            }
        }
        known
    }

    /// Record a complete run of `job` that made `steps` steps in `seconds`.
    pub fn record(&mut self, job: &Job, steps: u64, seconds: f64) {
        match job.kind {
            JobKind::Evaluate => self.evaluations.push(seconds),
            JobKind::Learn if steps > 0 => {
                self.per_step.push(((job.cfg.task.name, job.cfg.learner.method), seconds / steps as f64))
            }
            JobKind::Learn => {}
        }
    }

    /// Expected seconds for `job` to make `steps` more steps: the slowest measured rate of the same
    /// task and method, else of the same task with any method (then the slowest of them, to err on the
    /// side of not starting), else unknown.
    pub fn estimate(&self, job: &Job, steps: u64) -> Option<f64> {
        if job.kind == JobKind::Evaluate {
            return self.evaluations.iter().copied().reduce(f64::max);
        }
        let key = (job.cfg.task.name, job.cfg.learner.method);
        let slowest = |same: &dyn Fn(&(TaskName, Method)) -> bool| {
            self.per_step.iter().filter(|(k, _)| same(k)).map(|(_, s)| *s).reduce(f64::max)
        };
        slowest(&|k| *k == key).or_else(|| slowest(&|k| k.0 == key.0)).map(|s| s * steps as f64)
    }
}
