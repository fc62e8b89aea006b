//! `streamrl sweep --slurm`: the same sweep on a Slurm cluster.
//!
//! The sweep is planned exactly as a local one ([`sweep::plan`]); the runs that are not complete are
//! written, one per line, to a task list `<root>/slurm/<stem>-<unix time>.tasks` and submitted as job
//! arrays of the batch script next to it (`….sh`), one array task per line. Task `i` runs
//! `streamrl sweep <file> --task-list <list> --task i`, which runs that one run through
//! [`sweep::run`], the local sweep's code: a complete run is skipped, an incomplete one resumes from its
//! newest checkpoint. The list, not a new plan, names the run, so a sweep file edited after the
//! submission cannot shift a task onto another run. The three processes of a run share memory
//! (iceoryx2 is node-local), so a task is one Slurm task with `cpus_per_task` CPUs on one node.
//!
//! `<root>` is the sweep's results root up to its first `{scenario}` component, and must be on a
//! filesystem every node sees. Each submitted array is recorded in `….jobs` (Slurm job id, first task,
//! task count), which `--status` joins with `squeue` (not `sacct`, which needs a database).
//!
//! Signals: near its time limit Slurm sends USR1 to the batch shell alone (`--signal=B:USR1@…`); the
//! script forwards it to streamrl as SIGTERM, which stops the run cleanly (a checkpoint at the current
//! step), and requeues the task, which then resumes from that checkpoint. A cancel, `scontrol requeue`
//! or preemption sends SIGTERM to every process of the job at once; the run's processes pass theirs on
//! to their supervisor ([`common::ipc::supervised_termination_flag`]), so this too is a clean shutdown,
//! and a requeued task resumes from its checkpoint, to the same results.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use anyhow::Context;
use serde::Deserialize;

use crate::sweep::{self, Job, JobKind, RunState, format_duration};

/// Seconds before the time limit at which Slurm sends USR1 to the batch shell: time for the clean
/// shutdown's checkpoint and the requeue (a checkpoint takes well under a second; the rest is margin
/// for a loaded node and a slow shared filesystem).
pub const SIGNAL_LEAD_SECONDS: u32 = 120;

/// CPUs per task unless the sweep file or the command line says otherwise: a stream run keeps about two
/// cores busy (README, "Sweeps and reports").
pub const DEFAULT_CPUS_PER_TASK: u32 = 2;

/// Array size when `scontrol show config` cannot be asked (a dry run off the cluster): Slurm's default
/// `MaxArraySize`.
const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// Exit code of an interrupted streamrl ([`common::process::EXIT_INTERRUPTED`]), which the script
/// requeues after a time-limit signal.
const INTERRUPTED: u8 = common::process::EXIT_INTERRUPTED;

/// Slurm settings of a sweep: the sweep file's `[slurm]` table, overridden by the command line.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmSettings {
    /// `--partition`.
    #[serde(default)]
    pub partition: Option<String>,
    /// `--time`, in Slurm's format (`MM`, `HH:MM:SS`, `D-HH:MM`, …).
    #[serde(default)]
    pub time: Option<String>,
    /// `--cpus-per-task` (default [`DEFAULT_CPUS_PER_TASK`]).
    #[serde(default)]
    pub cpus_per_task: Option<u32>,
    /// Tasks of an array running at once (`--array=…%N`; default: no limit).
    #[serde(default)]
    pub max_running: Option<u32>,
    /// More `sbatch` options, one per entry (e.g. `"--mem=4G"`), written into the script.
    #[serde(default)]
    pub sbatch_args: Vec<String>,
}

impl SlurmSettings {
    /// The first unusable value, as (field, what was expected).
    pub fn check(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, m: String| Err((format!("slurm.{f}"), m));
        if self.cpus_per_task == Some(0) {
            return bad("cpus_per_task", "expected at least 1".into());
        }
        if self.max_running == Some(0) {
            return bad("max_running", "expected at least 1".into());
        }
        if let Some(p) = &self.partition
            && (p.is_empty() || p.contains(char::is_whitespace))
        {
            return bad("partition", format!("{p:?}: expected a partition name"));
        }
        if let Some(t) = &self.time
            && time_limit_minutes(t).is_none()
        {
            return bad(
                "time",
                format!("{t:?}: expected a Slurm time limit (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS)"),
            );
        }
        for (i, a) in self.sbatch_args.iter().enumerate() {
            if !a.starts_with('-') || a.contains('\n') {
                return bad(&format!("sbatch_args[{i}]"), format!("{a:?}: expected one sbatch option (--name=value)"));
            }
            if a.starts_with("--array") || a.starts_with("-a") {
                return bad(&format!("sbatch_args[{i}]"), "the arrays are streamrl's (see max_running)".into());
            }
        }
        Ok(())
    }

