//! learner-proc: consumes every transition for an immediate Stream-AC update and answers with the next
//! action; publishes actor snapshots for eval-proc on schedule (ARCHITECTURE.md). A thin loop over
//! [`learner_proc::stream::LearnerStream`].

use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use common::config::RunConfig;
use common::ipc::{self, LearnerPorts, Qos};
use common::process::{ProcArgs, init_logging};
use common::records::{Latency, StreamTiming};
use common::wire::{Action, PROTOCOL_VERSION, Status, snapshot_len};
use learner_proc::stream::{LearnerStream, StreamError};

fn main() -> ExitCode {
    init_logging();
    match run(ProcArgs::parse()) {
        Ok(code) => code,
        Err(e) => {
            tracing::error!("learner-proc: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: ProcArgs) -> anyhow::Result<ExitCode> {
    ipc::die_with_parent();
    let stop = ipc::termination_flag();
    let cfg = RunConfig::load(&args.config_path())?;
    let (obs_dim, act_dim) = cfg.task.name.dims();
    let mut stream = LearnerStream::new(&cfg, obs_dim, act_dim)?;
    if let Some(v) = args.protocol_version {
        stream.set_protocol_version(v);
    }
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
    let mut outstanding = 0usize;
    let mut last_status = Instant::now();
    // Publish a due snapshot, waiting for eval-proc if its queue is full (never dropping one).
    let publish = |stream: &mut LearnerStream, outstanding: &mut usize, latency: &mut Latency| -> anyhow::Result<()> {
        while let Some(r) = ports.reports.try_receive()? {
            r.validate()?;
            *outstanding = outstanding.saturating_sub(1);
        }
        let Some(header) = stream.snapshot_due() else { return Ok(()) };
        if *outstanding >= cfg.eval.queue {
            let t0 = Instant::now();
            let waiter = ipc::Waiter::new(common::config::WaitMode::Block, 0);
            while *outstanding >= cfg.eval.queue {
                let r = ports.reports.receive_wait(&waiter, &stop, None)?;
                r.validate()?;
                *outstanding -= 1;
            }
            latency.record("eval_backpressure", t0.elapsed());
            tracing::warn!("learner-proc: eval queue full at step {}, waited {:?}", header.step, t0.elapsed());
        }
        ports.snapshots.send(header, stream.snapshot_payload())?;
        *outstanding += 1;
        Ok(())
    };
    publish(&mut stream, &mut outstanding, &mut latency)?;
    let mut started: Option<Instant> = None;
    loop {
        let t0 = Instant::now();
        let step = match ports.steps.receive_wait(&waiter, &stop, None) {
            Ok(s) => s,
            Err(ipc::IpcError::Interrupted) => return interrupted(&args, &mut stream, &latency),
            Err(e) => return Err(e.into()),
        };
        let t1 = Instant::now();
        started.get_or_insert(t1);
        latency.record("wait_step", t1 - t0);
        let mut handled = None;
        ports
            .actions
            .try_send_with(Action::empty(), |m| -> Result<bool, StreamError> {
                handled = Some(stream.on_step(&step, m)?);
                Ok(true)
            })
            .with_context(|| format!("at update {}", stream.step_count()))?;
        drop(step);
        stream.finish_step()?;
        let handled = handled.expect("on_step ran");
        latency.record(if handled.transition { "step_update" } else { "step_reset" }, t1.elapsed());
        publish(&mut stream, &mut outstanding, &mut latency)?;
        if handled.stop || last_status.elapsed() > Duration::from_millis(200) {
            last_status = Instant::now();
            let done = handled.stop as u32;
            let s = Status {
                protocol: PROTOCOL_VERSION,
                phase: stream.phase() as u32,
                step: stream.step_count(),
                episodes: stream.episodes,
                last_return: stream.last_return as f32,
                done,
            };
            ports.status.send_with(s, |_| {})?;
        }
        if handled.stop {
            break;
        }
        if stop.load(Ordering::Relaxed) {
            return interrupted(&args, &mut stream, &latency);
        }
    }
    let seconds = started.map_or(0.0, |t| t.elapsed().as_secs_f64());
    StreamTiming { steps: stream.step_count(), seconds }.write(&args.run_dir)?;
    let path = args.run_dir.join("final.safetensors");
    stream.learner().save(&path).with_context(|| format!("saving {}", path.display()))?;
    latency.write(&args.run_dir, "learner")?;
    tracing::info!("learner-proc: done after {} updates; weights in {}", stream.step_count(), path.display());
    Ok(ExitCode::SUCCESS)
}

/// Clean shutdown on SIGTERM/SIGINT: keep what was learned so far, then exit 130.
fn interrupted(args: &ProcArgs, stream: &mut LearnerStream, latency: &Latency) -> anyhow::Result<ExitCode> {
    let path = args.run_dir.join("interrupted.safetensors");
    stream.learner().save(&path)?;
    latency.write(&args.run_dir, "learner")?;
    tracing::warn!("learner-proc: interrupted at update {}; weights in {}", stream.step_count(), path.display());
    Ok(ExitCode::from(130))
}
