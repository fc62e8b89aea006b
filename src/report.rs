//! `streamrl report`: the paper's Table 1 (quadruped) or Table 3 (manipulation) of max / mean success
//! over M1, Table 2 (MASD over M1) and learning curves in the style of its Fig. 3, from a sweep's run
//! directories.
//!
//! Runs are found as `<dir>/<experiment>/<seed>/` with a resolved `config.toml`, a `run.json` and an
//! `eval.csv`; only runs whose `run.json` says `complete` and whose `eval.csv` has every evaluation the
//! config schedules count (the others are listed in the tables' notes). A run's row is its method (the
//! paper's names and order, [`ROWS`]) or, for evaluate-only runs ([`crate::evaluate`]), "Pretrained
//! Policy" / "Pretrained Policy (with LN)"; its column ([`Column`]) is its task and its scenario,
//! recovered from the resolved perturbations ([`metrics::scenario_name`]). Per run the
//! metrics are taken over M1 ([`metrics::adaptation_window`]); per cell they are averaged over seeds
//! (mean ± population std).
//!
//! Text is drawn with the DejaVu Sans font bundled in `assets/fonts/` through plotters' `ab_glyph`
//! backend, so plots render the same on any machine without system fonts or fontconfig.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, anyhow, bail};
use common::config::{Method, RunConfig};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::evaluate;
use crate::metrics::{self, EvalRow, MeanStd, RunMetrics, Window};
use crate::run_dir::{RunMode, RunStatus};

/// Table 1's learning rows, in the paper's order: (method, label). Methods not listed
/// follow them under their config name.
pub const ROWS: [(Method, &str); 7] = [
    (Method::Adam, "Adam"),
    (Method::ObGd, "ObGD"),
    (Method::AdaptiveObGd, "AdaptiveObGD"),
    (Method::AdaptiveObGdCbp, "AdaptiveObGD + CBP"),
    (Method::AdaptiveObGdLn, "AdaptiveObGD + LN"),
    (Method::PpoNoWarmStart, "Batch PPO (No Warm-Start)"),
    (Method::Ppo, "Batch PPO"),
];

/// Table 1's columns in the paper's order: (preset, label); other scenarios follow.
pub const SCENARIOS: [(&str, &str); 5] = [
    ("broken-leg", "Broken Leg"),
    ("goal-shift", "Goal Shift"),
    ("slippery-floor", "Slippery Floor"),
    ("impaired-joints", "Impaired Joints"),
    ("none", "No Change"),
];

/// The tasks in the paper's order (Table 1 is the quadruped's, Table 3 the manipulation tasks') and the
/// name their columns carry; the quadruped's columns are named by scenario alone, as in Table 1.
const TASKS: [(&str, &str); 3] =
    [("quadruped-reach", ""), ("push-cube", "Push Cube"), ("transport-box", "Transport Box")];

/// A table column and a plot panel: one scenario of one task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Column {
    /// Task config name, e.g. `push-cube`.
    pub task: &'static str,
    /// Scenario preset name (`custom` if none matches).
    pub scenario: &'static str,
}

impl Column {
    /// The column of a run.
    pub fn of(cfg: &RunConfig) -> Self {
        Self { task: cfg.task.name.name(), scenario: metrics::scenario_name(cfg) }
    }

    /// A column of the quadruped's table (Table 1).
    pub fn is_quadruped(&self) -> bool {
        self.task == TASKS[0].0
    }

    /// Sort key: the paper's task order, then its scenario order.
    fn rank(&self) -> (usize, usize, &'static str, &'static str) {
        let task = TASKS.iter().position(|(t, _)| *t == self.task).unwrap_or(TASKS.len());
        (task, scenario_label(self.scenario).0, self.task, self.scenario)
    }

    /// "Broken Leg" for the quadruped (Table 1), "Push Cube (Goal Shift)" for the others (Table 3).
    pub fn label(&self) -> String {
        let scenario = scenario_label(self.scenario).1;
        match TASKS.iter().find(|(t, _)| *t == self.task) {
            Some((_, "")) => scenario,
            Some((_, task)) => format!("{task} ({scenario})"),
            None => format!("{} ({scenario})", self.task),
        }
    }

    /// CSV column prefix: `broken_leg` for the quadruped, `push_cube_goal_shift` for the others.
    fn csv_key(&self) -> String {
        let key =
            if self.is_quadruped() { self.scenario.to_string() } else { format!("{}-{}", self.task, self.scenario) };
        key.replace('-', "_")
    }
}

/// A table row: its position and its label.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RowKey {
    /// Sort rank (the paper's order).
    pub rank: usize,
    /// Label, e.g. "AdaptiveObGD + LN".
    pub label: String,
    /// Whether the row is an evaluate-only policy (no learning, no Mean column, no MASD).
    pub evaluate_only: bool,
}

/// The row of a run: its method, or the kind of frozen policy an evaluate-only run evaluated.
pub fn row_key(cfg: &RunConfig, evaluate_only: bool) -> RowKey {
    let name = cfg.learner.method.name();
    if evaluate_only {
        let ln = cfg.learner.method.layer_norm();
        let (rank, label) = match (cfg.learner.pretrained.is_some(), ln) {
            (true, false) => (ROWS.len(), "Pretrained Policy"),
            (true, true) => (ROWS.len() + 1, "Pretrained Policy (with LN)"),
            (false, false) => (ROWS.len() + 2, "Fresh Network (no checkpoint)"),
            (false, true) => (ROWS.len() + 3, "Fresh Network (with LN, no checkpoint)"),
        };
        return RowKey { rank, label: label.into(), evaluate_only };
    }
    match ROWS.iter().position(|(m, _)| *m == cfg.learner.method) {
        Some(i) => RowKey { rank: i, label: format!("{}{}", ROWS[i].1, variant(cfg)), evaluate_only },
        None => RowKey { rank: ROWS.len() + 10, label: name.into(), evaluate_only },
    }
}

