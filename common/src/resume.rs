//! Resume checkpoints: the state files a run writes into `<run-dir>/checkpoints/` so that it can
//! continue, bit for bit, after a crash, a kill or a clean shutdown.
//!
//! A checkpoint at stream step `k` is one file per [`Part`], `checkpoints/<k:012>.<part>`. Each process
//! writes its own part at the same consistent cut of the lockstep protocol: the training world right
//! after it published the step that completed transition `k`, the learner right after it handled that
//! step (its answer is part of its state). A checkpoint is usable when every part exists and passes its
//! checksum; [`newest_valid`] picks the newest such step, skipping (and reporting) damaged ones.
//!
//! File layout: a 40-byte header — magic `STRLSTAT`, format version, part, step, payload length,
//! CRC-32 of the payload — then the payload, the postcard encoding of the part's serde struct (floats
//! are stored as their exact bits). Files are written to a temporary name, fsynced and renamed, so a
//! reader sees either the old file or the complete new one.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// First bytes of every state file.
pub const MAGIC: &[u8; 8] = b"STRLSTAT";
/// Version of the header and of the parts' layouts; bump it when a state struct changes.
/// 2: the learner part lost its test-only `delta_sign`. 3: the world part's task state is encoded by
/// the task itself (`sim_proc::TaskState`).
pub const FORMAT_VERSION: u32 = 3;
const HEADER_LEN: usize = 40;

/// Which process's state a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// learner-proc: learner, stream bookkeeping, unevaluated snapshots (eval progress).
    Learner,
    /// sim-proc: physics state, task and scenario state, episode counters, RNG.
    Sim,
}

impl Part {
    /// Both parts, in the order they are checked.
    pub const ALL: [Part; 2] = [Part::Learner, Part::Sim];

    /// File extension.
    pub fn name(self) -> &'static str {
        match self {
            Part::Learner => "learner",
            Part::Sim => "sim",
        }
    }

    fn code(self) -> u32 {
        match self {
            Part::Learner => 1,
            Part::Sim => 2,
        }
    }
}

/// A state file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// File system error.
    #[error("{path}: {error}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        error: std::io::Error,
    },
    /// Not a complete, intact state file of the expected part and step.
    #[error("{path}: damaged checkpoint: {reason}")]
    Corrupt {
        /// File concerned.
        path: PathBuf,
        /// What did not check out.
        reason: String,
    },
    /// The payload could not be encoded, or decoded into the part's state.
    #[error("{path}: {what} state: {error}")]
    Codec {
        /// File concerned.
        path: PathBuf,
        /// Part.
        what: &'static str,
        /// postcard's message.
        error: String,
    },
    /// The state does not belong to this run (other config, sizes or method).
    #[error("{path}: does not match this run: {reason}")]
    Mismatch {
        /// File concerned.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

/// `<run-dir>/checkpoints`.
pub fn checkpoint_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoints")
}

/// Path of one part of the checkpoint at `step`.
pub fn part_path(run_dir: &Path, step: u64, part: Part) -> PathBuf {
    checkpoint_dir(run_dir).join(format!("{step:012}.{}", part.name()))
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StateError + '_ {
    move |error| StateError::Io { path: path.to_path_buf(), error }
}

/// Write `value` as `part` of the checkpoint at `step`, atomically, then delete this part's files older
/// than the newest `keep + 1`. Returns the file written.
///
/// One more than `keep`: the processes write their parts of a checkpoint at slightly different times,
/// so one part may already be a checkpoint ahead; keeping `keep + 1` of each leaves at least `keep`
/// complete checkpoints at any moment (and so one to fall back to when the newest is damaged).
pub fn write_part<T: Serialize>(
    run_dir: &Path,
    step: u64,
    part: Part,
    value: &T,
    keep: usize,
) -> Result<PathBuf, StateError> {
    crate::liveness::doing(crate::liveness::Activity::Checkpoint, step);
    let path = part_path(run_dir, step, part);
    let payload = postcard::to_stdvec(value).map_err(|e| StateError::Codec {
        path: path.clone(),
        what: part.name(),
        error: e.to_string(),
    })?;
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&part.code().to_le_bytes());
    bytes.extend_from_slice(&step.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend_from_slice(&[0; 4]);
    bytes.extend_from_slice(&payload);
    let dir = checkpoint_dir(run_dir);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    // Complete or absent, even on a full disk (the rename is durable once the directory is synced).
    crate::records::write_atomic(&path, &bytes).map_err(io(&path))?;
    let steps = list_steps(run_dir, part);
    for &old in steps.iter().rev().skip(keep.max(1) + 1) {
        let p = part_path(run_dir, old, part);
        if let Err(e) = std::fs::remove_file(&p) {
            tracing::warn!("could not delete old checkpoint {}: {e}", p.display());
        }
    }
    Ok(path)
}

/// Read and check `part` of the checkpoint at `step` and decode it.
pub fn read_part<T: DeserializeOwned>(run_dir: &Path, step: u64, part: Part) -> Result<T, StateError> {
    let path = part_path(run_dir, step, part);
    let payload = read_checked(&path, step, part)?;
    postcard::from_bytes(&payload).map_err(|e| StateError::Codec { path, what: part.name(), error: e.to_string() })
}

