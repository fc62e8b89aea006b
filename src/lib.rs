//! The `streamrl` supervisor: prepares run directories, runs the three-process pipeline (or the same
//! libraries in one process), watches and stops it, and benchmarks it.

#![warn(missing_docs)]

pub mod bench;
pub mod evaluate;
mod figure;
pub mod gauge;
pub mod in_process;
pub mod metrics;
pub mod paper;
pub mod pretrain;
pub mod process;
pub mod report;
pub mod run_dir;
pub mod slurm;
pub mod soak;
pub mod supervisor;
pub mod sweep;
