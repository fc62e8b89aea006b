//! End-to-end tests of the pipeline: they spawn the real `streamrl`, `sim-proc`, `learner-proc` and
//! `eval-proc` binaries, talking over real iceoryx2 shared memory, on the real rapier world.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::ipc::Namespace;

mod support;
use support::{deterministic_columns, pids_named, process_bin, scratch, streamrl};

fn bin(name: &str) -> PathBuf {
    process_bin(name)
}

/// A short quadruped run: a broken leg from step 1500, evaluations every 1000 steps.
fn short_config(dir: &Path, name: &str, steps: u64, overlap: bool, extra: &str) -> PathBuf {
    let learner = format!("method = \"adaptive-obgd\"\n{extra}");
    support::broken_leg_config(dir, name, 3, steps, &learner, &format!("[pipeline]\noverlap = {overlap}"))
}

fn run_streamrl(args: &[&str]) -> Output {
    Command::new(streamrl()).args(args).stdin(Stdio::null()).output().expect("running streamrl")
}

fn no_leftovers(run_dir: &Path) {
    let files = Namespace::for_run_dir(run_dir).leftover_files();
    assert!(files.is_empty(), "iceoryx2 files left behind: {files:?}");
    let procs = processes_mentioning(run_dir);
    assert!(procs.is_empty(), "processes left behind: {procs:?}");
}

