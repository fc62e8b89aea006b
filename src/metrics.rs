//! The paper's adaptation metrics, computed from a run's `eval.csv` (docs/experiment.md, "Metrics"):
//! max and mean success rate over the adaptation window M1, the mean absolute successive difference
//! (MASD) over M1, and mean ± std over seeds.
//!
//! **The M1 window.** The paper defines M1 as the adaptation phase: the evaluations made while the change
//! is active. Here an evaluation belongs to M1 iff the world it evaluated is the changed one, i.e. iff
//! [`ScenarioConfig::world_step_for_eval`]`(step) >= start`, where `start` is the scenario's first
//! perturbed transition. With the paper's schedule (start 500,000, evaluations every 10,000 steps) that
//! is the evaluations at 510k … 2M, 150 of them (docs/experiment.md); the evaluation at exactly 500k still sees the
//! unchanged world and is not in M1. With `start = 0` (batch PPO without warm start) the evaluation of
//! the initial weights is in M1. The window runs to the end of the run.
//!
//! SEED's analysis script (`analyze_data.py`, docs/experiment.md, "Metrics") differs: it starts the window at the
//! first evaluation with step ≥ start **and** success < 0.5 (index 0 for PPO without warm start). So it
//! may include the evaluation at exactly `start` (unchanged world) and it skips the first adaptation
//! evaluations for as long as the policy still succeeds at least half of the time. That rule is
//! available as [`Window::SeedScript`] for comparison; the reports use [`Window::AfterStart`].
//!
//! **Worlds without success.** An external world that reports no success (no `info["success"]`,
//! docs/protocol.md, "External worlds") has a success rate of 0 everywhere; its metrics are taken of
//! the mean return instead ([`Measure::Return`]), over the same window. SEED's "success < 0.5" rule has
//! no counterpart for returns, so with [`Window::SeedScript`] such a window starts at the first
//! evaluation with step ≥ start.

use std::path::{Path, PathBuf};

use common::config::{RunConfig, SCENARIO_PRESETS, ScenarioConfig};

/// An `eval.csv` could not be read or makes no sense.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// Missing file, bad CSV or a value of the wrong type (the `csv` message names line and field).
    #[error("{path}: {error}")]
    Csv {
        /// File concerned.
        path: PathBuf,
        /// Underlying error (in the message, so not also a `source()`: `{:#}` would print it twice).
        error: csv::Error,
    },
    /// A success rate outside [0, 1] (or not a number).
    #[error("{path}: line {line}: success_rate {value} is not in [0, 1]")]
    SuccessRate {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: u64,
        /// The value found.
        value: f64,
    },
    /// Steps must increase strictly, one row per evaluated snapshot.
    #[error("{path}: line {line}: step {step} does not follow step {previous}")]
    Order {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// This row's step.
        step: u64,
        /// The previous row's step.
        previous: u64,
    },
}

/// One row of `eval.csv` (header `common::records::EVAL_HEADER`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct EvalRow {
    /// Updates the evaluated weights had seen.
    pub step: u64,
    /// Phase of the evaluated world: `warm-start` or `adaptation`.
    pub phase: String,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Mean episode length.
    pub mean_length: f64,
    /// Episodes evaluated.
    pub episodes: u32,
    /// Wall time of the evaluation.
    pub wall_seconds: f64,
}

