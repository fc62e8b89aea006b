//! What every process binary does at start: parse the common arguments, set up logging, tie its life to
//! the supervisor's, and load the run's resolved config.

use std::path::PathBuf;

use crate::config::{RunConfig, WaitMode};
use crate::ipc::{Namespace, Waiter};

/// Exit code of a process stopped by a termination request (SIGTERM/SIGINT), as shells report it.
pub const EXIT_INTERRUPTED: u8 = 130;

/// Exit code of learner-proc after a divergence (a non-finite TD error, weight or action). The
/// supervisor does not restart it: resumed from the same state it would diverge again at the same step.
pub const EXIT_DIVERGED: u8 = 3;

/// Arguments shared by sim-proc, learner-proc and eval-proc (the supervisor passes them).
#[derive(Debug, Clone, clap::Parser)]
pub struct ProcArgs {
    /// Run directory; results are written here.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Config file (default: `<run-dir>/config.toml`, the resolved config the supervisor saved).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// iceoryx2 namespace id (default: derived from the run directory).
    #[arg(long)]
    pub namespace: Option<String>,
    /// Busy-poll instead of blocking (latency runs; needs a free core per process).
    #[arg(long)]
    pub spin: bool,
    /// Continue from the run's checkpoint at this step (the supervisor chose it and cut the record
    /// files back to it).
    #[arg(long)]
    pub resume_step: Option<u64>,
    /// The supervisor's process id: only the supervisor stops this process; a termination signal
    /// from anyone else is passed on to it (see [`crate::ipc::supervised_termination_flag`]).
    #[arg(long, hide = true)]
    pub supervisor: Option<u32>,
    /// Speak this protocol version instead of ours (only to test that peers refuse it).
    #[arg(long, hide = true)]
    pub protocol_version: Option<u32>,
}

impl ProcArgs {
    /// The config file to read.
    pub fn config_path(&self) -> PathBuf {
        self.config.clone().unwrap_or_else(|| self.run_dir.join("config.toml"))
    }

    /// The run's namespace.
    pub fn namespace(&self) -> Namespace {
        match &self.namespace {
            Some(id) => Namespace::named(id),
            None => Namespace::for_run_dir(&self.run_dir),
        }
    }

    /// The flag every wait loop checks, set by a termination request: from the supervisor only when
    /// there is one (`--supervisor`), else from anyone.
    pub fn termination_flag(&self) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
        match self.supervisor {
            Some(pid) => crate::ipc::supervised_termination_flag(pid),
            None => crate::ipc::termination_flag(),
        }
    }

    /// The waiting strategy: `--spin` overrides the config.
    pub fn waiter(&self, cfg: &RunConfig) -> Waiter {
        let mode = if self.spin { WaitMode::Spin } else { cfg.pipeline.wait };
        Waiter::new(mode, cfg.pipeline.spin_us)
    }

    /// Whether senders must notify (everyone but pure spinners may sleep).
    pub fn notify(&self, cfg: &RunConfig) -> bool {
        !matches!(self.waiter(cfg).mode, WaitMode::Spin)
    }
}

/// Log to stderr (the supervisor redirects it into `<run-dir>/logs/`), `RUST_LOG` to filter.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ =
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
}
