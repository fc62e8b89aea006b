//! One full stream step — sample an action, forward s and s′, backward actor and critic, trace and
//! optimizer update — for obs 35 / act 12 (the quadruped), every method, 1 and 2 threads; and the
//! "memory floor": one read-modify-write pass over exactly the arrays the step must touch (weights,
//! traces, second moments of both networks; Adam: weights and both moments), on 1 thread and on 2
//! (actor's arrays here, critic's on the partner thread, concurrently).
//!
//! `cargo bench -p learner-proc` runs criterion on each, then prints a table of medians measured
//! interleaved in this process (rounds of steps, then floor passes), with step ÷ floor per round and
//! the ratio an exact two-pass step cannot go below by streaming alone (`two_pass_ratio`), then
//! the same step split as learner-proc runs it (`prepare` while the world steps, then the critical
//! path the world waits for), and finally runs `bench/pytorch_stream_ac.py` (the PyTorch reference of
//! adaptive-obgd+ln, one thread) between two Rust measurements and prints the ratio.
//!
//! Environment: `STREAMRL_BENCH_TABLE_ONLY=1` skips criterion; `STREAMRL_BENCH_METHODS=obgd,adam` and
//! `STREAMRL_BENCH_THREADS=1` narrow the table; `STREAMRL_BENCH_NO_TORCH=1` skips PyTorch;
//! `STREAMRL_TORCH_PYTHON` picks the interpreter (default `python3`).

use std::hint::black_box;
use std::time::{Duration, Instant};

use common::config::{LearnerConfig, Method};
use criterion::Criterion;
use learner_proc::partner::Partner;
use learner_proc::update_kernels::floor_rmw;
use learner_proc::{StreamLearner, Transition};
use nn::rng::{Role, rng_for};
use nn::{Arch, Isa};
use rand::RngExt;
use rand_distr::StandardNormal;

const OBS: usize = 35;
const ACT: usize = 12;
const EPISODE: u64 = 200;

const METHODS: [Method; 5] =
    [Method::ObGd, Method::AdaptiveObGd, Method::AdaptiveObGdCbp, Method::AdaptiveObGdLn, Method::Adam];

/// A learner plus a ring of observations to stream through it.
struct Stream {
    learner: StreamLearner,
    obs: Vec<Vec<f32>>,
    action: Vec<f32>,
    t: u64,
}

impl Stream {
    fn new(method: Method, threads: usize) -> Self {
        let mut cfg = LearnerConfig::new(method);
        cfg.threads = threads;
        let arch = Arch::paper(OBS, ACT, method.layer_norm());
        let learner = StreamLearner::new(&cfg, arch, 7).expect("learner");
        let mut rng = rng_for(99, Role::Sim, 0);
        let obs = (0..1024).map(|_| (0..OBS).map(|_| rng.sample::<f32, _>(StandardNormal)).collect()).collect();
        let mut s = Self { learner, obs, action: vec![0.0; ACT], t: 0 };
        for _ in 0..300 {
            s.step();
        }
        s
    }

    /// act(s_t), then update(s_t, a_t, r, s_{t+1}) — the lockstep order of the pipeline.
    fn step(&mut self) {
        self.step_with(false);
    }

    /// As [`Self::step`] in learner-proc's order: act, then `prepare(s_t, a_t)` (run while the world
    /// steps: the last update's critic step, V(s_t), ObGD's actor trace), then the update without
    /// its critic step; returns the seconds of (act + update, prepare).
    fn step_with(&mut self, prepare: bool) -> (f64, f64) {
        let n = self.obs.len() as u64;
        let (i, j) = ((self.t % n) as usize, ((self.t + 1) % n) as usize);
        let s = &self.obs[i];
        let t0 = Instant::now();
        self.learner.act(s, &mut self.action);
        let t1 = Instant::now();
        if prepare {
            self.learner.prepare(s, &self.action);
        }
        let t2 = Instant::now();
        let done = (self.t + 1).is_multiple_of(EPISODE);
        let t = Transition {
            obs: s,
            action: &self.action,
            reward: 0.1 * s[0],
            next_obs: &self.obs[j],
            terminated: false,
            truncated: done,
        };
        // With prepare, learner-proc's update: the critic's step is owed to the next prepare.
        let info = if prepare { self.learner.update_deferring_critic(&t) } else { self.learner.update(&t) };
        black_box(info);
        self.t += 1;
        ((t1 - t0 + t2.elapsed()).as_secs_f64(), (t2 - t1).as_secs_f64())
    }
}

/// The arrays one step of `method` must read and write, per network, filled with real data (a
/// zeroed `vec!` would be backed by the zero page and read unrealistically fast).
struct Floor {
    nets: [[Vec<f32>; 3]; 2],
}

impl Floor {
    fn new(method: Method) -> Self {
        let arch = Arch::paper(OBS, ACT, method.layer_norm());
        let third = method != Method::ObGd;
        let mk = |n: usize, seed: f32| -> [Vec<f32>; 3] {
            let v = |k: f32| (0..n).map(|i| 1e-3 * ((i as f32 * 0.37 + k).sin())).collect::<Vec<f32>>();
            [v(seed), v(seed + 1.0), if third { v(seed + 2.0) } else { Vec::new() }]
        };
        Self { nets: [mk(arch.actor_param_count(), 0.0), mk(arch.critic_param_count(), 5.0)] }
    }