    /// These settings with `cli`'s where it has them; `cli`'s `sbatch_args` come after these.
    pub fn overridden(&self, cli: &SlurmSettings) -> SlurmSettings {
        SlurmSettings {
            partition: cli.partition.clone().or_else(|| self.partition.clone()),
            time: cli.time.clone().or_else(|| self.time.clone()),
            cpus_per_task: cli.cpus_per_task.or(self.cpus_per_task),
            max_running: cli.max_running.or(self.max_running),
            sbatch_args: self.sbatch_args.iter().chain(&cli.sbatch_args).cloned().collect(),
        }
    }
}

/// Minutes of a Slurm time limit (`sbatch --time` formats), `None` if it is not one.
pub fn time_limit_minutes(t: &str) -> Option<u64> {
    let num = |s: &str| (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())).then(|| s.parse::<u64>().ok())?;
    let (days, rest) = match t.split_once('-') {
        Some((d, rest)) => (Some(num(d)?), rest),
        None => (None, t),
    };
    let parts: Vec<u64> = rest.split(':').map(num).collect::<Option<_>>()?;
    // Without days: M, M:S, H:M:S; with days: D-H, D-H:M, D-H:M:S.
    let minutes = match (days, parts.as_slice()) {
        (None, [m]) => *m,
        (None, [m, s]) => m + s.div_ceil(60),
        (None, [h, m, s]) | (Some(_), [h, m, s]) => h * 60 + m + s.div_ceil(60),
        (Some(_), [h]) => h * 60,
        (Some(_), [h, m]) => h * 60 + m,
        _ => return None,
    };
    Some(days.unwrap_or(0) * 24 * 60 + minutes)
}

/// Slurm could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A Slurm command is not installed here.
    #[error(
        "`{program}` not found on PATH ({path}): run this on a node of the Slurm cluster (a login node), or \
         install Slurm's client commands (Debian: apt-get install slurm-client)"
    )]
    NotInstalled {
        /// The command.
        program: &'static str,
        /// `$PATH`.
        path: String,
    },
    /// `sbatch` refused a submission (its message is shown).
    #[error("sbatch rejected the submission of {script} ({status}); Slurm said:\n{stderr}")]
    Rejected {
        /// The batch script.
        script: PathBuf,
        /// How sbatch exited.
        status: String,
        /// sbatch's stderr.
        stderr: String,
    },
    /// Another Slurm command failed.
    #[error("`{command}` failed ({status}): {stderr}")]
    Failed {
        /// The command line.
        command: String,
        /// How it exited.
        status: String,
        /// Its stderr.
        stderr: String,
    },
    /// A Slurm command answered something this module cannot read.
    #[error("`{command}` printed {output:?}, expected {expected}")]
    Output {
        /// The command line.
        command: String,
        /// What it printed.
        output: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The results root (or its `slurm/` directory) cannot be written.
    #[error("out directory {dir} is not writable: {}: {error}", path.display())]
    NotWritable {
        /// The sweep's results root.
        dir: PathBuf,
        /// What could not be created or written.
        path: PathBuf,
        /// Underlying error (in the message).
        error: std::io::Error,
    },
    /// A task list cannot be used by `--task`.
    #[error("{list}: {message}")]
    TaskList {
        /// The task list.
        list: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Complete runs made with another config, which a submission would clear.
    #[error(
        "{} complete runs were made with another config than the sweep's now (the sweep keeps them):\n{}\n\
         submit with --rerun-changed to rerun them, or write this sweep elsewhere with --out",
        .0.len(), .0.join("\n")
    )]
    Changed(Vec<String>),
}

/// Run a Slurm client command; its output, or why it could not run.
fn slurm(program: &'static str, args: &[&str]) -> Result<Output, SlurmError> {
    let out = Command::new(program).args(args).stdin(Stdio::null()).output();
    match out {
        Err(e) if e.kind() == ErrorKind::NotFound => {
            Err(SlurmError::NotInstalled { program, path: std::env::var("PATH").unwrap_or_default() })
        }
        Err(e) => Err(SlurmError::Failed {
            command: format!("{program} {}", args.join(" ")),
            status: "not started".into(),
            stderr: e.to_string(),
        }),
        Ok(o) => Ok(o),
    }
}

