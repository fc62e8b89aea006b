//! `streamrl pretrain`'s config: batch-PPO pretraining of the policy every stream run starts from.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::learner::{d_hidden, d_hidden_layers, d_log_std_init, d_sparsity};
use super::{ConfigError, PpoConfig, PpoSettings, TaskConfig};

/// `streamrl pretrain`: batch-PPO pretraining on the unchanged task (docs/algorithms/ppo.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainConfig {
    /// Name of the run (its state directory is `<state_dir>/<experiment>[-ln]/`).
    pub experiment: String,
    /// Master seed.
    #[serde(default)]
    pub seed: u64,
    /// Task (unchanged world; no scenario).
    pub task: TaskConfig,
    /// Environment steps in total (all worlds).
    pub total_steps: u64,
    /// Worlds stepped in parallel (spec: 1024).
    #[serde(default = "d_num_envs")]
    pub num_envs: usize,
    /// LayerNorm networks (`--ln` sets it).
    #[serde(default)]
    pub layer_norm: bool,
    /// Hidden width.
    #[serde(default = "d_hidden")]
    pub hidden: usize,
    /// Hidden layers.
    #[serde(default = "d_hidden_layers")]
    pub hidden_layers: usize,
    /// Initial log-std.
    #[serde(default = "d_log_std_init")]
    pub log_std_init: f32,
    /// Sparse-init sparsity (SEED's models apply it at construction).
    #[serde(default = "d_sparsity")]
    pub sparsity: f32,
    /// PPO hyperparameters over [`PpoConfig::pretrain`].
    #[serde(default)]
    pub ppo: PpoSettings,
    /// Save a resumable state every this many PPO iterations.
    #[serde(default = "d_checkpoint_every")]
    pub checkpoint_every: u64,
    /// Where the final policy goes (`--ln` inserts `-ln` before the extension).
    pub output: PathBuf,
    /// Directory of resumable pretraining states.
    #[serde(default = "d_state_dir")]
    pub state_dir: PathBuf,
    /// Episodes of the final stochastic evaluation on the unchanged task.
    #[serde(default = "d_pretrain_eval")]
    pub eval_episodes: u32,
    /// Worker threads (0 = one per core).
    #[serde(default)]
    pub threads: usize,
}
fn d_num_envs() -> usize {
    1024
}
fn d_checkpoint_every() -> u64 {
    25
}
fn d_state_dir() -> PathBuf {
    PathBuf::from("runs/pretrain")
}
fn d_pretrain_eval() -> u32 {
    200
}

impl PretrainConfig {
    /// Read and validate a pretraining config.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml(&super::read(path)?, path)
    }

    /// Parse and validate TOML text; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut c: PretrainConfig = super::parse(text, path)?;
        c.ppo.fill(&PpoConfig::pretrain());
        if c.task.max_episode_steps.is_none() {
            c.task.max_episode_steps = Some(c.task.name.default_max_episode_steps());
        }
        c.validate(path)?;
        Ok(c)
    }

    /// Resolved PPO hyperparameters.
    pub fn ppo_config(&self) -> PpoConfig {
        self.ppo.resolve(&PpoConfig::pretrain())
    }

    /// Switch to LayerNorm networks: `layer_norm = true`, `-ln` appended to the output's file stem and
    /// to the experiment name.
    pub fn with_layer_norm(mut self) -> Self {
        if !self.layer_norm {
            self.layer_norm = true;
            self.experiment.push_str("-ln");
            let stem = self.output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let ext = self.output.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
            self.output.set_file_name(format!("{stem}-ln{ext}"));
        }
        self
    }

    /// The network architecture.
    pub fn arch(&self) -> nn::Arch {
        let (obs_dim, act_dim) = self.task.dims();
        let ln = if self.layer_norm { nn::LayerNorm::Affine } else { nn::LayerNorm::None };
        nn::Arch::mlp(obs_dim, act_dim, self.hidden, self.hidden_layers, ln)
    }

    /// Serialise.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }
}
