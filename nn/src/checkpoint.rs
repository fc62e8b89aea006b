//! Policy checkpoints as safetensors with PyTorch state-dict names, so a policy trained here loads in
//! PyTorch (`model.load_state_dict(safetensors.torch.load_file(..))`) and vice versa.
//!
//! Accepted name sets (all tensors `F32`, little-endian):
//! * **Agent state dict** (what [`save_checkpoint`] writes): `actor_mean.fc1.weight` … `actor_mean.fc4.bias`,
//!   `actor_mean.ln{1,2,3}.{weight,bias}` for LN networks, `actor_logstd` `[1, act]`, and optionally the
//!   whole critic `critic.fc1.weight` … `critic.value.bias` (`critic.ln*` for LN networks).
//! * **SEED's separate `ActorMean` state dict** plus the log-std: the same actor names without the
//!   `actor_mean.` prefix (`fc1.weight`, …, `ln1.weight`, …, `actor_logstd`); no critic. Used when no
//!   name in the file starts with `actor_mean.`.
//!
//! `actor_logstd` may also be stored flat as `[act]`. An actor with the softplus policy head
//! (docs/algorithms/stream-ac.md (S13)) has, instead of `actor_logstd`, its σ layer
//! `actor_std.weight` `[act, H]` and `actor_std.bias` `[act]` beside the mean's head
//! (`actor_mean.fc{L+1}.*`, the last `fc`). Anything else — a missing or extra tensor, another shape or
//! dtype — is an error naming the file and the tensor; a file whose actor has the other head is refused
//! naming both heads.
//!
//! The shape options that leave the tensors as they are (docs/algorithms/stream-ac.md (S11), (S12)) are
//! recorded in the metadata, `streamrl.activation` and `streamrl.layer_norm`, each written only when it
//! is not the paper's (so the paper's checkpoints are byte for byte what they were); a file without
//! them holds a tanh network whose LayerNorm, if any, has gain and shift. A file recording another
//! shape than the run's network is refused.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, View};

use super::arch::{Activation, Arch, LayerNorm, PolicyHead, TensorRole, TensorSpec};

/// Metadata key of the activation (written only when it is not tanh).
pub const ACTIVATION_KEY: &str = "streamrl.activation";
/// Metadata key of a LayerNorm without gain and shift (written only for `plain`).
pub const LAYER_NORM_KEY: &str = "streamrl.layer_norm";

/// A network or checkpoint problem; every variant names what it is about.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// Not a valid safetensors file.
    #[error("{path}: not a valid safetensors file: {message}")]
    Format {
        /// File.
        path: PathBuf,
        /// Parser message.
        message: String,
    },
    /// A tensor the architecture needs is not in the file.
    #[error("{path}: missing tensor `{name}` (shape {expected:?})")]
    MissingTensor {
        /// File.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Shape the architecture expects.
        expected: Vec<usize>,
    },
    /// The file holds a tensor the architecture does not have.
    #[error("{path}: unexpected tensor `{name}` (shape {found:?}); the architecture has no such tensor")]
    UnexpectedTensor {
        /// File.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Its shape.
        found: Vec<usize>,
    },
    /// A tensor has another shape than the architecture.
    #[error("{path}: tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        /// File.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Shape the architecture expects.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// A tensor is not f32.
    #[error("{path}: tensor `{name}` has dtype {found}, expected F32")]
    Dtype {
        /// File.
        path: PathBuf,
        /// Tensor name.
        name: String,
        /// Dtype in the file.
        found: String,
    },
    /// The file's network has another shape option than the architecture.
    #[error(
        "{path}: the checkpoint's network has {field} = \"{found}\", the run's has \"{expected}\" (learner.{field})"
    )]
    ArchOption {
        /// File.
        path: PathBuf,
        /// The option, `activation`, `layer_norm` or `policy_head`.
        field: &'static str,
        /// The run's value.
        expected: &'static str,
        /// The file's value.
        found: String,
    },
    /// A parameter vector has the wrong length for the architecture.
    #[error("{what}: {found} parameters, the architecture has {expected}")]
    Length {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        found: usize,
    },
}

