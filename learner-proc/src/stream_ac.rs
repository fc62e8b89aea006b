//! Stream AC(λ): one actor-critic update per transition (docs/algorithms/stream-ac.md (S5)–(S8)), with ObGD,
//! AdaptiveObGD (±CBP, ±LayerNorm) or the paper's Adam TD(0) variant (docs/algorithms/adam.md).
//!
//! [`StreamLearner::update`] reads top to bottom as the SEED `update_params` does: forward passes,
//! δ, then the policy and the value step on the same δ. The two networks are independent once δ is
//! known, so with `threads = 2` the critic's half runs on a second core ([`crate::partner`]).
//!
//! In the pipeline the world waits for the next action, which needs only δ and the actor's step;
//! learner-proc answers after those ([`StreamLearner::update_deferring_critic`]) and, while the world
//! steps, does the rest: the critic's step and its pass over s, and for ObGD the actor's trace
//! ([`StreamLearner::prepare`]). The bits are those of [`StreamLearner::update`].

use std::collections::BTreeMap;
use std::path::Path;

use common::config::{LearnerConfig, Method};
use nn::rng::{Role, StreamRng, rng_for};
use nn::{
    Arch, FlushDenormals, Gaussian, Isa, Layout, Net, PolicyHead, Scale, init_actor, init_critic, load_checkpoint,
    save_checkpoint,
};
use serde::{Deserialize, Serialize};

use crate::adam_td0::AdamTd0;
use crate::adaptive_obgd::AdaptiveObGd;
use crate::cbp::{Cbp, CbpParams, Replacement};
use crate::network::{NetState, Network, Pending, StateKind, same_bits};
use crate::normalize::{ObsNormalizer, RewardScaler};
use crate::obgd::ObGd;
use crate::partner::{Partner, join};
use crate::{LearnerError, NetUpdate, Transition, UpdateInfo};

/// One network's optimizer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Optimizer {
    /// docs/algorithms/obgd.md (O1)–(O5).
    ObGd(ObGd),
    /// docs/algorithms/obgd.md (O6)–(O10).
    AdaptiveObGd(AdaptiveObGd),
    /// docs/algorithms/adam.md.
    Adam(AdamTd0),
}

/// `torch.sign`: −1, 0 or 1.
fn sign(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

#[derive(Debug, Clone)]
struct Buffers {
    act_input: Vec<f32>,
    s: Vec<f32>,
    s_next: Vec<f32>,
    g_mean: Vec<f32>,
    /// ∂/∂ln σ, then the log-std's gradient (or, chained, the softplus head's `p`'s).
    g_log_std: Vec<f32>,
    /// `[∂/∂μ ; ∂/∂p]` at the softplus head's output (docs/algorithms/stream-ac.md (S13)).
    g_head: Vec<f32>,
    actor_replaced: Vec<Replacement>,
    critic_replaced: Vec<Replacement>,
    prepared_obs: Vec<f32>,
    prepared_action: Vec<f32>,
}

/// What the policy step needs besides the network.
struct PolicyStep<'a> {
    action: &'a [f32],
    delta: f32,
    done: bool,
    entropy_coeff: f32,
    accumulate_log_std_grad: bool,
}

/// Everything a [`StreamLearner`] carries between updates (its part of a resume checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StreamLearnerState {
    /// Method, checked on restore.
    pub method: Method,
    /// Architecture id, checked on restore.
    pub arch_id: u64,
    /// Actor weights, trace, moments, CBP state, pending step.
    pub actor: NetState,
    /// Critic likewise.
    pub critic: NetState,
    /// Policy optimizer (its counters).
    pub policy_opt: Optimizer,
    /// Value optimizer.
    pub value_opt: Optimizer,
    /// Action sampling stream.
    pub rng: StreamRng,
    /// Observation statistics (docs/algorithms/stream-ac.md (S9), (S10)).
    pub obs_norm: Option<ObsNormalizer>,
    /// Reward scaling statistics (docs/algorithms/stream-ac.md (S9), (S10)).
    pub reward_scale: Option<RewardScaler>,
    /// Updates done.
    pub steps: u64,
}

