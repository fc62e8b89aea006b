//! Submitting a sweep's incomplete runs as job arrays, and finding a task's run by its list.

use std::path::Path;

use super::status::{queue, submissions};
use super::*;
use crate::sweep::Job;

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

/// `--array=0-{count − 1}`, `%N` with a limit.
pub(super) fn array_arg(count: usize, max_running: Option<u32>) -> String {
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
