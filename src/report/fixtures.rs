//! Runs made up in memory for the report's tests.

use std::path::{Path, PathBuf};

use common::config::RunConfig;

use super::{Column, RunRecord, row_key};
use crate::metrics::{self, EvalRow, Measure, RunMetrics, Window};

pub(super) fn cfg(method: &str, preset: &str, pretrained: bool, seed: u64) -> RunConfig {
    task_cfg("quadruped-reach", method, preset, pretrained, seed)
}

pub(super) fn task_cfg(task: &str, method: &str, preset: &str, pretrained: bool, seed: u64) -> RunConfig {
    let ck = if pretrained { "pretrained = \"ck.safetensors\"\n" } else { "" };
    let text = format!(
        "experiment = \"{task}-{preset}-{method}\"\nseed = {seed}\nsteps = 40\n[task]\nname = \"{task}\"\n\
         [scenario]\npreset = \"{preset}\"\nstart = 20\n[learner]\nmethod = \"{method}\"\n{ck}[eval]\nevery = 10\n"
    );
    RunConfig::from_toml(&text, Path::new("t.toml")).unwrap()
}

pub(super) fn record(method: &str, preset: &str, seed: u64, xs: &[f64], evaluate_only: bool) -> RunRecord {
    record_of(cfg(method, preset, evaluate_only, seed), xs, evaluate_only)
}

pub(super) fn record_of(c: RunConfig, xs: &[f64], evaluate_only: bool) -> RunRecord {
    measured(c, xs, evaluate_only, Measure::Success)
}

/// A run of an external world with the mean returns `xs`, whose world does or does not report success
/// (success rates of 0 when it does not, as eval-proc writes them).
/// Its scenario halves the action from step 20 on (`custom`).
pub(super) fn external(method: &str, seed: u64, xs: &[f64], reports_success: bool) -> RunRecord {
    let text = format!(
        "experiment = \"pendulum-{method}\"\nseed = {seed}\nsteps = 40\n[task]\nname = \"external\"\n\
         command = [\"python\", \"w.py\"]\nobs_dim = 3\nact_dim = 1\n[[scenario.perturbations]]\n\
         kind = \"action-scale\"\nstart = 20\nindices = [0]\nfactor = 0.5\n[learner]\nmethod = \"{method}\"\n\
         [eval]\nevery = 10\n"
    );
    let c = RunConfig::from_toml(&text, Path::new("t.toml")).unwrap();
    measured(c, xs, false, Measure::for_world(reports_success))
}

fn measured(c: RunConfig, xs: &[f64], evaluate_only: bool, measure: Measure) -> RunRecord {
    let method = c.learner.method.name();
    let seed = c.seed;
    let evals: Vec<EvalRow> = xs
        .iter()
        .enumerate()
        .map(|(i, &x)| EvalRow {
            step: if evaluate_only { 21 } else { i as u64 * 10 },
            phase: String::new(),
            success_rate: if measure == Measure::Success { x } else { 0.0 },
            mean_return: if measure == Measure::Return { x } else { 0.0 },
            mean_length: 0.0,
            episodes: 10,
            wall_seconds: 0.0,
        })
        .collect();
    let start = metrics::scenario_start(&c.scenario);
    let m = RunMetrics::of(metrics::adaptation_window(&evals, start, Window::AfterStart, measure), measure);
    RunRecord {
        dir: PathBuf::from(format!("r/{method}/{seed}")),
        row: row_key(&c, evaluate_only),
        column: Column::of(&c, measure),
        start,
        cfg: c,
        evals,
        metrics: m,
        wall_seconds: 1.0,
    }
}