/// The streaming learner of one run.
#[derive(Debug)]
pub struct StreamLearner {
    method: Method,
    arch: Arch,
    isa: Isa,
    seed: u64,
    gamma: f32,
    entropy_coeff: f32,
    residual_critic: bool,
    accumulate_log_std_grad: bool,
    actor: Network,
    critic: Network,
    policy_opt: Optimizer,
    value_opt: Optimizer,
    rng: StreamRng,
    obs_norm: Option<ObsNormalizer>,
    reward_scale: Option<RewardScaler>,
    steps: u64,
    delta_sign: f32,
    partner: Option<Partner>,
    buf: Buffers,
    prepared: Option<Prepared>,
    critic_owed: Option<CriticOwed>,
}

/// The actor's part of the coming update that [`StreamLearner::prepare`] did early (ObGD): the
/// trace holds the gradient of `(obs, action)` (kept in [`Buffers`]) but the log-std's, which
/// depends on sign(δ).
#[derive(Debug, Clone, Copy)]
struct Prepared {
    actor_version: u64,
    /// Σ|z| of the traced tensors (ObGD's norm without the log-std).
    actor_norm: f64,
}

/// The critic's step of the last update, not yet run (see [`StreamLearner::update_deferring_critic`]):
/// what `value_step` needs besides the critic, whose forward slots of s and s' are still cached.
#[derive(Debug, Clone, Copy)]
struct CriticOwed {
    slots: [usize; 2],
    delta: f32,
    done: bool,
}

/// The weights a learner starts from: `cfg.pretrained` if set (a checkpoint without a critic gets a
/// fresh one), else sparse init (docs/algorithms/stream-ac.md (S4)) from `Role::Init` streams 0 (actor) and 1 (critic).
pub fn initial_weights(cfg: &LearnerConfig, arch: &Arch, seed: u64) -> Result<(Vec<f32>, Vec<f32>), LearnerError> {
    Ok(match &cfg.pretrained {
        Some(path) => {
            let ck = load_checkpoint(path, arch)?;
            let critic = ck.critic.unwrap_or_else(|| {
                tracing::warn!("{}: no critic in the checkpoint; starting a fresh critic", path.display());
                init_critic(arch, cfg.sparsity, &mut rng_for(seed, Role::Init, 1))
            });
            (ck.actor, critic)
        }
        None => (
            init_actor(arch, cfg.sparsity, cfg.log_std_init, &mut rng_for(seed, Role::Init, 0)),
            init_critic(arch, cfg.sparsity, &mut rng_for(seed, Role::Init, 1)),
        ),
    })
}

impl StreamLearner {
    /// A learner for `cfg` on networks of `arch`: loads `cfg.pretrained` if set (a checkpoint without a
    /// critic gets a fresh one), else sparse-initialises both networks from `Role::Init` streams 0
    /// (actor) and 1 (critic). Runs the config's ISA (`learner.isa`), an error if this CPU lacks it.
    pub fn new(cfg: &LearnerConfig, arch: Arch, seed: u64) -> Result<Self, LearnerError> {
        Self::with_isa(cfg, arch, seed, cfg.isa.checked()?)
    }

