//! A machine-speed gauge for long measurements on a shared machine.
//!
//! The gauge is a fixed slice of a run's own work: the run's training world and learner, built in this
//! process, stepped [`Gauge::STEPS`] times in lockstep. Before every probe both are restored to the
//! same saved state, so every probe does the same arithmetic on the same data, and it is timed on this
//! thread's CPU clock (time the thread was descheduled does not count). Its time therefore moves only
//! with the machine: a busy host, a neighbour's cache and memory traffic, clock changes. A long run's
//! throughput divided by the gauge's speed at the same moments is what the run would have done on a
//! steady machine; a leak or a slowdown in the run's own code shows there, machine noise does not.
//!
//! The gauge does not touch the run: it has its own world and learner and writes nothing.

use anyhow::Context;
use common::config::RunConfig;
use common::wire::{Action, Step};
use learner_proc::responder::{LearnerCheckpoint, Responder};
use sim_proc::stream::{SimCheckpoint, TrainingWorld};

/// The run's world and learner, and the state every probe starts from.
pub struct Gauge {
    world: TrainingWorld,
    stream: Responder,
    world_start: SimCheckpoint,
    stream_start: LearnerCheckpoint,
    step_start: Step,
}

impl Gauge {
    /// Lockstep steps per probe (30–50 ms of work for the quadruped, about 1 % of a core when
    /// probed every 5 s).
    pub const STEPS: u32 = 64;
    /// Steps run once before the saved state, so probes run mid-episode with live traces and contacts.
    const WARMUP: u32 = 300;

    /// A gauge of `cfg`'s work (its task, scenario, method and pretrained weights).
    pub fn new(cfg: &RunConfig) -> anyhow::Result<Self> {
        let mut cfg = cfg.clone();
        // Long enough that no probe reaches the end of the stream; no checkpoints.
        cfg.steps = (Self::WARMUP + 2 * Self::STEPS) as u64;
        cfg.checkpoint.every = 0;
        let mut world = TrainingWorld::new(&cfg, None).context("building the gauge's world")?;
        let mut stream =
            Responder::new(&cfg, world.obs_dim(), world.act_dim()).context("building the gauge's learner")?;
        let (mut step, mut action) = (Step::empty(), Action::empty());
        world.begin(&mut step);
        for _ in 0..Self::WARMUP {
            lockstep(&mut world, &mut stream, &mut step, &mut action)?;
        }
        Ok(Self {
            world_start: world.checkpoint(),
            stream_start: stream.checkpoint()?,
            step_start: step,
            world,
            stream,
        })
    }

    /// One probe: CPU µs per lockstep step (world step, then the learner's update and answer).
    pub fn probe(&mut self) -> anyhow::Result<f64> {
        self.world.restore(&self.world_start)?;
        self.stream.restore(self.stream_start.clone())?;
        let (mut step, mut action) = (self.step_start, Action::empty());
        let t0 = thread_cpu_seconds();
        for _ in 0..Self::STEPS {
            lockstep(&mut self.world, &mut self.stream, &mut step, &mut action)?;
        }
        Ok((thread_cpu_seconds() - t0) * 1e6 / Self::STEPS as f64)
    }
}

/// The learner handles `step`, the world applies its answer and writes the next step.
fn lockstep(
    world: &mut TrainingWorld,
    stream: &mut Responder,
    step: &mut Step,
    action: &mut Action,
) -> anyhow::Result<()> {
    stream.on_step(step, action)?;
    stream.finish_step()?;
    world.advance(action, step)?;
    Ok(())
}

/// CPU time of the calling thread, s.
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec to write to; CLOCK_THREAD_CPUTIME_ID needs no other argument.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Identical work per probe: after a second probe the learner is exactly where the first left it.
    #[test]
    fn probes_repeat_the_same_work() {
        let toml =
            "experiment = \"gauge\"\nsteps = 1000\n[task]\nname = \"quadruped-reach\"\n[learner]\nmethod = \"obgd\"\n";
        let cfg = RunConfig::from_toml(toml, std::path::Path::new("gauge.toml")).unwrap();
        let mut g = Gauge::new(&cfg).unwrap();
        let t = g.probe().unwrap();
        assert!(t > 0.0 && t.is_finite(), "{t}");
        let (after_first, world_first) = (g.stream.checkpoint().unwrap(), g.world.step_count());
        assert_ne!(after_first, g.stream_start, "a probe must do work");
        g.probe().unwrap();
        assert_eq!(g.stream.checkpoint().unwrap(), after_first);
        assert_eq!(g.world.step_count(), world_first);
    }
}
