//! Start, watch and stop the three processes of a run.
//!
//! The supervisor cleans the run's iceoryx2 namespace of any earlier killed run, opens its own
//! subscribers (progress and eval reports), spawns sim-proc, learner-proc and eval-proc (its own
//! executable with the process's subcommand, or the separate executables of `--bin-dir` when they are
//! of its own build) in their own process group with logs in `<run-dir>/logs/`, and polls them every
//! 20 ms: a child that dies makes it stop the others, remove the namespace and fail naming the child,
//! or, with `supervisor.restart = "on-failure"`, resume the whole pipeline from the newest checkpoint
//! (after a backoff, up to `max_restarts` times; a diverged learner is never restarted). Ctrl-C is
//! forwarded as SIGTERM, learner-proc first: a clean shutdown that checkpoints the current step and
//! flushes results. `streamrl run --resume` starts from [`prepare_resume`].

use std::io::{IsTerminal, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use common::config::RestartPolicy;
use common::ipc::{self, Namespace, REPORT_BUFFER, names};
use common::liveness::Liveness;
use common::process::{EXIT_DIVERGED, EXIT_INTERRUPTED};
use common::records::StreamTiming;
use common::wire::{EvalReport, Phase, Status};
use indicatif::{ProgressBar, ProgressStyle};

use crate::run_dir::{RunDir, RunMode, RunStatus, RunSummary, last_success_rate};

use crate::process::{BUILD_ID, BUILD_ID_FLAG, Process};

/// How to run the processes.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Busy-poll (`--spin`).
    pub spin: bool,
    /// Show a progress bar / progress lines.
    pub progress: bool,
    /// Directory holding separate process executables (`src/bin/`) to run instead of this executable's
    /// process subcommands; they must be of this executable's build.
    pub bin_dir: Option<PathBuf>,
    /// Continue the run from its newest valid checkpoint (`streamrl run --resume`).
    pub resume: bool,
    /// The caller's Ctrl-C / SIGTERM flag (a sweep's), watched instead of a new one, so a signal that
    /// arrives before this run started is not missed by it.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// Why a run ended badly.
#[derive(Debug, thiserror::Error)]
pub enum RunFailure {
    /// A child process exited with an error or was killed.
    #[error("{name} died ({status}); the other processes were stopped. Last lines of {log}:\n{tail}")]
    ChildDied {
        /// Process name.
        name: &'static str,
        /// How it ended.
        status: String,
        /// Its exit code, if it exited.
        code: Option<i32>,
        /// Its log file.
        log: String,
        /// The log's last lines.
        tail: String,
    },
    /// A process's progress count stood still for `supervisor.stall_timeout` (stopped, hung or
    /// deadlocked); it was killed and the others stopped.
    #[error(
        "{name} stalled: no progress for {seconds:.1} s while {doing} (step {step}); it was killed and the \
         other processes were stopped. Last lines of {log}:\n{tail}"
    )]
    Stalled {
        /// Process name.
        name: &'static str,
        /// Seconds without progress when it was declared stalled.
        seconds: f64,
        /// What it last said it was doing.
        doing: &'static str,
        /// At which step.
        step: u64,
        /// Its log file.
        log: String,
        /// The log's last lines.
        tail: String,
    },
    /// Ctrl-C / SIGTERM.
    #[error("interrupted; all processes stopped and results flushed")]
    Interrupted,
}

impl RunFailure {
    /// Whether the restart policy may restart after this failure.
    fn restartable(&self) -> bool {
        match self {
            RunFailure::ChildDied { name, code, .. } => {
                !(*name == "learner-proc" && *code == Some(EXIT_DIVERGED as i32))
            }
            RunFailure::Stalled { .. } => true,
            RunFailure::Interrupted => false,
        }
    }
}

/// Get a run directory ready to continue from its newest valid checkpoint: pick it (reporting damaged
/// newer ones), and cut `eval.csv` and `episodes.csv` back to the rows up to its step, so that no row
/// is lost or written twice. `None`: no checkpoint yet, the run starts from the beginning; an error if
/// there are checkpoints but none is usable.
pub fn prepare_resume(dir: &Path) -> anyhow::Result<Option<u64>> {
    let newest = common::resume::newest_valid(dir);
    let Some(k) = newest.step else {
        if !newest.skipped.is_empty() {
            // Never throw a long run's progress away silently: damaged or incompatible checkpoints
            // need a decision (rerun without --resume to start over).
            bail!("{}: no usable checkpoint:\n{}", dir.display(), newest.skipped.join("\n"));
        }
        eprintln!("streamrl: no checkpoint in {} yet; starting from the beginning", dir.display());
        return Ok(None);
    };
    for s in &newest.skipped {
        tracing::warn!("{s}; using an older one");
        eprintln!("streamrl: warning: {s}; using an older one");
    }
    let evals = common::records::truncate_rows(&dir.join("eval.csv"), 0, k)?;
    let episodes = common::records::truncate_rows(&dir.join("episodes.csv"), 1, k)?;
    eprintln!("streamrl: resuming {} from step {k} ({evals} evaluations, {episodes} episodes kept)", dir.display());
    Ok(Some(k))
}

