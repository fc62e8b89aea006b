//! Building a [`Robot`] from a URDF with rapier3d-urdf (urdf-rs underneath).

use std::path::{Path, PathBuf};

use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot, urdf_rs};

use super::{Joint, JointHandle, JointKind, JointModel, Link, Robot};
use crate::error::SimError;
use crate::world::{PhysicsState, ROBOT_GROUP, SCENE_GROUP, World};

/// A robot description and how a task wants it in the world.
#[derive(Clone, Debug)]
pub struct RobotSpec<'a> {
    /// URDF text.
    pub urdf: &'a str,
    /// Where the text came from: named in errors, and the directory meshes are looked up in.
    pub source: &'a Path,
    /// Actuated joints, in action (and observation) order.
    pub actuated: &'a [&'a str],
    /// Reduced or maximal coordinates.
    pub joint_model: JointModel,
    /// Pose of the root link when inserted.
    pub root_pose: Pose,
    /// Weld the root link to the world (arms) instead of leaving it free (legged robots).
    pub fixed_root: bool,
    /// Friction of every collider not listed in `friction_by_collider` (ManiSkill default 0.3).
    pub default_friction: f32,
    /// Friction by `<collision name="…">`, e.g. ANYmal's feet at 2.0 (docs/tasks/quadruped-reach.md).
    pub friction_by_collider: &'a [(&'a str, f32)],
}

/// Read a URDF file into memory (for [`RobotSpec::urdf`]).
pub fn read_urdf(path: &Path) -> Result<String, SimError> {
    std::fs::read_to_string(path).map_err(|source| SimError::Io { path: path.to_path_buf(), source })
}

fn robot_err(path: &Path, element: String, message: impl Into<String>) -> SimError {
    SimError::Robot { path: path.to_path_buf(), element, message: message.into() }
}

impl Robot {
    /// Parse `spec.urdf` and insert the robot into `world`.
    ///
    /// Every link becomes a dynamic body with gravity scale 0 (the task decides which weights apply,
    /// see [`crate::world::PointWeight`]) that never sleeps; every `<collision>` becomes a collider of
    /// density 0 (the URDF `<inertial>` gives the mass), in the robot collision group (no
    /// self-collisions), with restitution 0 and the task's friction (docs/tasks/common.md).
    pub fn insert(world: &mut World, spec: &RobotSpec) -> Result<Robot, SimError> {
        let path = spec.source;
        let urdf = urdf_rs::read_from_string(spec.urdf).map_err(|e| SimError::Urdf {
            path: path.to_path_buf(),
            message: match locate_urdf_error(spec.urdf) {
                Some((element, inner)) => format!("{element}: {inner}"),
                None => e.to_string(),
            },
        })?;
        check_urdf(path, &urdf, spec)?;

        let options = UrdfLoaderOptions {
            collider_blueprint: ColliderBuilder::default()
                .density(0.0)
                .restitution(0.0)
                .friction(spec.default_friction)
                .collision_groups(InteractionGroups::new(ROBOT_GROUP, SCENE_GROUP, InteractionTestMode::And)),
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false).gravity_scale(0.0),
            make_roots_fixed: spec.fixed_root,
            shift: spec.root_pose,
            // Keep one rapier body per URDF link so link names map one to one.
            squeeze_empty_fixed_links: false,
            ..Default::default()
        };
        let mesh_dir: PathBuf = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let loaded = UrdfRobot::from_robot(&urdf, options, &mesh_dir);
        let urdf_joints = loaded.joints.clone();
        let PhysicsState { bodies, colliders, impulse_joints, multibody_joints, .. } = &mut world.state;

        let (link_handles, joint_handles): (Vec<_>, Vec<JointHandle>) = match spec.joint_model {
            JointModel::Impulse => {
                let h = loaded.insert_using_impulse_joints(bodies, colliders, impulse_joints);
                let joints = h.joints.iter().map(|j| JointHandle::Impulse(j.joint)).collect();
                (h.links, joints)
            }
            JointModel::Multibody => {
                let h = loaded.insert_using_multibody_joints(
                    bodies,
                    colliders,
                    multibody_joints,
                    UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
                );
                let mut joints = Vec::new();
                for (j, uj) in h.joints.iter().zip(&urdf_joints) {
                    let name = &urdf.joints[uj.urdf_joint_index].name;
                    let handle = j.joint.ok_or_else(|| {
                        robot_err(path, format!("joint \"{name}\""), "could not be added as a multibody joint (loop?)")
                    })?;
                    joints.push(JointHandle::Multibody(handle));
                }
                (h.links, joints)
            }
        };

        let links: Vec<Link> = link_handles
            .iter()
            .enumerate()
            .map(|(i, lh)| {
                let ul = &urdf.links[i];
                let names = ul.collision.iter().map(|c| c.name.clone().unwrap_or_default());
                Link {
                    name: ul.name.clone(),
                    body: lh.body,
                    colliders: names.zip(lh.colliders.iter().map(|c| c.handle)).collect(),
                }
            })
            .collect();