/// A loaded checkpoint, in the flat layouts of [`Arch::actor_tensors`] / [`Arch::critic_tensors`].
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Actor: MLP mean and `actor_logstd`.
    pub actor: Vec<f32>,
    /// Critic, if the file has one.
    pub critic: Option<Vec<f32>>,
    /// The safetensors `__metadata__` map.
    pub metadata: BTreeMap<String, String>,
}

struct F32View<'a> {
    shape: Vec<usize>,
    data: &'a [f32],
}

impl View for F32View<'_> {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Owned(self.data.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
    fn data_len(&self) -> usize {
        self.data.len() * 4
    }
}

/// Write `actor` (and `critic`) under their Agent state-dict names, with `metadata` as the
/// safetensors `__metadata__` (plus `format = "pt"` unless given, as `safetensors.torch` writes).
///
/// The file is byte-for-byte a function of its contents: tensors sorted by name, metadata keys sorted
/// (the `safetensors` crate's writer takes a `HashMap`, whose order changes from process to process,
/// so the header is written here; the crate's reader checks it on load).
pub fn save_checkpoint(
    path: &Path,
    arch: &Arch,
    actor: &[f32],
    critic: Option<&[f32]>,
    metadata: &BTreeMap<String, String>,
) -> Result<(), NnError> {
    check_len("actor", arch.actor_param_count(), actor.len())?;
    let mut views: Vec<(String, F32View)> = Vec::new();
    for t in arch.actor_tensors() {
        views.push((t.name.clone(), F32View { shape: t.shape.clone(), data: &actor[t.range()] }));
    }
    if let Some(c) = critic {
        check_len("critic", arch.critic_param_count(), c.len())?;
        for t in arch.critic_tensors() {
            views.push((t.name.clone(), F32View { shape: t.shape.clone(), data: &c[t.range()] }));
        }
    }
    let mut meta = metadata.clone();
    meta.entry("format".into()).or_insert_with(|| "pt".into());
    meta.extend(shape_metadata(arch));
    let bytes = serialize_sorted(views, &meta);
    write_atomic(path, &bytes).map_err(|source| NnError::Io { path: path.to_path_buf(), source })
}

/// Write flat `f32` vectors as 1-D safetensors tensors (e.g. a resumable training state: weights plus
/// optimizer moments), byte-for-byte deterministic like [`save_checkpoint`]; written to a temporary
/// file, synced and renamed, so a crash never leaves a half-written state.
pub fn save_tensors(
    path: &Path,
    tensors: &[(&str, &[f32])],
    metadata: &BTreeMap<String, String>,
) -> Result<(), NnError> {
    let views: Vec<(String, F32View)> =
        tensors.iter().map(|(n, d)| (n.to_string(), F32View { shape: vec![d.len()], data: d })).collect();
    let bytes = serialize_sorted(views, metadata);
    write_atomic(path, &bytes).map_err(|source| NnError::Io { path: path.to_path_buf(), source })
}

/// A safetensors file's bytes and its `__metadata__` map.
fn read_with_metadata(path: &Path) -> Result<(Vec<u8>, BTreeMap<String, String>), NnError> {
    let bytes = std::fs::read(path).map_err(|source| NnError::Io { path: path.to_path_buf(), source })?;
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| NnError::Format { path: path.to_path_buf(), message: e.to_string() })?;
    let metadata = header.metadata().clone().unwrap_or_default().into_iter().collect();
    Ok((bytes, metadata))
}

/// Tensors by name, each a flat `f32` vector.
pub type Tensors = BTreeMap<String, Vec<f32>>;

/// Read every tensor of a safetensors file as a flat `f32` vector, with the metadata.
pub fn load_tensors(path: &Path) -> Result<(Tensors, BTreeMap<String, String>), NnError> {
    let p = || path.to_path_buf();
    let (bytes, metadata) = read_with_metadata(path)?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| NnError::Format { path: p(), message: e.to_string() })?;
    let mut out = BTreeMap::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(NnError::Format {
                path: p(),
                message: format!("tensor {name}: expected F32, found {:?}", view.dtype()),
            });
        }
        let data = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        out.insert(name, data);
    }
    Ok((out, metadata))
}

