//! The run configuration: one TOML file = one run (serde, `deny_unknown_fields` everywhere).
//!
//! Defaults are the paper's (docs/algorithms/stream-ac.md, "Defaults"; docs/experiment.md). A file is read with
//! [`RunConfig::load`], which parses, fills method-dependent defaults ([`RunConfig::resolve`]) and validates; every
//! error names the file and the field and says what was expected.
//!
//! One file per section of the config; the order of [`RunConfig`]'s fields (and of every section's) is
//! the order of the saved `config.toml`, which a sweep compares with the config it would run now.

mod checkpoint;
mod eval;
mod learner;
mod method;
mod perturbation;
mod pipeline;
mod ppo;
mod pretrain;
mod scenario;
mod supervisor;
mod task;
mod validate;

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

pub use checkpoint::CheckpointConfig;
pub use eval::{EvalActions, EvalConfig};
pub use learner::{AdamConfig, CbpConfig, CbpUtility, LearnerConfig};
pub use method::{Method, MethodDefaults};
pub use perturbation::Perturbation;
pub use pipeline::{PipelineConfig, WaitMode};
pub use ppo::{PpoConfig, PpoSettings};
pub use pretrain::PretrainConfig;
pub use scenario::{PAPER_WARM_START, SCENARIO_PRESETS, ScenarioConfig, preset_named_by, preset_perturbations};
pub use supervisor::{RestartPolicy, SupervisorConfig};
pub use task::{TaskConfig, TaskName};

/// A configuration problem, with the file it came from: a run config, a pretraining config, or a sweep
/// file (whose errors wrap this one).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {error}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying error (not a `source`, so it is not printed twice).
        error: std::io::Error,
    },
    /// TOML syntax or schema error (unknown field, wrong type, missing field); the message names the
    /// field and its line.
    #[error("{path}: {message}")]
    Parse {
        /// File that failed.
        path: PathBuf,
        /// What `toml`/serde reported.
        message: String,
    },
    /// A value is well-typed but not acceptable.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// File that failed.
        path: PathBuf,
        /// Dotted field path, e.g. `eval.every`.
        field: String,
        /// What was expected.
        message: String,
    },
}

/// The text of the TOML file at `path`.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|error| ConfigError::Io { path: path.to_path_buf(), error })
}

/// TOML text parsed into `T` (no defaults filled, nothing checked); `path` is only used in messages.
pub fn parse<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_path_buf(), message: e.to_string() })
}

impl ConfigError {
    /// A well-typed value of `field` in the file at `path` that is not acceptable.
    pub fn invalid(path: &Path, field: &str, message: String) -> Self {
        ConfigError::Invalid { path: path.to_path_buf(), field: field.to_string(), message }
    }
}

/// The whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Experiment name; results go to `<out>/<experiment>/<seed>/`.
    pub experiment: String,
    /// Master seed; every random draw of the run derives from it (see [`nn::rng`]).
    #[serde(default)]
    pub seed: u64,
    /// Number of stream transitions (learner updates) in the run.
    pub steps: u64,
    /// Which task, and its options.
    pub task: TaskConfig,
    /// What changes in the world, and when.
    #[serde(default)]
    pub scenario: ScenarioConfig,
    /// Learning method and hyperparameters.
    pub learner: LearnerConfig,
    /// Periodic frozen-weight evaluation.
    #[serde(default)]
    pub eval: EvalConfig,
    /// Process-pipeline options.
    #[serde(default)]
    pub pipeline: PipelineConfig,
    /// Resume checkpoints of the run's state.
    #[serde(default)]
    pub checkpoint: CheckpointConfig,
    /// What the supervisor does when a process dies.
    #[serde(default)]
    pub supervisor: SupervisorConfig,
}

