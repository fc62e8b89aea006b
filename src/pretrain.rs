//! `streamrl pretrain`: batch-PPO pretraining on the unchanged task with many worlds stepped in parallel
//! (docs/algorithms/ppo.md), producing the policy every stream run starts from.
//!
//! Each iteration collects `num_steps` transitions from each of `num_envs` worlds (the worlds step on
//! rayon threads; policy and value run as batched faer products), then runs the PPO update
//! ([`learner_proc::ppo`]). Worlds reset themselves when an episode ends (ManiSkill's partial reset).
//!
//! Resumable: every `checkpoint_every` iterations the whole state — weights, Adam moments, counters and
//! every random stream — goes to `<state_dir>/<experiment>/state.safetensors` (atomically), and the same
//! command continues an interrupted run from there. Checkpoint iterations are episode boundaries: every
//! world starts a new episode there (a truncation bootstrapped with V, like a time limit) whether or not
//! the run is ever interrupted, so the physics state never has to be saved and an interrupted-then-resumed
//! run ends with exactly the weights of an uninterrupted one. Only `total_steps` may differ between
//! sessions (nothing anneals with the run length), so a finished run can be extended; the extension
//! starts every world on a new episode.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, bail};
use common::config::{EvalConfig, PretrainConfig, ScenarioConfig};
use common::ipc;
use eval_proc::Evaluator;
use indicatif::{ProgressBar, ProgressStyle};
use learner_proc::ppo::{Ppo, PpoState, Rollout, UpdateStats};
use nn::rng::{Role, StreamRng, rng_for};
use nn::simd::Isa;
use nn::{Arch, init_actor, init_critic, load_tensors, log_prob, sample_gaussian, save_checkpoint, save_tensors};
use rayon::prelude::*;
use sim_proc::Env;

/// What a finished pretraining run reports (also the checkpoint's JSON sidecar).
#[derive(Debug, Clone, serde::Serialize)]
pub struct PretrainSummary {
    /// The command line that produced it.
    pub command: String,
    /// Master seed.
    pub seed: u64,
    /// `git rev-parse HEAD` of the source tree, if available.
    pub commit: Option<String>,
    /// The world trained in (`sim_proc::tasks::world_version`).
    pub world: String,
    /// Environment steps trained on.
    pub steps: u64,
    /// PPO iterations.
    pub iterations: u64,
    /// Wall time over all sessions of the run, seconds.
    pub wall_seconds: f64,
    /// Environment steps per second (collection and learning together).
    pub steps_per_second: f64,
    /// Matrix-product throughput of the updates, GFLOP/s (forward and backward passes).
    pub update_gflops: f64,
    /// Success rate over `eval_episodes` stochastic episodes on the unchanged task.
    pub success_rate: f32,
    /// Mean return of those episodes.
    pub mean_return: f32,
    /// Evaluation episodes.
    pub eval_episodes: u32,
    /// Worlds stepped in parallel.
    pub num_envs: usize,
    /// LayerNorm networks.
    pub layer_norm: bool,
    /// The resolved pretraining config.
    pub config: PretrainConfig,
}

/// Options of the command.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Show progress.
    pub progress: bool,
    /// Stop (as if interrupted) after this many iterations in this session (tests).
    pub stop_after: Option<u64>,
}

/// Counters and random streams of a run (the weights go into the tensors of the state file).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Resume {
    iterations: u64,
    global_step: u64,
    adam_t: u64,
    wall_seconds: f64,
    update_seconds: f64,
    update_flops: f64,
    action_rng: StreamRng,
    shuffle_rng: StreamRng,
    world_rngs: Vec<StreamRng>,
    config: String,
}

fn state_path(cfg: &PretrainConfig) -> PathBuf {
    cfg.state_dir.join(&cfg.experiment).join("state.safetensors")
}

