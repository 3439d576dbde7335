//! Articulated rigid bodies on Rapier: the physics shared by the locomotion environments.
//!
//! An [`Articulation`] is a tree of rigid bodies joined by torque-driven hinges, standing in
//! a world of fixed colliders (the ground plane and walls). It follows the conventions of
//! brax v1's system configs, which define the thesis's robots:
//!
//! * every body has its centre of mass at its origin, a given mass and the principal
//!   inertia `(I, I, I)` (brax's configs all use `I = 1`), whatever its colliders;
//! * a hinge joins a parent and a child; `parent_offset` and `child_offset` are the
//!   positions of the hinge in the two body frames, and `axis` its axis, the same in both
//!   frames when the joint angle is zero (then every body has the identity rotation);
//! * the actuator of a hinge applies the torque `strength · a` about the axis, `+` to the
//!   child and `−` to the parent, for an action `a ∈ [−1, 1]`; a hinge can damp the
//!   relative angular velocity about its axis with a coefficient `damping` (N·m·s), solved
//!   implicitly by Rapier as a velocity motor with target 0;
//! * joint limits are Rapier's hard limits;
//! * a body's colliders are the parts that touch the world (ground and walls); bodies of
//!   the articulation never touch each other, as in brax's `collide_include` lists, and
//!   parts that touch nothing are left out.
//!
//! A reset restores the state sets of a template world built once (bodies, colliders,
//! joints, broad and narrow phase, islands), then poses the tree by forward kinematics from
//! the root pose and the joint angles, as brax's `default_qp` does, so it is bit-identical
//! to a freshly built world and much cheaper. Bodies never sleep. Rapier is built with
//! `enhanced-determinism`, and every other transcendental function here is `libm`'s, so
//! results agree across machines.

use rand::Rng;

use super::contact::{ContactBody, ContactLedger, Obstacle, VelocityChange};
use rapier3d::prelude::{
    BroadPhaseBvh, CCDSolver, ColliderBuilder, ColliderHandle, ColliderSet, Group, ImpulseJointSet,
    IntegrationParameters, InteractionGroups, InteractionTestMode, IslandManager, MassProperties,
    MotorModel, MultibodyJointSet, NarrowPhase, PhysicsPipeline, Pose, RevoluteJointBuilder,
    RigidBody, RigidBodyBuilder, RigidBodyHandle, RigidBodySet, Rotation, SharedShape, SoftBodySet,
    Vector,
};

/// Collision group of the articulation's colliders that touch the world.
const CONTACT_GROUP: Group = Group::GROUP_1;
/// Collision group of the world's fixed colliders.
const WORLD_GROUP: Group = Group::GROUP_2;

/// A collider attached to a body at a pose in the body's frame.
#[derive(Clone)]
pub struct Part {
    /// The shape.
    pub shape: SharedShape,
    /// Its pose in the body frame.
    pub pose: Pose,
}

/// A hinge between two bodies, in brax v1's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeSpec {
    /// Parent body index.
    pub parent: usize,
    /// Child body index.
    pub child: usize,
    /// Hinge position in the parent frame.
    pub parent_offset: Vector,
    /// Hinge position in the child frame.
    pub child_offset: Vector,
    /// Unit axis, in both frames at angle zero.
    pub axis: Vector,
    /// Angle limits in radians, `low ≤ high`.
    pub limits: [f32; 2],
    /// Actuator strength: the torque of action 1.
    pub strength: f32,
    /// Damping coefficient of the relative angular velocity about the axis; 0 for none.
    pub damping: f32,
}

/// Solver settings and world parameters of an articulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physics {
    /// Time between two actions (s).
    pub control_dt: f32,
    /// Rapier steps per action; each step advances `control_dt / substeps`.
    pub substeps: u32,
    /// Rapier solver iterations per step.
    pub solver_iterations: usize,
    /// Gravity along `z` (m/s², negative pulls down).
    pub gravity: f32,
    /// Friction coefficient of every contact.
    pub friction: f32,
    /// Angular damping of every body (Rapier's coefficient, 1/s).
    pub angular_damping: f32,
    /// Keep every body in the plane `y = 0` with rotations about `y` only, for planar
    /// robots: after every Rapier step, the `y` components of position and linear velocity
    /// and the `x`, `z` components of angular velocity are set to zero, and the rotation
    /// is projected onto rotations about `y` (brax's `frozen` axes). Rapier's locked axes
    /// are not used: combined with the hinges they made the solver diverge.
    pub planar: bool,
}