/// What sets a run's CBP apart from the method's defaults, as a label suffix, e.g. " (ρ = 1e-5)": such a
/// run is its own row beside the method's, not another seed of it.
fn variant(cfg: &RunConfig) -> String {
    let (cbp, default) = (&cfg.learner.cbp, common::config::CbpConfig::default());
    if cfg.learner.method != common::config::Method::AdaptiveObGdCbp || *cbp == default {
        return String::new();
    }
    let mut parts = Vec::new();
    if cbp.replacement_rate != default.replacement_rate {
        parts.push(format!("ρ = {:e}", cbp.replacement_rate));
    }
    if cbp.utility != default.utility {
        parts.push(format!("{} utility", cbp.utility.name()));
    }
    if cbp.maturity != default.maturity {
        parts.push(format!("m = {}", cbp.maturity));
    }
    if cbp.decay != default.decay {
        parts.push(format!("η = {}", cbp.decay));
    }
    format!(" ({})", parts.join(", "))
}

/// Column rank and label of a scenario preset name.
fn scenario_label(name: &str) -> (usize, String) {
    match SCENARIOS.iter().position(|(n, _)| *n == name) {
        Some(i) => (i, SCENARIOS[i].1.to_string()),
        None => (SCENARIOS.len(), name.to_string()),
    }
}

/// One complete run, read back from its directory.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// Its directory.
    pub dir: PathBuf,
    /// Its resolved config.
    pub cfg: RunConfig,
    /// Table row.
    pub row: RowKey,
    /// Its column: task and scenario.
    pub column: Column,
    /// The scenario's first perturbed transition.
    pub start: Option<u64>,
    /// Every evaluation.
    pub evals: Vec<EvalRow>,
    /// Metrics over M1 (none when M1 is empty).
    pub metrics: Option<RunMetrics>,
    /// Wall time of the run (`run.json`), seconds.
    pub wall_seconds: f64,
}

/// Read every run under each of `dirs` (`<dir>/<experiment>/<seed>/`). Returns the complete runs and,
/// for the others, a line saying why they were left out.
pub fn collect(dirs: &[PathBuf], window: Window) -> anyhow::Result<(Vec<RunRecord>, Vec<String>)> {
    let mut runs = Vec::new();
    let mut left_out = Vec::new();
    let mut exp_dirs: Vec<PathBuf> = Vec::new();
    for dir in dirs {
        let mut these: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        these.sort();
        exp_dirs.extend(these);
    }
    for exp in exp_dirs {
        let mut seed_dirs: Vec<PathBuf> = std::fs::read_dir(&exp)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("config.toml").exists())
            .collect();
        seed_dirs.sort();
        for run in seed_dirs {
            match read_run(&run, window) {
                Ok(Some(r)) => runs.push(r),
                Ok(None) => left_out.push(format!("{}: not complete", run.display())),
                Err(e) => left_out.push(format!("{}: {e:#}", run.display())),
            }
        }
    }
    Ok((runs, left_out))
}

fn read_run(dir: &Path, window: Window) -> anyhow::Result<Option<RunRecord>> {
    let Some(record) = crate::run_dir::RunRecord::read(dir)? else { return Ok(None) };
    if record.status != RunStatus::Complete {
        return Ok(None);
    }
    let evaluate_only = record.mode == RunMode::Evaluate;
    let cfg_path = dir.join("config.toml");
    let cfg = RunConfig::from_toml(&std::fs::read_to_string(&cfg_path)?, &cfg_path)?;
    // Numbers from another version of the task's world are not this world's.
    if let Some(why) = record.stale_world(cfg.task.name) {
        bail!("{why}");
    }
    let evals = metrics::read_eval_csv(&dir.join("eval.csv"))?;
    // A rerun into the directory of a complete run that died without writing run.json leaves the old
    // run.json beside a partial eval.csv: count a run only with all its evaluations (as the sweep does).
    let expected = if evaluate_only { vec![evaluate::evaluation_step(&cfg)] } else { cfg.eval.eval_steps(cfg.steps) };
    if evals.iter().map(|e| e.step).ne(expected.iter().copied()) {
        bail!("eval.csv has {} of {} evaluations", evals.len(), expected.len());
    }
    let start = metrics::scenario_start(&cfg.scenario);
    let metrics = RunMetrics::of(metrics::adaptation_window(&evals, start, window));
    Ok(Some(RunRecord {
        dir: dir.to_path_buf(),
        row: row_key(&cfg, evaluate_only),
        column: Column::of(&cfg),
        start,
        cfg,
        evals,
        metrics,
        wall_seconds: record.wall_seconds,
    }))
}

/// The row of each run, with the experiment name added to the label where two experiments share a
/// (row, column) cell, so that they are never averaged as if they were seeds (tables and curves alike).
fn distinct_rows(runs: &[RunRecord]) -> Vec<RowKey> {
    let mut experiments: BTreeMap<(&RowKey, Column), BTreeSet<&str>> = BTreeMap::new();
    for r in runs {
        experiments.entry((&r.row, r.column)).or_default().insert(&r.cfg.experiment);
    }
    runs.iter()
        .map(|r| {
            let mut row = r.row.clone();
            if experiments[&(&r.row, r.column)].len() > 1 {
                row.label = format!("{} [{}]", row.label, r.cfg.experiment);
            }
            row
        })
        .collect()
}

/// One cell of the tables: a (row, column) over seeds.
#[derive(Debug, Clone)]
pub struct Cell {
    /// Max success over M1, mean ± std over seeds.
    pub max: MeanStd,
    /// Mean success over M1, mean ± std over seeds.
    pub mean: MeanStd,
    /// MASD over M1, over the seeds that have one.
    pub masd: Option<MeanStd>,
    /// The runs' seeds.
    pub seeds: Vec<u64>,
    /// The runs' metrics, in the order of `seeds`.
    pub per_seed: Vec<RunMetrics>,
}

/// Tables 1 and 2 in numbers.
#[derive(Debug, Clone)]
pub struct Tables {
    /// Rows in the paper's order.
    pub rows: Vec<RowKey>,
    /// Columns in the paper's order.
    pub columns: Vec<Column>,
    /// Cells that have runs.
    pub cells: BTreeMap<(RowKey, Column), Cell>,
    /// Runs with an empty M1 window (named in the notes).
    pub empty_windows: Vec<String>,
}

