//! A rapier world as ManiSkill's scenes are set up: z-up, a ground plane at z = 0, 100 Hz physics
//! (docs/tasks/common.md), no sleeping, per-link gravity, PhysX-style friction.
//!
//! All evolving state lives in [`PhysicsState`], a plain `Clone` struct of rapier's sets, so a world can
//! be snapshotted and restored bit-exactly (resets restore the state taken after the scene was built;
//! a later checkpoint/resume serialises the same struct).

use rapier3d::prelude::*;

use crate::friction::FrictionCombine;

/// Standard gravity, pointing down the world z axis (URDF and ManiSkill are z-up; rapier's default is −y).
pub const GRAVITY: Vector = Vector::new(0.0, 0.0, -9.81);

/// Collision group of robot colliders. By default robots collide with the environment only, as ManiSkill
/// loads ANYmal (docs/tasks/quadruped-reach.md); [`crate::robot::Robot::enable_self_collisions`] gives the arms'
/// links bits of their own above [`SCENE_GROUP`] for their self-collision filters (docs/tasks/push-cube.md;
/// docs/tasks/transport-box.md).
pub const ROBOT_GROUP: Group = Group::GROUP_1;
/// Collision group of the ground and other scene objects.
pub const SCENE_GROUP: Group = Group::GROUP_2;

/// Everything in a world that changes while it runs. Cloning it is a complete snapshot; serde writes
/// it for resume checkpoints (rapier's `serde-serialize`, floats as exact bits).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct PhysicsState {
    /// Active-body bookkeeping.
    pub islands: IslandManager,
    /// Broad phase.
    pub broad_phase: BroadPhaseBvh,
    /// Contact pairs and manifolds (with warm-start impulses).
    pub narrow_phase: NarrowPhase,
    /// Rigid bodies.
    pub bodies: RigidBodySet,
    /// Colliders.
    pub colliders: ColliderSet,
    /// Joints in maximal coordinates.
    pub impulse_joints: ImpulseJointSet,
    /// Joints in reduced coordinates.
    pub multibody_joints: MultibodyJointSet,
    /// Unused by these tasks, but part of rapier's step.
    pub soft_bodies: SoftBodySet,
    /// Unused (CCD is off, as in ManiSkill), but part of rapier's step.
    pub ccd_solver: CCDSolver,
}

impl PhysicsState {
    fn new() -> Self {
        Self {
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd_solver: CCDSolver::new(),
        }
    }

    /// Overwrite `self` with `other`, reusing allocations.
    pub fn restore_from(&mut self, other: &PhysicsState) {
        self.islands.clone_from(&other.islands);
        self.broad_phase.clone_from(&other.broad_phase);
        self.narrow_phase.clone_from(&other.narrow_phase);
        self.bodies.clone_from(&other.bodies);
        self.colliders.clone_from(&other.colliders);
        self.impulse_joints.clone_from(&other.impulse_joints);
        self.multibody_joints.clone_from(&other.multibody_joints);
        self.soft_bodies.clone_from(&other.soft_bodies);
        self.ccd_solver.clone_from(&other.ccd_solver);
    }
}

/// A collider of the scene (ground, tables, objects): in [`SCENE_GROUP`], colliding with everything,
/// restitution 0 (ManiSkill's default material, docs/tasks/common.md).
fn scene_collider(builder: ColliderBuilder) -> ColliderBuilder {
    builder.collision_groups(InteractionGroups::new(SCENE_GROUP, Group::ALL, InteractionTestMode::And)).restitution(0.0)
}

/// The weight of a mass that sits at a body-fixed point, applied as a force every physics step.
///
/// ManiSkill's ANYmal has gravity on its `base` link only (6.222 kg at that link's COM), while our
/// composite base body weighs 26.37 kg with another COM (docs/tasks/common.md, "Pitfalls" 1), so robot bodies get
/// gravity scale 0 and their weight is applied where ManiSkill applies it. Payloads use the same path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointWeight {
    /// Body carrying the mass.
    pub body: RigidBodyHandle,
    /// Mass whose weight is applied, kg.
    pub mass: f32,
    /// Where, in the body's frame (the URDF link frame, not the COM frame).
    pub local_point: Vector,
}

/// Physics settings of a world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldSettings {
    /// Physics step, s (ManiSkill: 1/100).
    pub dt: f32,
    /// rapier solver iterations (substeps of its TGS-soft solver) per physics step. PhysX runs the
    /// quadruped with 4 position iterations (docs/tasks/quadruped-reach.md).
    pub solver_iterations: usize,
    /// PGS passes inside each solver iteration (rapier default 1).
    pub internal_pgs_iterations: usize,
    /// Bias-free stabilisation passes inside each solver iteration (rapier default 1).
    pub stabilization_iterations: usize,
    /// Friction of the ground's material (ManiSkill default 0.3).
    pub ground_friction: f32,
    /// Cap on the bias velocity (m/s, rad/s) with which rapier pushes penetrating contacts and violated
    /// joint limits back (its `normalized_max_corrective_velocity`, default 3). PhysX articulations
    /// hold their limits hard; at 3 rad/s a limit overshoot recovers by at most 0.03 rad per 10 ms step
    /// while a drive keeps pushing past it.
    pub max_corrective_velocity: f32,
}

