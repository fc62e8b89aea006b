//! A run directory, `<out>/<experiment>/<seed>/`: the resolved config, results, logs and a lock so two
//! runs never write into the same directory.

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use common::config::RunConfig;

/// A prepared run: its resolved config and directory.
pub struct RunDir {
    /// Resolved config (overrides applied), as saved in `config.toml`.
    pub cfg: RunConfig,
    /// The directory.
    pub dir: PathBuf,
    /// Held for the life of the run (an exclusive file lock on `run.lock`).
    _lock: File,
}

/// Check `learner.pretrained` before any process starts: the file exists, is a checkpoint of this
/// config's networks, and was trained in the world this build simulates. Every error names the key.
pub fn check_pretrained(cfg: &RunConfig) -> anyhow::Result<()> {
    let Some(path) = &cfg.learner.pretrained else { return Ok(()) };
    if !path.exists() {
        bail!(
            "learner.pretrained: checkpoint {} does not exist (paths are relative to the directory streamrl runs in)",
            path.display()
        );
    }
    if path.is_dir() {
        bail!("learner.pretrained: {} is a directory, expected a safetensors checkpoint file", path.display());
    }
    let (obs, act) = cfg.task.dims();
    let external = cfg.task.name == common::config::TaskName::External;
    if external && (obs == 0 || act == 0) {
        bail!(
            "learner.pretrained: an external world's sizes are known only at its handshake, after this check; \
             set task.obs_dim and task.act_dim to the sizes of {}",
            path.display()
        );
    }
    let arch = cfg.arch(obs, act);
    let ck = nn::load_checkpoint(path, &arch).map_err(|e| {
        anyhow::anyhow!(
            "learner.pretrained: {e}\n  this config's networks: {obs} observations ({}) → {} × {} hidden units \
             (learner.hidden_layers × learner.hidden){}{} → {act} actions{}",
            cfg.task.name.name(),
            arch.hidden_layers,
            arch.hidden,
            match arch.layer_norm {
                nn::LayerNorm::None => "",
                nn::LayerNorm::Affine => " with LayerNorm (learner.method, learner.layer_norm)",
                nn::LayerNorm::Plain => " with LayerNorm without gain and shift (learner.layer_norm)",
            },
            if arch.activation == nn::Activation::Tanh { "" } else { ", leaky ReLU (learner.activation)" },
            match arch.policy_head {
                nn::PolicyHead::LogStd => "",
                nn::PolicyHead::Softplus => ", σ from a softplus head (learner.policy_head)",
            },
        )
    })?;
    // Our own worlds change between versions, which makes their checkpoints stale; an external world
    // is whatever the user runs (another simulator, a robot), where a checkpoint of ours is deployed.
    let world = sim_proc::tasks::world_version(cfg.task.name);
    if let Some(trained) = ck.metadata.get("streamrl.world")
        && *trained != world
        && !external
    {
        bail!(
            "learner.pretrained: {} was trained in world {trained}, but this build simulates {world}; \
             retrain it with `streamrl pretrain` or run it with a build of its world",
            path.display()
        );
    }
    Ok(())
}

/// Overrides from the command line.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--steps`.
    pub steps: Option<u64>,
}

impl RunDir {
    /// Load `config`, apply `overrides`, create `<out>/<experiment>/<seed>/`, lock it and save the
    /// resolved config there.
    pub fn prepare(config: &Path, overrides: &Overrides, out: &Path) -> anyhow::Result<Self> {
        let mut cfg = RunConfig::load(config)?;
        if let Some(seed) = overrides.seed {
            cfg.seed = seed;
        }
        if let Some(steps) = overrides.steps {
            if steps == 0 {
                bail!("--steps: expected a positive number of stream steps, got 0");
            }
            cfg.steps = steps;
        }
        let checked = cfg.validate(config);
        if let Overrides { seed: None, steps: None } = overrides {
            checked?;
        } else {
            checked.context("after the command line's --seed/--steps")?;
        }
        check_pretrained(&cfg).with_context(|| config.display().to_string())?;
        Self::create_checked(cfg, out)
    }

    /// Create the directory of an already resolved config.
    pub fn create(cfg: RunConfig, out: &Path) -> anyhow::Result<Self> {
        check_pretrained(&cfg)?;
        Self::create_checked(cfg, out)
    }

