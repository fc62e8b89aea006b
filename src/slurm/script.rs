//! The batch script a submission runs (docs: this module's parent).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::*;

/// Quote for a POSIX shell, when needed.
pub(super) fn sh_quote(s: &str) -> String {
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
