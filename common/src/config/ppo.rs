//! `[learner.ppo]` and pretraining's `[ppo]`: the batch-PPO hyperparameters, their presets (pretraining
//! and the two adaptation baselines) and their range checks.

use serde::{Deserialize, Serialize};

/// Declares [`PpoConfig`] (resolved) and [`PpoSettings`] (as written: every field optional) from one
/// list of fields, so the two cannot drift apart: a field's name, type, doc and place in the saved
/// config are written once. `name: Type as Written` is a field a config writes in another form
/// ([`Setting`]).
macro_rules! ppo_fields {
    ($($(#[$doc:meta])* $name:ident: $ty:ty $(as $written:ty)?,)*) => {
        /// PPO hyperparameters, resolved (docs/algorithms/ppo.md for pretraining, docs/algorithms/ppo.md for the adaptation
        /// baselines). CleanRL/ManiSkill-style PPO: GAE, clipped surrogate, value loss, one Adam over all
        /// parameters, global gradient-norm clip, target-KL early stop.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct PpoConfig {
            $($(#[$doc])* pub $name: $ty,)*
        }

        /// PPO settings as written in a config: every field optional, filled from a preset.
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct PpoSettings {
            $(
                #[doc = concat!("See [`PpoConfig::", stringify!($name), "`].")]
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $name: Option<ppo_fields!(@written $ty $(as $written)?)>,
            )*
        }

        impl PpoSettings {
            /// Fill every unset field from `preset` (`target_kl` none is written as 0).
            pub fn fill(&mut self, preset: &PpoConfig) {
                $(self.$name.get_or_insert(Setting::written(preset.$name));)*
            }

            /// The settings over `preset`.
            pub fn resolve(&self, preset: &PpoConfig) -> PpoConfig {
                let mut s = self.clone();
                s.fill(preset);
                PpoConfig { $($name: Setting::read(s.$name.expect("filled")),)* }
            }
        }
    };
    (@written $ty:ty) => { $ty };
    (@written $ty:ty as $written:ty) => { $written };
}

/// How a resolved PPO value is written in a config: as itself, except an optional `target_kl`, whose
/// "no early stop" is written as 0 (so a resolved config names it).
trait Setting: Sized {
    type Written;
    fn written(self) -> Self::Written;
    fn read(w: Self::Written) -> Self;
}

macro_rules! written_as_itself {
    ($($ty:ty),*) => {$(
        impl Setting for $ty {
            type Written = $ty;
            fn written(self) -> $ty {
                self
            }
            fn read(w: $ty) -> $ty {
                w
            }
        }
    )*};
}
written_as_itself!(f32, usize, bool);

impl Setting for Option<f32> {
    type Written = f32;
    fn written(self) -> f32 {
        self.unwrap_or(0.0)
    }
    fn read(w: f32) -> Self {
        Some(w).filter(|k| *k > 0.0)
    }
}

ppo_fields! {
    /// Adam learning rate (no annealing).
    lr: f32,
    /// Adam eps.
    adam_eps: f32,
    /// Rollout length per world.
    num_steps: usize,
    /// Discount γ.
    gamma: f32,
    /// GAE λ.
    gae_lambda: f32,
    /// Minibatches per epoch.
    num_minibatches: usize,
    /// Epochs per rollout.
    update_epochs: usize,
    /// Normalise advantages per minibatch.
    norm_adv: bool,
    /// Surrogate clip ε.
    clip_coef: f32,
    /// Clip the value loss around the rollout's values.
    clip_vloss: bool,
    /// Entropy bonus coefficient.
    ent_coef: f32,
    /// Value loss coefficient.
    vf_coef: f32,
    /// Global gradient-norm clip over all parameters.
    max_grad_norm: f32,
    /// Stop the epochs once the approximate KL exceeds this (none = never; written as 0).
    target_kl: Option<f32> as f32,
    /// Bootstrap time-limit truncations with V(final observation); otherwise they count as terminal.
    bootstrap_truncated: bool,
    /// Bootstrap terminations (success, fail) with V(final observation) too, as ManiSkill-style PPO
    /// does: its vector env marks every finished episode in `_final_info` (= terminated | truncated),
    /// and the PPO script adds V(final_observation) for all of them. Without it, a success that ends
    /// the episode is worth 0 while staying just outside the goal keeps earning reward.
    bootstrap_terminated: bool,
}

impl PpoConfig {
    /// SEED `batch_ppo_pretrain.py` (docs/algorithms/ppo.md): lr 3e-4, 16-step rollouts, 32 minibatches,
    /// 8 epochs, clip 0.2, no value clipping, ent 0, vf 0.5, grad-norm 0.5, target KL 0.1; every
    /// episode end bootstrapped with V(final observation) (see [`PpoConfig::bootstrap_terminated`]).
    pub fn pretrain() -> Self {
        Self {
            lr: 3e-4,
            adam_eps: 1e-5,
            num_steps: 16,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 8,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: false,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: Some(0.1),
            bootstrap_truncated: true,
            bootstrap_terminated: true,
        }
    }

    /// Batch PPO with warm start (`ppo`, docs/algorithms/ppo.md, older SEED file, unconfirmed): lr 3e-8, 2048-step
    /// rollouts, 128 minibatches, 10 epochs, ent 0.001, no target KL, unclipped value loss, no
    /// truncation bootstrap.
    pub fn adapt_warm_start() -> Self {
        Self {
            lr: 3e-8,
            num_steps: 2048,
            num_minibatches: 128,
            update_epochs: 10,
            ent_coef: 0.001,
            target_kl: None,
            clip_vloss: false,
            bootstrap_truncated: false,
            bootstrap_terminated: false,
            ..Self::pretrain()
        }
    }

    /// Batch PPO without warm start (`ppo-no-warm-start`, docs/algorithms/ppo.md): lr 3e-6, 2048-step rollouts,
    /// 8 minibatches, 4 epochs, clipped value loss, ent 0, target KL 0.015, truncations bootstrapped.
    pub fn adapt_no_warm_start() -> Self {
        Self {
            lr: 3e-6,
            num_steps: 2048,
            num_minibatches: 8,
            update_epochs: 4,
            ent_coef: 0.0,
            target_kl: Some(0.015),
            clip_vloss: true,
            bootstrap_truncated: true,
            bootstrap_terminated: false,
            ..Self::pretrain()
        }
    }

    /// Check ranges; `prefix` is the dotted path of this table (e.g. `learner.ppo`).
    pub fn check(&self) -> Result<(), (String, String)> {
        let err = |f: &str, m: String| Err((f.to_string(), m));
        for (f, v, hi) in [("lr", self.lr, 10.0), ("adam_eps", self.adam_eps, 1.0)] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return err(f, format!("expected a number in (0, {hi}], got {v}"));
            }
        }
        if self.num_steps > 1_000_000 || self.update_epochs > 10_000 {
            return err("num_steps", "expected num_steps <= 1000000 and update_epochs <= 10000".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return err("lr", format!("expected a positive learning rate, got {}", self.lr));
        }
        if !(self.adam_eps.is_finite() && self.adam_eps > 0.0) {
            return err("adam_eps", format!("expected a positive eps, got {}", self.adam_eps));
        }
        if self.num_steps == 0 || self.num_minibatches == 0 || self.update_epochs == 0 {
            return err("num_steps", "num_steps, num_minibatches and update_epochs must be positive".into());
        }
        for (f, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return err(f, format!("expected a number in [0, 1], got {v}"));
            }
        }
        for (f, v) in [
            ("clip_coef", self.clip_coef),
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
            ("max_grad_norm", self.max_grad_norm),
        ] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return err(f, format!("expected a number in [0, 1000000], got {v}"));
            }
        }
        if let Some(k) = self.target_kl
            && !(k.is_finite() && k > 0.0)
        {
            return err("target_kl", format!("expected a positive KL, got {k}"));
        }
        Ok(())
    }
}

/// A written `target_kl`: 0 turns the early stop off, a positive KL sets it; anything else is an error
/// (a negative value used to mean "off" silently).
pub(super) fn check_target_kl(k: f32) -> Result<(), String> {
    if k.is_finite() && (0.0..=100.0).contains(&k) {
        Ok(())
    } else {
        Err(format!("expected 0 (no early stop) or a KL in (0, 100], got {k}"))
    }
}
