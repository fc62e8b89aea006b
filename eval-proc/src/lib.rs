//! Frozen-weight evaluation: run `eval.episodes` episodes of a snapshot of the actor in an evaluation
//! world that applies the scenario schedule as of the snapshot's step (docs/experiment.md, "Evaluation").
//!
//! Evaluation never updates weights and never touches the learner's state. As in the paper, every
//! evaluation starts from the same seeded sequence of episodes (so successive evaluations differ only by
//! the weights and the world's schedule); unlike the paper's code it uses its own world, so the training
//! stream is never disturbed (docs/algorithms/stream-ac.md, "Differences from the paper's code").

#![warn(missing_docs)]

use std::time::Instant;

use common::config::{EvalActions, EvalConfig, RunConfig, ScenarioConfig, TaskConfig};
use common::wire::{EvalReport, PROTOCOL_VERSION, WireError, snapshot_len};
use nn::rng::{Role, rng_for};
use nn::simd::Isa;
use nn::{Arch, PolicyEval};
use sim_proc::{Env, SimError};

/// Evaluation failures.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The evaluation world could not be built.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A snapshot for another network or protocol.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// Writing results failed.
    #[error(transparent)]
    Record(#[from] common::records::RecordError),
    /// Transport failure.
    #[error(transparent)]
    Ipc(#[from] common::ipc::IpcError),
    /// The run's kernel ISA is not supported by this CPU.
    #[error(transparent)]
    Isa(#[from] nn::simd::IsaUnsupported),
    /// Non-finite weights in a snapshot.
    #[error("snapshot at step {step}: non-finite weight at index {index}")]
    NonFinite {
        /// Snapshot step.
        step: u64,
        /// First bad index.
        index: usize,
    },
}

/// An evaluation world plus a forward-only copy of the policy network.
pub struct Evaluator {
    env: Env,
    policy: PolicyEval,
    arch: Arch,
    cfg: EvalConfig,
    seed: u64,
    normalize_obs: bool,
    action: Vec<f32>,
    obs_in: Vec<f32>,
}

impl Evaluator {
    /// The evaluator of a run.
    pub fn new(cfg: &RunConfig) -> Result<Self, EvalError> {
        let (obs_dim, act_dim) = cfg.task.dims();
        Self::with_arch(
            &cfg.task,
            &cfg.scenario,
            &cfg.eval,
            cfg.arch(obs_dim, act_dim),
            cfg.seed,
            cfg.learner.normalize_obs,
            cfg.learner.isa,
        )
    }

    /// An evaluator of `task` under `scenario` for networks of `arch` (e.g. a pretrained policy outside
    /// any stream run).
    pub fn with_arch(
        task: &TaskConfig,
        scenario: &ScenarioConfig,
        eval: &EvalConfig,
        arch: Arch,
        seed: u64,
        normalize_obs: bool,
        isa: Isa,
    ) -> Result<Self, EvalError> {
        Self::with_env(Env::new(task, scenario)?, eval, arch, seed, normalize_obs, isa)
    }

    /// The evaluator of a run on a world built elsewhere (an external world, [`Env::external`]).
    pub fn external(cfg: &RunConfig, env: Env) -> Result<Self, EvalError> {
        let (obs_dim, act_dim) = cfg.task.dims();
        let arch = cfg.arch(obs_dim, act_dim);
        Self::with_env(env, &cfg.eval, arch, cfg.seed, cfg.learner.normalize_obs, cfg.learner.isa)
    }

    fn with_env(
        env: Env,
        eval: &EvalConfig,
        arch: Arch,
        seed: u64,
        normalize_obs: bool,
        isa: Isa,
    ) -> Result<Self, EvalError> {
        if (env.obs_dim(), env.act_dim()) != (arch.obs_dim, arch.act_dim) {
            return Err(EvalError::Wire(WireError::Dimension {
                message: "Evaluator",
                field: "obs_dim",
                got: arch.obs_dim as u64,
                expected: env.obs_dim() as u64,
            }));
        }
        Ok(Self {
            policy: PolicyEval::new(arch, isa)?,
            action: vec![0.0; arch.act_dim],
            obs_in: vec![0.0; arch.obs_dim],
            normalize_obs,
            env,
            arch,
            cfg: eval.clone(),
            seed,
        })
    }

    /// The evaluation world (e.g. to ask an external world what it reports).
    pub fn env_mut(&mut self) -> &mut Env {
        &mut self.env
    }

    /// The architecture snapshots must have.
    pub fn arch(&self) -> Arch {
        self.arch
    }

    /// Length of the snapshot payloads this evaluator takes ([`snapshot_len`]).
    pub fn payload_len(&self) -> usize {
        snapshot_len(self.arch.actor_param_count(), self.arch.obs_dim, self.normalize_obs)
    }

    /// Evaluate a snapshot `payload` (the actor's flat parameters in [`Arch::actor_tensors`] layout,
    /// then the observation normaliser's statistics if the run normalises) learned for `step` updates.
    pub fn evaluate(&mut self, payload: &[f32], step: u64, index: u64) -> Result<EvalReport, EvalError> {
        if let Some(i) = payload.iter().position(|p| !p.is_finite()) {
            return Err(EvalError::NonFinite { step, index: i });
        }
        let (params, norm) = payload.split_at(self.arch.actor_param_count());
        let (norm_mean, norm_inv_std) = norm.split_at(norm.len() / 2);
        let t0 = Instant::now();
        let world_step = ScenarioConfig::world_step_for_eval(step);
        self.env.set_stream_step(world_step);
        let phase = self.env.phase();
        // Same episodes at every evaluation (the paper re-seeds each one, docs/experiment.md, "Evaluation").
        let mut world_rng = rng_for(self.seed, Role::Eval, 0);
        let mut action_rng = rng_for(self.seed, Role::Eval, 1);
        let (mut successes, mut ret_sum, mut len_sum) = (0u32, 0.0f64, 0u64);
        for _ in 0..self.cfg.episodes {
            self.env.set_stream_step(world_step);
            let mut obs = self.env.reset(&mut world_rng).to_vec();
            if let Some(e) = self.env.take_error() {
                return Err(e.into());
            }
            let mut ret = 0.0f64;
            loop {
                let input: &[f32] = if self.normalize_obs {
                    for (((x, o), m), s) in self.obs_in.iter_mut().zip(&obs).zip(norm_mean).zip(norm_inv_std) {
                        *x = (o - m) * s;
                    }
                    &self.obs_in
                } else {
                    &obs
                };
                // Either policy head (docs/algorithms/stream-ac.md (S2), (S13)), sampled as the learner samples.
                match self.cfg.actions {
                    EvalActions::Stochastic => self.policy.sample(params, input, &mut action_rng, &mut self.action),
                    EvalActions::Mean => self.action.copy_from_slice(self.policy.mean(params, input)),
                }
                common::liveness::beat();
                let o = self.env.step(&self.action);
                if let Some(e) = self.env.take_error() {
                    return Err(e.into());
                }
                ret += o.reward as f64;
                len_sum += 1;
                if o.terminated || o.truncated {
                    successes += o.success as u32;
                    break;
                }
                obs.copy_from_slice(self.env.obs());
            }
            ret_sum += ret;
        }
        let n = self.cfg.episodes.max(1) as f64;
        Ok(EvalReport {
            protocol: PROTOCOL_VERSION,
            phase: phase as u32,
            step,
            index,
            episodes: self.cfg.episodes,
            successes,
            success_rate: (successes as f64 / n) as f32,
            mean_return: (ret_sum / n) as f32,
            mean_length: (len_sum as f64 / n) as f32,
            wall_seconds: t0.elapsed().as_secs_f32(),
        })
    }
}