/// The state sets a reset restores.
#[derive(Clone)]
struct Sets {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    soft_bodies: SoftBodySet,
}

/// Builds an [`Articulation`]: bodies first (body 0 is the root), then hinges in an order
/// where each hinge's parent is the root or the child of an earlier hinge.
pub struct Builder {
    physics: Physics,
    sets: Sets,
    bodies: Vec<RigidBodyHandle>,
    contacts: Vec<Vec<ColliderHandle>>,
    hinges: Vec<HingeSpec>,
    feet: Vec<usize>,
    inertias: Vec<f32>,
    obstacles: Vec<Obstacle>,
}

impl Builder {
    /// An empty world with `physics`.
    pub fn new(physics: Physics) -> Self {
        Self {
            physics,
            sets: Sets {
                bodies: RigidBodySet::new(),
                colliders: ColliderSet::new(),
                impulse_joints: ImpulseJointSet::new(),
                multibody_joints: MultibodyJointSet::new(),
                islands: IslandManager::new(),
                broad_phase: BroadPhaseBvh::new(),
                narrow_phase: NarrowPhase::new(),
                ccd: CCDSolver::new(),
                soft_bodies: SoftBodySet::new(),
            },
            bodies: Vec::new(),
            contacts: Vec::new(),
            hinges: Vec::new(),
            feet: Vec::new(),
            inertias: Vec::new(),
            obstacles: Vec::new(),
        }
    }

    /// Adds an obstacle, fixed colliders of the world at the world poses of `parts` that
    /// count as one body of principal inertia `(inertia, inertia, inertia)` whose centre is
    /// the world origin (brax's frozen body), and returns its index.
    pub fn obstacle(&mut self, parts: &[Part], inertia: f32) -> usize {
        let colliders = parts
            .iter()
            .map(|part| self.fixed(part.shape.clone(), part.pose))
            .collect();
        self.obstacles.push(Obstacle { colliders, inertia });
        self.obstacles.len() - 1
    }

    /// Adds the ground, the plane `z = 0` (the half-space below it).
    pub fn ground(&mut self) -> ColliderHandle {
        self.fixed(SharedShape::halfspace(Vector::Z), Pose::IDENTITY)
    }

    /// Marks body `i` as a foot: its contact is reported after every step, in the
    /// order the feet were marked.
    pub fn foot(&mut self, i: usize) {
        assert!(i < self.bodies.len());
        self.feet.push(i);
    }

    /// Adds a fixed collider of the world (ground, wall) and returns its handle.
    pub fn fixed(&mut self, shape: SharedShape, pose: Pose) -> ColliderHandle {
        let collider = ColliderBuilder::new(shape)
            .position(pose)
            .friction(self.physics.friction)
            .collision_groups(InteractionGroups::new(
                WORLD_GROUP,
                CONTACT_GROUP,
                InteractionTestMode::And,
            ))
            .build();
        self.sets.colliders.insert(collider)
    }

    /// Adds a body of `mass` and principal inertia `(inertia, inertia, inertia)` with the
    /// `parts` that touch the world, and returns its index.
    pub fn body(&mut self, mass: f32, inertia: f32, parts: &[Part]) -> usize {
        let builder = RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .angular_damping(self.physics.angular_damping)
            .additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                mass,
                Vector::splat(inertia),
            ));
        let handle = self.sets.bodies.insert(builder.build());
        let mut contacts = Vec::new();
        for part in parts {
            let groups =
                InteractionGroups::new(CONTACT_GROUP, WORLD_GROUP, InteractionTestMode::And);
            let collider = ColliderBuilder::new(part.shape.clone())
                .position(part.pose)
                .density(0.0)
                .friction(self.physics.friction)
                .collision_groups(groups)
                .build();
            let c = self
                .sets
                .colliders
                .insert_with_parent(collider, handle, &mut self.sets.bodies);
            contacts.push(c);
        }
        self.bodies.push(handle);
        self.contacts.push(contacts);
        self.inertias.push(inertia);
        self.bodies.len() - 1
    }

    /// Adds a hinge and returns its index (the index of its action and joint angle).
    ///
    /// # Panics
    /// If a body index is out of range or the parent is neither the root nor the child of
    /// an earlier hinge; the robots are constants of the program.
    pub fn hinge(&mut self, spec: HingeSpec) -> usize {
        assert!(spec.parent < self.bodies.len() && spec.child < self.bodies.len());
        assert!(
            spec.parent == 0 || self.hinges.iter().any(|h| h.child == spec.parent),
            "hinges must be added parents first"
        );
        let mut joint = RevoluteJointBuilder::new(spec.axis)
            .local_anchor1(spec.parent_offset)
            .local_anchor2(spec.child_offset)
            .limits(spec.limits)
            .contacts_enabled(false);
        if spec.damping > 0.0 {
            joint = joint
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, spec.damping);
        }
        self.sets.impulse_joints.insert(
            self.bodies[spec.parent],
            self.bodies[spec.child],
            joint,
            true,
        );
        self.hinges.push(spec);
        self.hinges.len() - 1
    }

    /// The articulation, its template the world as built.
    pub fn build(self) -> Articulation {
        let physics = self.physics;
        let params = IntegrationParameters {
            dt: physics.control_dt / physics.substeps as f32,
            num_solver_iterations: physics.solver_iterations,
            ..IntegrationParameters::default()
        };
        Articulation {
            physics,
            params,
            pipeline: PhysicsPipeline::new(),
            template: self.sets.clone(),
            sets: self.sets,
            bodies: self.bodies,
            contacts: self.contacts,
            hinges: self.hinges,
            inertias: self.inertias,
            obstacles: self.obstacles,
            feet: self.feet,
            noisy_angles: Vec::new(),
            noisy_velocities: Vec::new(),
            poses: Vec::new(),
            angvels: Vec::new(),
            ledger: ContactLedger::default(),
        }
    }
}

