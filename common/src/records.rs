//! What a run writes: `eval.csv` and `episodes.csv` (one row per event, flushed at once so nothing is
//! lost when a process dies), and per-stage latency histograms written as a summary at the end.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::wire::{EvalReport, Phase};

/// A record file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct RecordError {
    /// File concerned.
    pub path: PathBuf,
    /// Underlying error.
    pub source: std::io::Error,
}

/// Write `bytes` to `path` so that the file is either complete or absent (see [`nn::checkpoint::write_atomic`]).
pub use nn::checkpoint::write_atomic;

fn open(path: &Path, header: &str) -> Result<File, RecordError> {
    let err = |source| RecordError { path: path.to_path_buf(), source };
    write_atomic(path, format!("{header}\n").as_bytes()).map_err(err)?;
    // Appending, so that cutting a failed write back (`Rows::flush`) never leaves a hole.
    OpenOptions::new().append(true).open(path).map_err(err)
}

/// A CSV file written in whole rows: rows gather in memory and reach the file in one write per flush;
/// a write that fails (a full disk) cuts the file back to its last whole row, so the file never ends
/// in a partial row, and the error names the file.
struct Rows {
    file: File,
    path: PathBuf,
    /// Bytes of whole rows in the file.
    len: u64,
    pending: String,
}

impl Rows {
    fn new(file: File, path: &Path) -> Result<Self, RecordError> {
        let len = file.metadata().map_err(|source| RecordError { path: path.to_path_buf(), source })?.len();
        Ok(Self { file, path: path.to_path_buf(), len, pending: String::new() })
    }

    fn push(&mut self, row: std::fmt::Arguments) {
        use std::fmt::Write as _;
        let _ = writeln!(self.pending, "{row}");
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        match self.file.write_all(self.pending.as_bytes()) {
            Ok(()) => {
                self.len += self.pending.len() as u64;
                self.pending.clear();
                Ok(())
            }
            Err(source) => {
                let _ = self.file.set_len(self.len);
                Err(RecordError { path: self.path.clone(), source })
            }
        }
    }
}

/// Open an existing record file for appending (a resumed run); it must start with `header`.
fn open_append(path: &Path, header: &str) -> Result<File, RecordError> {
    let err = |source| RecordError { path: path.to_path_buf(), source };
    let text = std::fs::read_to_string(path).map_err(err)?;
    if text.lines().next() != Some(header) {
        let e = std::io::Error::new(std::io::ErrorKind::InvalidData, format!("expected the header line {header:?}"));
        return Err(err(e));
    }
    OpenOptions::new().append(true).open(path).map_err(err)
}

/// Cut a record file back to the rows of stream steps `<= max_step` (column `step_column`), dropping
/// any incomplete last line, atomically. Used before a run resumes from the checkpoint at `max_step`,
/// so no row is lost or written twice. Returns the rows kept; a missing file counts as empty.
pub fn truncate_rows(path: &Path, step_column: usize, max_step: u64) -> Result<usize, RecordError> {
    let err = |source| RecordError { path: path.to_path_buf(), source };
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(err(e)),
    };
    let mut lines = text.split_inclusive('\n');
    let mut out = String::with_capacity(text.len());
    out.push_str(lines.next().unwrap_or(""));
    let mut kept = 0;
    for line in lines.filter(|l| l.ends_with('\n')) {
        let step = line.trim_end().split(',').nth(step_column).and_then(|s| s.parse::<u64>().ok());
        if step.is_some_and(|s| s <= max_step) {
            out.push_str(line);
            kept += 1;
        }
    }
    write_atomic(path, out.as_bytes()).map_err(err)?;
    Ok(kept)
}

/// The rows of an `eval.csv` as reports (index = row number; `successes` rounded from the rate).
pub fn read_eval_rows(path: &Path) -> Result<Vec<EvalReport>, RecordError> {
    let err = |source| RecordError { path: path.to_path_buf(), source };
    let text = std::fs::read_to_string(path).map_err(err)?;
    let bad = |row: usize, what: &str| {
        err(std::io::Error::new(std::io::ErrorKind::InvalidData, format!("row {row}: {what}")))
    };
    let mut rows = Vec::new();
    for (i, line) in text.lines().skip(1).filter(|l| !l.is_empty()).enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 {
            return Err(bad(i + 1, "expected 7 columns"));
        }
        let num = |j: usize| f[j].parse::<f64>().map_err(|_| bad(i + 1, "expected numbers"));
        let episodes = num(5)? as u32;
        let success_rate = num(2)? as f32;
        rows.push(EvalReport {
            protocol: crate::wire::PROTOCOL_VERSION,
            phase: Phase::from_name(f[1]).ok_or_else(|| bad(i + 1, "unknown phase"))? as u32,
            step: num(0)? as u64,
            index: i as u64,
            episodes,
            successes: (success_rate * episodes as f32).round() as u32,
            success_rate,
            mean_return: num(3)? as f32,
            mean_length: num(4)? as f32,
            wall_seconds: num(6)? as f32,
        });
    }
    Ok(rows)
}