    fn bytes(&self) -> usize {
        self.nets.iter().flatten().map(|v| v.len() * 4).sum()
    }

    fn pass_net(isa: Isa, net: &mut [Vec<f32>; 3]) {
        let [a, b, c] = net;
        floor_rmw(isa, a, b, c, 0.999);
    }

    fn pass(&mut self, isa: Isa) {
        for net in &mut self.nets {
            Self::pass_net(isa, net);
        }
    }

    fn pass2(&mut self, isa: Isa, partner: &mut Partner) {
        let [a, c] = &mut self.nets;
        partner.join(|| Self::pass_net(isa, a), || Self::pass_net(isa, c));
    }
}

/// Bytes an exact two-pass step of `m` moves ÷ the bytes `floor` moves (it reads and writes each of
/// its arrays once), when nothing stays in cache between the passes. No single pass exists: the step
/// size needs the L1 norm of the whole new trace, so the step it sets is applied by the next pass A.
fn two_pass_ratio(m: Method, floor: &Floor) -> f64 {
    // Parameter-sized streams of pass A and pass B, without pass B's reads of W.
    let (a, b) = match m {
        // A: reads w, z, writes w. B: rewrites z.
        Method::ObGd => (3.0, 2.0),
        // A: rewrites w, m, v from the recomputed gradient. B: nothing else.
        Method::Adam => (6.0, 0.0),
        // A: reads w, z, v, writes w. B: rewrites z, v.
        _ => (4.0, 4.0),
    };
    let arch = Arch::paper(OBS, ACT, m.layer_norm());
    // Every pass B also reads W for Wᵀ·ga, except the first layer's (no layer below).
    let first = (arch.obs_dim * arch.hidden) as f64;
    let moved: f64 = [arch.actor_param_count(), arch.critic_param_count()]
        .map(|n| n as f64)
        .iter()
        .map(|&n| (a + b) * n + (n - first))
        .sum();
    moved * 4.0 / (2.0 * floor.bytes() as f64)
}

fn name(m: Method, threads: usize) -> String {
    format!("{}/{}t", m.name(), threads)
}

