//! The soak's verdict: growth, drift and lost evaluations against the targets.

use std::path::Path;

use anyhow::Context;

use super::{MAX_DRIFT, MAX_RSS_GROWTH, PROCESSES, Sample};

/// What the soak measured against its targets.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Verdict {
    /// Updates done.
    pub steps: u64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// Samples taken.
    pub samples: usize,
    /// RSS growth per process, last tenth over first tenth (the warm-up) of the run, by max.
    pub rss_growth: Vec<(String, f64)>,
    /// Mean steps/s in the first and last tenth.
    pub steps_per_s_first_last: (f64, f64),
    /// Last tenth over first tenth, minus 1.
    pub steps_per_s_drift: f64,
    /// The gauge's CPU µs per step, median over the first and the last tenth (0: not measured).
    pub gauge_cpu_us_first_last: (f64, f64),
    /// How much faster the machine ran the gauge in the last tenth than in the first (first ÷ last − 1).
    pub machine_speedup: Option<f64>,
    /// The steps/s drift on a steady machine: the mean over the last tenth of steps/s × gauge µs
    /// (each sample corrected by the machine speed at that sample) over the first tenth's, minus 1.
    /// What the target judges when the gauge was measured, else the raw drift does.
    pub steady_drift: Option<f64>,
    /// Shared-memory bytes at the first and the last sample.
    pub shm_bytes_first_last: (u64, u64),
    /// Step p99 (µs), median over the samples of the first and the last tenth.
    pub step_p99_us_first_last: (f64, f64),
    /// Evaluations expected by the schedule, rows written, rows missing or repeated.
    pub evals_expected: usize,
    /// Rows in eval.csv.
    pub evals_written: usize,
    /// Scheduled evaluations missing or present more than once.
    pub evals_lost_or_repeated: usize,
    /// Non-finite values in eval.csv.
    pub non_finite_results: usize,
    /// Every target met.
    pub pass: bool,
}