/// Read an `eval.csv`: every row, checked for increasing steps and success rates in [0, 1].
pub fn read_eval_csv(path: &Path) -> Result<Vec<EvalRow>, MetricsError> {
    let csv_err = |error| MetricsError::Csv { path: path.to_path_buf(), error };
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_path(path).map_err(csv_err)?;
    let mut rows: Vec<EvalRow> = Vec::new();
    for record in reader.deserialize() {
        let row: EvalRow = record.map_err(csv_err)?;
        let line = rows.len() as u64 + 2;
        if !(0.0..=1.0).contains(&row.success_rate) {
            return Err(MetricsError::SuccessRate { path: path.to_path_buf(), line, value: row.success_rate });
        }
        if let Some(prev) = rows.last()
            && row.step <= prev.step
        {
            return Err(MetricsError::Order { path: path.to_path_buf(), line, step: row.step, previous: prev.step });
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The scenario's first perturbed transition (the earliest perturbation start), none for an unchanged
/// world.
pub fn scenario_start(scenario: &ScenarioConfig) -> Option<u64> {
    scenario.perturbations.iter().map(|p| p.start()).min()
}

/// The scenario a resolved config runs, as reports name it: its preset (`scenario.name`, kept by
/// [`RunConfig::resolve`]), `none` for the unchanged task, or `custom` for perturbations of no preset.
pub fn scenario_name(cfg: &RunConfig) -> &'static str {
    match cfg.scenario.name.as_deref() {
        Some(name) => SCENARIO_PRESETS.iter().find(|p| **p == name).copied().unwrap_or("custom"),
        None if cfg.scenario.perturbations.is_empty() => "none",
        None => "custom",
    }
}

/// What a run's metrics are taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub enum Measure {
    /// The success rate (every task of ours, and external worlds that report success).
    #[default]
    Success,
    /// The mean return, for worlds that report no success (see the module docs).
    Return,
}

impl Measure {
    /// The measured value of an evaluation.
    pub fn of(self, row: &EvalRow) -> f64 {
        match self {
            Measure::Success => row.success_rate,
            Measure::Return => row.mean_return,
        }
    }

    /// The measure of a run whose world does (`true`) or does not report success.
    pub fn for_world(reports_success: bool) -> Self {
        if reports_success { Measure::Success } else { Measure::Return }
    }
}

/// Which evaluations count as the adaptation phase M1 (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Window {
    /// Evaluations of the changed world: `world_step_for_eval(step) >= start` (this project's M1).
    #[default]
    AfterStart,
    /// SEED's `analyze_data.py`: from the first evaluation with `step >= start` and success < 0.5
    /// (from the first evaluation when `start` is 0).
    SeedScript,
}

/// The M1 evaluations of a run whose scenario starts at `start` (every evaluation when there is no
/// scenario), for metrics of `measure`. `rows` must be in step order, as [`read_eval_csv`] returns them.
pub fn adaptation_window(rows: &[EvalRow], start: Option<u64>, window: Window, measure: Measure) -> &[EvalRow] {
    let Some(start) = start else { return rows };
    let first = match (window, measure) {
        (Window::AfterStart, _) => rows.iter().position(|r| ScenarioConfig::world_step_for_eval(r.step) >= start),
        (Window::SeedScript, _) if start == 0 => Some(0),
        (Window::SeedScript, Measure::Success) => rows.iter().position(|r| r.step >= start && r.success_rate < 0.5),
        // No success to fall below 0.5 (see the module docs).
        (Window::SeedScript, Measure::Return) => rows.iter().position(|r| r.step >= start),
    };
    first.map_or(&rows[rows.len()..], |i| &rows[i..])
}

/// MASD = 1/(N−1)·Σ_{n≥2} |x_n − x_{n−1}| (the paper, "Stream Adaptation Experiments"); none for fewer than two values.
pub fn masd(xs: &[f64]) -> Option<f64> {
    if xs.len() < 2 {
        return None;
    }
    let total: f64 = xs.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
    Some(total / (xs.len() - 1) as f64)
}

/// A run's metrics over its M1 window, of its [`Measure`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    /// Evaluations in the window.
    pub evaluations: usize,
    /// Max success rate (or return).
    pub max: f64,
    /// Mean success rate (or return).
    pub mean: f64,
    /// MASD of the success rate (or return; none for a single evaluation).
    pub masd: Option<f64>,
}

impl RunMetrics {
    /// Metrics of `measure` over the evaluations in `window`; none for an empty window.
    pub fn of(window: &[EvalRow], measure: Measure) -> Option<Self> {
        let xs: Vec<f64> = window.iter().map(|r| measure.of(r)).collect();
        if xs.is_empty() {
            return None;
        }
        Some(Self {
            evaluations: xs.len(),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            mean: xs.iter().sum::<f64>() / xs.len() as f64,
            masd: masd(&xs),
        })
    }
}

/// Mean ± standard deviation over seeds.
///
/// The std is the population std (divide by n, numpy's `np.std` default), which is what a NumPy analysis
/// script like SEED's prints unless it asks otherwise; with one seed it is 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Number of values (seeds).
    pub n: usize,
}

