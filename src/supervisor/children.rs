//! The run's child processes: how each is started (of this build), signalled and stopped.

use super::*;

/// How the supervisor starts a process: its own executable with the process's subcommand, or a
/// separate executable of the same build.
#[derive(Debug, Clone)]
pub enum Launcher {
    /// `<exe> sim-proc …`: this very executable, so always of this build.
    Subcommand(PathBuf),
    /// `<dir>/sim-proc …`: separate executables, checked to be of this build.
    Executables(PathBuf),
}

impl Launcher {
    /// The launcher for `opts`, checked: a separate executable must exist and report this build's id.
    pub fn new(opts: &Options) -> anyhow::Result<Launcher> {
        let exe = std::env::current_exe().context("locating the streamrl executable")?;
        let Some(dir) = &opts.bin_dir else {
            if !crate::process::is_host() {
                bail!("{} cannot start the process subcommands (only streamrl can); pass a bin_dir", exe.display());
            }
            return Ok(Launcher::Subcommand(exe));
        };
        for p in Process::START_ORDER {
            let path = dir.join(p.name());
            if !path.exists() {
                bail!("process binary {} not found (build it: cargo build --release --bins)", path.display());
            }
            let out = Command::new(&path)
                .arg(BUILD_ID_FLAG)
                .stdin(Stdio::null())
                .output()
                .with_context(|| format!("asking {} for its build id", path.display()))?;
            let id = String::from_utf8_lossy(&out.stdout).trim().to_string();
            if !out.status.success() || id != BUILD_ID {
                bail!(
                    "process binary {} is of another build than {} (build id {} against {BUILD_ID}); rebuild both \
                     from one tree (cargo build --release --bins), or leave out --bin-dir to run streamrl's own",
                    path.display(),
                    exe.display(),
                    if id.is_empty() { "none".to_string() } else { id },
                );
            }
        }
        Ok(Launcher::Executables(dir.clone()))
    }

    /// A command that starts `p` (its arguments follow).
    pub fn command(&self, p: Process) -> Command {
        match self {
            Launcher::Subcommand(exe) => {
                let mut c = Command::new(exe);
                c.arg(p.name());
                c
            }
            Launcher::Executables(dir) => Command::new(dir.join(p.name())),
        }
    }
}

pub(super) struct Proc {
    /// `None`: an external world (it has no liveness slot; its caller's shows when it hangs).
    pub(super) process: Option<Process>,
    pub(super) name: &'static str,
    pub(super) child: Child,
    pub(super) log: PathBuf,
    pub(super) exit: Option<ExitStatus>,
    /// An external world's stop marker: written before the supervisor signals the world ([`stop_all`]).
    pub(super) stop_marker: Option<PathBuf>,
}

pub(super) fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(9)) => "killed by signal 9 (SIGKILL)".to_string(),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".to_string(),
    }
}

pub(super) fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

pub(super) fn signal(p: &Proc, sig: i32) {
    // SAFETY: kill(2) on a pid we spawned and have not reaped yet.
    unsafe {
        libc::kill(p.child.id() as i32, sig);
    }
}

/// Stop every live child: SIGTERM, then SIGKILL after `grace`; reap them all.
pub(super) fn stop_all(procs: &mut [Proc], grace: Duration) {
    // A Python world's signal handler cannot see who sent a signal: the supervisor's own stop is
    // announced by a marker first, and any other SIGTERM is passed on to the supervisor
    // (docs/protocol.md, "Stopping an external world").
    let markers: Vec<PathBuf> =
        procs.iter().filter(|p| p.exit.is_none()).filter_map(|p| p.stop_marker.clone()).collect();
    for m in &markers {
        let _ = std::fs::write(m, b"");
    }
    for p in procs.iter().filter(|p| p.exit.is_none()) {
        signal(p, libc::SIGTERM);
    }
    reap(procs, grace);
    for m in &markers {
        let _ = std::fs::remove_file(m);
    }
}

/// Wait up to `grace` for every live child to exit, then kill the rest; reap them all.
fn reap(procs: &mut [Proc], grace: Duration) {
    let t0 = Instant::now();
    loop {
        let mut alive = false;
        for p in procs.iter_mut().filter(|p| p.exit.is_none()) {
            match p.child.try_wait() {
                Ok(Some(s)) => p.exit = Some(s),
                _ => alive = true,
            }
        }
        if !alive {
            return;
        }
        if t0.elapsed() > grace {
            for p in procs.iter_mut().filter(|p| p.exit.is_none()) {
                let _ = p.child.kill();
                p.exit = p.child.wait().ok();
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Clean shutdown: the learner first, so it can checkpoint the current step (it makes sim-proc save its
/// state and stop), then the others.
pub(super) fn shut_down(procs: &mut [Proc]) {
    if let Some(i) = procs.iter().position(|p| p.name == "learner-proc" && p.exit.is_none()) {
        stop_all(&mut procs[i..i + 1], Duration::from_secs(10));
    }
    stop_all(procs, Duration::from_secs(5));
}
