//! `streamrl bench`: measurements reported as ratios against a baseline run in the same command.
//!
//! * `ipc`: Step→Action round trips between two real processes with no learning work, in each waiting
//!   mode (blocking, spin-then-block, spinning).
//! * `pipeline`: steps/s of one config three-process (lockstep and overlapped) against in-process.
//! * `bridge`: round trips through the Python bridge to a world without physics, against `ipc`'s
//!   Rust echo peer in the same mode.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use common::config::{RunConfig, WaitMode};
use common::ipc::{self, Namespace, STREAM_BUFFER, Waiter, names};
use common::wire::{Action, Step};

use crate::run_dir::RunDir;
use crate::supervisor::{self, Options};

/// Sequence number that tells the echo peer to exit.
const END: u64 = u64::MAX;

fn mode_name(m: WaitMode) -> &'static str {
    match m {
        WaitMode::Block => "block",
        WaitMode::SpinThenBlock => "spin-then-block",
        WaitMode::Spin => "spin",
    }
}

/// Parse a mode name.
pub fn parse_mode(s: &str) -> anyhow::Result<WaitMode> {
    Ok(match s {
        "block" => WaitMode::Block,
        "spin-then-block" => WaitMode::SpinThenBlock,
        "spin" => WaitMode::Spin,
        _ => bail!("unknown wait mode {s:?}; expected block, spin-then-block or spin"),
    })
}

/// The echo peer of `bench ipc`: answers every Step with an Action of the same seq.
pub fn ipc_peer(namespace: &str, mode: WaitMode, spin_us: u32) -> anyhow::Result<()> {
    ipc::die_with_parent();
    let stop = ipc::termination_flag();
    let ns = Namespace::named(namespace);
    let node = ns.node("bench-peer")?;
    let notify = mode != WaitMode::Spin;
    let steps = ipc::inbox::<Step>(&node, names::STEP, STREAM_BUFFER)?;
    let actions = ipc::outbox::<Action>(&node, names::ACTION, STREAM_BUFFER, notify)?;
    let waiter = Waiter::new(mode, spin_us);
    loop {
        let s = steps.receive_wait(&waiter, &stop, None)?;
        let seq = s.seq;
        drop(s);
        if seq == END {
            return Ok(());
        }
        actions.send_with(Action::empty(), |a| {
            a.seq = seq;
            a.act_len = 12;
        })?;
    }
}

/// Round-trip latency percentiles of one mode, in µs.
#[derive(Debug, Clone, Copy)]
pub struct IpcResult {
    /// Mode measured.
    pub mode: WaitMode,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Mean.
    pub mean: f64,
}

impl IpcResult {
    /// The percentiles of a histogram of round trips recorded in units of 0.1 µs.
    fn of(mode: WaitMode, hist: &hdrhistogram::Histogram<u64>) -> Self {
        let q = |p: f64| hist.value_at_quantile(p) as f64 / 10.0;
        IpcResult { mode, p50: q(0.5), p99: q(0.99), p999: q(0.999), mean: hist.mean() / 10.0 }
    }
}