/// [`slurm`], failing unless the command succeeds; its stdout.
fn slurm_ok(program: &'static str, args: &[&str]) -> Result<String, SlurmError> {
    let o = slurm(program, args)?;
    if !o.status.success() {
        return Err(SlurmError::Failed {
            command: format!("{program} {}", args.join(" ")),
            status: o.status.to_string(),
            stderr: String::from_utf8_lossy(&o.stderr).trim().to_string(),
        });
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The cluster's `MaxArraySize` (an array's indices are 0 … MaxArraySize − 1).
pub fn max_array_size() -> Result<usize, SlurmError> {
    let text = slurm_ok("scontrol", &["show", "config"])?;
    let line = text.lines().find(|l| l.split_whitespace().next() == Some("MaxArraySize"));
    line.and_then(|l| l.split_once('=')).and_then(|(_, v)| v.trim().parse().ok()).ok_or(SlurmError::Output {
        command: "scontrol show config".into(),
        output: line.unwrap_or("(no MaxArraySize line)").to_string(),
        expected: "a line `MaxArraySize = N`",
    })
}

/// `n` tasks in arrays of at most `max`: (first task, task count) of each.
pub fn split_arrays(n: usize, max: usize) -> Vec<(usize, usize)> {
    let max = max.max(1);
    (0..n).step_by(max).map(|first| (first, max.min(n - first))).collect()
}

/// The part of a results root that every scenario shares: `out` up to its first `{scenario}`
/// component (`results/{scenario}/x` → `results`).
pub fn sweep_root(out: &Path) -> PathBuf {
    let mut root = PathBuf::new();
    for c in out.components() {
        if c.as_os_str().to_string_lossy().contains("{scenario}") {
            break;
        }
        root.push(c);
    }
    if root.as_os_str().is_empty() { PathBuf::from(".") } else { root }
}

/// Where a sweep's submissions go: `<root>/slurm/`.
pub fn slurm_dir(out: &Path) -> PathBuf {
    sweep_root(out).join("slurm")
}

/// Quote for a POSIX shell, when needed.
fn sh_quote(s: &str) -> String {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+%@".contains(&b)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// What a batch script runs.
#[derive(Debug, Clone)]
pub struct Script {
    /// The streamrl executable (on the shared filesystem).
    pub exe: PathBuf,
    /// The directory streamrl runs in (the sweep's paths are relative to it).
    pub cwd: PathBuf,
    /// The sweep file, as given.
    pub sweep: PathBuf,
    /// The results root, as given.
    pub out: PathBuf,
    /// The task list.
    pub tasks: PathBuf,
    /// Slurm's output files, with `%A` (array job id) and `%a` (task id).
    pub output: PathBuf,
    /// Job name.
    pub name: String,
    /// Pass `--rerun-changed` on.
    pub rerun_changed: bool,
    /// The settings.
    pub settings: SlurmSettings,
    /// Runs in the task list.
    pub runs: usize,
}

/// The batch script of a submission: `#SBATCH` options, then one run of the task list.
pub fn batch_script(s: &Script) -> String {
    let q = |p: &Path| sh_quote(&p.to_string_lossy());
    let mut t = String::new();
    let now = humantime::format_rfc3339_seconds(std::time::SystemTime::now());
    let _ = writeln!(t, "#!/bin/bash");
    let _ = writeln!(t, "# Written by `streamrl sweep {} --slurm` at {now}.", s.sweep.display());
    let _ = writeln!(t, "# One array task per line of {} ({} runs; task i is line i + 1),", s.tasks.display(), s.runs);
    let _ = writeln!(t, "# each run through the local sweep's code: complete runs are skipped, incomplete ones");
    let _ = writeln!(t, "# resume from their newest checkpoint. Submitted as `sbatch --array=0-N <this> FIRST`,");
    let _ = writeln!(t, "# FIRST being the task list index of the array's task 0 (see the .jobs file beside it).");
    let _ = writeln!(t, "#SBATCH --job-name={}", sh_quote(&s.name));
    let _ = writeln!(t, "#SBATCH --chdir={}", q(&s.cwd));
    let _ = writeln!(t, "#SBATCH --output={}", q(&s.output));
    // A requeued task writes on below its earlier attempts.
    let _ = writeln!(t, "#SBATCH --open-mode=append");
    let _ = writeln!(t, "#SBATCH --nodes=1");
    let _ = writeln!(t, "#SBATCH --ntasks=1");
    let _ = writeln!(t, "#SBATCH --cpus-per-task={}", s.settings.cpus_per_task.unwrap_or(DEFAULT_CPUS_PER_TASK));
    let _ = writeln!(t, "#SBATCH --requeue");
    let _ = writeln!(t, "#SBATCH --signal=B:USR1@{SIGNAL_LEAD_SECONDS}");
    if let Some(p) = &s.settings.partition {
        let _ = writeln!(t, "#SBATCH --partition={p}");
    }
    if let Some(time) = &s.settings.time {
        let _ = writeln!(t, "#SBATCH --time={time}");
    }
    for a in &s.settings.sbatch_args {
        let _ = writeln!(t, "#SBATCH {a}");
    }
    let mut cmd =
        format!("{} sweep {} --out {} --task-list {} --task \"$task\"", q(&s.exe), q(&s.sweep), q(&s.out), q(&s.tasks));
    if s.rerun_changed {
        cmd.push_str(" --rerun-changed");
    }
    let _ = write!(
        t,
        r#"
set -u
first=${{1:?the task list index of the first task of this array}}
task=$((first + SLURM_ARRAY_TASK_ID))
echo "streamrl slurm: task $task, job ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}, restart ${{SLURM_RESTART_COUNT:-0}}, on $(hostname), $(date -u +%FT%TZ)"

pid=
requeue=0
# Near the time limit Slurm sends USR1 to this shell alone (--signal above): streamrl stops cleanly
# (SIGTERM: a checkpoint at the current step), then the task requeues itself to resume from it.
trap 'requeue=1; [ -n "$pid" ] && kill -TERM "$pid"' USR1
# A cancel, requeue or preemption sends SIGTERM to this shell and to every process of the job (the
# run's processes leave the stopping to streamrl, so this too is a clean shutdown).
trap '[ -n "$pid" ] && kill -TERM "$pid" 2>/dev/null' TERM
{cmd} &
pid=$!
wait "$pid"; rc=$?
# A trapped signal ends `wait` early; wait on for streamrl's own exit status.
while [ "$rc" -gt 128 ] && kill -0 "$pid" 2>/dev/null; do wait "$pid"; rc=$?; done
if [ "$requeue" = 1 ] && [ "$rc" = {INTERRUPTED} ]; then
    echo "streamrl slurm: stopped before the time limit; requeueing ${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
    scontrol requeue "${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
fi
exit "$rc"
"#
    );
    t
}

/// How to submit a sweep.
#[derive(Debug, Clone, Default)]
pub struct SubmitOptions {
    /// The settings (file and command line together).
    pub settings: SlurmSettings,
    /// Rerun complete runs made with another config (`--rerun-changed`, passed on to the tasks).
    pub rerun_changed: bool,
    /// Print the batch script, submit nothing.
    pub dry_run: bool,
}

/// One `sbatch` of a submission.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SubmittedArray {
    /// Slurm's job id of the array.
    pub job_id: String,
    /// Task list index of its task 0.
    pub first: usize,
    /// Its tasks.
    pub count: usize,
}

/// Submit the sweep's runs that are not complete as job arrays (see the module docs); the arrays, none
/// when every run is complete or on a dry run.
pub fn submit(
    sweep_path: &Path,
    out: &Path,
    jobs: &[Job],
    opts: &SubmitOptions,
) -> anyhow::Result<Vec<SubmittedArray>> {
    let states: Vec<RunState> = jobs.iter().map(sweep::run_state).collect();
    let changed: Vec<String> = jobs
        .iter()
        .zip(&states)
        .filter(|(_, s)| matches!(s, RunState::Changed(_)))
        .map(|(j, s)| format!("  {}: {s}", j.dir.display()))
        .collect();
    if !changed.is_empty() && !opts.rerun_changed && !opts.dry_run {
        return Err(SlurmError::Changed(changed).into());
    }
    if !opts.dry_run {
        // The first thing a machine without Slurm lacks, named before anything is written.
        slurm_ok("sbatch", &["--version"])?;
    }
    let stem = sweep_path.file_stem().map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let dir = slurm_dir(out);
    // A run whose task of an earlier submission is still queued or running is left to it: a second
    // task would find it locked, or run it again.
    let earlier = submissions(&stem, &dir);
    let queued = match queue() {
        Ok(q) => q,
        Err(_) if earlier.is_empty() || opts.dry_run => BTreeMap::new(),
        Err(e) => return Err(e.into()),
    };
    let in_queue = |j: &Job| earlier.get(&j.dir).is_some_and(|s| queued.contains_key(&s.slurm_id));
    let complete = states.iter().filter(|s| **s == RunState::Complete).count();
    let pending: Vec<&Job> =
        jobs.iter().zip(&states).filter(|(j, s)| **s != RunState::Complete && !in_queue(j)).map(|(j, _)| j).collect();
    eprintln!(
        "streamrl sweep: {} runs, {complete} complete (skipped), {} queued or running (left to their tasks), {} to \
         submit",
        jobs.len(),
        jobs.len() - complete - pending.len(),
        pending.len()
    );
    if pending.is_empty() {
        return Ok(Vec::new());
    }
    // Fail here, not in every task: the starting checkpoints must exist.
    for j in &pending {
        crate::run_dir::check_pretrained(&j.cfg).with_context(|| j.source.display().to_string())?;
    }
    let max = match max_array_size() {
        Ok(m) => m,
        Err(SlurmError::NotInstalled { .. }) if opts.dry_run => {
            eprintln!("streamrl sweep: no scontrol here; assuming MaxArraySize {DEFAULT_MAX_ARRAY_SIZE}");
            DEFAULT_MAX_ARRAY_SIZE
        }
        Err(e) => return Err(e.into()),
    };
    let mut stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    while with_suffix(&dir.join(format!("{stem}-{stamp}")), "tasks").exists() {
        stamp += 1; // a second submission within the same second
    }
    let base = dir.join(format!("{stem}-{stamp}"));
    let cwd = std::env::current_dir().context("the current directory")?;
    let abs = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let script = Script {
        exe: std::env::current_exe().context("locating the streamrl executable")?,
        cwd: cwd.clone(),
        sweep: sweep_path.to_path_buf(),
        out: out.to_path_buf(),
        tasks: with_suffix(&base, "tasks"),
        output: abs(&dir.join(format!("{stem}-{stamp}-%A_%a.out"))),
        name: format!("streamrl-{stem}"),
        rerun_changed: opts.rerun_changed,
        settings: opts.settings.clone(),
        runs: pending.len(),
    };
    let text = batch_script(&script);
    let arrays = split_arrays(pending.len(), max);
    let list: String = pending.iter().map(|j| format!("{}\n", j.dir.display())).collect();
    let script_path = with_suffix(&base, "sh");
    if opts.dry_run {
        print!("{text}");
        eprintln!("streamrl sweep: dry run; would write {} and {}:", script_path.display(), script.tasks.display());
        for (i, j) in pending.iter().enumerate() {
            eprintln!("  task {i:>4}  {}", j.dir.display());
        }
        for (k, (first, count)) in arrays.iter().enumerate() {
            let after =
                if k > 0 && opts.settings.max_running.is_some() { " --dependency=afterany:<previous>" } else { "" };
            let array = array_arg(*count, opts.settings.max_running);
            eprintln!("  sbatch {array}{after} {} {first}", script_path.display());
        }
        return Ok(Vec::new());
    }
    let writable = |p: &Path, r: std::io::Result<()>| {
        r.map_err(|error| SlurmError::NotWritable { dir: out.to_path_buf(), path: p.to_path_buf(), error })
    };
    writable(&dir, std::fs::create_dir_all(&dir))?;
    for j in &pending {
        let root = j.dir.parent().and_then(Path::parent).unwrap_or(Path::new("."));
        writable(root, std::fs::create_dir_all(root))?;
    }
    writable(&script.tasks, std::fs::write(&script.tasks, list))?;
    writable(&script_path, std::fs::write(&script_path, &text))?;
    let mut submitted: Vec<SubmittedArray> = Vec::new();
    let mut record = format!("# Slurm job arrays of {}: job id, first task, tasks\n", script_path.display());
    for (first, count) in arrays {
        let mut args = vec!["--parsable".to_string(), array_arg(count, opts.settings.max_running)];
        // With a limit on running tasks, one array after the other keeps the limit overall.
        if let (Some(_), Some(prev)) = (opts.settings.max_running, submitted.last()) {
            args.push(format!("--dependency=afterany:{}", prev.job_id));
        }
        args.push(script_path.display().to_string());
        args.push(first.to_string());
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = slurm("sbatch", &refs)?;
        if !o.status.success() {
            return Err(SlurmError::Rejected {
                script: script_path.clone(),
                status: o.status.to_string(),
                stderr: String::from_utf8_lossy(&o.stderr).trim().to_string(),
            }
            .into());
        }
        // --parsable: "jobid" or "jobid;cluster".
        let stdout = String::from_utf8_lossy(&o.stdout).trim().to_string();
        let id = stdout.split(';').next().unwrap_or_default().to_string();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            return Err(SlurmError::Output {
                command: format!("sbatch {}", args.join(" ")),
                output: stdout,
                expected: "a job id",
            }
            .into());
        }
        let _ = writeln!(record, "{id} {first} {count}");
        // Written after every array, so that --status knows the ones submitted before a rejection.
        let jobs_path = with_suffix(&base, "jobs");
        writable(&jobs_path, std::fs::write(&jobs_path, &record))?;
        eprintln!("streamrl sweep: submitted tasks {first}..{} as Slurm job array {id}", first + count - 1);
        submitted.push(SubmittedArray { job_id: id, first, count });
    }
    eprintln!(
        "streamrl sweep: batch script {}; follow with `streamrl sweep {} --status`",
        script_path.display(),
        sweep_path.display()
    );
    Ok(submitted)
}

