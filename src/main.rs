//! `streamrl`: run, watch and benchmark the streaming-RL pipeline; sweep, evaluate and report.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use streamrl::process::Process;
use streamrl::run_dir::{Overrides, RunDir};
use streamrl::supervisor::{self, Options, RunFailure};
use streamrl::{bench, in_process};

#[derive(Parser)]
#[command(name = "streamrl", version, about = "Streaming deep RL for adaptive robots: run, watch, benchmark")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one experiment config: sim-proc, learner-proc and eval-proc over shared memory.
    Run {
        /// The experiment config (TOML), e.g. configs/quickstart.toml.
        #[arg(required_unless_present = "resume")]
        config: Option<PathBuf>,
        /// Continue an interrupted run from its newest valid checkpoint: `--resume runs/<experiment>/<seed>`.
        #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["config", "seed", "steps", "in_process", "out"])]
        resume: Option<PathBuf>,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override the number of stream steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Run the same libraries in this one process instead of three processes.
        #[arg(long)]
        in_process: bool,
        /// Results root; the run goes to <out>/<experiment>/<seed>/.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Busy-poll instead of blocking (latency runs; needs a free core per process).
        #[arg(long)]
        spin: bool,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Start the separate process executables in this directory (of this build) instead of
        /// this executable's process subcommands.
        #[arg(long, value_name = "DIR")]
        bin_dir: Option<PathBuf>,
    },
    /// Run a sweep file: configs × scenarios × seeds, N at a time; complete runs are skipped.
    Sweep {
        /// The sweep file (TOML), e.g. configs/sweeps/quadruped-table1.toml.
        sweep: PathBuf,
        /// Runs at a time (default: the file's `jobs`, else 1; each run uses about two cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Results root (default: the file's `out`, else runs/<sweep file name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Rerun complete runs whose saved config differs from the sweep's (otherwise an error).
        #[arg(long)]
        rerun_changed: bool,
        /// Print every run and its state; run nothing.
        #[arg(long)]
        dry_run: bool,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Start the separate process executables in this directory (of this build).
        #[arg(long, value_name = "DIR")]
        bin_dir: Option<PathBuf>,
        /// Start no run that is not expected to finish within this time from now (e.g. 2h40m), judged
        /// by the measured duration of complete runs of the same task and method; runs with nothing
        /// to judge by are started.
        #[arg(long, value_name = "DURATION", value_parser = humantime::parse_duration)]
        stop_by: Option<std::time::Duration>,
        /// Submit the runs that are not complete to Slurm, one array task per run (defaults from the
        /// file's [slurm] table); with --dry-run, print the batch script instead.
        #[arg(long, conflicts_with_all = ["status", "task", "jobs", "stop_by"])]
        slurm: bool,
        /// Slurm partition (--slurm).
        #[arg(long, requires = "slurm")]
        partition: Option<String>,
        /// Slurm time limit per run, e.g. 4:00:00 (--slurm).
        #[arg(long, requires = "slurm")]
        time: Option<String>,
        /// CPUs per run (--slurm; default 2: a run keeps about two cores busy).
        #[arg(long, requires = "slurm")]
        cpus_per_task: Option<u32>,
        /// Runs of an array running at once (--slurm; default: as many as Slurm gives).
        #[arg(long, requires = "slurm")]
        max_running: Option<u32>,
        /// One more sbatch option for the batch script (--slurm; repeatable), e.g. --sbatch-arg=--mem=4G.
        #[arg(long, value_name = "OPTION", requires = "slurm", allow_hyphen_values = true)]
        sbatch_arg: Vec<String>,
        /// One line per run: complete, running (step, steps/s, ETA), pending, failed; from the run
        /// directories and squeue.
        #[arg(long, conflicts_with_all = ["task", "dry_run"])]
        status: bool,
        /// Run task INDEX of a submitted task list, one run (what the Slurm batch script runs).
        #[arg(long, value_name = "INDEX", requires = "task_list")]
        task: Option<usize>,
        /// The task list of --task (written by --slurm into <out>/slurm/).
        #[arg(long, value_name = "FILE", requires = "task")]
        task_list: Option<PathBuf>,
    },
    /// Tables 1 and 2 (Markdown, CSV) and learning curves (PNG, SVG) of a sweep's runs.
    Report {
        /// The sweep's results roots, e.g. results/quadruped/broken-leg results/quadruped/goal-shift.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write the report (default: the results root, when there is one).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Adaptation window M1: after-start (the changed world's evaluations) or seed-script (SEED's rule).
        #[arg(long, default_value = "after-start", value_parser = ["after-start", "seed-script"])]
        window: String,
        /// Also write the reproduction page from the paper's numbers in this directory (table1.csv,
        /// table2.csv, findings.toml), e.g. results/paper.
        #[arg(long, requires = "page")]
        paper: Option<PathBuf>,
        /// Where the reproduction page goes, e.g. results/README.md.
        #[arg(long, requires = "paper")]
        page: Option<PathBuf>,
    },
    /// Evaluate a config's starting policy (its checkpoint, or a fresh network) once in the scenario's
    /// changed world, without learning: the "Pretrained Policy" rows.
    Evaluate {
        /// The experiment config (TOML).
        config: PathBuf,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Results root; the run goes to <out>/<experiment>-pretrained/<seed>/ (-fresh without a checkpoint).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
    },
    /// Pretrain a policy with batch PPO on the unchanged task (resumable: rerun the same command).
    Pretrain {
        /// The pretraining config, e.g. configs/pretrain/quadruped-reach.toml.
        config: PathBuf,
        /// LayerNorm networks (writes `<output>-ln`).
        #[arg(long)]
        ln: bool,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
        /// Stop after this many iterations of this session, as if interrupted (tests).
        #[arg(long, hide = true)]
        stop_after: Option<u64>,
    },
    /// Run a config for a long stream and check it stays healthy: samples each process's RSS and CPU,
    /// steps/s, eval lag, step latency and shared memory into soak.csv; verdict, soak.json, soak.png.
    Soak {
        /// The experiment config, e.g. configs/soak/quadruped-adaptive-obgd-ln.toml.
        config: PathBuf,
        /// Stream steps.
        #[arg(long)]
        steps: u64,
        /// Seconds between samples.
        #[arg(long, default_value_t = 5.0)]
        interval: f64,
        /// Results root; the run goes to <out>/<experiment>/<seed>/.
        #[arg(long, default_value = "runs/soak")]
        out: PathBuf,
        /// No progress display.
        #[arg(long)]
        quiet: bool,
    },
    /// Recompute a finished soak's verdict, soak.json and soak.png from its soak.csv.
    SoakReport {
        /// The soak's run directory, e.g. results/soak/soak-quadruped-adaptive-obgd-ln/0.
        dir: PathBuf,
    },
    /// Benchmarks (ratios against a baseline measured in the same command).
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// The training world of a run (started by the supervisor).
    #[command(name = "sim-proc", hide = true)]
    SimProc(common::process::ProcArgs),
    /// The stream learner of a run (started by the supervisor).
    #[command(name = "learner-proc", hide = true)]
    LearnerProc(common::process::ProcArgs),
    /// The evaluation process of a run (started by the supervisor).
    #[command(name = "eval-proc", hide = true)]
    EvalProc(common::process::ProcArgs),
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Step→Action round-trip latency between two processes, no learning, in every waiting mode.
    Ipc {
        /// Measured round trips per mode.
        #[arg(long, default_value_t = 100_000)]
        round_trips: u64,
        /// Spin budget of spin-then-block, µs.
        #[arg(long, default_value_t = 50)]
        spin_us: u32,
    },
    /// Steps/s of a config: three-process (lockstep, overlapped) vs in-process.
    Pipeline {
        /// The experiment config.
        config: PathBuf,
        /// Stream steps per measured run.
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        /// Repeats per variant (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Keep the config's evaluations on (off by default: the stream alone is measured).
        #[arg(long)]
        with_eval: bool,
        /// Where the measured runs go.
        #[arg(long, default_value = "runs/bench")]
        out: PathBuf,
    },
    /// Round trips through the Python bridge (`python/`) to a world without physics, against the Rust
    /// echo peer of `bench ipc` in the same mode.
    Bridge {
        /// A Python that can import streamrl_world (`pip install ./python`); default: `STREAMRL_PYTHON`,
        /// else `python3`.
        #[arg(long)]
        python: Option<PathBuf>,
        /// Measured round trips per mode.
        #[arg(long, default_value_t = 50_000)]
        round_trips: u64,
        /// Spin budget of spin-then-block, µs.
        #[arg(long, default_value_t = 50)]
        spin_us: u32,
    },
    /// The echo peer of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer {
        #[arg(long)]
        namespace: String,
        #[arg(long)]
        mode: String,
        #[arg(long, default_value_t = 50)]
        spin_us: u32,
    },
}