/// A tree of bodies and hinges in a world of fixed colliders; see the module documentation.
pub struct Articulation {
    physics: Physics,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    template: Sets,
    sets: Sets,
    bodies: Vec<RigidBodyHandle>,
    contacts: Vec<Vec<ColliderHandle>>,
    hinges: Vec<HingeSpec>,
    feet: Vec<usize>,
    /// Principal inertia of each body.
    inertias: Vec<f32>,
    obstacles: Vec<Obstacle>,
    /// Scratch of [`Articulation::reset_with_noise`]: joint angles and velocities.
    noisy_angles: Vec<f32>,
    noisy_velocities: Vec<f32>,
    /// Scratch of [`Articulation::reset`]: body poses and angular velocities.
    poses: Vec<Pose>,
    angvels: Vec<Vector>,
    /// Velocity changes due to contacts over the last control step.
    ledger: ContactLedger,
}

/// The rotation of `angle` radians about the unit `axis`, with `libm`'s sine and cosine.
pub fn axis_angle(axis: Vector, angle: f32) -> Rotation {
    let (s, c) = (libm::sinf(angle * 0.5), libm::cosf(angle * 0.5));
    Rotation::from_xyzw(axis.x * s, axis.y * s, axis.z * s, c).normalize()
}

impl Articulation {
    /// Number of bodies.
    pub fn bodies(&self) -> usize {
        self.bodies.len()
    }

    /// Number of hinges (the action dimension).
    pub fn hinges(&self) -> usize {
        self.hinges.len()
    }

    /// Bounds `(reach, step)` of the motion of any body's centre, in m per coordinate:
    /// `reach` bounds its distance from its reset position after at most `steps` control
    /// steps, `step` its change in one control step; `start` bounds the magnitude of the
    /// reset coordinate. Infinite when Rapier's speed cap is off or `steps` is too many
    /// for the rounding bound.
    ///
    /// Rapier caps every body's linear speed after each solver substep at
    /// `max_linear_velocity` (`IntegrationParameters::normalized_max_linear_velocity`,
    /// 400 m/s by default) before integrating the position with that velocity, the
    /// substeps of a Rapier step add up to its `dt`, and continuous collision detection
    /// only moves a body back along its motion. So a control step moves a body's centre
    /// (its origin, the centre of mass here) by at most the cap times `control_dt`, plus
    /// the rounding of its position updates: at most half an f32 ulp of the coordinate
    /// each, counted generously as `2 · substeps · (solver_iterations + 6)`. Velocities
    /// are not bounded this way: the solver changes them after the cap.
    pub fn motion_bounds(&self, start: f64, steps: u32) -> (f64, f64) {
        let cap = f64::from(self.params.max_linear_velocity());
        if !(cap.is_finite() && cap < f64::from(f32::MAX)) {
            return (f64::INFINITY, f64::INFINITY);
        }
        let per_step = cap * (1.0 + 2f64.powi(-20)) * f64::from(self.physics.control_dt);
        let updates =
            2.0 * f64::from(self.physics.substeps) * (self.physics.solver_iterations as f64 + 6.0);
        // Half an ulp of a coordinate `c` is at most `2^-24 |c|`.
        let rounding = updates * 2f64.powi(-24);
        let steps = f64::from(steps);
        if steps * rounding > 0.5 {
            return (f64::INFINITY, f64::INFINITY);
        }
        // reach = steps · (per_step + rounding · (start + reach)), solved for reach.
        let reach = steps * (per_step + rounding * start) / (1.0 - steps * rounding);
        (reach, per_step + rounding * (start + reach))
    }

