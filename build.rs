//! Build identity of the `streamrl` executables (`src/process/mod.rs`): a hash of every source file,
//! manifest and the lock file of the workspace, with the profile and target, so that executables built
//! from the same sources agree and a stale one is told apart; and the git commit, `-dirty` if the tree
//! had uncommitted changes; and the compiler's version.

use std::hash::{DefaultHasher, Hasher};
use std::path::{Path, PathBuf};
use std::process::Command;

const SOURCES: [&str; 5] = ["src", "common", "sim-proc", "learner-proc", "eval-proc"];

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "target") {
                files(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "rs" || x == "toml") {
            out.push(p);
        }
    }
}

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let mut paths = vec![PathBuf::from("Cargo.toml"), PathBuf::from("Cargo.lock"), PathBuf::from("build.rs")];
    for d in SOURCES {
        println!("cargo::rerun-if-changed={d}");
        files(Path::new(d), &mut paths);
    }
    paths.sort();
    let mut h = DefaultHasher::new();
    for p in &paths {
        h.write(p.to_string_lossy().as_bytes());
        h.write(&std::fs::read(p).unwrap_or_default());
    }
    for var in ["PROFILE", "TARGET", "OPT_LEVEL"] {
        h.write(std::env::var(var).unwrap_or_default().as_bytes());
    }
    println!("cargo::rustc-env=STREAMRL_BUILD_ID={:016x}", h.finish());

    // The commit, and whether the tree differed from it, when this build ran.
    for f in [".git/HEAD", ".git/index"] {
        if Path::new(f).exists() {
            println!("cargo::rerun-if-changed={f}");
        }
    }
    let commit = match git(&["rev-parse", "HEAD"]) {
        Some(c) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
            Some(s) if s.is_empty() => c,
            _ => format!("{c}-dirty"),
        },
        None => "unknown".to_string(),
    };
    println!("cargo::rustc-env=STREAMRL_GIT_COMMIT={commit}");

    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = Command::new(rustc).arg("--version").output().ok().filter(|o| o.status.success());
    let version = version.map_or("unknown".into(), |o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    println!("cargo::rustc-env=STREAMRL_RUSTC={version}");
}
