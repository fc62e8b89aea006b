//! `streamrl`: run, watch and benchmark the streaming-RL pipeline.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use streamrl::run_dir::{Overrides, RunDir};
use streamrl::supervisor::{self, Options, RunFailure};
use streamrl::{bench, in_process};

#[derive(Parser)]
#[command(name = "streamrl", version, about = "Streaming deep RL for adaptive robots: run, watch, benchmark")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one experiment config: sim-proc, learner-proc and eval-proc over shared memory.
    Run {
        /// The experiment config (TOML), e.g. configs/quickstart.toml.
        config: PathBuf,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override the number of stream steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Run the same libraries in this one process instead of three processes.
        #[arg(long)]
        in_process: bool,
        /// Results root; the run goes to <out>/<experiment>/<seed>/.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Busy-poll instead of blocking (latency runs; needs a free core per process).
        #[arg(long)]
        spin: bool,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
    },
    /// Benchmarks (ratios against a baseline measured in the same command).
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Step→Action round-trip latency between two processes, no learning, in every waiting mode.
    Ipc {
        /// Measured round trips per mode.
        #[arg(long, default_value_t = 100_000)]
        round_trips: u64,
        /// Spin budget of spin-then-block, µs.
        #[arg(long, default_value_t = 50)]
        spin_us: u32,
    },
    /// Steps/s of a config: three-process (lockstep, overlapped) vs in-process.
    Pipeline {
        /// The experiment config.
        config: PathBuf,
        /// Stream steps per measured run.
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        /// Repeats per variant (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Keep the config's evaluations on (off by default: the stream alone is measured).
        #[arg(long)]
        with_eval: bool,
        /// Where the measured runs go.
        #[arg(long, default_value = "runs/bench")]
        out: PathBuf,
    },
    /// The echo peer of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer {
        #[arg(long)]
        namespace: String,
        #[arg(long)]
        mode: String,
        #[arg(long, default_value_t = 50)]
        spin_us: u32,
    },
}

fn main() -> ExitCode {
    common::process::init_logging();
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)) {
                eprintln!("streamrl: {e}");
                return ExitCode::from(130);
            }
            eprintln!("streamrl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Cmd::Run { config, seed, steps, in_process, out, spin, quiet } => {
            let run = RunDir::prepare(&config, &Overrides { seed, steps }, &out)?;
            eprintln!("streamrl: {} -> {}", config.display(), run.dir.display());
            let summary = if in_process {
                in_process::run(&run, !quiet)?
            } else {
                supervisor::run(&run, &Options { spin, progress: !quiet, bin_dir: None })?
            };
            eprintln!(
                "streamrl: {} {} steps in {:.1}s ({:.0} steps/s), last success rate {}; results in {}",
                summary.status,
                summary.steps,
                summary.wall_seconds,
                summary.steps_per_second,
                summary.last_success_rate.map_or("-".into(), |s| format!("{s:.3}")),
                run.dir.display()
            );
            Ok(())
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Ipc { round_trips, spin_us } => bench::ipc(round_trips, spin_us).map(|_| ()),
            BenchCmd::Pipeline { config, steps, repeats, with_eval, out } => {
                bench::pipeline(&config, steps, repeats, with_eval, &out).map(|_| ())
            }
            BenchCmd::IpcPeer { namespace, mode, spin_us } => {
                bench::ipc_peer(&namespace, bench::parse_mode(&mode)?, spin_us)
            }
        },
    }
}