impl Tables {
    /// Group runs into cells. Two experiments landing in one cell (same method, task and scenario, e.g. two
    /// learning rates) would be averaged as if they were seeds, so such rows get the experiment name
    /// added to their label instead.
    pub fn new(runs: &[RunRecord]) -> Self {
        let mut values: BTreeMap<(RowKey, Column), Vec<(u64, RunMetrics)>> = BTreeMap::new();
        let mut empty_windows = Vec::new();
        for (r, row) in runs.iter().zip(distinct_rows(runs)) {
            match r.metrics {
                Some(m) => values.entry((row, r.column)).or_default().push((r.cfg.seed, m)),
                None => empty_windows.push(r.dir.display().to_string()),
            }
        }
        let mut cells = BTreeMap::new();
        for (key, v) in values {
            let col = |f: &dyn Fn(&RunMetrics) -> f64| MeanStd::of(&v.iter().map(|(_, m)| f(m)).collect::<Vec<_>>());
            let masds: Vec<f64> = v.iter().filter_map(|(_, m)| m.masd).collect();
            cells.insert(
                key,
                Cell {
                    max: col(&|m| m.max_success).expect("a cell has runs"),
                    mean: col(&|m| m.mean_success).expect("a cell has runs"),
                    masd: MeanStd::of(&masds),
                    seeds: v.iter().map(|(s, _)| *s).collect(),
                    per_seed: v.iter().map(|(_, m)| *m).collect(),
                },
            );
        }
        let rows: BTreeSet<RowKey> = cells.keys().map(|(r, _)| r.clone()).collect();
        let mut columns: Vec<Column> = cells.keys().map(|(_, c)| *c).collect::<BTreeSet<_>>().into_iter().collect();
        columns.sort_by_key(Column::rank);
        Self { rows: rows.into_iter().collect(), columns, cells, empty_windows }
    }

    fn cell(&self, row: &RowKey, column: Column) -> Option<&Cell> {
        self.cells.get(&(row.clone(), column))
    }

    /// Every column is a manipulation task: the paper's Table 3 rather than Table 1.
    fn manipulation_only(&self) -> bool {
        !self.columns.iter().any(Column::is_quadruped)
    }

    /// Which of the paper's tables these columns are, and of which tasks.
    fn paper_tables(&self) -> (&'static str, &'static str) {
        match (self.manipulation_only(), self.columns.iter().all(Column::is_quadruped)) {
            (true, _) => ("Table 3", "manipulation"),
            (false, true) => ("Table 1", "quadruped"),
            (false, false) => ("Tables 1 and 3", "quadruped and manipulation"),
        }
    }

    /// The most common number of seeds per cell (cells with another count are marked).
    fn usual_seeds(&self) -> usize {
        let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
        for c in self.cells.values() {
            *counts.entry(c.seeds.len()).or_default() += 1;
        }
        counts.into_iter().max_by_key(|&(n, k)| (k, n)).map_or(0, |(n, _)| n)
    }

    fn best(&self, column: Column, f: &dyn Fn(&Cell) -> f64) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| !r.evaluate_only)
            .filter_map(|r| self.cell(r, column).map(f))
            .fold(None, |b: Option<f64>, x| Some(b.map_or(x, |b| b.max(x))))
    }
}

/// `mean ± std` to three decimals, as the tables print a cell.
pub(crate) fn pm(m: &MeanStd) -> String {
    format!("{:.3} ± {:.3}", m.mean, m.std)
}

fn seeds_note(c: &Cell, usual: usize) -> String {
    if c.seeds.len() == usual { String::new() } else { format!(" (n={})", c.seeds.len()) }
}

/// What the tables' notes say about the M1 window.
fn window_note(window: Window) -> &'static str {
    match window {
        Window::AfterStart => {
            "M1 = the evaluations of the changed world (step − 1 ≥ the scenario's start; with the paper's \
             schedule the 150 evaluations at 510k … 2M). SEED's analysis script instead starts at the first \
             evaluation with step ≥ start and success < 0.5 (`--window seed-script`)."
        }
        Window::SeedScript => {
            "M1 = SEED's analysis-script window: from the first evaluation with step ≥ the scenario's start \
             and success < 0.5 (from the first evaluation when the start is 0)."
        }
    }
}

fn notes(t: &Tables, left_out: &[String], window: Window) -> String {
    let mut s = format!(
        "\n{}\nMean ± population std over seeds; {} per cell unless marked (n=…).\n",
        window_note(window),
        match t.usual_seeds() {
            1 => "1 seed".to_string(),
            n => format!("{n} seeds"),
        }
    );
    for (what, list) in [("Runs with an empty M1 window", &t.empty_windows), ("Runs left out", &left_out.to_vec())] {
        if !list.is_empty() {
            let _ = writeln!(s, "\n{what}:\n");
            for l in list {
                let _ = writeln!(s, "- {l}");
            }
        }
    }
    s
}

