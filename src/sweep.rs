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

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt;
use std::fs::File;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use common::config::{Method, RunConfig, TaskName};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Deserialize;
use serde::de::{self, MapAccess, Visitor};

use crate::evaluate;
use crate::metrics::read_eval_csv;
use crate::run_dir::{RunDir, RunMode, RunRecord, RunStatus};
use crate::supervisor::{self, Options, RunFailure};

/// A sweep file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file could not be read.
    #[error("{path}: cannot read sweep file: {error}")]
    Io {
        /// The sweep file.
        path: PathBuf,
        /// Underlying error (in the message, so not also a `source()`: `{:#}` would print it twice).
        error: std::io::Error,
    },
    /// TOML syntax or schema error (the message names the field and line).
    #[error("{path}: {message}")]
    Parse {
        /// The sweep file.
        path: PathBuf,
        /// What `toml`/serde reported.
        message: String,
    },
    /// A well-typed value that cannot be used.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// The sweep file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What was expected.
        message: String,
    },
    /// A config the sweep names could not be loaded.
    #[error("{sweep}: {error}")]
    Config {
        /// The sweep file.
        sweep: PathBuf,
        /// The config's own error (names the config file and field; in the message, not a `source()`).
        error: common::config::ConfigError,
    },
}

/// The parsed sweep file (see the module docs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Results root; `--out` overrides; default `runs/<sweep file stem>`.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Runs at a time; `--jobs` overrides; default 1.
    #[serde(default)]
    pub jobs: Option<usize>,
    /// Seeds of every entry that does not list its own (default 0..=4).
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Values of `{scenario}` in config paths.
    #[serde(default)]
    pub scenarios: Vec<String>,
    /// Configs run as stream (or batch) learning runs.
    #[serde(default)]
    pub runs: Vec<Entry>,
    /// Configs whose starting policy is evaluated once, with no learning ([`evaluate`]).
    #[serde(default)]
    pub evaluate: Vec<Entry>,
    /// Defaults of `streamrl sweep --slurm` ([`crate::slurm`]).
    #[serde(default)]
    pub slurm: Option<crate::slurm::SlurmSettings>,
}

fn default_seeds() -> Vec<u64> {
    (0..5).collect()
}

/// One line of `runs` / `evaluate`: a config path (may contain `{scenario}`), and optionally its own
/// seeds. Written as a string, or as `{ config = "...", seeds = [...] }`.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Config path, possibly with `{scenario}`.
    pub config: String,
    /// Seeds of this entry (default: the sweep's).
    pub seeds: Option<Vec<u64>>,
}

impl<'de> Deserialize<'de> for Entry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct EntryVisitor;
        impl<'de> Visitor<'de> for EntryVisitor {
            type Value = Entry;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a config path, or a table { config = \"path\", seeds = [..] }")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Entry, E> {
                Ok(Entry { config: v.to_string(), seeds: None })
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Entry, A::Error> {
                let (mut config, mut seeds) = (None, None);
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "config" => config = Some(map.next_value::<String>()?),
                        "seeds" => seeds = Some(map.next_value::<Vec<u64>>()?),
                        other => return Err(de::Error::unknown_field(other, &["config", "seeds"])),
                    }
                }
                Ok(Entry { config: config.ok_or_else(|| de::Error::missing_field("config"))?, seeds })
            }
        }
        d.deserialize_any(EntryVisitor)
    }
}

impl SweepFile {
    /// Read and check a sweep file.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|error| SweepError::Io { path: path.to_path_buf(), error })?;
        Self::from_toml(&text, path)
    }

    /// Parse and check sweep TOML; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, SweepError> {
        let s: SweepFile =
            toml::from_str(text).map_err(|e| SweepError::Parse { path: path.to_path_buf(), message: e.to_string() })?;
        let bad = |field: &str, message: String| SweepError::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        if s.jobs == Some(0) {
            return Err(bad("jobs", "expected at least 1".into()));
        }
        if let Some(Err((field, message))) = s.slurm.as_ref().map(crate::slurm::SlurmSettings::check) {
            return Err(bad(&field, message));
        }
        let per_scenario_out = s.out.as_ref().is_some_and(|o| o.to_string_lossy().contains("{scenario}"));
        if s.runs.is_empty() && s.evaluate.is_empty() {
            return Err(bad("runs", "expected at least one config in `runs` or `evaluate`".into()));
        }
        for (field, entries) in [("runs", &s.runs), ("evaluate", &s.evaluate)] {
            for (i, e) in entries.iter().enumerate() {
                let seeds = e.seeds.as_ref().unwrap_or(&s.seeds);
                if seeds.is_empty() {
                    return Err(bad(&format!("{field}[{i}].seeds"), "expected at least one seed".into()));
                }
                if seeds.iter().collect::<BTreeSet<_>>().len() != seeds.len() {
                    return Err(bad(&format!("{field}[{i}].seeds"), format!("repeated seed in {seeds:?}")));
                }
                let rest = e.config.replace("{scenario}", "");
                if rest.contains(['{', '}']) {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?}: the only placeholder is {{scenario}}", e.config),
                    ));
                }
                if per_scenario_out && !e.config.contains("{scenario}") {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?} has no {{scenario}}, but `out` is per scenario", e.config),
                    ));
                }
                if e.config.contains("{scenario}") && s.scenarios.is_empty() {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?} uses {{scenario}} but `scenarios` is empty", e.config),
                    ));
                }
            }
        }
        Ok(s)
    }

    /// The results root: `--out`, else the file's `out`, else `runs/<file stem>`.
    pub fn out_dir(&self, sweep_path: &Path, cli: Option<&Path>) -> PathBuf {
        cli.map(Path::to_path_buf)
            .or_else(|| self.out.clone())
            .unwrap_or_else(|| Path::new("runs").join(sweep_path.file_stem().unwrap_or_else(|| "sweep".as_ref())))
    }
}

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// A three-process learning run ([`supervisor::run`]).
    Learn,
    /// One evaluation of the starting policy, no learning ([`evaluate::run`]).
    Evaluate,
}