/// The least time a process gets to start (load its config, build its world) before it must beat.
const STARTUP_ALLOWANCE: Duration = Duration::from_secs(60);

mod children;
mod progress;
mod worlds;

pub use children::Launcher;
use children::{Proc, describe, shut_down, signal, stop_all, tail};
pub use progress::Progress;
use worlds::start_worlds;
pub use worlds::{EVAL_WORLD, TRAIN_WORLD};

/// Sees what the supervisor sees while a run goes (`streamrl soak` samples through it).
pub trait Observer {
    /// A learner status message.
    fn status(&mut self, _s: &Status) {}
    /// An evaluation report.
    fn eval(&mut self, _r: &EvalReport) {}
    /// Every poll (≈ 50 Hz) with the live children's names and pids.
    fn poll(&mut self, _children: &[(&'static str, u32)]) {}
}

struct NoObserver;
impl Observer for NoObserver {}

/// Run the three processes of `run` to completion.
pub fn run(run: &RunDir, opts: &Options) -> anyhow::Result<RunSummary> {
    run_observed(run, opts, &mut NoObserver)
}

/// [`run`], telling `observer` what happens.
pub fn run_observed(run: &RunDir, opts: &Options, observer: &mut dyn Observer) -> anyhow::Result<RunSummary> {
    let t0 = Instant::now();
    let stop = opts.stop.clone().unwrap_or_else(ipc::termination_flag);
    if stop.load(Ordering::Relaxed) {
        return Err(RunFailure::Interrupted.into());
    }
    let ns = Namespace::for_run_dir(&run.dir);
    let removed = ns.remove_all()?;
    if removed > 0 {
        tracing::warn!("removed {removed} leftover iceoryx2 files of an earlier run of {}", run.dir.display());
    }
    let launcher = Launcher::new(opts)?;
    crate::run_dir::check_free_space(&run.cfg, &run.dir)?;
    // Refuse here, not in three children: a host without the run's ISA cannot give its numbers.
    run.cfg.learner.isa.checked().with_context(|| run.dir.join("config.toml").display().to_string())?;
    let policy = &run.cfg.supervisor;
    let mut restarts = 0u32;
    let mut resume = opts.resume;
    // Across attempts: the step the first one started from, the newest step the learner reported.
    let (mut first_step, mut last_step, mut attempt) = (None, 0u64, 0u32);
    let result = loop {
        let from = if resume { prepare_resume(&run.dir)? } else { None };
        first_step.get_or_insert(from.unwrap_or(0));
        last_step = last_step.max(from.unwrap_or(0));
        attempt += 1;
        let this = Attempt { number: attempt, from, last_step: &mut last_step };
        match supervise(run, opts, &ns, &launcher, &stop, this, observer) {
            Err(e)
                if policy.restart == RestartPolicy::OnFailure
                    && restarts < policy.max_restarts
                    && e.downcast_ref::<RunFailure>().is_some_and(RunFailure::restartable) =>
            {
                restarts += 1;
                let wait = Duration::from_millis(policy.backoff_ms.saturating_mul(1 << (restarts - 1).min(16)));
                let first_line = e.to_string().lines().next().unwrap_or_default().to_string();
                tracing::warn!("{first_line}");
                eprintln!(
                    "streamrl: {first_line}\nstreamrl: restart {restarts} of {} in {wait:?}: resuming from the newest checkpoint",
                    policy.max_restarts
                );
                ns.remove_all()?;
                let t = Instant::now();
                while t.elapsed() < wait && !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                resume = true;
            }
            r => break r,
        }
    };
    // Whatever happened, no shared memory of this run stays behind.
    ns.remove_all()?;
    let status = match &result {
        Ok(()) => RunStatus::Complete,
        Err(e) if matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)) => RunStatus::Interrupted,
        Err(_) => RunStatus::Failed,
    };
    let timing = StreamTiming::read(&run.dir).filter(|_| result.is_ok());
    let wall_seconds = t0.elapsed().as_secs_f64();
    // An unfinished run reports how far it got: its newest checkpoint or the learner's last report.
    let steps = match timing {
        Some(t) => t.steps,
        None => last_step.max(common::resume::newest_valid(&run.dir).step.unwrap_or(0)),
    };
    let steps_per_second = match timing {
        // One uninterrupted attempt from the start: the learner's own stream throughput.
        Some(t) if attempt == 1 && first_step == Some(0) => t.steps_per_second(),
        // Otherwise the steps made by every attempt of this command over its wall time.
        _ => steps.saturating_sub(first_step.unwrap_or(0)) as f64 / wall_seconds.max(1e-9),
    };
    // An external world's answer, as eval-proc recorded it after its evaluations (an eval-proc that
    // could not write it failed, so a complete run has it); our tasks all report success.
    let reports_success = match run.cfg.task.name {
        common::config::TaskName::External => match crate::run_dir::WorldRecord::read(&run.dir) {
            Ok(w) => w.map(|w| w.reports_success),
            Err(e) => {
                tracing::warn!("{e:#}");
                None
            }
        },
        _ => None,
    };
    let summary = RunSummary {
        status,
        steps,
        wall_seconds,
        steps_per_second,
        last_success_rate: last_success_rate(&run.dir.join("eval.csv")),
        mode: RunMode::ThreeProcess,
        restarts,
        reports_success,
        provenance: crate::run_dir::Provenance::of(&run.cfg),
    };
    if let Err(write) = summary.write(&run.dir) {
        // The run's own failure comes first; bookkeeping that fails after it must not hide it.
        let Err(first) = result else { return Err(write) };
        tracing::error!("{write:#}");
        eprintln!("streamrl: also: {write:#}");
        return Err(first);
    }
    if result.is_ok() {
        // A complete run needs no resume state (final.safetensors has its weights).
        let dir = common::resume::checkpoint_dir(&run.dir);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("removing {}", dir.display()))?;
        }
        let stale = run.dir.join("interrupted.safetensors");
        if stale.exists() {
            std::fs::remove_file(&stale).with_context(|| format!("removing {}", stale.display()))?;
        }
    }
    result.map(|()| summary)
}