    /// As [`Self::new`] on a given (supported) ISA.
    pub fn with_isa(cfg: &LearnerConfig, arch: Arch, seed: u64, isa: Isa) -> Result<Self, LearnerError> {
        if arch.hidden != cfg.hidden || arch.hidden_layers != cfg.hidden_layers {
            return Err(LearnerError::Arch(format!(
                "architecture has {}×{} hidden units, the config {}×{}",
                arch.hidden_layers, arch.hidden, cfg.hidden_layers, cfg.hidden
            )));
        }
        let isa = isa.checked()?;
        let method = cfg.method;
        if method == Method::AdaptiveObGdCbp && arch.layer_norm.is_on() {
            return Err(LearnerError::Arch(
                "CBP on LayerNorm networks is not defined (SEED passes no ln_layer)".into(),
            ));
        }
        if method == Method::AdaptiveObGdCbp && !arch.is_paper_shape() {
            // docs/algorithms/cbp.md's utilities are written for tanh features and the log-std head.
            return Err(LearnerError::Arch(
                "CBP runs tanh networks with the log-std head only (learner.activation, learner.policy_head)".into(),
            ));
        }
        let (actor_params, critic_params) = initial_weights(cfg, &arch, seed)?;
        let obgd = |kappa| ObGd { lr: cfg.lr(), gamma: cfg.gamma, lambda: cfg.lambda, kappa };
        let adaptive = |kappa| AdaptiveObGd { base: obgd(kappa), beta2: cfg.beta2, eps: cfg.eps, counter: 0 };
        let adam = AdamTd0 {
            lr: cfg.lr(),
            beta1: cfg.adam.beta1,
            beta2: cfg.adam.beta2,
            eps: cfg.adam.eps,
            grad_clip: cfg.adam.grad_clip,
            t: 0,
        };
        let (policy_opt, value_opt, kind) = match method {
            Method::ObGd => {
                (Optimizer::ObGd(obgd(cfg.kappa_policy)), Optimizer::ObGd(obgd(cfg.kappa_value)), StateKind::ObGd)
            }
            Method::AdaptiveObGd | Method::AdaptiveObGdCbp | Method::AdaptiveObGdLn => (
                Optimizer::AdaptiveObGd(adaptive(cfg.kappa_policy)),
                Optimizer::AdaptiveObGd(adaptive(cfg.kappa_value)),
                StateKind::AdaptiveObGd,
            ),
            Method::Adam => (Optimizer::Adam(adam), Optimizer::Adam(adam), StateKind::Adam),
            Method::Ppo | Method::PpoNoWarmStart => {
                return Err(LearnerError::Arch(format!(
                    "method {} is batch PPO, not a stream learner (use learner_proc::ppo_stream)",
                    method.name()
                )));
            }
        };
        let (actor_layout, critic_layout) = (Layout::new(&arch, Net::Actor), Layout::new(&arch, Net::Critic));
        let cbp = |layout: &Layout, index| {
            (method == Method::AdaptiveObGdCbp).then(|| {
                let p = CbpParams {
                    utility: cfg.cbp.utility,
                    replacement_rate: cfg.cbp.replacement_rate,
                    maturity: cfg.cbp.maturity,
                    decay: cfg.cbp.decay,
                };
                Cbp::new(p, layout, rng_for(seed, Role::Cbp, index))
            })
        };
        let actor_cbp = cbp(&actor_layout, 0);
        let critic_cbp = cbp(&critic_layout, 1);
        let partner = if cfg.threads >= 2 { Some(Partner::new().map_err(LearnerError::Thread)?) } else { None };
        let a = arch.act_dim;
        let head_width = actor_layout.out_dim();
        Ok(Self {
            method,
            arch,
            isa,
            seed,
            gamma: cfg.gamma,
            entropy_coeff: cfg.entropy_coeff(),
            residual_critic: cfg.adam.residual_critic,
            accumulate_log_std_grad: cfg.adam.accumulate_logstd_grad,
            actor: Network::new(actor_layout, isa, actor_params, kind, actor_cbp),
            critic: Network::new(critic_layout, isa, critic_params, kind, critic_cbp),
            policy_opt,
            value_opt,
            rng: rng_for(seed, Role::Learner, 0),
            obs_norm: cfg.normalize_obs.then(|| ObsNormalizer::new(arch.obs_dim)),
            reward_scale: cfg.scale_reward.then(|| RewardScaler::new(cfg.gamma)),
            steps: 0,
            delta_sign: 1.0,
            partner,
            prepared: None,
            critic_owed: None,
            buf: Buffers {
                act_input: vec![0.0; arch.obs_dim],
                s: vec![0.0; arch.obs_dim],
                s_next: vec![0.0; arch.obs_dim],
                g_mean: vec![0.0; a],
                g_log_std: vec![0.0; a],
                g_head: vec![0.0; head_width],
                actor_replaced: Vec::new(),
                critic_replaced: Vec::new(),
                prepared_obs: vec![0.0; arch.obs_dim],
                prepared_action: vec![0.0; a],
            },
        })
    }

    /// Sample `a ~ π(·|obs)` under the current weights with the learner's `Role::Learner` stream
    /// (through [`Gaussian::sample`], as eval does); `out` gets the unclipped action. With two threads
    /// the critic's forward pass of `obs` is computed alongside, for the coming [`Self::update`].
    pub fn act(&mut self, obs: &[f32], out: &mut [f32]) {
        assert!(obs.len() == self.arch.obs_dim && out.len() == self.arch.act_dim, "act: observation/action length");
        let _ftz = FlushDenormals::new();
        match &mut self.obs_norm {
            Some(n) => n.normalize(obs, &mut self.buf.act_input),
            None => self.buf.act_input.copy_from_slice(obs),
        }
        let Self { actor, critic, partner, buf, rng, .. } = self;
        let speculate = partner.is_some();
        let input = &buf.act_input[..];
        join(
            partner.as_mut(),
            || {
                let [slot] = actor.forward([input]);
                actor.observe_cbp(slot); // CBP's forward hook sees sampling passes (docs/algorithms/cbp.md (C1))
                actor.head(slot).sample(rng, out);
            },
            || {
                if speculate {
                    critic.forward([input]);
                }
            },
        );
    }

