//! The quadruped ant of brax v1 on Rapier, and its QD tasks `ant_uni`, `ant_omni`,
//! `ant_trap` and `ant_maze` (thesis Sections 2.4, 6.3; QDax's brax-v1 tasks).
//!
//! # The robot
//! Nine bodies and eight hinges, the numbers of brax v1's `ant.py`:
//!
//! * the torso, a ball of radius 0.25 (brax's capsule of length 0.5 = its diameter), mass
//!   10;
//! * four legs `i = 1..4` along the diagonals `d₁ = (1, 1)/√2`, `d₂ = (−1, 1)/√2`,
//!   `d₃ = (−1, −1)/√2`, `d₄ = (1, −1)/√2`, each an upper link (capsule of radius 0.08
//!   from `0.2√2·d` to `0.4√2·d` from the torso centre, mass 1) and a lower link (capsule
//!   of radius 0.08 from `0.4√2·d` to `0.8√2·d`, mass 1) whose far end, a ball of radius
//!   0.08, is the foot; every body has principal inertia `(1, 1, 1)`;
//! * hips: vertical axes, limits ±30°; ankles: horizontal axes perpendicular to the leg
//!   (`(−1, 1)/√2` for legs 1 and 3, `(1, 1)/√2` for legs 2 and 4), limits 30°…70° for
//!   legs 1 and 4 and −70°…−30° for legs 2 and 3 (positive bends legs 1 and 4 down);
//!   every hinge has damping 20 and a torque actuator of strength 350;
//! * only the torso and the four feet touch the ground (friction 1.0) and the walls;
//!   gravity −9.8 along `z`; body angular damping 0.05 (brax's `angular_damping: −0.05`).
//!
//! Actions are in `[−1, 1]⁸`, in the order hip 1, ankle 1, …, hip 4, ankle 4. One action
//! lasts `dt = 0.05` s, simulated as [`SUBSTEPS`] Rapier steps with
//! [`SOLVER_ITERATIONS`] solver iterations each.
//!
//! # Reset
//! Joint angles are the middles of their limits (hips 0, ankles ±50°) plus noise
//! `U(−0.1, 0.1)`, joint velocities `U(−0.1, 0.1)`, the torso at the origin with the
//! identity rotation and zero velocity; the whole ant is then lifted so that its lowest
//! point touches the ground (brax's `default_qp`). The noise is drawn from the reset seed.
//!
//! # Observation (27, or 29 for `ant_trap` and `ant_maze`; 87, 95 and 101 with contacts)
//! Torso height `z`; torso quaternion `(w, x, y, z)`; the eight joint angles; torso linear
//! velocity (3) and angular velocity (3) in world coordinates; the eight joint angular
//! velocities. `ant_trap` prepends `((x − 15)/15, y/8)` and `ant_maze`
//! `((x − 17.5)/22.5, (y − 17.5)/22.5)`, the torso's normalised position.
//!
//! With contacts (`env.contact_forces`, brax v1's `_get_obs`), the observation ends with
//! the velocity changes due to contacts of every body of brax's system over the step
//! ([`super::contact`]), each component clipped to `[−1, 1]`: first the linear changes of
//! all bodies (3 each), then their angular changes (3 each). The bodies, in brax's order:
//! the torso, then the upper and the lower link of legs 1 to 4, the ground (always zero:
//! brax's plane is a one-way collider), and the task's frozen bodies: the trap
//! (`ant_trap`), the maze and the target (`ant_maze`; the target collides with nothing, so
//! it is always zero). So 10 bodies (27 + 60 = 87), 11 for the trap (2 + 27 + 66 = 95) and
//! 12 for the maze (2 + 27 + 72 = 101), thesis Table 6.2's dimensions.
//!
//! # Reward and termination
//! * `ant_uni` (also registered as `ant`) and `ant_trap`: forward velocity
//!   `(x' − x)/dt` + 1 (healthy) − 0.5 Σ a² − contact cost, where the contact cost is
//!   `5·10⁻⁴ Σ_bodies Σ_xyz clip(Δv, −1, 1)²` over the linear velocity changes `Δv` due to
//!   contacts of the bodies of brax's system (the trap's included), whether or not they
//!   are observed. Ends when the torso height leaves `[0.2, 1.0]`.
//! * `ant_omni`: the same without the forward term.
//! * `ant_maze`: `−‖(x, y) − (35, 0)‖` after the step; ends when the torso height is below
//!   0.2 or above 5.
//!
//! # Worlds and descriptors
//! * `ant_trap`: three capsule walls of radius 0.5 with centres at height 0.5, the front
//!   wall centred at `(12, 0)` along `y` with length 5, the side walls centred at
//!   `(9.5, ±3)` along `x` with length 6 (brax capsule lengths include the caps).
//! * `ant_maze`: the seven capsule walls of QDax's `MAZE_CONFIG`.
//! * Positions: the torso's `(x, y)`, with bounds `[−30, 30]²` (`ant_uni`, `ant_omni`),
//!   `[0, 30] × [−8, 8]` (`ant_trap`) and `[−5, 40]²` (`ant_maze`).
//! * Feet: a foot touches when a contact pushed it (a non-zero contact impulse) in one of
//!   the action's Rapier steps ([`Articulation::feet_contact`]).
//!
//! Default episode lengths: 1000 steps, 3000 for `ant_maze` (thesis Table 6.2).

