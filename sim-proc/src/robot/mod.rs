//! Robots loaded from URDF: their bodies, colliders and joints in a [`World`], joint-space state,
//! placement (forward kinematics), and PD position drives.

mod drive;
mod urdf;

pub use drive::PdGains;
pub use urdf::{RobotSpec, read_urdf};

use std::path::PathBuf;

use rapier3d::prelude::*;

use crate::error::SimError;
use crate::world::{ROBOT_GROUP, SCENE_GROUP, World};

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
    /// One translational degree of freedom along the joint frame's x axis (the Panda's fingers).
    Prismatic,
    /// Welded.
    Fixed,
}

impl JointKind {
    /// The rapier joint axis of the free degree of freedom (its motor and limit live there).
    pub fn axis(self) -> JointAxis {
        match self {
            JointKind::Prismatic => JointAxis::LinX,
            JointKind::Revolute | JointKind::Fixed => JointAxis::AngX,
        }
    }

    /// The joint's own motion for coordinate `q` (rad or m), as a pose of the child's joint frame in the
    /// parent's joint frame.
    pub fn motion(self, q: f32) -> Pose {
        match self {
            JointKind::Revolute => Pose::from_rotation(Rotation::from_axis_angle(Vector::X, q)),
            JointKind::Prismatic => Pose::from_translation(Vector::X * q),
            JointKind::Fixed => Pose::IDENTITY,
        }
    }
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
    /// Position limits [lower, upper], rad (m for prismatic joints).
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

    /// All joints (fixed ones included), parents before children.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The joint called `name`.
    pub fn joint(&self, name: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.name == name)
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