/// Header of `eval.csv`. Every column but the last is deterministic for a given config and seed.
pub const EVAL_HEADER: &str = "step,phase,success_rate,mean_return,mean_length,episodes,wall_seconds";
/// Header of `episodes.csv`.
pub const EPISODES_HEADER: &str = "episode,end_step,return,length,success,terminated,truncated,phase";

/// `eval.csv`: one row per evaluated snapshot.
pub struct EvalCsv {
    rows: Rows,
}

impl EvalCsv {
    /// Create (truncate) the file and write its header.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Ok(Self { rows: Rows::new(open(path, EVAL_HEADER)?, path)? })
    }

    /// Append to the file of a resumed run (already cut back by [`truncate_rows`]).
    pub fn append_to(path: &Path) -> Result<Self, RecordError> {
        Ok(Self { rows: Rows::new(open_append(path, EVAL_HEADER)?, path)? })
    }

    /// Append one row and flush it to the OS.
    pub fn append(&mut self, r: &EvalReport) -> Result<(), RecordError> {
        self.rows.push(format_args!(
            "{},{},{},{},{},{},{:.3}",
            r.step,
            Phase::from_u32(r.phase).name(),
            r.success_rate,
            r.mean_return,
            r.mean_length,
            r.episodes,
            r.wall_seconds
        ));
        self.rows.flush()
    }
}

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// Episode index.
    pub episode: u64,
    /// Stream step of its last transition (1-based count of transitions so far).
    pub end_step: u64,
    /// Undiscounted return.
    pub ret: f64,
    /// Length in steps.
    pub length: u32,
    /// Success at the final step.
    pub success: bool,
    /// Ended terminal.
    pub terminated: bool,
    /// Ended by the time limit.
    pub truncated: bool,
    /// Phase of its last transition.
    pub phase: Phase,
}

/// `episodes.csv`: one row per finished training episode.
pub struct EpisodesCsv {
    rows: Rows,
}

/// Buffered rows beyond which [`EpisodesCsv::append`] flushes by itself.
const EPISODES_BUFFER: usize = 64 * 1024;

impl EpisodesCsv {
    /// Create (truncate) the file and write its header.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Ok(Self { rows: Rows::new(open(path, EPISODES_HEADER)?, path)? })
    }

    /// Append to the file of a resumed run (already cut back by [`truncate_rows`]).
    pub fn append_to(path: &Path) -> Result<Self, RecordError> {
        Ok(Self { rows: Rows::new(open_append(path, EPISODES_HEADER)?, path)? })
    }

    /// Append one row (buffered; flushed by [`Self::flush`], on every eval and at the end, and when
    /// the buffer is full).
    pub fn append(&mut self, e: &EpisodeRecord) -> Result<(), RecordError> {
        self.rows.push(format_args!(
            "{},{},{},{},{},{},{},{}",
            e.episode,
            e.end_step,
            e.ret as f32,
            e.length,
            e.success as u8,
            e.terminated as u8,
            e.truncated as u8,
            e.phase.name()
        ));
        if self.rows.pending.len() >= EPISODES_BUFFER { self.rows.flush() } else { Ok(()) }
    }

    /// Flush buffered rows to the OS.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.rows.flush()
    }
}

/// Per-stage latency histograms (µs resolution, 1 µs .. 60 s), in the spirit of rapier's `counters`:
/// a timer per stage of a process's loop, summarised at the end.
pub struct Latency {
    stages: Vec<(&'static str, hdrhistogram::Histogram<u64>)>,
}

impl Default for Latency {
    fn default() -> Self {
        Self::new()
    }
}

impl Latency {
    /// No stages yet.
    pub fn new() -> Self {
        Self { stages: Vec::new() }
    }

    fn stage(&mut self, name: &'static str) -> &mut hdrhistogram::Histogram<u64> {
        let i = match self.stages.iter().position(|(n, _)| *n == name) {
            Some(i) => i,
            None => {
                let h = hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3).expect("valid bounds");
                self.stages.push((name, h));
                self.stages.len() - 1
            }
        };
        &mut self.stages[i].1
    }

    /// Record one duration of `stage` (in nanoseconds resolution rounded to 1/10 µs).
    pub fn record(&mut self, stage: &'static str, d: Duration) {
        let tenth_us = (d.as_nanos() / 100).clamp(1, 600_000_000) as u64;
        // Saturates instead of failing for out-of-range values.
        self.stage(stage).saturating_record(tenth_us);
    }