use rapier3d::prelude::{Pose, SharedShape, Vector};

use super::articulation::{Articulation, Builder, HingeSpec, Part, Physics};
use super::contact::VelocityChange;
use super::{Environment, Interface, Step};
use crate::kernels::rounding;

/// Registry name of the plain ant, the same task as [`UNI`].
pub const NAME: &str = "ant";
/// Registry name of the forward-running ant with the feet-contact descriptor.
pub const UNI: &str = "ant_uni";
/// Registry name of the ant rewarded for staying alive and still, with the final-position
/// descriptor.
pub const OMNI: &str = "ant_omni";
/// Registry name of the ant in front of a U-shaped trap.
pub const TRAP: &str = "ant_trap";
/// Registry name of the ant in a maze.
pub const MAZE: &str = "ant_maze";
/// Every registry name of the ant tasks.
pub const NAMES: [&str; 5] = [NAME, UNI, OMNI, TRAP, MAZE];
/// Default episode length of every task but the maze.
pub const DEFAULT_EPISODE_LENGTH: u32 = 1000;
/// Default episode length of the maze.
pub const MAZE_EPISODE_LENGTH: u32 = 3000;
/// Time between two actions (s).
pub const DT: f32 = 0.05;
/// Default Rapier steps per action.
pub const SUBSTEPS: u32 = 2;
/// Default Rapier solver iterations per step.
pub const SOLVER_ITERATIONS: usize = 6;
/// Torque of action 1 (N·m).
pub const STRENGTH: f32 = 350.0;
/// Scale of the uniform reset noise on joint angles and velocities.
pub const RESET_NOISE: f32 = 0.1;
/// Target of the maze.
pub const MAZE_TARGET: [f32; 2] = [35.0, 0.0];

const OBS: usize = 27;
/// brax's principal inertia of the trap and the maze bodies.
const OBSTACLE_INERTIA: f32 = 10_000.0;
const ACTIONS: usize = 8;
const LOW: [f32; ACTIONS] = [-1.0; ACTIONS];
const HIGH: [f32; ACTIONS] = [1.0; ACTIONS];
const TORSO: usize = 0;
const CTRL_COST: f32 = 0.5;
const CONTACT_COST: f32 = 5e-4;
const HEALTHY_REWARD: f32 = 1.0;
/// Rounding slack of a normalised quaternion's components: glam's `normalize` (a
/// reciprocal square root and a product) leaves them within a few ulp of `[-1, 1]`.
const QUATERNION_SLACK: f32 = 1.0 / (1u32 << 20) as f32;

/// The ant's physics: actions of [`DT`] simulated as [`SUBSTEPS`] Rapier steps of
/// [`SOLVER_ITERATIONS`] iterations, gravity −9.8, friction 1.0, angular damping 0.05.
pub fn physics() -> Physics {
    Physics {
        control_dt: DT,
        substeps: SUBSTEPS,
        solver_iterations: SOLVER_ITERATIONS,
        gravity: -9.8,
        friction: 1.0,
        angular_damping: 0.05,
        planar: false,
    }
}

/// Which QD task the ant solves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Run forward (`+x`); also registered as `ant`.
    Uni,
    /// Survive with small actions, wherever the ant goes.
    Omni,
    /// Run forward into a U-shaped trap.
    Trap,
    /// Reach `(35, 0)` through a maze.
    Maze,
}