    /// Whether [`Self::prepare`] and [`Self::update_deferring_critic`] may move work out of the
    /// update the world waits for: on one thread (the partner's speculative critic pass would take
    /// the forward slots an owed critic step reads) and without observation normalisation.
    pub fn can_prepare(&self) -> bool {
        self.partner.is_none() && self.obs_norm.is_none()
    }

    /// Run the critic's step that [`Self::update_deferring_critic`] left owed, if any, and return
    /// what it did. Every reader of the critic runs it first, so the owed step is never observable.
    pub fn settle(&mut self) -> Option<NetUpdate> {
        let owed = self.critic_owed.take()?;
        let _ftz = FlushDenormals::new();
        let Self { critic, value_opt, buf, gamma, residual_critic, .. } = self;
        let replaced = &mut buf.critic_replaced;
        Some(value_step(critic, value_opt, owed.slots, owed.delta, owed.done, *gamma, *residual_critic, replaced))
    }

    /// The work of the coming update on `(obs, action)` that needs neither its reward nor its next
    /// observation, for the time the world steps on `action`: the critic's owed step, then the
    /// critic's forward pass of `obs` (V(s) of the coming update; it applies that step on the way),
    /// and for ObGD the actor's trace `z ← γλ·z + ∇log π(action|obs)` (no δ in it, docs/algorithms/obgd.md (O1)–(O5);
    /// the log-std's term waits for sign(δ)). Not the softplus head's actor: its entropy term, which
    /// needs sign(δ), reaches every weight through `p` (docs/algorithms/stream-ac.md (S13)). The coming
    /// [`Self::update`] must be on `(obs, action)`. The bits are those of an unprepared update. A no-op unless [`Self::can_prepare`].
    pub fn prepare(&mut self, obs: &[f32], action: &[f32]) {
        assert!(
            obs.len() == self.arch.obs_dim && action.len() == self.arch.act_dim,
            "prepare: observation/action length"
        );
        assert!(self.prepared.is_none(), "prepare: the previous prepared update has not run");
        if !self.can_prepare() {
            return;
        }
        self.settle();
        let _ftz = FlushDenormals::new();
        let Self { actor, critic, buf, policy_opt, .. } = self;
        critic.forward([obs]);
        let Optimizer::ObGd(o) = policy_opt else { return };
        if self.arch.policy_head != PolicyHead::LogStd {
            return;
        }
        let [pi] = actor.forward([obs]); // act's pass, from the cache
        actor.head(pi).log_prob_grad(action, &mut buf.g_mean, &mut buf.g_log_std);
        let actor_norm = actor.trace_step(pi, &buf.g_mean, None, o.rule());
        buf.prepared_obs.copy_from_slice(obs);
        buf.prepared_action.copy_from_slice(action);
        self.prepared = Some(Prepared { actor_version: self.actor.state.version, actor_norm });
    }

    /// One Stream-AC update on transition `t` (docs/algorithms/stream-ac.md (S5)–(S8); `t.action` is the policy's
    /// unclipped, unmasked action). Exact in any call order: forward passes cached by [`Self::act`] are reused
    /// only for the same input under the same weights.
    pub fn update(&mut self, t: &Transition) -> UpdateInfo {
        self.update_inner(t, false)
    }

    /// [`Self::update`], but the critic's step (it needs δ, not the world) is left owed until
    /// [`Self::settle`], [`Self::prepare`] or any reader of the critic runs it: learner-proc answers
    /// the world after the actor's step and settles the critic while the world steps. Same bits as
    /// [`Self::update`]; the result's `critic` part is left at its default. Plain [`Self::update`]
    /// unless [`Self::can_prepare`].
    pub fn update_deferring_critic(&mut self, t: &Transition) -> UpdateInfo {
        let defer = self.can_prepare();
        self.update_inner(t, defer)
    }