/// PIDs whose command line mentions `needle` (the children get `--run-dir <dir>`).
fn processes_mentioning(needle: &Path) -> Vec<u32> {
    let needle = needle.to_string_lossy().into_owned();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if pid == std::process::id() {
            continue;
        }
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.contains(&needle) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn three_process_and_in_process_runs_are_identical() {
    let dir = scratch("identical");
    let out3 = dir.join("three");
    let out1 = dir.join("one");
    let cfg = short_config(&dir, "same", 4000, false, "");
    let cfg_s = cfg.to_str().unwrap();

    let r = run_streamrl(&["run", cfg_s, "--out", out3.to_str().unwrap(), "--quiet"]);
    assert!(r.status.success(), "three-process run failed: {}", String::from_utf8_lossy(&r.stderr));
    let r = run_streamrl(&["run", cfg_s, "--out", out1.to_str().unwrap(), "--quiet", "--in-process"]);
    assert!(r.status.success(), "in-process run failed: {}", String::from_utf8_lossy(&r.stderr));

    let (d3, d1) = (out3.join("same/3"), out1.join("same/3"));
    let eval3 = deterministic_columns(&d3.join("eval.csv"));
    // Every expected evaluation row: steps 0, 1000, ..., 4000, the broken leg active from 2000 on.
    let steps: Vec<&str> = eval3.iter().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(steps, ["0", "1000", "2000", "3000", "4000"]);
    let phases: Vec<&str> = eval3.iter().skip(1).map(|l| l.split(',').nth(1).unwrap()).collect();
    assert_eq!(phases, ["warm-start", "warm-start", "adaptation", "adaptation", "adaptation"]);
    assert_eq!(eval3, deterministic_columns(&d1.join("eval.csv")), "eval.csv differs between modes");
    let ep3 = std::fs::read(d3.join("episodes.csv")).unwrap();
    assert!(ep3.len() > 100, "episodes.csv is nearly empty");
    assert_eq!(ep3, std::fs::read(d1.join("episodes.csv")).unwrap(), "episodes.csv differs between modes");
    let w3 = std::fs::read(d3.join("final.safetensors")).unwrap();
    assert_eq!(w3, std::fs::read(d1.join("final.safetensors")).unwrap(), "final weights differ between modes");
    for f in ["config.toml", "run.json", "stream.json", "latency-sim.csv", "latency-learner.csv", "latency-eval.csv"] {
        assert!(d3.join(f).exists(), "{f} missing from the run directory");
    }
    no_leftovers(&d3);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn separate_process_executables_of_this_build_run_and_others_are_refused() {
    let dir = scratch("bin-dir");
    let cfg = short_config(&dir, "apart", 2000, false, "");
    let cfg_s = cfg.to_str().unwrap();
    // The separate executables of this build (src/bin/) run a run like streamrl's own subcommands.
    let bins = bin("sim-proc").parent().unwrap().to_path_buf();
    let out = dir.join("apart");
    let r =
        run_streamrl(&["run", cfg_s, "--out", out.to_str().unwrap(), "--quiet", "--bin-dir", bins.to_str().unwrap()]);
    assert!(r.status.success(), "run with --bin-dir failed: {}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(deterministic_columns(&out.join("apart/3/eval.csv")).len(), 1 + 3, "eval.csv rows");

    // One executable of another build (it reports another build id): refused before anything starts,
    // naming both executables.
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    for p in ["learner-proc", "eval-proc"] {
        std::os::unix::fs::symlink(bin(p), other.join(p)).unwrap();
    }
    let stale = other.join("sim-proc");
    std::fs::write(&stale, "#!/bin/sh\necho 0123456789abcdef\n").unwrap();
    std::fs::set_permissions(&stale, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out2 = dir.join("refused");
    let r =
        run_streamrl(&["run", cfg_s, "--out", out2.to_str().unwrap(), "--quiet", "--bin-dir", other.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "a process binary of another build was accepted");
    assert!(
        err.contains("another build")
            && err.contains(stale.to_str().unwrap())
            && err.contains(streamrl().to_str().unwrap()),
        "the error does not name both executables: {err}"
    );
    assert!(!out2.join("apart/3/logs/sim-proc.log").exists(), "a process was started");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_kernel_isa_this_cpu_lacks_is_refused_before_start() {
    let Some(missing) = [nn::simd::Isa::Avx512, nn::simd::Isa::Avx2].into_iter().find(|isa| !isa.is_supported()) else {
        eprintln!("this CPU runs every ISA; nothing to refuse");
        return;
    };
    let dir = scratch("isa");
    let cfg = short_config(&dir, "isa", 2000, false, &format!("isa = \"{}\"", missing.name()));
    // The extra line lands after [learner]'s method, inside [learner].
    for extra in [&[][..], &["--in-process"][..]] {
        let out = dir.join(format!("runs{}", extra.len()));
        let mut args = vec!["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
        args.extend_from_slice(extra);
        let r = run_streamrl(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "a run with learner.isa = {} started on a CPU without it", missing.name());
        assert!(err.contains("learner.isa") && err.contains(missing.name()), "{extra:?}: {err}");
        assert!(!out.join("isa/3/logs/learner-proc.log").exists(), "a process was started");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Run `cfg` three-process and in-process into `dir`; both must succeed with the same deterministic
/// eval.csv columns and bit-identical final weights. Returns the in-process run directory.
fn three_process_equals_in_process(dir: &Path, cfg: &Path, run: &str) -> PathBuf {
    let cfg_s = cfg.to_str().unwrap();
    let (out3, out1) = (dir.join("three"), dir.join("one"));
    let r = run_streamrl(&["run", cfg_s, "--out", out3.to_str().unwrap(), "--quiet"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let r = run_streamrl(&["run", cfg_s, "--out", out1.to_str().unwrap(), "--quiet", "--in-process"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (d3, d1) = (out3.join(run), out1.join(run));
    assert_eq!(deterministic_columns(&d3.join("eval.csv")), deterministic_columns(&d1.join("eval.csv")));
    assert_eq!(
        std::fs::read(d3.join("final.safetensors")).unwrap(),
        std::fs::read(d1.join("final.safetensors")).unwrap()
    );
    d1
}

#[test]
fn normalised_observations_reach_eval_identically() {
    // With `normalize_obs`, snapshots carry the normaliser's statistics; both modes must agree.
    let dir = scratch("norm");
    let cfg = short_config(&dir, "norm", 2500, false, "normalize_obs = true\nscale_reward = true");
    three_process_equals_in_process(&dir, &cfg, "norm/3");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn overlapped_mode_matches_in_process_overlapped() {
    let dir = scratch("overlap");
    let cfg = short_config(&dir, "ov", 2500, true, "");
    let d1 = three_process_equals_in_process(&dir, &cfg, "ov/3");
    let out1 = dir.join("one");
    // The one-step policy lag makes overlapped learning differ from lockstep learning.
    let lock = short_config(&dir, "lock", 2500, false, "");
    let r = run_streamrl(&["run", lock.to_str().unwrap(), "--out", out1.to_str().unwrap(), "--quiet", "--in-process"]);
    assert!(r.status.success());
    assert_ne!(
        std::fs::read(out1.join("lock/3/final.safetensors")).unwrap(),
        std::fs::read(d1.join("final.safetensors")).unwrap(),
        "overlapped mode should learn with a one-step policy lag"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Interrupts (SIGINT: clean shutdown of the whole run) a supervisor still held when dropped.
struct Interrupt(Option<std::process::Child>);

impl Drop for Interrupt {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            // SAFETY: signalling our own child process.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            let _ = child.wait();
        }
    }
}

/// Start a long run, SIGKILL `victim` after it is up, and check the supervisor's reaction.
fn kill_child(victim: &str) {
    let dir = scratch(&format!("kill-{victim}"));
    let cfg = short_config(&dir, "kill", 5_000_000, false, "");
    let out = dir.join("runs");
    let sup = support::spawn_run(&cfg, &out);
    // A failing assertion must not leave a 5M-step run behind: the guard interrupts it on unwind.
    let mut sup = Interrupt(Some(sup));
    let run_dir = out.join("kill/3");
    // Wait until the stream is flowing (an evaluation after learning was written: eval.csv rows are
    // flushed one by one), then find the victim's pid.
    let t0 = Instant::now();
    let pid = loop {
        assert!(t0.elapsed() < Duration::from_secs(120), "run did not start");
        let flowing = std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count() > 2).unwrap_or(false);
        let pid = pids_named(victim, &run_dir).first().map(|&p| p as u32);
        if let (true, Some(pid)) = (flowing, pid) {
            break pid;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // While it runs, the run's shared memory, service files and their directories are its user's only.
    let ns = Namespace::for_run_dir(&run_dir);
    let files = ns.leftover_files();
    assert!(files.iter().any(|f| f.starts_with("/dev/shm")), "no shared memory found for the run");
    let dirs = [common::ipc::iox_root(), ns.root_dir()];
    for f in files.iter().chain(dirs.iter()) {
        use std::os::unix::fs::MetadataExt;
        let mode = std::fs::metadata(f).unwrap().mode();
        assert_eq!(mode & 0o077, 0, "{} has mode {:o}: group or others can access it", f.display(), mode & 0o777);
    }
    // SAFETY: sending SIGKILL to a child process of this test's run.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let killed_at = Instant::now();
    let status = loop {
        if let Some(s) = sup.0.as_mut().unwrap().try_wait().unwrap() {
            break s;
        }
        assert!(killed_at.elapsed() < Duration::from_secs(2), "supervisor still running 2 s after {victim} was killed");
        std::thread::sleep(Duration::from_millis(10));
    };
    let output = sup.0.take().unwrap().wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!status.success(), "supervisor exited successfully after {victim} was killed");
    assert!(
        stderr.contains(&format!("{victim} died")) && stderr.contains("SIGKILL"),
        "stderr does not name {victim}: {stderr}"
    );
    no_leftovers(&run_dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn killing_sim_proc_stops_the_run() {
    kill_child("sim-proc");
}

#[test]
fn killing_learner_proc_stops_the_run() {
    kill_child("learner-proc");
}

#[test]
fn killing_eval_proc_stops_the_run() {
    kill_child("eval-proc");
}

#[test]
fn interrupt_is_a_clean_shutdown() {
    let dir = scratch("interrupt");
    let cfg = short_config(&dir, "int", 5_000_000, false, "");
    let out = dir.join("runs");
    let sup = support::spawn_run(&cfg, &out);
    let mut sup = Interrupt(Some(sup));
    let run_dir = out.join("int/3");
    let t0 = Instant::now();
    while std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count() < 3).unwrap_or(true) {
        assert!(t0.elapsed() < Duration::from_secs(120), "no evaluations written");
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: SIGINT to our own child, as Ctrl-C would.
    unsafe { libc::kill(sup.0.as_ref().unwrap().id() as i32, libc::SIGINT) };
    let output = sup.0.take().unwrap().wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(130), "{}", String::from_utf8_lossy(&output.stderr));
    assert!(run_dir.join("interrupted.safetensors").exists(), "learner did not save on shutdown");
    let summary = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    // It says how far it got (at least the 1,000 steps of its second evaluation), not 0.
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert!(v["steps"].as_u64().unwrap() >= 1000, "{summary}");
    // A clean shutdown is no error in any process's log.
    for p in ["sim-proc", "learner-proc", "eval-proc"] {
        let log = std::fs::read_to_string(run_dir.join("logs").join(format!("{p}.log"))).unwrap();
        assert!(!log.contains("ERROR"), "{p}.log has an error after a clean shutdown:\n{log}");
    }
    no_leftovers(&run_dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Start the three binaries by hand (no supervisor) and return the outputs once the learner or eval-proc
/// has exited; the rest are killed.
fn run_by_hand(dir: &Path, sim_args: &[&str], eval_config: Option<&Path>) -> (Output, Output) {
    let cfg = short_config(dir, "hand", 100_000, false, "");
    let run_dir = dir.join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    let ns = format!("srltest{}{}", std::process::id(), sim_args.len());
    let spawn = |name: &str, config: &Path, extra: &[&str]| {
        Command::new(bin(name))
            .args(["--run-dir", run_dir.to_str().unwrap(), "--namespace", &ns, "--config", config.to_str().unwrap()])
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut eval = spawn("eval-proc", eval_config.unwrap_or(&cfg), &[]);
    let mut learner = spawn("learner-proc", &cfg, &[]);
    let mut sim = spawn("sim-proc", &cfg, sim_args);
    let t0 = Instant::now();
    while learner.try_wait().unwrap().is_none() && eval.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(30), "neither learner nor eval refused");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    for c in [&mut eval, &mut learner, &mut sim] {
        let _ = c.kill();
    }
    let _ = sim.wait();
    let _ = Namespace::named(&ns).remove_all();
    (learner.wait_with_output().unwrap(), eval.wait_with_output().unwrap())
}

#[test]
fn a_peer_with_another_protocol_version_is_refused() {
    let dir = scratch("protocol");
    let (learner, _) = run_by_hand(&dir, &["--protocol-version", "99"], None);
    let err = String::from_utf8_lossy(&learner.stderr);
    assert!(!learner.status.success());
    assert!(
        err.contains("protocol version mismatch")
            && err.contains("v99")
            && err.contains(&format!("v{}", common::wire::PROTOCOL_VERSION)),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_peer_with_another_architecture_is_refused() {
    let dir = scratch("arch");
    let other = short_config(&dir, "other", 100_000, false, "hidden = 128");
    let (_, eval) = run_by_hand(&dir, &[], Some(&other));
    let err = String::from_utf8_lossy(&eval.stderr);
    assert!(!eval.status.success());
    assert!(err.contains("architecture id mismatch"), "{err}");
    let ids: Vec<String> = [256usize, 128]
        .iter()
        .map(|h| {
            let a = nn::Arch::mlp(35, 12, *h, 3, nn::LayerNorm::None);
            format!("{:#018x}", a.id())
        })
        .collect();
    assert!(ids.iter().all(|id| err.contains(id)), "error should name both ids {ids:?}: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_config_names_file_and_field() {
    let dir = scratch("badcfg");
    let cfg = short_config(&dir, "bad", 1000, false, "kappa_policy = -3.0");
    let r = run_streamrl(&["run", cfg.to_str().unwrap(), "--out", dir.join("runs").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(err.contains("bad.toml") && err.contains("learner.kappa_policy") && err.contains("positive"), "{err}");
    let cfg = short_config(&dir, "typo", 1000, false, "kapa_policy = 3.0");
    let r = run_streamrl(&["run", cfg.to_str().unwrap(), "--out", dir.join("runs").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(err.contains("typo.toml") && err.contains("kapa_policy"), "{err}");
    // A bad command-line value is named as the command line's, not as the file's field.
    let cfg = short_config(&dir, "good", 1000, false, "");
    let r = run_streamrl(&["run", cfg.to_str().unwrap(), "--steps", "0", "--out", dir.join("runs").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("--steps") && !err.contains("field `steps`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_shipped_config_loads() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    let mut stack = vec![root];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                // Each directory holds one kind of file; a sweep must also name configs that load.
                match d.file_name().and_then(|n| n.to_str()) {
                    Some("pretrain") => {
                        drop(common::config::PretrainConfig::load(&p).unwrap_or_else(|e| panic!("{e}")))
                    }
                    Some("sweeps") => {
                        let sweep = streamrl::sweep::SweepFile::load(&p).unwrap_or_else(|e| panic!("{e}"));
                        let jobs =
                            streamrl::sweep::plan(&sweep, &p, Path::new("runs/x")).unwrap_or_else(|e| panic!("{e}"));
                        assert!(!jobs.is_empty(), "{}: plans no runs", p.display());
                    }
                    _ => drop(common::config::RunConfig::load(&p).unwrap_or_else(|e| panic!("{e}"))),
                }
                n += 1;
            }
        }
    }
    assert!(n >= 16, "expected the quickstart and the 15 Table 1 configs, found {n}");
}