/// Table 1 (quadruped) or Table 3 (manipulation) as Markdown: per column Max and Mean, best learning
/// method in bold.
pub fn table1_markdown(t: &Tables, left_out: &[String], window: Window) -> String {
    let usual = t.usual_seeds();
    let (table, tasks) = t.paper_tables();
    let mut s =
        format!("# {table}. Average success rates ± std across seeds on {tasks} adaptation scenarios\n\n| Method |");
    for col in &t.columns {
        let l = col.label();
        let _ = write!(s, " {l} Max | {l} Mean |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---|---|".repeat(t.columns.len()));
    s.push('\n');
    for row in &t.rows {
        let _ = write!(s, "| {} |", row.label);
        for &col in &t.columns {
            let Some(c) = t.cell(row, col) else {
                s.push_str(" | |");
                continue;
            };
            let bold = |x: f64, best: Option<f64>| !row.evaluate_only && best == Some(x);
            let max = if bold(c.max.mean, t.best(col, &|c| c.max.mean)) {
                format!("**{:.3}** ± {:.3}", c.max.mean, c.max.std)
            } else {
                pm(&c.max)
            };
            let mean = if row.evaluate_only {
                "–".to_string()
            } else if bold(c.mean.mean, t.best(col, &|c| c.mean.mean)) {
                format!("**{:.3}** ± {:.3}", c.mean.mean, c.mean.std)
            } else {
                pm(&c.mean)
            };
            let _ = write!(s, " {max}{} | {mean} |", seeds_note(c, usual));
        }
        s.push('\n');
    }
    s + &notes(t, left_out, window)
}

/// Table 2 as Markdown: MASD per column for the learning methods (the paper reports MASD for the
/// quadruped only; manipulation columns get the same metric).
pub fn table2_markdown(t: &Tables, left_out: &[String], window: Window) -> String {
    let usual = t.usual_seeds();
    let tasks = t.paper_tables().1;
    let mut s = format!(
        "# Table 2. Average MASD ± std across seeds during the {tasks} adaptation phase (lower is more stable)\n\n\
         | Method |"
    );
    for col in &t.columns {
        let _ = write!(s, " {} |", col.label());
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(t.columns.len()));
    s.push('\n');
    for row in t.rows.iter().filter(|r| !r.evaluate_only) {
        let _ = write!(s, "| {} |", row.label);
        for &col in &t.columns {
            match t.cell(row, col).and_then(|c| c.masd.map(|m| (c, m))) {
                Some((c, m)) => {
                    let _ = write!(s, " {}{} |", pm(&m), seeds_note(c, usual));
                }
                None => s.push_str(" |"),
            }
        }
        s.push('\n');
    }
    s + &notes(t, left_out, window)
}

fn csv_writer() -> csv::Writer<Vec<u8>> {
    csv::Writer::from_writer(Vec::new())
}

fn csv_finish(w: csv::Writer<Vec<u8>>) -> anyhow::Result<String> {
    Ok(String::from_utf8(w.into_inner().map_err(|e| anyhow!("{e}"))?)?)
}

fn num(x: f64) -> String {
    format!("{x}")
}

/// Table 1 as CSV, the paper's layout flattened: one row per method; per scenario `<s>_max`,
/// `<s>_max_std`, `<s>_mean`, `<s>_mean_std`, `<s>_seeds` (full precision; empty where there is no run,
/// and no Mean for evaluate-only rows).
pub fn table1_csv(t: &Tables) -> anyhow::Result<String> {
    let mut w = csv_writer();
    let mut header = vec!["method".to_string()];
    for col in &t.columns {
        let k = col.csv_key();
        header.extend(["max", "max_std", "mean", "mean_std", "seeds"].map(|c| format!("{k}_{c}")));
    }
    w.write_record(&header)?;
    for row in &t.rows {
        let mut rec = vec![row.label.clone()];
        for &col in &t.columns {
            match t.cell(row, col) {
                Some(c) if row.evaluate_only => {
                    rec.extend([num(c.max.mean), num(c.max.std), String::new(), String::new()]);
                    rec.push(c.seeds.len().to_string());
                }
                Some(c) => {
                    rec.extend([num(c.max.mean), num(c.max.std), num(c.mean.mean), num(c.mean.std)]);
                    rec.push(c.seeds.len().to_string());
                }
                None => rec.extend(std::iter::repeat_n(String::new(), 5)),
            }
        }
        w.write_record(&rec)?;
    }
    csv_finish(w)
}

/// Table 2 as CSV: one row per learning method; per scenario `<s>_masd`, `<s>_masd_std`, `<s>_seeds`.
pub fn table2_csv(t: &Tables) -> anyhow::Result<String> {
    let mut w = csv_writer();
    let mut header = vec!["method".to_string()];
    for col in &t.columns {
        let k = col.csv_key();
        header.extend(["masd", "masd_std", "seeds"].map(|c| format!("{k}_{c}")));
    }
    w.write_record(&header)?;
    for row in t.rows.iter().filter(|r| !r.evaluate_only) {
        let mut rec = vec![row.label.clone()];
        for &col in &t.columns {
            match t.cell(row, col).and_then(|c| c.masd) {
                Some(m) => rec.extend([num(m.mean), num(m.std), m.n.to_string()]),
                None => rec.extend(std::iter::repeat_n(String::new(), 3)),
            }
        }
        w.write_record(&rec)?;
    }
    csv_finish(w)
}

/// One learning curve of a panel: success rate mean ± std over seeds at each (aligned) step.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Row (method).
    pub row: RowKey,
    /// (step, mean, std, seeds) in step order.
    pub points: Vec<(u64, f64, f64, usize)>,
}

/// One panel: a column's curves and where its change happens.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Task and scenario.
    pub column: Column,
    /// The warm-start/adaptation boundary (the most common scenario start of its runs).
    pub boundary: Option<u64>,
    /// One curve per method, in table order.
    pub curves: Vec<Curve>,
}

/// The curves of the learning runs, one panel per column. Runs whose scenario starts elsewhere than
/// the panel's boundary (batch PPO without warm start starts its change at step 0) are shifted so that
/// their change lines up with the boundary. Two experiments of one method in one scenario are two curves,
/// labelled as in the tables.
pub fn panels(runs: &[RunRecord]) -> Vec<Panel> {
    let mut by_column: BTreeMap<_, Vec<(&RunRecord, RowKey)>> = BTreeMap::new();
    for (r, row) in runs.iter().zip(distinct_rows(runs)).filter(|(r, _)| !r.row.evaluate_only) {
        by_column.entry(r.column.rank()).or_default().push((r, row));
    }
    let mut out = Vec::new();
    for (_, rs) in by_column {
        let mut starts: BTreeMap<u64, usize> = BTreeMap::new();
        for (r, _) in &rs {
            if let Some(s) = r.start {
                *starts.entry(s).or_default() += 1;
            }
        }
        let boundary = starts.into_iter().max_by_key(|&(s, n)| (n, s)).map(|(s, _)| s);
        let mut by_row: BTreeMap<RowKey, BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
        for (r, row) in &rs {
            let shift = match (boundary, r.start) {
                (Some(b), Some(s)) => b as i128 - s as i128,
                _ => 0,
            };
            let series = by_row.entry(row.clone()).or_default();
            for e in &r.evals {
                let x = (e.step as i128 + shift).max(0) as u64;
                series.entry(x).or_default().push(e.success_rate);
            }
        }
        let curves = by_row
            .into_iter()
            .map(|(row, series)| Curve {
                row,
                points: series
                    .into_iter()
                    .map(|(x, ys)| {
                        let m = MeanStd::of(&ys).expect("non-empty");
                        (x, m.mean, m.std, m.n)
                    })
                    .collect(),
            })
            .collect();
        out.push(Panel { column: rs[0].0.column, boundary, curves });
    }
    out
}