    fn update_inner(&mut self, t: &Transition, defer_critic: bool) -> UpdateInfo {
        let arch = self.arch;
        assert!(
            t.obs.len() == arch.obs_dim && t.next_obs.len() == arch.obs_dim && t.action.len() == arch.act_dim,
            "update: transition lengths"
        );
        self.settle();
        let _ftz = FlushDenormals::new();
        let done = t.terminated || t.truncated;
        // docs/algorithms/stream-ac.md (S9), (S10), off by default.
        let reward = match &mut self.reward_scale {
            Some(r) => r.scale(t.reward, done),
            None => t.reward,
        };
        match &mut self.obs_norm {
            Some(n) => {
                n.normalize(t.obs, &mut self.buf.s);
                n.normalize(t.next_obs, &mut self.buf.s_next);
            }
            None => {
                self.buf.s.copy_from_slice(t.obs);
                self.buf.s_next.copy_from_slice(t.next_obs);
            }
        }
        // A prepared actor (ObGD, see `prepare`) has its trace done but the log-std's: only the norm
        // so far is carried over.
        let prepared = self.prepared.take();
        if let Some(p) = prepared {
            assert!(
                same_bits(&self.buf.prepared_obs, &self.buf.s)
                    && same_bits(&self.buf.prepared_action, t.action)
                    && p.actor_version == self.actor.state.version,
                "update: not the transition that was prepared"
            );
        }
        let traced = prepared.map(|p| p.actor_norm);
        let Self { actor, critic, partner, buf, policy_opt, value_opt, .. } = self;
        let (s, s_next) = (&buf.s[..], &buf.s_next[..]);

        // π(·|s), V(s), V(s') under the current weights.
        let ([pi], [vs, vs_next]) = join(partner.as_mut(), || actor.forward([s]), || critic.forward([s, s_next]));
        let (v_s, v_next) = (critic.acts(vs).out[0], critic.acts(vs_next).out[0]);

        // δ = r + γ·V(s')·done_mask − V(s), done = terminated or truncated: no bootstrap at a time limit.
        let done_mask = if done { 0.0 } else { 1.0 };
        let delta = (reward + self.gamma * v_next * done_mask) - v_s;

        // Both networks step on the same δ, from gradients taken before either update (policy first
        // in SEED; the order does not matter as they share nothing).
        let policy = PolicyStep {
            action: t.action,
            delta: self.delta_sign * delta,
            done,
            entropy_coeff: self.entropy_coeff,
            accumulate_log_std_grad: self.accumulate_log_std_grad,
        };
        let (gamma, residual) = (self.gamma, self.residual_critic);
        let grads = HeadGrads { mean: &mut buf.g_mean, ln_std: &mut buf.g_log_std, head: &mut buf.g_head };
        let (actor_replaced, critic_replaced) = (&mut buf.actor_replaced, &mut buf.critic_replaced);
        let policy_half = || policy_step(actor, policy_opt, pi, &policy, traced, grads, actor_replaced);
        let mut value_half =
            || value_step(critic, value_opt, [vs, vs_next], delta, done, gamma, residual, critic_replaced);
        let (actor_info, critic_info) = match partner.as_mut() {
            Some(p) => p.join(policy_half, value_half),
            None if defer_critic => {
                self.critic_owed = Some(CriticOwed { slots: [vs, vs_next], delta, done });
                (policy_half(), NetUpdate::default())
            }
            // One thread: the critic's backward right after its forward and the actor's right before
            // the next `act`, so that each network's arrays are touched twice while still in cache.
            None => {
                let c = value_half();
                (policy_half(), c)
            }
        };
        self.steps += 1;
        UpdateInfo { delta, value: v_s, next_value: v_next, reward, actor: actor_info, critic: critic_info }
    }

    /// The actor's current weights (the pending step applied first).
    pub fn actor_params(&mut self) -> &[f32] {
        let _ftz = FlushDenormals::new();
        self.actor.flush();
        &self.actor.state.params
    }

    /// The critic's current weights (an owed and the pending step applied first).
    pub fn critic_params(&mut self) -> &[f32] {
        self.settle();
        let _ftz = FlushDenormals::new();
        self.critic.flush();
        &self.critic.state.params
    }

    /// The actor's full state (weights, trace, moments, CBP), pending step applied.
    pub fn actor_state(&mut self) -> &NetState {
        let _ftz = FlushDenormals::new();
        self.actor.flush();
        &self.actor.state
    }

    /// The critic's full state, an owed and the pending step applied.
    pub fn critic_state(&mut self) -> &NetState {
        self.settle();
        let _ftz = FlushDenormals::new();
        self.critic.flush();
        &self.critic.state
    }

