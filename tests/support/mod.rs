//! Helpers shared by the end-to-end tests that spawn the real binaries.
#![allow(dead_code)] // each test file uses some of these

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

pub mod slurm;

/// The `streamrl` binary under test.
pub fn streamrl() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_streamrl"))
}

/// The separate executable of the process `name` (`src/bin/`; the supervisor runs `streamrl <name>`).
pub fn process_bin(name: &str) -> PathBuf {
    PathBuf::from(match name {
        "sim-proc" => env!("CARGO_BIN_EXE_sim-proc"),
        "learner-proc" => env!("CARGO_BIN_EXE_learner-proc"),
        "eval-proc" => env!("CARGO_BIN_EXE_eval-proc"),
        _ => panic!("no process {name}"),
    })
}

/// PIDs of the processes named `name` (`/proc/<pid>/comm`, what `ps` and `pgrep -x` show) whose command
/// line mentions `needle` (the supervisor passes `--run-dir <dir>`).
pub fn pids_named(name: &str, needle: &Path) -> Vec<i32> {
    let needle = needle.to_string_lossy().into_owned();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let (Ok(comm), Ok(cmd)) =
            (std::fs::read_to_string(e.path().join("comm")), std::fs::read(e.path().join("cmdline")))
        else {
            continue;
        };
        if comm.trim_end() == name && String::from_utf8_lossy(&cmd).replace('\0', " ").contains(&needle) {
            out.push(pid);
        }
    }
    out
}

/// The lines of an `eval.csv` without their trailing wall-time column (the deterministic part).
pub fn deterministic_columns(eval_csv: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(eval_csv).unwrap_or_else(|e| panic!("{}: {e}", eval_csv.display()));
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("streamrl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A short quadruped run's config, written to `dir/<name>.toml`: a broken leg from step 1500 and
/// evaluations of 3 episodes every 1000 steps; `learner` is the body of `[learner]`, `extra` more tables.
pub fn broken_leg_config(dir: &Path, name: &str, seed: u64, steps: u64, learner: &str, extra: &str) -> PathBuf {
    let text = format!(
        r#"
experiment = "{name}"
seed = {seed}
steps = {steps}

[task]
name = "quadruped-reach"

[scenario]
preset = "broken-leg"
start = 1500

[learner]
{learner}

[eval]
every = 1000
episodes = 3

{extra}
"#
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// Start `streamrl run <cfg> --out <out> --quiet` (stdout and stderr piped, for the test to read).
pub fn spawn_run(cfg: &Path, out: &Path) -> Child {
    Command::new(streamrl())
        .args(["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}