/// The payload of a state file whose header and checksum are intact.
fn read_checked(path: &Path, step: u64, part: Part) -> Result<Vec<u8>, StateError> {
    let mut bytes = Vec::new();
    File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).map_err(io(path))?;
    let corrupt = |reason: String| StateError::Corrupt { path: path.to_path_buf(), reason };
    if bytes.len() < HEADER_LEN {
        return Err(corrupt(format!("{} bytes, shorter than the {HEADER_LEN}-byte header", bytes.len())));
    }
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
    if &bytes[..8] != MAGIC {
        return Err(corrupt("not a streamrl state file (bad magic)".into()));
    }
    if u32_at(8) != FORMAT_VERSION {
        return Err(corrupt(format!("format version {}, this build reads {FORMAT_VERSION}", u32_at(8))));
    }
    if u32_at(12) != part.code() {
        return Err(corrupt(format!("header says part {}, expected {} ({})", u32_at(12), part.code(), part.name())));
    }
    if u64_at(16) != step {
        return Err(corrupt(format!("header says step {}, the file name {step}", u64_at(16))));
    }
    if u32_at(36) != 0 {
        return Err(corrupt("reserved header bytes are not zero".into()));
    }
    let len = u64_at(24) as usize;
    if bytes.len() != HEADER_LEN + len {
        return Err(corrupt(format!("payload of {} bytes, header says {len} (truncated?)", bytes.len() - HEADER_LEN)));
    }
    let stored = u32_at(32);
    let payload = bytes.split_off(HEADER_LEN);
    let crc = crc32fast::hash(&payload);
    if crc != stored {
        return Err(corrupt(format!("checksum {crc:#010x}, header says {stored:#010x}")));
    }
    Ok(payload)
}

/// Steps of the files of `part` present in the run's checkpoint directory, ascending.
pub fn list_steps(run_dir: &Path, part: Part) -> Vec<u64> {
    let Ok(entries) = std::fs::read_dir(checkpoint_dir(run_dir)) else { return Vec::new() };
    let suffix = format!(".{}", part.name());
    let mut steps: Vec<u64> = entries
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|name| name.strip_suffix(&suffix)?.parse().ok())
        .collect();
    steps.sort_unstable();
    steps
}

/// The checkpoint to resume from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Newest {
    /// Its step, or `None` if no checkpoint is complete and intact (start from the beginning).
    pub step: Option<u64>,
    /// Newer checkpoints passed over, with why (missing part, checksum, …).
    pub skipped: Vec<String>,
}

/// The newest checkpoint of which every part exists and is intact.
pub fn newest_valid(run_dir: &Path) -> Newest {
    let mut candidates: Vec<u64> = Part::ALL.iter().flat_map(|&p| list_steps(run_dir, p)).collect();
    candidates.sort_unstable();
    candidates.dedup();
    let mut skipped = Vec::new();
    for &step in candidates.iter().rev() {
        let problems: Vec<String> = Part::ALL
            .iter()
            .filter_map(|&part| {
                let path = part_path(run_dir, step, part);
                if !path.exists() {
                    return Some(format!("{}: missing", path.display()));
                }
                read_checked(&path, step, part).err().map(|e| e.to_string())
            })
            .collect();
        if problems.is_empty() {
            return Newest { step: Some(step), skipped };
        }
        skipped.push(format!("checkpoint at step {step} unusable: {}", problems.join("; ")));
    }
    Newest { step: None, skipped }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("streamrl-resume-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trip_keeps_exact_bits_and_prunes() {
        let d = scratch("roundtrip");
        let v: (Vec<f32>, u64) = (vec![1.0, -0.0, f32::MIN_POSITIVE / 8.0, 3.25e-7], 42);
        for step in [10, 20, 30, 40] {
            write_part(&d, step, Part::Learner, &v, 2).unwrap();
        }
        assert_eq!(list_steps(&d, Part::Learner), [20, 30, 40], "keep = 2 keeps 2 + 1 of each part");
        let back: (Vec<f32>, u64) = read_part(&d, 40, Part::Learner).unwrap();
        let bits = |x: &[f32]| x.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.0), bits(&v.0));
        assert_eq!(back.1, 42);
        // Only the learner part exists: not a usable checkpoint.
        assert_eq!(newest_valid(&d).step, None);
        for step in [30, 40, 50] {
            write_part(&d, step, Part::Sim, &1u8, 2).unwrap();
        }
        // The world one checkpoint ahead: still `keep` complete checkpoints (30, 40).
        let n = newest_valid(&d);
        assert_eq!(n.step, Some(40));
        assert!(n.skipped[0].contains("step 50") && n.skipped[0].contains("missing"), "{:?}", n.skipped);
    }

    #[test]
    fn damage_is_detected_and_the_previous_checkpoint_used() {
        let d = scratch("damage");
        for step in [10, 20] {
            write_part(&d, step, Part::Learner, &vec![step as f32; 100], 2).unwrap();
            write_part(&d, step, Part::Sim, &vec![step as f32; 100], 2).unwrap();
        }
        let path = part_path(&d, 20, Part::Learner);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[HEADER_LEN + 17] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let e = read_part::<Vec<f32>>(&d, 20, Part::Learner).unwrap_err().to_string();
        assert!(e.contains("checksum") && e.contains("000000000020.learner"), "{e}");
        let n = newest_valid(&d);
        assert_eq!(n.step, Some(10));
        assert!(n.skipped[0].contains("step 20") && n.skipped[0].contains("checksum"), "{:?}", n.skipped);
        // Truncated.
        std::fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
        let e = read_part::<Vec<f32>>(&d, 20, Part::Learner).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        // Wrong part under the name.
        std::fs::copy(part_path(&d, 10, Part::Sim), part_path(&d, 10, Part::Learner)).unwrap();
        let e = read_part::<Vec<f32>>(&d, 10, Part::Learner).unwrap_err().to_string();
        assert!(e.contains("part 2"), "{e}");
        assert_eq!(newest_valid(&d).step, None);
    }
}
