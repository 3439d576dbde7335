//! Velocity changes due to contacts, brax v1's `info.contact`: what the ant's contact cost
//! and its contact observation block are made of.
//!
//! brax v1 reports, for every body of the system, the change of its linear and angular
//! velocity that the contact impulses made in a step, summed over the step's substeps
//! (`system.py`: `info.contact` is the sum of the colliders' `velocity_apply`). For a body
//! `a` touched at the point `c` by the impulse `p`, that is `p / m_a` and `I_a⁻¹ (c − x_a) × p`
//! (brax's bodies have principal inertia `(I, I, I)`, so the order of `I⁻¹` and the cross
//! product does not matter). A frozen body that is the second side of a two-way collider
//! (the trap and the maze, not the ground, which is a one-way plane) records
//! `−p / m_a`, divided by the mass of the *first* body (a quirk of brax's
//! `TwoWayCollider._velocity_contact`, kept as the thesis's observations had it), and
//! `I⁻¹ (c − x) × (−p)` with its own inertia (10⁴ for brax's trap and maze) and position
//! (the world origin).
//!
//! Here the impulses are Rapier's: the normal impulses of the solver contacts of the
//! body's contact pairs in each Rapier step, applied at the solver's lever arms. Rapier's default friction
//! model does not keep the friction impulses of a step (only the last solver substep's,
//! for warm-starting), so friction is left out; a resting or pushing contact is dominated
//! by its normal impulse.

use rapier3d::prelude::{ColliderHandle, NarrowPhase, Vector};

/// The change of a body's linear (m/s) and angular (rad/s) velocity in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VelocityChange {
    /// Linear part.
    pub linear: Vector,
    /// Angular part.
    pub angular: Vector,
}

/// A body of the articulation as the contacts see it.
pub(super) struct ContactBody<'a> {
    /// Its colliders that touch the world.
    pub colliders: &'a [ColliderHandle],
    /// Its mass.
    pub mass: f32,
    /// Its principal inertia `I` of `(I, I, I)`.
    pub inertia: f32,
}

/// A fixed body of the world (brax's frozen body) whose contact changes are reported.
#[derive(Debug, Clone)]
pub(super) struct Obstacle {
    /// Its colliders.
    pub colliders: Vec<ColliderHandle>,
    /// brax's principal inertia of the body, whose inverse scales its angular change.
    pub inertia: f32,
}

/// The velocity changes of the bodies and obstacles over a control step.
#[derive(Debug, Clone, Default)]
pub(super) struct ContactLedger {
    bodies: Vec<VelocityChange>,
    /// Whether some contact pushed each body (a non-zero impulse).
    touched: Vec<bool>,
    obstacles: Vec<VelocityChange>,
}

impl ContactLedger {
    /// Zeroes the changes of `bodies` bodies and `obstacles` obstacles (a new step).
    pub fn clear(&mut self, bodies: usize, obstacles: usize) {
        self.bodies.clear();
        self.bodies.resize(bodies, VelocityChange::default());
        self.touched.clear();
        self.touched.resize(bodies, false);
        self.obstacles.clear();
        self.obstacles.resize(obstacles, VelocityChange::default());
    }

    /// The change of body `i` (zero when out of range).
    pub fn body(&self, i: usize) -> VelocityChange {
        self.bodies.get(i).copied().unwrap_or_default()
    }

    /// Whether some contact pushed body `i` (false when out of range).
    pub fn touched(&self, i: usize) -> bool {
        self.touched.get(i).copied().unwrap_or(false)
    }

    /// The change of obstacle `k` (zero when out of range).
    pub fn obstacle(&self, k: usize) -> VelocityChange {
        self.obstacles.get(k).copied().unwrap_or_default()
    }

    /// Adds the contacts of the last Rapier step of body `i` to the ledger.
    pub fn add_step(
        &mut self,
        narrow_phase: &NarrowPhase,
        i: usize,
        body: &ContactBody<'_>,
        obstacles: &[Obstacle],
    ) {
        for &own in body.colliders {
            for pair in narrow_phase.contact_pairs_with(own) {
                if !pair.has_any_active_contact() {
                    continue;
                }
                let first = pair.collider1 == own;
                let other = if first {
                    pair.collider2
                } else {
                    pair.collider1
                };
                let obstacle = obstacles.iter().position(|o| o.colliders.contains(&other));
                for manifold in pair.solver_manifolds() {
                    // Rapier's normal points out of the first collider; its impulse pushes
                    // the first collider's body along −normal and the second's along it.
                    let normal = if first {
                        -manifold.data.normal
                    } else {
                        manifold.data.normal
                    };
                    for contact in &manifold.data.solver_contacts {
                        let [id] = contact.contact_indices();
                        let Some(point) = manifold.points.get(id as usize) else {
                            continue;
                        };
                        let lambda = point.data.impulse;
                        if lambda == 0.0 {
                            continue;
                        }
                        self.touched[i] = true;
                        let p = normal * lambda;
                        let (arm, at) = if first {
                            (point.data.solver_dp1, point.data.solver_dp2)
                        } else {
                            (point.data.solver_dp2, point.data.solver_dp1)
                        };
                        let change = &mut self.bodies[i];
                        change.linear += p / body.mass;
                        change.angular += arm.cross(p) / body.inertia;
                        if let Some(k) = obstacle {
                            // A fixed collider's lever arm is the world point itself.
                            let o = &mut self.obstacles[k];
                            o.linear -= p / body.mass;
                            o.angular += at.cross(-p) / obstacles[k].inertia;
                        }
                    }
                }
            }
        }
    }
}