impl Task {
    /// Default episode length of the task.
    pub fn default_episode_length(self) -> u32 {
        match self {
            Self::Maze => MAZE_EPISODE_LENGTH,
            _ => DEFAULT_EPISODE_LENGTH,
        }
    }

    /// Bounds of the final-position descriptor.
    fn position_bounds(self) -> ([f32; 2], [f32; 2]) {
        match self {
            Self::Uni | Self::Omni => ([-30.0, -30.0], [30.0, 30.0]),
            Self::Trap => ([0.0, -8.0], [30.0, 8.0]),
            Self::Maze => ([-5.0, -5.0], [40.0, 40.0]),
        }
    }

    /// `(offset, scale)` of the normalised position prepended to the observation.
    fn position_observation(self) -> Option<([f32; 2], [f32; 2])> {
        match self {
            Self::Trap => Some(([15.0, 0.0], [15.0, 8.0])),
            Self::Maze => Some(([17.5, 17.5], [22.5, 22.5])),
            _ => None,
        }
    }

    /// A lower bound of the reward of a step; QDax's reward offsets, the experimentally
    /// determined minima of its brax-v1 tasks.
    fn min_reward(self) -> f32 {
        match self {
            Self::Uni => -3.24,
            Self::Omni => -3.0,
            Self::Trap => -3.38,
            Self::Maze => -40.32,
        }
    }
}

/// A capsule wall of brax's config: centre, unit axis and total length (caps included).
struct Wall {
    centre: [f32; 2],
    along_x: bool,
    length: f32,
}

const WALL_RADIUS: f32 = 0.5;
const WALL_HEIGHT: f32 = 0.5;

const TRAP_WALLS: [Wall; 3] = [
    Wall {
        centre: [12.0, 0.0],
        along_x: false,
        length: 5.0,
    },
    Wall {
        centre: [9.5, 3.0],
        along_x: true,
        length: 6.0,
    },
    Wall {
        centre: [9.5, -3.0],
        along_x: true,
        length: 6.0,
    },
];

const MAZE_WALLS: [Wall; 7] = [
    Wall {
        centre: [17.5, -5.0],
        along_x: true,
        length: 46.0,
    },
    Wall {
        centre: [17.5, 40.0],
        along_x: true,
        length: 46.0,
    },
    Wall {
        centre: [-5.0, 17.5],
        along_x: false,
        length: 44.0,
    },
    Wall {
        centre: [40.0, 17.5],
        along_x: false,
        length: 44.0,
    },
    Wall {
        centre: [20.0, 7.5],
        along_x: false,
        length: 24.0,
    },
    Wall {
        centre: [15.0, 7.5],
        along_x: true,
        length: 9.0,
    },
    Wall {
        centre: [10.0, 30.0],
        along_x: false,
        length: 19.5,
    },
];

/// The ant in one of its tasks.
pub struct Ant {
    task: Task,
    name: &'static str,
    episode_length: u32,
    body: Articulation,
    obs_dim: usize,
    contact_forces: bool,
}

impl std::fmt::Debug for Ant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ant")
            .field("task", &self.task)
            .field("episode_length", &self.episode_length)
            .finish_non_exhaustive()
    }
}

/// The middle of each hinge's limits: the reset pose before noise.
fn default_angles() -> [f32; ACTIONS] {
    let mut angles = [0.0; ACTIONS];
    for (j, a) in angles.iter_mut().enumerate() {
        let [low, high] = hinge_limits(j);
        *a = 0.5 * (low + high);
    }
    angles
}

/// Limits of hinge `j` in radians.
fn hinge_limits(j: usize) -> [f32; 2] {
    let leg = j / 2;
    if j.is_multiple_of(2) {
        [-30f32.to_radians(), 30f32.to_radians()]
    } else if leg == 0 || leg == 3 {
        [30f32.to_radians(), 70f32.to_radians()]
    } else {
        [-70f32.to_radians(), -30f32.to_radians()]
    }
}

