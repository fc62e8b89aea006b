//! `streamrl sweep` and `streamrl report` end to end: a tiny sweep (2 methods × 1 scenario × 2 seeds, plus
//! an evaluate-only run) of the real three-process pipeline, its report, and the sweep's resume rules
//! (complete runs are skipped; a run directory whose `eval.csv` lost rows is run again).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::ipc::Namespace;

mod support;
use support::{scratch, streamrl};

/// Run `streamrl <args>` in `cwd`; panics with its stderr unless it succeeds. Returns its stderr.
fn streamrl_ok(cwd: &Path, args: &[&str]) -> String {
    let out: Output =
        Command::new(streamrl()).args(args).current_dir(cwd).stdin(Stdio::null()).output().expect("running streamrl");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "streamrl {args:?} failed ({}):\n{stderr}", out.status);
    stderr
}

const STEPS: u64 = 4000;
const START: u64 = 2000;
const EVERY: u64 = 500;
const EPISODES: u32 = 3;

/// A tiny quadruped-reach run of `method`: a broken leg from half the run, evaluations every 500 steps.
fn write_config(dir: &Path, method: &str) -> PathBuf {
    let text = format!(
        "experiment = \"sr-broken-leg-{method}\"\nseed = 0\nsteps = {STEPS}\n\n[task]\nname = \"quadruped-reach\"\n\n\
         [scenario]\npreset = \"broken-leg\"\nstart = {START}\n\n[learner]\nmethod = \"{method}\"\n\n\
         [eval]\nevery = {EVERY}\nepisodes = {EPISODES}\n"
    );
    let p = dir.join(format!("broken-leg-{method}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// `eval.csv` as (step, phase, episodes) rows, checked against its header.
fn eval_rows(run: &Path) -> Vec<(u64, String, u32)> {
    let text = std::fs::read_to_string(run.join("eval.csv")).unwrap_or_else(|e| panic!("{}: {e}", run.display()));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(common::records::EVAL_HEADER), "{}: eval.csv header", run.display());
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 7, "{}: bad eval.csv row {l:?}", run.display());
            let rate: f64 = f[2].parse().unwrap();
            assert!((0.0..=1.0).contains(&rate), "{}: success rate {rate}", run.display());
            (f[0].parse().unwrap(), f[1].to_string(), f[5].parse().unwrap())
        })
        .collect()
}

fn run_json(run: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(run.join("run.json")).unwrap_or_else(|e| panic!("{}: {e}", run.display()));
    serde_json::from_str(&text).unwrap()
}