impl MeanStd {
    /// Mean ± std of `xs`; none when empty.
    pub fn of(xs: &[f64]) -> Option<Self> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        Some(Self { mean, std: var.sqrt(), n: xs.len() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Scratch(PathBuf);
    impl Scratch {
        fn new(name: &str) -> Self {
            let d = std::env::temp_dir().join(format!("streamrl-metrics-{}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            Self(d)
        }
        fn file(&self, text: &str) -> PathBuf {
            let p = self.0.join("eval.csv");
            std::fs::write(&p, text).unwrap();
            p
        }
    }
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const HEADER: &str = "step,phase,success_rate,mean_return,mean_length,episodes,wall_seconds\n";

    /// A hand-made eval.csv: (step, success) pairs, phase derived from `start` as eval-proc does.
    fn csv_text(rows: &[(u64, f64)], start: u64) -> String {
        let mut s = HEADER.to_string();
        for &(step, x) in rows {
            let phase = if step.saturating_sub(1) >= start { "adaptation" } else { "warm-start" };
            s.push_str(&format!("{step},{phase},{x},1.5,200,50,0.250\n"));
        }
        s
    }

    #[test]
    fn max_mean_and_masd_over_the_window() {
        let dir = Scratch::new("mmm");
        // Warm start 0..=30, change at 30: the evaluation at 30 saw the unchanged world.
        let rows = [(0, 0.9), (10, 0.8), (20, 0.9), (30, 1.0), (40, 0.1), (50, 0.3), (60, 0.2), (70, 0.6)];
        let path = dir.file(&csv_text(&rows, 30));
        let all = read_eval_csv(&path).unwrap();
        assert_eq!(all.len(), 8);
        assert_eq!(
            all[4],
            EvalRow {
                step: 40,
                phase: "adaptation".into(),
                success_rate: 0.1,
                mean_return: 1.5,
                mean_length: 200.0,
                episodes: 50,
                wall_seconds: 0.25
            }
        );
        let w = adaptation_window(&all, Some(30), Window::AfterStart, Measure::Success);
        assert_eq!(w.iter().map(|r| r.step).collect::<Vec<_>>(), [40, 50, 60, 70]);
        assert!(w.iter().all(|r| r.phase == "adaptation"), "the window is the adaptation-phase evaluations");
        let m = RunMetrics::of(w, Measure::Success).unwrap();
        assert_eq!(m.evaluations, 4);
        assert_eq!(m.max, 0.6);
        assert!((m.mean - 0.3).abs() < 1e-12, "{}", m.mean);
        // |0.3−0.1| + |0.2−0.3| + |0.6−0.2| = 0.7 over N−1 = 3.
        assert!((m.masd.unwrap() - 0.7 / 3.0).abs() < 1e-12, "{:?}", m.masd);
    }

    #[test]
    fn paper_schedule_has_150_m1_evaluations() {
        let dir = Scratch::new("paper");
        let rows: Vec<(u64, f64)> = (0..=200).map(|i| (i * 10_000, (i % 7) as f64 / 10.0)).collect();
        let all = read_eval_csv(&dir.file(&csv_text(&rows, 500_000))).unwrap();
        assert_eq!(all.len(), 201);
        let w = adaptation_window(&all, Some(500_000), Window::AfterStart, Measure::Success);
        assert_eq!(w.len(), 150, "docs/experiment.md: evaluations at 510k … 2M");
        assert_eq!((w[0].step, w[149].step), (510_000, 2_000_000));
    }

    #[test]
    fn start_zero_includes_the_initial_evaluation() {
        let rows = [(0, 0.0), (10, 0.5), (20, 0.25)];
        let dir = Scratch::new("zero");
        let all = read_eval_csv(&dir.file(&csv_text(&rows, 0))).unwrap();
        assert_eq!(adaptation_window(&all, Some(0), Window::AfterStart, Measure::Success).len(), 3);
        assert_eq!(
            adaptation_window(&all, None, Window::AfterStart, Measure::Success).len(),
            3,
            "no scenario: every evaluation"
        );
        // A start after the last evaluation leaves an empty window and no metrics.
        let w = adaptation_window(&all, Some(20), Window::AfterStart, Measure::Success);
        assert!(w.is_empty());
        assert_eq!(RunMetrics::of(w, Measure::Success), None);
    }

    #[test]
    fn seed_script_window_waits_for_the_drop_below_half() {
        let rows = [(0, 0.9), (10, 0.9), (20, 0.8), (30, 0.7), (40, 0.4), (50, 0.9)];
        let dir = Scratch::new("seed");
        let all = read_eval_csv(&dir.file(&csv_text(&rows, 20))).unwrap();
        let ours = adaptation_window(&all, Some(20), Window::AfterStart, Measure::Success);
        assert_eq!(ours.iter().map(|r| r.step).collect::<Vec<_>>(), [30, 40, 50]);
        let seed = adaptation_window(&all, Some(20), Window::SeedScript, Measure::Success);
        assert_eq!(seed.iter().map(|r| r.step).collect::<Vec<_>>(), [40, 50]);
        // SEED's rule may include the evaluation at exactly `start` (unchanged world) when it is below 0.5.
        let rows = [(0, 0.2), (10, 0.3), (20, 0.1), (30, 0.9)];
        let all = read_eval_csv(&dir.file(&csv_text(&rows, 20))).unwrap();
        let seed = adaptation_window(&all, Some(20), Window::SeedScript, Measure::Success);
        assert_eq!(seed.iter().map(|r| r.step).collect::<Vec<_>>(), [20, 30]);
        assert_eq!(
            adaptation_window(&all, Some(0), Window::SeedScript, Measure::Success).len(),
            4,
            "PPO without warm start"
        );
    }

    #[test]
    fn a_world_without_success_is_measured_by_its_return() {
        // Pendulum-like returns; success is 0 throughout, as eval-proc writes it for such a world.
        let dir = Scratch::new("return");
        let mut text = HEADER.to_string();
        for (step, ret) in [(0, -1200.0), (10, -900.0), (20, -800.0), (30, -1100.0), (40, -600.0), (50, -700.0)] {
            let phase = if step >= 21 { "adaptation" } else { "warm-start" };
            text.push_str(&format!("{step},{phase},0,{ret},200,5,0.1\n"));
        }
        let all = read_eval_csv(&dir.file(&text)).unwrap();
        let w = adaptation_window(&all, Some(20), Window::AfterStart, Measure::Return);
        assert_eq!(w.iter().map(|r| r.step).collect::<Vec<_>>(), [30, 40, 50]);
        let m = RunMetrics::of(w, Measure::Return).unwrap();
        assert_eq!((m.evaluations, m.max), (3, -600.0));
        assert!((m.mean - (-800.0)).abs() < 1e-9, "{m:?}");
        // |−600 − (−1100)| + |−700 − (−600)| = 600 over N − 1 = 2.
        assert!((m.masd.unwrap() - 300.0).abs() < 1e-9, "{m:?}");
        // The same rows by success: all zeros.
        let s = RunMetrics::of(w, Measure::Success).unwrap();
        assert_eq!((s.max, s.mean, s.masd), (0.0, 0.0, Some(0.0)));
        // SEED's rule waits for success < 0.5, which a success of 0 meets at once: from step 20 on. For
        // returns there is no such test: from the first evaluation at or after the start, also step 20.
        let seed = adaptation_window(&all, Some(20), Window::SeedScript, Measure::Return);
        assert_eq!(seed.iter().map(|r| r.step).collect::<Vec<_>>(), [20, 30, 40, 50]);
        // A success rate that stays high would keep SEED's window shut; returns do not.
        let high: Vec<EvalRow> = all.iter().cloned().map(|r| EvalRow { success_rate: 0.9, ..r }).collect();
        assert!(adaptation_window(&high, Some(20), Window::SeedScript, Measure::Success).is_empty());
        assert_eq!(adaptation_window(&high, Some(20), Window::SeedScript, Measure::Return).len(), 4);
        assert_eq!((Measure::for_world(true), Measure::for_world(false)), (Measure::Success, Measure::Return));
    }

    #[test]
    fn masd_edge_cases() {
        assert_eq!(masd(&[]), None);
        assert_eq!(masd(&[0.4]), None);
        assert_eq!(masd(&[0.4, 0.4, 0.4]), Some(0.0));
        assert_eq!(masd(&[0.0, 1.0, 0.0, 1.0]), Some(1.0));
        let single = RunMetrics::of(
            &[EvalRow {
                step: 1,
                phase: "adaptation".into(),
                success_rate: 0.06,
                mean_return: 0.0,
                mean_length: 0.0,
                episodes: 50,
                wall_seconds: 0.0,
            }],
            Measure::Success,
        )
        .unwrap();
        assert_eq!((single.max, single.mean, single.masd), (0.06, 0.06, None));
    }

    #[test]
    fn mean_and_population_std_over_seeds() {
        let s = MeanStd::of(&[0.9, 0.95, 1.0]).unwrap();
        assert!((s.mean - 0.95).abs() < 1e-12);
        // Population std: sqrt(((0.05)² + 0 + (0.05)²) / 3).
        assert!((s.std - (0.005f64 / 3.0).sqrt()).abs() < 1e-12, "{}", s.std);
        assert_eq!(s.n, 3);
        assert_eq!(MeanStd::of(&[0.5]).unwrap().std, 0.0);
        assert_eq!(MeanStd::of(&[]), None);
    }

    #[test]
    fn bad_files_name_file_and_line() {
        let dir = Scratch::new("bad");
        let e = read_eval_csv(&dir.file(&format!("{HEADER}0,warm-start,0.5,1,2,3,0.1\n10,warm-start,1.5,1,2,3,0.1\n")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("eval.csv") && e.contains("line 3") && e.contains("1.5"), "{e}");
        let e =
            read_eval_csv(&dir.file(&format!("{HEADER}10,warm-start,0.5,1,2,3,0.1\n10,warm-start,0.5,1,2,3,0.1\n")))
                .unwrap_err()
                .to_string();
        assert!(e.contains("line 3") && e.contains("step 10 does not follow step 10"), "{e}");
        let e = read_eval_csv(&dir.file(&format!("{HEADER}ten,warm-start,0.5,1,2,3,0.1\n"))).unwrap_err().to_string();
        assert!(e.contains("eval.csv") && e.contains("line: 2"), "{e}");
        let e = read_eval_csv(&dir.0.join("missing.csv")).unwrap_err().to_string();
        assert!(e.contains("missing.csv"), "{e}");
        // A header-only file (a run that never evaluated) is empty, not an error.
        assert!(read_eval_csv(&dir.file(HEADER)).unwrap().is_empty());
    }

    #[test]
    fn scenario_names_come_back_from_resolved_configs() {
        let base =
            "experiment = \"t\"\nsteps = 100\n[task]\nname = \"quadruped-reach\"\n[learner]\nmethod = \"obgd\"\n";
        for preset in ["broken-leg", "slippery-floor", "goal-shift", "none"] {
            let text = format!("{base}[scenario]\npreset = \"{preset}\"\nstart = 40\n");
            let text = if preset == "none" { format!("{base}[scenario]\npreset = \"none\"\n") } else { text };
            let cfg = RunConfig::from_toml(&text, Path::new("x.toml")).unwrap();
            // Through the resolved file, as the report reads it from a run directory.
            let saved = cfg.to_toml();
            assert_eq!(saved.contains(&format!("name = \"{preset}\"")), preset != "none", "{saved}");
            let resolved = RunConfig::from_toml(&saved, Path::new("config.toml")).unwrap();
            assert_eq!(resolved, cfg);
            assert_eq!(scenario_name(&resolved), preset);
            assert_eq!(scenario_start(&resolved.scenario), (preset != "none").then_some(40));
            // A config saved before the name was kept gets it back, so it still equals the sweep's.
            let old = saved.replace(&format!("name = \"{preset}\"\n"), "");
            assert_eq!(RunConfig::from_toml(&old, Path::new("old.toml")).unwrap(), cfg);
        }
        // A preset with more perturbations keeps its name; a list of no preset's is `custom`.
        let extra = "[[scenario.perturbations]]\nkind = \"payload-mass\"\nstart = 7\nmass = 2.0\n";
        let text = format!("{base}[scenario]\npreset = \"broken-leg\"\n{extra}");
        let cfg = RunConfig::from_toml(&text, Path::new("y")).unwrap();
        assert_eq!((scenario_name(&cfg), scenario_start(&cfg.scenario)), ("broken-leg", Some(7)));
        let cfg = RunConfig::from_toml(&format!("{base}{extra}"), Path::new("z")).unwrap();
        assert_eq!(scenario_name(&cfg), "custom");
        for (bad, why) in [
            ("name = \"wobbly\"\n", "no preset"),
            ("preset = \"broken-leg\"\nname = \"goal-shift\"\n", "one of the two"),
        ] {
            let e =
                RunConfig::from_toml(&format!("{base}[scenario]\n{bad}"), Path::new("w.toml")).unwrap_err().to_string();
            assert!(e.contains("w.toml") && e.contains("scenario.name") && e.contains(why), "{e}");
        }
    }
}
