//! Reading a sweep's run directories back: the complete runs, and why the others were left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use common::config::RunConfig;

use super::{Column, RowKey, row_key};
use crate::evaluate;
use crate::metrics::{self, EvalRow, Measure, RunMetrics, Window};
use crate::run_dir::{RunMode, RunStatus};

/// One complete run, read back from its directory.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// Its directory.
    pub dir: PathBuf,
    /// Its resolved config.
    pub cfg: RunConfig,
    /// Table row.
    pub row: RowKey,
    /// Its column: task, scenario, and what is measured (success, or the return of a world without it).
    pub column: Column,
    /// The scenario's first perturbed transition.
    pub start: Option<u64>,
    /// Every evaluation.
    pub evals: Vec<EvalRow>,
    /// Metrics of `column.measure` over M1 (none when M1 is empty).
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
    let measure = Measure::for_world(record.reports_success());
    let metrics = RunMetrics::of(metrics::adaptation_window(&evals, start, window, measure), measure);
    Ok(Some(RunRecord {
        dir: dir.to_path_buf(),
        row: row_key(&cfg, evaluate_only),
        column: Column::of(&cfg, measure),
        start,
        cfg,
        evals,
        metrics,
        wall_seconds: record.wall_seconds,
    }))
}

/// The row of each run, with the experiment name added to the label where two experiments share a
/// (row, column) cell, so that they are never averaged as if they were seeds (tables and curves alike).
pub(super) fn distinct_rows(runs: &[RunRecord]) -> Vec<RowKey> {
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
