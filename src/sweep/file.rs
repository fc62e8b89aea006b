//! The sweep file: its schema, how an entry is written, and the checks made when it is read.

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};

use common::config::{self, ConfigError};
use serde::Deserialize;
use serde::de::{self, MapAccess, Visitor};

/// A sweep file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file itself could not be read or parsed, or holds a value that cannot be used (the
    /// same problems, with the same messages, as a config's).
    #[error(transparent)]
    File(ConfigError),
    /// A config the sweep names could not be loaded.
    #[error("{sweep}: {error}")]
    Config {
        /// The sweep file.
        sweep: PathBuf,
        /// The config's own error (names the config file and field; in the message, not a `source()`).
        error: ConfigError,
    },
}

impl SweepError {
    /// A well-typed value of `field` in the sweep file at `path` that cannot be used.
    pub fn invalid(path: &Path, field: &str, message: String) -> Self {
        SweepError::File(ConfigError::invalid(path, field, message))
    }
}

/// The parsed sweep file (see the module docs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Results root; `--out` overrides; default `runs/<sweep file stem>`.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Runs at a time; `--jobs` overrides; default 1.
    #[serde(default)]
    pub jobs: Option<usize>,
    /// Seeds of every entry that does not list its own (default 0..=4).
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Values of `{scenario}` in config paths.
    #[serde(default)]
    pub scenarios: Vec<String>,
    /// Configs run as stream (or batch) learning runs.
    #[serde(default)]
    pub runs: Vec<Entry>,
    /// Configs whose starting policy is evaluated once, with no learning ([`crate::evaluate`]).
    #[serde(default)]
    pub evaluate: Vec<Entry>,
    /// Defaults of `streamrl sweep --slurm` ([`crate::slurm`]).
    #[serde(default)]
    pub slurm: Option<crate::slurm::SlurmSettings>,
}

fn default_seeds() -> Vec<u64> {
    (0..5).collect()
}

/// One line of `runs` / `evaluate`: a config path (may contain `{scenario}`), and optionally its own
/// seeds. Written as a string, or as `{ config = "...", seeds = [...] }`.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Config path, possibly with `{scenario}`.
    pub config: String,
    /// Seeds of this entry (default: the sweep's).
    pub seeds: Option<Vec<u64>>,
}

impl<'de> Deserialize<'de> for Entry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct EntryVisitor;
        impl<'de> Visitor<'de> for EntryVisitor {
            type Value = Entry;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a config path, or a table { config = \"path\", seeds = [..] }")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Entry, E> {
                Ok(Entry { config: v.to_string(), seeds: None })
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Entry, A::Error> {
                let (mut config, mut seeds) = (None, None);
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "config" => config = Some(map.next_value::<String>()?),
                        "seeds" => seeds = Some(map.next_value::<Vec<u64>>()?),
                        other => return Err(de::Error::unknown_field(other, &["config", "seeds"])),
                    }
                }
                Ok(Entry { config: config.ok_or_else(|| de::Error::missing_field("config"))?, seeds })
            }
        }
        d.deserialize_any(EntryVisitor)
    }
}

