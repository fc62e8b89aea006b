//! A full disk: a run into a filesystem without room for it is refused before anything starts; a
//! disk that fills up under a running run fails it with the first failure named (the process and its
//! file), leaves every file complete or absent (no truncated weights or `run.json`, no CSV ending in
//! a partial row, no temporary files), and, once there is room again, `--resume` completes it.
//! Uses a real tmpfs (the tests run as root, as CI does).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{scratch, streamrl};

/// A tmpfs of `size` mounted on `dir`, unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(dir).unwrap();
        let r = Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"]).arg(dir).output();
        let r = r.expect("running mount");
        assert!(r.status.success(), "mounting a tmpfs (these tests need root): {}", String::from_utf8_lossy(&r.stderr));
        Tmpfs(dir.to_path_buf())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

fn config(dir: &Path, steps: u64) -> PathBuf {
    let text = format!(
        r#"
experiment = "disk"
seed = 2
steps = {steps}

[task]
name = "quadruped-reach"

[learner]
method = "obgd"

[eval]
every = 1000
episodes = 3

[checkpoint]
every = 2000
keep = 1
"#
    );
    let p = dir.join("disk.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn streamrl_run(args: &[&str]) -> std::process::Output {
    Command::new(streamrl()).args(args).stdin(Stdio::null()).output().expect("running streamrl")
}

#[test]
fn a_run_that_cannot_fit_is_refused_before_it_starts() {
    let dir = scratch("disk-small");
    let fs = Tmpfs::mount(&dir.join("fs"), "300k");
    let cfg = config(&dir, 2_000_000);
    for extra in [&[][..], &["--in-process"][..]] {
        let mut args = vec!["run", cfg.to_str().unwrap(), "--out", fs.0.to_str().unwrap(), "--quiet"];
        args.extend_from_slice(extra);
        let r = streamrl_run(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "a run started on a 300 kB filesystem");
        assert!(err.contains("MB free") && err.contains("disk/2"), "{extra:?}: the error does not say why: {err}");
        assert!(!fs.0.join("disk/2/eval.csv").exists(), "{extra:?}: the run started");
    }
    drop(fs);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_disk_that_fills_up_loses_nothing_whole_and_names_the_first_failure() {
    let dir = scratch("disk-full");
    let fs = Tmpfs::mount(&dir.join("fs"), "48m");
    let cfg = config(&dir, 60_000);
    let out = fs.0.to_str().unwrap().to_string();
    let sup = Command::new(streamrl())
        .args(["run", cfg.to_str().unwrap(), "--out", &out, "--quiet"])
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_dir = fs.0.join("disk/2");
    let t0 = Instant::now();
    // Going, with a first checkpoint to resume from later.
    let first = common::resume::part_path(&run_dir, 2000, common::resume::Part::Learner);
    while !first.exists()
        || std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count() < 4).unwrap_or(true)
    {
        assert!(t0.elapsed() < Duration::from_secs(120), "the run did not get going");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Another program fills the disk, leaving a little room: log lines fit, a checkpoint does not.
    let filler = fs.0.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 64 * 1024];
        while f.write_all(&block).is_ok() {}
    }
    let keep = std::fs::metadata(&filler).unwrap().len() - 96 * 1024;
    std::fs::OpenOptions::new().write(true).open(&filler).unwrap().set_len(keep).unwrap();
    let r = sup.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "the run went on with a full disk: {err}");
    // The first failure: a process, and the file it could not write.
    assert!(
        err.contains("died") && err.contains("No space left on device") && err.contains(run_dir.to_str().unwrap()),
        "{err}"
    );
    // Complete or absent: nothing temporary, no half row, no truncated weights or run record.
    let mut files = Vec::new();
    let mut stack = vec![run_dir.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.path().is_dir() { stack.push(e.path()) } else { files.push(e.path()) }
        }
    }
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy();
        assert!(!name.ends_with(".tmp"), "a temporary file was left: {}", f.display());
        if name.ends_with(".csv") {
            let text = std::fs::read_to_string(f).unwrap();
            assert!(text.ends_with('\n'), "{} ends in a partial row", f.display());
        }
        if name.ends_with(".safetensors") {
            nn::load_tensors(f).unwrap_or_else(|e| panic!("{} is damaged: {e}", f.display()));
        }
        if name == "run.json" {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
            assert_eq!(v["status"], "failed", "{v}");
        }
    }
    // With room again, the run continues from its checkpoint and completes.
    std::fs::remove_file(&filler).unwrap();
    let r = streamrl_run(&["run", "--resume", run_dir.to_str().unwrap(), "--quiet"]);
    assert!(r.status.success(), "resuming after the disk had room again: {}", String::from_utf8_lossy(&r.stderr));
    let rows = std::fs::read_to_string(run_dir.join("eval.csv")).unwrap().lines().count() - 1;
    assert_eq!(rows, 61, "evaluations after the resume");
    drop(fs);
    let _ = std::fs::remove_dir_all(&dir);
}
