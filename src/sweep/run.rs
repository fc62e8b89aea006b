//! The run loop: classify every job, then run the pending ones through a local pool of workers, N
//! at a time, reporting as they go.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

use super::progress::SweepProgress;
use super::state::resume_step;
use super::{Durations, Job, JobKind, RunState, clear_run_dir, format_duration, run_state};
use crate::evaluate;
use crate::run_dir::{RunDir, RunSummary};
use crate::supervisor::{self, Options, RunFailure};

/// How to run a sweep.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Runs at a time (at least 1).
    pub jobs: usize,
    /// Progress display (a bar on a terminal, lines otherwise).
    pub progress: bool,
    /// Rerun complete runs whose saved config differs from the sweep's.
    pub rerun_changed: bool,
    /// Print the plan and the state of every run, run nothing.
    pub dry_run: bool,
    /// Directory of the process binaries (default: next to the executable).
    pub bin_dir: Option<PathBuf>,
    /// Start no run that is not expected to finish by then (`--stop-by`); see [`Durations`].
    pub stop_by: Option<Instant>,
}

/// What a sweep did.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    /// Runs in the sweep.
    pub total: usize,
    /// Runs found complete and skipped.
    pub skipped: usize,
    /// Runs completed now: (label, wall seconds).
    pub completed: Vec<(String, f64)>,
    /// Runs that failed: (label, error).
    pub failed: Vec<(String, String)>,
    /// Runs stopped by Ctrl-C.
    pub interrupted: Vec<String>,
    /// Runs not started because they were not expected to finish by `--stop-by`: (label, expected s).
    pub deferred: Vec<(String, f64)>,
}

/// What a worker tells the caller's thread.
enum Event {
    /// Job `i` started, continuing from this step (0: from scratch).
    Started(usize, u64),
    /// Job `i` was not started: expected to take this many seconds, more than are left.
    Deferred(usize, f64),
    /// Job `i` was complete when its turn came (another streamrl completed it).
    CompletedElsewhere(usize),
    /// Job `i` ended (with its result) after this wall time.
    Finished(usize, anyhow::Result<Box<RunSummary>>, Duration),
}