impl Ant {
    /// The ant of `task`, registered as `name`, with episodes of `episode_length` steps,
    /// simulated with `physics` (see [`physics`] for the ant's); with `contact_forces` its
    /// observation ends with the contact block of brax v1 (see the module documentation).
    pub fn new(
        task: Task,
        name: &'static str,
        episode_length: u32,
        physics: Physics,
        contact_forces: bool,
    ) -> Self {
        let mut b = Builder::new(physics);
        b.ground();
        let walls = |walls: &[Wall]| -> Vec<Part> {
            walls
                .iter()
                .map(|wall| {
                    let half = 0.5 * wall.length - WALL_RADIUS;
                    let shape = if wall.along_x {
                        SharedShape::capsule_x(half, WALL_RADIUS)
                    } else {
                        SharedShape::capsule_y(half, WALL_RADIUS)
                    };
                    let pose = Pose::translation(wall.centre[0], wall.centre[1], WALL_HEIGHT);
                    Part { shape, pose }
                })
                .collect()
        };
        match task {
            Task::Trap => {
                b.obstacle(&walls(&TRAP_WALLS), OBSTACLE_INERTIA);
            }
            Task::Maze => {
                b.obstacle(&walls(&MAZE_WALLS), OBSTACLE_INERTIA);
                // brax's target sphere, a frozen body that collides with nothing.
                b.obstacle(&[], 1.0);
            }
            Task::Uni | Task::Omni => {}
        }
        let torso = b.body(
            10.0,
            1.0,
            &[Part {
                shape: SharedShape::ball(0.25),
                pose: Pose::IDENTITY,
            }],
        );
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let diagonals = [[s, s], [-s, s], [-s, -s], [s, -s]];
        for (leg, d) in diagonals.iter().enumerate() {
            let d = Vector::new(d[0], d[1], 0.0);
            let step = d * (0.2 * std::f32::consts::SQRT_2);
            // Upper link: its centre 0.3·√2·d from the torso centre.
            let upper = b.body(1.0, 1.0, &[]);
            // Lower link: centre 0.6·√2·d, from the knee (−step) to the foot (+step); only
            // its far end, the foot, touches anything (brax's capsule with `end: -1`).
            let lower = b.body(
                1.0,
                1.0,
                &[Part {
                    shape: SharedShape::ball(0.08),
                    pose: Pose::from_translation(step),
                }],
            );
            b.foot(lower);
            let ankle_axis = if leg % 2 == 0 {
                Vector::new(-s, s, 0.0)
            } else {
                Vector::new(s, s, 0.0)
            };
            b.hinge(HingeSpec {
                parent: torso,
                child: upper,
                parent_offset: step,
                child_offset: -step * 0.5,
                axis: Vector::Z,
                limits: hinge_limits(2 * leg),
                strength: STRENGTH,
                damping: 20.0,
            });
            b.hinge(HingeSpec {
                parent: upper,
                child: lower,
                parent_offset: step * 0.5,
                child_offset: -step,
                axis: ankle_axis,
                limits: hinge_limits(2 * leg + 1),
                strength: STRENGTH,
                damping: 20.0,
            });
        }
        let body = b.build();
        let position = if task.position_observation().is_some() {
            2
        } else {
            0
        };
        let contacts = if contact_forces {
            6 * Self::reported_bodies(&body)
        } else {
            0
        };
        Self {
            task,
            name,
            episode_length,
            obs_dim: position + OBS + contacts,
            body,
            contact_forces,
        }
    }

    /// Number of bodies of brax's system: the ant's, the ground and the obstacles.
    fn reported_bodies(body: &Articulation) -> usize {
        body.bodies() + 1 + body.obstacles()
    }

    /// The velocity change due to contacts of brax's body `i` over the last step (the
    /// ant's bodies, the ground, the obstacles; see the module documentation).
    pub fn contact_change(&self, i: usize) -> VelocityChange {
        let ant = self.body.bodies();
        match i {
            i if i < ant => self.body.contact_change(i),
            i if i == ant => VelocityChange::default(),
            i => self.body.obstacle_change(i - ant - 1),
        }
    }

