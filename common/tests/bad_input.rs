//! Malformed input gets an error, never a panic: random mutations of the shipped configs, of wire
//! messages and of a checkpoint file (issue "bad input"). proptest shrinks any panicking case to a
//! small reproducer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::config::{PretrainConfig, RunConfig};
use common::wire::{Action, EvalReport, MAX_ACT, MAX_OBS, PROTOCOL_VERSION, SnapshotHeader, Step};
use nn::rng::{Role, rng_for};
use nn::{Arch, init_actor, init_critic, load_checkpoint, save_checkpoint};
use proptest::prelude::*;

/// Every `.toml` under `configs/` (run configs, pretraining configs), with its text.
fn shipped_configs() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut out = Vec::new();
    let mut stack = vec![root];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                let text = std::fs::read_to_string(&p).unwrap();
                out.push((p, text));
            }
        }
    }
    out.sort();
    assert!(out.len() >= 16, "expected the shipped configs, found {}", out.len());
    out
}

/// One edit of a text: at a position (taken modulo the length), delete, insert or replace a byte.
#[derive(Debug, Clone)]
enum Edit {
    Delete(usize),
    Insert(usize, u8),
    Replace(usize, u8),
}

fn edit() -> impl Strategy<Value = Edit> {
    // Bytes that matter to TOML, plus anything at all.
    let byte = prop_oneof![
        Just(b'='),
        Just(b'"'),
        Just(b'['),
        Just(b']'),
        Just(b'\n'),
        Just(b'-'),
        Just(b'.'),
        Just(b'9'),
        any::<u8>()
    ];
    prop_oneof![
        any::<usize>().prop_map(Edit::Delete),
        (any::<usize>(), byte.clone()).prop_map(|(i, b)| Edit::Insert(i, b)),
        (any::<usize>(), byte).prop_map(|(i, b)| Edit::Replace(i, b)),
    ]
}

fn apply(text: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = text.to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Delete(i) if !b.is_empty() => {
                b.remove(i % n);
            }
            Edit::Insert(i, c) => b.insert(i % (b.len() + 1), c),
            Edit::Replace(i, c) if !b.is_empty() => b[i % n] = c,
            _ => {}
        }
    }
    b
}

/// Values a careless or hostile config might hold, swapped in for one `key = value` line's value.
fn hostile_value() -> impl Strategy<Value = &'static str> {
    prop_oneof![
        Just("-1"),
        Just("0"),
        Just("1e40"),
        Just("nan"),
        Just("inf"),
        Just("-inf"),
        Just("18446744073709551616"),
        Just("9223372036854775807"),
        Just("\"\""),
        Just("\"x\""),
        Just("[]"),
        Just("{}"),
        Just("true"),
        Just("0.0000001"),
    ]
}

