//! `streamrl sweep`: expand a sweep file into runs (configs × scenarios × seeds, plus evaluate-only
//! runs of the starting policies), skip the runs already complete, and run the rest through a local job
//! pool, N at a time, each a three-process run in its own run directory (and so its own iceoryx2
//! namespace, [`common::ipc::Namespace::for_run_dir`]).
//!
//! A run is complete iff its `run.json` says `"complete"` (with the right mode), its `eval.csv` has
//! exactly the expected evaluations, and its resolved `config.toml` equals the config the sweep would
//! run now, in the world the task has now (`run.json` `provenance.world`; a run from another world
//! version counts as made with another config). Those three files are all that is needed, so a sweep can write into a committed directory
//! (`results/`, whose `.gitignore` keeps weights, logs and checkpoints out) and a later checkout resumes
//! it. A run directory that is not complete continues from its newest resume checkpoint if it has one
//! with the same config (`streamrl run --resume`), else it is cleared and restarted from scratch; a
//! complete run made with a *different* config is never overwritten unless `--rerun-changed` says so.
//!
//! Sweep file (TOML; paths relative to the directory streamrl runs in, like `learner.pretrained`):
//!
//! ```toml
//! out = "runs/quadruped-table1"      # results root: <out>/<experiment>/<seed>/ ("…/{scenario}" allowed)
//! jobs = 1                           # runs at a time (--jobs overrides)
//! seeds = [0, 1, 2, 3, 4]            # default 0..=4 (docs/experiment.md, "Seeds")
//! scenarios = ["broken-leg", "goal-shift", "slippery-floor"]   # what `{scenario}` expands to
//! runs = [                           # stream (or PPO) runs: one config per line
//!     "configs/quadruped/{scenario}-adam.toml",
//!     { config = "configs/quadruped/{scenario}-ppo.toml", seeds = [0, 1] },   # own seeds
//! ]
//! evaluate = [                       # starting policies evaluated once, no learning
//!     "configs/quadruped/{scenario}-adaptive-obgd.toml",
//! ]
//! [slurm]                            # defaults of `--slurm` (crate::slurm); every field optional
//! partition = "cpu"
//! time = "4:00:00"
//! cpus_per_task = 2
//! max_running = 10
//! sbatch_args = ["--mem=4G"]
//! ```

mod durations;
mod file;
#[cfg(test)]
mod fixtures;
mod plan;
mod progress;
mod run;
mod state;

pub use durations::Durations;
pub use file::{Entry, SweepError, SweepFile};
pub use plan::{Job, JobKind, plan};
pub use progress::format_duration;
pub use run::{SweepOptions, SweepSummary, run};
pub use state::{RunState, clear_run_dir, run_state};
