//! eval-proc: evaluates every actor snapshot the learner publishes on its own world(s), never blocking
//! the stream, and appends each result to `eval.csv` (flushed per row) and publishes an `EvalReport`.

use std::process::ExitCode;
use std::time::Duration;

use common::config::{RunConfig, TaskName};
use common::ipc::{self, Qos, REPORT_BUFFER, SnapshotInbox, names};
use common::liveness::{self, Activity};
use common::process::{EXIT_INTERRUPTED, ProcArgs};
use common::records::{EvalCsv, Latency, read_eval_rows};
use common::wire::{EvalReport, WireError};
use eval_proc::Evaluator;
use sim_proc::external::{self, ExternalWorld};

use crate::run_dir::WorldRecord;

/// The process's main loop; its exit code.
pub fn run(args: ProcArgs) -> anyhow::Result<ExitCode> {
    ipc::die_with_parent();
    let stop = args.termination_flag();
    let cfg = RunConfig::load(&args.config_path())?;
    let mut evaluator = if cfg.task.name == TaskName::External {
        let link = ExternalWorld::connect(
            &args.namespace(),
            "eval",
            args.waiter(&cfg),
            stop.clone(),
            external::STARTUP_TIMEOUT,
            Activity::Evaluating,
        )?;
        external::check_dims(&cfg.task, "eval", link.info())?;
        tracing::info!("eval-proc: connected to the external world {}", link.info().name());
        Evaluator::external(&cfg, sim_proc::Env::external(link, &cfg.scenario)?)?
    } else {
        Evaluator::new(&cfg)?
    };
    let arch = evaluator.arch();
    let expected = cfg.eval.eval_steps(cfg.steps);
    let csv_path = args.run_dir.join("eval.csv");
    // A resumed run keeps the rows up to its checkpoint (the supervisor cut the file back to them);
    // the learner republishes the snapshots it had no report for, some of which may have rows.
    let (mut csv, done) = match args.resume_step {
        Some(_) => (EvalCsv::append_to(&csv_path)?, read_eval_rows(&csv_path)?),
        None => (EvalCsv::create(&csv_path)?, Vec::new()),
    };
    for (row, &step) in done.iter().zip(&expected) {
        if row.step != step {
            anyhow::bail!(
                "{}: row {} is for step {}, the schedule says {step}",
                csv_path.display(),
                row.index,
                row.step
            );
        }
    }
    let node = args.namespace().node("eval-proc")?;
    let qos = Qos { snapshot_len: evaluator.payload_len(), snapshot_queue: cfg.eval.queue };
    let snapshots = SnapshotInbox::open(&node, &qos)?;
    let reports = ipc::outbox::<EvalReport>(&node, names::EVAL_REPORT, REPORT_BUFFER, true)?;
    let mut params = vec![0.0f32; evaluator.payload_len()];
    let mut latency = Latency::new();
    tracing::info!("eval-proc: expecting {} snapshots of architecture {:#018x}", expected.len(), arch.id());

    let mut next: Option<usize> = None;
    while next.map_or(!expected.is_empty(), |i| i < expected.len()) {
        liveness::doing(Activity::WaitingForSnapshot, 0);
        let sample = match snapshots.receive_wait(&stop, None) {
            Ok(s) => s,
            Err(ipc::IpcError::Interrupted) => {
                tracing::warn!("eval-proc: interrupted after {} of {} evaluations", next.unwrap_or(0), expected.len());
                return Ok(ExitCode::from(EXIT_INTERRUPTED));
            }
            Err(e) => return Err(e.into()),
        };
        let header = *sample.user_header();
        header.validate(arch.id(), params.len(), sample.payload().len())?;
        // The first snapshot of a resumed run is the oldest one without a report: at most the rows kept.
        let i =
            *next.get_or_insert(if args.resume_step.is_some() { (header.index as usize).min(done.len()) } else { 0 });
        next = Some(i + 1);
        let Some(&step) = expected.get(i) else {
            anyhow::bail!("snapshot index {} beyond the {} evaluations of the schedule", header.index, expected.len());
        };
        if header.index != i as u64 || header.step != step {
            let e = WireError::Dimension { message: "Snapshot", field: "step", got: header.step, expected: step };
            return Err(anyhow::Error::new(e).context(format!("snapshot index {} (expected {i})", header.index)));
        }
        if let Some(row) = done.get(i) {
            // Evaluated before the interruption: report the row again instead of a second row.
            drop(sample);
            reports.send_with(*row, |_| {})?;
            continue;
        }
        params.copy_from_slice(sample.payload());
        drop(sample);
        liveness::doing(Activity::Evaluating, header.step);
        let report = match evaluator.evaluate(&params, header.step, header.index) {
            Ok(r) => r,
            Err(_) if stop.load(std::sync::atomic::Ordering::Relaxed) => {
                tracing::warn!("eval-proc: interrupted while evaluating step {step}");
                return Ok(ExitCode::from(EXIT_INTERRUPTED));
            }
            Err(e) => return Err(anyhow::Error::new(e).context(format!("evaluating step {step}"))),
        };
        latency.record("evaluate", Duration::from_secs_f32(report.wall_seconds));
        csv.append(&report)?;
        reports.send_with(report, |_| {})?;
        tracing::info!(
            "eval-proc: step {} success {:.3} return {:.2} ({:.1}s)",
            report.step,
            report.success_rate,
            report.mean_return,
            report.wall_seconds
        );
    }
    if let Some(world) = evaluator.env_mut().task_as_mut::<ExternalWorld>() {
        // Asked now rather than at the start: the world has stepped through every evaluation, so its
        // success flag is known (docs/protocol.md, "External worlds"). The report reads it back.
        let info = world.hello(external::STARTUP_TIMEOUT)?;
        let record = WorldRecord { name: info.name(), reports_success: world.has_success() };
        tracing::info!(
            "eval-proc: the world {} {}",
            record.name,
            if record.reports_success { "reports success" } else { "reports no success: returns only" }
        );
        record.write(&args.run_dir)?;
    }
    latency.write(&args.run_dir, "eval")?;
    Ok(ExitCode::SUCCESS)
}