/// One run of the sweep.
#[derive(Debug, Clone)]
pub struct Job {
    /// Learning run or evaluate-only run.
    pub kind: JobKind,
    /// The config file it came from.
    pub source: PathBuf,
    /// The resolved config it runs (seed set; renamed for evaluate-only runs).
    pub cfg: RunConfig,
    /// Its run directory, `<out>/<experiment>/<seed>/`.
    pub dir: PathBuf,
}

impl Job {
    /// `experiment/seed`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.cfg.experiment, self.cfg.seed)
    }

    /// The `step` column a complete run's `eval.csv` has, row by row.
    pub fn expected_steps(&self) -> Vec<u64> {
        match self.kind {
            JobKind::Learn => self.cfg.eval.eval_steps(self.cfg.steps),
            JobKind::Evaluate => vec![evaluate::evaluation_step(&self.cfg)],
        }
    }

    /// Stream steps the job will run (0 for an evaluation).
    pub fn stream_steps(&self) -> u64 {
        match self.kind {
            JobKind::Learn => self.cfg.steps,
            JobKind::Evaluate => 0,
        }
    }
}

/// Expand a sweep into its jobs: evaluate-only runs first (they take seconds), then the learning runs
/// seed by seed (every config at seed 0, then at seed 1, …), so an interrupted sweep has every method
/// at the first seeds rather than every seed of the first methods.
pub fn plan(sweep: &SweepFile, sweep_path: &Path, out: &Path) -> Result<Vec<Job>, SweepError> {
    let mut jobs = Vec::new();
    for (kind, entries) in [(JobKind::Evaluate, &sweep.evaluate), (JobKind::Learn, &sweep.runs)] {
        // (config path, seeds) in file order, with {scenario} expanded.
        // (config path, seeds, results root) in file order, with {scenario} expanded in both paths.
        let mut expanded: Vec<(PathBuf, &Vec<u64>, PathBuf)> = Vec::new();
        for e in entries {
            let seeds = e.seeds.as_ref().unwrap_or(&sweep.seeds);
            if e.config.contains("{scenario}") {
                for s in &sweep.scenarios {
                    let root = PathBuf::from(out.to_string_lossy().replace("{scenario}", s));
                    expanded.push((PathBuf::from(e.config.replace("{scenario}", s)), seeds, root));
                }
            } else {
                expanded.push((PathBuf::from(&e.config), seeds, out.to_path_buf()));
            }
        }
        let mut loaded = Vec::new();
        for (path, seeds, root) in expanded {
            let cfg = RunConfig::load(&path)
                .map_err(|error| SweepError::Config { sweep: sweep_path.to_path_buf(), error })?;
            loaded.push((path, cfg, seeds, root));
        }
        let all_seeds: BTreeSet<u64> = loaded.iter().flat_map(|(_, _, s, _)| s.iter().copied()).collect();
        for seed in all_seeds {
            for (path, cfg, seeds, root) in &loaded {
                if !seeds.contains(&seed) {
                    continue;
                }
                let mut cfg = cfg.clone();
                cfg.seed = seed;
                if kind == JobKind::Evaluate {
                    cfg = evaluate::evaluation_config(&cfg);
                }
                cfg.validate(path).map_err(|error| SweepError::Config { sweep: sweep_path.to_path_buf(), error })?;
                let dir = root.join(&cfg.experiment).join(seed.to_string());
                jobs.push(Job { kind, source: path.clone(), cfg, dir });
            }
        }
    }
    let mut seen: BTreeMap<&Path, &Job> = BTreeMap::new();
    for j in &jobs {
        if let Some(other) = seen.insert(&j.dir, j) {
            return Err(SweepError::Invalid {
                path: sweep_path.to_path_buf(),
                field: "runs".into(),
                message: format!(
                    "{} and {} both write {} (same experiment name and seed); give them distinct `experiment` names",
                    other.source.display(),
                    j.source.display(),
                    j.dir.display()
                ),
            });
        }
    }
    Ok(jobs)
}