    /// Actuated joint positions, rad (m for prismatic joints), into `out` (length [`Self::dof`]).
    pub fn joint_positions(&self, world: &World, out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.actuated) {
            *o = self.joint_position(world, &self.joints[i]);
        }
    }

    /// Actuated joint velocities, rad/s (m/s for prismatic joints), into `out` (length [`Self::dof`]).
    pub fn joint_velocities(&self, world: &World, out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.actuated) {
            *o = self.joint_velocity(world, &self.joints[i]);
        }
    }

    fn joint_position(&self, world: &World, j: &Joint) -> f32 {
        match j.handle {
            JointHandle::Multibody(h) => {
                let (mb, id) = world.state.multibody_joints.get(h).expect("robot joint in its world");
                // SpatialVector coordinates: [lin x, y, z, ang x, y, z]; the free axis is LinX or AngX.
                let coordinate = if j.kind == JointKind::Prismatic { 0 } else { 3 };
                mb.link(id).expect("multibody link").joint().coords()[coordinate]
            }
            JointHandle::Impulse(_) if j.kind == JointKind::Prismatic => {
                // The child's joint-frame origin relative to the parent's, along the parent's axis.
                let b = &world.state.bodies;
                let f1 = b[j.parent].position() * j.frame1;
                let f2 = b[j.child].position() * j.frame2;
                (f2.translation - f1.translation).dot(f1.rotation * Vector::X)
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
                2.0 * libm::atan2f(rel.x, rel.w)
            }
        }
    }

    fn joint_velocity(&self, world: &World, j: &Joint) -> f32 {
        match j.handle {
            JointHandle::Multibody(h) => {
                let (mb, id) = world.state.multibody_joints.get(h).expect("robot joint in its world");
                mb.joint_velocity(mb.link(id).expect("multibody link"))[0]
            }
            JointHandle::Impulse(_) if j.kind == JointKind::Prismatic => {
                // The child's velocity at its joint-frame origin relative to the parent body's material
                // point there, along the parent's axis.
                let b = &world.state.bodies;
                let (parent, child) = (&b[j.parent], &b[j.child]);
                let f1 = parent.position() * j.frame1;
                let p2 = (child.position() * j.frame2).translation;
                (child.velocity_at_point(p2) - parent.velocity_at_point(p2)).dot(f1.rotation * Vector::X)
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
            bodies[j.child].set_position(parent * j.frame1 * j.kind.motion(a) * j.frame2.inverse(), false);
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

    /// Give a robot just [`Self::place`]d the velocities of a moving one: the root frame origin's linear
    /// and the root's angular velocity (world), and joint velocities `qd` (action order). Each child gets
    /// its parent's rigid motion plus its joint's own; a multibody also gets the matching generalized
    /// velocities (free root: COM linear and angular velocity; then one rate per joint).
    pub fn set_velocities(&self, world: &mut World, root_linvel: Vector, root_angvel: Vector, qd: &[f32]) {
        let mut rate = vec![0.0f32; self.joints.len()];
        for (&i, &v) in self.actuated.iter().zip(qd) {
            rate[i] = v;
        }
        let bodies = &mut world.state.bodies;
        let root = &mut bodies[self.links[self.root].body];
        let origin = root.translation();
        let com = root.center_of_mass();
        root.set_angvel(root_angvel, false);
        root.set_linvel(root_linvel + root_angvel.cross(com - origin), false);
        for (j, &r) in self.joints.iter().zip(&rate) {
            let parent = &bodies[j.parent];
            let frame = parent.position() * j.frame1;
            let axis = frame.rotation * Vector::X;
            let child_com = bodies[j.child].center_of_mass();
            let mut v = parent.velocity_at_point(child_com);
            let mut w = parent.angvel();
            match j.kind {
                JointKind::Revolute => {
                    w += axis * r;
                    v += (axis * r).cross(child_com - frame.translation);
                }
                JointKind::Prismatic => v += axis * r,
                JointKind::Fixed => {}
            }
            let child = &mut bodies[j.child];
            child.set_linvel(v, false);
            child.set_angvel(w, false);
        }
        if self.model == JointModel::Multibody {
            let root = &world.state.bodies[self.links[self.root].body];
            let (v, w) = (root.linvel(), root.angvel());
            for (j, &r) in self.joints.iter().zip(&rate) {
                let JointHandle::Multibody(h) = j.handle else { continue };
                let Some((mb, id)) = world.state.multibody_joints.get_mut(h) else { continue };
                let dof = mb.link(id).expect("multibody link").assembly_id();
                let mut gv = mb.generalized_velocity_mut();
                if gv.len() >= 6 {
                    for k in 0..3 {
                        gv[k] = v[k];
                        gv[3 + k] = w[k];
                    }
                }
                if j.kind != JointKind::Fixed && dof < gv.len() {
                    gv[dof] = r;
                }
            }
        }
    }

    /// Forward kinematics without a world: the pose of every link (in [`Self::links`] order) with the root
    /// at `root_pose` and the actuated joints at `q` (action order; other joints at 0). This is where
    /// [`Self::place`] puts the bodies.
    pub fn link_poses(&self, root_pose: Pose, q: &[f32]) -> Vec<Pose> {
        let mut coordinate = vec![0.0f32; self.joints.len()];
        for (&i, &qi) in self.actuated.iter().zip(q) {
            coordinate[i] = qi;
        }
        let mut by_body: Vec<(RigidBodyHandle, Pose)> = vec![(self.links[self.root].body, root_pose)];
        for (j, &c) in self.joints.iter().zip(&coordinate) {
            let parent = by_body.iter().find(|(b, _)| *b == j.parent).map(|(_, p)| *p).expect("parents come first");
            by_body.push((j.child, parent * j.frame1 * j.kind.motion(c) * j.frame2.inverse()));
        }
        self.links.iter().map(|l| by_body.iter().find(|(b, _)| *b == l.body).map_or(root_pose, |(_, p)| *p)).collect()
    }

    /// Let the robot's links collide with each other, except links joined by a joint (rapier3d-urdf
    /// disables contacts across every joint, as PhysX does within an articulation) and the `disabled`
    /// pairs of link names (e.g. an SRDF's `disable_collisions`). Every link with colliders gets a
    /// collision-group bit of its own above [`SCENE_GROUP`], and each filter
    /// leaves out its disabled partners' bits, so the filtering costs nothing per step. Links still collide
    /// with the scene. At most 30 links may carry colliders.
    pub fn enable_self_collisions(&self, world: &mut World, disabled: &[(&str, &str)]) -> Result<(), SimError> {
        let path = self.source.as_path();
        let bad = |element: String, message: String| SimError::Robot { path: path.to_path_buf(), element, message };
        for (a, b) in disabled {
            for name in [a, b] {
                if self.link(name).is_none() {
                    return Err(bad(
                        format!("link \"{name}\""),
                        "missing (a disabled self-collision pair names it)".into(),
                    ));
                }
            }
        }
        let colliding: Vec<&Link> = self.links.iter().filter(|l| !l.colliders.is_empty()).collect();
        const FIRST_BIT: u32 = 2;
        if colliding.len() > (32 - FIRST_BIT) as usize {
            return Err(bad(
                "robot".into(),
                format!("{} links carry colliders; self-collision filtering has bits for 30", colliding.len()),
            ));
        }
        let bit = |name: &str| {
            colliding
                .iter()
                .position(|l| l.name == name)
                .map_or(Group::NONE, |i| Group::from_bits_retain(1 << (FIRST_BIT + i as u32)))
        };
        let all_links = colliding.iter().fold(Group::NONE, |g, l| g | bit(&l.name));
        for link in &colliding {
            let mut partners = all_links - bit(&link.name);
            for (a, b) in disabled {
                if *a == link.name {
                    partners -= bit(b);
                } else if *b == link.name {
                    partners -= bit(a);
                }
            }
            let groups =
                InteractionGroups::new(ROBOT_GROUP | bit(&link.name), SCENE_GROUP | partners, InteractionTestMode::And);
            for (_, handle) in &link.colliders {
                world.state.colliders[*handle].set_collision_groups(groups);
            }
        }
        if let Some(JointHandle::Multibody(h)) = self.joints.first().map(|j| j.handle)
            && let Some((mb, _)) = world.state.multibody_joints.get_mut(h)
        {
            mb.set_self_contacts_enabled(true);
        }
        Ok(())
    }

    fn place_multibody(&self, world: &mut World, angle: &[f32]) {
        let mut root_handle = None;
        for (j, &a) in self.joints.iter().zip(angle) {
            let JointHandle::Multibody(h) = j.handle else { continue };
            root_handle = Some(h);
            if j.kind != JointKind::Fixed {
                let (mb, id) = world.state.multibody_joints.get_mut(h).expect("robot joint in its world");
                let link = mb.link_mut(id).expect("multibody link");
                let now = link.joint.coords()[if j.kind == JointKind::Prismatic { 0 } else { 3 }];
                link.joint.apply_displacement(&[a - now]);
            }
        }
        if let Some(h) = root_handle {
            let (mb, _) = world.state.multibody_joints.get_mut(h).expect("robot joint in its world");
            mb.generalized_velocity_mut().fill(0.0);
            // `true`: take the free root's pose from the root body just placed (docs/tasks/common.md).
            mb.forward_kinematics(&world.state.bodies, true);
            mb.update_rigid_bodies(&mut world.state.bodies, true);
        }
    }
}