fn save_state(cfg: &PretrainConfig, ppo: &Ppo, resume: &Resume) -> anyhow::Result<()> {
    let path = state_path(cfg);
    std::fs::create_dir_all(path.parent().expect("state file has a directory"))?;
    let s = &ppo.state;
    let meta = BTreeMap::from([("streamrl.pretrain".to_string(), serde_json::to_string(resume)?)]);
    save_tensors(
        &path,
        &[
            ("actor", &s.actor),
            ("critic", &s.critic),
            ("adam_actor.m", &s.adam_actor.m),
            ("adam_actor.v", &s.adam_actor.v),
            ("adam_critic.m", &s.adam_critic.m),
            ("adam_critic.v", &s.adam_critic.v),
        ],
        &meta,
    )?;
    Ok(())
}

/// Whether a saved run's config is `cfg` up to `total_steps`: nothing anneals with the run length, so
/// a run may be extended or shortened between sessions without changing the steps already taken.
fn same_run(saved: &str, cfg: &PretrainConfig) -> bool {
    toml::from_str::<PretrainConfig>(saved).is_ok_and(|mut s| {
        s.total_steps = cfg.total_steps;
        s.to_toml() == cfg.to_toml()
    })
}

fn load_state(cfg: &PretrainConfig, path: &Path) -> anyhow::Result<(PpoState, Resume)> {
    let (mut t, meta) = load_tensors(path)?;
    let resume: Resume = serde_json::from_str(
        meta.get("streamrl.pretrain").with_context(|| format!("{}: not a pretraining state", path.display()))?,
    )
    .with_context(|| format!("{}: malformed pretraining state", path.display()))?;
    if !same_run(&resume.config, cfg) {
        bail!(
            "{} was written by a run with another config; delete it to start over, or restore that config \
             (only total_steps may change between sessions)",
            path.display()
        );
    }
    let mut take = |name: &str| t.remove(name).with_context(|| format!("{}: tensor {name} missing", path.display()));
    let state = PpoState {
        actor: take("actor")?,
        critic: take("critic")?,
        adam_actor: learner_proc::ppo::AdamState { m: take("adam_actor.m")?, v: take("adam_actor.v")? },
        adam_critic: learner_proc::ppo::AdamState { m: take("adam_critic.m")?, v: take("adam_critic.v")? },
        adam_t: resume.adam_t,
        iterations: resume.iterations,
    };
    Ok((state, resume))
}

/// FLOPs of one forward + backward pass of a network over `rows` samples (3 matrix products per layer).
fn pass_flops(arch: &Arch, rows: usize) -> f64 {
    let mut f = 0.0;
    for net in [nn::Net::Actor, nn::Net::Critic] {
        for l in 0..=arch.hidden_layers {
            let (i, o) = arch.linear_dims(net, l);
            f += 3.0 * 2.0 * (rows * i * o) as f64;
        }
    }
    f
}

/// The worlds of a run and their episode bookkeeping.
struct Worlds {
    envs: Vec<Env>,
    rngs: Vec<StreamRng>,
    obs: Vec<f32>,
    ep_return: Vec<f64>,
    ep_len: Vec<u32>,
}

/// One world's step result.
struct Stepped {
    reward: f32,
    terminated: bool,
    truncated: bool,
    success: bool,
    final_obs: Option<Vec<f32>>,
}

impl Worlds {
    fn reset_all(&mut self, obs_dim: usize) {
        let Worlds { envs, rngs, obs, ep_return, ep_len } = self;
        envs.par_iter_mut().zip(rngs.par_iter_mut()).zip(obs.par_chunks_mut(obs_dim)).for_each(|((e, r), o)| {
            o.copy_from_slice(e.reset(r));
        });
        ep_return.fill(0.0);
        ep_len.fill(0);
    }
}

/// Run (or continue) the pretraining of `config_path`.
pub fn run(config_path: &Path, layer_norm: bool, opts: &Options) -> anyhow::Result<PretrainSummary> {
    let mut cfg = PretrainConfig::load(config_path)?;
    if layer_norm {
        cfg = cfg.with_layer_norm();
    }
    let threads =
        if cfg.threads == 0 { std::thread::available_parallelism().map_or(2, |n| n.get()) } else { cfg.threads };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    pool.install(|| train(&cfg, opts, threads))
}