/// rapier's default [`WorldSettings::max_corrective_velocity`].
pub const RAPIER_MAX_CORRECTIVE_VELOCITY: f32 = 3.0;

impl Default for WorldSettings {
    fn default() -> Self {
        Self {
            dt: 0.01,
            solver_iterations: 4,
            internal_pgs_iterations: 1,
            stabilization_iterations: 1,
            ground_friction: 0.3,
            max_corrective_velocity: RAPIER_MAX_CORRECTIVE_VELOCITY,
        }
    }
}

/// A physics world: its state, its fixed settings and rapier's (stateless between steps) pipeline.
pub struct World {
    /// The evolving state.
    pub state: PhysicsState,
    /// Solver settings.
    pub params: IntegrationParameters,
    /// Weights applied as point forces each step.
    pub weights: Vec<PointWeight>,
    /// Materials rapier cannot hold, and the hook that applies them.
    pub friction: FrictionCombine,
    pipeline: PhysicsPipeline,
    ground_body: RigidBodyHandle,
    ground: ColliderHandle,
    diverged: bool,
}

impl World {
    /// An empty world with an infinite ground plane at z = 0 (ManiSkill's `add_plane_collision`).
    pub fn new(settings: &WorldSettings) -> Self {
        let mut state = PhysicsState::new();
        let params = IntegrationParameters {
            dt: settings.dt,
            num_solver_iterations: settings.solver_iterations,
            num_internal_pgs_iterations: settings.internal_pgs_iterations,
            num_internal_stabilization_iterations: settings.stabilization_iterations,
            normalized_max_corrective_velocity: settings.max_corrective_velocity,
            ..Default::default()
        };
        let ground_body = state.bodies.insert(RigidBodyBuilder::fixed());
        let ground = state.colliders.insert_with_parent(
            ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
                .collision_groups(InteractionGroups::new(SCENE_GROUP, Group::ALL, InteractionTestMode::And))
                .restitution(0.0),
            ground_body,
            &mut state.bodies,
        );
        let mut world = Self {
            state,
            params,
            weights: Vec::new(),
            friction: FrictionCombine::default(),
            pipeline: PhysicsPipeline::new(),
            ground_body,
            ground,
            diverged: false,
        };
        world.set_ground_friction(settings.ground_friction);
        world
    }

    /// The ground plane's collider.
    pub fn ground(&self) -> ColliderHandle {
        self.ground
    }

    /// The ground plane's (fixed) body.
    pub fn ground_body(&self) -> RigidBodyHandle {
        self.ground_body
    }

    /// Move the ground plane to height `z` (ManiSkill's `build_ground(altitude=…)`; PushCube's floor is
    /// at −0.9196 below the table top, docs/tasks/push-cube.md). Call before taking the snapshot resets restore.
    pub fn set_ground_altitude(&mut self, z: f32) {
        // rapier moves the plane with its (fixed) body at the next step.
        self.state.bodies[self.ground_body].set_position(Pose::from_translation(Vector::new(0.0, 0.0, z)), false);
    }

    /// Add a fixed box (a table) with half extents `half` at `pose`, in the scene group, restitution 0,
    /// with a PhysX-style material `friction`. Returns its collider.
    pub fn add_fixed_box(&mut self, half: Vector, pose: Pose, friction: f32) -> ColliderHandle {
        let body = self.state.bodies.insert(RigidBodyBuilder::fixed().pose(pose));
        let collider = self.state.colliders.insert_with_parent(
            scene_collider(ColliderBuilder::cuboid(half.x, half.y, half.z)),
            body,
            &mut self.state.bodies,
        );
        self.friction.set_material(&mut self.state.colliders, collider, friction);
        collider
    }

    /// Add a dynamic box (a cube or carton) with half extents `half`, mass from `density` (kg/m³; PhysX
    /// actors default to 1000, docs/tasks/common.md), at `pose`, with normal gravity, never sleeping, in the
    /// scene group, restitution 0 and a PhysX-style material `friction`. Returns its body and collider.
    pub fn add_dynamic_box(
        &mut self,
        half: Vector,
        density: f32,
        pose: Pose,
        friction: f32,
    ) -> (RigidBodyHandle, ColliderHandle) {
        let body = self.state.bodies.insert(RigidBodyBuilder::dynamic().pose(pose).can_sleep(false));
        let collider = self.state.colliders.insert_with_parent(
            scene_collider(ColliderBuilder::cuboid(half.x, half.y, half.z)).density(density),
            body,
            &mut self.state.bodies,
        );
        self.friction.set_material(&mut self.state.colliders, collider, friction);
        (body, collider)
    }

