//! The batch-PPO adaptation baselines (`ppo`, `ppo-no-warm-start`; docs/algorithms/ppo.md) in the stream's shoes:
//! one world, every transition goes into a 2048-step rollout, and when it is full the learner runs its
//! PPO epochs before answering (the stream simply waits for that update). Evaluation, snapshots and the
//! pipeline are the same as for the stream learners.
//!
//! Deviation, on purpose: the paper's `batch_ppo_adapt_quad.py` calls `env.reset(seed=seed)` at the
//! start of every rollout ("as coded", docs/algorithms/ppo.md), which replays the same start states every 2048
//! steps; here the world keeps running its own seeded episode sequence.

use std::collections::BTreeMap;
use std::path::Path;

use common::config::{LearnerConfig, Method};
use nn::rng::{Role, StreamRng, rng_for};
use nn::{Arch, log_prob, sample_gaussian, save_checkpoint};

use crate::ppo::{Ppo, PpoState, Rollout, UpdateStats};
use crate::stream_ac::initial_weights;
use crate::{LearnerError, Transition};

/// Everything a [`PpoStream`] carries between transitions.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PpoStreamState {
    /// Method, checked on restore.
    pub method: Method,
    /// Architecture id, checked on restore.
    pub arch_id: u64,
    /// Weights, Adam moments, counters.
    pub ppo: PpoState,
    /// The rollout being filled.
    pub rollout: Rollout,
    /// Action noise.
    pub rng: StreamRng,
    /// Minibatch shuffles.
    pub shuffle_rng: StreamRng,
    /// Transitions stored.
    pub steps: u64,
}

/// Batch PPO fed one transition at a time.
pub struct PpoStream {
    method: Method,
    seed: u64,
    ppo: Ppo,
    rollout: Rollout,
    /// Action noise (the learner's stream, like the stream learners).
    rng: StreamRng,
    /// Minibatch shuffles.
    shuffle_rng: StreamRng,
    steps: u64,
    mean: Vec<f32>,
    /// The last update's statistics.
    pub last_update: Option<UpdateStats>,
}

impl PpoStream {
    /// A PPO learner for `cfg` (its `ppo` table over the method's paper values).
    pub fn new(cfg: &LearnerConfig, arch: Arch, seed: u64) -> Result<Self, LearnerError> {
        if !cfg.method.is_ppo() {
            return Err(LearnerError::Arch(format!("method {} is not batch PPO", cfg.method.name())));
        }
        if !arch.is_paper_shape() {
            // Config validation refuses these; batch PPO's passes (nn::batch) are the paper's only.
            return Err(LearnerError::Arch(
                "batch PPO runs tanh networks with affine or no LayerNorm and the log-std head only \
                 (learner.activation, learner.layer_norm, learner.policy_head)"
                    .into(),
            ));
        }
        let (actor, critic) = initial_weights(cfg, &arch, seed)?;
        let ppo_cfg = cfg.ppo_config();
        let rollout = Rollout::new(1, ppo_cfg.num_steps, arch.obs_dim, arch.act_dim);
        Ok(Self {
            method: cfg.method,
            seed,
            ppo: Ppo::new(ppo_cfg, arch, actor, critic, 1, cfg.isa.checked()?),
            rollout,
            rng: rng_for(seed, Role::Learner, 0),
            shuffle_rng: rng_for(seed, Role::Ppo, 0),
            steps: 0,
            mean: vec![0.0; arch.act_dim],
            last_update: None,
        })
    }