    /// Body `i` as simulated.
    pub fn body(&self, i: usize) -> &RigidBody {
        &self.sets.bodies[self.bodies[i]]
    }

    /// [`Articulation::reset`] with brax's reset noise: hinge `j` at `defaults[j]` plus
    /// `U(−noise, noise)`, then every hinge velocity `U(−noise, noise)`, drawn in that
    /// order from `seed::rng(seed)`.
    pub fn reset_with_noise(
        &mut self,
        seed: u64,
        root: Pose,
        defaults: &[f32],
        noise: f32,
        ground_clearance: Option<f32>,
    ) {
        let mut rng = crate::seed::rng(seed);
        let mut angles = std::mem::take(&mut self.noisy_angles);
        let mut velocities = std::mem::take(&mut self.noisy_velocities);
        angles.clear();
        angles.extend(defaults.iter().map(|d| d + rng.random_range(-noise..noise)));
        velocities.clear();
        velocities.extend((0..defaults.len()).map(|_| rng.random_range(-noise..noise)));
        self.reset(root, &angles, &velocities, ground_clearance);
        self.noisy_angles = angles;
        self.noisy_velocities = velocities;
    }

    /// Restores the template world and poses the tree: the root at `root` with zero
    /// velocity, hinge `j` at angle `angles[j]` with angular velocity `velocities[j]`
    /// (as in brax v1's `default_qp`, a hinge velocity sets the child's angular velocity to
    /// the hinge axis times the velocity, in world coordinates, and linear velocities are
    /// zero). With `ground_clearance`, the whole tree is then moved along `z` so that its
    /// lowest collider point is at that height (brax moves trees onto the ground this way).
    pub fn reset(
        &mut self,
        root: Pose,
        angles: &[f32],
        velocities: &[f32],
        ground_clearance: Option<f32>,
    ) {
        debug_assert_eq!(angles.len(), self.hinges.len());
        debug_assert_eq!(velocities.len(), self.hinges.len());
        self.sets.clone_from(&self.template);
        self.ledger.clear(self.bodies.len(), self.obstacles.len());
        self.poses.clear();
        self.poses.resize(self.bodies.len(), root);
        self.angvels.clear();
        self.angvels.resize(self.bodies.len(), Vector::ZERO);
        for (j, s) in self.hinges.iter().enumerate() {
            let parent = self.poses[s.parent];
            let local = axis_angle(s.axis, angles[j]);
            let rotation = parent.rotation * local;
            let translation =
                parent.translation + parent.rotation * (s.parent_offset - local * s.child_offset);
            self.poses[s.child] = Pose::from_parts(translation, rotation);
            self.angvels[s.child] = parent.rotation * (s.axis * velocities[j]);
        }
        if let Some(clearance) = ground_clearance {
            let mut lowest = f32::INFINITY;
            for (i, &handle) in self.bodies.iter().enumerate() {
                for &c in self.sets.bodies[handle].colliders() {
                    let collider = &self.sets.colliders[c];
                    let local = collider.position_wrt_parent().copied().unwrap_or_default();
                    let aabb = collider.shape().compute_aabb(&(self.poses[i] * local));
                    lowest = lowest.min(aabb.mins.z);
                }
            }
            if lowest.is_finite() {
                for pose in &mut self.poses {
                    pose.translation.z += clearance - lowest;
                }
            }
        }
        for (i, &handle) in self.bodies.iter().enumerate() {
            let body = &mut self.sets.bodies[handle];
            body.set_position(self.poses[i], true);
            body.set_linvel(Vector::ZERO, true);
            body.set_angvel(self.angvels[i], true);
        }
    }

