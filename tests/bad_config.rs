//! A config whose `learner.pretrained` cannot be used is refused by `streamrl run` before any process
//! starts, and the message names the key (not a tensor inside a dying learner-proc).

mod support;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use nn::rng::{Role, rng_for};
use nn::{Arch, init_actor, init_critic, save_checkpoint};

fn config(dir: &Path, pretrained: &Path) -> std::path::PathBuf {
    let path = dir.join("run.toml");
    let text = format!(
        "experiment = \"bad-pretrained\"\nsteps = 1000\n[task]\nname = \"quadruped-reach\"\n\
         [learner]\nmethod = \"obgd\"\npretrained = \"{}\"\n",
        pretrained.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `streamrl run` and returns its stderr; asserts it failed and left no run directory behind.
fn refused(dir: &Path, pretrained: &Path) -> String {
    let out = dir.join("runs");
    let o = Command::new(support::streamrl())
        .args(["run", "--out"])
        .arg(&out)
        .arg(config(dir, pretrained))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "accepted {}:\n{stderr}", pretrained.display());
    assert!(!out.join("bad-pretrained").exists(), "a run directory was made before the check:\n{stderr}");
    assert!(stderr.contains("learner.pretrained"), "the error does not name learner.pretrained:\n{stderr}");
    stderr
}

fn checkpoint(path: &Path, arch: &Arch, meta: &[(&str, &str)]) {
    let actor = init_actor(arch, 0.9, -0.5, &mut rng_for(0, Role::Init, 0));
    let critic = init_critic(arch, 0.9, &mut rng_for(0, Role::Init, 1));
    let meta: BTreeMap<String, String> = meta.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    save_checkpoint(path, arch, &actor, Some(&critic), &meta).unwrap();
}

#[test]
fn unusable_pretrained_checkpoints_are_refused_before_any_process_starts() {
    let dir = support::scratch("bad-pretrained");
    let quadruped = Arch::paper(35, 12, false);

    let e = refused(&dir, &dir.join("missing.safetensors"));
    assert!(e.contains("does not exist"), "{e}");

    std::fs::create_dir_all(dir.join("a-directory")).unwrap();
    let e = refused(&dir, &dir.join("a-directory"));
    assert!(e.contains("is a directory"), "{e}");

    std::fs::write(dir.join("garbage.safetensors"), b"not a checkpoint at all").unwrap();
    let e = refused(&dir, &dir.join("garbage.safetensors"));
    assert!(e.contains("safetensors"), "{e}");

    // Another width: the message says which keys describe the config's networks.
    checkpoint(&dir.join("narrow.safetensors"), &Arch { hidden: 64, ..quadruped }, &[]);
    let e = refused(&dir, &dir.join("narrow.safetensors"));
    assert!(e.contains("learner.hidden") && e.contains("256"), "{e}");

    // Trained in another version of the world.
    checkpoint(&dir.join("old-world.safetensors"), &quadruped, &[("streamrl.world", "quadruped-reach/0")]);
    let e = refused(&dir, &dir.join("old-world.safetensors"));
    assert!(
        e.contains("quadruped-reach/0")
            && e.contains(&sim_proc::tasks::world_version(common::config::TaskName::QuadrupedReach)),
        "{e}"
    );

    let _ = std::fs::remove_dir_all(&dir);
}