fn main() -> ExitCode {
    streamrl::process::declare_host();
    let cli = Cli::parse();
    let command = match cli.command {
        Cmd::SimProc(args) => return streamrl::process::run(Process::Sim, args),
        Cmd::LearnerProc(args) => return streamrl::process::run(Process::Learner, args),
        Cmd::EvalProc(args) => return streamrl::process::run(Process::Eval, args),
        command => command,
    };
    common::process::init_logging();
    match real_main(command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if matches!(e.downcast_ref::<RunFailure>(), Some(RunFailure::Interrupted)) {
                eprintln!("streamrl: {e}");
                return ExitCode::from(common::process::EXIT_INTERRUPTED);
            }
            eprintln!("streamrl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn real_main(command: Cmd) -> anyhow::Result<()> {
    match command {
        Cmd::Run { config, resume, seed, steps, in_process, out, spin, quiet, bin_dir } => {
            let run = match (&resume, &config) {
                (Some(dir), _) => RunDir::open(dir)?,
                (None, Some(config)) => {
                    let run = RunDir::prepare(config, &Overrides { seed, steps }, &out)?;
                    eprintln!("streamrl: {} -> {}", config.display(), run.dir.display());
                    run
                }
                (None, None) => unreachable!("clap requires a config without --resume"),
            };
            let summary = if in_process {
                in_process::run(&run, !quiet)?
            } else {
                let opts = Options { spin, progress: !quiet, bin_dir, resume: resume.is_some(), stop: None };
                supervisor::run(&run, &opts)?
            };
            eprintln!(
                "streamrl: {} {} steps in {:.1}s ({:.0} steps/s), last success rate {}; results in {}",
                summary.status,
                summary.steps,
                summary.wall_seconds,
                summary.steps_per_second,
                summary.last_success_rate.map_or("-".into(), |s| format!("{s:.3}")),
                run.dir.display()
            );
            Ok(())
        }
        Cmd::Sweep {
            sweep: path,
            jobs,
            out,
            rerun_changed,
            dry_run,
            quiet,
            bin_dir,
            stop_by,
            slurm,
            partition,
            time,
            cpus_per_task,
            max_running,
            sbatch_arg,
            status,
            task,
            task_list,
        } => {
            let file = streamrl::sweep::SweepFile::load(&path)?;
            let out = file.out_dir(&path, out.as_deref());
            let jobs_list = streamrl::sweep::plan(&file, &path, &out)?;
            if status {
                for line in streamrl::slurm::status(&path, &out, &jobs_list) {
                    println!("{line}");
                }
                return Ok(());
            }
            if slurm {
                let cli = streamrl::slurm::SlurmSettings {
                    partition,
                    time,
                    cpus_per_task,
                    max_running,
                    sbatch_args: sbatch_arg,
                };
                let settings = file.slurm.clone().unwrap_or_default().overridden(&cli);
                if let Err((field, message)) = settings.check() {
                    anyhow::bail!("--{}: {message}", field.trim_start_matches("slurm.").replace('_', "-"));
                }
                let opts = streamrl::slurm::SubmitOptions { settings, rerun_changed, dry_run };
                eprintln!("streamrl: sweep {} -> {} on Slurm", path.display(), out.display());
                streamrl::slurm::submit(&path, &out, &jobs_list, &opts)?;
                return Ok(());
            }
            let mut opts = streamrl::sweep::SweepOptions {
                jobs: jobs.or(file.jobs).unwrap_or(1).max(1),
                progress: !quiet,
                rerun_changed,
                dry_run,
                bin_dir,
                stop_by: stop_by.map(|d| std::time::Instant::now() + d),
            };
            let jobs_list = match (task, &task_list) {
                (Some(i), Some(list)) => {
                    opts.jobs = 1;
                    vec![streamrl::slurm::task_job(list, i, &jobs_list)?.clone()]
                }
                _ => jobs_list,
            };
            eprintln!("streamrl: sweep {} -> {}", path.display(), out.display());
            streamrl::sweep::run(&jobs_list, &opts)?;
            Ok(())
        }
        Cmd::Report { dirs, out, window, paper, page } => {
            let window = match window.as_str() {
                "seed-script" => streamrl::metrics::Window::SeedScript,
                _ => streamrl::metrics::Window::AfterStart,
            };
            // The page quotes the command that wrote it, as typed (paths relative to where it ran).
            let command =
                std::iter::once("streamrl".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" ");
            let page = paper.zip(page).map(|(paper, page)| streamrl::report::PageOptions { paper, page, command });
            let r = streamrl::report::write(&dirs, out.as_deref(), window, page.as_ref())?;
            for l in &r.left_out {
                eprintln!("streamrl: left out {l}");
            }
            let files: Vec<String> = r.files.iter().map(|f| f.display().to_string()).collect();
            eprintln!("streamrl: report of {} runs: {}", r.runs, files.join(", "));
            Ok(())
        }
        Cmd::Evaluate { config, seed, out } => {
            let mut cfg = common::config::RunConfig::load(&config)?;
            if let Some(seed) = seed {
                cfg.seed = seed;
            }
            let run = RunDir::create(streamrl::evaluate::evaluation_config(&cfg), &out)?;
            let s = streamrl::evaluate::run(&run)?;
            eprintln!(
                "streamrl: {} policy: success rate {} in {:.1}s; results in {}",
                if cfg.learner.pretrained.is_some() { "pretrained" } else { "fresh (no checkpoint)" },
                s.last_success_rate.map_or("-".into(), |x| format!("{x:.3}")),
                s.wall_seconds,
                run.dir.display()
            );
            Ok(())
        }
        Cmd::Pretrain { config, ln, quiet, stop_after } => {
            let opts = streamrl::pretrain::Options { progress: !quiet, stop_after };
            let s = streamrl::pretrain::run(&config, ln, &opts)?;
            eprintln!(
                "streamrl: pretrained {} steps in {:.0}s ({:.0} steps/s, updates {:.1} GFLOP/s); success {:.3} over {} \
                 episodes; policy in {}",
                s.steps,
                s.wall_seconds,
                s.steps_per_second,
                s.update_gflops,
                s.success_rate,
                s.eval_episodes,
                s.config.output.display()
            );
            Ok(())
        }
        Cmd::Soak { config, steps, interval, out, quiet } => {
            if !(interval.is_finite() && interval > 0.0) {
                anyhow::bail!("--interval: expected a positive number of seconds, got {interval}");
            }
            let opts = streamrl::soak::SoakOptions {
                steps,
                interval: std::time::Duration::from_secs_f64(interval),
                out,
                progress: !quiet,
            };
            let (verdict, dir) = streamrl::soak::run(&config, &opts)?;
            println!("{verdict}");
            eprintln!("streamrl: soak.csv, soak.json and soak.png in {}", dir.display());
            if !verdict.pass {
                anyhow::bail!("the soak missed its targets");
            }
            Ok(())
        }
        Cmd::SoakReport { dir } => {
            let verdict = streamrl::soak::report(&dir)?;
            println!("{verdict}");
            if !verdict.pass {
                anyhow::bail!("the soak missed its targets");
            }
            Ok(())
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Ipc { round_trips, spin_us } => bench::ipc(round_trips, spin_us).map(|_| ()),
            BenchCmd::Pipeline { config, steps, repeats, with_eval, out } => {
                bench::pipeline(&config, steps, repeats, with_eval, &out).map(|_| ())
            }
            BenchCmd::Bridge { python, round_trips, spin_us } => {
                let python = python
                    .or_else(|| std::env::var_os("STREAMRL_PYTHON").map(PathBuf::from))
                    .unwrap_or_else(|| PathBuf::from("python3"));
                bench::bridge(&python, round_trips, spin_us).map(|_| ())
            }
            BenchCmd::IpcPeer { namespace, mode, spin_us } => {
                bench::ipc_peer(&namespace, bench::parse_mode(&mode)?, spin_us)
            }
        },
        Cmd::SimProc(_) | Cmd::LearnerProc(_) | Cmd::EvalProc(_) => unreachable!("handled in main"),
    }
}