    /// [`Self::create`] for a config whose `learner.pretrained` has been checked.
    fn create_checked(cfg: RunConfig, out: &Path) -> anyhow::Result<Self> {
        let dir = out.join(&cfg.experiment).join(cfg.seed.to_string());
        std::fs::create_dir_all(dir.join("logs"))
            .with_context(|| format!("creating run directory {}", dir.display()))?;
        let lock_path = dir.join("run.lock");
        let lock = File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
        if lock.try_lock().is_err() {
            bail!("{} is in use by another streamrl run", dir.display());
        }
        // A previous run's status must not outlive it: until this run finishes, the directory says so
        // (and so does what its world said of itself).
        for name in ["run.json", WorldRecord::FILE] {
            match std::fs::remove_file(dir.join(name)) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(e).with_context(|| format!("removing the old {}", dir.join(name).display()));
                }
                _ => {}
            }
        }
        let text =
            format!("# Resolved config of this run (every default filled in); streamrl wrote it.\n{}", cfg.to_toml());
        common::records::write_atomic(&dir.join("config.toml"), text.as_bytes())
            .with_context(|| format!("writing {}", dir.join("config.toml").display()))?;
        Ok(Self { cfg, dir, _lock: lock })
    }

    /// Open an existing run directory to continue it (`streamrl run --resume`): its saved config,
    /// locked. A complete run is refused.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let config = dir.join("config.toml");
        if !config.exists() {
            bail!("{}: not a run directory (no config.toml)", dir.display());
        }
        let cfg = RunConfig::load(&config)?;
        let lock_path = dir.join("run.lock");
        let lock = File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
        if lock.try_lock().is_err() {
            bail!("{} is in use by another streamrl run", dir.display());
        }
        // An unreadable record is no obstacle to resuming: it is replaced at the end.
        let status = RunRecord::read(dir).ok().flatten().map(|r| r.status);
        if status == Some(RunStatus::Complete) {
            bail!("{} is a complete run; nothing to resume", dir.display());
        }
        let _ = std::fs::remove_file(dir.join("run.json"));
        Ok(Self { cfg, dir: dir.to_path_buf(), _lock: lock })
    }

    /// Path of the saved config.
    pub fn config_path(&self) -> PathBuf {
        self.dir.join("config.toml")
    }
}

/// How a run ended (`run.json` `status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunStatus {
    /// Every scheduled step and evaluation done.
    Complete,
    /// Stopped by Ctrl-C (or the sweep's stop); resumable.
    Interrupted,
    /// Stopped by an error.
    Failed,
}

/// How a run was made (`run.json` `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunMode {
    /// The three libraries in one process (`streamrl run --in-process`).
    InProcess,
    /// sim-proc, learner-proc and eval-proc over iceoryx2.
    ThreeProcess,
    /// An evaluate-only run of a starting policy (`streamrl evaluate`).
    Evaluate,
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunStatus::Complete => "complete",
            RunStatus::Interrupted => "interrupted",
            RunStatus::Failed => "failed",
        })
    }
}

impl std::fmt::Display for RunMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunMode::InProcess => "in-process",
            RunMode::ThreeProcess => "three-process",
            RunMode::Evaluate => "evaluate",
        })
    }
}

/// What a finished run reports (also written to `<run-dir>/run.json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// How it ended.
    pub status: RunStatus,
    /// Stream updates done.
    pub steps: u64,
    /// Wall time of the whole run in seconds.
    pub wall_seconds: f64,
    /// Stream throughput over the learner's main loop.
    pub steps_per_second: f64,
    /// Last evaluation's success rate, if any.
    pub last_success_rate: Option<f32>,
    /// How it was made.
    pub mode: RunMode,
    /// Times the supervisor restarted the pipeline from a checkpoint (`supervisor.restart`).
    pub restarts: u32,
    /// Whether the evaluation world reports success: an external world's answer ([`WorldRecord`]);
    /// not written for our own tasks, which all do.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reports_success: Option<bool>,
    /// What the run's bits depend on besides its config and seed.
    pub provenance: Provenance,
}

/// The part of a run's `run.json` other commands read back (every version of the file has these but
/// `provenance`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct RunRecord {
    /// How it ended.
    pub status: RunStatus,
    /// Stream steps made.
    pub steps: u64,
    /// Wall time of the run's last command, seconds (a resumed run's earlier sessions are not in it).
    pub wall_seconds: f64,
    /// Steps per second of the last command (for a resumed run, over the steps it made).
    #[serde(default)]
    pub steps_per_second: f64,
    /// How it was made.
    pub mode: RunMode,
    /// Whether its evaluation world reports success; absent for our own tasks (and in runs from before
    /// it was recorded), which all do.
    #[serde(default)]
    pub reports_success: Option<bool>,
    /// The world it was made in; absent in runs from before world versions were recorded.
    #[serde(default)]
    pub provenance: Option<RecordedProvenance>,
}

