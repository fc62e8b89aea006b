//! Evaluate a config's starting policy once, with no learning: the "Pretrained Policy" rows of the
//! paper's Table 1 (docs/experiment.md).
//!
//! The policy is the config's `learner.pretrained` checkpoint, or — when none is set — the fresh
//! sparse-initialised actor a stream run of that config and seed would start from (labelled as such in
//! reports). It is evaluated by [`eval_proc::Evaluator`], the same code eval-proc runs, for
//! `eval.episodes` episodes in the scenario's changed world: the evaluation is given step `start + 1`,
//! whose world ([`ScenarioConfig::world_step_for_eval`]) is transition `start`'s, the first perturbed
//! one. The run directory gets the same files a stream run's metrics need — the resolved `config.toml`,
//! a one-row `eval.csv` and `run.json` with `mode = "evaluate"` — so reports treat it like any run.

use std::time::Instant;

use anyhow::{Context, bail};
use common::config::{RunConfig, ScenarioConfig};
use common::records::EvalCsv;
use eval_proc::Evaluator;
use nn::rng::{Role, rng_for};
use nn::{init_actor, load_checkpoint};

use crate::metrics::scenario_start;
use crate::run_dir::{RunDir, RunMode, RunStatus, RunSummary, last_success_rate};

/// The step an evaluate-only run records: `start + 1` (the changed world), or 0 for an unchanged world.
pub fn evaluation_step(cfg: &RunConfig) -> u64 {
    scenario_start(&cfg.scenario).map_or(0, |s| s + 1)
}

/// The experiment name of the evaluate-only run of `cfg`: `<experiment>-pretrained`, or
/// `<experiment>-fresh` when the config names no checkpoint (so results of a fresh network are never
/// mistaken for a pretrained policy's, and appear beside them once checkpoints exist).
pub fn experiment_name(cfg: &RunConfig) -> String {
    let suffix = if cfg.learner.pretrained.is_some() { "pretrained" } else { "fresh" };
    format!("{}-{suffix}", cfg.experiment)
}

/// The config of the evaluate-only run of `cfg` (renamed by [`experiment_name`]).
pub fn evaluation_config(cfg: &RunConfig) -> RunConfig {
    RunConfig { experiment: experiment_name(cfg), ..cfg.clone() }
}

/// The actor parameters to evaluate: the checkpoint's, or the fresh actor of the config's seed (drawn
/// exactly as the learner draws it: `Role::Init` stream 0).
pub fn starting_actor(cfg: &RunConfig) -> anyhow::Result<Vec<f32>> {
    let (obs, act) = cfg.task.dims();
    let arch = cfg.arch(obs, act);
    let l = &cfg.learner;
    Ok(match &l.pretrained {
        Some(path) => load_checkpoint(path, &arch)?.actor,
        None => init_actor(&arch, l.sparsity, l.log_std_init, &mut rng_for(cfg.seed, Role::Init, 0)),
    })
}

/// Evaluate the starting policy of `run.cfg` once and write `eval.csv` and `run.json` into its
/// directory.
pub fn run(run: &RunDir) -> anyhow::Result<RunSummary> {
    let t0 = Instant::now();
    let cfg = &run.cfg;
    if cfg.learner.normalize_obs {
        // A checkpoint carries no normaliser statistics, so there is nothing faithful to evaluate with.
        bail!("{}: evaluate does not support learner.normalize_obs = true", run.config_path().display());
    }
    let mut evaluator = Evaluator::new(cfg)?;
    let actor = starting_actor(cfg)?;
    if actor.len() != evaluator.payload_len() {
        bail!("actor has {} parameters, the evaluator expects {}", actor.len(), evaluator.payload_len());
    }
    let step = evaluation_step(cfg);
    debug_assert!(scenario_start(&cfg.scenario).is_none_or(|s| ScenarioConfig::world_step_for_eval(step) == s));
    let report = evaluator.evaluate(&actor, step, 0).with_context(|| format!("evaluating {}", run.dir.display()))?;
    let eval_csv = run.dir.join("eval.csv");
    EvalCsv::create(&eval_csv)?.append(&report)?;
    let summary = RunSummary {
        status: RunStatus::Complete,
        steps: 0,
        wall_seconds: t0.elapsed().as_secs_f64(),
        steps_per_second: 0.0,
        last_success_rate: last_success_rate(&eval_csv),
        mode: RunMode::Evaluate,
        restarts: 0,
        reports_success: None,
        provenance: crate::run_dir::Provenance::of(&run.cfg),
    };
    summary.write(&run.dir)?;
    Ok(summary)
}
