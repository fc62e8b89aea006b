//! External worlds from Python (docs/protocol.md, "External worlds"): the package `python/streamrl_world`
//! with the official iceoryx2 bindings, driven by the real processes.
//!
//! Needs a Python with `pip install ./python gymnasium` (`STREAMRL_PYTHON`, default `python3`). Without
//! one these tests say so and pass, unless `STREAMRL_REQUIRE_PYTHON` is set (CI sets it, `.ci/run`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{scratch, streamrl};

/// The Python to run worlds with, if it has the package and gymnasium.
fn python() -> Option<String> {
    let py = std::env::var("STREAMRL_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", "import streamrl_world, gymnasium"])
        .stdin(Stdio::null())
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    let msg = format!("{py} cannot import streamrl_world and gymnasium (pip install ./python gymnasium)");
    if std::env::var_os("STREAMRL_REQUIRE_PYTHON").is_some() {
        panic!("{msg}");
    }
    eprintln!("skipped: {msg}; set STREAMRL_PYTHON to a Python that can");
    None
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A config of the reach world (tests/worlds/reach.py) with `extra` world arguments and task fields.
fn reach_config(dir: &Path, py: &str, steps: u64, world_args: &[&str], task_extra: &str) -> PathBuf {
    let script = root().join("tests/worlds/reach.py");
    let mut command = vec![py.to_string(), script.display().to_string()];
    command.extend(world_args.iter().map(|s| s.to_string()));
    // The run directory in the command line lets the test find this run's worlds.
    command.push(format!("--tag={}", dir.display()));
    let text = format!(
        "experiment = \"reach\"\nseed = 0\nsteps = {steps}\n\n[task]\nname = \"external\"\ncommand = {command:?}\n\
         {task_extra}\n\n[learner]\nmethod = \"obgd\"\nhidden = 64\nhidden_layers = 2\nnormalize_obs = true\n\
         scale_reward = true\n\n[eval]\nevery = 2_500\nepisodes = 20\nactions = \"mean\"\n"
    );
    let path = dir.join("reach.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn run(config: &Path, out: &Path) -> std::process::Output {
    Command::new(streamrl())
        .args(["run", config.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .current_dir(root())
        .stdin(Stdio::null())
        .output()
        .expect("running streamrl")
}

fn no_leftovers(run_dir: &Path) {
    let ns = common::ipc::Namespace::for_run_dir(run_dir);
    let left = ns.leftover_files();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

/// The ctypes mirrors have the Rust types' names, sizes, alignments and every field's offset.
#[test]
fn wire_structs_match_across_languages() {
    let Some(py) = python() else { return };
    let out = Command::new(&py).args(["-m", "streamrl_world", "--layout"]).output().expect("python");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let layout: serde_json::Value = serde_json::from_slice(&out.stdout).expect("layout JSON");
    let rust = common::wire::layout();
    let names: Vec<&str> = rust.iter().map(|t| t.0).collect();
    let py_names: Vec<&str> = layout.as_object().unwrap().keys().map(String::as_str).collect();
    for n in &names {
        assert!(py_names.contains(n), "python/streamrl_world/wire.py has no {n} (it has {py_names:?})");
    }
    for (name, size, align, fields) in rust {
        let t = &layout[name];
        assert_eq!(t["size"], size, "{name}: size in Python {} against Rust {size}", t["size"]);
        assert_eq!(t["align"], align, "{name}: alignment in Python {} against Rust {align}", t["align"]);
        let py_fields = t["fields"].as_object().unwrap();
        assert_eq!(py_fields.len(), fields.len(), "{name}: fields in Python {py_fields:?} against Rust {fields:?}");
        for (field, offset) in fields {
            assert_eq!(
                py_fields.get(field),
                Some(&offset.into()),
                "{name}.{field}: Rust offset {offset}, Python {:?}",
                py_fields.get(field)
            );
        }
    }
    let version = Command::new(&py)
        .args(["-c", "from streamrl_world import wire; print(wire.PROTOCOL_VERSION, wire.MAX_OBS, wire.MAX_ACT)"])
        .output()
        .unwrap();
    let got = String::from_utf8_lossy(&version.stdout).trim().to_string();
    let want = format!("{} {} {}", common::wire::PROTOCOL_VERSION, common::wire::MAX_OBS, common::wire::MAX_ACT);
    assert_eq!(got, want, "python's PROTOCOL_VERSION MAX_OBS MAX_ACT against Rust's");
}

/// `python -m streamrl_world ENV --time-feature` appends the streaming-drl time feature
/// (docs/algorithms/stream-ac.md, "Time feature"): one more entry, −0.5 on the reset and the first
/// step, then +1/T per step up to 0.5 − 1/T at the truncation of a full episode (Pendulum-v1, T = 200),
/// −0.5 again after the next reset; `--max-episode-steps` sets T; the other entries are the env's.
#[test]
fn the_time_feature_counts_the_episode_as_the_reference_does() {
    let Some(py) = python() else { return };
    let script = r#"
import json, numpy as np, gymnasium as gym
from streamrl_world.__main__ import parser, make_env
out = {}
for extra in ([], ["--max-episode-steps", "50"]):
    env = make_env(parser().parse_args(["Pendulum-v1", "--time-feature"] + extra))
    plain = gym.make("Pendulum-v1", **({"max_episode_steps": 50} if extra else {}))
    obs, _ = env.reset(seed=3)
    ref, _ = plain.reset(seed=3)
    same = bool(np.array_equal(obs[:-1], ref.astype(np.float32)))
    times = [float(obs[-1])]
    truncated = False
    while not truncated:
        a = np.full(1, 0.3, dtype=np.float32)
        obs, _, _, truncated, _ = env.step(a)
        ref, _, _, _, _ = plain.step(a)
        same = same and bool(np.array_equal(obs[:-1], ref.astype(np.float32)))
        times.append(float(obs[-1]))
    obs, _ = env.reset()
    out[len(extra)] = {"shape": list(env.observation_space.shape), "times": times, "after": float(obs[-1]), "same": same}
print(json.dumps(out))
"#;
    let out = Command::new(&py)
        .args(["-c", script])
        .env("PYTHONPATH", root().join("python"))
        .stdin(Stdio::null())
        .output()
        .expect("python");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for (key, limit) in [("0", 200usize), ("2", 50)] {
        let r = &v[key];
        assert_eq!(r["shape"], serde_json::json!([4]), "{key}: Pendulum's 3 entries and the time: {r}");
        assert_eq!(r["same"], true, "{key}: the env's own entries changed: {r}");
        let times: Vec<f64> = r["times"].as_array().unwrap().iter().map(|t| t.as_f64().unwrap()).collect();
        assert_eq!(times.len(), limit + 1, "{key}: reset plus {limit} steps");
        assert_eq!((times[0], times[1]), (-0.5, -0.5), "{key}: the reset and the first step");
        for (k, t) in times.iter().enumerate().skip(1) {
            let want = -0.5 + (k - 1) as f64 / limit as f64;
            assert!((t - want).abs() < 1e-6, "{key}: step {k}: {t}, expected {want}");
        }
        assert_eq!(r["after"], -0.5, "{key}: a reset starts the count again");
    }
}

/// A gymnasium env through the real processes learns its task: from 0.15 success (return -9.5) to
/// 1.0 (return -0.014) in 10,000 steps. Measured with the training world's reward negated (what a
/// sign-flipped update does): success 0.05, return -22.1; the thresholds sit between.
#[test]
fn a_gymnasium_world_is_learnt_through_the_real_processes() {
    let Some(py) = python() else { return };
    let dir = scratch("python-world-learns");
    let config = reach_config(&dir, &py, 10_000, &[], "");
    let t0 = Instant::now();
    let r = run(&config, &dir.join("out"));
    assert!(r.status.success(), "run failed: {}", String::from_utf8_lossy(&r.stderr));
    let run_dir = dir.join("out/reach/0");
    let eval = std::fs::read_to_string(run_dir.join("eval.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        eval.lines().skip(1).map(|l| l.split(',').filter_map(|c| c.parse().ok()).collect()).collect();
    assert_eq!(rows.len(), 5, "evaluations at 0, 2500, ..., 10000:\n{eval}");
    // columns (numeric ones): step, success_rate, mean_return, mean_length, episodes, wall_seconds
    let last = rows.last().unwrap();
    assert!(last[1] >= 0.8 && last[2] > -2.0, "not learnt (success {}, return {}):\n{eval}", last[1], last[2]);
    assert!(last[2] > rows[0][2] + 5.0, "return did not improve:\n{eval}");
    let episodes = std::fs::read_to_string(run_dir.join("episodes.csv")).unwrap();
    assert!(episodes.lines().count() > 100, "episodes.csv: {} lines", episodes.lines().count());
    let cfg = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(cfg.contains("obs_dim = 1") && cfg.contains("act_dim = 1"), "handshake sizes not recorded:\n{cfg}");
    let record = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(record.contains("\"reports_success\": true"), "the world's success flag not recorded:\n{record}");
    no_leftovers(&run_dir);
    eprintln!("learnt in {:.1} s", t0.elapsed().as_secs_f64());
}

/// A world without `info["success"]` is recorded as such (`run.json` `reports_success: false`), and
/// `streamrl report` tabulates and plots its return instead of its success rate
/// (docs/experiment.md, "Metrics").
#[test]
fn a_world_without_success_is_reported_by_its_return() {
    let Some(py) = python() else { return };
    let dir = scratch("python-world-no-success");
    let config = reach_config(&dir, &py, 2_500, &["--no-success"], "");
    let out = dir.join("out");
    let r = run(&config, &out);
    assert!(r.status.success(), "run failed: {}", String::from_utf8_lossy(&r.stderr));
    let run_dir = out.join("reach/0");
    let record = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(record.contains("\"reports_success\": false"), "{record}");
    let world = std::fs::read_to_string(run_dir.join("world.json")).unwrap();
    assert!(world.contains("Reach1D"), "{world}");
    no_leftovers(&run_dir);
    let report = Command::new(streamrl()).args(["report", out.to_str().unwrap()]).output().expect("streamrl report");
    assert!(report.status.success(), "report failed: {}", String::from_utf8_lossy(&report.stderr));
    let table = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(table.starts_with("# Average returns ± std across seeds on external"), "{table}");
    assert!(table.contains("external (No Change) Max return | external (No Change) Mean return"), "{table}");
    // Returns of the reach task are negative (−|a − t| per step); a success rate would be 0.000.
    let row = table.lines().find(|l| l.starts_with("| ObGD |")).unwrap_or_else(|| panic!("{table}"));
    assert!(row.contains("-"), "not returns: {row}");
    let svg = std::fs::read_to_string(out.join("curves.svg")).unwrap();
    assert!(svg.contains("mean return") && svg.contains("Return over the stream"), "the plot's axis");
}

/// Sizes the learner's network does not take are refused at the handshake, naming both.
#[test]
fn a_size_mismatch_is_refused_naming_both() {
    let Some(py) = python() else { return };
    let dir = scratch("python-world-mismatch");
    let config = reach_config(&dir, &py, 1_000, &[], "obs_dim = 4");
    let r = run(&config, &dir.join("out"));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "a mismatch ran");
    assert!(err.contains("has obs 1, act 1") && err.contains("takes obs 4, act 1"), "{err}");
    no_leftovers(&dir.join("out/reach/0"));
}

/// A world killed with SIGKILL mid-run is detected and named; no process or shared memory stays.
#[test]
fn a_killed_world_is_named() {
    let Some(py) = python() else { return };
    let err = signal_the_train_world("python-world-killed", &py, "", libc::SIGKILL);
    assert!(err.contains("train-world died (killed by signal 9 (SIGKILL))"), "{err}");
}

/// A world that stops answering (SIGSTOP) is named as the one that stalled, and killed.
#[test]
fn a_hung_world_is_named() {
    let Some(py) = python() else { return };
    let err = signal_the_train_world("python-world-hung", &py, "\n[supervisor]\nstall_timeout = 2", libc::SIGSTOP);
    assert!(
        err.contains("train-world stalled: no progress for") && err.contains("while answering sim-proc's request"),
        "{err}"
    );
}

/// Start a long run, send `signal` to its training world once it streams, and return the run's
/// error output after checking that it failed and left no world process or shared memory behind.
fn signal_the_train_world(name: &str, py: &str, extra: &str, signal: i32) -> String {
    let dir = scratch(name);
    let config = reach_config(&dir, py, 10_000_000, &[], extra);
    let child = Command::new(streamrl())
        .args(["run", config.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap(), "--quiet"])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_dir = dir.join("out/reach/0");
    let tag = format!("--tag={}", dir.display());
    let t0 = Instant::now();
    let world = loop {
        assert!(t0.elapsed() < Duration::from_secs(60), "the run did not start streaming");
        let streaming =
            std::fs::read_to_string(run_dir.join("logs/sim-proc.log")).is_ok_and(|l| l.contains("streaming"));
        let worlds = worlds_with(&tag);
        if streaming && worlds.len() == 2 {
            break worlds.into_iter().find(|(_, env)| env.contains("STREAMRL_WORLD=train")).unwrap().0;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill(2) on the world process this test's run started.
    unsafe { libc::kill(world, signal) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "the run succeeded");
    assert!(worlds_with(&tag).is_empty(), "a world outlived the run");
    no_leftovers(&run_dir);
    err
}

/// SIGTERM to every process of a run at once, its Python worlds included (a Slurm cancel or
/// preemption), is a clean shutdown: the worlds pass theirs on to the supervisor, which checkpoints
/// the current step. `--resume` then starts fresh worlds, replays the interrupted episode into the
/// training world, and the run ends bit-identical to an uninterrupted one (docs/protocol.md,
/// "Resuming an external world").
#[test]
fn signalling_every_process_stops_cleanly_and_the_run_resumes_bit_for_bit() {
    let Some(py) = python() else { return };
    let dir = scratch("python-world-resume");
    // Episodes of exactly 200 steps: the shutdown lands inside one unless its step is a multiple of 200.
    // At ≥ 1 ms a training step the run lasts ≥ 6 s, so the signal after the second evaluation (step
    // 2500) lands before its end on a machine of any speed.
    let world = ["--horizon=200", "--no-terminate", "--step-delay-ms=1"];
    let config = reach_config(&dir, &py, 6_000, &world, "");
    let text = std::fs::read_to_string(&config).unwrap().replace("episodes = 20", "episodes = 2");
    std::fs::write(&config, text + "\n[checkpoint]\nevery = 0\n").unwrap();
    let r = run(&config, &dir.join("reference"));
    assert!(r.status.success(), "reference run failed: {}", String::from_utf8_lossy(&r.stderr));
    let reference = dir.join("reference/reach/0");

    let child = support::spawn_run(&config, &dir.join("out"));
    let run_dir = dir.join("out/reach/0");
    let t0 = Instant::now();
    while std::fs::read_to_string(run_dir.join("eval.csv")).map(|t| t.lines().count() <= 2).unwrap_or(true) {
        assert!(t0.elapsed() < Duration::from_secs(120), "no second evaluation");
        std::thread::sleep(Duration::from_millis(5));
    }
    let tag = format!("--tag={}", dir.display());
    let mut pids: Vec<i32> = worlds_with(&tag).into_iter().map(|(pid, _)| pid).collect();
    assert_eq!(pids.len(), 2, "two worlds running");
    for name in ["sim-proc", "learner-proc", "eval-proc"] {
        pids.extend(support::pids_named(name, &run_dir));
    }
    pids.push(child.id() as i32);
    for pid in pids {
        // SAFETY: kill(2) on processes of this test's run.
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(130), "not a clean shutdown: {err}");
    let steps = common::resume::list_steps(&run_dir, common::resume::Part::Sim);
    assert_eq!(steps.len(), 1, "one shutdown checkpoint: {steps:?}");
    assert!(worlds_with(&tag).is_empty(), "a world outlived the run");

    let r = Command::new(streamrl())
        .args(["run", "--resume", run_dir.to_str().unwrap(), "--quiet"])
        .stdin(Stdio::null())
        .output()
        .expect("streamrl run --resume");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "resumed run failed: {err}");
    assert!(err.contains(&format!("from step {}", steps[0])), "{err}");
    let sim_log = std::fs::read_to_string(run_dir.join("logs/sim-proc.log")).unwrap();
    assert!(!sim_log.contains("not deterministic"), "the replay did not arrive at the saved state:\n{sim_log}");
    if !steps[0].is_multiple_of(200) {
        let replayed = format!("replayed the episode under way ({} steps)", steps[0] % 200);
        assert!(sim_log.contains(&replayed), "no replay of the interrupted episode ({replayed}):\n{sim_log}");
    }
    assert_eq!(
        support::deterministic_columns(&run_dir.join("eval.csv")),
        support::deterministic_columns(&reference.join("eval.csv")),
        "eval.csv differs from the uninterrupted run"
    );
    for file in ["episodes.csv", "final.safetensors"] {
        assert!(
            std::fs::read(run_dir.join(file)).unwrap() == std::fs::read(reference.join(file)).unwrap(),
            "{file} differs from the uninterrupted run"
        );
    }
    no_leftovers(&run_dir);
}

/// (pid, environment) of the processes whose command line has `tag`.
fn worlds_with(tag: &str) -> Vec<(i32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        if String::from_utf8_lossy(&cmd).split('\0').any(|a| a == tag) {
            let env = std::fs::read(e.path().join("environ")).unwrap_or_default();
            out.push((pid, String::from_utf8_lossy(&env).replace('\0', "\n")));
        }
    }
    out
}

/// Real tasks fit the wire: a world of Humanoid-v5's sizes (obs 348, act 17) runs end to end.
#[test]
fn a_world_of_humanoid_sizes_fits_the_wire() {
    let Some(py) = python() else { return };
    let dir = scratch("python-world-humanoid-sizes");
    let config = reach_config(&dir, &py, 2_500, &["--obs-dim=348", "--act-dim=17"], "");
    let r = run(&config, &dir.join("out"));
    assert!(r.status.success(), "run failed: {}", String::from_utf8_lossy(&r.stderr));
    let run_dir = dir.join("out/reach/0");
    let cfg = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(cfg.contains("obs_dim = 348") && cfg.contains("act_dim = 17"), "{cfg}");
    let rows = std::fs::read_to_string(run_dir.join("eval.csv")).unwrap().lines().count() - 1;
    assert_eq!(rows, 2, "evaluations at 0 and 2500");
    no_leftovers(&run_dir);
}

/// `streamrl bench bridge` runs its three modes through the real bridge and prints a row for each
/// (the numbers themselves are a benchmark, reported by hand in README "Your own world").
#[test]
fn the_bridge_benchmark_measures_every_mode() {
    let Some(py) = python() else { return };
    let out = Command::new(streamrl())
        .args(["bench", "bridge", "--python", &py, "--round-trips", "300"])
        .stdin(Stdio::null())
        .output()
        .expect("running streamrl bench bridge");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    for mode in ["block", "spin-then-block", "spin"] {
        let row =
            stdout.lines().find(|l| l.split_whitespace().next() == Some(mode)).unwrap_or_else(|| panic!("{stdout}"));
        let numbers: Vec<f64> = row.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
        assert!(numbers.len() == 6 && numbers[..4].iter().all(|&x| x > 0.0), "{row}");
    }
}