fn criterion_benches(c: &mut Criterion) {
    let isa = Isa::detect();
    for m in METHODS {
        for threads in [1, 2] {
            let mut s = Stream::new(m, threads);
            c.bench_function(&format!("step/{}", name(m, threads)), |b| b.iter(|| s.step()));
        }
        let mut f = Floor::new(m);
        c.bench_function(&format!("floor/{}/1t", m.name()), |b| b.iter(|| f.pass(isa)));
        let mut p = Partner::new().expect("partner");
        c.bench_function(&format!("floor/{}/2t", m.name()), |b| b.iter(|| f.pass2(isa, &mut p)));
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_per_iter(iters: usize, mut f: impl FnMut()) -> f64 {
    let t0 = Instant::now();
    for _ in 0..iters {
        f();
    }
    t0.elapsed().as_secs_f64() * 1e6 / iters as f64
}

/// Median µs per step of `method` on `threads`, measured in `rounds` rounds of `iters` steps.
fn step_median(m: Method, threads: usize, rounds: usize, iters: usize) -> f64 {
    let mut s = Stream::new(m, threads);
    let mut v: Vec<f64> = (0..rounds).map(|_| time_per_iter(iters, || s.step())).collect();
    median(&mut v)
}

/// The PyTorch reference (`bench/pytorch_stream_ac.py`) of adaptive-obgd+ln, side by side: Rust
/// medians measured right before and right after it, in this process.
fn pytorch_side_by_side() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/pytorch_stream_ac.py");
    let python = std::env::var("STREAMRL_TORCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let m = Method::AdaptiveObGdLn;
    let before = [step_median(m, 1, 11, 200), step_median(m, 2, 11, 200)];
    let out = std::process::Command::new(&python).args([script, "--json"]).output();
    let after = [step_median(m, 1, 11, 200), step_median(m, 2, 11, 200)];
    let torch_us = match out {
        Ok(o) if o.status.success() => {
            serde_json::from_slice::<serde_json::Value>(&o.stdout).ok().and_then(|v| v["us_per_step_median"].as_f64())
        }
        Ok(o) => {
            println!("\nPyTorch reference failed: {}", String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or(""));
            None
        }
        Err(e) => {
            println!("\nPyTorch reference not run ({python}: {e}); set STREAMRL_TORCH_PYTHON");
            None
        }
    };
    let Some(t) = torch_us else { return };
    println!("\nadaptive-obgd+ln vs the PyTorch reference (1 thread, same network and update), µs/step:");
    println!("  PyTorch                     {t:>9.1}");
    for (i, threads) in [1, 2].into_iter().enumerate() {
        let r = 0.5 * (before[i] + after[i]);
        println!(
            "  Rust {threads} thread{}               {r:>9.1}   ({:.1} before, {:.1} after)   PyTorch ÷ Rust = {:.1}×",
            if threads == 1 { " " } else { "s" },
            before[i],
            after[i],
            t / r
        );
    }
}

/// Whether `STREAMRL_BENCH_METHODS` (config names, comma-separated; all if unset) includes `m`.
fn selected(m: Method) -> bool {
    std::env::var("STREAMRL_BENCH_METHODS").map_or(true, |o| o.split(',').any(|n| n == m.name()))
}

/// Interleaved rounds: steps, 1-thread floor, 2-thread floor; medians and per-round ratios.
fn table() {
    let isa = Isa::detect();
    let rounds = 21;
    let iters = 200;
    println!(
        "\nstream step vs memory floor (obs {OBS}, act {ACT}, 3×256 tanh; ISA {isa:?}; {rounds} rounds × {iters}; medians)"
    );
    println!(
        "{:<26} {:>9} {:>10} {:>11} {:>11} {:>10} {:>10} {:>8}",
        "method/threads", "MB", "step µs", "floor1t µs", "floor2t µs", "÷floor1t", "÷floor2t", "2-pass"
    );
    let mut partner = Partner::new().expect("partner");
    // STREAMRL_BENCH_THREADS=1 narrows the table to one thread count.
    let threads_only: Option<usize> = std::env::var("STREAMRL_BENCH_THREADS").ok().and_then(|v| v.parse().ok());
    for m in METHODS.into_iter().filter(|&m| selected(m)) {
        let mut floor = Floor::new(m);
        for threads in [1, 2] {
            if threads_only.is_some_and(|t| t != threads) {
                continue;
            }
            let mut s = Stream::new(m, threads);
            let (mut st, mut f1, mut f2, mut r1, mut r2) = (vec![], vec![], vec![], vec![], vec![]);
            for _ in 0..rounds {
                let a = time_per_iter(iters, || s.step());
                let b = time_per_iter(iters, || floor.pass(isa));
                let c = time_per_iter(iters, || floor.pass2(isa, &mut partner));
                st.push(a);
                f1.push(b);
                f2.push(c);
                r1.push(a / b);
                r2.push(a / c);
            }
            println!(
                "{:<26} {:>9.2} {:>10.1} {:>11.1} {:>11.1} {:>10.2} {:>10.2} {:>8.2}",
                name(m, threads),
                floor.bytes() as f64 / 1e6,
                median(&mut st),
                median(&mut f1),
                median(&mut f2),
                median(&mut r1),
                median(&mut r2),
                two_pass_ratio(m, &floor)
            );
        }
    }
    println!(
        "2-pass: the bytes an exact step moves ÷ the floor's, nothing kept in cache between its passes (the\n\
         least ÷floor1t one thread can reach by streaming; below it only through data still in cache)"
    );
}

/// The pipeline's critical path on one thread: learner-proc prepares each update while the world
/// steps, so the world waits only for act + the rest of the update. Same work per step as the
/// table above; here nothing runs between prepare and update, so caches are warmer than in a run.
fn prepared_table() {
    let isa = Isa::detect();
    let (rounds, iters) = (21, 200);
    println!("\nwith prepare (1 thread; learner-proc's order, `learner.threads = 1`): what the world waits for");
    println!(
        "{:<26} {:>10} {:>12} {:>11} {:>11} {:>12}",
        "method", "step µs", "critical µs", "prepare µs", "floor1t µs", "crit÷floor"
    );
    for m in METHODS.into_iter().filter(|&m| selected(m)) {
        let mut floor = Floor::new(m);
        let mut s = Stream::new(m, 1);
        if !s.learner.can_prepare() {
            println!("{:<26} (does not prepare)", m.name());
            continue;
        }
        let (mut st, mut cr, mut pr, mut f1, mut r) = (vec![], vec![], vec![], vec![], vec![]);
        for _ in 0..rounds {
            let (mut c, mut p) = (0.0, 0.0);
            for _ in 0..iters {
                let (a, b) = s.step_with(true);
                c += a;
                p += b;
            }
            let (c, p) = (c * 1e6 / iters as f64, p * 1e6 / iters as f64);
            let f = time_per_iter(iters, || floor.pass(isa));
            st.push(c + p);
            cr.push(c);
            pr.push(p);
            f1.push(f);
            r.push(c / f);
        }
        println!(
            "{:<26} {:>10.1} {:>12.1} {:>11.1} {:>11.1} {:>12.2}",
            m.name(),
            median(&mut st),
            median(&mut cr),
            median(&mut pr),
            median(&mut f1),
            median(&mut r)
        );
    }
}

fn main() {
    if std::env::var_os("STREAMRL_BENCH_TABLE_ONLY").is_none() {
        let mut c = Criterion::default()
            .configure_from_args()
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(3));
        criterion_benches(&mut c);
        c.final_summary();
    }
    table();
    if std::env::var("STREAMRL_BENCH_THREADS").ok().as_deref().is_none_or(|t| t == "1") {
        prepared_table();
    }
    if std::env::var_os("STREAMRL_BENCH_NO_TORCH").is_none() {
        pytorch_side_by_side();
    }
}
