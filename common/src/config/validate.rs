//! Value ranges, checked when a config is read and before any process starts (docs/config.md), one
//! function per section; every error names the file and the field.

use std::path::Path;

use nn::{Activation, LayerNorm, PolicyHead};

use super::{
    CheckpointConfig, ConfigError, EvalConfig, LearnerConfig, Method, Perturbation, PipelineConfig, PretrainConfig,
    RunConfig, SupervisorConfig, TaskName, ppo::check_target_kl,
};

/// Range checks whose errors name the config file and the field.
struct Checks<'a> {
    path: &'a Path,
}

impl Checks<'_> {
    fn invalid(&self, field: &str, message: String) -> ConfigError {
        ConfigError::invalid(self.path, field, message)
    }

    /// A probability or a decay.
    fn unit(&self, field: &str, v: f32) -> Result<(), ConfigError> {
        if v.is_finite() && (0.0..=1.0).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(field, format!("expected a number in [0, 1], got {v}")))
        }
    }

    fn positive(&self, field: &str, v: f32) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("expected a positive number, got {v}")))
        }
    }

    /// A sane range (docs/config.md): it excludes values no experiment means, which would only break
    /// later as overflows or NaNs deep inside a process.
    fn within(&self, field: &str, v: f32, lo: f32, hi: f32) -> Result<(), ConfigError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(field, format!("expected a number in [{lo}, {hi}], got {v}")))
        }
    }

    fn at_most(&self, field: &str, v: u64, hi: u64, unit: &str) -> Result<(), ConfigError> {
        if v <= hi { Ok(()) } else { Err(self.invalid(field, format!("expected at most {hi} {unit}, got {v}"))) }
    }
}

