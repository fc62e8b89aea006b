//! sim-proc: the training world. Publishes every transition as a `Step` into shared memory and applies
//! the learner's `Action` (docs/protocol.md). A thin loop over [`sim_proc::stream::TrainingWorld`].

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use common::config::{RunConfig, TaskName};
use common::ipc::{self, STREAM_BUFFER, names};
use common::liveness::{self, Activity};
use common::process::{EXIT_INTERRUPTED, ProcArgs};
use common::records::EpisodesCsv;
use common::resume;
use common::wire::{Action, Step};
use sim_proc::external::{self, ExternalWorld};
use sim_proc::stream::{Advance, SimCheckpoint, TrainingWorld};

/// The process's main loop; its exit code.
pub fn run(args: ProcArgs) -> anyhow::Result<ExitCode> {
    ipc::die_with_parent();
    let stop = args.termination_flag();
    let cfg = RunConfig::load(&args.config_path())?;
    let episodes_path = args.run_dir.join("episodes.csv");
    let episodes = match args.resume_step {
        Some(_) => EpisodesCsv::append_to(&episodes_path)?,
        None => EpisodesCsv::create(&episodes_path)?,
    };
    let waiter = args.waiter(&cfg);
    let mut world = if cfg.task.name == TaskName::External {
        let link = ExternalWorld::connect(
            &args.namespace(),
            "train",
            waiter,
            stop.clone(),
            external::STARTUP_TIMEOUT,
            Activity::Stepping,
        )?;
        external::check_dims(&cfg.task, "train", link.info())?;
        tracing::info!("sim-proc: connected to the external world {}", link.info().name());
        TrainingWorld::with_env(&cfg, sim_proc::Env::external(link, &cfg.scenario)?, Some(episodes))?
    } else {
        TrainingWorld::new(&cfg, Some(episodes))?
    };
    if let Some(k) = args.resume_step {
        let c: SimCheckpoint = resume::read_part(&args.run_dir, k, resume::Part::Sim)?;
        world.restore(&c).with_context(|| format!("resuming from the checkpoint at step {k}"))?;
        tracing::info!("sim-proc: resumed at step {k} (seq {})", c.seq);
    }
    if let Some(v) = args.protocol_version {
        world.set_protocol_version(v);
    }
    let node = args.namespace().node("sim-proc")?;
    let steps = ipc::outbox::<Step>(&node, names::STEP, STREAM_BUFFER, args.notify(&cfg))?;
    let actions = ipc::inbox::<Action>(&node, names::ACTION, STREAM_BUFFER)?;
    steps.wait_for_subscribers(1, Duration::from_secs(60), "learner-proc to subscribe to steps", &stop)?;
    tracing::info!("sim-proc: streaming {} (obs {}, act {})", cfg.task.name.name(), world.obs_dim(), world.act_dim());

    // A resumed world already published its last step; the learner's answer to it comes first.
    if args.resume_step.is_none() {
        steps.try_send_with(Step::empty(), |m| -> Result<bool, sim_proc::stream::StreamError> {
            world.begin(m);
            world.take_env_error().map_or(Ok(true), Err)
        })?;
    }
    let deadline =
        (cfg.pipeline.action_deadline_ms > 0).then(|| Duration::from_millis(cfg.pipeline.action_deadline_ms as u64));
    loop {
        let t0 = Instant::now();
        liveness::doing(Activity::WaitingForAction, world.step_count());
        let action = loop {
            match actions.receive_wait(&waiter, &stop, deadline) {
                Ok(a) => break a,
                Err(ipc::IpcError::Interrupted) => {
                    world.flush()?;
                    tracing::warn!("sim-proc: interrupted at step {}", world.step_count());
                    return Ok(ExitCode::from(EXIT_INTERRUPTED));
                }
                // A late action: hold the targets for a control step and wait again (docs/protocol.md).
                Err(ipc::IpcError::Timeout(..)) => {
                    let held = world.hold();
                    if held.is_power_of_two() {
                        tracing::warn!(
                            "sim-proc: no action for step {} within {} ms; holding the joint targets \
                             ({held} control steps held since sim-proc started)",
                            world.step_count(),
                            cfg.pipeline.action_deadline_ms
                        );
                    }
                }
                Err(e) => return Err(e.into()),
            }
        };
        world.latency.record("wait_action", t0.elapsed());
        liveness::doing(Activity::Stepping, world.step_count());
        let mut advance = Advance::Continue;
        let sent = match steps.try_send_with(Step::empty(), |m| {
            advance = world.advance(&action, m)?;
            Ok::<_, sim_proc::stream::StreamError>(advance == Advance::Continue)
        }) {
            Ok(sent) => sent,
            Err(_) if stop.load(std::sync::atomic::Ordering::Relaxed) => {
                world.flush()?;
                tracing::warn!("sim-proc: interrupted at step {}", world.step_count());
                return Ok(ExitCode::from(EXIT_INTERRUPTED));
            }
            Err(e) => return Err(anyhow::Error::new(e).context(format!("at stream step {}", world.step_count()))),
        };
        drop(action);
        if advance == Advance::Checkpoint {
            let path = world.save_checkpoint(&args.run_dir)?;
            world.latency.write(&args.run_dir, "sim")?;
            tracing::warn!("sim-proc: clean shutdown at step {}; state in {}", world.step_count(), path.display());
            return Ok(ExitCode::from(EXIT_INTERRUPTED));
        }
        if !sent {
            break;
        }
        if world.checkpoint_due() {
            let t0 = Instant::now();
            world.save_checkpoint(&args.run_dir)?;
            world.latency.record("checkpoint", t0.elapsed());
        }
    }
    world.latency.write(&args.run_dir, "sim")?;
    tracing::info!("sim-proc: done after {} steps", world.step_count());
    Ok(ExitCode::SUCCESS)
}