/// Every column of `eval.csv` but the trailing wall time (deterministic for a config and seed).
fn deterministic_columns(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("eval.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// The sweep's summary line: "N runs + M evaluations: a complete (skipped), b incomplete (...), c
/// changed, d new".
fn plan_line(stderr: &str) -> &str {
    stderr.lines().find(|l| l.contains(" evaluations: ")).unwrap_or_else(|| panic!("no sweep plan line in:\n{stderr}"))
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 24 && &bytes[12..16] == b"IHDR", "no IHDR chunk");
    let be = |b: &[u8]| u32::from_be_bytes(b.try_into().unwrap());
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn sweep_then_report_then_resume() {
    let dir = scratch("sweep-report");
    let methods = ["obgd", "adaptive-obgd"];
    for m in methods {
        write_config(&dir, m);
    }
    // `{scenario}` expands to the one scenario; the evaluate entry carries its own seed list.
    let d = dir.display();
    let sweep = dir.join("tiny.toml");
    std::fs::write(
        &sweep,
        format!(
            "out = \"not-used\"\njobs = 1\nseeds = [0, 1]\nscenarios = [\"broken-leg\"]\n\
             runs = [\"{d}/{{scenario}}-obgd.toml\", \"{d}/{{scenario}}-adaptive-obgd.toml\"]\n\
             evaluate = [{{ config = \"{d}/{{scenario}}-adaptive-obgd.toml\", seeds = [0] }}]\n"
        ),
    )
    .unwrap();
    let out = dir.join("results");
    let (sweep_s, out_s) = (sweep.to_str().unwrap(), out.to_str().unwrap());
    let sweep_args = ["sweep", sweep_s, "--out", out_s, "--jobs", "2", "--quiet"];

    // 1. The first sweep runs everything.
    let t0 = std::time::Instant::now();
    let err = streamrl_ok(&dir, &sweep_args);
    eprintln!("first sweep: {:.1}s", t0.elapsed().as_secs_f64());
    assert!(
        plan_line(&err).contains("4 runs + 1 evaluations: 0 complete (skipped), 0 incomplete"),
        "{}",
        plan_line(&err)
    );
    assert!(plan_line(&err).contains("5 new; 2 at a time"), "{}", plan_line(&err));
    assert!(!dir.join("not-used").exists(), "--out must override the file's `out`");

    let expected_steps: Vec<u64> = (0..=STEPS / EVERY).map(|i| i * EVERY).collect();
    let mut learn_dirs = Vec::new();
    for m in methods {
        for seed in [0, 1] {
            let run = out.join(format!("sr-broken-leg-{m}/{seed}"));
            let summary = run_json(&run);
            assert_eq!(summary["status"], "complete", "{}", run.display());
            assert_eq!(summary["mode"], "three-process", "{}", run.display());
            assert_eq!(summary["steps"], STEPS, "{}", run.display());
            let rows = eval_rows(&run);
            assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), expected_steps, "{}", run.display());
            // An evaluation at step k sees transition k − 1's world: 2000 is still the unchanged world.
            for (step, phase, episodes) in &rows {
                let want = if *step > START { "adaptation" } else { "warm-start" };
                assert_eq!(phase, want, "{}: step {step}", run.display());
                assert_eq!(*episodes, EPISODES, "{}: step {step}", run.display());
            }
            let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
            assert!(cfg.contains(&format!("seed = {seed}")), "{}: the sweep's seed is saved", run.display());
            let files = Namespace::for_run_dir(&run).leftover_files();
            assert!(files.is_empty(), "iceoryx2 files left behind: {files:?}");
            learn_dirs.push(run);
        }
    }
    let eval_run = out.join("sr-broken-leg-adaptive-obgd-fresh/0");
    assert_eq!(run_json(&eval_run)["mode"], "evaluate");
    assert_eq!(run_json(&eval_run)["status"], "complete");
    assert_eq!(eval_rows(&eval_run), [(START + 1, "adaptation".to_string(), EPISODES)]);
    assert!(!out.join("sr-broken-leg-adaptive-obgd-fresh/1").exists(), "the evaluate entry has only seed 0");
    let mut all_dirs = learn_dirs.clone();
    all_dirs.push(eval_run.clone());
    // Different seeds learn differently (each run really ran with its own seed).
    assert_ne!(
        std::fs::read(learn_dirs[0].join("episodes.csv")).unwrap(),
        std::fs::read(learn_dirs[1].join("episodes.csv")).unwrap()
    );

    // 2. The report.
    let report = dir.join("report");
    let err = streamrl_ok(&dir, &["report", out_s, "--out", report.to_str().unwrap()]);
    assert!(err.contains("report of 5 runs"), "{err}");
    assert!(!err.contains("left out"), "{err}");
    let read = |f: &str| std::fs::read_to_string(report.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    let t1 = read("table1.md");
    assert!(t1.contains("| Method | Broken Leg Max | Broken Leg Mean |"), "{t1}");
    for row in ["| ObGD | ", "| AdaptiveObGD | ", "| Fresh Network (no checkpoint) | "] {
        assert!(t1.contains(row), "table1.md has no row {row:?}:\n{t1}");
    }
    // Two seeds per learning cell is the usual count; the one-seed evaluate-only cell is marked.
    assert!(t1.contains("2 seeds per cell") && t1.contains("(n=1)"), "{t1}");
    let t2 = read("table2.md");
    assert!(t2.contains("| Method | Broken Leg |"), "{t2}");
    assert!(t2.contains("| ObGD | ") && t2.contains("| AdaptiveObGD | "), "{t2}");
    assert!(!t2.contains("Fresh Network"), "Table 2 has learning methods only:\n{t2}");

    let c1 = read("table1.csv");
    let lines: Vec<&str> = c1.lines().collect();
    assert_eq!(lines.len(), 4, "header + ObGD, AdaptiveObGD, Fresh Network:\n{c1}");
    assert_eq!(
        lines[0],
        "method,broken_leg_max,broken_leg_max_std,broken_leg_mean,broken_leg_mean_std,broken_leg_seeds"
    );
    for (line, method, seeds) in [(1, "ObGD", "2"), (2, "AdaptiveObGD", "2"), (3, "Fresh Network (no checkpoint)", "1")]
    {
        let f: Vec<&str> = lines[line].split(',').collect();
        assert_eq!((f[0], f.len(), f[5]), (method, 6, seeds), "{}", lines[line]);
        let max: f64 = f[1].parse().unwrap_or_else(|_| panic!("{}", lines[line]));
        assert!((0.0..=1.0).contains(&max), "{}", lines[line]);
        assert_eq!(f[3].is_empty(), method.starts_with("Fresh"), "only learning rows have a Mean: {}", lines[line]);
    }
    let c2 = read("table2.csv");
    let lines: Vec<&str> = c2.lines().collect();
    assert_eq!(lines.len(), 3, "header + two learning methods:\n{c2}");
    assert_eq!(lines[0], "method,broken_leg_masd,broken_leg_masd_std,broken_leg_seeds");
    assert!(lines[1].starts_with("ObGD,") && lines[1].ends_with(",2"), "{}", lines[1]);
    assert!(lines[2].starts_with("AdaptiveObGD,") && lines[2].ends_with(",2"), "{}", lines[2]);

    // The reproduction page: the paper's numbers beside ours, a finding judged from the two seeds,
    // and the same bytes when written again.
    let paper = dir.join("paper");
    std::fs::create_dir_all(&paper).unwrap();
    std::fs::write(
        paper.join("table1.csv"),
        "row,scenario,max,max_std,mean,mean_std\nObGD,broken-leg,0.936,0.030,0.644,0.032\n",
    )
    .unwrap();
    std::fs::write(paper.join("table2.csv"), "row,scenario,masd,masd_std\nObGD,broken-leg,0.124,0.01\n").unwrap();
    std::fs::write(
        paper.join("findings.toml"),
        "[[finding]]\nid = \"x\"\nclaim = \"ObGD beats AdaptiveObGD.\"\n\
         compare = [{ higher = [\"ObGD\"], lower = [\"AdaptiveObGD\"] }]\nmetrics = [\"max\", \"masd\"]\n\
         scenarios = [\"broken-leg\"]\nwhy_not = \"Because of X.\"\n\n\
         [[finding]]\nid = \"y\"\nclaim = \"LN beats ObGD.\"\n\
         compare = [{ higher = [\"AdaptiveObGD + LN\"], lower = [\"ObGD\"] }]\nmetrics = [\"max\"]\nscenarios = [\"broken-leg\"]\n",
    )
    .unwrap();
    let page = dir.join("README.md");
    let page_args = ["--paper", paper.to_str().unwrap(), "--page", page.to_str().unwrap()];
    let mut args = vec!["report", out_s, "--out", report.to_str().unwrap()];
    args.extend(page_args);
    streamrl_ok(&dir, &args);
    let text = std::fs::read_to_string(&page).unwrap();
    assert!(text.contains("| ObGD | 0.936 ± 0.030 | "), "{text}");
    assert!(text.contains("| AdaptiveObGD | – | "), "no paper numbers for a row the paper file lacks:\n{text}");
    let verdict = ["**(x) holds**", "**(x) does not hold**"].into_iter().find(|v| text.contains(v));
    assert!(verdict.is_some(), "finding x is measurable with two seeds per cell:\n{text}");
    assert_eq!(text.contains("Because of X."), verdict == Some("**(x) does not hold**"), "{text}");
    assert!(text.contains("**(y) not measurable**") && text.contains("no AdaptiveObGD + LN runs"), "{text}");
    streamrl_ok(&dir, &args);
    assert_eq!(std::fs::read_to_string(&page).unwrap(), text, "the page is written byte for byte again");

    let png = std::fs::read(report.join("curves.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "curves.png is not a PNG");
    let (w, h) = png_size(&png);
    assert!(w >= 600 && h >= 400, "curves.png is {w}x{h}");
    assert!(png.len() > 10_000, "curves.png is only {} bytes", png.len());
    let svg = read("curves.svg");
    assert!(svg.contains("<svg"), "curves.svg is not an SVG");
    for text in ["ObGD", "AdaptiveObGD", "success rate", "stream step", "Broken Leg"] {
        assert!(svg.contains(text), "curves.svg has no {text:?} (legend, axis label or panel caption)");
    }
    assert!(!svg.contains("Fresh Network"), "evaluate-only runs have no curve");

    // 3. A second sweep runs nothing: every run is complete and untouched.
    let before: Vec<(Vec<u8>, Vec<u8>)> = all_dirs
        .iter()
        .map(|r| (std::fs::read(r.join("eval.csv")).unwrap(), std::fs::read(r.join("run.json")).unwrap()))
        .collect();
    let err = streamrl_ok(&dir, &sweep_args);
    assert!(plan_line(&err).contains(": 5 complete (skipped), 0 incomplete"), "{}", plan_line(&err));
    assert!(plan_line(&err).contains("0 new"), "{}", plan_line(&err));
    assert!(err.contains("(5 skipped, 0 run now"), "{err}");
    for (r, (eval, summary)) in all_dirs.iter().zip(&before) {
        // eval.csv and run.json carry wall times: a rerun would change them.
        assert_eq!(&std::fs::read(r.join("eval.csv")).unwrap(), eval, "{} was rerun", r.display());
        assert_eq!(&std::fs::read(r.join("run.json")).unwrap(), summary, "{} was rerun", r.display());
    }

    // 4. An interrupted run (eval.csv cut short, run.json never rewritten) is run again, from scratch and
    // to the same numbers; the others stay untouched.
    let victim = &learn_dirs[3];
    let full = deterministic_columns(victim);
    let text = String::from_utf8(before[3].0.clone()).unwrap();
    let cut: Vec<&str> = text.lines().take(4).collect();
    std::fs::write(victim.join("eval.csv"), cut.join("\n") + "\n").unwrap();
    std::fs::write(victim.join("stale-file"), "left by the interrupted run").unwrap();
    // The report leaves it out (its run.json still says complete) and says why.
    let err = streamrl_ok(&dir, &["report", out_s, "--out", report.to_str().unwrap()]);
    assert!(err.contains("report of 4 runs"), "{err}");
    let why = format!("left out {}: eval.csv has 3 of {} evaluations", victim.display(), expected_steps.len());
    assert!(err.contains(&why), "{err}");
    assert!(read("table1.md").contains(&why[9..]), "the notes name the run left out");
    let err = streamrl_ok(&dir, &sweep_args);
    assert!(plan_line(&err).contains(": 4 complete (skipped), 1 incomplete"), "{}", plan_line(&err));
    assert!(err.contains("(4 skipped, 1 run now"), "{err}");
    assert_eq!(eval_rows(victim).len(), expected_steps.len(), "{} was not rerun", victim.display());
    assert_eq!(deterministic_columns(victim), full, "the rerun gives the same evaluations");
    assert!(!victim.join("stale-file").exists(), "an incomplete run directory is cleared before the rerun");
    assert_ne!(std::fs::read(victim.join("run.json")).unwrap(), before[3].1, "run.json was not rewritten");
    for (i, (r, (eval, _))) in all_dirs.iter().zip(&before).enumerate() {
        if i != 3 {
            assert_eq!(&std::fs::read(r.join("eval.csv")).unwrap(), eval, "{} was rerun", r.display());
        }
    }

    // 5. A sweep stopped by Ctrl-C mid-run leaves a checkpoint; the next sweep resumes that run from it
    // (not from scratch) and ends with the same evaluations.
    std::fs::write(victim.join("eval.csv"), cut.join("\n") + "\n").unwrap();
    let mut sweep = Command::new(streamrl())
        .args(sweep_args)
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    // The run starts from scratch (no checkpoint yet); stop it once it has evaluated twice.
    while eval_rows_now(victim) < 3 || victim.join("run.json").exists() {
        assert!(sweep.try_wait().unwrap().is_none(), "the sweep ended before it could be interrupted");
        assert!(t0.elapsed().as_secs() < 120, "the rerun did not start");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // SAFETY: SIGINT to our own child, as Ctrl-C would.
    unsafe { libc::kill(sweep.id() as i32, libc::SIGINT) };
    let out = sweep.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", String::from_utf8_lossy(&out.stderr));
    let checkpoint = common::resume::newest_valid(victim).step.expect("the interrupted run left a checkpoint");
    let err = streamrl_ok(&dir, &sweep_args);
    assert!(plan_line(&err).contains(": 4 complete (skipped), 1 incomplete"), "{}", plan_line(&err));
    assert!(err.contains(&format!("from step {checkpoint}")), "the run was not resumed: {err}");
    assert_eq!(deterministic_columns(victim), full, "the resumed run gives the same evaluations");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rows of an eval.csv being written (0 if there is none yet).
fn eval_rows_now(run: &Path) -> usize {
    std::fs::read_to_string(run.join("eval.csv")).map_or(0, |t| t.lines().count().saturating_sub(1))
}

#[test]
fn stop_by_defers_runs_that_cannot_finish_in_time() {
    // One complete run of a method teaches the sweep how long such a run takes; with less time left
    // than that, `--stop-by` starts none of the others, and with enough it runs them.
    let dir = scratch("sweep-stop-by");
    write_config(&dir, "obgd");
    let d = dir.display();
    let sweep = |seeds: &str| {
        let p = dir.join(format!("s{}.toml", seeds.len()));
        std::fs::write(&p, format!("jobs = 1\nseeds = {seeds}\nruns = [\"{d}/broken-leg-obgd.toml\"]\n")).unwrap();
        p
    };
    let out = dir.join("results");
    let out_s = out.to_str().unwrap();
    let one = sweep("[0]");
    streamrl_ok(&dir, &["sweep", one.to_str().unwrap(), "--out", out_s, "--quiet"]);
    let three = sweep("[0, 1, 2]");
    let stderr = streamrl_ok(&dir, &["sweep", three.to_str().unwrap(), "--out", out_s, "--quiet", "--stop-by", "1s"]);
    assert!(
        stderr.contains("2 runs not started") && stderr.contains("sr-broken-leg-obgd/1, sr-broken-leg-obgd/2"),
        "{stderr}"
    );
    assert!(!out.join("sr-broken-leg-obgd/1").exists(), "a deferred run was started");
    let stderr = streamrl_ok(&dir, &["sweep", three.to_str().unwrap(), "--out", out_s, "--quiet", "--stop-by", "1h"]);
    assert!(!stderr.contains("not started"), "{stderr}");
    assert_eq!(run_json(&out.join("sr-broken-leg-obgd/2"))["status"], "complete");
    let _ = std::fs::remove_dir_all(&dir);
}