/// Run one job: continue it from `resume_from` (its [`resume_step`]) if set, else from scratch in its
/// (cleared) run directory.
fn execute(
    job: &Job,
    resume_from: Option<u64>,
    opts: &SweepOptions,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<RunSummary> {
    let resume = resume_from.is_some();
    let run = if resume {
        RunDir::open(&job.dir)?
    } else {
        if job.dir.exists() {
            clear_run_dir(&job.dir)?;
        }
        let out = job.dir.parent().and_then(Path::parent).context("run directory has no results root")?;
        RunDir::create(job.cfg.clone(), out)?
    };
    match job.kind {
        JobKind::Learn => {
            let opts = Options {
                spin: false,
                progress: false,
                bin_dir: opts.bin_dir.clone(),
                resume,
                stop: Some(stop.clone()),
            };
            supervisor::run(&run, &opts)
        }
        JobKind::Evaluate => evaluate::run(&run),
    }
}

/// Classify every job, then run the ones that are not complete, `opts.jobs` at a time. Ctrl-C stops the
/// running jobs cleanly (each supervisor forwards it to its processes), starts no new one and leaves
/// complete runs untouched; the sweep then fails with [`RunFailure::Interrupted`].
pub fn run(jobs: &[Job], opts: &SweepOptions) -> anyhow::Result<SweepSummary> {
    let stop = common::ipc::termination_flag();
    let states: Vec<RunState> = jobs.iter().map(run_state).collect();
    let changed = changed_runs(jobs, &states);
    announce(jobs, &states, changed.len(), opts.jobs);
    if opts.dry_run {
        for (j, s) in jobs.iter().zip(&states) {
            eprintln!("  {:<60} {s}", j.dir.display());
        }
        return Ok(SweepSummary { total: jobs.len(), skipped: jobs.len(), ..Default::default() });
    }
    if !changed.is_empty() && !opts.rerun_changed {
        bail!(
            "{} complete runs were made with another config than the sweep's now (the sweep keeps them):\n{}\n\
             rerun them with --rerun-changed, or write this sweep elsewhere with --out",
            changed.len(),
            changed.join("\n")
        );
    }
    let pending: Vec<usize> = (0..jobs.len()).filter(|&i| states[i] != RunState::Complete).collect();
    let durations = Mutex::new(Durations::of_complete(jobs, &states));
    check_prerequisites(jobs, &pending, opts)?;
    let summary = SweepSummary { total: jobs.len(), skipped: jobs.len() - pending.len(), ..Default::default() };
    let pending_jobs: Vec<&Job> = pending.iter().map(|&i| &jobs[i]).collect();
    let progress = SweepProgress::new(&pending_jobs, opts.progress);
    let mut tally = Tally { jobs, states: &states, progress, summary };
    let queue = Mutex::new(pending.iter().copied().collect::<VecDeque<usize>>());
    let pool = Pool { jobs, opts, stop: &stop, queue, durations };
    pool.run(opts.jobs.max(1).min(pending.len()), &mut tally);
    tally.progress.finish();
    close(tally.summary, stop.load(Ordering::Relaxed))
}

/// One line per complete run made with another config than the sweep's now.
fn changed_runs(jobs: &[Job], states: &[RunState]) -> Vec<String> {
    jobs.iter()
        .zip(states)
        .filter(|(_, s)| matches!(s, RunState::Changed(_)))
        .map(|(j, s)| format!("  {}: {s}", j.dir.display()))
        .collect()
}

/// The sweep's first line: how many runs are in which state.
fn announce(jobs: &[Job], states: &[RunState], changed: usize, at_a_time: usize) {
    let count = |f: &dyn Fn(&RunState) -> bool| states.iter().filter(|s| f(s)).count();
    let n_eval = jobs.iter().filter(|j| j.kind == JobKind::Evaluate).count();
    eprintln!(
        "streamrl sweep: {} runs + {} evaluations: {} complete (skipped), {} incomplete (resumed or restarted), \
         {} changed, {} new; {} at a time",
        jobs.len() - n_eval,
        n_eval,
        count(&|s| *s == RunState::Complete),
        count(&|s| matches!(s, RunState::Incomplete(_))),
        changed,
        count(&|s| *s == RunState::Absent),
        at_a_time
    );
}

/// Fail before hours of runs, not after: the checkpoints and process binaries must exist.
fn check_prerequisites(jobs: &[Job], pending: &[usize], opts: &SweepOptions) -> anyhow::Result<()> {
    for &i in pending {
        crate::run_dir::check_pretrained(&jobs[i].cfg).with_context(|| format!("{}", jobs[i].source.display()))?;
    }
    if pending.iter().any(|&i| jobs[i].kind == JobKind::Learn) {
        supervisor::Launcher::new(&Options { bin_dir: opts.bin_dir.clone(), ..Default::default() })?;
    }
    Ok(())
}

/// The workers' shared state: the jobs, the queue of pending ones and the durations learned so far.
struct Pool<'a> {
    jobs: &'a [Job],
    opts: &'a SweepOptions,
    stop: &'a Arc<AtomicBool>,
    queue: Mutex<VecDeque<usize>>,
    durations: Mutex<Durations>,
}

impl Pool<'_> {
    /// Run the queue on `workers` threads while this thread follows their events in `tally`.
    fn run(&self, workers: usize, tally: &mut Tally) {
        let (tx, rx) = mpsc::channel::<Event>();
        std::thread::scope(|scope| {
            for w in 0..workers {
                let tx = tx.clone();
                std::thread::Builder::new()
                    .name(format!("sweep-{w}"))
                    .spawn_scoped(scope, move || self.work(&tx))
                    .expect("spawning a sweep worker");
            }
            drop(tx);
            tally.follow(&rx);
        });
    }

    /// One worker: take jobs off the queue until it is empty or the sweep is stopped.
    fn work(&self, tx: &mpsc::Sender<Event>) {
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return;
            }
            let Some(i) = self.queue.lock().expect("queue lock").pop_front() else { return };
            self.take(i, tx);
        }
    }

    /// Run job `i` unless it is complete by now or not expected to finish by `--stop-by`.
    fn take(&self, i: usize, tx: &mpsc::Sender<Event>) {
        let job = &self.jobs[i];
        // Another streamrl (a second sweep over the same directory) may have completed it since the
        // sweep started; starting it again would clear it.
        if run_state(job) == RunState::Complete {
            let _ = tx.send(Event::CompletedElsewhere(i));
            return;
        }
        let from = resume_step(job);
        let left = job.stream_steps().saturating_sub(from.unwrap_or(0));
        if let Some(expected) = self.expected_past_stop_by(job, left) {
            let _ = tx.send(Event::Deferred(i, expected));
            return;
        }
        let _ = tx.send(Event::Started(i, from.unwrap_or(0)));
        let t0 = Instant::now();
        let r = execute(job, from, self.opts, self.stop);
        if r.is_ok() {
            // The steps of this session only: a resumed run's rate is that of its rest.
            self.durations.lock().expect("durations lock").record(job, left, t0.elapsed().as_secs_f64());
        }
        let _ = tx.send(Event::Finished(i, r.map(Box::new), t0.elapsed()));
    }

    /// The seconds `job` is expected to take for its `left` steps, if that ends after `--stop-by`.
    fn expected_past_stop_by(&self, job: &Job, left: u64) -> Option<f64> {
        let stop_by = self.opts.stop_by?;
        let expected = self.durations.lock().expect("durations lock").estimate(job, left)?;
        (Instant::now() + Duration::from_secs_f64(expected) > stop_by).then_some(expected)
    }
}