/// Colour of a row: fixed per method so a method looks the same in every panel and report.
fn row_color(row: &RowKey) -> RGBColor {
    const PALETTE: [RGBColor; 10] = [
        RGBColor(140, 86, 75),   // Adam: brown
        RGBColor(255, 127, 14),  // ObGD: orange
        RGBColor(31, 119, 180),  // AdaptiveObGD: blue
        RGBColor(44, 160, 44),   // + CBP: green
        RGBColor(214, 39, 40),   // + LN: red
        RGBColor(148, 103, 189), // PPO (no warm start): purple
        RGBColor(227, 119, 194), // PPO: pink
        RGBColor(188, 189, 34),  // olive
        RGBColor(23, 190, 207),  // cyan
        RGBColor(127, 127, 127), // grey
    ];
    PALETTE[row.rank.min(PALETTE.len() - 1)]
}

/// Family name the bundled font is registered under.
pub(crate) const FONT: &str = "sans-serif";
/// Bottom of the success-rate axis: a little room below 0 so that a curve at 0 is not hidden under the
/// x axis.
const Y_MIN: f64 = -0.025;
static FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Register the bundled font with plotters (once).
pub(crate) fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()) {
        Ok(())
    } else {
        bail!("the bundled font assets/fonts/DejaVuSans.ttf did not load")
    }
}

/// Pixel size of the figure: panels of 760×540 side by side (at most three a row), a title strip and a
/// legend strip.
fn figure_size(panels: usize, legend_lines: u32) -> (u32, u32, usize) {
    let cols = panels.clamp(1, 3);
    let rows = panels.div_ceil(3).max(1);
    (cols as u32 * 760, 70 + rows as u32 * 540 + legend_h(legend_lines), cols)
}

fn legend_h(lines: u32) -> u32 {
    20 + 40 * lines
}

/// Legend entries laid out in lines no wider than `width`: (line, x offset, row).
fn legend_layout(labels: &[(String, RGBColor)], width: u32, text_w: &dyn Fn(&str) -> u32) -> Vec<(u32, i32, usize)> {
    let mut out = Vec::new();
    let (mut line, mut used) = (0u32, 0u32);
    let mut lines: Vec<Vec<(usize, u32)>> = vec![vec![]];
    for (i, (label, _)) in labels.iter().enumerate() {
        let w = 50 + text_w(label) + 40;
        if used + w > width.saturating_sub(40) && used > 0 {
            line += 1;
            used = 0;
            lines.push(vec![]);
        }
        lines[line as usize].push((i, w));
        used += w;
    }
    for (l, entries) in lines.iter().enumerate() {
        let total: u32 = entries.iter().map(|(_, w)| w).sum();
        let mut x = (width.saturating_sub(total) / 2) as i32;
        for &(i, w) in entries {
            out.push((l as u32, x, i));
            x += w as i32;
        }
    }
    out
}

const LEGEND_FONT_SIZE: f64 = 21.0;

/// Width of a legend label in pixels (the bundled font's metrics, the same for every backend).
fn legend_text_width(text: &str) -> u32 {
    (FONT, LEGEND_FONT_SIZE).into_font().box_size(text).map_or(200, |s| s.0)
}