/// `base` + `.` + `suffix` (not [`Path::with_extension`]: a sweep's name may contain dots).
fn with_suffix(base: &Path, suffix: &str) -> PathBuf {
    let mut s = base.as_os_str().to_owned();
    s.push(".");
    s.push(suffix);
    s.into()
}

/// `--array=0-{count − 1}`, `%N` with a limit.
fn array_arg(count: usize, max_running: Option<u32>) -> String {
    let limit = max_running.map_or(String::new(), |n| format!("%{n}"));
    format!("--array=0-{}{limit}", count.saturating_sub(1))
}

/// The job of task `index` of a task list: the run its line names, among the sweep's runs now.
pub fn task_job<'a>(list: &Path, index: usize, jobs: &'a [Job]) -> Result<&'a Job, SlurmError> {
    let bad = |message: String| SlurmError::TaskList { list: list.to_path_buf(), message };
    let text = std::fs::read_to_string(list).map_err(|e| bad(format!("cannot read the task list: {e}")))?;
    let lines: Vec<&str> = text.lines().collect();
    let line = lines.get(index).ok_or_else(|| bad(format!("no task {index}: the list has {} tasks", lines.len())))?;
    jobs.iter().find(|j| j.dir == Path::new(line)).ok_or_else(|| {
        bad(format!(
            "task {index} is {line}, which the sweep file no longer plans (it was edited after the submission)"
        ))
    })
}