    /// Whether the observation ends with the contact block.
    pub fn observes_contacts(&self) -> bool {
        self.contact_forces
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// The simulated bodies (torso 0, then upper and lower link of each leg).
    pub fn articulation(&self) -> &Articulation {
        &self.body
    }

    /// The torso's position.
    pub fn torso_position(&self) -> Vector {
        self.body.body(TORSO).translation()
    }

    fn observe(&self, obs: &mut [f32]) {
        let torso = self.body.body(TORSO);
        let p = torso.translation();
        let q = torso.rotation();
        let mut k = 0;
        if let Some((offset, scale)) = self.task.position_observation() {
            obs[0] = (p.x - offset[0]) / scale[0];
            obs[1] = (p.y - offset[1]) / scale[1];
            k = 2;
        }
        let obs = &mut obs[k..];
        obs[0] = p.z;
        obs[1..5].copy_from_slice(&[q.w, q.x, q.y, q.z]);
        for j in 0..ACTIONS {
            obs[5 + j] = self.body.angle(j);
            obs[19 + j] = self.body.angular_velocity(j);
        }
        let v = torso.linvel();
        let w = torso.angvel();
        obs[13..19].copy_from_slice(&[v.x, v.y, v.z, w.x, w.y, w.z]);
        if self.contact_forces {
            let n = Self::reported_bodies(&self.body);
            let (linear, angular) = obs[OBS..OBS + 6 * n].split_at_mut(3 * n);
            for i in 0..n {
                let change = self.contact_change(i);
                for (block, v) in [
                    (&mut *linear, change.linear),
                    (&mut *angular, change.angular),
                ] {
                    block[3 * i] = v.x.clamp(-1.0, 1.0);
                    block[3 * i + 1] = v.y.clamp(-1.0, 1.0);
                    block[3 * i + 2] = v.z.clamp(-1.0, 1.0);
                }
            }
        }
    }

    /// [`Articulation::motion_bounds`] of the torso over an episode: its reset position is
    /// within 1 of the origin in every coordinate.
    fn motion(&self) -> (f64, f64) {
        self.body.motion_bounds(1.0, self.episode_length)
    }

    fn contact_cost(&self) -> f32 {
        let mut sum = 0.0;
        for i in 0..Self::reported_bodies(&self.body) {
            let dv = self.contact_change(i).linear;
            for c in [dv.x, dv.y, dv.z] {
                let c = c.clamp(-1.0, 1.0);
                sum += c * c;
            }
        }
        CONTACT_COST * sum
    }
}

impl Environment for Ant {
    fn interface(&self) -> Interface<'_> {
        Interface::new(self.name, self.obs_dim, &LOW, &HIGH, self.episode_length)
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.body.reset_with_noise(
            seed,
            Pose::IDENTITY,
            &default_angles(),
            RESET_NOISE,
            Some(0.0),
        );
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let x_before = self.torso_position().x;
        self.body.step(action);
        let p = self.torso_position();
        self.observe(obs);
        let ctrl = CTRL_COST * action.iter().map(|a| a * a).sum::<f32>();
        let (reward, done) = match self.task {
            Task::Maze => {
                let dx = p.x - MAZE_TARGET[0];
                let dy = p.y - MAZE_TARGET[1];
                (-libm::sqrtf(dx * dx + dy * dy), !(0.2..=5.0).contains(&p.z))
            }
            task => {
                let forward = if task == Task::Omni {
                    0.0
                } else {
                    (p.x - x_before) / DT
                };
                let reward = forward + HEALTHY_REWARD - ctrl - self.contact_cost();
                (reward, !(0.2..=1.0).contains(&p.z))
            }
        };
        Step { reward, done }
    }

    fn min_reward_per_step(&self) -> f32 {
        self.task.min_reward()
    }