fn train(cfg: &PretrainConfig, opts: &Options, threads: usize) -> anyhow::Result<PretrainSummary> {
    let stop = ipc::termination_flag();
    let arch = cfg.arch();
    let ppo_cfg = cfg.ppo_config();
    let (n, t_len) = (cfg.num_envs, ppo_cfg.num_steps);
    let (obs_dim, act_dim) = (arch.obs_dim, arch.act_dim);
    let scenario = ScenarioConfig::default();
    let envs = (0..n).map(|_| Env::new(&cfg.task, &scenario)).collect::<Result<Vec<_>, _>>()?;

    let session_start = Instant::now();
    let path = state_path(cfg);
    let (mut ppo, mut resume) = if path.exists() {
        let (state, resume) = load_state(cfg, &path)?;
        eprintln!(
            "streamrl: resuming {} from iteration {} ({} steps)",
            cfg.experiment, resume.iterations, resume.global_step
        );
        (Ppo::from_state(ppo_cfg.clone(), arch, state, threads, Isa::default_for_runs().checked()?), resume)
    } else {
        let actor = init_actor(&arch, cfg.sparsity, cfg.log_std_init, &mut rng_for(cfg.seed, Role::Init, 0));
        let critic = init_critic(&arch, cfg.sparsity, &mut rng_for(cfg.seed, Role::Init, 1));
        let resume = Resume {
            iterations: 0,
            global_step: 0,
            adam_t: 0,
            wall_seconds: 0.0,
            update_seconds: 0.0,
            update_flops: 0.0,
            action_rng: rng_for(cfg.seed, Role::Learner, 0),
            shuffle_rng: rng_for(cfg.seed, Role::Ppo, 0),
            world_rngs: (0..n).map(|i| rng_for(cfg.seed, Role::Ppo, 1 + i as u64)).collect(),
            config: cfg.to_toml(),
        };
        (Ppo::new(ppo_cfg.clone(), arch, actor, critic, threads, Isa::default_for_runs().checked()?), resume)
    };
    let wall_before = resume.wall_seconds;
    let mut worlds = Worlds {
        envs,
        rngs: std::mem::take(&mut resume.world_rngs),
        obs: vec![0.0; n * obs_dim],
        ep_return: vec![0.0; n],
        ep_len: vec![0; n],
    };
    let total_iterations = cfg.total_steps.div_ceil((n * t_len) as u64);
    // indicatif draws nothing off a terminal; logs then get a line every 10 s instead.
    let bar = (opts.progress && std::io::stderr().is_terminal()).then(|| {
        let b = ProgressBar::new(cfg.total_steps);
        b.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} {per_sec} eta {eta} {msg}",
            )
            .expect("valid template"),
        );
        b.set_prefix(cfg.experiment.clone());
        b.set_position(resume.global_step);
        b
    });
    let mut rollout = Rollout::new(n, t_len, obs_dim, act_dim);
    let mut actions = vec![0.0f32; n * act_dim];
    let (mut recent_returns, mut recent_success) = (Vec::<f64>::new(), Vec::<bool>::new());
    let mut last = UpdateStats::default();
    let mut session_iterations = 0u64;
    let mut last_line = Instant::now();
    while resume.iterations < total_iterations {
        if session_iterations == 0 || resume.iterations.is_multiple_of(cfg.checkpoint_every) {
            // Episode boundary at every checkpoint iteration (see the module docs), and at the start of
            // a session (a run extended past its last iteration resumes off a boundary).
            worlds.reset_all(obs_dim);
        }
        // Collect.
        rollout.len = 0;
        for t in 0..t_len {
            let means = ppo.means(&worlds.obs).to_vec();
            let values = ppo.values(&worlds.obs).to_vec();
            let log_std = ppo.log_std().to_vec();
            for e in 0..n {
                let i = t * n + e;
                let (m, a) = (&means[e * act_dim..(e + 1) * act_dim], &mut actions[e * act_dim..(e + 1) * act_dim]);
                sample_gaussian(m, &log_std, &mut resume.action_rng, a);
                rollout.logprobs[i] = log_prob(m, &log_std, a) as f32;
                rollout.values[i] = values[e];
            }
            let base = t * n;
            rollout.obs[base * obs_dim..(base + n) * obs_dim].copy_from_slice(&worlds.obs);
            rollout.actions[base * act_dim..(base + n) * act_dim].copy_from_slice(&actions);
            let Worlds { envs, rngs, obs, .. } = &mut worlds;
            let stepped: Vec<Stepped> = envs
                .par_iter_mut()
                .zip(rngs.par_iter_mut())
                .zip(obs.par_chunks_mut(obs_dim))
                .zip(actions.par_chunks(act_dim))
                .map(|(((env, rng), o), a)| {
                    let out = env.step(a);
                    let done = out.terminated || out.truncated;
                    // Which episode ends bootstrap from V(final observation) (PpoConfig docs).
                    let boot = if out.terminated { ppo_cfg.bootstrap_terminated } else { ppo_cfg.bootstrap_truncated };
                    let final_obs = (done && boot).then(|| env.obs().to_vec());
                    if done {
                        o.copy_from_slice(env.reset(rng));
                    } else {
                        o.copy_from_slice(env.obs());
                    }
                    Stepped {
                        reward: out.reward,
                        terminated: out.terminated,
                        truncated: out.truncated,
                        success: out.success,
                        final_obs,
                    }
                })
                .collect();
            // Bootstrapped episode ends take V(final observation), batched.
            let trunc: Vec<usize> = (0..n).filter(|&e| stepped[e].final_obs.is_some()).collect();
            if !trunc.is_empty() {
                let finals: Vec<f32> = trunc.iter().flat_map(|&e| stepped[e].final_obs.clone().unwrap()).collect();
                let v = ppo.values(&finals).to_vec();
                for (k, &e) in trunc.iter().enumerate() {
                    rollout.final_values[base + e] = v[k];
                }
            }
            for (e, s) in stepped.iter().enumerate() {
                let i = base + e;
                rollout.rewards[i] = s.reward;
                rollout.dones[i] = s.terminated || s.truncated;
                if s.final_obs.is_none() {
                    rollout.final_values[i] = 0.0;
                }
                worlds.ep_return[e] += s.reward as f64;
                worlds.ep_len[e] += 1;
                if s.terminated || s.truncated {
                    recent_returns.push(worlds.ep_return[e]);
                    recent_success.push(s.success);
                    worlds.ep_return[e] = 0.0;
                    worlds.ep_len[e] = 0;
                }
            }
            rollout.len += n;
        }
        // Learn.
        let next_values = ppo.values(&worlds.obs).to_vec();
        let t0 = Instant::now();
        last = ppo.update(&rollout, &next_values, &mut resume.shuffle_rng);
        resume.update_seconds += t0.elapsed().as_secs_f64();
        let mb_rows = rollout.capacity() / ppo_cfg.num_minibatches;
        resume.update_flops += last.minibatches as f64 * pass_flops(&arch, mb_rows);
        resume.iterations += 1;
        resume.global_step += (n * t_len) as u64;
        resume.adam_t = ppo.state.adam_t;
        session_iterations += 1;

        let keep = recent_returns.len().saturating_sub(2 * n.max(100));
        recent_returns.drain(..keep);
        recent_success.drain(..keep);
        let mean_ret = recent_returns.iter().sum::<f64>() / recent_returns.len().max(1) as f64;
        let success = recent_success.iter().filter(|s| **s).count() as f64 / recent_success.len().max(1) as f64;
        let msg = format!(
            "iter {} | return {mean_ret:.2} | success {success:.2} | kl {:.4} | ev {:.2}",
            resume.iterations, last.approx_kl, last.explained_variance
        );
        if let Some(b) = &bar {
            b.set_position(resume.global_step.min(cfg.total_steps));
            b.set_message(msg);
        } else if opts.progress && last_line.elapsed().as_secs() >= 10 {
            last_line = Instant::now();
            let sps = (session_iterations * (n * t_len) as u64) as f64 / session_start.elapsed().as_secs_f64();
            eprintln!("streamrl: pretrain {}/{} steps ({sps:.0} steps/s): {msg}", resume.global_step, cfg.total_steps);
        }
        let boundary = resume.iterations.is_multiple_of(cfg.checkpoint_every);
        if boundary || resume.iterations == total_iterations {
            resume.wall_seconds = wall_before + session_start.elapsed().as_secs_f64();
            resume.world_rngs = worlds.rngs.clone();
            save_state(cfg, &ppo, &resume)?;
        }
        let interrupted = stop.load(Ordering::Relaxed) || opts.stop_after.is_some_and(|k| session_iterations >= k);
        if interrupted && resume.iterations < total_iterations {
            if let Some(b) = &bar {
                b.abandon();
            }
            let at = resume.iterations - resume.iterations % cfg.checkpoint_every;
            bail!(
                "pretraining interrupted at iteration {}; run the same command to continue from iteration {at}",
                resume.iterations
            );
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    finish(cfg, &mut ppo, &resume, last)
}

fn finish(cfg: &PretrainConfig, ppo: &mut Ppo, resume: &Resume, last: UpdateStats) -> anyhow::Result<PretrainSummary> {
    let arch = cfg.arch();
    if let Some(dir) = cfg.output.parent() {
        std::fs::create_dir_all(dir)?;
    }
    // 200 stochastic episodes on the unchanged task, from the evaluation streams of the seed.
    let eval_cfg = EvalConfig { episodes: cfg.eval_episodes, ..EvalConfig::default() };
    let mut evaluator = Evaluator::with_arch(
        &cfg.task,
        &ScenarioConfig::default(),
        &eval_cfg,
        arch,
        cfg.seed,
        false,
        Isa::default_for_runs(),
    )?;
    let report = evaluator.evaluate(&ppo.state.actor, resume.global_step, 0)?;
    let summary = PretrainSummary {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        seed: cfg.seed,
        commit: git_commit(),
        world: sim_proc::tasks::world_version(cfg.task.name),
        steps: resume.global_step,
        iterations: resume.iterations,
        wall_seconds: resume.wall_seconds,
        steps_per_second: resume.global_step as f64 / resume.wall_seconds.max(1e-9),
        update_gflops: resume.update_flops / resume.update_seconds.max(1e-9) / 1e9,
        success_rate: report.success_rate,
        mean_return: report.mean_return,
        eval_episodes: cfg.eval_episodes,
        num_envs: cfg.num_envs,
        layer_norm: cfg.layer_norm,
        config: cfg.clone(),
    };
    let meta = BTreeMap::from([
        ("streamrl.method".to_string(), "ppo-pretrain".to_string()),
        ("streamrl.seed".to_string(), cfg.seed.to_string()),
        ("streamrl.step".to_string(), resume.global_step.to_string()),
        ("streamrl.arch_id".to_string(), format!("{:#018x}", arch.id())),
        ("streamrl.success_rate".to_string(), format!("{}", report.success_rate)),
        ("streamrl.world".to_string(), sim_proc::tasks::world_version(cfg.task.name)),
    ]);
    save_checkpoint(&cfg.output, &arch, &ppo.state.actor, Some(&ppo.state.critic), &meta)?;
    let sidecar = cfg.output.with_extension("json");
    std::fs::write(&sidecar, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", sidecar.display()))?;
    if last.minibatches > 0 {
        tracing::info!("last update: {last:?}");
    }
    Ok(summary)
}

fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git").args(["rev-parse", "HEAD"]).output().ok()?;
    let commit = out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())?;
    // A policy trained from uncommitted code says so.
    let dirty = std::process::Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .is_ok_and(|o| !o.stdout.is_empty());
    Some(if dirty { format!("{commit}-dirty") } else { commit })
}