        let mut joints = Vec::with_capacity(urdf_joints.len());
        for (uj, handle) in urdf_joints.iter().zip(joint_handles) {
            let src = &urdf.joints[uj.urdf_joint_index];
            let kind = match src.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(robot_err(
                        path,
                        format!("joint \"{}\"", src.name),
                        format!("type {other:?} is not supported (expected revolute, continuous, prismatic or fixed)"),
                    ));
                }
            };
            joints.push(Joint {
                name: src.name.clone(),
                kind,
                parent: links[uj.link1].body,
                child: links[uj.link2].body,
                frame1: uj.joint.local_frame1,
                frame2: uj.joint.local_frame2,
                limits: uj.joint.limits(kind.axis()).map(|l| [l.min, l.max]),
                handle,
            });
        }
        // Place parents before children, so forward kinematics can walk the list once.
        let root_bodies: Vec<RigidBodyHandle> =
            links.iter().map(|l| l.body).filter(|b| !joints.iter().any(|j| j.child == *b)).collect();
        let mut ordered = Vec::with_capacity(joints.len());
        let mut placed = root_bodies.clone();
        while ordered.len() < joints.len() {
            let before = ordered.len();
            for (i, j) in joints.iter().enumerate() {
                if !ordered.contains(&i) && placed.contains(&j.parent) {
                    ordered.push(i);
                    placed.push(j.child);
                }
            }
            if ordered.len() == before {
                return Err(robot_err(path, "robot".into(), "joints do not form a tree rooted at one link"));
            }
        }
        let joints: Vec<Joint> = ordered.into_iter().map(|i| joints[i].clone()).collect();
        if root_bodies.len() != 1 {
            return Err(robot_err(
                path,
                "robot".into(),
                format!("expected one root link, found {}", root_bodies.len()),
            ));
        }
        let root = links.iter().position(|l| l.body == root_bodies[0]).unwrap_or(0);

        let mut actuated = Vec::with_capacity(spec.actuated.len());
        for name in spec.actuated {
            let i = joints
                .iter()
                .position(|j| j.name == *name)
                .ok_or_else(|| robot_err(path, format!("joint \"{name}\""), "missing (the task actuates it)"))?;
            if joints[i].kind == JointKind::Fixed {
                return Err(robot_err(
                    path,
                    format!("joint \"{name}\""),
                    "expected a revolute or prismatic joint (it is actuated)",
                ));
            }
            actuated.push(i);
        }

        for link in &links {
            for (name, handle) in &link.colliders {
                let f =
                    spec.friction_by_collider.iter().find(|(n, _)| n == name).map_or(spec.default_friction, |x| x.1);
                world.friction.set_material(&mut world.state.colliders, *handle, f);
            }
        }

        let robot = Robot { links, joints, actuated, model: spec.joint_model, root, source: path.to_path_buf() };
        robot.init_drives(world);
        Ok(robot)
    }
}

/// Check what rapier3d-urdf would silently accept but the task cannot use: named colliders the
/// friction table refers to must exist, and a link's collider names must be unique.
fn check_urdf(path: &Path, urdf: &urdf_rs::Robot, spec: &RobotSpec) -> Result<(), SimError> {
    for (name, _) in spec.friction_by_collider {
        if !urdf.links.iter().any(|l| l.collision.iter().any(|c| c.name.as_deref() == Some(name))) {
            return Err(robot_err(path, format!("collision \"{name}\""), "missing (the task gives it a material)"));
        }
    }
    for link in &urdf.links {
        if link.collision.iter().any(|c| matches!(c.geometry, urdf_rs::Geometry::Mesh { .. })) {
            return Err(robot_err(
                path,
                format!("link \"{}\"", link.name),
                "mesh collision geometry is not supported yet (expected box, cylinder, capsule or sphere)",
            ));
        }
    }
    Ok(())
}

/// urdf-rs reports what failed but not where. Parse each top-level `<link>` and `<joint>` alone to
/// find the first one that fails, and name it (e.g. `link "base": invalid float literal`).
fn locate_urdf_error(text: &str) -> Option<(String, String)> {
    for tag in ["link", "joint"] {
        let open = format!("<{tag}");
        let close = format!("</{tag}>");
        let mut rest = text;
        while let Some(start) = rest.find(&open) {
            let after = &rest[start..];
            // `<linkx` is another tag; only `<link ` / `<link>` / `<link\n` start a link.
            if !after[open.len()..].starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/') {
                rest = &after[open.len()..];
                continue;
            }
            let head_end = after.find('>')?;
            let end = if after[..head_end].ends_with('/') { head_end + 1 } else { after.find(&close)? + close.len() };
            let element = &after[..end];
            let wrapped = format!("<robot name=\"probe\">{element}</robot>");
            if let Err(e) = urdf_rs::read_from_string(&wrapped) {
                let name = element.split("name=\"").nth(1).and_then(|n| n.split('"').next()).unwrap_or("?");
                return Some((format!("{tag} \"{name}\""), e.to_string()));
            }
            rest = &after[end..];
        }
    }
    None
}