/// Where a job's run directory stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunState {
    /// No run directory yet.
    Absent,
    /// Complete with the same config: skipped.
    Complete,
    /// Started but not complete (why): cleared and rerun.
    Incomplete(String),
    /// Complete, but with another config than the sweep's now (the first difference): kept unless
    /// `--rerun-changed`.
    Changed(String),
}

impl fmt::Display for RunState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunState::Absent => write!(f, "new"),
            RunState::Complete => write!(f, "complete"),
            RunState::Incomplete(why) => write!(f, "incomplete ({why})"),
            RunState::Changed(why) => write!(f, "complete with another config ({why})"),
        }
    }
}

/// The first line where two resolved configs differ, for messages.
fn first_difference(saved: &str, now: &str) -> String {
    let strip = |t: &str| t.lines().filter(|l| !l.starts_with('#')).map(str::to_string).collect::<Vec<_>>();
    let (a, b) = (strip(saved), strip(now));
    for i in 0..a.len().max(b.len()) {
        let (x, y) = (a.get(i).map_or("", String::as_str), b.get(i).map_or("", String::as_str));
        if x != y {
            return format!("saved `{x}`, sweep `{y}`");
        }
    }
    "same text".into()
}

/// Classify `job`'s run directory from the files that are committed: `config.toml`, `run.json` and
/// `eval.csv`.
pub fn run_state(job: &Job) -> RunState {
    let dir = &job.dir;
    if !dir.exists() {
        return RunState::Absent;
    }
    let record = match RunRecord::read(dir) {
        Ok(Some(r)) => r,
        Ok(None) => return RunState::Incomplete("no run.json".into()),
        Err(e) => return RunState::Incomplete(format!("{e:#}")),
    };
    if record.status != RunStatus::Complete {
        return RunState::Incomplete(format!("status {}", record.status));
    }
    if (record.mode == RunMode::Evaluate) != (job.kind == JobKind::Evaluate) {
        return RunState::Incomplete(format!("run.json mode {} is not this job's", record.mode));
    }
    let expected = job.expected_steps();
    match read_eval_csv(&dir.join("eval.csv")) {
        Err(e) => return RunState::Incomplete(e.to_string()),
        Ok(rows) if rows.iter().map(|r| r.step).ne(expected.iter().copied()) => {
            return RunState::Incomplete(format!("eval.csv has {} of {} evaluations", rows.len(), expected.len()));
        }
        Ok(_) => {}
    }
    if let Some(why) = record.stale_world(job.cfg.task.name) {
        return RunState::Changed(why);
    }
    let now = job.cfg.to_toml();
    match std::fs::read_to_string(dir.join("config.toml")) {
        Err(_) => RunState::Incomplete("no config.toml".into()),
        Ok(saved) => match RunConfig::from_toml(&saved, &dir.join("config.toml")) {
            Ok(cfg) if cfg == job.cfg => RunState::Complete,
            Ok(_) => RunState::Changed(first_difference(&saved, &now)),
            Err(e) => RunState::Changed(format!("saved config.toml does not load: {e}")),
        },
    }
}

/// Remove everything in a run directory (but its lock file) so the run starts from scratch; refuses
/// when another streamrl holds the directory's lock.
pub fn clear_run_dir(dir: &Path) -> anyhow::Result<()> {
    let lock_path = dir.join("run.lock");
    let lock = File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    if lock.try_lock().is_err() {
        bail!("{} is in use by another streamrl run", dir.display());
    }
    // The status record goes last: until the results are gone, the directory still says whose they were
    // (so nobody sees the old eval.csv under a directory without its run.json).
    let status = dir.join("run.json");
    let mut entries = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        if p != lock_path && p != status {
            entries.push(p);
        }
    }
    entries.extend(Some(status).filter(|s| s.exists()));
    for p in entries {
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(())
}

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

/// How long runs take, learned from the sweep's complete runs (their `run.json`) and from each run
/// it completes: seconds per stream step by (task, method), and seconds per evaluate-only run.
#[derive(Debug, Default)]
pub struct Durations {
    per_step: Vec<((TaskName, Method), f64)>,
    evaluations: Vec<f64>,
}

impl Durations {
    /// Record a complete run of `job` that made `steps` steps in `seconds`.
    pub fn record(&mut self, job: &Job, steps: u64, seconds: f64) {
        match job.kind {
            JobKind::Evaluate => self.evaluations.push(seconds),
            JobKind::Learn if steps > 0 => {
                self.per_step.push(((job.cfg.task.name, job.cfg.learner.method), seconds / steps as f64))
            }
            JobKind::Learn => {}
        }
    }