pub(super) fn tenths(samples: &[Sample]) -> (&[Sample], &[Sample]) {
    let n = (samples.len() / 10).max(1).min(samples.len());
    (&samples[..n], &samples[samples.len() - n..])
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

pub(super) fn median(xs: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = xs.collect();
    v.sort_unstable_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The verdict of a soak from its samples and its run directory.
pub fn verdict(samples: &[Sample], run_dir: &Path, expected: &[u64], wall_seconds: f64) -> anyhow::Result<Verdict> {
    let (first, last) = tenths(samples);
    let max = |s: &[Sample], i: usize| s.iter().map(|x| x.rss(i)).fold(0.0, f64::max);
    let rss_growth: Vec<(String, f64)> = PROCESSES
        .iter()
        .enumerate()
        .map(|(i, p)| (p.to_string(), max(last, i) / max(first, i).max(1e-9) - 1.0))
        .collect();
    let rate = (mean(first.iter().map(|s| s.steps_per_s)), mean(last.iter().map(|s| s.steps_per_s)));
    let drift = rate.1 / rate.0.max(1e-9) - 1.0;
    let gauge = (median(first.iter().map(|s| s.gauge_cpu_us)), median(last.iter().map(|s| s.gauge_cpu_us)));
    let machine_speedup = (gauge.0 > 0.0 && gauge.1 > 0.0).then(|| gauge.0 / gauge.1 - 1.0);
    // Each sample's rate is corrected by the machine speed at that sample (steps/s × gauge µs: work
    // done per second in gauge units), so a slow stretch inside a tenth is corrected where it
    // happened, as the plot's steady curve is; a ratio of tenth-wide averages would not pair them.
    let measured = |t: &[Sample]| t.iter().all(|s| s.gauge_cpu_us > 0.0);
    let work_rate = |t: &[Sample]| mean(t.iter().map(|s| s.steps_per_s * s.gauge_cpu_us));
    let steady_drift = (measured(first) && measured(last) && !first.is_empty())
        .then(|| work_rate(last) / work_rate(first).max(1e-9) - 1.0);
    let shm = (samples.first().map_or(0, |s| s.shm_bytes), samples.last().map_or(0, |s| s.shm_bytes));
    let p99 = (median(first.iter().map(|s| s.step_p99_us)), median(last.iter().map(|s| s.step_p99_us)));
    let text = std::fs::read_to_string(run_dir.join("eval.csv")).context("reading eval.csv")?;
    let steps: Vec<u64> =
        text.lines().skip(1).filter(|l| !l.is_empty()).filter_map(|l| l.split(',').next()?.parse().ok()).collect();
    let lost_or_repeated = expected.iter().filter(|e| steps.iter().filter(|s| s == e).count() != 1).count()
        + steps.iter().filter(|s| !expected.contains(s)).count();
    let non_finite =
        text.split([',', '\n']).filter(|f| matches!(f.to_ascii_lowercase().as_str(), "nan" | "inf" | "-inf")).count();
    let mut v = Verdict {
        steps: samples.last().map_or(0, |s| s.step),
        wall_seconds,
        samples: samples.len(),
        rss_growth,
        steps_per_s_first_last: rate,
        steps_per_s_drift: drift,
        gauge_cpu_us_first_last: gauge,
        machine_speedup,
        steady_drift,
        shm_bytes_first_last: shm,
        step_p99_us_first_last: p99,
        evals_expected: expected.len(),
        evals_written: steps.len(),
        evals_lost_or_repeated: lost_or_repeated,
        non_finite_results: non_finite,
        pass: false,
    };
    v.pass =
        v.rss_growth.iter().all(|(_, g)| rss_ok(*g)) && v.drift_ok() && v.shm_ok() && v.evals_ok() && v.samples > 0;
    Ok(v)
}

fn rss_ok(growth: f64) -> bool {
    growth < MAX_RSS_GROWTH
}

impl Verdict {
    /// The drift the target judges: on a steady machine when the gauge was measured, else the raw one.
    pub fn judged_drift(&self) -> f64 {
        self.steady_drift.unwrap_or(self.steps_per_s_drift)
    }

    fn drift_ok(&self) -> bool {
        self.judged_drift().abs() < MAX_DRIFT
    }

    fn shm_ok(&self) -> bool {
        self.shm_bytes_first_last.1 <= self.shm_bytes_first_last.0
    }

    fn evals_ok(&self) -> bool {
        self.evals_lost_or_repeated == 0 && self.non_finite_results == 0
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ok = |b: bool| if b { "ok" } else { "FAIL" };
        writeln!(f, "soak: {} steps in {:.0} s, {} samples", self.steps, self.wall_seconds, self.samples)?;
        for (p, g) in &self.rss_growth {
            writeln!(
                f,
                "  RSS growth {p:<13} {:+6.2} %  (target < {:.0} %) {}",
                100.0 * g,
                100.0 * MAX_RSS_GROWTH,
                ok(rss_ok(*g))
            )?;
        }
        let (a, b) = self.steps_per_s_first_last;
        let target = format!("(target |drift| < {:.0} %)", 100.0 * MAX_DRIFT);
        match (self.machine_speedup, self.steady_drift) {
            (Some(m), Some(d)) => {
                let (g0, g1) = self.gauge_cpu_us_first_last;
                writeln!(
                    f,
                    "  steps/s first/last tenth {a:.0} / {b:.0}: drift {:+.2} %",
                    100.0 * self.steps_per_s_drift
                )?;
                writeln!(
                    f,
                    "  machine gauge first/last tenth {g0:.0} / {g1:.0} µs per step: machine speed {:+.2} %",
                    100.0 * m
                )?;
                writeln!(
                    f,
                    "  steps/s drift on a steady machine {:+.2} %  {target} {}",
                    100.0 * d,
                    ok(self.drift_ok())
                )?;
            }
            _ => writeln!(
                f,
                "  steps/s first/last tenth {a:.0} / {b:.0}: drift {:+.2} %  {target} {} (no machine gauge)",
                100.0 * self.steps_per_s_drift,
                ok(self.drift_ok())
            )?,
        }
        let (p, q) = self.step_p99_us_first_last;
        writeln!(f, "  step p99 first/last tenth {p:.0} / {q:.0} µs")?;
        let (s0, s1) = self.shm_bytes_first_last;
        writeln!(f, "  shared memory {s0} -> {s1} bytes {}", ok(self.shm_ok()))?;
        writeln!(
            f,
            "  evaluations {}/{} written, {} lost or repeated, {} non-finite values {}",
            self.evals_written,
            self.evals_expected,
            self.evals_lost_or_repeated,
            self.non_finite_results,
            ok(self.evals_ok())
        )?;
        write!(f, "verdict: {}", if self.pass { "PASS" } else { "FAIL" })
    }
}
