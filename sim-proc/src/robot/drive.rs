//! PD position drives, as PhysX articulation drives in `force` mode (docs/tasks/common.md):
//! τ = K·(q_target − q) − D·q̇, clamped to ±force_limit (a force along the axis for prismatic joints).
//!
//! rapier's joint motor solves the same spring–damper implicitly inside its constraint solver. Its
//! default [`MotorModel::AccelerationBased`] scales the gains by each joint's effective mass, which
//! makes K = 80 collapse a quadruped (docs/tasks/common.md, "Actions and drives"); [`MotorModel::ForceBased`] takes K
//! and D in N·m/rad and N·m·s/rad, as PhysX does.

use rapier3d::prelude::*;

use super::{JointHandle, Robot};
use crate::world::World;

/// Gains of one joint's drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PdGains {
    /// Stiffness K, N·m/rad.
    pub stiffness: f32,
    /// Damping D, N·m·s/rad.
    pub damping: f32,
    /// Torque limit, N·m.
    pub force_limit: f32,
}

impl PdGains {
    /// The same gains scaled by `factor` (a weakened or strengthened motor).
    pub fn scaled(self, factor: f32) -> Self {
        Self {
            stiffness: self.stiffness * factor,
            damping: self.damping * factor,
            force_limit: self.force_limit * factor,
        }
    }
}

impl Robot {
    pub(super) fn init_drives(&self, world: &mut World) {
        for j in self.actuated() {
            let axis = j.kind.axis();
            with_joint_data(world, j.handle, |d| {
                d.set_motor_model(axis, MotorModel::ForceBased);
            });
        }
    }

    /// Drive each actuated joint toward `targets[i]` with `gains[i]` (action order). Targets are held
    /// until the next call. Prismatic joints take metres, N/m, N·s/m and N.
    pub fn set_drive_targets(&self, world: &mut World, targets: &[f32], gains: &[PdGains]) {
        for ((j, &t), g) in self.actuated().zip(targets).zip(gains) {
            let axis = j.kind.axis();
            with_joint_data(world, j.handle, |d| {
                d.set_motor_position(axis, t, g.stiffness, g.damping);
                d.set_motor_max_force(axis, g.force_limit);
            });
        }
    }
}

fn with_joint_data(world: &mut World, handle: JointHandle, f: impl FnOnce(&mut GenericJoint)) {
    match handle {
        JointHandle::Impulse(h) => {
            if let Some(j) = world.state.impulse_joints.get_mut(h, false) {
                f(&mut j.data);
            }
        }
        JointHandle::Multibody(h) => {
            if let Some((mb, id)) = world.state.multibody_joints.get_mut(h)
                && let Some(link) = mb.link_mut(id)
            {
                f(&mut link.joint.data);
            }
        }
    }
}
