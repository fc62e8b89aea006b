//! Scratch directories and small configs for the sweep's tests.

use std::path::{Path, PathBuf};

pub(super) fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("streamrl-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub(super) fn write_config(dir: &Path, name: &str, method: &str, preset: &str) -> PathBuf {
    let text = format!(
        "experiment = \"{name}\"\nsteps = 30\n[task]\nname = \"quadruped-reach\"\n[scenario]\npreset = \"{preset}\"\n\
         start = 10\n[learner]\nmethod = \"{method}\"\n[eval]\nevery = 10\nepisodes = 2\n"
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}