/// The part of a saved [`Provenance`] that decides whether a run's numbers are still current.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct RecordedProvenance {
    /// `sim_proc::tasks::world_version` of the run's task when it ran.
    pub world: String,
}

impl RunRecord {
    /// `<dir>/run.json`: none if there is none; an error naming the file if it does not parse.
    pub fn read(dir: &Path) -> anyhow::Result<Option<Self>> {
        let path = dir.join("run.json");
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(None) };
        serde_json::from_str(&text).map(Some).with_context(|| format!("{}: unreadable run record", path.display()))
    }

    /// Seconds per stream step, for planning: the slower of wall time over all steps and the last
    /// command's rate (the first undercounts a resumed run, the second leaves out start-up).
    pub fn seconds_per_step(&self) -> Option<f64> {
        let over_all = (self.steps > 0).then(|| self.wall_seconds / self.steps as f64);
        let rate = (self.steps_per_second > 0.0).then(|| 1.0 / self.steps_per_second);
        over_all.into_iter().chain(rate).reduce(f64::max)
    }

    /// Whether the run's success rates mean anything: false for an external world without a success
    /// signal (docs/protocol.md, "External worlds"), whose runs are reported by their return.
    pub fn reports_success(&self) -> bool {
        self.reports_success.unwrap_or(true)
    }

    /// The world version the run was made in (runs from before versions were recorded were all made in
    /// version 1 of their task's world).
    pub fn world(&self, task: common::config::TaskName) -> String {
        self.provenance.as_ref().map_or_else(|| format!("{}/1", task.name()), |p| p.world.clone())
    }

    /// Why a complete run of `task` is not current, if it was made in another version of its world.
    pub fn stale_world(&self, task: common::config::TaskName) -> Option<String> {
        let (made_in, now) = (self.world(task), sim_proc::tasks::world_version(task));
        (made_in != now).then(|| format!("made in world {made_in}, the task's world is now {now}"))
    }
}

/// What an external world said of itself after the run's evaluations (`world.json`, written by
/// eval-proc and folded into `run.json` by the supervisor). Asked after the evaluations, not at the
/// start: a world may only know whether it reports success once it has stepped (docs/protocol.md,
/// "External worlds").
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldRecord {
    /// The world's name from its handshake (e.g. a gymnasium id).
    pub name: String,
    /// The handshake's `HAS_SUCCESS` flag.
    pub reports_success: bool,
}

impl WorldRecord {
    /// The file in a run directory.
    pub const FILE: &'static str = "world.json";

    /// Write `<dir>/world.json`.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let path = dir.join(Self::FILE);
        common::records::write_atomic(&path, (serde_json::to_string_pretty(self)? + "\n").as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    }

    /// `<dir>/world.json`: none if there is none; an error naming the file if it cannot be read or parsed.
    pub fn read(dir: &Path) -> anyhow::Result<Option<Self>> {
        let path = dir.join(Self::FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        serde_json::from_str(&text).map(Some).with_context(|| format!("{}: unreadable world record", path.display()))
    }
}

/// What determines a run's numbers besides its config (docs/determinism.md): the kernels' ISA, the
/// build, and, for the record, the CPU it ran on.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Provenance {
    /// The task's world dynamics (`sim_proc::tasks::world_version`).
    pub world: String,
    /// The learner's and evaluator's kernel ISA (`learner.isa`).
    pub isa: nn::simd::Isa,
    /// CPU model, family and model numbers of the host.
    pub cpu: String,
    /// Git commit of the sources, `-dirty` if they had uncommitted changes.
    pub git_commit: String,
    /// Hash of the sources and build settings ([`crate::process::BUILD_ID`]).
    pub build_id: String,
    /// The compiler.
    pub toolchain: String,
}

impl Provenance {
    /// This executable's, for a run of `cfg`.
    pub fn of(cfg: &RunConfig) -> Self {
        Self {
            world: sim_proc::tasks::world_version(cfg.task.name),
            isa: cfg.learner.isa,
            cpu: nn::simd::cpu_model(),
            git_commit: crate::process::GIT_COMMIT.to_string(),
            build_id: crate::process::BUILD_ID.to_string(),
            toolchain: crate::process::TOOLCHAIN.to_string(),
        }
    }
}

