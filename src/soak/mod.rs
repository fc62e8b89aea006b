//! `streamrl soak`: run the three-process pipeline for a long stream and watch that it stays healthy.
//!
//! Every `interval` the supervisor's poll loop samples, into `<run-dir>/soak.csv`: each process's
//! resident memory (`/proc/<pid>/statm`) and CPU share (`/proc/<pid>/stat`, utime + stime), stream
//! steps/s, the learner's step-latency percentiles (from its status messages: the median of their
//! p50s and the largest p99 in the interval), the eval lag (updates between the learner and the
//! newest evaluated snapshot) and the bytes of the run's shared-memory segments. At the end it writes
//! `soak.json` and `soak.png` and prints a verdict: each process's RSS growth and the steps/s drift
//! between the first and the last tenth of the run (the first tenth is the warm-up), shared-memory
//! growth, evaluations lost or repeated, and non-finite results.
//!
//! Shared machines drift too: on these VMs the same work runs ±15 % faster or slower from one hour to
//! the next. So each sample also probes a [`Gauge`] (a fixed slice of the run's own work, identical
//! every time, on this process's CPU clock), and the throughput target is judged on a steady machine:
//! each sample's steps/s times the gauge's time at that sample, compared between the tenths (the
//! standards' "ratio against a baseline run in the same command"). The raw drift is printed next to it.

mod plot;
mod sample;
mod verdict;

pub use plot::plot;
pub use sample::Sample;
pub use verdict::{Verdict, verdict};

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use common::ipc::Namespace;

use crate::gauge::Gauge;
use crate::process::Process;
use crate::run_dir::{Overrides, RunDir};
use crate::supervisor::{self, Options};
use sample::Sampler;

/// The processes sampled, in column order.
pub(crate) const PROCESSES: [&str; 3] = [Process::Sim.name(), Process::Learner.name(), Process::Eval.name()];

/// Targets of a healthy soak (issue 8).
pub(crate) const MAX_RSS_GROWTH: f64 = 0.05;
pub(crate) const MAX_DRIFT: f64 = 0.10;

/// Recompute the verdict, `soak.json` and `soak.png` of a finished soak from its `soak.csv`
/// (`streamrl soak-report`).
pub fn report(run_dir: &Path) -> anyhow::Result<Verdict> {
    let cfg = common::config::RunConfig::load(&run_dir.join("config.toml"))?;
    let csv_path = run_dir.join("soak.csv");
    let mut rd = csv::Reader::from_path(&csv_path).with_context(|| format!("reading {}", csv_path.display()))?;
    let samples: Vec<Sample> =
        rd.deserialize().collect::<Result<_, _>>().with_context(|| format!("parsing {}", csv_path.display()))?;
    let run = crate::run_dir::RunRecord::read(run_dir)?
        .with_context(|| format!("{}: no run.json (the soak's run did not start)", run_dir.display()))?;
    let wall = run.wall_seconds;
    let v = verdict(&samples, run_dir, &cfg.eval.eval_steps(cfg.steps), wall)?;
    write_outputs(&v, &samples, run_dir)?;
    Ok(v)
}

fn write_outputs(v: &Verdict, samples: &[Sample], run_dir: &Path) -> anyhow::Result<()> {
    let json = run_dir.join("soak.json");
    let mut f = std::fs::File::create(&json).with_context(|| format!("creating {}", json.display()))?;
    writeln!(f, "{}", serde_json::to_string_pretty(v)?)?;
    plot(samples, &run_dir.join("soak.png"))
}

/// Options of a soak.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Stream steps.
    pub steps: u64,
    /// Sampling interval.
    pub interval: Duration,
    /// Results root.
    pub out: PathBuf,
    /// Progress display.
    pub progress: bool,
}