    /// * `ant_uni`, `ant_trap`: the forward velocity is at most the torso's largest move
    ///   in a step ([`Articulation::motion_bounds`]: Rapier's 400 m/s speed cap) over `dt`
    ///   in magnitude, plus the healthy reward 1 and minus the costs, which are at most
    ///   `0.5 · 8` (all actions at ±1) and `5·10⁻⁴ · 3 · n` (every clipped contact term of
    ///   the `n` bodies of brax's system at 1).
    /// * `ant_omni`: at most 1 and at least `1 − 0.5 · 8 − 5·10⁻⁴ · 30` (below QDax's
    ///   offset −3, which saturated actions reach).
    /// * `ant_maze`: minus the distance to the target, at most 0 and at least minus the
    ///   distance of the farthest point the torso can reach in the episode length (the
    ///   walls are only physics; the code confines nothing).
    ///
    /// The end points are computed in the step's own f32 operations, which are monotone.
    fn reward_bounds(&self) -> (f32, f32) {
        let worst = |forward: f32| {
            let ctrl = CTRL_COST * ACTIONS as f32;
            let contact = CONTACT_COST * (3 * Self::reported_bodies(&self.body)) as f32;
            forward + HEALTHY_REWARD - ctrl - contact
        };
        match self.task {
            Task::Omni => (worst(0.0), HEALTHY_REWARD),
            Task::Uni | Task::Trap => {
                let (_, step) = self.motion();
                let forward = step / f64::from(DT) * (1.0 + 2f64.powi(-20));
                (
                    worst(rounding::at_most(-forward)),
                    rounding::at_least(forward) + HEALTHY_REWARD,
                )
            }
            Task::Maze => {
                let (reach, _) = self.motion();
                let dx = reach + f64::from(MAZE_TARGET[0].abs().max(MAZE_TARGET[1].abs()));
                let distance = (dx * dx + reach * reach).sqrt() * (1.0 + 2f64.powi(-20));
                (rounding::at_most(-distance), 0.0)
            }
        }
    }

    /// Bounds that follow from the code, per coordinate:
    ///
    /// * the normalised position (`ant_trap`, `ant_maze`): from the torso's reach in the
    ///   episode length from the origin ([`Articulation::motion_bounds`]);
    /// * the height: in `[0.2, 1]` (`[0.2, 5]` for `ant_maze`) at every state but the last
    ///   (the reset lifts the ant so its lowest point touches the ground, which puts the
    ///   torso centre between its radius 0.25 and 0.93, the legs' greatest depth
    ///   `0.6 √2` plus the foot radius), and the last state at most one step's move
    ///   outside;
    /// * the quaternion: `±1` widened by `2^-20`, as Rapier normalises the rotation at
    ///   every integration and continuous collision detection interpolates it with a
    ///   normalised lerp (the reset rotation is the identity);
    /// * the joint angles: `2 atan2(·, ·)`, within `±2π` (`libm`'s `atan2f` returns at most
    ///   the f32 `π`);
    /// * the velocities: unbounded (Rapier's speed cap is applied before later solver
    ///   passes change the velocities);
    /// * the contact block: clipped to `[−1, 1]`.
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        use std::f32::consts::TAU;
        low.fill(f32::NEG_INFINITY);
        high.fill(f32::INFINITY);
        let (reach, step) = self.motion();
        let mut k = 0;
        if let Some((offset, scale)) = self.task.position_observation() {
            for i in 0..2 {
                let (o, s) = (f64::from(offset[i]), f64::from(scale[i]));
                let widen = 1.0 + 2f64.powi(-20);
                low[i] = rounding::at_most((-reach - o) / s * widen);
                high[i] = rounding::at_least((reach - o) / s * widen);
            }
            k = 2;
        }
        let top = if self.task == Task::Maze { 5.0 } else { 1.0 };
        low[k] = rounding::at_most(0.2 - step);
        high[k] = rounding::at_least(top + step);
        low[k + 1..k + 5].fill(-1.0 - QUATERNION_SLACK);
        high[k + 1..k + 5].fill(1.0 + QUATERNION_SLACK);
        low[k + 5..k + 5 + ACTIONS].fill(-TAU);
        high[k + 5..k + 5 + ACTIONS].fill(TAU);
        if self.contact_forces {
            low[k + OBS..].fill(-1.0);
            high[k + OBS..].fill(1.0);
        }
    }

    fn position(&self) -> Option<[f32; 2]> {
        let p = self.torso_position();
        Some([p.x, p.y])
    }

    fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])> {
        Some(self.task.position_bounds())
    }

    /// The torso's reach from the origin in the episode length
    /// ([`Articulation::motion_bounds`]; 20 km for 1000 steps), not
    /// [`Environment::position_bounds`]: the position is not clipped to that box, and an
    /// ant running at 0.6 m/s leaves `[−30, 30]` within 1000 steps.
    fn position_range(&self) -> Option<([f32; 2], [f32; 2])> {
        let reach = rounding::at_least(self.motion().0);
        Some(([-reach; 2], [reach; 2]))
    }

    fn feet(&self) -> usize {
        self.body.feet()
    }

    fn feet_contact(&self, out: &mut [f32]) {
        self.body.feet_contact(out);
    }
}

#[cfg(test)]
mod tests;
