//! An external task's world processes: started before the others, and shaken hands with.

use super::*;

/// Process names of an external task's worlds (their logs are `logs/<name>.log`).
pub const TRAIN_WORLD: &str = "train-world";
/// See [`TRAIN_WORLD`].
pub const EVAL_WORLD: &str = "eval-world";

/// Start an external task's two world processes (`task.command`, once per role) and shake hands with
/// each: its protocol version, and its sizes against the learner's network (`task.obs_dim`,
/// `task.act_dim`; unset, the world's sizes are written into the run's `config.toml` for the
/// processes to read). A world that dies, or does not answer within the start-up allowance, is named.
pub(super) fn start_worlds(
    run: &RunDir,
    ns: &Namespace,
    stop: &std::sync::atomic::AtomicBool,
    open_log: &dyn Fn(&str) -> anyhow::Result<(PathBuf, std::fs::File)>,
    procs: &mut Vec<Proc>,
) -> anyhow::Result<()> {
    use common::config::WaitMode;
    use sim_proc::external::{ExternalWorld, STARTUP_TIMEOUT};
    let task = &run.cfg.task;
    let spin_us = match run.cfg.pipeline.wait {
        WaitMode::Block => 0,
        _ => run.cfg.pipeline.spin_us,
    };
    for (role, name) in [("train", TRAIN_WORLD), ("eval", EVAL_WORLD)] {
        let (log, file) = open_log(name)?;
        let stop_marker = ns.root_dir().join(format!("{name}.stopping"));
        let mut cmd = Command::new(&task.command[0]);
        cmd.args(&task.command[1..])
            .env("STREAMRL_WORLD", role)
            .env("STREAMRL_NAMESPACE", &ns.id)
            .env("STREAMRL_IOX_ROOT", ns.root_dir())
            .env("STREAMRL_SPIN_US", spin_us.to_string())
            .env("STREAMRL_SUPERVISOR", std::process::id().to_string())
            .env("STREAMRL_STOPPING", &stop_marker)
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .process_group(0);
        let child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                stop_all(procs, Duration::from_secs(3));
                return Err(e).with_context(|| format!("starting the {role} world: task.command {:?}", task.command));
            }
        };
        procs.push(Proc { process: None, name, child, log, exit: None, stop_marker: Some(stop_marker) });
    }
    let waiter = ipc::Waiter::new(WaitMode::Block, 0);
    let mut infos = Vec::new();
    for (k, role) in ["train", "eval"].into_iter().enumerate() {
        let i = procs.len() - 2 + k;
        let mut link = ExternalWorld::open(
            ns,
            role,
            waiter,
            std::sync::Arc::new(Default::default()),
            common::liveness::Activity::Starting,
        )?;
        let t0 = Instant::now();
        let mut hello_sent = false;
        let info = loop {
            if stop.load(Ordering::Relaxed) {
                stop_all(procs, Duration::from_secs(3));
                return Err(RunFailure::Interrupted.into());
            }
            if let Some(s) = procs[i].child.try_wait()? {
                procs[i].exit = Some(s);
                stop_all(procs, Duration::from_secs(3));
                let p = &procs[i];
                return Err(RunFailure::ChildDied {
                    name: p.name,
                    status: format!("{} before its handshake", describe(s)),
                    code: s.code(),
                    log: p.log.display().to_string(),
                    tail: tail(&p.log, 12),
                }
                .into());
            }
            if t0.elapsed() > STARTUP_TIMEOUT {
                stop_all(procs, Duration::from_secs(3));
                let p = &procs[i];
                bail!(
                    "{} did not answer its handshake within {STARTUP_TIMEOUT:?} (task.command {:?}). Last lines of {}:\n{}",
                    p.name,
                    task.command,
                    p.log.display(),
                    tail(&p.log, 12)
                );
            }
            if !hello_sent && link.subscribed() {
                link.send_hello()?;
                hello_sent = true;
            }
            if hello_sent
                && let Some(info) = link.try_info().inspect_err(|_| stop_all(procs, Duration::from_secs(3)))?
            {
                break info;
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        drop(link);
        infos.push(info);
    }
    let (train, eval) = (&infos[0], &infos[1]);
    if (train.obs_dim, train.act_dim) != (eval.obs_dim, eval.act_dim) {
        stop_all(procs, Duration::from_secs(3));
        bail!(
            "the train world ({}) has obs {}, act {}, but the eval world ({}) has obs {}, act {}",
            train.name(),
            train.obs_dim,
            train.act_dim,
            eval.name(),
            eval.obs_dim,
            eval.act_dim
        );
    }
    let world = (train.obs_dim as usize, train.act_dim as usize);
    let declared = (task.obs_dim.unwrap_or(world.0), task.act_dim.unwrap_or(world.1));
    if declared != world {
        stop_all(procs, Duration::from_secs(3));
        bail!(
            "the world {} has obs {}, act {}, but the learner's network takes obs {}, act {} (task.obs_dim, \
             task.act_dim of {})",
            train.name(),
            world.0,
            world.1,
            declared.0,
            declared.1,
            run.dir.join("config.toml").display()
        );
    }
    if (task.obs_dim, task.act_dim) != (Some(world.0), Some(world.1)) {
        let mut cfg = run.cfg.clone();
        (cfg.task.obs_dim, cfg.task.act_dim) = (Some(world.0), Some(world.1));
        let path = run.dir.join("config.toml");
        let text = format!(
            "# Resolved config of this run (every default filled in, the world's sizes from its handshake); streamrl wrote it.\n{}",
            cfg.to_toml()
        );
        common::records::write_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    tracing::info!("external world {}: obs {}, act {}", train.name(), world.0, world.1);
    Ok(())
}