    /// The complete state, as it is (a pending step stays pending, so saving changes nothing).
    pub fn state(&self) -> StreamLearnerState {
        assert!(
            self.prepared.is_none() && self.critic_owed.is_none(),
            "state: taken inside a prepared update or with the critic's step owed (settle first)"
        );
        StreamLearnerState {
            method: self.method,
            arch_id: self.arch.id(),
            actor: self.actor.state.clone(),
            critic: self.critic.state.clone(),
            policy_opt: self.policy_opt,
            value_opt: self.value_opt,
            rng: self.rng.clone(),
            obs_norm: self.obs_norm.clone(),
            reward_scale: self.reward_scale.clone(),
            steps: self.steps,
        }
    }

    /// Continue from [`Self::state`] of a learner of the same config; errors name what differs.
    pub fn restore(&mut self, s: StreamLearnerState) -> Result<(), LearnerError> {
        let mismatch = |what: String| Err(LearnerError::Arch(format!("resume state: {what}")));
        if s.method != self.method {
            return mismatch(format!("saved by method {}, this run uses {}", s.method.name(), self.method.name()));
        }
        if s.arch_id != self.arch.id() {
            return mismatch(format!("architecture {:#018x}, this run has {:#018x}", s.arch_id, self.arch.id()));
        }
        if s.obs_norm.is_some() != self.obs_norm.is_some() || s.reward_scale.is_some() != self.reward_scale.is_some() {
            return mismatch("observation normalisation / reward scaling differ from the config".into());
        }
        self.actor.set_state(s.actor).or_else(|e| mismatch(format!("actor: {e}")))?;
        self.critic.set_state(s.critic).or_else(|e| mismatch(format!("critic: {e}")))?;
        self.policy_opt = s.policy_opt;
        self.value_opt = s.value_opt;
        self.rng = s.rng;
        self.obs_norm = s.obs_norm;
        self.reward_scale = s.reward_scale;
        self.steps = s.steps;
        self.prepared = None;
        self.critic_owed = None;
        Ok(())
    }

    /// Whether every parameter of both networks is finite (the pending step applied). A scan of both
    /// networks, done at checkpoints and snapshots; between them a non-finite weight shows up as a
    /// non-finite action or TD error at the next step, since NaN and ±inf reach every output.
    pub fn weights_finite(&mut self) -> Result<(), &'static str> {
        if !self.actor_params().iter().all(|w| w.is_finite()) {
            return Err("actor weight");
        }
        if !self.critic_params().iter().all(|w| w.is_finite()) {
            return Err("critic weight");
        }
        Ok(())
    }

    /// Test hook of the divergence guard: make one critic weight NaN, as a diverging update would.
    #[doc(hidden)]
    pub fn poison_for_testing(&mut self) {
        self.settle();
        self.critic.flush();
        self.critic.state.params[0] = f32::NAN;
        self.critic.state.version += 1;
    }

    /// The two optimizers (policy, value).
    pub fn optimizers(&self) -> (&Optimizer, &Optimizer) {
        (&self.policy_opt, &self.value_opt)
    }

    /// CBP units replaced by the last update (actor, critic).
    pub fn last_replacements(&self) -> (&[Replacement], &[Replacement]) {
        (&self.buf.actor_replaced, &self.buf.critic_replaced)
    }

    /// Save actor and critic as a safetensors checkpoint (Agent state-dict names) with the method,
    /// seed and step count as metadata.
    pub fn save(&mut self, path: &Path) -> Result<(), LearnerError> {
        self.settle();
        let meta = BTreeMap::from([
            ("streamrl.method".to_string(), self.method.name().to_string()),
            ("streamrl.seed".to_string(), self.seed.to_string()),
            ("streamrl.step".to_string(), self.steps.to_string()),
            ("streamrl.arch_id".to_string(), format!("{:#018x}", self.arch.id())),
        ]);
        let _ftz = FlushDenormals::new();
        self.actor.flush();
        self.critic.flush();
        save_checkpoint(path, &self.arch, &self.actor.state.params, Some(&self.critic.state.params), &meta)?;
        Ok(())
    }

    /// Architecture.
    pub fn arch(&self) -> Arch {
        self.arch
    }

    /// Method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The ISA the kernels run.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Updates done.
    pub fn step_count(&self) -> u64 {
        self.steps
    }

    /// With observation normalisation on (docs/algorithms/stream-ac.md (S9), (S10)), its current statistics as `(mean,
    /// 1/√(var + ε))` per observation dimension, so a frozen copy of the policy (eval-proc) sees what the learner sees.
    pub fn obs_normalization(&self) -> Option<(Vec<f32>, Vec<f32>)> {
        self.obs_norm.as_ref().map(|n| {
            let mean = n.stats.mean.iter().map(|&m| m as f32).collect();
            let inv_std = n.stats.var.iter().map(|&v| (1.0 / (v + n.eps).sqrt()) as f32).collect();
            (mean, inv_std)
        })
    }

    /// Test hook of the reference comparison (`crate::reference`): the policy the last [`Self::act`]
    /// sampled from, read from its cached forward pass (nothing is applied).
    #[cfg(test)]
    pub(crate) fn last_act_policy(&self) -> Gaussian<'_> {
        let slot = self.actor.find(&self.buf.act_input).expect("act's forward pass is cached");
        self.actor.head(slot)
    }

    /// Test hook, a test of the learning tests: from now on the policy steps on `−δ` (its advantage
    /// estimate flipped; the critic is untouched), which must make learning fail. Never used outside tests,
    /// and not part of [`StreamLearnerState`]: a restored learner steps on `δ` again.
    #[doc(hidden)]
    pub fn negate_delta_for_testing(&mut self) {
        self.delta_sign = -self.delta_sign;
    }
}