impl RunConfig {
    /// Check value ranges; errors name the field.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Checks { path };
        if self.experiment.is_empty() || self.experiment.contains(['/', '\\']) || self.experiment.starts_with('.') {
            return Err(c.invalid("experiment", format!("expected a plain directory name, got {:?}", self.experiment)));
        }
        if self.steps == 0 {
            return Err(c.invalid("steps", "expected a positive number of stream steps".into()));
        }
        self.validate_task(&c)?;
        validate_learner(&self.learner, &c)?;
        validate_eval(&self.eval, &c)?;
        validate_checkpoint(&self.checkpoint, &c)?;
        validate_pipeline(&self.pipeline, &c)?;
        validate_supervisor(&self.supervisor, &c)?;
        self.validate_perturbations(&c)
    }

    /// The task's own fields: an external world needs its command and takes only the perturbations
    /// that act on actions; a built-in task takes none of an external world's fields.
    fn validate_task(&self, c: &Checks) -> Result<(), ConfigError> {
        let t = &self.task;
        if t.max_episode_steps() == 0 && t.name != TaskName::External {
            return Err(c.invalid("task.max_episode_steps", "expected a positive episode length".into()));
        }
        if t.name != TaskName::External {
            for (field, set) in [
                ("task.command", !t.command.is_empty()),
                ("task.obs_dim", t.obs_dim.is_some()),
                ("task.act_dim", t.act_dim.is_some()),
            ] {
                if set {
                    return Err(
                        c.invalid(field, format!("only for name = \"external\"; {} has its own", t.name.name()))
                    );
                }
            }
            return Ok(());
        }
        if t.command.is_empty() || t.command[0].is_empty() {
            return Err(c.invalid(
                "task.command",
                "expected the world's program and arguments, e.g. [\"python\", \"-m\", \"streamrl_world\", \"Pendulum-v1\"]"
                    .into(),
            ));
        }
        for (field, v, max) in
            [("task.obs_dim", t.obs_dim, crate::wire::MAX_OBS), ("task.act_dim", t.act_dim, crate::wire::MAX_ACT)]
        {
            if let Some(v) = v
                && !(1..=max).contains(&v)
            {
                return Err(c.invalid(field, format!("expected 1 to {max} (the wire's limit), got {v}")));
            }
        }
        for (i, p) in self.scenario.perturbations.iter().enumerate() {
            if !matches!(p, Perturbation::ActionMask { .. } | Perturbation::ActionScale { .. }) {
                return Err(c.invalid(
                    &format!("scenario.perturbations[{i}].kind"),
                    "an external world takes only action-mask and action-scale (the others change its physics)".into(),
                ));
            }
        }
        Ok(())
    }

    /// Each perturbation's window, indices (within the task's actions) and magnitude.
    fn validate_perturbations(&self, c: &Checks) -> Result<(), ConfigError> {
        let act_dim = self.task.dims().1;
        for (i, p) in self.scenario.perturbations.iter().enumerate() {
            let field = |f: &str| format!("scenario.perturbations[{i}].{f}");
            if let Some(end) = p.end()
                && end <= p.start()
            {
                return Err(c.invalid(&field("end"), format!("expected end > start ({}), got {end}", p.start())));
            }
            if p.start() > 1_000_000_000_000 {
                return Err(
                    c.invalid(&field("start"), format!("expected a stream step of at most 1e12, got {}", p.start()))
                );
            }
            match p {
                Perturbation::ActionMask { indices, .. } | Perturbation::ActionScale { indices, .. }
                    if indices.is_empty() =>
                {
                    return Err(c.invalid(&field("indices"), "expected at least one action index".into()));
                }
                _ => {}
            }
            if let Perturbation::ActionMask { indices, .. }
            | Perturbation::ActionScale { indices, .. }
            | Perturbation::MotorStrength { indices, .. } = p
                && act_dim > 0
                && let Some(&k) = indices.iter().find(|&&k| k >= act_dim)
            {
                return Err(c.invalid(
                    &field("indices"),
                    format!(
                        "index {k} is out of range: {} has {act_dim} actions (0..={})",
                        self.task.name.name(),
                        act_dim - 1
                    ),
                ));
            }
            match p {
                Perturbation::ActionScale { factor, .. } | Perturbation::MotorStrength { factor, .. } => {
                    c.within(&field("factor"), *factor, 0.0, 100.0)?
                }
                Perturbation::GroundFriction { friction, .. } => {
                    c.within(&field("friction"), *friction, -10.0, 10.0)?
                }
                Perturbation::GoalOffset { offset, .. } => {
                    for v in offset {
                        c.within(&field("offset"), *v, -100.0, 100.0)?;
                    }
                }
                Perturbation::PayloadMass { mass, .. } => c.within(&field("mass"), *mass, 0.0, 1000.0)?,
                Perturbation::ActionMask { .. } => {}
            }
        }
        Ok(())
    }
}

/// `[learner]` with its `cbp`, `adam` and (for the PPO methods) `ppo` tables.
fn validate_learner(l: &LearnerConfig, c: &Checks) -> Result<(), ConfigError> {
    c.unit("learner.gamma", l.gamma)?;
    c.unit("learner.lambda", l.lambda)?;
    c.unit("learner.beta2", l.beta2)?;
    c.unit("learner.sparsity", l.sparsity)?;
    c.unit("learner.cbp.replacement_rate", l.cbp.replacement_rate)?;
    c.unit("learner.cbp.decay", l.cbp.decay)?;
    c.unit("learner.adam.beta1", l.adam.beta1)?;
    c.unit("learner.adam.beta2", l.adam.beta2)?;
    c.positive("learner.lr", l.lr())?;
    c.positive("learner.kappa_policy", l.kappa_policy)?;
    c.positive("learner.kappa_value", l.kappa_value)?;
    c.positive("learner.eps", l.eps)?;
    c.positive("learner.adam.eps", l.adam.eps)?;
    c.positive("learner.adam.grad_clip", l.adam.grad_clip)?;
    c.within("learner.lr", l.lr(), 0.0, 10.0)?;
    c.within("learner.kappa_policy", l.kappa_policy, 0.0, 1000.0)?;
    c.within("learner.kappa_value", l.kappa_value, 0.0, 1000.0)?;
    c.within("learner.eps", l.eps, 0.0, 1.0)?;
    c.within("learner.adam.eps", l.adam.eps, 0.0, 1.0)?;
    c.within("learner.adam.grad_clip", l.adam.grad_clip, 0.0, 1e6)?;
    c.within("learner.entropy_coeff", l.entropy_coeff(), 0.0, 100.0)?;
    c.within("learner.log_std_init", l.log_std_init, -20.0, 5.0)?;
    if l.hidden == 0 || l.hidden > 4096 {
        return Err(c.invalid("learner.hidden", format!("expected a width in 1..=4096, got {}", l.hidden)));
    }
    if !(1..=2).contains(&l.threads) {
        return Err(c.invalid("learner.threads", format!("expected 1 or 2, got {}", l.threads)));
    }
    validate_learner_ppo(l, c)?;
    if l.hidden_layers == 0 || l.hidden_layers > 16 {
        return Err(c.invalid("learner.hidden_layers", format!("expected 1..=16 layers, got {}", l.hidden_layers)));
    }
    c.at_most("learner.cbp.maturity", l.cbp.maturity.into(), 100_000_000, "steps")?;
    validate_network_shape(l, c)
}

