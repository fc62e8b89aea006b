//! The sweep's progress display: runs done, the running runs' steps, and an ETA.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use super::Job;

/// The step of the last evaluation in `<dir>/eval.csv` (0 if none): a cheap progress probe of a run
/// in flight, at evaluation granularity.
fn last_eval_step(dir: &Path) -> u64 {
    let text = std::fs::read_to_string(dir.join("eval.csv")).unwrap_or_default();
    text.lines().skip(1).filter(|l| !l.is_empty()).last().and_then(|l| l.split(',').next()?.parse().ok()).unwrap_or(0)
}

/// `1h 05m`, `12m 30s`, `45s`.
pub fn format_duration(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match (s / 3600, (s % 3600) / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m {s:02}s"),
        (h, m, _) => format!("{h}h {m:02}m"),
    }
}

/// Overall progress: runs done of total, the running runs' steps, and an ETA from the sweep's own
/// throughput so far (stream steps finished or evaluated per wall second, all jobs together). Steps a
/// resumed run had done before this sweep started count toward the position, not the rate.
pub(super) struct SweepProgress {
    bar: Option<ProgressBar>,
    enabled: bool,
    t0: Instant,
    last_line: Instant,
    total_runs: usize,
    done_runs: usize,
    failed_runs: usize,
    total_steps: u64,
    done_steps: u64,
    /// Steps the resumed runs had already done when this sweep started them.
    carried_steps: u64,
    running: BTreeMap<usize, (String, PathBuf, u64)>,
}

impl SweepProgress {
    pub(super) fn new(jobs: &[&Job], enabled: bool) -> Self {
        let total_steps = jobs.iter().map(|j| j.stream_steps()).sum::<u64>();
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total_steps.max(1));
            b.set_style(ProgressStyle::with_template("sweep [{elapsed_precise}] {bar:30} {msg}").expect("template"));
            b
        });
        Self {
            bar,
            enabled,
            t0: Instant::now(),
            last_line: Instant::now(),
            total_runs: jobs.len(),
            done_runs: 0,
            failed_runs: 0,
            total_steps,
            done_steps: 0,
            carried_steps: 0,
            running: BTreeMap::new(),
        }
    }

    /// Job `i` started, continuing from step `from` (0: from scratch).
    pub(super) fn started(&mut self, i: usize, job: &Job, from: u64) {
        self.carried_steps += from;
        self.running.insert(i, (job.label(), job.dir.clone(), job.stream_steps()));
    }

    /// `job` was complete when its turn came: another streamrl completed it meanwhile.
    pub(super) fn completed_elsewhere(&mut self, job: &Job) {
        self.done_runs += 1;
        self.done_steps += job.stream_steps();
        self.carried_steps += job.stream_steps();
    }

    /// Job `i` ended, having made `steps` stream steps (0 unless it completed), failed or not.
    pub(super) fn ended(&mut self, i: usize, steps: u64, failed: bool) {
        self.running.remove(&i);
        self.done_runs += 1;
        self.done_steps += steps;
        if failed {
            self.failed_runs += 1;
        }
    }

    pub(super) fn say(&self, line: &str) {
        if !self.enabled {
            return;
        }
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }

    fn message(&self) -> (u64, String) {
        let current: u64 = self.running.values().map(|(_, dir, _)| last_eval_step(dir)).sum();
        let pos = self.done_steps + current;
        let elapsed = self.t0.elapsed().as_secs_f64();
        let made = pos.saturating_sub(self.carried_steps);
        let rate = made as f64 / elapsed.max(1e-9);
        let eta = if made > 0 && self.total_steps > pos {
            format_duration((self.total_steps - pos) as f64 / rate)
        } else if pos >= self.total_steps {
            "0s".into()
        } else {
            "after the first evaluation".into()
        };
        let running: Vec<String> = self
            .running
            .values()
            .map(|(label, dir, steps)| format!("{label} {}/{}k", last_eval_step(dir) / 1000, steps / 1000))
            .collect();
        let failed = if self.failed_runs > 0 { format!(", {} failed", self.failed_runs) } else { String::new() };
        let msg = format!(
            "runs {}/{}{failed} | {:.1}M/{:.1}M steps, {rate:.0} steps/s, eta {eta} | running: {}",
            self.done_runs,
            self.total_runs,
            pos as f64 / 1e6,
            self.total_steps as f64 / 1e6,
            if running.is_empty() { "-".to_string() } else { running.join(", ") }
        );
        (pos, msg)
    }

    pub(super) fn tick(&mut self) {
        if !self.enabled {
            return;
        }
        let (pos, msg) = self.message();
        if let Some(b) = &self.bar {
            b.set_position(pos);
            b.set_message(msg);
        } else if self.last_line.elapsed() > Duration::from_secs(60) {
            self.last_line = Instant::now();
            eprintln!("streamrl sweep: {msg}");
        }
    }

    pub(super) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::fixtures::scratch;

    #[test]
    fn eta_counts_only_the_steps_this_sweep_made() {
        let dir = scratch("eta");
        std::fs::write(dir.join("eval.csv"), "step,success_rate\n50,0.1\n60,0.2\n").unwrap();
        let mut p = SweepProgress::new(&[], false);
        p.total_steps = 100;
        p.t0 = Instant::now() - Duration::from_secs(10);
        p.running.insert(0, ("r/0".into(), dir.clone(), 100));
        // Fresh: 60 steps in 10 s.
        let (pos, msg) = p.message();
        assert_eq!(pos, 60);
        assert!(msg.contains(", 6 steps/s, eta 7s"), "{msg}");
        // Resumed from step 50: 10 steps in 10 s, so 40 more take 40 s, not the 7 s the carried
        // steps would suggest.
        p.carried_steps = 50;
        let (pos, msg) = p.message();
        assert_eq!(pos, 60);
        assert!(msg.contains(", 1 steps/s, eta 40s"), "{msg}");
        p.carried_steps = 70;
        assert!(p.message().1.contains("eta after the first evaluation"), "{}", p.message().1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn durations_read_well() {
        assert_eq!(format_duration(45.2), "45s");
        assert_eq!(format_duration(750.0), "12m 30s");
        assert_eq!(format_duration(3900.0), "1h 05m");
    }
}