/// The legend: every curve's row once, in table order, with its colour. A method has one colour; further
/// rows of the same method (two experiments of it) get darker shades of it.
fn legend_entries(panels: &[Panel]) -> Vec<(RowKey, RGBColor)> {
    let rows: BTreeSet<&RowKey> = panels.iter().flat_map(|p| p.curves.iter().map(|c| &c.row)).collect();
    let mut labels: Vec<(RowKey, RGBColor)> = Vec::new();
    for row in rows {
        let k = labels.iter().filter(|(r, _)| r.rank == row.rank).count() as f64;
        let RGBColor(r, g, b) = row_color(row);
        let f = 1.0 - 0.7 * (1.0 - 0.6f64.powf(k));
        let shade = |c: u8| (c as f64 * f).round() as u8;
        labels.push((row.clone(), RGBColor(shade(r), shade(g), shade(b))));
    }
    labels
}

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel], cols: usize) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing the curves: {e}");
    root.fill(&WHITE).map_err(e)?;
    let (w, h) = root.dim_in_pixel();
    let labels = legend_entries(panels);
    let color_of = |row: &RowKey| labels.iter().find(|(r, _)| r == row).map_or(BLACK, |(_, c)| *c);
    let legend_font = (FONT, LEGEND_FONT_SIZE).into_font();
    let named: Vec<(String, RGBColor)> = labels.iter().map(|(r, c)| (r.label.clone(), *c)).collect();
    let layout = legend_layout(&named, w, &legend_text_width);
    let lines = layout.iter().map(|(l, _, _)| l + 1).max().unwrap_or(1);
    let (title, rest) = root.split_vertically(70);
    let (body, legend) = rest.split_vertically(h - 70 - legend_h(lines));
    let centered = |size: u32| TextStyle::from((FONT, size).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
    // One line when it fits (two or more panels); a title and a subtitle on a single panel's width.
    let (head, tail) = ("Success rate over the stream", "mean ± std over seeds (dashed line: the change)");
    let one_line = format!("{head}: {tail}");
    let title_font = (FONT, 27).into_font();
    if root.estimate_text_size(&one_line, &title_font.into()).is_ok_and(|s| s.0 + 40 <= w) {
        title.draw(&Text::new(one_line, (w as i32 / 2, 36), centered(27))).map_err(e)?;
    } else {
        title.draw(&Text::new(head, (w as i32 / 2, 22), centered(27))).map_err(e)?;
        title.draw(&Text::new(tail, (w as i32 / 2, 53), centered(21))).map_err(e)?;
    }
    let rows = panels.len().div_ceil(cols).max(1);
    for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
        let x_max =
            panel.curves.iter().flat_map(|c| c.points.last().map(|p| p.0)).max().unwrap_or(1).max(1) as f64 / 1e6;
        let caption = match panel.boundary {
            Some(b) => format!("{} (change at step {})", panel.column.label(), human_steps(b)),
            None => panel.column.label(),
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(caption, (FONT, 25))
            .margin_left(14)
            .margin_right(28)
            .margin_top(8)
            .margin_bottom(8)
            .x_label_area_size(64)
            .y_label_area_size(76)
            .build_cartesian_2d(0f64..x_max, Y_MIN..1.1f64)
            .map_err(e)?;
        let x_fmt = |v: &f64| if x_max < 0.1 { format!("{:.0}k", v * 1e3) } else { format!("{v:.2}") };
        let x_desc = if x_max < 0.1 { "stream step (thousands)" } else { "stream step (millions)" };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("success rate")
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&|v| if (-1e-9..=1.0 + 1e-9).contains(v) { format!("{v:.1}") } else { String::new() })
            .label_style((FONT, 18))
            .axis_desc_style((FONT, 21))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(e)?;
        for c in &panel.curves {
            let color = color_of(&c.row);
            let x = |s: u64| s as f64 / 1e6;
            let upper = c.points.iter().map(|p| (x(p.0), (p.1 + p.2).min(1.0)));
            let lower = c.points.iter().rev().map(|p| (x(p.0), (p.1 - p.2).max(0.0)));
            let band: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.16)))).map_err(e)?;
            chart
                .draw_series(LineSeries::new(c.points.iter().map(|p| (x(p.0), p.1)), color.stroke_width(3)))
                .map_err(e)?;
        }
        if let Some(b) = panel.boundary {
            let bx = b as f64 / 1e6;
            let style = ShapeStyle::from(&BLACK.mix(0.65)).stroke_width(2);
            chart.draw_series(DashedLineSeries::new(vec![(bx, Y_MIN), (bx, 1.1)], 9, 6, style)).map_err(e)?;
            // Above y = 1, where no curve or band can be, so the labels never cover data.
            let grey = BLACK.mix(0.75);
            let label = |pos| TextStyle::from((FONT, 18).into_font()).color(&grey).pos(Pos::new(pos, VPos::Center));
            chart
                .draw_series([
                    Text::new("warm start  ", (bx, 1.05), label(HPos::Right)),
                    Text::new("  adaptation", (bx, 1.05), label(HPos::Left)),
                ])
                .map_err(e)?;
        }
    }
    let legend_text = TextStyle::from(legend_font).pos(Pos::new(HPos::Left, VPos::Center));
    for (line, x, i) in layout {
        let y = 30 + 40 * line as i32;
        let (label, color) = &named[i];
        legend.draw(&PathElement::new(vec![(x, y), (x + 40, y)], color.stroke_width(4))).map_err(e)?;
        legend.draw(&Text::new(label.clone(), (x + 50, y), legend_text.clone())).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// `500k`, `1.5M`.
fn human_steps(s: u64) -> String {
    if s >= 1_000_000 {
        format!("{}M", s as f64 / 1e6)
    } else if s >= 1000 {
        format!("{}k", s as f64 / 1e3)
    } else {
        s.to_string()
    }
}

/// Draw the learning curves of `panels` into a PNG and an SVG.
pub fn plot_curves(panels: &[Panel], png: &Path, svg: &Path) -> anyhow::Result<()> {
    if panels.is_empty() {
        bail!("no learning runs to plot");
    }
    register_font()?;
    // The legend's height comes from the same wrap draw_figure computes.
    let (w, _, cols) = figure_size(panels.len(), 1);
    let named: Vec<(String, RGBColor)> = legend_entries(panels).into_iter().map(|(r, c)| (r.label, c)).collect();
    let lines = legend_layout(&named, w, &legend_text_width).iter().map(|(l, _, _)| l + 1).max();
    let (w, h, _) = figure_size(panels.len(), lines.unwrap_or(1));
    draw_figure(BitMapBackend::new(png, (w, h)).into_drawing_area(), panels, cols)
        .with_context(|| format!("writing {}", png.display()))?;
    draw_figure(SVGBackend::new(svg, (w, h)).into_drawing_area(), panels, cols)
        .with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// What `streamrl report` wrote.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// Complete runs used.
    pub runs: usize,
    /// Runs left out, with the reason.
    pub left_out: Vec<String>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Where the reproduction page goes and what it is made from ([`crate::paper`]).
#[derive(Debug, Clone)]
pub struct PageOptions {
    /// Directory with the paper's `table1.csv`, `table2.csv` and `findings.toml`.
    pub paper: PathBuf,
    /// The page to write, e.g. `results/README.md`.
    pub page: PathBuf,
    /// The command line, quoted on the page.
    pub command: String,
}

/// Read the runs under `dirs` and write `table1.md`, `table1.csv` (`table3.*` when every run is a
/// manipulation task, as in the paper), `table2.md`, `table2.csv`, `curves.png` and `curves.svg` into
/// `out` (default: the one dir), and the reproduction page when `page` says where.
pub fn write(
    dirs: &[PathBuf],
    out: Option<&Path>,
    window: Window,
    page: Option<&PageOptions>,
) -> anyhow::Result<ReportSummary> {
    let (runs, left_out) = collect(dirs, window)?;
    let names = || dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ");
    if runs.is_empty() {
        bail!("no complete runs under {} ({} left out)", names(), left_out.len());
    }
    let out = match (out, dirs) {
        (Some(o), _) => o,
        (None, [one]) => one.as_path(),
        (None, _) => bail!("several results directories ({}): say where the report goes with --out", names()),
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let tables = Tables::new(&runs);
    let mut files = Vec::new();
    let mut put = |name: &str, text: String| -> anyhow::Result<()> {
        let p = out.join(name);
        common::records::write_atomic(&p, text.as_bytes()).with_context(|| format!("writing {}", p.display()))?;
        files.push(p);
        Ok(())
    };
    // The success table is the paper's Table 3 when every column is a manipulation task.
    let success = if tables.manipulation_only() { "table3" } else { "table1" };
    put(&format!("{success}.md"), table1_markdown(&tables, &left_out, window))?;
    put(&format!("{success}.csv"), table1_csv(&tables)?)?;
    put("table2.md", table2_markdown(&tables, &left_out, window))?;
    put("table2.csv", table2_csv(&tables)?)?;
    let panels = panels(&runs);
    if !panels.is_empty() {
        let (png, svg) = (out.join("curves.png"), out.join("curves.svg"));
        plot_curves(&panels, &png, &svg)?;
        files.extend([png, svg]);
    }
    if let Some(p) = page {
        files.push(crate::paper::write(&p.paper, &p.page, &tables, &runs, &left_out, &p.command)?);
    }
    Ok(ReportSummary { runs: runs.len(), left_out, files })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(method: &str, preset: &str, pretrained: bool, seed: u64) -> RunConfig {
        task_cfg("quadruped-reach", method, preset, pretrained, seed)
    }

    fn task_cfg(task: &str, method: &str, preset: &str, pretrained: bool, seed: u64) -> RunConfig {
        let ck = if pretrained { "pretrained = \"ck.safetensors\"\n" } else { "" };
        let text = format!(
            "experiment = \"{task}-{preset}-{method}\"\nseed = {seed}\nsteps = 40\n[task]\nname = \"{task}\"\n\
             [scenario]\npreset = \"{preset}\"\nstart = 20\n[learner]\nmethod = \"{method}\"\n{ck}[eval]\nevery = 10\n"
        );
        RunConfig::from_toml(&text, Path::new("t.toml")).unwrap()
    }

    fn record(method: &str, preset: &str, seed: u64, xs: &[f64], evaluate_only: bool) -> RunRecord {
        record_of(cfg(method, preset, evaluate_only, seed), xs, evaluate_only)
    }

    fn record_of(c: RunConfig, xs: &[f64], evaluate_only: bool) -> RunRecord {
        let method = c.learner.method.name();
        let seed = c.seed;
        let evals: Vec<EvalRow> = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| EvalRow {
                step: if evaluate_only { 21 } else { i as u64 * 10 },
                phase: String::new(),
                success_rate: x,
                mean_return: 0.0,
                mean_length: 0.0,
                episodes: 10,
                wall_seconds: 0.0,
            })
            .collect();
        let start = metrics::scenario_start(&c.scenario);
        let m = RunMetrics::of(metrics::adaptation_window(&evals, start, Window::AfterStart));
        RunRecord {
            dir: PathBuf::from(format!("r/{method}/{seed}")),
            row: row_key(&c, evaluate_only),
            column: Column::of(&c),
            start,
            cfg: c,
            evals,
            metrics: m,
            wall_seconds: 1.0,
        }
    }

    #[test]
    fn a_cbp_run_off_the_defaults_is_a_row_of_its_own() {
        let mut c = cfg("adaptive-obgd+cbp", "broken-leg", true, 0);
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD + CBP");
        c.learner.cbp.replacement_rate = 1e-5;
        let variant = row_key(&c, false);
        assert_eq!(variant.label, "AdaptiveObGD + CBP (ρ = 1e-5)");
        c.learner.cbp.utility = common::config::CbpUtility::ActivityWeighted;
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD + CBP (ρ = 1e-5, activity-weighted utility)");
        assert_eq!(variant.rank, row_key(&cfg("adaptive-obgd+cbp", "broken-leg", true, 0), false).rank);
    }

    #[test]
    fn rows_and_columns_follow_the_paper() {
        // Given in reverse order; the tables must put them in Table 1's order.
        let runs = vec![
            record("adaptive-obgd+ln", "slippery-floor", 0, &[0.0, 0.1, 0.2, 0.3, 0.4], false),
            record("adaptive-obgd", "slippery-floor", 0, &[0.5], true),
            record("adaptive-obgd+ln", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.2, 0.6], false),
            record("adaptive-obgd+ln", "broken-leg", 1, &[0.0, 0.0, 0.0, 0.4, 0.2], false),
            record("adam", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false),
            record("adaptive-obgd+ln", "goal-shift", 0, &[0.1], true),
        ];
        let t = Tables::new(&runs);
        let labels: Vec<&str> = t.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["Adam", "AdaptiveObGD + LN", "Pretrained Policy", "Pretrained Policy (with LN)"]);
        let quad = |scenario| Column { task: "quadruped-reach", scenario };
        assert_eq!(t.columns, ["broken-leg", "goal-shift", "slippery-floor"].map(quad));
        let ln = t.cell(&t.rows[1], quad("broken-leg")).unwrap();
        // M1 = steps 30, 40 (world step ≥ 20): seed 0 → max 0.6, mean 0.4; seed 1 → max 0.4, mean 0.3.
        assert!((ln.max.mean - 0.5).abs() < 1e-12 && (ln.max.std - 0.1).abs() < 1e-12, "{ln:?}");
        assert!((ln.mean.mean - 0.35).abs() < 1e-12 && (ln.mean.std - 0.05).abs() < 1e-12, "{ln:?}");
        assert!((ln.masd.unwrap().mean - 0.3).abs() < 1e-12, "{ln:?}");

        let md = table1_markdown(&t, &["x/9: not complete".into()], Window::AfterStart);
        assert!(md.starts_with("# Table 1. Average success rates ± std across seeds on quadruped"), "{md}");
        assert!(md.contains("| Method | Broken Leg Max | Broken Leg Mean | Goal Shift Max |"), "{md}");
        // One seed is the usual count here, so the two-seed cell is marked.
        assert!(md.contains("| AdaptiveObGD + LN | **0.500** ± 0.100 (n=2) | **0.350** ± 0.050 |"), "{md}");
        assert!(md.contains("| Adam | 0.100 ± 0.000 | 0.100 ± 0.000 | | |"), "{md}");
        // Evaluate-only rows have no Mean (as in the paper) and are never bold.
        assert!(md.contains("| Pretrained Policy (with LN) | | | 0.100 ± 0.000 | – | | |"), "{md}");
        assert!(md.contains("x/9: not complete"), "{md}");
        let md2 = table2_markdown(&t, &[], Window::AfterStart);
        assert!(!md2.contains("Pretrained"), "{md2}");
        assert!(md2.contains("| AdaptiveObGD + LN | 0.300 ± 0.100 (n=2) |"), "{md2}");

        let csv1 = table1_csv(&t).unwrap();
        let lines: Vec<&str> = csv1.lines().collect();
        assert!(lines[0].starts_with("method,broken_leg_max,broken_leg_max_std,broken_leg_mean,broken_leg_mean_std,"));
        let ln_fields: Vec<f64> = lines[2].split(',').skip(1).take(5).map(|v| v.parse().unwrap()).collect();
        let want = [0.5, 0.1, 0.35, 0.05, 2.0];
        assert!(ln_fields.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{}", lines[2]);
        assert!(lines[3].starts_with("Pretrained Policy,,,,,,,,,,,0.5,0,,,1"), "{}", lines[3]);
        let csv2 = table2_csv(&t).unwrap();
        assert_eq!(csv2.lines().count(), 3, "{csv2}");
    }

    #[test]
    fn manipulation_columns_follow_table_3_and_keep_tasks_apart() {
        let runs = vec![
            record_of(
                task_cfg("transport-box", "obgd", "impaired-joints", false, 0),
                &[0.0, 0.0, 0.0, 0.2, 0.1],
                false,
            ),
            record_of(task_cfg("push-cube", "obgd", "goal-shift", false, 0), &[0.0, 0.0, 0.0, 0.4, 0.6], false),
            record_of(task_cfg("push-cube", "adaptive-obgd+ln", "goal-shift", true, 0), &[0.1], true),
        ];
        let t = Tables::new(&runs);
        let labels: Vec<String> = t.columns.iter().map(Column::label).collect();
        assert_eq!(labels, ["Push Cube (Goal Shift)", "Transport Box (Impaired Joints)"]);
        let md = table1_markdown(&t, &[], Window::AfterStart);
        assert!(md.starts_with("# Table 3. Average success rates ± std across seeds on manipulation"), "{md}");
        assert!(md.contains("| Method | Push Cube (Goal Shift) Max | Push Cube (Goal Shift) Mean |"), "{md}");
        assert!(md.contains("| ObGD | **0.600** ± 0.000 | **0.500** ± 0.000 | **0.200** ± 0.000 |"), "{md}");
        assert!(md.contains("| Pretrained Policy (with LN) | 0.100 ± 0.000 | – | | |"), "{md}");
        assert!(table1_csv(&t).unwrap().starts_with("method,push_cube_goal_shift_max,"));
        // A goal shift of the quadruped is another column than the push-cube's.
        let mut mixed = runs.clone();
        mixed.push(record("obgd", "goal-shift", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false));
        let t = Tables::new(&mixed);
        let labels: Vec<String> = t.columns.iter().map(Column::label).collect();
        assert_eq!(labels, ["Goal Shift", "Push Cube (Goal Shift)", "Transport Box (Impaired Joints)"]);
        assert!(table1_markdown(&t, &[], Window::AfterStart).starts_with("# Tables 1 and 3."));
        assert_eq!(panels(&mixed).len(), 3);
    }

    #[test]
    fn two_experiments_in_one_cell_are_told_apart() {
        let mut a = record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.5, 0.5], false);
        let mut b = record("obgd", "broken-leg", 0, &[0.0, 0.0, 0.0, 0.1, 0.1], false);
        a.cfg.experiment = "obgd-lr1".into();
        b.cfg.experiment = "obgd-lr2".into();
        let runs = [a, b];
        let t = Tables::new(&runs);
        let labels: Vec<&str> = t.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["ObGD [obgd-lr1]", "ObGD [obgd-lr2]"]);
        // The curves keep them apart too (not averaged as two seeds), each with its own colour.
        let p = panels(&runs);
        let curves: Vec<(&str, f64)> = p[0].curves.iter().map(|c| (c.row.label.as_str(), c.points[4].1)).collect();
        assert_eq!(curves, [("ObGD [obgd-lr1]", 0.5), ("ObGD [obgd-lr2]", 0.1)]);
        let legend = legend_entries(&p);
        assert_eq!(legend.len(), 2);
        assert_ne!(legend[0].1, legend[1].1);
    }

    #[test]
    fn unknown_methods_and_fresh_networks_have_honest_labels() {
        let c = cfg("adaptive-obgd", "broken-leg", false, 0);
        assert_eq!(row_key(&c, true).label, "Fresh Network (no checkpoint)");
        assert_eq!(row_key(&c, false).label, "AdaptiveObGD");
        let ln = cfg("adaptive-obgd+ln", "broken-leg", false, 0);
        assert_eq!(row_key(&ln, true).label, "Fresh Network (with LN, no checkpoint)");
    }

    #[test]
    fn panels_align_a_run_that_changes_at_step_zero() {
        let a = record("adaptive-obgd", "broken-leg", 0, &[0.5, 0.5, 0.5, 0.1, 0.3], false);
        let mut b = record("obgd", "broken-leg", 0, &[0.0, 0.2, 0.4], false);
        // A run whose change starts at 0 (like PPO without warm start) is drawn from the boundary on.
        b.start = Some(0);
        let p = panels(&[a, b]);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].boundary, Some(20));
        let obgd = p[0].curves.iter().find(|c| c.row.label == "ObGD").unwrap();
        assert_eq!(obgd.points.iter().map(|q| q.0).collect::<Vec<_>>(), [20, 30, 40]);
    }

    #[test]
    fn legend_wraps_and_centres() {
        let labels: Vec<(String, RGBColor)> = (0..5).map(|i| (format!("m{i}"), RGBColor(0, 0, 0))).collect();
        let l = legend_layout(&labels, 500, &|_| 100);
        // Each entry is 190 px wide: two fit in 460 px a line.
        assert_eq!(l.iter().map(|e| e.0).collect::<Vec<_>>(), [0, 0, 1, 1, 2]);
        assert_eq!(l[0].1, (500 - 380) / 2);
        assert_eq!(l[4].1, (500 - 190) / 2);
    }
}
