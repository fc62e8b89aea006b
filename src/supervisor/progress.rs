//! What a run shows while it goes: a bar on a terminal, a line every 10 s otherwise.

use super::*;

/// Progress display: a bar on a terminal, a line every 10 s otherwise.
pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    t0: Instant,
    last_line: Instant,
    step: u64,
    phase: Phase,
    success: Option<f32>,
    enabled: bool,
}

impl Progress {
    /// A display for `total` steps.
    pub fn new(total: u64, enabled: bool, label: &str) -> Self {
        let bar = (enabled && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} {per_sec} eta {eta} {msg}",
                )
                .expect("valid template"),
            );
            b.set_prefix(label.to_string());
            b
        });
        Self {
            bar,
            total,
            t0: Instant::now(),
            last_line: Instant::now(),
            step: 0,
            phase: Phase::WarmStart,
            success: None,
            enabled,
        }
    }

    fn message(&self) -> String {
        match self.success {
            Some(s) => format!("{} | last success {:.2}", self.phase.name(), s),
            None => self.phase.name().to_string(),
        }
    }

    /// Latest update count and phase.
    pub fn step(&mut self, step: u64, phase: Phase) {
        self.step = step;
        self.phase = phase;
        self.show();
    }

    /// Latest evaluation.
    pub fn eval(&mut self, r: &EvalReport) {
        self.success = Some(r.success_rate);
        self.show();
    }

    fn show(&mut self) {
        if !self.enabled {
            return;
        }
        if let Some(b) = &self.bar {
            b.set_position(self.step);
            b.set_message(self.message());
        } else if self.last_line.elapsed() > Duration::from_secs(10) {
            self.last_line = Instant::now();
            let rate = self.step as f64 / self.t0.elapsed().as_secs_f64().max(1e-9);
            eprintln!("streamrl: step {}/{} ({rate:.0} steps/s) {}", self.step, self.total, self.message());
        }
    }

    /// Remove the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