/// Where a submitted run stands in Slurm.
#[derive(Debug, Clone)]
struct Submitted {
    /// `<array job id>_<task id>`, as squeue names it.
    slurm_id: String,
    /// Slurm's output file of the task.
    output: PathBuf,
}

/// Every run a sweep's submissions named, the newest submission's entry for each.
fn submissions(stem: &str, dir: &Path) -> BTreeMap<PathBuf, Submitted> {
    let mut bases: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let name = p.file_name()?.to_str()?.strip_suffix(".jobs")?.to_string();
            let stamp = name.strip_prefix(stem)?.strip_prefix('-')?.parse().ok()?;
            Some((stamp, dir.join(name)))
        })
        .collect();
    bases.sort();
    let mut runs = BTreeMap::new();
    for (_, base) in bases {
        let (Ok(tasks), Ok(jobs)) =
            (std::fs::read_to_string(with_suffix(&base, "tasks")), std::fs::read_to_string(with_suffix(&base, "jobs")))
        else {
            continue;
        };
        let tasks: Vec<&str> = tasks.lines().collect();
        for line in jobs.lines().filter(|l| !l.starts_with('#')) {
            let f: Vec<&str> = line.split_whitespace().collect();
            let [id, first, count] = f[..] else { continue };
            let (Ok(first), Ok(count)) = (first.parse::<usize>(), count.parse::<usize>()) else { continue };
            for k in 0..count {
                let Some(run) = tasks.get(first + k) else { continue };
                let name = format!("{}-{id}_{k}.out", base.file_name().unwrap_or_default().to_string_lossy());
                runs.insert(
                    PathBuf::from(run),
                    Submitted { slurm_id: format!("{id}_{k}"), output: base.with_file_name(name) },
                );
            }
        }
    }
    runs
}