    /// Expected seconds for `job` to make `steps` more steps: the slowest measured rate of the same
    /// task and method, else of the same task with any method (then the slowest of them, to err on the
    /// side of not starting), else unknown.
    pub fn estimate(&self, job: &Job, steps: u64) -> Option<f64> {
        if job.kind == JobKind::Evaluate {
            return self.evaluations.iter().copied().reduce(f64::max);
        }
        let key = (job.cfg.task.name, job.cfg.learner.method);
        let slowest = |same: &dyn Fn(&(TaskName, Method)) -> bool| {
            self.per_step.iter().filter(|(k, _)| same(k)).map(|(_, s)| *s).reduce(f64::max)
        };
        slowest(&|k| *k == key).or_else(|| slowest(&|k| k.0 == key.0)).map(|s| s * steps as f64)
    }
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

enum Event {
    /// Job `i` started, continuing from this step (0: from scratch).
    Started(usize, u64),
    /// Job `i` was not started: expected to take this many seconds, more than are left.
    Deferred(usize, f64),
    CompletedElsewhere(usize),
    Finished(usize, anyhow::Result<Box<crate::run_dir::RunSummary>>, Duration),
}

/// The step an incomplete run in `dir` can continue from: its newest usable checkpoint, if its saved
/// config is this job's.
fn resume_step(job: &Job) -> Option<u64> {
    let saved = std::fs::read_to_string(job.dir.join("config.toml")).ok()?;
    let same = RunConfig::from_toml(&saved, &job.dir.join("config.toml")).is_ok_and(|c| c == job.cfg);
    if !same || job.kind != JobKind::Learn {
        return None;
    }
    common::resume::newest_valid(&job.dir).step
}

/// Run one job: continue it from `resume_from` (its [`resume_step`]) if set, else from scratch in its
/// (cleared) run directory.
fn execute(
    job: &Job,
    resume_from: Option<u64>,
    opts: &SweepOptions,
    stop: &std::sync::Arc<AtomicBool>,
) -> anyhow::Result<crate::run_dir::RunSummary> {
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

/// The step of the last evaluation in `<dir>/eval.csv` (0 if none): a cheap progress probe of a run
/// in flight, at evaluation granularity.
fn last_eval_step(dir: &Path) -> u64 {
    let text = std::fs::read_to_string(dir.join("eval.csv")).unwrap_or_default();
    text.lines().skip(1).filter(|l| !l.is_empty()).last().and_then(|l| l.split(',').next()?.parse().ok()).unwrap_or(0)
}

/// `1h 05m`, `12m 30s`, `45s`.
pub fn format_duration(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    match (s / 3600, (s % 3600) / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m {s:02}s"),
        (h, m, _) => format!("{h}h {m:02}m"),
    }
}

/// Overall progress: runs done of total, the running runs' steps, and an ETA from the sweep's own
/// throughput so far (stream steps finished or evaluated per wall second, all jobs together). Steps a
/// resumed run had done before this sweep started count toward the position, not the rate.
struct SweepProgress {
    bar: Option<ProgressBar>,
    enabled: bool,
    t0: Instant,
    last_line: Instant,
    total_runs: usize,
    done_runs: usize,
    failed_runs: usize,
    total_steps: u64,
    done_steps: u64,
    /// Steps the resumed runs had already done when this sweep started them.
    carried_steps: u64,
    running: BTreeMap<usize, (String, PathBuf, u64)>,
}

impl SweepProgress {
    fn new(jobs: &[&Job], enabled: bool) -> Self {
        let total_steps = jobs.iter().map(|j| j.stream_steps()).sum::<u64>();
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total_steps.max(1));
            b.set_style(ProgressStyle::with_template("sweep [{elapsed_precise}] {bar:30} {msg}").expect("template"));
            b
        });
        Self {
            bar,
            enabled,
            t0: Instant::now(),
            last_line: Instant::now(),
            total_runs: jobs.len(),
            done_runs: 0,
            failed_runs: 0,
            total_steps,
            done_steps: 0,
            carried_steps: 0,
            running: BTreeMap::new(),
        }
    }

    fn say(&self, line: &str) {
        if !self.enabled {
            return;
        }
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }

    fn message(&self) -> (u64, String) {
        let current: u64 = self.running.values().map(|(_, dir, _)| last_eval_step(dir)).sum();
        let pos = self.done_steps + current;
        let elapsed = self.t0.elapsed().as_secs_f64();
        let made = pos.saturating_sub(self.carried_steps);
        let rate = made as f64 / elapsed.max(1e-9);
        let eta = if made > 0 && self.total_steps > pos {
            format_duration((self.total_steps - pos) as f64 / rate)
        } else if pos >= self.total_steps {
            "0s".into()
        } else {
            "after the first evaluation".into()
        };
        let running: Vec<String> = self
            .running
            .values()
            .map(|(label, dir, steps)| format!("{label} {}/{}k", last_eval_step(dir) / 1000, steps / 1000))
            .collect();
        let failed = if self.failed_runs > 0 { format!(", {} failed", self.failed_runs) } else { String::new() };
        let msg = format!(
            "runs {}/{}{failed} | {:.1}M/{:.1}M steps, {rate:.0} steps/s, eta {eta} | running: {}",
            self.done_runs,
            self.total_runs,
            pos as f64 / 1e6,
            self.total_steps as f64 / 1e6,
            if running.is_empty() { "-".to_string() } else { running.join(", ") }
        );
        (pos, msg)
    }

    fn tick(&mut self) {
        if !self.enabled {
            return;
        }
        let (pos, msg) = self.message();
        if let Some(b) = &self.bar {
            b.set_position(pos);
            b.set_message(msg);
        } else if self.last_line.elapsed() > Duration::from_secs(60) {
            self.last_line = Instant::now();
            eprintln!("streamrl sweep: {msg}");
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Classify every job, then run the ones that are not complete, `opts.jobs` at a time. Ctrl-C stops the
/// running jobs cleanly (each supervisor forwards it to its processes), starts no new one and leaves
/// complete runs untouched; the sweep then fails with [`RunFailure::Interrupted`].
pub fn run(jobs: &[Job], opts: &SweepOptions) -> anyhow::Result<SweepSummary> {
    let stop = common::ipc::termination_flag();
    let states: Vec<RunState> = jobs.iter().map(run_state).collect();
    let count = |f: &dyn Fn(&RunState) -> bool| states.iter().filter(|s| f(s)).count();
    let changed: Vec<String> = jobs
        .iter()
        .zip(&states)
        .filter(|(_, s)| matches!(s, RunState::Changed(_)))
        .map(|(j, s)| format!("  {}: {s}", j.dir.display()))
        .collect();
    let n_eval = jobs.iter().filter(|j| j.kind == JobKind::Evaluate).count();
    eprintln!(
        "streamrl sweep: {} runs + {} evaluations: {} complete (skipped), {} incomplete (resumed or restarted), \
         {} changed, {} new; {} at a time",
        jobs.len() - n_eval,
        n_eval,
        count(&|s| *s == RunState::Complete),
        count(&|s| matches!(s, RunState::Incomplete(_))),
        changed.len(),
        count(&|s| *s == RunState::Absent),
        opts.jobs
    );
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
    let mut known = Durations::default();
    for (j, _) in jobs.iter().zip(&states).filter(|(_, s)| **s == RunState::Complete) {
        if let Ok(Some(r)) = RunRecord::read(&j.dir) {
            match (j.kind, r.seconds_per_step()) {
                (JobKind::Learn, Some(per_step)) => known.record(j, 1, per_step),
                _ => known.record(j, r.steps, r.wall_seconds),
            }
        }
    }
    let durations = Mutex::new(known);
    // Fail before hours of runs, not after: the checkpoints and process binaries must exist.
    for &i in &pending {
        crate::run_dir::check_pretrained(&jobs[i].cfg).with_context(|| format!("{}", jobs[i].source.display()))?;
    }
    if pending.iter().any(|&i| jobs[i].kind == JobKind::Learn) {
        supervisor::Launcher::new(&Options { bin_dir: opts.bin_dir.clone(), ..Default::default() })?;
    }
    let mut summary = SweepSummary { total: jobs.len(), skipped: jobs.len() - pending.len(), ..Default::default() };
    let pending_jobs: Vec<&Job> = pending.iter().map(|&i| &jobs[i]).collect();
    let mut progress = SweepProgress::new(&pending_jobs, opts.progress);
    let queue = Mutex::new(pending.iter().copied().collect::<VecDeque<usize>>());
    let (tx, rx) = mpsc::channel::<Event>();
    std::thread::scope(|scope| {
        for w in 0..opts.jobs.max(1).min(pending.len()) {
            let (tx, queue, stop): (_, &Mutex<VecDeque<usize>>, &std::sync::Arc<AtomicBool>) =
                (tx.clone(), &queue, &stop);
            let durations = &durations;
            std::thread::Builder::new()
                .name(format!("sweep-{w}"))
                .spawn_scoped(scope, move || {
                    loop {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        let Some(i) = queue.lock().expect("queue lock").pop_front() else { return };
                        // Another streamrl (a second sweep over the same directory) may have completed
                        // it since the sweep started; starting it again would clear it.
                        if run_state(&jobs[i]) == RunState::Complete {
                            let _ = tx.send(Event::CompletedElsewhere(i));
                            continue;
                        }
                        let from = resume_step(&jobs[i]);
                        let left = jobs[i].stream_steps().saturating_sub(from.unwrap_or(0));
                        if let Some(stop_by) = opts.stop_by
                            && let Some(expected) = durations.lock().expect("durations lock").estimate(&jobs[i], left)
                            && Instant::now() + Duration::from_secs_f64(expected) > stop_by
                        {
                            let _ = tx.send(Event::Deferred(i, expected));
                            continue;
                        }
                        let _ = tx.send(Event::Started(i, from.unwrap_or(0)));
                        let t0 = Instant::now();
                        let r = execute(&jobs[i], from, opts, stop);
                        if r.is_ok() {
                            // The steps of this session only: a resumed run's rate is that of its rest.
                            durations.lock().expect("durations lock").record(
                                &jobs[i],
                                left,
                                t0.elapsed().as_secs_f64(),
                            );
                        }
                        let _ = tx.send(Event::Finished(i, r.map(Box::new), t0.elapsed()));
                    }
                })
                .expect("spawning a sweep worker");
        }
        drop(tx);
        loop {
            match rx.recv_timeout(Duration::from_millis(500)) {
                Ok(Event::Started(i, from)) => {
                    let j = &jobs[i];
                    progress.carried_steps += from;
                    progress.running.insert(i, (j.label(), j.dir.clone(), j.stream_steps()));
                    progress.say(&format!("streamrl sweep: start {} ({})", j.label(), states[i]));
                }
                Ok(Event::Deferred(i, expected)) => {
                    let j = &jobs[i];
                    progress.say(&format!(
                        "streamrl sweep: defer {} (expected {}, more than is left before --stop-by)",
                        j.label(),
                        format_duration(expected)
                    ));
                    summary.deferred.push((j.label(), expected));
                }
                Ok(Event::CompletedElsewhere(i)) => {
                    let j = &jobs[i];
                    progress.done_runs += 1;
                    progress.done_steps += j.stream_steps();
                    progress.carried_steps += j.stream_steps();
                    summary.skipped += 1;
                    progress
                        .say(&format!("streamrl sweep: skip  {} (completed meanwhile by another streamrl)", j.label()));
                }
                Ok(Event::Finished(i, r, wall)) => {
                    let j = &jobs[i];
                    progress.running.remove(&i);
                    progress.done_runs += 1;
                    match r {
                        Ok(s) => {
                            progress.done_steps += j.stream_steps();
                            progress.say(&format!(
                                "streamrl sweep: done  {} in {} (last success {})",
                                j.label(),
                                format_duration(wall.as_secs_f64()),
                                s.last_success_rate.map_or("-".into(), |x| format!("{x:.3}"))
                            ));
                            summary.completed.push((j.label(), wall.as_secs_f64()));
                        }
                        Err(e) if matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)) => {
                            summary.interrupted.push(j.label());
                        }
                        Err(e) => {
                            progress.failed_runs += 1;
                            progress.say(&format!("streamrl sweep: FAILED {}: {e:#}", j.label()));
                            summary.failed.push((j.label(), format!("{e:#}")));
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            progress.tick();
        }
    });
    progress.finish();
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
    if stop.load(Ordering::Relaxed) {
        return Err(RunFailure::Interrupted.into());
    }
    if !summary.failed.is_empty() {
        let list: Vec<String> = summary.failed.iter().map(|(l, e)| format!("  {l}: {e}")).collect();
        bail!("{} runs failed (the others are kept):\n{}", summary.failed.len(), list.join("\n"));
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("streamrl-sweep-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write_config(dir: &Path, name: &str, method: &str, preset: &str) -> PathBuf {
        let text = format!(
            "experiment = \"{name}\"\nsteps = 30\n[task]\nname = \"quadruped-reach\"\n[scenario]\npreset = \"{preset}\"\n\
             start = 10\n[learner]\nmethod = \"{method}\"\n[eval]\nevery = 10\nepisodes = 2\n"
        );
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn parses_entries_and_expands_scenarios_seed_by_seed() {
        let dir = scratch("plan");
        for s in ["broken-leg", "goal-shift"] {
            write_config(&dir, &format!("{s}-obgd"), "obgd", s);
            write_config(&dir, &format!("{s}-adam"), "adam", s);
        }
        let d = dir.display();
        let text = format!(
            "seeds = [0, 1]\nscenarios = [\"broken-leg\", \"goal-shift\"]\n\
             runs = [\"{d}/{{scenario}}-obgd.toml\", {{ config = \"{d}/broken-leg-adam.toml\", seeds = [3] }}]\n\
             evaluate = [\"{d}/goal-shift-obgd.toml\"]\n"
        );
        let sweep = SweepFile::from_toml(&text, Path::new("s.toml")).unwrap();
        assert_eq!(sweep.runs[1], Entry { config: format!("{d}/broken-leg-adam.toml"), seeds: Some(vec![3]) });
        let jobs = plan(&sweep, Path::new("s.toml"), Path::new("out")).unwrap();
        let labels: Vec<String> = jobs.iter().map(Job::label).collect();
        assert_eq!(
            labels,
            [
                "goal-shift-obgd-fresh/0",
                "goal-shift-obgd-fresh/1",
                "broken-leg-obgd/0",
                "goal-shift-obgd/0",
                "broken-leg-obgd/1",
                "goal-shift-obgd/1",
                "broken-leg-adam/3",
            ]
        );
        assert_eq!(jobs[2].dir, Path::new("out/broken-leg-obgd/0"));
        assert_eq!(jobs[2].expected_steps(), [0, 10, 20, 30]);
        assert_eq!(jobs[0].kind, JobKind::Evaluate);
        assert_eq!(jobs[0].expected_steps(), [11], "the evaluation stands in the changed world, step start + 1");
        assert_eq!(sweep.out_dir(Path::new("configs/sweeps/x.toml"), None), Path::new("runs/x"));
        assert_eq!(sweep.out_dir(Path::new("x.toml"), Some(Path::new("r"))), Path::new("r"));
        // A per-scenario results root: each scenario's runs under their own directory.
        let per = SweepFile::from_toml(&format!("out = \"res/{{scenario}}\"\n{text}"), Path::new("s.toml"));
        assert!(per.is_err(), "broken-leg-adam.toml has no {{scenario}}, so it has no per-scenario root");
        let text = text
            .replace(&format!(", {{ config = \"{d}/broken-leg-adam.toml\", seeds = [3] }}"), "")
            .replace("goal-shift-obgd.toml\"]", "{scenario}-obgd.toml\"]");
        let per = SweepFile::from_toml(&format!("out = \"res/{{scenario}}\"\n{text}"), Path::new("s.toml")).unwrap();
        let jobs = plan(&per, Path::new("s.toml"), &per.out_dir(Path::new("s.toml"), None)).unwrap();
        assert_eq!(jobs[0].dir, Path::new("res/broken-leg/broken-leg-obgd-fresh/0"));
        assert_eq!(jobs[4].dir, Path::new("res/broken-leg/broken-leg-obgd/0"));
        assert_eq!(jobs[5].dir, Path::new("res/goal-shift/goal-shift-obgd/0"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_sweep_files_name_the_field() {
        let err = |t: &str| SweepFile::from_toml(t, Path::new("bad.toml")).unwrap_err().to_string();
        let e = err("runs = [\"a.toml\"]\nseedz = [1]\n");
        assert!(e.contains("bad.toml") && e.contains("seedz"), "{e}");
        let e = err("runs = [{ config = \"a.toml\", seed = [1] }]\n");
        assert!(e.contains("seed") && e.contains("config"), "{e}");
        let e = err("runs = [\"{method}.toml\"]\n");
        assert!(e.contains("runs[0]") && e.contains("{scenario}"), "{e}");
        let e = err("runs = [\"{scenario}.toml\"]\n");
        assert!(e.contains("scenarios") && e.contains("empty"), "{e}");
        let e = err("runs = [{ config = \"a.toml\", seeds = [1, 1] }]\n");
        assert!(e.contains("runs[0].seeds") && e.contains("repeated"), "{e}");
        let e = err("jobs = 0\nruns = [\"a.toml\"]\n");
        assert!(e.contains("`jobs`"), "{e}");
        let e = err("seeds = [1]\n");
        assert!(e.contains("at least one config"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\ncpus = 2\n");
        assert!(e.contains("bad.toml") && e.contains("cpus") && e.contains("cpus_per_task"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\nmax_running = 0\n");
        assert!(e.contains("`slurm.max_running`"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\ntime = \"4h\"\n");
        assert!(e.contains("`slurm.time`") && e.contains("\"4h\""), "{e}");
        let ok =
            SweepFile::from_toml("runs = [\"a.toml\"]\n[slurm]\npartition = \"cpu\"\ntime = \"1-0\"\n", Path::new("s"));
        assert_eq!(ok.unwrap().slurm.unwrap().partition.as_deref(), Some("cpu"));
        let e = SweepFile::from_toml("runs = [\"/nonexistent/x.toml\"]\n", Path::new("s.toml"))
            .map(|s| plan(&s, Path::new("s.toml"), Path::new("o")).unwrap_err().to_string())
            .unwrap();
        assert!(e.contains("s.toml") && e.contains("/nonexistent/x.toml"), "{e}");
    }

    #[test]
    fn two_entries_into_one_directory_are_refused() {
        let dir = scratch("dup");
        let a = write_config(&dir, "same", "obgd", "broken-leg");
        let text = format!("seeds = [0]\nruns = [\"{0}\", \"{0}\"]\n", a.display());
        let sweep = SweepFile::from_toml(&text, Path::new("s.toml")).unwrap();
        let e = plan(&sweep, Path::new("s.toml"), Path::new("o")).unwrap_err().to_string();
        assert!(e.contains("both write") && e.contains("o/same/0"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Write the three committed files of a finished run of `job` by hand.
    fn fake_run(job: &Job, status: &str, rows: &[u64]) {
        fake_run_in(job, status, rows, &sim_proc::tasks::world_version(job.cfg.task.name));
    }

    /// [`fake_run`] made in `world` ("" for a run.json without provenance).
    fn fake_run_in(job: &Job, status: &str, rows: &[u64], world: &str) {
        std::fs::create_dir_all(&job.dir).unwrap();
        std::fs::write(job.dir.join("config.toml"), format!("# resolved\n{}", job.cfg.to_toml())).unwrap();
        let mode = if job.kind == JobKind::Evaluate { "evaluate" } else { "three-process" };
        let provenance =
            if world.is_empty() { String::new() } else { format!(", \"provenance\": {{\"world\": \"{world}\"}}") };
        let record = format!(
            "{{\"status\": \"{status}\", \"steps\": 30, \"wall_seconds\": 1.0, \"mode\": \"{mode}\"{provenance}}}"
        );
        std::fs::write(job.dir.join("run.json"), record).unwrap();
        let mut csv = common::records::EVAL_HEADER.to_string() + "\n";
        for s in rows {
            csv.push_str(&format!("{s},warm-start,0.5,1,2,2,0.1\n"));
        }
        std::fs::write(job.dir.join("eval.csv"), csv).unwrap();
    }

    #[test]
    fn completeness_needs_status_every_row_and_the_same_config() {
        let dir = scratch("state");
        let cfg = write_config(&dir, "st", "obgd", "broken-leg");
        let sweep = SweepFile::from_toml(
            &format!("seeds = [0]\nruns = [\"{0}\"]\nevaluate = [\"{0}\"]\n", cfg.display()),
            Path::new("s"),
        )
        .unwrap();
        let jobs = plan(&sweep, Path::new("s"), &dir.join("out")).unwrap();
        let (eval, learn) = (&jobs[0], &jobs[1]);
        assert_eq!(run_state(learn), RunState::Absent);
        fake_run(learn, "complete", &[0, 10, 20, 30]);
        assert_eq!(run_state(learn), RunState::Complete);
        fake_run(learn, "complete", &[0, 10, 20]);
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("3 of 4")));
        fake_run(learn, "interrupted", &[0, 10, 20, 30]);
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("interrupted")));
        fake_run(learn, "complete", &[0, 10, 20, 30]);
        std::fs::remove_file(learn.dir.join("run.json")).unwrap();
        assert!(matches!(run_state(learn), RunState::Incomplete(w) if w.contains("run.json")));
        // The same config made in another world version, or before versions were recorded.
        fake_run_in(learn, "complete", &[0, 10, 20, 30], "quadruped-reach/1");
        assert!(matches!(run_state(learn), RunState::Changed(w) if w.contains("made in world quadruped-reach/1")));
        fake_run_in(learn, "complete", &[0, 10, 20, 30], "");
        assert!(matches!(run_state(learn), RunState::Changed(w) if w.contains("made in world quadruped-reach/1")));
        // The same files with another config: complete, but not this sweep's run.
        let mut other = learn.clone();
        other.cfg.eval.episodes = 3;
        fake_run(&other, "complete", &[0, 10, 20, 30]);
        assert!(
            matches!(run_state(learn), RunState::Changed(w) if w.contains("episodes = 3")),
            "{:?}",
            run_state(learn)
        );
        // An evaluate-only run: one row at start + 1, and run.json must say so.
        fake_run(eval, "complete", &[11]);
        assert_eq!(run_state(eval), RunState::Complete);
        let mut as_learn = eval.clone();
        as_learn.kind = JobKind::Learn;
        fake_run(&as_learn, "complete", &[11]);
        assert!(matches!(run_state(eval), RunState::Incomplete(w) if w.contains("mode")));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn eta_counts_only_the_steps_this_sweep_made() {
        let dir = scratch("eta");
        std::fs::write(dir.join("eval.csv"), "step,success_rate\n50,0.1\n60,0.2\n").unwrap();
        let mut p = SweepProgress::new(&[], false);
        p.total_steps = 100;
        p.t0 = Instant::now() - Duration::from_secs(10);
        p.running.insert(0, ("r/0".into(), dir.clone(), 100));
        // Fresh: 60 steps in 10 s.
        let (pos, msg) = p.message();
        assert_eq!(pos, 60);
        assert!(msg.contains(", 6 steps/s, eta 7s"), "{msg}");
        // Resumed from step 50: 10 steps in 10 s, so 40 more take 40 s, not the 7 s the carried
        // steps would suggest.
        p.carried_steps = 50;
        let (pos, msg) = p.message();
        assert_eq!(pos, 60);
        assert!(msg.contains(", 1 steps/s, eta 40s"), "{msg}");
        p.carried_steps = 70;
        assert!(p.message().1.contains("eta after the first evaluation"), "{}", p.message().1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn clearing_keeps_only_the_lock_and_respects_it() {
        let dir = scratch("clear");
        let run = dir.join("x/0");
        std::fs::create_dir_all(run.join("logs")).unwrap();
        std::fs::write(run.join("eval.csv"), "x").unwrap();
        std::fs::write(run.join("logs/sim-proc.log"), "x").unwrap();
        clear_run_dir(&run).unwrap();
        let left: Vec<_> = std::fs::read_dir(&run).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["run.lock"]);
        std::fs::write(run.join("eval.csv"), "x").unwrap();
        let held = File::create(run.join("run.lock")).unwrap();
        held.try_lock().unwrap();
        let e = clear_run_dir(&run).unwrap_err().to_string();
        assert!(e.contains("in use"), "{e}");
        assert!(run.join("eval.csv").exists(), "a locked directory is not touched");
        drop(held);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn durations_read_well() {
        assert_eq!(format_duration(45.2), "45s");
        assert_eq!(format_duration(750.0), "12m 30s");
        assert_eq!(format_duration(3900.0), "1h 05m");
    }
}