/// The safetensors byte layout: u64 LE header length, JSON header (space-padded to 8 bytes), data.
fn serialize_sorted(mut views: Vec<(String, F32View)>, meta: &BTreeMap<String, String>) -> Vec<u8> {
    views.sort_by(|a, b| a.0.cmp(&b.0));
    let js = |s: &str| serde_json::to_string(s).expect("a string serialises");
    let mut header = String::from("{\"__metadata__\":");
    header.push_str(&serde_json::to_string(meta).expect("a string map serialises"));
    let mut offset = 0usize;
    for (name, v) in &views {
        let n = v.data_len();
        let shape: Vec<String> = v.shape.iter().map(usize::to_string).collect();
        header.push_str(&format!(
            ",{}:{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
            js(name),
            shape.join(","),
            offset,
            offset + n
        ));
        offset += n;
    }
    header.push('}');
    while header.len() % 8 != 0 {
        header.push(' ');
    }
    let mut out = Vec::with_capacity(8 + header.len() + offset);
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for (_, v) in &views {
        out.extend(v.data.iter().flat_map(|x| x.to_le_bytes()));
    }
    out
}

/// The metadata entries that record `arch`'s non-default shape options (none for the paper's networks).
pub fn shape_metadata(arch: &Arch) -> Vec<(String, String)> {
    let mut out = Vec::new();
    if arch.activation != Activation::Tanh {
        out.push((ACTIVATION_KEY.to_string(), arch.activation.name().to_string()));
    }
    if arch.layer_norm == LayerNorm::Plain {
        out.push((LAYER_NORM_KEY.to_string(), arch.layer_norm.name().to_string()));
    }
    out
}

/// Refuse a file whose recorded shape options are not `arch`'s. The LayerNorm with gain and shift is
/// told by its tensors; only `plain` needs the key.
fn check_shape_options(path: &Path, arch: &Arch, metadata: &BTreeMap<String, String>) -> Result<(), NnError> {
    let activation = metadata.get(ACTIVATION_KEY).map_or(Activation::Tanh.name(), String::as_str);
    if activation != arch.activation.name() {
        return Err(NnError::ArchOption {
            path: path.to_path_buf(),
            field: "activation",
            expected: arch.activation.name(),
            found: activation.to_string(),
        });
    }
    let plain = metadata.get(LAYER_NORM_KEY).map(String::as_str);
    let file_plain = plain == Some(LayerNorm::Plain.name());
    if let Some(other) = plain.filter(|_| !file_plain) {
        return Err(NnError::Format { path: path.to_path_buf(), message: format!("{LAYER_NORM_KEY} = {other:?}") });
    }
    if file_plain != (arch.layer_norm == LayerNorm::Plain) {
        let found = if file_plain { LayerNorm::Plain.name() } else { "none or affine" };
        return Err(NnError::ArchOption {
            path: path.to_path_buf(),
            field: "layer_norm",
            expected: arch.layer_norm.name(),
            found: found.to_string(),
        });
    }
    Ok(())
}

/// The policy head of the actor in a file with tensors `names`: told by its tensors (the softplus
/// head's σ layer, or `actor_logstd`); none if it has neither, which the tensor checks then report.
fn file_policy_head(names: &[String]) -> Option<PolicyHead> {
    let has = |n: &str| names.iter().any(|m| m == n);
    if has("actor_std.weight") || has("actor_std.bias") {
        Some(PolicyHead::Softplus)
    } else if has("actor_logstd") {
        Some(PolicyHead::LogStd)
    } else {
        None
    }
}

/// Refuse a file whose actor has another policy head than `arch`'s (before the tensor checks, whose
/// message would only name a missing `actor_logstd` or an unexpected `actor_std.weight`).
fn check_policy_head(path: &Path, arch: &Arch, names: &[String]) -> Result<(), NnError> {
    match file_policy_head(names) {
        Some(found) if found != arch.policy_head => Err(NnError::ArchOption {
            path: path.to_path_buf(),
            field: "policy_head",
            expected: arch.policy_head.name(),
            found: found.name().to_string(),
        }),
        _ => Ok(()),
    }
}

fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), NnError> {
    if expected == found { Ok(()) } else { Err(NnError::Length { what, expected, found }) }
}

/// Read a checkpoint for `arch` (name sets: see the module docs).
pub fn load_checkpoint(path: &Path, arch: &Arch) -> Result<Checkpoint, NnError> {
    let p = || path.to_path_buf();
    let (bytes, metadata) = read_with_metadata(path)?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| NnError::Format { path: p(), message: e.to_string() })?;
    check_shape_options(path, arch, &metadata)?;

    let names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
    check_policy_head(path, arch, &names)?;
    let prefixed = names.iter().any(|n| n.starts_with("actor_mean."));
    let actor_name = |t: &TensorSpec| -> String {
        if prefixed || t.role == TensorRole::LogStd {
            t.name.clone()
        } else {
            t.name.trim_start_matches("actor_mean.").to_string()
        }
    };
    let actor_specs = arch.actor_tensors();
    let critic_specs = arch.critic_tensors();
    let mut known: Vec<String> = actor_specs.iter().map(actor_name).collect();
    if prefixed {
        known.extend(critic_specs.iter().map(|t| t.name.clone()));
    }
    let mut sorted = names.clone();
    sorted.sort();
    for name in &sorted {
        if !known.contains(name) {
            let found = st.tensor(name).map(|t| t.shape().to_vec()).unwrap_or_default();
            return Err(NnError::UnexpectedTensor { path: p(), name: name.clone(), found });
        }
    }
    let read = |specs: &[TensorSpec], name_of: &dyn Fn(&TensorSpec) -> String, out: &mut Vec<f32>| {
        for t in specs {
            let name = name_of(t);
            let view = st.tensor(&name).map_err(|_| NnError::MissingTensor {
                path: p(),
                name: name.clone(),
                expected: t.shape.clone(),
            })?;
            if view.dtype() != Dtype::F32 {
                return Err(NnError::Dtype { path: p(), name, found: format!("{:?}", view.dtype()) });
            }
            let shape = view.shape();
            let flat_logstd_ok = t.role == TensorRole::LogStd && shape == [t.len()];
            if shape != t.shape.as_slice() && !flat_logstd_ok {
                return Err(NnError::Shape { path: p(), name, expected: t.shape.clone(), found: shape.to_vec() });
            }
            out.extend(view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
        }
        Ok(())
    };
    let mut actor = Vec::with_capacity(arch.actor_param_count());
    read(&actor_specs, &actor_name, &mut actor)?;
    let has_critic = prefixed && names.iter().any(|n| n.starts_with("critic."));
    let critic = if has_critic {
        let mut c = Vec::with_capacity(arch.critic_param_count());
        read(&critic_specs, &|t: &TensorSpec| t.name.clone(), &mut c)?;
        Some(c)
    } else {
        None
    };
    Ok(Checkpoint { actor, critic, metadata })
}