/// A task in `squeue`.
#[derive(Debug, Clone)]
struct Queued {
    state: String,
    reason: String,
}

/// This user's array tasks in the queue, by `<array job id>_<task id>`.
fn queue() -> Result<BTreeMap<String, Queued>, SlurmError> {
    let text = slurm_ok("squeue", &["--me", "--array", "--noheader", "--format=%F|%K|%T|%R"])?;
    let mut q = BTreeMap::new();
    for l in text.lines() {
        let f: Vec<&str> = l.trim().split('|').collect();
        if let [array, task, state, reason] = f[..] {
            q.insert(format!("{array}_{task}"), Queued { state: state.to_string(), reason: reason.to_string() });
        }
    }
    Ok(q)
}

/// The newest attempt of a run: the step it started from and when (the marker the supervisor writes
/// into each process's log, [`crate::supervisor`]).
fn attempt_start(run: &Path) -> Option<(u64, u64)> {
    let log = std::fs::read_to_string(run.join("logs/learner-proc.log")).ok()?;
    let marker = log.lines().rev().find(|l| l.starts_with("==== streamrl: attempt"))?;
    let step = marker.split("resuming at step ").nth(1).and_then(|r| r.split(',').next()?.parse().ok()).unwrap_or(0);
    let time = marker.split("unix time ").nth(1)?.split_whitespace().next()?.parse().ok()?;
    Some((step, time))
}

/// Step of the last evaluation in a run's `eval.csv` and when the file was written (unix seconds).
fn last_evaluation(run: &Path) -> Option<(u64, f64)> {
    let path = run.join("eval.csv");
    let text = std::fs::read_to_string(&path).ok()?;
    let step = text.lines().skip(1).filter(|l| !l.is_empty()).last()?.split(',').next()?.parse().ok()?;
    let written = std::fs::metadata(&path).ok()?.modified().ok()?;
    Some((step, written.duration_since(std::time::UNIX_EPOCH).ok()?.as_secs_f64()))
}

/// "at step N of T, R steps/s, eta E" of a running run, from its run directory (which the login node
/// sees: the processes' own progress counters are in the node's shared memory).
fn progress(job: &Job) -> String {
    if job.kind == JobKind::Evaluate {
        return "evaluating".into();
    }
    let total = job.stream_steps();
    let Some((step, written)) = last_evaluation(&job.dir) else { return format!("starting (of {total} steps)") };
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
    let rate = attempt_start(&job.dir)
        .filter(|&(from, t)| step > from && written > t as f64)
        .map(|(from, t)| (step - from) as f64 / (written - t as f64));
    match rate {
        Some(r) => {
            let eta = (total.saturating_sub(step) as f64 / r - (now - written)).max(0.0);
            format!("at step {step} of {total}, {r:.0} steps/s, eta {}", format_duration(eta))
        }
        None => format!("at step {step} of {total}, steps/s after its next evaluation"),
    }
}

/// The last `n` non-empty lines of a file, joined with " | ".
fn last_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