fn parse_any(path: &Path, text: &str) {
    // Either result is fine; a panic fails the property.
    if path.components().any(|c| c.as_os_str() == "pretrain") {
        let _ = PretrainConfig::from_toml(text, path);
    } else if path.components().any(|c| c.as_os_str() == "sweeps") {
        // Sweep files are parsed by the `streamrl` crate (its own tests); their TOML must stay TOML.
        let _ = text.parse::<toml::Table>();
    } else {
        let _ = RunConfig::from_toml(text, path);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn mutated_configs_are_errors_not_panics(which in any::<usize>(), edits in prop::collection::vec(edit(), 1..6)) {
        let configs = shipped_configs();
        let (path, text) = &configs[which % configs.len()];
        let mutated = String::from_utf8_lossy(&apply(text.as_bytes(), &edits)).into_owned();
        parse_any(path, &mutated);
    }

    #[test]
    fn hostile_values_are_errors_not_panics(which in any::<usize>(), line in any::<usize>(), value in hostile_value()) {
        let configs = shipped_configs();
        let (path, text) = &configs[which % configs.len()];
        let lines: Vec<&str> = text.lines().collect();
        let assignments: Vec<usize> =
            (0..lines.len()).filter(|&i| !lines[i].trim_start().starts_with('#') && lines[i].contains('=')).collect();
        prop_assume!(!assignments.is_empty());
        let at = assignments[line % assignments.len()];
        let key = lines[at].split('=').next().unwrap();
        let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        out[at] = format!("{key}= {value}");
        let mutated = out.join("\n");
        parse_any(path, &mutated);
        // A run config that still loads keeps its invariants.
        if !path.components().any(|c| c.as_os_str() == "pretrain" || c.as_os_str() == "sweeps")
            && let Ok(cfg) = RunConfig::from_toml(&mutated, path)
        {
            prop_assert!(cfg.steps > 0);
            prop_assert!(cfg.eval.episodes > 0);
        }
    }

    #[test]
    fn arbitrary_steps_validate_or_are_refused(
        protocol in prop_oneof![Just(PROTOCOL_VERSION), any::<u32>()],
        obs_len in prop_oneof![Just(35u32), any::<u32>()],
        flags in any::<u32>(),
        reward_bits in any::<u32>(),
        obs_bits in prop::collection::vec(prop_oneof![any::<u32>(), (-1000.0f32..1000.0).prop_map(f32::to_bits)], MAX_OBS),
    ) {
        let mut s = Step::empty();
        s.protocol = protocol;
        s.obs_len = obs_len;
        s.flags = flags;
        s.reward = f32::from_bits(reward_bits);
        for (o, b) in s.obs.iter_mut().zip(&obs_bits) {
            *o = f32::from_bits(*b);
        }
        if s.validate(35).is_ok() {
            prop_assert_eq!(s.obs().len(), 35);
            prop_assert!(s.obs().iter().all(|x| x.is_finite()) && s.reward.is_finite());
            prop_assert_eq!(s.protocol, PROTOCOL_VERSION);
        }
    }

    #[test]
    fn arbitrary_actions_validate_or_are_refused(
        act_len in prop_oneof![Just(12u32), Just(0u32), any::<u32>()],
        flags in any::<u32>(),
        ack in any::<bool>(),
        act_bits in prop::collection::vec(prop_oneof![any::<u32>(), (-3.0f32..3.0).prop_map(f32::to_bits)], MAX_ACT),
    ) {
        let mut a = Action::empty();
        a.act_len = act_len;
        a.flags = flags;
        for (x, b) in a.act.iter_mut().zip(&act_bits) {
            *x = f32::from_bits(*b);
        }
        if a.validate(12, ack).is_ok() {
            prop_assert!(a.act_len == 12 || (ack && a.act_len == 0));
            prop_assert!(a.act().iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn arbitrary_snapshot_headers_and_reports_validate_or_are_refused(
        arch_id in any::<u64>(),
        param_count in prop_oneof![Just(1000u64), any::<u64>()],
        payload in prop_oneof![Just(1000usize), 0usize..5000],
        episodes in 0u32..100,
        successes in 0u32..200,
        rate_bits in prop_oneof![any::<u32>(), (0.0f32..1.0).prop_map(f32::to_bits)],
    ) {
        let h = SnapshotHeader { protocol: PROTOCOL_VERSION, arch_id, param_count, ..SnapshotHeader::default() };
        if h.validate(7, 1000, payload).is_ok() {
            prop_assert!(arch_id == 7 && param_count == 1000 && payload == 1000);
        }
        let r = EvalReport {
            protocol: PROTOCOL_VERSION,
            phase: 0,
            step: 0,
            index: 0,
            episodes,
            successes,
            success_rate: f32::from_bits(rate_bits),
            mean_return: 0.0,
            mean_length: 1.0,
            wall_seconds: 0.1,
        };
        if r.validate().is_ok() {
            prop_assert!(r.successes <= r.episodes);
            prop_assert!((0.0..=1.0).contains(&r.success_rate));
        }
    }
}

/// A small real checkpoint, mutated byte by byte and truncated: loading returns an error (or, for a
/// mutation inside a weight, a checkpoint), never a panic.
#[test]
fn corrupted_checkpoints_are_errors_not_panics() {
    let arch = Arch::mlp(5, 2, 8, 2, nn::LayerNorm::Affine);
    let dir = std::env::temp_dir().join(format!("streamrl-bad-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.safetensors");
    let actor = init_actor(&arch, 0.5, -0.5, &mut rng_for(1, Role::Init, 0));
    let critic = init_critic(&arch, 0.5, &mut rng_for(1, Role::Init, 1));
    save_checkpoint(&good, &arch, &actor, Some(&critic), &BTreeMap::new()).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    assert!(load_checkpoint(&good, &arch).is_ok());

    let bad = dir.join("bad.safetensors");
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig { cases: 512, ..ProptestConfig::default() });
    runner
        .run(&(prop::collection::vec(edit(), 1..4), any::<bool>(), any::<usize>()), |(edits, truncate, cut)| {
            let mut b = apply(&bytes, &edits);
            if truncate {
                b.truncate(cut % (b.len() + 1));
            }
            std::fs::write(&bad, &b).unwrap();
            if let Ok(c) = load_checkpoint(&bad, &arch) {
                prop_assert_eq!(c.actor.len(), actor.len());
            }
            Ok(())
        })
        .unwrap();
    // A wrong architecture is refused with the tensor's name.
    let other = Arch { hidden: 9, ..arch };
    let e = load_checkpoint(&good, &other).unwrap_err().to_string();
    assert!(e.contains("fc1.weight") || e.contains("weight"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A resume state part as the processes write them, in miniature: vectors, options, an enum.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct MiniState {
    params: Vec<f32>,
    trace: Vec<f32>,
    counter: u64,
    normaliser: Option<(Vec<f64>, u64)>,
    phase: MiniPhase,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
enum MiniPhase {
    Warm,
    Adapt { since: u64 },
}

/// Resume state files, mutated, truncated, or with a payload mutated and its checksum made to match
/// (as a bug writing them would): reading returns an error or a state, never a panic.
#[test]
fn corrupted_resume_states_are_errors_not_panics() {
    use common::resume::{Part, part_path, read_part, write_part};
    let dir = std::env::temp_dir().join(format!("streamrl-bad-state-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let state = MiniState {
        params: (0..64).map(|i| i as f32 * 0.25).collect(),
        trace: vec![1e-30; 16],
        counter: 7,
        normaliser: Some((vec![0.5; 4], 3)),
        phase: MiniPhase::Adapt { since: 500 },
    };
    let good = write_part(&dir, 100, Part::Learner, &state, 2).unwrap();
    assert_eq!(read_part::<MiniState>(&dir, 100, Part::Learner).unwrap(), state);
    let bytes = std::fs::read(&good).unwrap();
    let path = part_path(&dir, 100, Part::Learner);
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig { cases: 512, ..ProptestConfig::default() });
    runner
        .run(
            &(prop::collection::vec(edit(), 1..4), any::<bool>(), any::<usize>(), any::<bool>()),
            |(edits, truncate, cut, fix_crc)| {
                let mut b = if fix_crc {
                    // Mutate only the payload, then make the header agree with it.
                    let mut payload = apply(&bytes[40..], &edits);
                    if truncate {
                        payload.truncate(cut % (payload.len() + 1));
                    }
                    let mut b = bytes[..40].to_vec();
                    b[24..32].copy_from_slice(&(payload.len() as u64).to_le_bytes());
                    b[32..36].copy_from_slice(&crc32fast::hash(&payload).to_le_bytes());
                    b.extend_from_slice(&payload);
                    b
                } else {
                    apply(&bytes, &edits)
                };
                if truncate && !fix_crc {
                    b.truncate(cut % (b.len() + 1));
                }
                std::fs::write(&path, &b).unwrap();
                match read_part::<MiniState>(&dir, 100, Part::Learner) {
                    Ok(s) => prop_assert!(fix_crc || b == bytes, "a damaged file read back as {s:?}"),
                    Err(e) => prop_assert!(e.to_string().contains("000000000100.learner"), "{e}"),
                }
                Ok(())
            },
        )
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Values no experiment means, and mistakes inside `[[scenario.perturbations]]`, are refused when the
/// config is read, and the message names the key (issue "faults the supervisor does not see").
#[test]
fn out_of_range_values_are_refused_naming_the_key() {
    const BASE: &str = "experiment = \"t\"\nsteps = 1000\n[task]\nname = \"quadruped-reach\"\n";
    let learner = |method: &str, lines: &str| format!("{BASE}[learner]\nmethod = \"{method}\"\n{lines}\n");
    let perturbation =
        |lines: &str| format!("{BASE}[learner]\nmethod = \"obgd\"\n[[scenario.perturbations]]\n{lines}\n");
    let cases: Vec<(String, &str)> = vec![
        (learner("ppo", "[learner.ppo]\ntarget_kl = -1.0"), "learner.ppo.target_kl"),
        (learner("ppo", "[learner.ppo]\nnum_minibatches = 100000"), "learner.ppo.num_minibatches"),
        (learner("ppo", "[learner.ppo]\nlr = 1e38"), "learner.ppo.lr"),
        (learner("obgd", "lr = 1e38"), "learner.lr"),
        (learner("adaptive-obgd", "eps = 1e30"), "learner.eps"),
        (learner("obgd", "log_std_init = 1e30"), "learner.log_std_init"),
        (learner("obgd", "kappa_policy = 1e38"), "learner.kappa_policy"),
        (learner("adam", "[learner.adam]\ngrad_clip = 1e38"), "learner.adam.grad_clip"),
        (format!("{}[pipeline]\nspin_us = 4294967295\n", learner("obgd", "")), "pipeline.spin_us"),
        (perturbation("kind = \"action-scale\"\nstart = 5\nindices = [1]\nfactor = 1e38"), "factor"),
        (perturbation("kind = \"payload-mass\"\nstart = 5\nmass = 1e38"), "mass"),
        (perturbation("kind = \"ground-friction\"\nstart = 5\nfriction = -1e38"), "friction"),
        (perturbation("kind = \"action-mask\"\nstart = 5\nindices = [12]"), "scenario.perturbations[0].indices"),
        (perturbation("kind = \"action-mask\"\nstart = 5\nindices = [99]"), "scenario.perturbations[0].indices"),
        (perturbation("kind = \"motor-strength\"\nstart = 5\nindices = [12]\nfactor = 0.5"), "indices"),
        // A bad value inside a perturbation table is shown at its key, not at the table's header.
        (perturbation("kind = \"action-mask\"\nstart = 5\nindices = [-1]"), "indices = [-1]"),
        (perturbation("kind = \"ground-friction\"\nstart = 5\nfriction = \"slippery\""), "friction = \"slippery\""),
        (perturbation("kind = \"goal-offset\"\nstart = 5\noffset = [0]"), "offset = [0]"),
        (perturbation("kind = \"action-mask\"\nstart = -1\nindices = [1]"), "start = -1"),
        (perturbation("kind = \"action-mask\"\nstart = 5\nindices = [1]\nfactor = 2.0"), "`factor` does not apply"),
        (perturbation("kind = \"action-scale\"\nstart = 5\nindices = [1]"), "missing `factor`"),
    ];
    for (text, key) in &cases {
        match RunConfig::from_toml(text, Path::new("bad.toml")) {
            Ok(_) => panic!("accepted; expected an error naming {key}:\n{text}"),
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("bad.toml") && e.contains(key), "expected the error to name {key}, got:\n{e}");
            }
        }
    }
    // The limits are limits, not bans: the paper's values and `target_kl = 0` ("no early stop") load.
    for ok in [
        learner("ppo", "[learner.ppo]\ntarget_kl = 0.0"),
        perturbation("kind = \"ground-friction\"\nstart = 5\nfriction = -1.8"),
        perturbation("kind = \"action-mask\"\nstart = 5\nindices = [11]"),
    ] {
        RunConfig::from_toml(&ok, Path::new("ok.toml")).unwrap_or_else(|e| panic!("{e}\n{ok}"));
    }
    let pretrain = "experiment = \"p\"\nseed = 0\ntotal_steps = 1000\nnum_envs = 4\noutput = \"x.safetensors\"\n\
                    [task]\nname = \"quadruped-reach\"\n[ppo]\nnum_steps = 4\nnum_minibatches = 2\ntarget_kl = -1.0\n";
    let e = PretrainConfig::from_toml(pretrain, Path::new("p.toml")).unwrap_err().to_string();
    assert!(e.contains("ppo.target_kl"), "{e}");
}
