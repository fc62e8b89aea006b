//! Helpers shared by the end-to-end tests that spawn the real binaries.

use std::path::PathBuf;
use std::process::Command;
use std::sync::Once;

/// The `streamrl` binary under test.
pub fn streamrl() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_streamrl"))
}

/// The process binaries live next to `streamrl`. `cargo test` builds them only as test harnesses, so
/// build (or bring up to date) the real executables once per test run; a no-op when they are current.
pub fn ensure_process_binaries() {
    static BUILD: Once = Once::new();
    BUILD.call_once(|| {
        let dir = streamrl().parent().unwrap().to_path_buf();
        let mut cmd = Command::new(env!("CARGO"));
        cmd.args(["build", "-p", "sim-proc", "-p", "learner-proc", "-p", "eval-proc", "--bins"]);
        cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
        if dir.ends_with("release") {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "building the process binaries failed");
    });
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("streamrl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