/// The actor's gradient buffers of one policy step.
struct HeadGrads<'a> {
    /// ∂/∂μ.
    mean: &'a mut [f32],
    /// ∂/∂ln σ, which for the log-std head is its gradient.
    ln_std: &'a mut [f32],
    /// `[∂/∂μ ; ∂/∂p]` of the softplus head.
    head: &'a mut [f32],
}

impl HeadGrads<'_> {
    /// Where the gradient with respect to μ and ln σ (the same for both heads: (S3), (S6), (A3))
    /// goes: for the log-std head, μ's through the network and ln σ's into `actor_logstd`; for the
    /// softplus head, `[∂/∂μ ; ∂/∂p]` with `∂ln σ/∂p = sigmoid(p)/σ` all through the network
    /// (docs/algorithms/stream-ac.md (S13)). Returns (gradient at the head output, log-std gradient).
    fn through_head(&mut self, policy: Gaussian) -> (&[f32], Option<&[f32]>) {
        match policy.scale {
            Scale::LogStd(_) => (&*self.mean, Some(&*self.ln_std)),
            Scale::Softplus(_) => {
                policy.scale_grad(self.ln_std);
                let (mean, p) = self.head.split_at_mut(self.mean.len());
                mean.copy_from_slice(self.mean);
                p.copy_from_slice(self.ln_std);
                (&*self.head, None)
            }
        }
    }
}

