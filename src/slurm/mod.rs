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

use crate::sweep::{self, JobKind, RunState, format_duration};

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

/// `base` + `.` + `suffix` (not [`Path::with_extension`]: a sweep's name may contain dots).
fn with_suffix(base: &Path, suffix: &str) -> PathBuf {
    let mut s = base.as_os_str().to_owned();
    s.push(".");
    s.push(suffix);
    s.into()
}

mod script;
mod status;
mod submit;

pub use script::{Script, batch_script};
pub use status::status;
pub use submit::{SubmitOptions, SubmittedArray, submit, task_job};

#[cfg(test)]
mod tests {
    use super::script::*;
    use super::status::*;
    use super::submit::*;
    use super::*;
    use crate::sweep::Job;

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