/// `learner.activation`, `learner.layer_norm` and `learner.policy_head` (docs/algorithms/stream-ac.md
/// (S11), (S12), (S13)): what the method's networks can have.
fn validate_network_shape(l: &LearnerConfig, c: &Checks) -> Result<(), ConfigError> {
    let m = l.method;
    if m.layer_norm() && l.layer_norm() == LayerNorm::None {
        return Err(c.invalid(
            "learner.layer_norm",
            format!("`none` contradicts learner.method = \"{}\", whose networks carry LayerNorm", m.name()),
        ));
    }
    // Batch PPO's minibatch passes and continual backprop's unit utilities are written for the paper's
    // tanh networks (docs/algorithms/ppo.md, docs/algorithms/cbp.md).
    let paper_only = m.is_ppo() || m == Method::AdaptiveObGdCbp;
    if paper_only && l.activation != Activation::Tanh {
        return Err(c.invalid(
            "learner.activation",
            format!("learner.method = \"{}\" runs tanh networks only, got \"{}\"", m.name(), l.activation.name()),
        ));
    }
    if m == Method::AdaptiveObGdCbp && l.layer_norm().is_on() {
        return Err(c.invalid(
            "learner.layer_norm",
            "continual backprop on LayerNorm networks is not defined (docs/algorithms/cbp.md); use \"none\"".into(),
        ));
    }
    if m.is_ppo() && l.layer_norm() == LayerNorm::Plain {
        return Err(c.invalid(
            "learner.layer_norm",
            format!(
                "learner.method = \"{}\" has no LayerNorm without gain and shift; use \"none\" or \"affine\"",
                m.name()
            ),
        ));
    }
    // The same for the softplus head: batch PPO's passes, its ratio and entropy, and CBP's utilities
    // of the last hidden layer are written for the log-std head.
    if paper_only && l.policy_head != PolicyHead::LogStd {
        return Err(c.invalid(
            "learner.policy_head",
            format!("learner.method = \"{}\" runs the log-std head only, got \"{}\"", m.name(), l.policy_head.name()),
        ));
    }
    Ok(())
}

/// `[learner.ppo]`: a written `target_kl` for every method, the whole table for the PPO methods.
fn validate_learner_ppo(l: &LearnerConfig, c: &Checks) -> Result<(), ConfigError> {
    if let Some(k) = l.ppo.target_kl {
        check_target_kl(k).map_err(|m| c.invalid("learner.ppo.target_kl", m))?;
    }
    if l.method.is_ppo() {
        let ppo = l.ppo_config();
        ppo.check().map_err(|(f, m)| c.invalid(&format!("learner.ppo.{f}"), m))?;
        // One stream: a rollout is `num_steps` transitions.
        if ppo.num_minibatches > ppo.num_steps {
            return Err(c.invalid(
                "learner.ppo.num_minibatches",
                format!(
                    "expected at most the rollout's {} transitions (learner.ppo.num_steps), got {}",
                    ppo.num_steps, ppo.num_minibatches
                ),
            ));
        }
    }
    Ok(())
}