/// The policy step (docs/algorithms/stream-ac.md (S5)–(S8)): trace `z_θ ← γλ z_θ + ∇log π(a|s) + c·sign(δ)·∇H` and ObGD
/// / AdaptiveObGD step on it, or Adam on `−δ·log π(a|s) − c·sign(δ)·H` (docs/algorithms/adam.md), under either
/// policy head ((S3), (S13)). `traced` is set when [`StreamLearner::prepare`] has traced all but the log-std
/// (ObGD with the log-std head; its Σ|z| so far).
fn policy_step(
    actor: &mut Network,
    opt: &mut Optimizer,
    slot: usize,
    p: &PolicyStep,
    traced: Option<f64>,
    mut g: HeadGrads,
    replaced: &mut Vec<Replacement>,
) -> NetUpdate {
    replaced.clear();
    // SEED's update_params evaluates π(·|s) once more: CBP's forward hook sees that pass too.
    actor.observe_cbp(slot);
    actor.head(slot).log_prob_grad(p.action, g.mean, g.ln_std);
    // ∇H is 1 for every ln σ and 0 for μ (S3); the softplus head takes it on through p (S13).
    let entropy = p.entropy_coeff * sign(p.delta);
    match opt {
        Optimizer::ObGd(o) => {
            g.ln_std.iter_mut().for_each(|g| *g += entropy);
            let norm = match traced {
                None => {
                    let (g_out, g_log_std) = g.through_head(actor.head(slot));
                    actor.trace_step(slot, g_out, g_log_std, o.rule())
                }
                Some(n) => n + actor.log_std_trace(g.ln_std, o.rule()),
            };
            let step = o.step_size(p.delta, norm);
            let replacements = actor.cbp_replace(replaced);
            actor.defer(o.pending(step, p.delta, p.done));
            NetUpdate { step_size: step, norm, replacements }
        }
        Optimizer::AdaptiveObGd(o) => {
            g.ln_std.iter_mut().for_each(|g| *g += entropy);
            let c = o.begin_step(p.delta);
            let (g_out, g_log_std) = g.through_head(actor.head(slot));
            let norm = actor.trace_step(slot, g_out, g_log_std, AdaptiveObGd::rule(c));
            let step = o.step_size(p.delta, norm);
            // CBP between the gradient and the optimizer step (docs/algorithms/cbp.md (C5)).
            let replacements = actor.cbp_replace(replaced);
            actor.defer(o.pending(&c, step, p.done));
            NetUpdate { step_size: step, norm, replacements }
        }
        Optimizer::Adam(o) => {
            // ∂loss/∂μ = −δ·(a−μ)/σ²;  ∂loss/∂ln σ = −δ·((a−μ)²/σ² − 1) − c·sign(δ)
            g.mean.iter_mut().for_each(|g| *g *= -p.delta);
            g.ln_std.iter_mut().for_each(|g| *g = -p.delta * *g - entropy);
            let (g_out, g_log_std) = g.through_head(actor.head(slot));
            let mut norm2 = actor.adam_backward(&[(slot, g_out)]);
            if let Some(g_log_std) = g_log_std {
                let acc = actor.adam_log_std_grad_mut();
                for (a, g) in acc.iter_mut().zip(g_log_std.iter()) {
                    // As coded: actor_logstd.grad is never zeroed, so it keeps the last (clipped) gradient.
                    *a = if p.accumulate_log_std_grad { *a + g } else { *g };
                }
                norm2 += acc.iter().map(|&g| g as f64 * g as f64).sum::<f64>();
            }
            actor.adam_scale(o.clip_coef(norm2));
            let c = o.begin_step();
            actor.defer(Pending::Adam(c));
            NetUpdate { step_size: c.step_size, norm: norm2.sqrt(), replacements: 0 }
        }
    }
}

/// The value step: trace `z_V ← γλ z_V + ∇V(s)` (semi-gradient, docs/algorithms/stream-ac.md (S5)–(S8)) and ObGD /
/// AdaptiveObGD on it, or Adam on `½δ²` (docs/algorithms/adam.md; as coded through `V(s')` too unless `residual` is
/// off).
#[allow(clippy::too_many_arguments)]
fn value_step(
    critic: &mut Network,
    opt: &mut Optimizer,
    [s, s_next]: [usize; 2],
    delta: f32,
    done: bool,
    gamma: f32,
    residual: bool,
    replaced: &mut Vec<Replacement>,
) -> NetUpdate {
    replaced.clear();
    // SEED evaluates critic(s), then critic(s'): both forward hooks fire.
    critic.observe_cbp(s);
    critic.observe_cbp(s_next);
    match opt {
        Optimizer::ObGd(o) => {
            let norm = critic.trace_step(s, &[1.0], None, o.rule());
            let step = o.step_size(delta, norm);
            let replacements = critic.cbp_replace(replaced);
            critic.defer(o.pending(step, delta, done));
            NetUpdate { step_size: step, norm, replacements }
        }
        Optimizer::AdaptiveObGd(o) => {
            let c = o.begin_step(delta);
            let norm = critic.trace_step(s, &[1.0], None, AdaptiveObGd::rule(c));
            let step = o.step_size(delta, norm);
            let replacements = critic.cbp_replace(replaced);
            critic.defer(o.pending(&c, step, done));
            NetUpdate { step_size: step, norm, replacements }
        }
        Optimizer::Adam(o) => {
            // ∂(½δ²)/∂θ = δ·∂δ/∂θ = −δ·∇V(s) [+ δ·γ·mask·∇V(s')]
            let g_s = [-delta];
            let g_next = [delta * gamma];
            let norm2 = if residual && !done {
                critic.adam_backward(&[(s, &g_s), (s_next, &g_next)])
            } else {
                critic.adam_backward(&[(s, &g_s)])
            };
            critic.adam_scale(o.clip_coef(norm2));
            let c = o.begin_step();
            critic.defer(Pending::Adam(c));
            NetUpdate { step_size: c.step_size, norm: norm2.sqrt(), replacements: 0 }
        }
    }
}
