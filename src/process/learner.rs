//! learner-proc: consumes every transition for an immediate Stream-AC update and answers with the next
//! action; publishes actor snapshots for eval-proc on schedule (docs/architecture.md). A thin loop over
//! [`learner_proc::responder::Responder`].

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use common::config::RunConfig;
use common::ipc::{self, LearnerPorts, Qos};
use common::liveness::{self, Activity};
use common::process::{EXIT_INTERRUPTED, ProcArgs};
use common::records::{Latency, StreamTiming};
use common::resume::{self, Part};
use common::wire::{Action, PROTOCOL_VERSION, Status, snapshot_len};
use learner_proc::responder::{LearnerCheckpoint, Responder, StreamError};

/// The process's main loop; its exit code.
pub fn run(args: ProcArgs) -> anyhow::Result<ExitCode> {
    ipc::die_with_parent();
    let stop = args.termination_flag();
    let cfg = RunConfig::load(&args.config_path())?;
    let (obs_dim, act_dim) = cfg.task.dims();
    let mut stream = Responder::new(&cfg, obs_dim, act_dim)?;
    // The world steps while we wait for it: finish each update and start the next in that time.
    stream.set_use_world_time(true);
    if let Some(v) = args.protocol_version {
        stream.set_protocol_version(v);
    }
    if let Some(k) = args.resume_step {
        let c: LearnerCheckpoint = resume::read_part(&args.run_dir, k, Part::Learner)?;
        stream.restore(c).with_context(|| format!("resuming from the checkpoint at step {k}"))?;
        tracing::info!(
            "learner-proc: resumed at update {k}; {} snapshots to evaluate again",
            stream.unevaluated().len()
        );
    }
    // Fault injection for the divergence-guard tests: a NaN weight after this update.
    let poison_at: Option<u64> = std::env::var("STREAMRL_INJECT_NAN_AT").ok().and_then(|v| v.parse().ok());
    let arch = stream.arch();
    let waiter = args.waiter(&cfg);
    let node = args.namespace().node("learner-proc")?;
    let qos = Qos {
        snapshot_len: snapshot_len(arch.actor_param_count(), arch.obs_dim, cfg.learner.normalize_obs),
        snapshot_queue: cfg.eval.queue,
    };
    let ports = LearnerPorts::open(&node, &qos, args.notify(&cfg))?;
    let peer_timeout = Duration::from_secs(60);
    ports.actions.wait_for_subscribers(1, peer_timeout, "sim-proc to subscribe to actions", &stop)?;
    if stream.snapshots_total() > 0 {
        ports.snapshots.wait_for_subscribers(1, peer_timeout, "eval-proc to subscribe to snapshots", &stop)?;
    }
    tracing::info!(
        "learner-proc: {} on {} ({} actor / {} critic parameters), {} steps{}",
        cfg.learner.method.name(),
        cfg.task.name.name(),
        arch.actor_param_count(),
        arch.critic_param_count(),
        cfg.steps,
        if cfg.pipeline.overlap { ", overlapped" } else { "" }
    );

    let mut latency = Latency::new();
    let mut last_status = Instant::now();
    // Publish a due snapshot, waiting for eval-proc if its queue is full (never dropping one).
    let publish = |stream: &mut Responder, latency: &mut Latency| -> anyhow::Result<()> {
        while let Some(r) = ports.reports.try_receive()? {
            r.validate()?;
            stream.evaluated(r.index)?;
        }
        let Some(header) = stream.snapshot_due() else { return Ok(()) };
        if stream.unevaluated().len() >= cfg.eval.queue {
            let t0 = Instant::now();
            let waiter = ipc::Waiter::new(common::config::WaitMode::Block, 0);
            while stream.unevaluated().len() >= cfg.eval.queue {
                let r = ports.reports.receive_wait(&waiter, &stop, None)?;
                r.validate()?;
                stream.evaluated(r.index)?;
            }
            latency.record("eval_backpressure", t0.elapsed());
            tracing::warn!("learner-proc: eval queue full at step {}, waited {:?}", header.step, t0.elapsed());
        }
        ports.snapshots.send(header, stream.snapshot_payload()?)?;
        stream.published(&header);
        Ok(())
    };
    if args.resume_step.is_some() {
        // Eval progress first (snapshots eval-proc had not reported), then the answer the world awaits.
        for (h, payload) in stream.unevaluated() {
            ports.snapshots.send(h, payload)?;
        }
        ports.actions.try_send_with(Action::empty(), |m| -> Result<bool, StreamError> {
            stream.write_answer(m);
            Ok(true)
        })?;
    } else {
        publish(&mut stream, &mut latency)?;
    }
    // Step handling times since the last status (its latency percentiles).
    let mut window: Vec<f32> = Vec::with_capacity(4096);
    let never = AtomicBool::new(false);
    let mut shutting_down = false;
    let mut started: Option<Instant> = None;
    loop {
        let t0 = Instant::now();
        liveness::doing(Activity::WaitingForStep, stream.step_count());
        let step = if shutting_down {
            // Clean shutdown: the world is stepping on our last answer; its step is the checkpoint's. It
            // comes within a sim step unless the world is gone too (a failed run), so wait briefly.
            match ports.steps.receive_wait(&waiter, &never, Some(Duration::from_millis(500))) {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!("learner-proc: no step to checkpoint at after the shutdown request ({e})");
                    return interrupted(&args, &mut stream, &latency);
                }
            }
        } else {
            match ports.steps.receive_wait(&waiter, &stop, None) {
                Ok(s) => s,
                Err(ipc::IpcError::Interrupted) => {
                    shutting_down = true;
                    continue;
                }
                Err(e) => return Err(e.into()),
            }
        };
        let t1 = Instant::now();
        liveness::doing(Activity::Updating, stream.step_count());
        started.get_or_insert(t1);
        latency.record("wait_step", t1 - t0);
        let mut handled = None;
        ports
            .actions
            .try_send_with(Action::empty(), |m| -> Result<bool, StreamError> {
                let h = stream.on_step(&step, m)?;
                if shutting_down && !h.stop {
                    stream.withhold_answer(m);
                }
                handled = Some(h);
                Ok(true)
            })
            .with_context(|| format!("at update {}", stream.step_count()))?;
        drop(step);
        stream.finish_step()?;
        if poison_at == Some(stream.step_count()) {
            tracing::warn!(
                "learner-proc: STREAMRL_INJECT_NAN_AT: a critic weight is NaN from update {}",
                stream.step_count()
            );
            stream.learner().poison_for_testing();
        }
        let handled = handled.expect("on_step ran");
        latency.record(if handled.transition { "step_update" } else { "step_reset" }, t1.elapsed());
        window.push(t1.elapsed().as_secs_f32() * 1e6);
        publish(&mut stream, &mut latency)?;
        if shutting_down && !handled.stop {
            let path = stream.save_checkpoint(&args.run_dir)?;
            tracing::warn!(
                "learner-proc: clean shutdown at update {}; state in {}",
                stream.step_count(),
                path.display()
            );
            return interrupted(&args, &mut stream, &latency);
        }
        if stream.checkpoint_due() {
            let t = Instant::now();
            stream.save_checkpoint(&args.run_dir)?;
            latency.record("checkpoint", t.elapsed());
        }
        if handled.stop || last_status.elapsed() > Duration::from_millis(200) {
            last_status = Instant::now();
            let done = handled.stop as u32;
            window.sort_unstable_by(f32::total_cmp);
            let quantile = |q: f64| window.get(((window.len() as f64 - 1.0) * q).round() as usize).copied();
            let s = Status {
                protocol: PROTOCOL_VERSION,
                phase: stream.phase() as u32,
                step: stream.step_count(),
                episodes: stream.episodes,
                last_return: stream.last_return as f32,
                done,
                step_p50_us: quantile(0.5).unwrap_or(0.0),
                step_p99_us: quantile(0.99).unwrap_or(0.0),
            };
            window.clear();
            ports.status.send_with(s, |_| {})?;
        }
        if handled.stop {
            break;
        }
        if stop.load(Ordering::Relaxed) {
            shutting_down = true;
        }
        if !shutting_down {
            // The world is stepping now: start the next update in its shadow.
            let t = Instant::now();
            stream.prepare_next();
            latency.record("prepare", t.elapsed());
        }
    }
    let seconds = started.map_or(0.0, |t| t.elapsed().as_secs_f64());
    StreamTiming { steps: stream.step_count(), seconds, resumed_from: args.resume_step.unwrap_or(0) }
        .write(&args.run_dir)?;
    let path = args.run_dir.join("final.safetensors");
    stream.learner().save(&path).with_context(|| format!("saving {}", path.display()))?;
    latency.write(&args.run_dir, "learner")?;
    tracing::info!("learner-proc: done after {} updates; weights in {}", stream.step_count(), path.display());
    Ok(ExitCode::SUCCESS)
}

/// Shutdown on SIGTERM/SIGINT: keep what was learned so far, then exit 130.
fn interrupted(args: &ProcArgs, stream: &mut Responder, latency: &Latency) -> anyhow::Result<ExitCode> {
    let path = args.run_dir.join("interrupted.safetensors");
    stream.learner().save(&path)?;
    latency.write(&args.run_dir, "learner")?;
    tracing::warn!("learner-proc: interrupted at update {}; weights in {}", stream.step_count(), path.display());
    Ok(ExitCode::from(EXIT_INTERRUPTED))
}