    /// Put a free body at `pose` at rest (zero linear and angular velocity), e.g. an object at a reset.
    pub fn place_body_at_rest(&mut self, body: RigidBodyHandle, pose: Pose) {
        let b = &mut self.state.bodies[body];
        b.set_position(pose, false);
        b.set_linvel(Vector::ZERO, false);
        b.set_angvel(Vector::ZERO, false);
    }

    /// Set the ground material's friction coefficient, PhysX-style (may be negative; see
    /// [`crate::friction`]).
    pub fn set_ground_friction(&mut self, coefficient: f32) {
        self.friction.set_material(&mut self.state.colliders, self.ground, coefficient);
    }

    /// The ground material's friction coefficient as set.
    pub fn ground_friction(&self) -> f32 {
        self.friction.material(&self.state.colliders, self.ground)
    }

    /// The friction coefficient the solver uses between colliders `a` and `b`.
    pub fn pair_friction(&self, a: ColliderHandle, b: ColliderHandle) -> f32 {
        self.friction.pair(&self.state.colliders, a, b)
    }

    /// Advance one physics step (`params.dt`).
    pub fn step(&mut self) {
        self.apply_weights();
        let s = &mut self.state;
        self.pipeline.step(
            GRAVITY,
            &self.params,
            &mut s.islands,
            &mut s.broad_phase,
            &mut s.narrow_phase,
            &mut s.bodies,
            &mut s.colliders,
            &mut s.impulse_joints,
            &mut s.multibody_joints,
            &mut s.soft_bodies,
            &mut s.ccd_solver,
            &self.friction,
            &(),
        );
        // rapier disables a body whose state became non-finite and reports it here; the world is then
        // no longer the physics we simulate, so remember it until the next restore.
        if !self.pipeline.quarantine().is_empty() {
            self.diverged = true;
        }
    }

    fn apply_weights(&mut self) {
        for w in &self.weights {
            if let Some(b) = self.state.bodies.get_mut(w.body) {
                // rapier keeps user forces and torques until reset (two separate resets).
                b.reset_forces(false);
                b.reset_torques(false);
            }
        }
        for w in &self.weights {
            if let Some(b) = self.state.bodies.get_mut(w.body) {
                let point = b.position() * w.local_point;
                b.add_force_at_point(GRAVITY * w.mass, point, false);
            }
        }
    }

    /// Whether rapier quarantined a non-finite body since the last [`Self::restore`].
    pub fn diverged(&self) -> bool {
        self.diverged
    }

    /// A complete copy of the evolving state.
    pub fn snapshot(&self) -> PhysicsState {
        self.state.clone()
    }

    /// The evolving state and the divergence flag (for a resume checkpoint).
    pub fn resume_state(&self) -> (PhysicsState, bool) {
        (self.state.clone(), self.diverged)
    }

    /// Continue from [`Self::resume_state`] of a world built the same way.
    pub fn restore_resume_state(&mut self, state: &PhysicsState, diverged: bool) {
        self.state.restore_from(state);
        self.diverged = diverged;
    }

    /// Return to a snapshot taken from this world (bit-exact: the same steps then give the same bits).
    pub fn restore(&mut self, snapshot: &PhysicsState) {
        self.state.restore_from(snapshot);
        self.diverged = false;
    }

    /// Net contact force on a collider during the last step, N: the solver's contact impulses over
    /// the step divided by the step (PhysX's `get_net_contact_forces`, impulse / dt). Normal impulses
    /// only; rapier keeps friction impulses in a per-manifold tangent basis.
    pub fn net_contact_force(&self, collider: ColliderHandle) -> Vector {
        let mut impulse = Vector::ZERO;
        for pair in self.state.narrow_phase.contact_pairs_with(collider) {
            // `total_impulse` is the impulse on collider2 (the normal points from 1 to 2).
            let on_2 = pair.total_impulse();
            impulse += if pair.collider1 == collider { -on_2 } else { on_2 };
        }
        impulse / self.params.dt
    }

    /// Contact force on collider `on` from collider `from` during the last step, N (impulse / dt, normal
    /// impulses only, as PhysX's pairwise contact points report them; zero if they do not touch).
    pub fn pair_contact_force(&self, on: ColliderHandle, from: ColliderHandle) -> Vector {
        let Some(pair) = self.state.narrow_phase.contact_pair(on, from) else { return Vector::ZERO };
        let on_2 = pair.total_impulse();
        (if pair.collider1 == on { -on_2 } else { on_2 }) / self.params.dt
    }

    /// The friction coefficients of the solver manifolds between `a` and `b` in the last step (what
    /// the solver actually used; empty if they do not touch).
    pub fn solver_frictions(&self, a: ColliderHandle, b: ColliderHandle) -> Vec<f32> {
        self.state
            .narrow_phase
            .contact_pair(a, b)
            .map(|p| {
                p.solver_manifolds()
                    .iter()
                    .filter(|m| !m.data.solver_contacts.is_empty())
                    .map(|m| m.data.friction)
                    .collect()
            })
            .unwrap_or_default()
    }
}