fn validate_eval(e: &EvalConfig, c: &Checks) -> Result<(), ConfigError> {
    if e.episodes == 0 && (e.every > 0 || e.at_start) {
        return Err(c.invalid(
            "eval.episodes",
            "expected at least 1 episode (or set eval.every = 0 and eval.at_start = false)".into(),
        ));
    }
    if e.queue == 0 {
        return Err(c.invalid("eval.queue", "expected a queue of at least 1 snapshot".into()));
    }
    c.at_most("eval.episodes", e.episodes.into(), 100_000, "episodes")?;
    c.at_most("eval.queue", e.queue as u64, 1024, "snapshots")
}

fn validate_checkpoint(k: &CheckpointConfig, c: &Checks) -> Result<(), ConfigError> {
    if k.keep == 0 {
        return Err(c.invalid("checkpoint.keep", "expected at least 1 checkpoint kept".into()));
    }
    c.at_most("checkpoint.keep", k.keep as u64, 1000, "checkpoints")
}

fn validate_pipeline(p: &PipelineConfig, c: &Checks) -> Result<(), ConfigError> {
    c.at_most("pipeline.spin_us", p.spin_us.into(), 1_000_000, "µs (1 s) of spinning")?;
    c.at_most("pipeline.action_deadline_ms", p.action_deadline_ms.into(), 60_000, "ms (0: no deadline)")
}

fn validate_supervisor(s: &SupervisorConfig, c: &Checks) -> Result<(), ConfigError> {
    c.at_most("supervisor.max_restarts", s.max_restarts.into(), 1000, "restarts")?;
    c.at_most("supervisor.backoff_ms", s.backoff_ms, 600_000, "ms")?;
    let stall = s.stall_timeout;
    if !(stall == 0.0 || (1.0..=86_400.0).contains(&stall)) {
        return Err(
            c.invalid("supervisor.stall_timeout", format!("expected 0 (never) or 1 to 86400 seconds, got {stall}"))
        );
    }
    Ok(())
}

impl PretrainConfig {
    /// Check value ranges (after the PPO settings are filled); errors name the field.
    pub(super) fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Checks { path };
        if self.total_steps == 0 {
            return Err(c.invalid("total_steps", "expected a positive number of steps".into()));
        }
        if self.num_envs == 0 || self.num_envs > 65_536 {
            return Err(c.invalid("num_envs", format!("expected 1..=65536 worlds, got {}", self.num_envs)));
        }
        if self.checkpoint_every == 0 {
            return Err(c.invalid("checkpoint_every", "expected at least 1 iteration".into()));
        }
        if self.hidden == 0 || self.hidden_layers == 0 {
            return Err(c.invalid("hidden", "expected a positive width and layer count".into()));
        }
        if let Some(k) = self.ppo.target_kl {
            check_target_kl(k).map_err(|m| c.invalid("ppo.target_kl", m))?;
        }
        if !(self.log_std_init.is_finite() && (-20.0..=5.0).contains(&self.log_std_init)) {
            return Err(c.invalid("log_std_init", format!("expected a number in [-20, 5], got {}", self.log_std_init)));
        }
        if !(self.sparsity.is_finite() && (0.0..=1.0).contains(&self.sparsity)) {
            return Err(c.invalid("sparsity", format!("expected a number in [0, 1], got {}", self.sparsity)));
        }
        let ppo = self.ppo_config();
        ppo.check().map_err(|(f, m)| c.invalid(&format!("ppo.{f}"), m))?;
        let batch = self.num_envs * ppo.num_steps;
        if !batch.is_multiple_of(ppo.num_minibatches) {
            return Err(c.invalid(
                "ppo.num_minibatches",
                format!("{} does not divide the batch num_envs × num_steps = {batch}", ppo.num_minibatches),
            ));
        }
        Ok(())
    }
}
