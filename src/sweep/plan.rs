//! Planning: a sweep file expanded into its jobs, in the order they run.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::config::RunConfig;

use super::{SweepError, SweepFile};
use crate::evaluate;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// A three-process learning run ([`crate::supervisor::run`]).
    Learn,
    /// One evaluation of the starting policy, no learning ([`evaluate::run`]).
    Evaluate,
}

/// One run of the sweep.
#[derive(Debug, Clone)]
pub struct Job {
    /// Learning run or evaluate-only run.
    pub kind: JobKind,
    /// The config file it came from.
    pub source: PathBuf,
    /// The resolved config it runs (seed set; renamed for evaluate-only runs).
    pub cfg: RunConfig,
    /// Its run directory, `<out>/<experiment>/<seed>/`.
    pub dir: PathBuf,
}

impl Job {
    /// `experiment/seed`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.cfg.experiment, self.cfg.seed)
    }

    /// The `step` column a complete run's `eval.csv` has, row by row.
    pub fn expected_steps(&self) -> Vec<u64> {
        match self.kind {
            JobKind::Learn => self.cfg.eval.eval_steps(self.cfg.steps),
            JobKind::Evaluate => vec![evaluate::evaluation_step(&self.cfg)],
        }
    }

    /// Stream steps the job will run (0 for an evaluation).
    pub fn stream_steps(&self) -> u64 {
        match self.kind {
            JobKind::Learn => self.cfg.steps,
            JobKind::Evaluate => 0,
        }
    }
}