    /// Summary rows: stage, count, mean, p50, p90, p99, p99.9, max (µs).
    pub fn summary(&self, process: &str) -> String {
        let mut s = String::from("process,stage,count,mean_us,p50_us,p90_us,p99_us,p999_us,max_us\n");
        for (name, h) in &self.stages {
            let q = |p: f64| h.value_at_quantile(p) as f64 / 10.0;
            s.push_str(&format!(
                "{process},{name},{},{:.1},{:.1},{:.1},{:.1},{:.1},{:.1}\n",
                h.len(),
                h.mean() / 10.0,
                q(0.5),
                q(0.9),
                q(0.99),
                q(0.999),
                h.max() as f64 / 10.0
            ));
        }
        s
    }

    /// How many times a stage was recorded.
    pub fn count(&self, stage: &str) -> u64 {
        self.stages.iter().find(|(n, _)| *n == stage).map_or(0, |(_, h)| h.len())
    }

    /// Quantile of a stage in µs, if recorded.
    pub fn quantile_us(&self, stage: &str, q: f64) -> Option<f64> {
        self.stages.iter().find(|(n, _)| *n == stage).map(|(_, h)| h.value_at_quantile(q) as f64 / 10.0)
    }

    /// Write the summary to `<dir>/latency-<process>.csv`.
    pub fn write(&self, dir: &Path, process: &str) -> Result<(), RecordError> {
        let path = dir.join(format!("latency-{process}.csv"));
        write_atomic(&path, self.summary(process).as_bytes()).map_err(|source| RecordError { path, source })
    }
}

/// Throughput of a stream, measured over the learner's main loop (written to `<run-dir>/stream.json`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StreamTiming {
    /// Updates done.
    pub steps: u64,
    /// Seconds from the first step to the last (of the last session, for a resumed run).
    pub seconds: f64,
    /// Update count this session started from (a resumed run's checkpoint; 0 otherwise).
    #[serde(default)]
    pub resumed_from: u64,
}

impl StreamTiming {
    /// Steps per second (of the last session).
    pub fn steps_per_second(&self) -> f64 {
        let steps = self.steps.saturating_sub(self.resumed_from);
        if self.seconds > 0.0 { steps as f64 / self.seconds } else { 0.0 }
    }

    /// Write `<dir>/stream.json`.
    pub fn write(&self, dir: &Path) -> Result<(), RecordError> {
        let path = dir.join("stream.json");
        let text = serde_json::to_string(self).expect("serialises");
        write_atomic(&path, text.as_bytes()).map_err(|source| RecordError { path, source })
    }

    /// Read `<dir>/stream.json`.
    pub fn read(dir: &Path) -> Option<Self> {
        serde_json::from_str(&std::fs::read_to_string(dir.join("stream.json")).ok()?).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eval_rows_are_flushed_immediately() {
        let dir = std::env::temp_dir().join(format!("streamrl-records-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("eval.csv");
        let mut csv = EvalCsv::create(&p).unwrap();
        let r = EvalReport {
            protocol: crate::wire::PROTOCOL_VERSION,
            phase: 1,
            step: 10,
            index: 0,
            episodes: 50,
            successes: 25,
            success_rate: 0.5,
            mean_return: 12.5,
            mean_length: 100.0,
            wall_seconds: 1.25,
        };
        csv.append(&r).unwrap();
        // Read back while the writer is still open: the row must already be there.
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text, format!("{EVAL_HEADER}\n10,adaptation,0.5,12.5,100,50,1.250\n"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn truncation_keeps_complete_rows_up_to_the_step() {
        let dir = std::env::temp_dir().join(format!("streamrl-records-trunc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("eval.csv");
        let rows = "0,warm-start,1,2,3,50,0.1\n10,warm-start,0.5,2,3,50,0.1\n20,adaptation,0.25,2,3,50,0.1\n";
        std::fs::write(&p, format!("{EVAL_HEADER}\n{rows}30,adapt")).unwrap();
        assert_eq!(truncate_rows(&p, 0, 10).unwrap(), 2);
        let back = read_eval_rows(&p).unwrap();
        assert_eq!(back.iter().map(|r| r.step).collect::<Vec<_>>(), [0, 10]);
        assert_eq!((back[1].successes, back[1].index), (25, 1));
        let mut csv = EvalCsv::append_to(&p).unwrap();
        csv.append(&EvalReport { step: 20, ..back[1] }).unwrap();
        assert_eq!(read_eval_rows(&p).unwrap().len(), 3);
        std::fs::write(&p, "step,other\n").unwrap();
        assert!(EvalCsv::append_to(&p).is_err(), "a foreign header is refused");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn latency_quantiles() {
        let mut l = Latency::new();
        for us in 1..=100u64 {
            l.record("update", Duration::from_micros(us));
        }
        let p50 = l.quantile_us("update", 0.5).unwrap();
        assert!((49.0..=51.0).contains(&p50), "{p50}");
        assert!(l.summary("learner").contains("learner,update,100,"));
    }
}