    /// Applies `actions` (one per hinge, clamped to `[−1, 1]`) for one control step of
    /// `substeps` Rapier steps; the torque axes follow the parent bodies at every step.
    pub fn step(&mut self, actions: &[f32]) {
        debug_assert_eq!(actions.len(), self.hinges.len());
        self.ledger.clear(self.bodies.len(), self.obstacles.len());
        for _ in 0..self.physics.substeps {
            for &handle in &self.bodies {
                self.sets.bodies[handle].reset_torques(false);
            }
            for (s, &a) in self.hinges.iter().zip(actions) {
                let parent = self.bodies[s.parent];
                let axis = self.sets.bodies[parent].rotation() * s.axis;
                let torque = axis * (s.strength * a.clamp(-1.0, 1.0));
                self.sets.bodies[self.bodies[s.child]].add_torque(torque, false);
                self.sets.bodies[parent].add_torque(-torque, false);
            }
            let sets = &mut self.sets;
            self.pipeline.step(
                Vector::new(0.0, 0.0, self.physics.gravity),
                &self.params,
                &mut sets.islands,
                &mut sets.broad_phase,
                &mut sets.narrow_phase,
                &mut sets.bodies,
                &mut sets.colliders,
                &mut sets.impulse_joints,
                &mut sets.multibody_joints,
                &mut sets.soft_bodies,
                &mut sets.ccd,
                &(),
                &(),
            );
            if self.physics.planar {
                self.project_to_plane();
            }
            for i in 0..self.bodies.len() {
                let body = ContactBody {
                    colliders: &self.contacts[i],
                    mass: self.sets.bodies[self.bodies[i]].mass(),
                    inertia: self.inertias[i],
                };
                self.ledger
                    .add_step(&self.sets.narrow_phase, i, &body, &self.obstacles);
            }
        }
    }

    /// Number of feet.
    pub fn feet(&self) -> usize {
        self.feet.len()
    }

    /// Writes 1.0 for each foot that touched anything (the ground, a wall) in the last
    /// control step, 0.0 for the others; all 0.0 after a reset. A foot touched when some
    /// contact pushed it, a non-zero contact impulse in one of the step's Rapier steps:
    /// QDax's `any(info.contact.vel[foot])`, a non-zero velocity change due to contacts
    /// over the step's substeps.
    pub fn feet_contact(&self, out: &mut [f32]) {
        for (o, &foot) in out.iter_mut().zip(&self.feet) {
            *o = if self.ledger.touched(foot) { 1.0 } else { 0.0 };
        }
    }

    /// Projects every body onto the `xz` plane (see [`Physics::planar`]).
    fn project_to_plane(&mut self) {
        for &handle in &self.bodies {
            let body = &mut self.sets.bodies[handle];
            let mut pose = *body.position();
            pose.translation.y = 0.0;
            let q = pose.rotation;
            pose.rotation = Rotation::from_xyzw(0.0, q.y, 0.0, q.w).normalize();
            let mut v = body.linvel();
            v.y = 0.0;
            let mut w = body.angvel();
            w.x = 0.0;
            w.z = 0.0;
            body.set_position(pose, false);
            body.set_linvel(v, false);
            body.set_angvel(w, false);
        }
    }

    /// Angle of hinge `j` in radians, `0` in the pose where all bodies share a rotation.
    pub fn angle(&self, j: usize) -> f32 {
        let hinge = &self.hinges[j];
        let parent = self.body(hinge.parent).rotation();
        let child = self.body(hinge.child).rotation();
        // The child's rotation relative to the parent, measured about the axis.
        let relative = parent.inverse() * *child;
        let along = Vector::new(relative.x, relative.y, relative.z).dot(hinge.axis);
        2.0 * libm::atan2f(along, relative.w)
    }

    /// Angular velocity of hinge `j` (rad/s): the child's angular velocity relative to the
    /// parent's, along the axis in world coordinates.
    pub fn angular_velocity(&self, j: usize) -> f32 {
        let hinge = &self.hinges[j];
        let parent = self.body(hinge.parent);
        let child = self.body(hinge.child);
        let axis = parent.rotation() * hinge.axis;
        (child.angvel() - parent.angvel()).dot(axis)
    }

    /// The change of body `i`'s velocity due to its contacts with the world over the last
    /// control step (see [`super::contact`]); zero after a reset.
    pub fn contact_change(&self, i: usize) -> VelocityChange {
        self.ledger.body(i)
    }

    /// Number of obstacles ([`Builder::obstacle`]).
    pub fn obstacles(&self) -> usize {
        self.obstacles.len()
    }

    /// The velocity change brax v1 records for obstacle `k` over the last control step (see
    /// [`super::contact`]).
    pub fn obstacle_change(&self, k: usize) -> VelocityChange {
        self.ledger.obstacle(k)
    }

    /// Adds a constant force (N, world frame) on body `i`'s centre of mass, kept until the
    /// next reset.
    pub fn add_force(&mut self, i: usize, force: Vector) {
        self.sets.bodies[self.bodies[i]].add_force(force, true);
    }
}