/// Run `config` for `opts.steps` steps as a soak; returns the verdict (also in `soak.json`).
pub fn run(config: &Path, opts: &SoakOptions) -> anyhow::Result<(Verdict, PathBuf)> {
    let run = RunDir::prepare(config, &Overrides { seed: None, steps: Some(opts.steps) }, &opts.out)?;
    eprintln!("streamrl: soak of {} for {} steps -> {}", config.display(), opts.steps, run.dir.display());
    let csv_path = run.dir.join("soak.csv");
    let file = std::fs::File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
    let mut sampler =
        Sampler::new(opts.interval, Namespace::for_run_dir(&run.dir), file, opts.progress, Gauge::new(&run.cfg)?);
    let sopts = Options { progress: opts.progress, ..Default::default() };
    sampler.probe_gauge()?;
    let summary = supervisor::run_observed(&run, &sopts, &mut sampler)?;
    if let Some(e) = sampler.take_error() {
        return Err(e.context(format!("writing {}", csv_path.display())));
    }
    let expected = run.cfg.eval.eval_steps(run.cfg.steps);
    let v = verdict(sampler.samples(), &run.dir, &expected, summary.wall_seconds)?;
    write_outputs(&v, sampler.samples(), &run.dir)?;
    Ok((v, run.dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, rss: f64, rate: f64) -> Sample {
        Sample {
            t_s: t,
            step: (t * rate) as u64,
            steps_per_s: rate,
            sim_rss_mib: rss,
            learner_rss_mib: 10.0,
            eval_rss_mib: 10.0,
            shm_bytes: 4096,
            ..Sample::default()
        }
    }

    #[test]
    fn verdict_measures_growth_drift_and_lost_evaluations() {
        let dir = std::env::temp_dir().join(format!("streamrl-soak-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("eval.csv"), "step,x\n0,a\n10,a\n10,a\n").unwrap();
        // RSS grows from 100 to 110 MiB in the last tenth; steps/s falls from 1000 to 850.
        let samples: Vec<Sample> = (0..20)
            .map(|i| sample(i as f64, if i >= 18 { 110.0 } else { 100.0 }, if i >= 18 { 850.0 } else { 1000.0 }))
            .collect();
        let v = verdict(&samples, &dir, &[0, 10, 20], 20.0).unwrap();
        assert!((v.rss_growth[0].1 - 0.10).abs() < 1e-9, "{:?}", v.rss_growth);
        assert!(v.rss_growth[1].1.abs() < 1e-9);
        assert!((v.steps_per_s_drift + 0.15).abs() < 1e-9);
        // Step 10 twice and step 20 missing.
        assert_eq!(v.evals_lost_or_repeated, 2);
        assert!(!v.pass);
        std::fs::write(dir.join("eval.csv"), "step,x\n0,a\n10,a\n20,a\n").unwrap();
        let steady: Vec<Sample> = (0..20).map(|i| sample(i as f64, 100.0, 1000.0)).collect();
        let v = verdict(&steady, &dir, &[0, 10, 20], 20.0).unwrap();
        assert!(v.pass, "{v}");
        // Without a gauge the raw drift is judged; with one, a slower machine is not the run's drift...
        assert!(v.steady_drift.is_none());
        let slow_machine: Vec<Sample> = (0..20)
            .map(|i| {
                let slow = i >= 18;
                let mut s = sample(i as f64, 100.0, if slow { 850.0 } else { 1000.0 });
                s.gauge_cpu_us = if slow { 400.0 / 0.85 } else { 400.0 };
                s
            })
            .collect();
        let v = verdict(&slow_machine, &dir, &[0, 10, 20], 20.0).unwrap();
        assert!((v.machine_speedup.unwrap() + 0.15).abs() < 1e-9, "{v}");
        assert!(v.steady_drift.unwrap().abs() < 1e-9, "{v}");
        assert!(v.pass, "{v}");
        // ...but a run that slows down on a steady machine is.
        let slow_run: Vec<Sample> = slow_machine.iter().map(|s| Sample { gauge_cpu_us: 400.0, ..s.clone() }).collect();
        let v = verdict(&slow_run, &dir, &[0, 10, 20], 20.0).unwrap();
        assert!((v.steady_drift.unwrap() + 0.15).abs() < 1e-9, "{v}");
        assert!(!v.pass, "{v}");
        // A machine that is half as fast for one sample of the first tenth: each sample is corrected
        // where the slowness happened, so the steady drift is nil though the raw one is +33 %.
        let hiccup: Vec<Sample> = (0..20)
            .map(|i| {
                let mut s = sample(i as f64, 100.0, if i == 0 { 500.0 } else { 1000.0 });
                s.gauge_cpu_us = if i == 0 { 800.0 } else { 400.0 };
                s
            })
            .collect();
        let v = verdict(&hiccup, &dir, &[0, 10, 20], 20.0).unwrap();
        assert!((v.steps_per_s_drift - 1.0 / 3.0).abs() < 1e-9, "{v}");
        assert!(v.steady_drift.unwrap().abs() < 1e-9, "{v}");
        assert!(v.pass, "{v}");
        plot(&slow_machine, &dir.join("soak.png")).unwrap();
        assert!(std::fs::metadata(dir.join("soak.png")).unwrap().len() > 10_000);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