impl SweepFile {
    /// Read and check a sweep file.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        Self::from_toml(&config::read(path).map_err(SweepError::File)?, path)
    }

    /// Parse and check sweep TOML; `path` is only used in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, SweepError> {
        let s: SweepFile = config::parse(text, path).map_err(SweepError::File)?;
        let bad = |field: &str, message: String| SweepError::invalid(path, field, message);
        if s.jobs == Some(0) {
            return Err(bad("jobs", "expected at least 1".into()));
        }
        if let Some(Err((field, message))) = s.slurm.as_ref().map(crate::slurm::SlurmSettings::check) {
            return Err(bad(&field, message));
        }
        let per_scenario_out = s.out.as_ref().is_some_and(|o| o.to_string_lossy().contains("{scenario}"));
        if s.runs.is_empty() && s.evaluate.is_empty() {
            return Err(bad("runs", "expected at least one config in `runs` or `evaluate`".into()));
        }
        for (field, entries) in [("runs", &s.runs), ("evaluate", &s.evaluate)] {
            for (i, e) in entries.iter().enumerate() {
                let seeds = e.seeds.as_ref().unwrap_or(&s.seeds);
                if seeds.is_empty() {
                    return Err(bad(&format!("{field}[{i}].seeds"), "expected at least one seed".into()));
                }
                if seeds.iter().collect::<BTreeSet<_>>().len() != seeds.len() {
                    return Err(bad(&format!("{field}[{i}].seeds"), format!("repeated seed in {seeds:?}")));
                }
                let rest = e.config.replace("{scenario}", "");
                if rest.contains(['{', '}']) {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?}: the only placeholder is {{scenario}}", e.config),
                    ));
                }
                if per_scenario_out && !e.config.contains("{scenario}") {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?} has no {{scenario}}, but `out` is per scenario", e.config),
                    ));
                }
                if e.config.contains("{scenario}") && s.scenarios.is_empty() {
                    return Err(bad(
                        &format!("{field}[{i}]"),
                        format!("{:?} uses {{scenario}} but `scenarios` is empty", e.config),
                    ));
                }
            }
        }
        Ok(s)
    }

    /// The results root: `--out`, else the file's `out`, else `runs/<file stem>`.
    pub fn out_dir(&self, sweep_path: &Path, cli: Option<&Path>) -> PathBuf {
        cli.map(Path::to_path_buf)
            .or_else(|| self.out.clone())
            .unwrap_or_else(|| Path::new("runs").join(sweep_path.file_stem().unwrap_or_else(|| "sweep".as_ref())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::plan;

    #[test]
    fn bad_sweep_files_name_the_field() {
        let err = |t: &str| SweepFile::from_toml(t, Path::new("bad.toml")).unwrap_err().to_string();
        let e = err("runs = [\"a.toml\"]\nseedz = [1]\n");
        assert!(e.contains("bad.toml") && e.contains("seedz"), "{e}");
        let e = err("runs = [{ config = \"a.toml\", seed = [1] }]\n");
        assert!(e.contains("seed") && e.contains("config"), "{e}");
        let e = err("runs = [\"{method}.toml\"]\n");
        assert!(e.contains("runs[0]") && e.contains("{scenario}"), "{e}");
        let e = err("runs = [\"{scenario}.toml\"]\n");
        assert!(e.contains("scenarios") && e.contains("empty"), "{e}");
        let e = err("runs = [{ config = \"a.toml\", seeds = [1, 1] }]\n");
        assert!(e.contains("runs[0].seeds") && e.contains("repeated"), "{e}");
        let e = err("jobs = 0\nruns = [\"a.toml\"]\n");
        assert!(e.contains("`jobs`"), "{e}");
        let e = err("seeds = [1]\n");
        assert!(e.contains("at least one config"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\ncpus = 2\n");
        assert!(e.contains("bad.toml") && e.contains("cpus") && e.contains("cpus_per_task"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\nmax_running = 0\n");
        assert!(e.contains("`slurm.max_running`"), "{e}");
        let e = err("runs = [\"a.toml\"]\n[slurm]\ntime = \"4h\"\n");
        assert!(e.contains("`slurm.time`") && e.contains("\"4h\""), "{e}");
        let ok =
            SweepFile::from_toml("runs = [\"a.toml\"]\n[slurm]\npartition = \"cpu\"\ntime = \"1-0\"\n", Path::new("s"));
        assert_eq!(ok.unwrap().slurm.unwrap().partition.as_deref(), Some("cpu"));
        let e = SweepFile::from_toml("runs = [\"/nonexistent/x.toml\"]\n", Path::new("s.toml"))
            .map(|s| plan(&s, Path::new("s.toml"), Path::new("o")).unwrap_err().to_string())
            .unwrap();
        assert!(e.contains("s.toml") && e.contains("/nonexistent/x.toml"), "{e}");
    }
}
