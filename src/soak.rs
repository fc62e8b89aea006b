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

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use common::ipc::Namespace;
use common::wire::{EvalReport, Status};
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::figure::{FONT, register_font};
use crate::gauge::Gauge;
use crate::process::Process;
use crate::run_dir::{Overrides, RunDir};
use crate::supervisor::{self, Observer, Options};

/// The processes sampled, in column order.
const PROCESSES: [&str; 3] = [Process::Sim.name(), Process::Learner.name(), Process::Eval.name()];

/// Targets of a healthy soak (issue 8).
const MAX_RSS_GROWTH: f64 = 0.05;
const MAX_DRIFT: f64 = 0.10;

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
    fn rss(&self, i: usize) -> f64 {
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
struct Sampler {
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

fn tenths(samples: &[Sample]) -> (&[Sample], &[Sample]) {
    let n = (samples.len() / 10).max(1).min(samples.len());
    (&samples[..n], &samples[samples.len() - n..])
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

fn median(xs: impl Iterator<Item = f64>) -> f64 {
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

/// Draw `soak.png`: RSS per process, steps/s, step latency and eval lag over time.
pub fn plot(samples: &[Sample], png: &Path) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(png, (1600, 1000)).into_drawing_area();
    draw(root, samples).map_err(|e| anyhow!("drawing {}: {e}", png.display()))
}

type Series<'a> = Vec<(&'a str, RGBColor, Box<dyn Fn(&Sample) -> f64 + 'a>)>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, samples: &[Sample]) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(60);
    let style = TextStyle::from((FONT, 26).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    let steps = samples.last().map_or(0, |s| s.step);
    title.draw(&Text::new(format!("Soak: {steps} stream steps"), (800, 32), style)).map_err(e)?;
    let minutes = |s: &Sample| s.t_s / 60.0;
    let t_max = samples.last().map_or(1.0, minutes).max(1e-3);
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    let green = RGBColor(44, 160, 44);
    // steps/s scaled by the gauge's time relative to the first tenth's: what a steady machine would do.
    let gauge_ref = median(tenths(samples).0.iter().map(|s| s.gauge_cpu_us));
    let mut rates: Series = vec![("steps/s", blue, Box::new(|s: &Sample| s.steps_per_s))];
    if gauge_ref > 0.0 {
        let steady = move |s: &Sample| s.steps_per_s * s.gauge_cpu_us / gauge_ref;
        rates.push(("on a steady machine (× gauge / first tenth's)", orange, Box::new(steady)));
    }
    let panels: [(&str, Series); 4] = [
        (
            "resident memory (MiB)",
            vec![
                ("sim-proc", blue, Box::new(|s: &Sample| s.sim_rss_mib)),
                ("learner-proc", orange, Box::new(|s: &Sample| s.learner_rss_mib)),
                ("eval-proc", green, Box::new(|s: &Sample| s.eval_rss_mib)),
            ],
        ),
        ("stream steps/s", rates),
        (
            "step handling time (µs)",
            vec![
                ("p50", blue, Box::new(|s: &Sample| s.step_p50_us)),
                ("p99", orange, Box::new(|s: &Sample| s.step_p99_us)),
            ],
        ),
        ("eval lag (thousand steps)", vec![("lag", blue, Box::new(|s: &Sample| s.eval_lag_steps as f64 / 1e3))]),
    ];
    for (i, ((desc, series), area)) in panels.iter().zip(body.split_evenly((2, 2))).enumerate() {
        let values = || series.iter().flat_map(|(_, _, f)| samples.iter().map(f));
        let y_max = values().fold(0.0, f64::max).max(1e-3) * 1.15;
        let mut chart = ChartBuilder::on(&area);
        chart.margin(16).x_label_area_size(56).y_label_area_size(90);
        if i == 2 {
            // Latency spans milliseconds of contention to a few hundred µs: log scale.
            let y_min = values().fold(f64::INFINITY, f64::min).max(1.0) * 0.8;
            let y_max = y_max.max(y_min * 10.0);
            let mut chart = chart.build_cartesian_2d(0.0..t_max, (y_min..y_max).log_scale()).map_err(e)?;
            draw_panel(&mut chart, desc, series, samples).map_err(e)?;
        } else {
            let mut chart = chart.build_cartesian_2d(0.0..t_max, 0.0..y_max).map_err(e)?;
            draw_panel(&mut chart, desc, series, samples).map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Mesh, one thin line per series (a thick polyline's joins spike at the sawtooth of a dense series),
/// legend.
fn draw_panel<'a, DB: DrawingBackend + 'a, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    desc: &str,
    series: &Series,
    samples: &[Sample],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .x_desc("time (minutes)")
        .y_desc(desc)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 20))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    for (name, color, f) in series {
        let color = *color;
        chart
            .draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s / 60.0, f(s))), color.stroke_width(1)))?
            .label(name.to_string())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FONT, 17))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
}

/// Recompute the verdict, `soak.json` and `soak.png` of a finished soak from its `soak.csv`
/// (`streamrl soak-report`).
pub fn report(run_dir: &Path) -> anyhow::Result<Verdict> {
    let cfg = common::config::RunConfig::load(&run_dir.join("config.toml"))?;
    let csv_path = run_dir.join("soak.csv");
    let mut rd = csv::Reader::from_path(&csv_path).with_context(|| format!("reading {}", csv_path.display()))?;
    let samples: Vec<Sample> =
        rd.deserialize().collect::<Result<_, _>>().with_context(|| format!("parsing {}", csv_path.display()))?;
    let run: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("run.json"))?)?;
    let wall = run["wall_seconds"].as_f64().unwrap_or(0.0);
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
    let now = Instant::now();
    let mut sampler = Sampler {
        interval: opts.interval,
        ns: Namespace::for_run_dir(&run.dir),
        csv: csv::Writer::from_writer(file),
        t0: now,
        last: now,
        last_step: 0,
        step: 0,
        p50s: Vec::new(),
        p99: 0.0,
        eval_step: None,
        cpu: HashMap::new(),
        samples: Vec::new(),
        progress: opts.progress,
        last_line: now,
        error: None,
        gauge: Gauge::new(&run.cfg)?,
    };
    let sopts = Options { progress: opts.progress, ..Default::default() };
    sampler.gauge.probe().context("probing the machine gauge")?; // first probe warms its caches
    let summary = supervisor::run_observed(&run, &sopts, &mut sampler)?;
    if let Some(e) = sampler.error.take() {
        return Err(e.context(format!("writing {}", csv_path.display())));
    }
    let expected = run.cfg.eval.eval_steps(run.cfg.steps);
    let v = verdict(&sampler.samples, &run.dir, &expected, summary.wall_seconds)?;
    write_outputs(&v, &sampler.samples, &run.dir)?;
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