/// What this thread keeps while the workers run: the progress display and the summary.
struct Tally<'a> {
    jobs: &'a [Job],
    states: &'a [RunState],
    progress: SweepProgress,
    summary: SweepSummary,
}

impl Tally<'_> {
    /// Take the workers' events until they have all stopped, ticking the progress display.
    fn follow(&mut self, rx: &mpsc::Receiver<Event>) {
        loop {
            match rx.recv_timeout(Duration::from_millis(500)) {
                Ok(event) => self.note(event),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            self.progress.tick();
        }
    }

    fn note(&mut self, event: Event) {
        match event {
            Event::Started(i, from) => {
                let j = &self.jobs[i];
                self.progress.started(i, j, from);
                self.progress.say(&format!("streamrl sweep: start {} ({})", j.label(), self.states[i]));
            }
            Event::Deferred(i, expected) => {
                let j = &self.jobs[i];
                self.progress.say(&format!(
                    "streamrl sweep: defer {} (expected {}, more than is left before --stop-by)",
                    j.label(),
                    format_duration(expected)
                ));
                self.summary.deferred.push((j.label(), expected));
            }
            Event::CompletedElsewhere(i) => {
                let j = &self.jobs[i];
                self.progress.completed_elsewhere(j);
                self.summary.skipped += 1;
                self.progress
                    .say(&format!("streamrl sweep: skip  {} (completed meanwhile by another streamrl)", j.label()));
            }
            Event::Finished(i, r, wall) => self.finished(i, r, wall),
        }
    }

    fn finished(&mut self, i: usize, r: anyhow::Result<Box<RunSummary>>, wall: Duration) {
        let j = &self.jobs[i];
        match r {
            Ok(s) => {
                self.progress.ended(i, j.stream_steps(), false);
                self.progress.say(&format!(
                    "streamrl sweep: done  {} in {} (last success {})",
                    j.label(),
                    format_duration(wall.as_secs_f64()),
                    s.last_success_rate.map_or("-".into(), |x| format!("{x:.3}"))
                ));
                self.summary.completed.push((j.label(), wall.as_secs_f64()));
            }
            Err(e) if matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)) => {
                self.progress.ended(i, 0, false);
                self.summary.interrupted.push(j.label());
            }
            Err(e) => {
                self.progress.ended(i, 0, true);
                self.progress.say(&format!("streamrl sweep: FAILED {}: {e:#}", j.label()));
                self.summary.failed.push((j.label(), format!("{e:#}")));
            }
        }
    }
}

/// The sweep's last lines, and its result: interrupted, failed (naming the runs) or done.
fn close(summary: SweepSummary, stopped: bool) -> anyhow::Result<SweepSummary> {
    let wall: f64 = summary.completed.iter().map(|(_, w)| w).sum();
    eprintln!(
        "streamrl sweep: {} of {} runs complete ({} skipped, {} run now in {}), {} failed, {} interrupted",
        summary.skipped + summary.completed.len(),
        summary.total,
        summary.skipped,
        summary.completed.len(),
        format_duration(wall),
        summary.failed.len(),
        summary.interrupted.len()
    );
    if !summary.deferred.is_empty() {
        eprintln!(
            "streamrl sweep: {} runs not started, expected not to finish by --stop-by (run the sweep again to do them): {}",
            summary.deferred.len(),
            summary.deferred.iter().map(|(l, _)| l.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    if stopped {
        return Err(RunFailure::Interrupted.into());
    }
    if !summary.failed.is_empty() {
        let list: Vec<String> = summary.failed.iter().map(|(l, e)| format!("  {l}: {e}")).collect();
        bail!("{} runs failed (the others are kept):\n{}", summary.failed.len(), list.join("\n"));
    }
    Ok(summary)
}