/// One start of the pipeline within a `streamrl run`.
struct Attempt<'a> {
    /// 1 for the first start of this command, then one more per restart.
    number: u32,
    /// The checkpoint step it resumes from.
    from: Option<u64>,
    /// The newest step the learner reported, over every attempt.
    last_step: &'a mut u64,
}

fn supervise(
    run: &RunDir,
    opts: &Options,
    ns: &Namespace,
    launcher: &Launcher,
    stop: &std::sync::atomic::AtomicBool,
    attempt: Attempt<'_>,
    observer: &mut dyn Observer,
) -> anyhow::Result<()> {
    let Attempt { number: attempt, from: resume_step, last_step } = attempt;
    let node = ns.node("supervisor")?;
    let status = ipc::inbox::<Status>(&node, names::STATUS, REPORT_BUFFER)?;
    let reports = ipc::inbox::<EvalReport>(&node, names::EVAL_REPORT, REPORT_BUFFER)?;
    // Created before the processes start, so none can miss it; reset for every attempt.
    let liveness = Liveness::create(ns).with_context(|| format!("creating {}", Liveness::path(ns).display()))?;
    let mut procs = Vec::new();
    let open_log = |name: &str| -> anyhow::Result<(PathBuf, std::fs::File)> {
        let log = run.dir.join("logs").join(format!("{name}.log"));
        // Appended, one marker per attempt, so that the lines of a process that died stay readable
        // after a restart or `--resume`.
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .with_context(|| format!("opening {}", log.display()))?;
        let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let start = resume_step.map_or("from the beginning".to_string(), |k| format!("resuming at step {k}"));
        writeln!(file, "==== streamrl: attempt {attempt}, {start}, unix time {since} ====")
            .with_context(|| format!("writing {}", log.display()))?;
        Ok((log, file))
    };
    if run.cfg.task.name == common::config::TaskName::External {
        start_worlds(run, ns, stop, &open_log, &mut procs)?;
    }
    for p in Process::START_ORDER {
        let name = p.name();
        let (log, file) = open_log(name)?;
        let mut cmd = launcher.command(p);
        cmd.arg("--run-dir").arg(&run.dir).arg("--namespace").arg(&ns.id);
        cmd.arg("--supervisor").arg(std::process::id().to_string());
        if let Some(k) = resume_step {
            cmd.arg("--resume-step").arg(k.to_string());
        }
        if opts.spin {
            cmd.arg("--spin");
        }
        cmd.stdin(Stdio::null()).stdout(file.try_clone()?).stderr(file).process_group(0);
        let child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                stop_all(&mut procs, Duration::from_secs(3));
                return Err(e).with_context(|| format!("starting {name}"));
            }
        };
        procs.push(Proc { process: Some(p), name, child, log, exit: None, stop_marker: None });
    }
    let stall_after = Duration::from_secs_f64(run.cfg.supervisor.stall_timeout);
    let mut moved: Vec<(u64, Instant)> = procs.iter().map(|_| (0, Instant::now())).collect();
    let mut progress = Progress::new(run.cfg.steps, opts.progress, &run.cfg.experiment);
    loop {
        if stop.load(Ordering::Relaxed) {
            shut_down(&mut procs);
            progress.finish();
            return Err(RunFailure::Interrupted.into());
        }
        while let Some(s) = status.try_receive()? {
            *last_step = (*last_step).max(s.step);
            progress.step(s.step, Phase::from_u32(s.phase));
            observer.status(&s);
        }
        while let Some(r) = reports.try_receive()? {
            progress.eval(&r);
            observer.eval(&r);
        }
        if !stall_after.is_zero() {
            for (i, p) in procs.iter().enumerate().filter(|(_, p)| p.exit.is_none()) {
                let Some(process) = p.process else { continue };
                let beat = liveness.read(process.slot());
                // Before its first beat a process loads its config and builds its world or networks,
                // which on a loaded machine can take longer than a stall deadline meant for steps.
                let deadline = if beat.beats == 0 { stall_after.max(STARTUP_ALLOWANCE) } else { stall_after };
                if beat.beats != moved[i].0 {
                    moved[i] = (beat.beats, Instant::now());
                } else if moved[i].1.elapsed() > deadline {
                    // A stopped process handles no SIGTERM: kill it, then stop the others cleanly. A
                    // process waiting for its external world stands still because the world does: the
                    // world is the one named and killed.
                    let seconds = moved[i].1.elapsed().as_secs_f64();
                    let world = (beat.activity == common::liveness::Activity::WaitingForWorld)
                        .then(|| if process == Process::Eval { EVAL_WORLD } else { TRAIN_WORLD })
                        .and_then(|w| procs.iter().position(|q| q.name == w));
                    let i = world.unwrap_or(i);
                    let p = &procs[i];
                    signal(p, libc::SIGKILL);
                    stop_all(&mut procs, Duration::from_secs(3));
                    progress.finish();
                    let p = &procs[i];
                    let doing = match world {
                        Some(_) if process == Process::Eval => "answering eval-proc's request",
                        Some(_) => "answering sim-proc's request",
                        None => beat.activity.describe(),
                    };
                    tracing::error!("{} stalled while {doing} at step {}", p.name, beat.step);
                    return Err(RunFailure::Stalled {
                        name: p.name,
                        seconds,
                        doing,
                        step: beat.step,
                        log: p.log.display().to_string(),
                        tail: tail(&p.log, 8),
                    }
                    .into());
                }
            }
        }
        let live: Vec<(&'static str, u32)> =
            procs.iter().filter(|p| p.exit.is_none()).map(|p| (p.name, p.child.id())).collect();
        observer.poll(&live);
        let mut running = 0;
        for i in 0..procs.len() {
            if procs[i].exit.is_some() {
                continue;
            }
            match procs[i].child.try_wait()? {
                None => running += 1,
                Some(s) => {
                    procs[i].exit = Some(s);
                    if s.code() == Some(EXIT_INTERRUPTED as i32) {
                        // Someone asked it to stop (SIGTERM): the whole run stops cleanly.
                        shut_down(&mut procs);
                        progress.finish();
                        return Err(RunFailure::Interrupted.into());
                    }
                    if !s.success() {
                        stop_all(&mut procs, Duration::from_secs(3));
                        progress.finish();
                        let p = &procs[i];
                        return Err(RunFailure::ChildDied {
                            name: p.name,
                            status: describe(s),
                            code: s.code(),
                            log: p.log.display().to_string(),
                            tail: tail(&p.log, 8),
                        }
                        .into());
                    }
                }
            }
        }
        if running == 0 {
            progress.finish();
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sweep's Ctrl-C that lands after a worker took a run but before the run's supervisor started
    /// is seen by that run: it starts no process and reports the interruption.
    #[test]
    fn a_stop_requested_before_the_run_started_stops_it_before_any_process() {
        let out = std::env::temp_dir().join(format!("streamrl-sup-stop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let text = "experiment = \"early-stop\"\nsteps = 1000\n[task]\nname = \"quadruped-reach\"\n\
                    [learner]\nmethod = \"obgd\"\n";
        let cfg = common::config::RunConfig::from_toml(text, Path::new("early-stop.toml")).unwrap();
        let run = RunDir::create(cfg, &out).unwrap();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
        let e = super::run(&run, &Options { stop: Some(stop), ..Default::default() }).unwrap_err();
        assert!(matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)), "{e:#}");
        assert!(!run.dir.join("logs/learner-proc.log").exists(), "a process was started");
        let _ = std::fs::remove_dir_all(&out);
    }
}
