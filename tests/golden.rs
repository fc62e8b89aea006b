//! Golden values: short committed runs of every task (and of batch PPO's minibatch passes), rerun
//! through the real three processes and compared bit for bit with what `tests/golden/<name>.expected`
//! recorded — the evaluation rows (every column but wall time) and the SHA-256 of `episodes.csv` and
//! of `final.safetensors`. The same config and seed must give these numbers on every host that has
//! the config's kernel ISA (docs/determinism.md); each test also reruns with the system libm forced
//! onto another code path (`GLIBC_TUNABLES`), which nothing on a result path may notice.
//!
//! After a change that is meant to change the numbers, record new values with
//! `STREAMRL_BLESS=1 cargo test --release --test golden` and say so in the commit.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use sha2::{Digest, Sha256};

mod support;
use support::{scratch, streamrl};

/// What a golden run's files are compared by.
fn fingerprint(run_dir: &Path) -> String {
    let eval = std::fs::read_to_string(run_dir.join("eval.csv")).expect("eval.csv");
    let mut out = String::new();
    for line in eval.lines() {
        let cols: Vec<&str> = line.split(',').collect();
        out += &cols[..cols.len() - 1].join(",");
        out.push('\n');
    }
    for f in ["episodes.csv", "final.safetensors"] {
        let bytes = std::fs::read(run_dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        out += &format!("{f} sha256 {:x}\n", Sha256::digest(&bytes));
    }
    out
}

fn run(name: &str, out: &Path, env: &[(&str, &str)]) -> String {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = root.join("tests/golden").join(format!("{name}.toml"));
    let mut cmd = Command::new(streamrl());
    cmd.args(["run", config.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .current_dir(&root)
        .stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let r = cmd.output().expect("running streamrl");
    assert!(r.status.success(), "golden run {name} failed: {}", String::from_utf8_lossy(&r.stderr));
    let experiment = std::fs::read_dir(out).unwrap().flatten().next().expect("a run directory").path();
    fingerprint(&experiment.join("0"))
}

fn golden(name: &str) {
    let dir = scratch(&format!("golden-{name}"));
    let got = run(name, &dir.join("plain"), &[]);
    let expected_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(format!("{name}.expected"));
    if std::env::var_os("STREAMRL_BLESS").is_some() {
        let cpu = nn::simd::cpu_model();
        std::fs::write(&expected_path, format!("# tests/golden/{name}.toml, recorded on {cpu}\n{got}")).unwrap();
        eprintln!("recorded {}", expected_path.display());
    }
    let text = std::fs::read_to_string(&expected_path)
        .unwrap_or_else(|e| panic!("{}: {e} (record it with STREAMRL_BLESS=1)", expected_path.display()));
    let expected: String = text.lines().filter(|l| !l.starts_with('#')).map(|l| format!("{l}\n")).collect();
    assert_eq!(
        got,
        expected,
        "{name}: this host ({}) does not give the golden values of {}",
        nn::simd::cpu_model(),
        expected_path.display()
    );
    // glibc picks its exp/log/sin/pow/... by CPU features at load time; masking AVX2 and FMA sends it
    // down its SSE2 code, whose bits differ. A run must not depend on it.
    let masked = run(name, &dir.join("masked"), &[("GLIBC_TUNABLES", "glibc.cpu.hwcaps=-AVX2,-FMA")]);
    assert_eq!(masked, expected, "{name}: the numbers depend on the system libm's code path");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn quadruped_reach_gives_the_golden_values() {
    golden("quadruped-reach");
}

#[test]
fn batch_ppo_gives_the_golden_values() {
    golden("quadruped-ppo");
}

#[test]
fn push_cube_gives_the_golden_values() {
    golden("push-cube");
}

#[test]
fn transport_box_gives_the_golden_values() {
    golden("transport-box");
}