/// Expand a sweep into its jobs: evaluate-only runs first (they take seconds), then the learning runs
/// seed by seed (every config at seed 0, then at seed 1, …), so an interrupted sweep has every method
/// at the first seeds rather than every seed of the first methods.
pub fn plan(sweep: &SweepFile, sweep_path: &Path, out: &Path) -> Result<Vec<Job>, SweepError> {
    let mut jobs = Vec::new();
    for (kind, entries) in [(JobKind::Evaluate, &sweep.evaluate), (JobKind::Learn, &sweep.runs)] {
        // (config path, seeds, results root) in file order, with {scenario} expanded in both paths.
        let mut expanded: Vec<(PathBuf, &Vec<u64>, PathBuf)> = Vec::new();
        for e in entries {
            let seeds = e.seeds.as_ref().unwrap_or(&sweep.seeds);
            if e.config.contains("{scenario}") {
                for s in &sweep.scenarios {
                    let root = PathBuf::from(out.to_string_lossy().replace("{scenario}", s));
                    expanded.push((PathBuf::from(e.config.replace("{scenario}", s)), seeds, root));
                }
            } else {
                expanded.push((PathBuf::from(&e.config), seeds, out.to_path_buf()));
            }
        }
        let mut loaded = Vec::new();
        for (path, seeds, root) in expanded {
            let cfg = RunConfig::load(&path)
                .map_err(|error| SweepError::Config { sweep: sweep_path.to_path_buf(), error })?;
            loaded.push((path, cfg, seeds, root));
        }
        let all_seeds: BTreeSet<u64> = loaded.iter().flat_map(|(_, _, s, _)| s.iter().copied()).collect();
        for seed in all_seeds {
            for (path, cfg, seeds, root) in &loaded {
                if !seeds.contains(&seed) {
                    continue;
                }
                let mut cfg = cfg.clone();
                cfg.seed = seed;
                if kind == JobKind::Evaluate {
                    cfg = evaluate::evaluation_config(&cfg);
                }
                cfg.validate(path).map_err(|error| SweepError::Config { sweep: sweep_path.to_path_buf(), error })?;
                let dir = root.join(&cfg.experiment).join(seed.to_string());
                jobs.push(Job { kind, source: path.clone(), cfg, dir });
            }
        }
    }
    let mut seen: BTreeMap<&Path, &Job> = BTreeMap::new();
    for j in &jobs {
        if let Some(other) = seen.insert(&j.dir, j) {
            return Err(SweepError::invalid(
                sweep_path,
                "runs",
                format!(
                    "{} and {} both write {} (same experiment name and seed); give them distinct `experiment` names",
                    other.source.display(),
                    j.source.display(),
                    j.dir.display()
                ),
            ));
        }
    }
    Ok(jobs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::Entry;
    use crate::sweep::fixtures::{scratch, write_config};

    #[test]
    fn parses_entries_and_expands_scenarios_seed_by_seed() {
        let dir = scratch("plan");
        for s in ["broken-leg", "goal-shift"] {
            write_config(&dir, &format!("{s}-obgd"), "obgd", s);
            write_config(&dir, &format!("{s}-adam"), "adam", s);
        }
        let d = dir.display();
        let text = format!(
            "seeds = [0, 1]\nscenarios = [\"broken-leg\", \"goal-shift\"]\n\
             runs = [\"{d}/{{scenario}}-obgd.toml\", {{ config = \"{d}/broken-leg-adam.toml\", seeds = [3] }}]\n\
             evaluate = [\"{d}/goal-shift-obgd.toml\"]\n"
        );
        let sweep = SweepFile::from_toml(&text, Path::new("s.toml")).unwrap();
        assert_eq!(sweep.runs[1], Entry { config: format!("{d}/broken-leg-adam.toml"), seeds: Some(vec![3]) });
        let jobs = plan(&sweep, Path::new("s.toml"), Path::new("out")).unwrap();
        let labels: Vec<String> = jobs.iter().map(Job::label).collect();
        assert_eq!(
            labels,
            [
                "goal-shift-obgd-fresh/0",
                "goal-shift-obgd-fresh/1",
                "broken-leg-obgd/0",
                "goal-shift-obgd/0",
                "broken-leg-obgd/1",
                "goal-shift-obgd/1",
                "broken-leg-adam/3",
            ]
        );
        assert_eq!(jobs[2].dir, Path::new("out/broken-leg-obgd/0"));
        assert_eq!(jobs[2].expected_steps(), [0, 10, 20, 30]);
        assert_eq!(jobs[0].kind, JobKind::Evaluate);
        assert_eq!(jobs[0].expected_steps(), [11], "the evaluation stands in the changed world, step start + 1");
        assert_eq!(sweep.out_dir(Path::new("configs/sweeps/x.toml"), None), Path::new("runs/x"));
        assert_eq!(sweep.out_dir(Path::new("x.toml"), Some(Path::new("r"))), Path::new("r"));
        // A per-scenario results root: each scenario's runs under their own directory.
        let per = SweepFile::from_toml(&format!("out = \"res/{{scenario}}\"\n{text}"), Path::new("s.toml"));
        assert!(per.is_err(), "broken-leg-adam.toml has no {{scenario}}, so it has no per-scenario root");
        let text = text
            .replace(&format!(", {{ config = \"{d}/broken-leg-adam.toml\", seeds = [3] }}"), "")
            .replace("goal-shift-obgd.toml\"]", "{scenario}-obgd.toml\"]");
        let per = SweepFile::from_toml(&format!("out = \"res/{{scenario}}\"\n{text}"), Path::new("s.toml")).unwrap();
        let jobs = plan(&per, Path::new("s.toml"), &per.out_dir(Path::new("s.toml"), None)).unwrap();
        assert_eq!(jobs[0].dir, Path::new("res/broken-leg/broken-leg-obgd-fresh/0"));
        assert_eq!(jobs[4].dir, Path::new("res/broken-leg/broken-leg-obgd/0"));
        assert_eq!(jobs[5].dir, Path::new("res/goal-shift/goal-shift-obgd/0"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn two_entries_into_one_directory_are_refused() {
        let dir = scratch("dup");
        let a = write_config(&dir, "same", "obgd", "broken-leg");
        let text = format!("seeds = [0]\nruns = [\"{0}\", \"{0}\"]\n", a.display());
        let sweep = SweepFile::from_toml(&text, Path::new("s.toml")).unwrap();
        let e = plan(&sweep, Path::new("s.toml"), Path::new("o")).unwrap_err().to_string();
        assert!(e.contains("both write") && e.contains("o/same/0"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