fn ipc_mode(mode: WaitMode, round_trips: u64, spin_us: u32) -> anyhow::Result<IpcResult> {
    let stop = AtomicBool::new(false);
    let ns = Namespace::named(&format!("srlbench{}{}", std::process::id(), mode_name(mode).len()));
    ns.remove_all()?;
    let node = ns.node("bench")?;
    let notify = mode != WaitMode::Spin;
    let steps = ipc::outbox::<Step>(&node, names::STEP, STREAM_BUFFER, notify)?;
    let actions = ipc::inbox::<Action>(&node, names::ACTION, STREAM_BUFFER)?;
    let exe = std::env::current_exe()?;
    let mut peer = Command::new(exe)
        .args(["bench", "ipc-peer", "--namespace", &ns.id, "--mode", mode_name(mode), "--spin-us"])
        .arg(spin_us.to_string())
        .stdin(Stdio::null())
        .spawn()
        .context("starting the echo peer")?;
    steps.wait_for_subscribers(1, Duration::from_secs(30), "the echo peer", &stop)?;
    let waiter = Waiter::new(mode, spin_us);
    let warmup = 2_000u64;
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000, 3)?;
    for seq in 0..warmup + round_trips {
        let t0 = Instant::now();
        steps.send_with(Step::empty(), |s| {
            s.seq = seq;
            s.obs_len = 35;
            for (i, o) in s.obs[..35].iter_mut().enumerate() {
                *o = i as f32;
            }
        })?;
        let a = actions.receive_wait(&waiter, &stop, Some(Duration::from_secs(10)))?;
        if a.seq != seq {
            bail!("echo peer answered seq {} to {seq}", a.seq);
        }
        drop(a);
        if seq >= warmup {
            hist.saturating_record((t0.elapsed().as_nanos() / 100).max(1) as u64);
        }
    }
    steps.send_with(Step::empty(), |s| s.seq = END)?;
    let status = peer.wait()?;
    if !status.success() {
        bail!("echo peer failed: {status}");
    }
    drop((steps, actions, node));
    ns.remove_all()?;
    Ok(IpcResult::of(mode, &hist))
}

/// `streamrl bench ipc`: all three modes, one table.
pub fn ipc(round_trips: u64, spin_us: u32) -> anyhow::Result<Vec<IpcResult>> {
    let mut out = Vec::new();
    println!(
        "Step ({} B) -> Action ({} B) round trip, {round_trips} round trips after 2000 warm-up, µs",
        core::mem::size_of::<Step>(),
        core::mem::size_of::<Action>()
    );
    println!("{:<16} {:>8} {:>8} {:>8} {:>8}", "mode", "p50", "p99", "p99.9", "mean");
    for mode in [WaitMode::Block, WaitMode::SpinThenBlock, WaitMode::Spin] {
        let r = ipc_mode(mode, round_trips, spin_us)?;
        println!("{:<16} {:>8.1} {:>8.1} {:>8.1} {:>8.1}", mode_name(mode), r.p50, r.p99, r.p999, r.mean);
        out.push(r);
    }
    Ok(out)
}

