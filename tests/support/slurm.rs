//! A one-host Slurm cluster for the tests, from Debian's packages (`apt-get install slurm-wlm munge`):
//! munged with its own key and socket, slurmctld and slurmd with a generated `slurm.conf` (no systemd,
//! no cgroups: `proctrack/linuxproc`, `task/none`), all state, spool and logs in a private directory,
//! on ports of their own. Clients find it through `SLURM_CONF` ([`Cluster::command`]). Dropping it
//! cancels its jobs and stops the daemons. README "Running on a cluster" has the same recipe by hand.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A running one-host cluster.
pub struct Cluster {
    /// Its private directory (config, key, state, spool, logs).
    pub dir: PathBuf,
    /// Its `slurm.conf`.
    pub conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

/// The programs the cluster needs, and where each is, or a panic that says what to install.
fn find(program: &str) -> PathBuf {
    let path = std::env::var("PATH").unwrap_or_default();
    // munged, slurmctld and slurmd are in /usr/sbin, which a non-login PATH may lack.
    for d in path.split(':').chain(["/usr/sbin", "/sbin"]) {
        let p = Path::new(d).join(program);
        if p.is_file() {
            return p;
        }
    }
    panic!(
        "`{program}` not found (PATH={path}): the Slurm tests need a real Slurm; install it with \
         `apt-get install slurm-wlm munge` (.ci/run does)"
    );
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

impl Cluster {
    /// Start munged, slurmctld and slurmd in `dir` (created) with `extra` appended to slurm.conf, and
    /// wait until the node is idle.
    pub fn start(dir: &Path, extra: &str) -> Cluster {
        let (munged, mungekey, slurmctld, slurmd) =
            (find("munged"), find("mungekey"), find("slurmctld"), find("slurmd"));
        for client in ["sbatch", "squeue", "scontrol", "scancel", "sinfo"] {
            find(client);
        }
        let _ = std::fs::remove_dir_all(dir);
        for d in ["munge", "state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        // munged refuses a key or socket directory that others can read.
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir.join("munge"), std::fs::Permissions::from_mode(0o700)).unwrap();
        let key = dir.join("munge/munge.key");
        let out = Command::new(&mungekey).arg("--create").arg(format!("--keyfile={}", key.display())).output().unwrap();
        assert!(out.status.success(), "mungekey: {}", String::from_utf8_lossy(&out.stderr));
        let socket = dir.join("munge/socket");
        let mut cluster = Cluster { dir: dir.to_path_buf(), conf: dir.join("slurm.conf"), daemons: Vec::new() };
        let d = |f: &str| dir.join(f).display().to_string();
        let daemon_log = |name: &str| std::fs::File::create(dir.join("log").join(format!("{name}.out"))).unwrap();
        let child = Command::new(&munged)
            .args(["--foreground", "--force"])
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--pid-file={}", d("munge/munged.pid")))
            .arg(format!("--log-file={}", d("log/munged.log")))
            .arg(format!("--seed-file={}", d("munge/seed")))
            .stdin(Stdio::null())
            .stdout(daemon_log("munged"))
            .stderr(daemon_log("munged"))
            .spawn()
            .unwrap();
        cluster.daemons.push(("munged", child));
        cluster.wait_for("munged's socket", |_| socket.exists());

        // The node as slurmd sees it (its first line: NodeName=… CPUs=… RealMemory=…).
        let out = Command::new(&slurmd).arg("-C").output().unwrap();
        let node = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or_default().to_string();
        assert!(node.starts_with("NodeName="), "slurmd -C printed {node:?}");
        let host = node["NodeName=".len()..].split_whitespace().next().unwrap().to_string();
        let user =
            String::from_utf8(Command::new("id").arg("-un").output().unwrap().stdout).unwrap().trim().to_string();
        let conf = format!(
            "# A one-host cluster for streamrl's tests (tests/support/slurm.rs).\n\
             ClusterName=streamrl-test\n\
             SlurmctldHost={host}(127.0.0.1)\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={d_port}\n\
             SlurmUser={user}\n\
             SlurmdUser={user}\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             StateSaveLocation={state}\n\
             SlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={ctld_pid}\n\
             SlurmdPidFile={d_pid}\n\
             SlurmctldLogFile={ctld_log}\n\
             SlurmdLogFile={d_log}\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             SchedulerType=sched/backfill\n\
             SchedulerParameters=sched_interval=1\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             MpiDefault=none\n\
             ReturnToService=2\n\
             {node} NodeAddr=127.0.0.1 State=UNKNOWN\n\
             PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n\
             {extra}\n",
            ctld_port = free_port(),
            d_port = free_port(),
            socket = socket.display(),
            state = d("state"),
            spool = d("spool"),
            ctld_pid = d("slurmctld.pid"),
            d_pid = d("slurmd.pid"),
            ctld_log = d("log/slurmctld.log"),
            d_log = d("log/slurmd.log"),
        );
        std::fs::write(&cluster.conf, conf).unwrap();
        for (name, program) in [("slurmctld", &slurmctld), ("slurmd", &slurmd)] {
            let child = Command::new(program)
                .arg("-D")
                .env("SLURM_CONF", &cluster.conf)
                .stdin(Stdio::null())
                .stdout(daemon_log(name))
                .stderr(daemon_log(name))
                .spawn()
                .unwrap();
            cluster.daemons.push((name, child));
        }
        cluster.wait_for("the node to be idle", |c| {
            c.command("sinfo")
                .args(["--noheader", "--format=%T"])
                .output()
                .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
        });
        cluster
    }

    /// Poll `ready` every 100 ms for up to 60 s; panics with the daemons' logs if it never holds, or
    /// if a daemon exits meanwhile.
    fn wait_for(&mut self, what: &str, mut ready: impl FnMut(&Cluster) -> bool) {
        let t0 = Instant::now();
        while !ready(self) {
            let exited = self.daemons.iter_mut().find_map(|(name, c)| Some((*name, c.try_wait().ok()??)));
            if let Some((name, s)) = exited {
                panic!("{name} exited ({s}) while waiting for {what}:\n{}", self.logs());
            }
            assert!(t0.elapsed() < Duration::from_secs(60), "no {what} after 60 s:\n{}", self.logs());
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// The last lines of every daemon's log, for failure messages.
    pub fn logs(&self) -> String {
        let mut s = String::new();
        for f in ["munged.out", "munged.log", "slurmctld.out", "slurmctld.log", "slurmd.out", "slurmd.log"] {
            s.push_str(&format!("--- {f}\n{}\n", tail(&self.dir.join("log").join(f))));
        }
        s
    }

    /// A client command of this cluster (`SLURM_CONF` set).
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf).stdin(Stdio::null());
        c
    }

    /// Run a client command; its stdout, or a panic with its stderr.
    pub fn run(&self, program: &str, args: &[&str]) -> String {
        let out: Output = self.command(program).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{program} {args:?} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first, so that no run outlives the test; then the daemons, by the pids started here.
        let _ = self.command("scancel").arg(format!("--user={}", whoami())).output();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(40) {
            let out = self.command("squeue").args(["--noheader", "--format=%i"]).output();
            if out.is_err() || out.is_ok_and(|o| o.stdout.is_empty()) {
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        for (_, child) in self.daemons.iter_mut().rev() {
            // SAFETY: kill(2) on a child of this process that has not been reaped.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let t0 = Instant::now();
            while child.try_wait().ok().flatten().is_none() {
                if t0.elapsed() > Duration::from_secs(10) {
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn whoami() -> String {
    String::from_utf8(Command::new("id").arg("-un").output().unwrap().stdout).unwrap().trim().to_string()
}
