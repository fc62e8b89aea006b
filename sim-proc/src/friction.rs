//! Friction as PhysX combines it, without ever handing the solver a negative coefficient.
//!
//! ManiSkill never sets a combine rule, so PhysX averages the two materials' coefficients (spec
//! docs/tasks/common.md). rapier's default rule ([`CoefficientCombineRule::Average`]) is the same average, so
//! for non-negative materials rapier is left to do it. The paper's slippery floor sets the ground
//! material to −1.8 (docs/tasks/scenarios.md): the foot–ground pair then averages to
//! (2.0 − 1.8)/2 = 0.1, but the base–ground pair would average to −0.75, which rapier's solver must
//! not see. A collider whose material coefficient is negative is therefore given friction 0 in
//! rapier and marked for [`PhysicsHooks::modify_solver_contacts`], where [`FrictionCombine`] writes
//! max(0, (μ₁ + μ₂)/2) into every manifold it takes part in.
//!
//! [`CoefficientCombineRule::Average`]: rapier3d::prelude::CoefficientCombineRule::Average

use rapier3d::prelude::*;

/// The PhysX-material friction coefficients that rapier's colliders cannot carry (negative ones), and
/// the contact hook that applies them. Plain data: cloned with the world, applied on every step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrictionCombine {
    /// (collider, PhysX material coefficient) for colliders whose coefficient is negative.
    negative: Vec<(ColliderHandle, f32)>,
}

impl FrictionCombine {
    /// The pair coefficient for two material coefficients: their average (PhysX's default rule),
    /// clamped at 0 so a negative value never reaches the solver.
    pub fn combine(a: f32, b: f32) -> f32 {
        ((a + b) / 2.0).max(0.0)
    }

    /// Give collider `handle` the PhysX material coefficient `coefficient` (static = dynamic).
    /// Non-negative values go straight into rapier; negative ones are kept here and applied through
    /// the contact hook (the collider itself then holds 0).
    pub fn set_material(&mut self, colliders: &mut ColliderSet, handle: ColliderHandle, coefficient: f32) {
        self.negative.retain(|(h, _)| *h != handle);
        let Some(collider) = colliders.get_mut(handle) else { return };
        if coefficient < 0.0 {
            self.negative.push((handle, coefficient));
            collider.set_friction(0.0);
            collider.set_active_hooks(collider.active_hooks() | ActiveHooks::MODIFY_SOLVER_CONTACTS);
        } else {
            collider.set_friction(coefficient);
            collider.set_active_hooks(collider.active_hooks() - ActiveHooks::MODIFY_SOLVER_CONTACTS);
        }
        collider.set_friction_combine_rule(CoefficientCombineRule::Average);
    }

    /// The PhysX material coefficient of a collider (what [`Self::set_material`] was given).
    pub fn material(&self, colliders: &ColliderSet, handle: ColliderHandle) -> f32 {
        self.negative
            .iter()
            .find(|(h, _)| *h == handle)
            .map(|(_, c)| *c)
            .unwrap_or_else(|| colliders.get(handle).map_or(0.0, |c| c.friction()))
    }

    /// The coefficient the solver uses for contacts between two colliders.
    pub fn pair(&self, colliders: &ColliderSet, a: ColliderHandle, b: ColliderHandle) -> f32 {
        Self::combine(self.material(colliders, a), self.material(colliders, b))
    }
}

impl PhysicsHooks for FrictionCombine {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let friction = self.pair(context.colliders, context.collider1, context.collider2);
        if let Some(rigid) = context.rigid_mut() {
            *rigid.friction = friction;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn physx_average_clamped_at_zero() {
        assert_eq!(FrictionCombine::combine(2.0, 0.3), 1.15);
        assert!((FrictionCombine::combine(2.0, -1.8) - 0.1).abs() < 1e-6);
        assert_eq!(FrictionCombine::combine(0.3, -1.8), 0.0);
        let mut colliders = ColliderSet::new();
        let a = colliders.insert(ColliderBuilder::ball(0.1).friction(2.0));
        let b = colliders.insert(ColliderBuilder::ball(0.1));
        let mut f = FrictionCombine::default();
        f.set_material(&mut colliders, b, -1.8);
        assert_eq!(colliders[b].friction(), 0.0, "rapier never holds the negative value");
        assert!(colliders[b].active_hooks().contains(ActiveHooks::MODIFY_SOLVER_CONTACTS));
        assert_eq!(f.material(&colliders, b), -1.8);
        assert!((f.pair(&colliders, a, b) - 0.1).abs() < 1e-6);
        f.set_material(&mut colliders, b, 0.3);
        assert_eq!((colliders[b].friction(), f.material(&colliders, b)), (0.3, 0.3));
        assert!(!colliders[b].active_hooks().contains(ActiveHooks::MODIFY_SOLVER_CONTACTS));
    }
}