impl RunConfig {
    /// Read, resolve and validate a config file. Relative `learner.pretrained` paths are taken relative
    /// to the current directory (the project root when run as README shows).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml(&read(path)?, path)
    }

    /// Parse, resolve and validate TOML text; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: RunConfig = parse(text, path)?;
        cfg.resolve(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Serialise (the resolved form round-trips through [`Self::from_toml`]).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }

    /// Expand the scenario preset and fill method defaults, so the saved config is explicit.
    pub fn resolve(&mut self, path: &Path) -> Result<(), ConfigError> {
        self.learner.fill_defaults();
        if let Some(preset) = self.scenario.preset.take() {
            if self.scenario.name.is_some() {
                let message = "is set by expanding scenario.preset; give one of the two".into();
                return Err(ConfigError::invalid(path, "scenario.name", message));
            }
            let start = self.scenario.start.take().unwrap_or(PAPER_WARM_START);
            let mut p = preset_perturbations(self.task.name, &preset, start)
                .map_err(|message| ConfigError::invalid(path, "scenario.preset", message))?;
            self.scenario.name = (!p.is_empty()).then_some(preset);
            p.append(&mut self.scenario.perturbations);
            self.scenario.perturbations = p;
        } else if self.scenario.name.is_none() {
            self.scenario.name = preset_named_by(self.task.name, &self.scenario.perturbations).map(str::to_string);
        }
        if let Some(name) = self.scenario.name.as_deref().filter(|n| *n == "none" || !SCENARIO_PRESETS.contains(n)) {
            let message = format!(
                "\"{name}\" is no preset that perturbs the world; expected one of {:?}",
                &SCENARIO_PRESETS[1..]
            );
            return Err(ConfigError::invalid(path, "scenario.name", message));
        }
        if self.scenario.start.is_some() {
            return Err(ConfigError::invalid(
                path,
                "scenario.start",
                "only meaningful with scenario.preset; give each perturbation its own `start`".into(),
            ));
        }
        if self.task.max_episode_steps.is_none() && self.task.name != TaskName::External {
            self.task.max_episode_steps = Some(self.task.name.default_max_episode_steps());
        }
        Ok(())
    }

    /// The network architecture this run uses for a task with the given sizes.
    pub fn arch(&self, obs_dim: usize, act_dim: usize) -> nn::Arch {
        nn::Arch {
            obs_dim,
            act_dim,
            hidden: self.learner.hidden,
            hidden_layers: self.learner.hidden_layers,
            layer_norm: self.learner.layer_norm(),
            activation: self.learner.activation,
            policy_head: self.learner.policy_head,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"
experiment = "t"
steps = 1000
[task]
name = "quadruped-reach"
[learner]
method = "adaptive-obgd"
"#;

    #[test]
    fn defaults_and_round_trip() {
        let c = RunConfig::from_toml(MIN, Path::new("min.toml")).unwrap();
        assert_eq!(c.learner.lr(), 1.0);
        assert_eq!(c.learner.entropy_coeff(), 0.01);
        assert_eq!(c.eval.every, 10_000);
        assert_eq!(c.task.max_episode_steps(), 200);
        let again = RunConfig::from_toml(&c.to_toml(), Path::new("resolved.toml")).unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn the_policy_head_is_saved_only_when_it_is_softplus() {
        let c = RunConfig::from_toml(MIN, Path::new("min.toml")).unwrap();
        assert_eq!(c.learner.policy_head, nn::PolicyHead::LogStd);
        assert!(!c.to_toml().contains("policy_head"), "{}", c.to_toml());
        let text = MIN.replace("adaptive-obgd\"", "obgd\"\npolicy_head = \"softplus\"");
        let c = RunConfig::from_toml(&text, Path::new("s.toml")).unwrap();
        assert_eq!(c.arch(18, 6).policy_head, nn::PolicyHead::Softplus);
        assert!(c.to_toml().contains("policy_head = \"softplus\""));
        assert_eq!(RunConfig::from_toml(&c.to_toml(), Path::new("resolved.toml")).unwrap(), c);
        for method in ["ppo", "adaptive-obgd+cbp"] {
            let text = MIN.replace("adaptive-obgd\"", &format!("{method}\"\npolicy_head = \"softplus\""));
            let e = RunConfig::from_toml(&text, Path::new("p.toml")).unwrap_err().to_string();
            assert!(e.contains("p.toml") && e.contains("learner.policy_head") && e.contains(method), "{e}");
        }
        let e =
            RunConfig::from_toml(&MIN.replace("adaptive-obgd\"", "obgd\"\npolicy_head = \"exp\""), Path::new("x.toml"))
                .unwrap_err()
                .to_string();
        assert!(e.contains("policy_head") && e.contains("softplus"), "{e}");
    }

    #[test]
    fn preset_expands() {
        let text = format!("{MIN}\n[scenario]\npreset = \"broken-leg\"\n");
        let c = RunConfig::from_toml(&text, Path::new("x.toml")).unwrap();
        assert_eq!(
            c.scenario.perturbations,
            vec![Perturbation::ActionMask { start: 500_000, end: None, indices: vec![2, 6, 10] }]
        );
        let again = RunConfig::from_toml(&c.to_toml(), Path::new("resolved.toml")).unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn errors_name_file_and_field() {
        let e = RunConfig::from_toml(&MIN.replace("steps = 1000", "steps = 1000\nstesp = 3"), Path::new("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.toml") && e.contains("stesp"), "{e}");
        let e =
            RunConfig::from_toml(&MIN.replace("adaptive-obgd", "sgd"), Path::new("b.toml")).unwrap_err().to_string();
        assert!(e.contains("b.toml") && e.contains("sgd") && e.contains("obgd"), "{e}");
        let e = RunConfig::from_toml(&format!("{MIN}gamma = 1.5\n"), Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("learner.gamma") && e.contains("[0, 1]"), "{e}");
        let text = format!("{MIN}\n[scenario]\npreset = \"impaired-joints\"\n");
        let e = RunConfig::from_toml(&text, Path::new("d.toml")).unwrap_err().to_string();
        assert!(e.contains("scenario.preset") && e.contains("QuadrupedReach"), "{e}");
        let text = format!(
            "{MIN}\n[[scenario.perturbations]]\nkind = \"action-mask\"\nstart = 5\nindices = [1]\ncolour = 3\n"
        );
        let e = RunConfig::from_toml(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("colour"), "{e}");
    }
}