/// Write `bytes` to `path` so that the file is either complete or absent: into a temporary file beside
/// it, synced, then renamed over it (and the directory synced); a failure (a full disk) removes the
/// temporary file and leaves any older `path` as it was. Every file a run writes whole (checkpoints,
/// records, resume states) goes through here.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        File::open(dir)?.sync_all()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Role, rng_for};
    use crate::{init_actor, init_critic};

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("streamrl-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn write_raw(path: &Path, tensors: &[(&str, Vec<usize>, Vec<f32>)]) {
        let views: Vec<(String, F32View)> =
            tensors.iter().map(|(n, s, d)| (n.to_string(), F32View { shape: s.clone(), data: d.as_slice() })).collect();
        safetensors::serialize_to_file(views, None, path).unwrap();
    }

    #[test]
    fn round_trip_with_and_without_critic() {
        for ln in [false, true] {
            let arch = Arch::paper(35, 12, ln);
            let actor = init_actor(&arch, 0.9, -0.5, &mut rng_for(1, Role::Init, 0));
            let critic = init_critic(&arch, 0.9, &mut rng_for(1, Role::Init, 1));
            let meta = BTreeMap::from([("step".to_string(), "42".to_string())]);
            let path = tmp(&format!("rt-{ln}.safetensors"));
            save_checkpoint(&path, &arch, &actor, Some(&critic), &meta).unwrap();
            let c = load_checkpoint(&path, &arch).unwrap();
            assert_eq!(c.actor, actor);
            assert_eq!(c.critic.as_deref(), Some(critic.as_slice()));
            assert_eq!(c.metadata.get("step").map(String::as_str), Some("42"));
            assert_eq!(c.metadata.get("format").map(String::as_str), Some("pt"));
            // Same contents, same bytes (metadata and tensor order do not depend on hashing).
            let bytes = std::fs::read(&path).unwrap();
            let mut meta2 = BTreeMap::new();
            meta2.insert("step".to_string(), "42".to_string());
            let path2 = tmp(&format!("rt2-{ln}.safetensors"));
            save_checkpoint(&path2, &arch, &actor, Some(&critic), &meta2).unwrap();
            assert_eq!(bytes, std::fs::read(&path2).unwrap());
            let header = String::from_utf8_lossy(&bytes[8..80]).to_string();
            assert!(header.starts_with("{\"__metadata__\":{\"format\":\"pt\",\"step\":\"42\"},"), "{header}");
            save_checkpoint(&path, &arch, &actor, None, &meta).unwrap();
            assert_eq!(load_checkpoint(&path, &arch).unwrap().critic, None);
        }
    }

    #[test]
    fn errors_name_the_tensor() {
        let arch = Arch::paper(35, 12, false);
        let actor = init_actor(&arch, 0.9, -0.5, &mut rng_for(1, Role::Init, 0));
        let path = tmp("err.safetensors");
        save_checkpoint(&path, &arch, &actor, None, &BTreeMap::new()).unwrap();
        // Another observation size: fc1 shape differs.
        let e = load_checkpoint(&path, &Arch::paper(36, 12, false)).unwrap_err().to_string();
        assert!(e.contains("actor_mean.fc1.weight") && e.contains("[256, 35]") && e.contains("[256, 36]"), "{e}");
        assert!(e.contains("err.safetensors"), "{e}");
        // An LN architecture misses its LN tensors.
        let e = load_checkpoint(&path, &Arch::paper(35, 12, true)).unwrap_err().to_string();
        assert!(e.contains("missing tensor `actor_mean.ln1.weight`"), "{e}");
        // An extra tensor.
        let mut tensors: Vec<(&str, Vec<usize>, Vec<f32>)> = Vec::new();
        let specs = arch.actor_tensors();
        for t in &specs {
            tensors.push((t.name.as_str(), t.shape.clone(), actor[t.range()].to_vec()));
        }
        tensors.push(("actor_mean.fc5.weight", vec![2], vec![0.0, 1.0]));
        write_raw(&path, &tensors);
        let e = load_checkpoint(&path, &arch).unwrap_err().to_string();
        assert!(e.contains("unexpected tensor `actor_mean.fc5.weight`"), "{e}");
        // Wrong length on save.
        let e = save_checkpoint(&path, &arch, &actor[1..], None, &BTreeMap::new()).unwrap_err().to_string();
        assert!(e.contains("actor") && e.contains(&format!("{}", actor.len())), "{e}");
    }

    #[test]
    fn another_activation_or_layer_norm_is_refused() {
        use crate::{Activation, LayerNorm};
        let paper = Arch::paper(35, 12, false);
        let leaky = Arch { activation: Activation::LeakyRelu, layer_norm: LayerNorm::Plain, ..paper };
        let actor = init_actor(&leaky, 0.9, -0.5, &mut rng_for(1, Role::Init, 0));
        let path = tmp("shape.safetensors");
        save_checkpoint(&path, &leaky, &actor, None, &BTreeMap::new()).unwrap();
        let c = load_checkpoint(&path, &leaky).unwrap();
        assert_eq!(c.metadata.get(ACTIVATION_KEY).map(String::as_str), Some("leaky-relu"));
        assert_eq!(c.metadata.get(LAYER_NORM_KEY).map(String::as_str), Some("plain"));
        let e = load_checkpoint(&path, &paper).unwrap_err().to_string();
        assert!(
            e.contains("activation = \"leaky-relu\"") && e.contains("\"tanh\"") && e.contains("learner.activation"),
            "{e}"
        );
        let tanh_plain = Arch { layer_norm: LayerNorm::Plain, ..paper };
        let e = load_checkpoint(&path, &tanh_plain).unwrap_err().to_string();
        assert!(e.contains("activation"), "{e}");
        // A paper checkpoint (no keys) into a network without gain and shift.
        save_checkpoint(&path, &paper, &actor, None, &BTreeMap::new()).unwrap();
        let e = load_checkpoint(&path, &tanh_plain).unwrap_err().to_string();
        assert!(e.contains("layer_norm = \"none or affine\"") && e.contains("\"plain\""), "{e}");
        assert!(load_checkpoint(&path, &paper).unwrap().metadata.keys().all(|k| !k.starts_with("streamrl.")));
    }

    #[test]
    fn a_softplus_actor_round_trips_and_the_other_head_is_refused() {
        use crate::{Activation, LayerNorm, PolicyHead};
        let log_std = Arch { activation: Activation::LeakyRelu, ..Arch::mlp(18, 6, 16, 2, LayerNorm::Plain) };
        let softplus = Arch { policy_head: PolicyHead::Softplus, ..log_std };
        let actor = init_actor(&softplus, 0.9, -0.5, &mut rng_for(1, Role::Init, 0));
        let critic = init_critic(&softplus, 0.9, &mut rng_for(1, Role::Init, 1));
        let path = tmp("softplus.safetensors");
        save_checkpoint(&path, &softplus, &actor, Some(&critic), &BTreeMap::new()).unwrap();
        let c = load_checkpoint(&path, &softplus).unwrap();
        assert_eq!((c.actor, c.critic), (actor, Some(critic)));
        let (tensors, _) = load_tensors(&path).unwrap();
        assert_eq!(tensors["actor_std.weight"].len(), 6 * 16);
        assert!(tensors.contains_key("actor_mean.fc3.bias") && !tensors.contains_key("actor_logstd"));
        let e = load_checkpoint(&path, &log_std).unwrap_err().to_string();
        assert!(
            e.contains("softplus.safetensors")
                && e.contains("policy_head = \"softplus\"")
                && e.contains("\"log-std\"")
                && e.contains("learner.policy_head"),
            "{e}"
        );
        let other = tmp("log-std.safetensors");
        let actor = init_actor(&log_std, 0.9, -0.5, &mut rng_for(1, Role::Init, 0));
        save_checkpoint(&other, &log_std, &actor, None, &BTreeMap::new()).unwrap();
        let e = load_checkpoint(&other, &softplus).unwrap_err().to_string();
        assert!(
            e.contains("log-std.safetensors") && e.contains("policy_head = \"log-std\"") && e.contains("\"softplus\""),
            "{e}"
        );
    }

    #[test]
    fn accepts_unprefixed_actor_mean_state_dict() {
        let arch = Arch::paper(35, 12, true);
        let actor = init_actor(&arch, 0.9, -0.3, &mut rng_for(2, Role::Init, 0));
        let specs = arch.actor_tensors();
        let names: Vec<String> = specs.iter().map(|t| t.name.trim_start_matches("actor_mean.").to_string()).collect();
        let mut tensors: Vec<(&str, Vec<usize>, Vec<f32>)> = Vec::new();
        for (t, n) in specs.iter().zip(&names) {
            let shape = if t.role == TensorRole::LogStd { vec![12] } else { t.shape.clone() };
            tensors.push((n.as_str(), shape, actor[t.range()].to_vec()));
        }
        let path = tmp("unprefixed.safetensors");
        write_raw(&path, &tensors);
        let c = load_checkpoint(&path, &arch).unwrap();
        assert_eq!(c.actor, actor);
        assert_eq!(c.critic, None);
    }
}