/// One measured pipeline variant.
#[derive(Debug, Clone)]
pub struct PipelineResult {
    /// Variant label.
    pub label: &'static str,
    /// Median steps/s over the repeats.
    pub steps_per_second: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// `streamrl bench pipeline <config>`: in-process lockstep vs three-process lockstep and overlapped.
pub fn pipeline(
    config: &Path,
    steps: u64,
    repeats: usize,
    with_eval: bool,
    out: &Path,
) -> anyhow::Result<Vec<PipelineResult>> {
    let mut base = RunConfig::load(config)?;
    base.steps = steps;
    if !with_eval {
        base.eval.every = 0;
        base.eval.at_start = false;
    }
    let variants: [(&'static str, bool, bool); 3] = [
        ("in-process lockstep", true, false),
        ("three-process lockstep", false, false),
        ("three-process overlapped", false, true),
    ];
    let mut rates: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    for rep in 0..repeats {
        // Interleave variants so machine noise hits them alike.
        for (i, (label, in_process, overlap)) in variants.iter().enumerate() {
            let mut cfg = base.clone();
            cfg.pipeline.overlap = *overlap;
            cfg.experiment = format!("bench-{}", label.replace(' ', "-"));
            cfg.seed = rep as u64;
            let run = RunDir::create(cfg, out)?;
            let summary = if *in_process {
                crate::in_process::run(&run, false)?
            } else {
                supervisor::run(&run, &Options { progress: false, ..Default::default() })?
            };
            eprintln!("  {label} #{rep}: {:.0} steps/s", summary.steps_per_second);
            rates[i].push(summary.steps_per_second);
        }
    }
    let results: Vec<PipelineResult> = variants
        .iter()
        .zip(rates)
        .map(|((label, _, _), r)| PipelineResult { label, steps_per_second: median(r) })
        .collect();
    let baseline = results[0].steps_per_second;
    println!(
        "pipeline {} ({} steps, median of {repeats}, eval {})",
        config.display(),
        steps,
        if with_eval { "on" } else { "off" }
    );
    println!("{:<26} {:>10} {:>14}", "variant", "steps/s", "vs in-process");
    for r in &results {
        println!("{:<26} {:>10.0} {:>13.2}x", r.label, r.steps_per_second, r.steps_per_second / baseline);
    }
    Ok(results)
}

/// Round trips of one mode through the Python bridge and, measured right after it, through the Rust
/// echo peer (µs).
#[derive(Debug, Clone, Copy)]
pub struct BridgeResult {
    /// The bridge.
    pub bridge: IpcResult,
    /// The Rust echo peer, the baseline.
    pub rust: IpcResult,
}

fn bridge_mode(python: &Path, mode: WaitMode, round_trips: u64, spin_us: u32) -> anyhow::Result<IpcResult> {
    use sim_proc::Task;
    use sim_proc::external::{ExternalWorld, STARTUP_TIMEOUT};
    let ns = Namespace::named(&format!("srlbridge{}{}", std::process::id(), mode_name(mode).len()));
    ns.remove_all()?;
    let mut world = Command::new(python)
        .args(["-m", "streamrl_world.null", "--obs", "35", "--act", "12"])
        .env("STREAMRL_WORLD", "train")
        .env("STREAMRL_NAMESPACE", &ns.id)
        .env("STREAMRL_IOX_ROOT", ns.root_dir())
        .env("STREAMRL_SPIN_US", if mode == WaitMode::Block { 0 } else { spin_us }.to_string())
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("starting {} -m streamrl_world.null", python.display()))?;
    let waiter = Waiter::new(mode, spin_us);
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let link =
        ExternalWorld::connect(&ns, "train", waiter, stop, STARTUP_TIMEOUT, common::liveness::Activity::Stepping);
    let mut link = match link {
        Ok(l) => l,
        Err(e) => {
            let _ = world.kill();
            let _ = world.wait();
            return Err(e).context(format!("{} -m streamrl_world.null (pip install ./python)", python.display()));
        }
    };
    let mut rng = nn::rng::rng_for(0, nn::rng::Role::Sim, 0);
    link.reset(&mut rng);
    let action = [0.25f32; 12];
    let warmup = 2_000u64;
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000, 3)?;
    for i in 0..warmup + round_trips {
        let t0 = Instant::now();
        let outcome = link.step(&action);
        let dt = t0.elapsed();
        if let Some(e) = link.take_error() {
            return Err(e.into());
        }
        if outcome.terminated || outcome.truncated {
            bail!("the null world ended an episode");
        }
        if i >= warmup {
            hist.saturating_record((dt.as_nanos() / 100).max(1) as u64);
        }
    }
    drop(link); // asks the world to exit
    let status = world.wait()?;
    if !status.success() {
        bail!("the null world failed: {status}");
    }
    ns.remove_all()?;
    Ok(IpcResult::of(mode, &hist))
}

/// `streamrl bench bridge`: every mode, the bridge then the Rust baseline, one table.
pub fn bridge(python: &Path, round_trips: u64, spin_us: u32) -> anyhow::Result<Vec<BridgeResult>> {
    println!(
        "WorldRequest -> Step round trip to a Python world without physics (python -m streamrl_world.null), \
         against the Rust echo peer of `bench ipc`; {round_trips} round trips after 2000 warm-up, µs"
    );
    println!(
        "{:<16} {:>10} {:>10} {:>10} {:>10} {:>14} {:>8}",
        "mode", "python p50", "python p99", "rust p50", "rust p99", "p50 beyond rust", "ratio"
    );
    let mut out = Vec::new();
    for mode in [WaitMode::Block, WaitMode::SpinThenBlock, WaitMode::Spin] {
        let bridge = bridge_mode(python, mode, round_trips, spin_us)?;
        let rust = ipc_mode(mode, round_trips, spin_us)?;
        println!(
            "{:<16} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>14.1} {:>8.2}",
            mode_name(mode),
            bridge.p50,
            bridge.p99,
            rust.p50,
            rust.p99,
            bridge.p50 - rust.p50,
            bridge.p50 / rust.p50
        );
        out.push(BridgeResult { bridge, rust });
    }
    Ok(out)
}
