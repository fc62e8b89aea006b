//! The same libraries as the three processes, in one process: the training world and the learner are
//! called directly in the same order the lockstep protocol imposes, and evaluation runs on its own
//! thread behind a bounded queue (the learner waits if it is full, as over IPC). For the same config and
//! seed this gives the same `eval.csv` (but for the wall-time column), `episodes.csv` and final weights
//! as the three-process run.

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::Instant;

use anyhow::Context;
use common::ipc;
use common::records::{EpisodesCsv, EvalCsv, Latency, StreamTiming};
use common::wire::{Action, EvalReport, SnapshotHeader, Step};
use eval_proc::Evaluator;
use learner_proc::responder::Responder;
use sim_proc::stream::{Advance, TrainingWorld};

use crate::run_dir::{RunDir, RunMode, RunStatus, RunSummary, last_success_rate};
use crate::supervisor::{Progress, RunFailure};

/// Run `run` in this process.
pub fn run(run: &RunDir, progress: bool) -> anyhow::Result<RunSummary> {
    let t_run = Instant::now();
    let stop = ipc::termination_flag();
    let cfg = &run.cfg;
    crate::run_dir::check_free_space(cfg, &run.dir)?;
    let mut world = TrainingWorld::new(cfg, Some(EpisodesCsv::create(&run.dir.join("episodes.csv"))?))?;
    let mut stream = Responder::new(cfg, world.obs_dim(), world.act_dim())?;

    // Evaluation thread: owns its world and eval.csv; results come back for the progress display.
    let (snap_tx, snap_rx) = mpsc::sync_channel::<(SnapshotHeader, Vec<f32>)>(cfg.eval.queue);
    let (report_tx, report_rx) = mpsc::channel::<EvalReport>();
    let mut evaluator = Evaluator::new(cfg)?;
    let mut csv = EvalCsv::create(&run.dir.join("eval.csv"))?;
    let eval_thread = std::thread::Builder::new().name("eval".into()).spawn(move || -> anyhow::Result<Latency> {
        let mut latency = Latency::new();
        for (h, params) in snap_rx {
            let r =
                evaluator.evaluate(&params, h.step, h.index).with_context(|| format!("evaluating step {}", h.step))?;
            latency.record("evaluate", std::time::Duration::from_secs_f32(r.wall_seconds));
            csv.append(&r)?;
            let _ = report_tx.send(r);
        }
        Ok(latency)
    })?;

    let mut latency = Latency::new();
    let mut progress = Progress::new(cfg.steps, progress, &cfg.experiment);
    let mut step = Step::empty();
    let mut action = Action::empty();
    let publish = move |stream: &mut Responder, latency: &mut Latency| -> anyhow::Result<()> {
        if let Some(h) = stream.snapshot_due() {
            let t0 = Instant::now();
            snap_tx.send((h, stream.snapshot_payload()?.to_vec())).context("evaluation thread stopped")?;
            latency.record("snapshot", t0.elapsed());
        }
        Ok(())
    };
    publish(&mut stream, &mut latency)?;
    world.begin(&mut step);
    let t_stream = Instant::now();
    let mut interrupted = false;
    loop {
        let t0 = Instant::now();
        let handled =
            stream.on_step(&step, &mut action).with_context(|| format!("at update {}", stream.step_count()))?;
        stream.finish_step()?;
        latency.record(if handled.transition { "step_update" } else { "step_reset" }, t0.elapsed());
        publish(&mut stream, &mut latency)?;
        if world.advance(&action, &mut step)? == Advance::Stop {
            break;
        }
        if stream.step_count() % 256 == 0 {
            progress.step(stream.step_count(), stream.phase());
            while let Ok(r) = report_rx.try_recv() {
                progress.eval(&r);
            }
            if stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
        }
    }
    let timing =
        StreamTiming { steps: stream.step_count(), seconds: t_stream.elapsed().as_secs_f64(), resumed_from: 0 };
    drop(publish); // closes the snapshot queue, so the evaluation thread finishes
    let eval_latency = eval_thread.join().map_err(|_| anyhow::anyhow!("evaluation thread panicked"))??;
    progress.finish();
    world.flush()?;
    timing.write(&run.dir)?;
    latency.write(&run.dir, "learner")?;
    world.latency.write(&run.dir, "sim")?;
    eval_latency.write(&run.dir, "eval")?;
    let weights = run.dir.join(if interrupted { "interrupted.safetensors" } else { "final.safetensors" });
    stream.learner().save(&weights)?;
    let summary = RunSummary {
        status: if interrupted { RunStatus::Interrupted } else { RunStatus::Complete },
        steps: timing.steps,
        wall_seconds: t_run.elapsed().as_secs_f64(),
        steps_per_second: timing.steps_per_second(),
        last_success_rate: last_success_rate(&run.dir.join("eval.csv")),
        mode: RunMode::InProcess,
        restarts: 0,
        reports_success: None,
        provenance: crate::run_dir::Provenance::of(&run.cfg),
    };
    summary.write(&run.dir)?;
    if interrupted {
        return Err(RunFailure::Interrupted.into());
    }
    Ok(summary)
}
