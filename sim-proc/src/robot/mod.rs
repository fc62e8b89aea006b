//! Robots loaded from URDF: their bodies, colliders and joints in a [`World`], joint-space state,
//! placement (forward kinematics), and PD position drives.

mod drive;
mod urdf;

pub use drive::PdGains;
pub use urdf::{RobotSpec, read_urdf};

use std::path::PathBuf;

use rapier3d::prelude::*;

use crate::world::World;

/// How joints are simulated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JointModel {
    /// Maximal coordinates: every link is a free body held to its parent by an impulse constraint.
    /// Fast; joints can drift slightly under load.
    #[default]
    Impulse,
    /// Reduced coordinates (rapier's Featherstone-style multibody): exact joints, several times slower.
    Multibody,
}

/// A URDF link in the world.
#[derive(Clone, Debug)]
pub struct Link {
    /// URDF link name.
    pub name: String,
    /// Its rigid body.
    pub body: RigidBodyHandle,
    /// Its colliders, with their `<collision name>` ("" when unnamed), in URDF order.
    pub colliders: Vec<(String, ColliderHandle)>,
}

/// Joint types the robots here use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// One rotational degree of freedom about the joint frame's x axis.
    Revolute,
    /// Welded.
    Fixed,
}

/// A joint handle in whichever joint set the robot uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointHandle {
    /// In the impulse-joint set.
    Impulse(ImpulseJointHandle),
    /// In the multibody-joint set.
    Multibody(MultibodyJointHandle),
}

/// A URDF joint in the world.
#[derive(Clone, Debug)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute or fixed.
    pub kind: JointKind,
    /// Parent link's body.
    pub parent: RigidBodyHandle,
    /// Child link's body.
    pub child: RigidBodyHandle,
    /// Joint frame in the parent body's frame; its x axis is the joint axis.
    pub frame1: Pose,
    /// Joint frame in the child body's frame.
    pub frame2: Pose,
    /// Position limits [lower, upper], rad.
    pub limits: Option<[f32; 2]>,
    /// Where rapier keeps it.
    pub handle: JointHandle,
}

/// A robot in a world: plain handles and frames, so it is `Clone` and valid for any snapshot of the
/// world it was inserted in.
#[derive(Clone, Debug)]
pub struct Robot {
    links: Vec<Link>,
    /// All joints, parents before children.
    joints: Vec<Joint>,
    /// Indices into `joints` of the actuated joints, in action order.
    actuated: Vec<usize>,
    model: JointModel,
    root: usize,
    source: PathBuf,
}

impl Robot {
    /// All links, in URDF order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// The link called `name`.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The root link (the floating base of a legged robot).
    pub fn root(&self) -> &Link {
        &self.links[self.root]
    }

    /// The collider called `name` (a `<collision name>`), on whichever link.
    pub fn collider(&self, name: &str) -> Option<ColliderHandle> {
        self.links.iter().flat_map(|l| &l.colliders).find(|(n, _)| n == name).map(|(_, h)| *h)
    }

    /// The URDF this robot came from.
    pub fn source(&self) -> &std::path::Path {
        &self.source
    }

    /// The actuated joints, in action order.
    pub fn actuated(&self) -> impl ExactSizeIterator<Item = &Joint> {
        self.actuated.iter().map(|&i| &self.joints[i])
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.actuated.len()
    }

    /// The joint model in use.
    pub fn joint_model(&self) -> JointModel {
        self.model
    }

    /// Actuated joint positions, rad, into `out` (length [`Self::dof`]).
    pub fn joint_positions(&self, world: &World, out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.actuated) {
            *o = self.joint_position(world, &self.joints[i]);
        }
    }

    /// Actuated joint velocities, rad/s, into `out` (length [`Self::dof`]).
    pub fn joint_velocities(&self, world: &World, out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.actuated) {
            *o = self.joint_velocity(world, &self.joints[i]);
        }
    }

    fn joint_position(&self, world: &World, j: &Joint) -> f32 {
        match j.handle {
            JointHandle::Multibody(h) => {
                let (mb, id) = world.state.multibody_joints.get(h).expect("robot joint in its world");
                mb.link(id).expect("multibody link").joint().coords()[3]
            }
            JointHandle::Impulse(_) => {
                let b = &world.state.bodies;
                let r1 = *b[j.parent].rotation() * j.frame1.rotation;
                let r2 = *b[j.child].rotation() * j.frame2.rotation;
                let mut rel = r1.inverse() * r2;
                // Same rotation, canonical sign, so the angle is continuous in (-π, π].
                if rel.w < 0.0 {
                    rel = -rel;
                }
                2.0 * rel.x.atan2(rel.w)
            }
        }
    }

    fn joint_velocity(&self, world: &World, j: &Joint) -> f32 {
        match j.handle {
            JointHandle::Multibody(h) => {
                let (mb, id) = world.state.multibody_joints.get(h).expect("robot joint in its world");
                mb.joint_velocity(mb.link(id).expect("multibody link"))[0]
            }
            JointHandle::Impulse(_) => {
                let b = &world.state.bodies;
                let axis = *b[j.parent].rotation() * (j.frame1.rotation * Vector::X);
                (b[j.child].angvel() - b[j.parent].angvel()).dot(axis)
            }
        }
    }

    /// Put the robot at rest in configuration `q` (actuated joints, action order) with its root at
    /// `root_pose`: every body is placed by forward kinematics, all velocities are zero. Used to build
    /// reset states; joint motors are left as they are.
    pub fn place(&self, world: &mut World, root_pose: Pose, q: &[f32]) {
        let mut angle = vec![0.0f32; self.joints.len()];
        for (&i, &qi) in self.actuated.iter().zip(q) {
            angle[i] = qi;
        }
        let bodies = &mut world.state.bodies;
        let root = self.links[self.root].body;
        bodies[root].set_position(root_pose, false);
        for (j, &a) in self.joints.iter().zip(&angle) {
            let parent = *bodies[j.parent].position();
            let joint = match j.kind {
                JointKind::Revolute => Pose::from_rotation(Rotation::from_axis_angle(Vector::X, a)),
                JointKind::Fixed => Pose::IDENTITY,
            };
            bodies[j.child].set_position(parent * j.frame1 * joint * j.frame2.inverse(), false);
        }
        for l in &self.links {
            let b = &mut bodies[l.body];
            b.set_linvel(Vector::ZERO, false);
            b.set_angvel(Vector::ZERO, false);
        }
        if self.model == JointModel::Multibody {
            self.place_multibody(world, &angle);
        }
    }

    fn place_multibody(&self, world: &mut World, angle: &[f32]) {
        let mut root_handle = None;
        for (j, &a) in self.joints.iter().zip(angle) {
            let JointHandle::Multibody(h) = j.handle else { continue };
            root_handle = Some(h);
            if j.kind == JointKind::Revolute {
                let (mb, id) = world.state.multibody_joints.get_mut(h).expect("robot joint in its world");
                let link = mb.link_mut(id).expect("multibody link");
                let now = link.joint.coords()[3];
                link.joint.apply_displacement(&[a - now]);
            }
        }
        if let Some(h) = root_handle {
            let (mb, _) = world.state.multibody_joints.get_mut(h).expect("robot joint in its world");
            mb.generalized_velocity_mut().fill(0.0);
            // `true`: take the free root's pose from the root body just placed (crates.md §3.1).
            mb.forward_kinematics(&world.state.bodies, true);
            mb.update_rigid_bodies(&mut world.state.bodies, true);
        }
    }
}
