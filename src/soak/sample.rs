//! One sample of a soak (`soak.csv`'s row) and the supervisor observer that takes them.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use anyhow::Context;
use common::ipc::Namespace;
use common::wire::{EvalReport, Status};

use super::PROCESSES;
use crate::gauge::Gauge;
use crate::supervisor::Observer;

/// One row of `soak.csv`.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Seconds since the run started.
    pub t_s: f64,
    /// Learner updates done.
    pub step: u64,
    /// Updates per second over the interval.
    pub steps_per_s: f64,
    /// Median of the interval's step-handling p50s, µs.
    pub step_p50_us: f64,
    /// Largest step-handling p99 in the interval, µs.
    pub step_p99_us: f64,
    /// Updates between the learner and the newest evaluated snapshot.
    pub eval_lag_steps: u64,
    /// Bytes of the run's files in /dev/shm.
    pub shm_bytes: u64,
    /// sim-proc resident set, MiB.
    pub sim_rss_mib: f64,
    /// learner-proc resident set, MiB.
    pub learner_rss_mib: f64,
    /// eval-proc resident set, MiB.
    pub eval_rss_mib: f64,
    /// sim-proc CPU, % of one core.
    pub sim_cpu_pct: f64,
    /// learner-proc CPU, % of one core.
    pub learner_cpu_pct: f64,
    /// eval-proc CPU, % of one core.
    pub eval_cpu_pct: f64,
    /// CPU µs per step of the machine gauge at this sample (0: not measured, e.g. an older soak.csv).
    #[serde(default)]
    pub gauge_cpu_us: f64,
}

impl Sample {
    pub(super) fn rss(&self, i: usize) -> f64 {
        [self.sim_rss_mib, self.learner_rss_mib, self.eval_rss_mib][i]
    }
}

/// `(resident bytes, CPU ticks)` of a process, from /proc.
fn proc_usage(pid: u32) -> Option<(u64, u64)> {
    let statm = std::fs::read_to_string(format!("/proc/{pid}/statm")).ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces): state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(1) as u64;
    Some((pages * page, ticks))
}

/// Samples the run through the supervisor's poll loop.
pub(super) struct Sampler {
    interval: Duration,
    ns: Namespace,
    csv: csv::Writer<std::fs::File>,
    t0: Instant,
    last: Instant,
    last_step: u64,
    step: u64,
    p50s: Vec<f32>,
    p99: f32,
    eval_step: Option<u64>,
    cpu: HashMap<&'static str, (u32, u64, Instant)>,
    samples: Vec<Sample>,
    progress: bool,
    last_line: Instant,
    error: Option<anyhow::Error>,
    gauge: Gauge,
}

impl Sampler {
    /// A sampler writing `soak.csv` rows to `csv` every `interval`.
    pub(super) fn new(interval: Duration, ns: Namespace, csv: std::fs::File, progress: bool, gauge: Gauge) -> Self {
        let now = Instant::now();
        Self {
            interval,
            ns,
            csv: csv::Writer::from_writer(csv),
            t0: now,
            last: now,
            last_step: 0,
            step: 0,
            p50s: Vec::new(),
            p99: 0.0,
            eval_step: None,
            cpu: HashMap::new(),
            samples: Vec::new(),
            progress,
            last_line: now,
            error: None,
            gauge,
        }
    }

    /// The samples taken so far.
    pub(super) fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// The first error writing `soak.csv`, if any.
    pub(super) fn take_error(&mut self) -> Option<anyhow::Error> {
        self.error.take()
    }

    /// Probe the machine gauge (the first probe warms its caches).
    pub(super) fn probe_gauge(&mut self) -> anyhow::Result<()> {
        self.gauge.probe().context("probing the machine gauge").map(|_| ())
    }

    fn sample(&mut self, children: &[(&'static str, u32)]) -> anyhow::Result<()> {
        let now = Instant::now();
        let dt = (now - self.last).as_secs_f64().max(1e-9);
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        let mut s = Sample {
            t_s: (now - self.t0).as_secs_f64(),
            step: self.step,
            steps_per_s: self.step.saturating_sub(self.last_step) as f64 / dt,
            step_p99_us: self.p99 as f64,
            eval_lag_steps: self.step.saturating_sub(self.eval_step.unwrap_or(0)),
            ..Sample::default()
        };
        self.p50s.sort_unstable_by(f32::total_cmp);
        s.step_p50_us = self.p50s.get(self.p50s.len() / 2).copied().unwrap_or(0.0) as f64;
        s.shm_bytes = self
            .ns
            .leftover_files()
            .iter()
            .filter(|f| f.starts_with("/dev/shm"))
            .filter_map(|f| std::fs::metadata(f).ok())
            .map(|m| m.len())
            .sum();
        for &(name, pid) in children {
            let Some((rss, ticks)) = proc_usage(pid) else { continue };
            let cpu = match self.cpu.insert(name, (pid, ticks, now)) {
                Some((p, t, at)) if p == pid => 100.0 * ticks.saturating_sub(t) as f64 / hz / (now - at).as_secs_f64(),
                _ => 0.0,
            };
            let mib = rss as f64 / (1024.0 * 1024.0);
            match name {
                "sim-proc" => (s.sim_rss_mib, s.sim_cpu_pct) = (mib, cpu),
                "learner-proc" => (s.learner_rss_mib, s.learner_cpu_pct) = (mib, cpu),
                "eval-proc" => (s.eval_rss_mib, s.eval_cpu_pct) = (mib, cpu),
                _ => {}
            }
        }
        s.gauge_cpu_us = self.gauge.probe().context("probing the machine gauge")?;
        self.csv.serialize(&s)?;
        self.csv.flush()?;
        if self.progress && self.last_line.elapsed() > Duration::from_secs(60) {
            self.last_line = now;
            eprintln!(
                "soak: {:.0} s, step {} ({:.0} steps/s), RSS sim/learner/eval {:.1}/{:.1}/{:.1} MiB, step p99 {:.0} µs, eval lag {}, gauge {:.0} µs",
                s.t_s,
                s.step,
                s.steps_per_s,
                s.sim_rss_mib,
                s.learner_rss_mib,
                s.eval_rss_mib,
                s.step_p99_us,
                s.eval_lag_steps,
                s.gauge_cpu_us
            );
        }
        self.samples.push(s);
        self.last = now;
        self.last_step = self.step;
        self.p50s.clear();
        self.p99 = 0.0;
        Ok(())
    }
}

impl Observer for Sampler {
    fn status(&mut self, s: &Status) {
        self.step = s.step;
        self.p50s.push(s.step_p50_us);
        self.p99 = self.p99.max(s.step_p99_us);
    }

    fn eval(&mut self, r: &EvalReport) {
        self.eval_step = Some(self.eval_step.unwrap_or(0).max(r.step));
    }

    fn poll(&mut self, children: &[(&'static str, u32)]) {
        // Only while all three run: a sample of a partial pipeline (start-up, shutdown) says nothing.
        if self.error.is_none()
            && children.len() == PROCESSES.len()
            && self.last.elapsed() >= self.interval
            && let Err(e) = self.sample(children)
        {
            self.error = Some(e);
        }
    }
}