    /// Sample an action for `obs` from the current policy.
    pub fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        self.mean.copy_from_slice(self.ppo.means(obs));
        let log_std = self.ppo.log_std().to_vec();
        sample_gaussian(&self.mean, &log_std, &mut self.rng, out);
    }

    /// Store one transition; when the rollout is full, run the PPO update. Returns V(s) (a finite
    /// check for the caller).
    pub fn update(&mut self, t: &Transition) -> f32 {
        let arch = self.ppo.arch;
        let (o, a) = (arch.obs_dim, arch.act_dim);
        let i = self.rollout.len;
        // Behaviour log-probability and value under the current weights (no update happened since
        // the action was sampled, except in overlapped mode at a rollout boundary).
        let mean = self.ppo.means(t.obs).to_vec();
        let logp = log_prob(&mean, self.ppo.log_std(), t.action) as f32;
        let value = self.ppo.values(t.obs)[0];
        let r = &mut self.rollout;
        r.obs[i * o..(i + 1) * o].copy_from_slice(t.obs);
        r.actions[i * a..(i + 1) * a].copy_from_slice(t.action);
        r.logprobs[i] = logp;
        r.values[i] = value;
        r.rewards[i] = t.reward;
        r.dones[i] = t.terminated || t.truncated;
        let cfg = &self.ppo.cfg;
        let bootstrap = if t.terminated { cfg.bootstrap_terminated } else { t.truncated && cfg.bootstrap_truncated };
        r.final_values[i] = if bootstrap { self.ppo.values(t.next_obs)[0] } else { 0.0 };
        r.len += 1;
        self.steps += 1;
        if self.rollout.is_full() {
            let next_value = self.ppo.values(t.next_obs)[0];
            common::liveness::doing(common::liveness::Activity::PpoUpdate, self.steps);
            self.last_update = Some(self.ppo.update(&self.rollout, &[next_value], &mut self.shuffle_rng));
            self.rollout.len = 0;
        }
        value
    }

    /// The complete state (its part of a resume checkpoint).
    pub fn state(&self) -> PpoStreamState {
        PpoStreamState {
            method: self.method,
            arch_id: self.ppo.arch.id(),
            ppo: self.ppo.state.clone(),
            rollout: self.rollout.clone(),
            rng: self.rng.clone(),
            shuffle_rng: self.shuffle_rng.clone(),
            steps: self.steps,
        }
    }

    /// Continue from [`Self::state`] of a learner of the same config.
    pub fn restore(&mut self, s: PpoStreamState) -> Result<(), LearnerError> {
        let lens = |p: &PpoState, r: &Rollout| (p.actor.len(), p.critic.len(), r.obs.len(), r.actions.len());
        if s.method != self.method || s.arch_id != self.ppo.arch.id() {
            return Err(LearnerError::Arch(format!(
                "resume state of {} on architecture {:#018x}; this run is {} on {:#018x}",
                s.method.name(),
                s.arch_id,
                self.method.name(),
                self.ppo.arch.id()
            )));
        }
        if lens(&s.ppo, &s.rollout) != lens(&self.ppo.state, &self.rollout) {
            return Err(LearnerError::Arch("resume state: PPO parameter or rollout sizes differ".into()));
        }
        self.ppo.state = s.ppo;
        self.rollout = s.rollout;
        self.rng = s.rng;
        self.shuffle_rng = s.shuffle_rng;
        self.steps = s.steps;
        Ok(())
    }

    /// Current actor parameters.
    pub fn actor_params(&self) -> &[f32] {
        &self.ppo.state.actor
    }

    /// Current critic parameters.
    pub fn critic_params(&self) -> &[f32] {
        &self.ppo.state.critic
    }

    /// Transitions learned from (stored).
    pub fn step_count(&self) -> u64 {
        self.steps
    }

    /// Architecture.
    pub fn arch(&self) -> Arch {
        self.ppo.arch
    }

    /// Save actor and critic (same format as the stream learners).
    pub fn save(&self, path: &Path) -> Result<(), LearnerError> {
        let meta = BTreeMap::from([
            ("streamrl.method".to_string(), self.method.name().to_string()),
            ("streamrl.seed".to_string(), self.seed.to_string()),
            ("streamrl.step".to_string(), self.steps.to_string()),
            ("streamrl.arch_id".to_string(), format!("{:#018x}", self.ppo.arch.id())),
        ]);
        save_checkpoint(path, &self.ppo.arch, &self.ppo.state.actor, Some(&self.ppo.state.critic), &meta)?;
        Ok(())
    }
}
