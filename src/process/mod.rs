//! The three processes of a run, each a thin loop over its library: sim-proc (the training world),
//! learner-proc (the stream learner) and eval-proc (frozen-weight evaluation).
//!
//! The `streamrl` executable is each of them (`streamrl sim-proc --run-dir …`), so one build is the
//! whole system and the supervisor starts its own executable; `src/bin/` has the same three as separate
//! executables for deployments that start them apart. Either way the process names itself (`comm`,
//! what `ps`, `top` and `pgrep` show), and every executable carries the [`BUILD_ID`] of the sources it
//! was built from, so that the supervisor can refuse a process binary of another build.

use std::process::ExitCode;

use common::process::{EXIT_DIVERGED, ProcArgs, init_logging};
use learner_proc::responder::StreamError;

pub mod eval;
pub mod learner;
pub mod sim;

/// Hash of the sources, lock file, profile and target this executable was built from (`build.rs`).
pub const BUILD_ID: &str = env!("STREAMRL_BUILD_ID");

/// `git describe`-style source of the build: the commit, `-dirty` when the tree had uncommitted
/// changes, or `unknown` outside a git checkout (`build.rs`).
pub const GIT_COMMIT: &str = env!("STREAMRL_GIT_COMMIT");

/// `rustc --version` of the compiler that built this executable.
pub const TOOLCHAIN: &str = env!("STREAMRL_RUSTC");

/// The argument that makes a process executable print its [`BUILD_ID`] and exit.
pub const BUILD_ID_FLAG: &str = "--build-id";

/// One of the three processes of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Process {
    /// The training world.
    Sim,
    /// The stream learner.
    Learner,
    /// Evaluation of frozen weights.
    Eval,
}

impl Process {
    /// In start order: the consumers subscribe before the world publishes.
    pub const START_ORDER: [Process; 3] = [Process::Eval, Process::Learner, Process::Sim];

    /// Its name: the subcommand of `streamrl`, the separate executable, and the process name.
    pub const fn name(self) -> &'static str {
        match self {
            Process::Sim => "sim-proc",
            Process::Learner => "learner-proc",
            Process::Eval => "eval-proc",
        }
    }

    /// Its slot in the run's liveness region (`common::liveness`).
    pub const fn slot(self) -> usize {
        match self {
            Process::Sim => 0,
            Process::Learner => 1,
            Process::Eval => 2,
        }
    }

    /// The process of that name.
    pub fn from_name(name: &str) -> Option<Process> {
        Self::START_ORDER.into_iter().find(|p| p.name() == name)
    }
}

/// Name the calling process (`/proc/self/comm`, at most 15 bytes), so that `ps`, `top` and `pgrep -x`
/// tell the three processes apart even when all are the `streamrl` executable.
pub fn set_process_name(name: &str) {
    let c = std::ffi::CString::new(name).expect("process names have no NUL");
    // SAFETY: PR_SET_NAME reads a NUL-terminated string of which the kernel copies at most 16 bytes.
    unsafe {
        libc::prctl(libc::PR_SET_NAME, c.as_ptr() as libc::c_ulong, 0, 0, 0);
    }
}

/// Run `process` with `args` until it ends; its exit code (failures are logged to stderr, which the
/// supervisor sends to `<run-dir>/logs/`).
pub fn run(process: Process, args: ProcArgs) -> ExitCode {
    set_process_name(process.name());
    init_logging();
    common::liveness::register(&args.namespace(), process.slot());
    let result = match process {
        Process::Sim => sim::run(args),
        Process::Learner => learner::run(args),
        Process::Eval => eval::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            tracing::error!("{}: {e:#}", process.name());
            if let Some(StreamError::Diverged { .. }) = e.downcast_ref::<StreamError>() {
                // Nothing non-finite was sent or saved; the newest checkpoint on disk is the last good one.
                tracing::error!(
                    "learner-proc: diverged; resume from the last good checkpoint with `streamrl run --resume`"
                );
                return ExitCode::from(EXIT_DIVERGED);
            }
            ExitCode::FAILURE
        }
    }
}

/// The `main` of a separate process executable: `--build-id` prints [`BUILD_ID`], anything else is
/// the process's arguments.
pub fn main(process: Process) -> ExitCode {
    if std::env::args_os().nth(1).is_some_and(|a| a == BUILD_ID_FLAG) {
        println!("{BUILD_ID}");
        return ExitCode::SUCCESS;
    }
    use clap::Parser;
    run(process, ProcArgs::parse())
}

static HOST: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Called by the `streamrl` executable's `main`: this executable has the process subcommands, so the
/// supervisor may start itself as each process.
pub fn declare_host() {
    HOST.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Whether [`declare_host`] was called in this process.
pub fn is_host() -> bool {
    HOST.load(std::sync::atomic::Ordering::Relaxed)
}