impl RunSummary {
    /// Write `run.json`.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let path = dir.join("run.json");
        common::records::write_atomic(&path, (serde_json::to_string_pretty(self)? + "\n").as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// The last success rate in an `eval.csv`, if it has rows.
pub fn last_success_rate(eval_csv: &Path) -> Option<f32> {
    let text = std::fs::read_to_string(eval_csv).ok()?;
    let last = text.lines().skip(1).filter(|l| !l.is_empty()).last()?;
    last.split(',').nth(2)?.parse().ok()
}

/// Bytes a run of `cfg` writes at most, roughly and on the high side: its resume checkpoints (the
/// learner's part holds weights, traces and moments, ≈ 20 bytes per parameter; `keep + 1` of each
/// part), its final and interrupted weights, `episodes.csv` (≈ 0.3 bytes per step) and the small files.
pub fn bytes_needed(cfg: &RunConfig) -> u64 {
    let (obs, act) = cfg.task.dims();
    let arch = cfg.arch(obs, act);
    let params = (arch.actor_param_count() + arch.critic_param_count()) as u64;
    let small = 256 * 1024;
    let checkpoints = if cfg.checkpoint.every == 0 { 1 } else { cfg.checkpoint.keep as u64 + 1 };
    checkpoints * (24 * params + small) + 2 * 4 * params + cfg.steps / 2 + small
}

/// Refuse to start a run into a filesystem without room for what it will write, naming the directory.
pub fn check_free_space(cfg: &RunConfig, dir: &Path) -> anyhow::Result<()> {
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).context("a path without NUL bytes")?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: statvfs writes into the struct we own; the path is NUL-terminated.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(std::io::Error::last_os_error())
            .with_context(|| format!("checking free space of {}", dir.display()));
    }
    let free = st.f_bavail as u64 * st.f_frsize as u64;
    let need = bytes_needed(cfg);
    if free < need {
        bail!(
            "{}: {:.1} MB free on its filesystem, and this run writes up to about {:.1} MB (checkpoint.keep = {} \
             resume checkpoints, weights, episodes.csv): free some space, write elsewhere with --out, or lower \
             checkpoint.keep",
            dir.display(),
            free as f64 / 1e6,
            need as f64 / 1e6,
            cfg.checkpoint.keep
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_run_is_planned_at_the_rate_of_its_last_session() {
        let rec = |wall_seconds, steps_per_second| RunRecord {
            status: RunStatus::Complete,
            steps: 2_000_000,
            wall_seconds,
            steps_per_second,
            mode: RunMode::ThreeProcess,
            reports_success: None,
            provenance: None,
        };
        // Resumed at 1M: the last session made 1M steps in 1000 s.
        assert_eq!(rec(1000.0, 1000.0).seconds_per_step(), Some(1e-3));
        // One session: start-up makes the wall time the slower measure.
        assert_eq!(rec(2200.0, 1000.0).seconds_per_step(), Some(1.1e-3));
        // Records from before the rate was read back.
        assert_eq!(rec(2000.0, 0.0).seconds_per_step(), Some(1e-3));
        assert_eq!(rec(1.0, 0.0).world(common::config::TaskName::PushCube), "push-cube/1");
    }

    /// A run.json without `reports_success` (every run of our tasks, and every run from before it was
    /// recorded) reports success; an external world's answer is written and read back.
    #[test]
    fn success_is_reported_unless_the_record_says_otherwise() {
        let dir = std::env::temp_dir().join(format!("streamrl-run-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let old = r#"{"status": "complete", "steps": 40, "wall_seconds": 1.5, "mode": "three-process"}"#;
        std::fs::write(dir.join("run.json"), old).unwrap();
        let r = RunRecord::read(&dir).unwrap().unwrap();
        assert_eq!((r.reports_success, r.reports_success()), (None, true));
        let cfg = RunConfig::from_toml(
            "experiment = \"x\"\nsteps = 40\n[task]\nname = \"quadruped-reach\"\n[learner]\nmethod = \"obgd\"\n",
            Path::new("x.toml"),
        )
        .unwrap();
        for reports_success in [None, Some(false), Some(true)] {
            let summary = RunSummary {
                status: RunStatus::Complete,
                steps: 40,
                wall_seconds: 1.5,
                steps_per_second: 30.0,
                last_success_rate: Some(0.0),
                mode: RunMode::ThreeProcess,
                restarts: 0,
                reports_success,
                provenance: Provenance::of(&cfg),
            };
            summary.write(&dir).unwrap();
            let text = std::fs::read_to_string(dir.join("run.json")).unwrap();
            assert_eq!(text.contains("reports_success"), reports_success.is_some(), "{text}");
            let r = RunRecord::read(&dir).unwrap().unwrap();
            assert_eq!(r.reports_success(), reports_success != Some(false), "{text}");
        }
        let world = WorldRecord { name: "Pendulum-v1".into(), reports_success: false };
        world.write(&dir).unwrap();
        assert_eq!(WorldRecord::read(&dir).unwrap(), Some(world));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
