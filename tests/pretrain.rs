//! `streamrl pretrain` end to end on the real quadruped world: a run interrupted and then continued by
//! the same command ends with exactly the weights of an uninterrupted run, and writes the policy with
//! its sidecar.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use nn::{Arch, load_checkpoint};

fn streamrl() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_streamrl"))
}

fn tiny(dir: &Path, name: &str) -> PathBuf {
    let text = format!(
        r#"
experiment = "{name}"
seed = 4
total_steps = 640
num_envs = 4
checkpoint_every = 3
eval_episodes = 2
output = "{out}"
state_dir = "{state}"
hidden = 32
hidden_layers = 2
sparsity = 0.5

[task]
name = "quadruped-reach"

[ppo]
num_steps = 16
num_minibatches = 4
update_epochs = 2
"#,
        out = dir.join(format!("{name}/policy.safetensors")).display(),
        state = dir.join("state").display(),
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn pretrain(cfg: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(streamrl())
        .arg("pretrain")
        .arg(cfg)
        .arg("--quiet")
        .args(extra)
        .stdin(Stdio::null())
        .output()
        .expect("running streamrl pretrain")
}

#[test]
fn interrupted_then_resumed_pretraining_matches_an_uninterrupted_run() {
    let dir = std::env::temp_dir().join(format!("streamrl-pretrain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let arch = Arch::mlp(35, 12, 32, 2, nn::LayerNorm::None);

    let whole = tiny(&dir, "whole");
    let r = pretrain(&whole, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    // 10 iterations of 64 steps; stop after 5 (the last state is from iteration 3), then continue.
    let parts = tiny(&dir, "parts");
    let r = pretrain(&parts, &["--stop-after", "5"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("continue from iteration 3"), "{err}");
    assert!(!dir.join("parts/policy.safetensors").exists(), "an interrupted run must not write the policy");
    let r = pretrain(&parts, &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success() && err.contains("resuming parts from iteration 3"), "{err}");

    let a = load_checkpoint(&dir.join("whole/policy.safetensors"), &arch).unwrap();
    let b = load_checkpoint(&dir.join("parts/policy.safetensors"), &arch).unwrap();
    assert_eq!(a.actor, b.actor, "actor differs after interrupt + resume");
    assert_eq!(a.critic, b.critic, "critic differs after interrupt + resume");
    // The weights moved away from the initialisation (the updates did something).
    let init = nn::init_actor(&arch, 0.5, -0.5, &mut nn::rng::rng_for(4, nn::rng::Role::Init, 0));
    assert_ne!(a.actor, init, "pretraining left the actor at its initialisation");
    assert_eq!(a.metadata.get("streamrl.step").map(String::as_str), Some("640"));
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("whole/policy.json")).unwrap()).unwrap();
    for key in ["command", "seed", "commit", "steps", "wall_seconds", "success_rate", "update_gflops"] {
        assert!(sidecar.get(key).is_some(), "sidecar lacks {key}: {sidecar}");
    }
    assert_eq!(sidecar["steps"], 640);
    assert_eq!(sidecar["eval_episodes"], 2);

    // A finished run can be extended: only total_steps may change, and it continues from its end.
    let text = std::fs::read_to_string(&whole).unwrap().replace("total_steps = 640", "total_steps = 1280");
    std::fs::write(&whole, text).unwrap();
    let r = pretrain(&whole, &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success() && err.contains("resuming whole from iteration 10"), "{err}");
    let c = load_checkpoint(&dir.join("whole/policy.safetensors"), &arch).unwrap();
    assert_eq!(c.metadata.get("streamrl.step").map(String::as_str), Some("1280"));
    assert_ne!(c.actor, a.actor, "the extension did not train");

    // A changed config refuses the old state instead of silently mixing runs.
    let text = std::fs::read_to_string(&parts).unwrap().replace("update_epochs = 2", "update_epochs = 3");
    std::fs::write(&parts, text).unwrap();
    std::fs::remove_file(dir.join("parts/policy.safetensors")).unwrap();
    let r = pretrain(&parts, &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("another config"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