/// One line per run of the sweep: complete; running at step N with steps/s and ETA; pending (Slurm's
/// reason); failed with the last lines of its Slurm output; or not submitted. From the run directories,
/// the sweep's submissions in `<root>/slurm/` and `squeue`; a summary line first.
pub fn status(sweep_path: &Path, out: &Path, jobs: &[Job]) -> Vec<String> {
    let stem = sweep_path.file_stem().map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let submitted = submissions(&stem, &slurm_dir(out));
    let (queued, note) = match queue() {
        Ok(q) => (q, None),
        Err(e) => (BTreeMap::new(), Some(format!("(squeue not asked: {e})"))),
    };
    let width = jobs.iter().map(|j| j.label().len()).max().unwrap_or(0);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut lines = Vec::new();
    for job in jobs {
        let state = sweep::run_state(job);
        let sub = submitted.get(&job.dir);
        let q = sub.and_then(|s| queued.get(&s.slurm_id));
        let (kind, text) = match (&state, sub, q) {
            (RunState::Complete, ..) => ("complete", "complete".to_string()),
            (_, Some(s), Some(q)) if q.state == "RUNNING" || q.state == "COMPLETING" => {
                ("running", format!("running {} (slurm job {} on {})", progress(job), s.slurm_id, q.reason))
            }
            (_, Some(s), Some(q)) if q.state == "PENDING" => {
                let resumes = match sweep_resume_step(job) {
                    Some(k) => format!(", resumes from step {k}"),
                    None => String::new(),
                };
                ("pending", format!("pending {}{resumes} (slurm job {})", q.reason, s.slurm_id))
            }
            (_, Some(s), Some(q)) => {
                ("other", format!("{} {} (slurm job {})", q.state.to_lowercase(), q.reason, s.slurm_id))
            }
            (_, Some(s), None) => (
                "failed",
                format!(
                    "failed: {} (slurm job {}, no longer queued); {}: {}",
                    if state == RunState::Absent { "no run directory".to_string() } else { state.to_string() },
                    s.slurm_id,
                    s.output.display(),
                    last_lines(&s.output, 3)
                ),
            ),
            (RunState::Absent, None, _) => ("not submitted", "not submitted".to_string()),
            (_, None, _) => ("not submitted", format!("{state}, not submitted")),
        };
        *counts.entry(kind).or_default() += 1;
        lines.push(format!("{:<width$}  {text}", job.label()));
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let mut head = format!("{} runs: {}", jobs.len(), summary.join(", "));
    if let Some(n) = note {
        head = format!("{head} {n}");
    }
    lines.insert(0, head);
    lines
}

/// The step a queued run will resume from (its newest valid checkpoint).
fn sweep_resume_step(job: &Job) -> Option<u64> {
    common::resume::newest_valid(&job.dir).step
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_split_at_the_clusters_limit() {
        assert_eq!(split_arrays(4, 3), [(0, 3), (3, 1)]);
        assert_eq!(split_arrays(3, 3), [(0, 3)]);
        assert_eq!(split_arrays(2001, 1000), [(0, 1000), (1000, 1000), (2000, 1)]);
        assert!(split_arrays(0, 10).is_empty());
        assert_eq!(array_arg(3, Some(2)), "--array=0-2%2");
        assert_eq!(array_arg(1, None), "--array=0-0");
    }

    #[test]
    fn the_root_is_what_every_scenario_shares() {
        assert_eq!(sweep_root(Path::new("results/quadruped/{scenario}")), Path::new("results/quadruped"));
        assert_eq!(sweep_root(Path::new("results/{scenario}/x")), Path::new("results"));
        assert_eq!(sweep_root(Path::new("runs/t1")), Path::new("runs/t1"));
        assert_eq!(sweep_root(Path::new("{scenario}")), Path::new("."));
        assert_eq!(slurm_dir(Path::new("/abs/r")), Path::new("/abs/r/slurm"));
    }

    #[test]
    fn tasks_are_found_by_their_list_and_the_newest_submission_wins() {
        let dir = std::env::temp_dir().join(format!("streamrl-slurm-list-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // Two submissions of sweep "t.v2" (a dot in its name), the second resubmitting run b.
        std::fs::write(dir.join("t.v2-100.tasks"), "r/a/0\nr/b/0\nr/c/0\n").unwrap();
        std::fs::write(dir.join("t.v2-100.jobs"), "# header\n7 0 2\n8 2 1\n").unwrap();
        std::fs::write(dir.join("t.v2-200.tasks"), "r/b/0\n").unwrap();
        std::fs::write(dir.join("t.v2-200.jobs"), "9 0 1\n").unwrap();
        std::fs::write(dir.join("other-300.jobs"), "10 0 1\n").unwrap();
        let s = submissions("t.v2", &dir);
        let ids: Vec<(&str, &str)> = s.iter().map(|(k, v)| (k.to_str().unwrap(), v.slurm_id.as_str())).collect();
        assert_eq!(ids, [("r/a/0", "7_0"), ("r/b/0", "9_0"), ("r/c/0", "8_0")]);
        assert_eq!(s[Path::new("r/c/0")].output, dir.join("t.v2-100-8_0.out"));

        let text = "experiment = \"a\"\nsteps = 10\n[task]\nname = \"quadruped-reach\"\n[learner]\nmethod = \"obgd\"\n";
        let cfg = common::config::RunConfig::from_toml(text, Path::new("a.toml")).unwrap();
        let job = |d: &str| Job { kind: JobKind::Learn, source: "a.toml".into(), cfg: cfg.clone(), dir: d.into() };
        let jobs = [job("r/c/0"), job("r/a/0")];
        let list = dir.join("t.v2-100.tasks");
        assert_eq!(task_job(&list, 0, &jobs).unwrap().dir, Path::new("r/a/0"), "by the list, not the plan's order");
        let e = task_job(&list, 1, &jobs).unwrap_err().to_string();
        assert!(e.contains("task 1 is r/b/0") && e.contains("no longer plans"), "{e}");
        let e = task_job(&list, 3, &jobs).unwrap_err().to_string();
        assert!(e.contains("no task 3: the list has 3 tasks"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn time_limits_in_slurms_formats() {
        for (t, m) in [("90", 90), ("5:30", 6), ("2:00:00", 120), ("1-0", 1440), ("1-2:30", 1590), ("0-0:0:1", 1)] {
            assert_eq!(time_limit_minutes(t), Some(m), "{t}");
        }
        for t in ["", "1h", "1:2:3:4", "-5", "1-", "a-1", "1-2:3:4:5"] {
            assert_eq!(time_limit_minutes(t), None, "{t}");
        }
    }

    #[test]
    fn settings_are_checked_and_the_command_line_wins() {
        let s = SlurmSettings { cpus_per_task: Some(0), ..Default::default() };
        assert_eq!(s.check().unwrap_err().0, "slurm.cpus_per_task");
        let s = SlurmSettings { time: Some("2h".into()), ..Default::default() };
        assert!(s.check().unwrap_err().1.contains("\"2h\""));
        let s = SlurmSettings { sbatch_args: vec!["--mem=4G".into(), "mem".into()], ..Default::default() };
        assert_eq!(s.check().unwrap_err().0, "slurm.sbatch_args[1]");
        let s = SlurmSettings { sbatch_args: vec!["--array=1-3".into()], ..Default::default() };
        assert!(s.check().is_err());
        let file = SlurmSettings {
            partition: Some("cpu".into()),
            time: Some("1:00:00".into()),
            cpus_per_task: Some(3),
            max_running: None,
            sbatch_args: vec!["--mem=4G".into()],
        };
        assert_eq!(file.check(), Ok(()));
        let cli = SlurmSettings {
            time: Some("30".into()),
            max_running: Some(4),
            sbatch_args: vec!["--qos=low".into()],
            ..Default::default()
        };
        let both = file.overridden(&cli);
        assert_eq!(both.partition.as_deref(), Some("cpu"));
        assert_eq!(both.time.as_deref(), Some("30"));
        assert_eq!((both.cpus_per_task, both.max_running), (Some(3), Some(4)));
        assert_eq!(both.sbatch_args, ["--mem=4G", "--qos=low"]);
    }

    #[test]
    fn the_script_carries_the_settings_and_requeues_only_after_the_time_limit_signal() {
        let s = Script {
            exe: "/shared/bin/streamrl".into(),
            cwd: "/shared/work dir".into(),
            sweep: "configs/sweeps/t.toml".into(),
            out: "results/t".into(),
            tasks: "results/t/slurm/t-1.tasks".into(),
            output: "/shared/work dir/results/t/slurm/t-1-%A_%a.out".into(),
            name: "streamrl-t".into(),
            rerun_changed: true,
            settings: SlurmSettings {
                partition: Some("cpu".into()),
                time: Some("4:00:00".into()),
                cpus_per_task: None,
                max_running: Some(2),
                sbatch_args: vec!["--mem=4G".into()],
            },
            runs: 7,
        };
        let t = batch_script(&s);
        for want in [
            "#SBATCH --chdir='/shared/work dir'\n",
            "#SBATCH --output='/shared/work dir/results/t/slurm/t-1-%A_%a.out'\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --requeue\n",
            "#SBATCH --signal=B:USR1@120\n",
            "#SBATCH --partition=cpu\n#SBATCH --time=4:00:00\n#SBATCH --mem=4G\n",
            "/shared/bin/streamrl sweep configs/sweeps/t.toml --out results/t --task-list results/t/slurm/t-1.tasks \
             --task \"$task\" --rerun-changed &\n",
            "if [ \"$requeue\" = 1 ] && [ \"$rc\" = 130 ]; then",
        ] {
            assert!(t.contains(want), "no {want:?} in\n{t}");
        }
        // Every #SBATCH line comes before the first command (sbatch stops reading them there).
        let first_command = t.lines().position(|l| !l.is_empty() && !l.starts_with('#')).unwrap();
        assert!(t.lines().skip(first_command).all(|l| !l.starts_with("#SBATCH")), "{t}");
        assert_eq!(sh_quote("it's"), r"'it'\''s'");
    }
}
