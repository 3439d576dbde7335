//! The planar biped `walker2d_uni` of brax v1 on Rapier (QDax's `walker2d_uni` task).
//!
//! # The robot
//! Seven bodies and six hinges in the `xz` plane, the numbers of brax v1's `walker2d.py`:
//!
//! * torso: capsule of radius 0.05 and length 0.5 (caps included) along `z`, mass
//!   3.6651914;
//! * per leg, right then left: thigh (capsule radius 0.05, length 0.55, its centre 0.225
//!   below the hip, mass 4.0578904), leg (capsule radius 0.04, length 0.58, mass
//!   2.7813568; the knee 0.45 below the hip and 0.25 above the leg's centre) and foot
//!   (capsule radius 0.06, length 0.32 along `x`, mass 3.1667254; the ankle 0.25 below the
//!   leg's centre, the foot's centre 0.1 in front of it);
//! * every body has principal inertia `(1, 1, 1)`; every body is constrained to the `xz`
//!   plane (brax's `frozen` position `y` and rotations `x`, `z`), so brax's `y` offsets of
//!   the foot frame, which change nothing in the plane, are left out;
//! * hinges about `−y`: hip and knee limits −150°…0°, ankle ±45°, no joint damping, torque
//!   actuators of strength 100; every body touches the ground (friction 0.9487); gravity
//!   −9.81 along `z`; body angular damping 0.05.
//!
//! Actions are in `[−1, 1]⁶`: right hip, knee, ankle, then left hip, knee, ankle. One
//! action lasts `dt = 0.008` s, simulated as [`SUBSTEPS`] Rapier steps with
//! [`SOLVER_ITERATIONS`] solver iterations each.
//!
//! # Reset
//! The torso at height 1.19 upright, all joint angles 0 plus noise `U(−0.005, 0.005)`,
//! joint velocities `U(−0.005, 0.005)`, drawn from the reset seed.
//!
//! # Observation (17)
//! Torso height `z`; torso pitch `asin(2(xz + wy))` of its quaternion (brax's Tait-Bryan
//! `y` angle); the six joint angles; torso velocity along `x` and `z`; torso angular
//! velocity about `y`; the six joint angular velocities.
//!
//! # Reward and termination
//! Forward velocity `(x' − x)/dt` + 1 (healthy) − 10⁻³ Σ a². The episode ends when the
//! torso height leaves `[0.7, 2.0]` or the pitch leaves `[−1, 1]`. Default episode length
//! 1000.
//!
//! # Descriptor
//! Two feet (right, left); a foot touches when a contact pushed it (a non-zero contact
//! impulse) in one of the action's Rapier steps ([`Articulation::feet_contact`]).

use rapier3d::prelude::{Pose, SharedShape, Vector};

use super::articulation::{Articulation, Builder, HingeSpec, Part, Physics};
use super::{Environment, Interface, Step};
use crate::kernels::rounding;

/// Registry name.
pub const NAME: &str = "walker2d_uni";
/// Default episode length.
pub const DEFAULT_EPISODE_LENGTH: u32 = 1000;
/// Time between two actions (s).
pub const DT: f32 = 0.008;
/// Default Rapier steps per action.
pub const SUBSTEPS: u32 = 1;
/// Default Rapier solver iterations per step.
pub const SOLVER_ITERATIONS: usize = 4;
/// Torque of action 1 (N·m).
pub const STRENGTH: f32 = 100.0;
/// Scale of the uniform reset noise on joint angles and velocities.
pub const RESET_NOISE: f32 = 5e-3;
/// Reset height of the torso.
pub const TORSO_HEIGHT: f32 = 1.19;

const OBS: usize = 17;
const ACTIONS: usize = 6;
const LOW: [f32; ACTIONS] = [-1.0; ACTIONS];
const HIGH: [f32; ACTIONS] = [1.0; ACTIONS];
const TORSO: usize = 0;
const CTRL_COST: f32 = 1e-3;
const HEALTHY_REWARD: f32 = 1.0;

/// The walker's physics: actions of [`DT`] simulated as [`SUBSTEPS`] Rapier steps of
/// [`SOLVER_ITERATIONS`] iterations, gravity −9.81, friction 0.9487, angular damping 0.05,
/// planar.
pub fn physics() -> Physics {
    Physics {
        control_dt: DT,
        substeps: SUBSTEPS,
        solver_iterations: SOLVER_ITERATIONS,
        gravity: -9.81,
        friction: 0.948_683_3,
        angular_damping: 0.05,
        planar: true,
    }
}

/// The walker.
pub struct Walker2d {
    episode_length: u32,
    body: Articulation,
}

impl std::fmt::Debug for Walker2d {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Walker2d")
            .field("episode_length", &self.episode_length)
            .finish_non_exhaustive()
    }
}

/// A capsule along `z` of total length `length` (caps included) centred at height `z` in
/// the body frame.
fn capsule_z(length: f32, radius: f32, z: f32) -> Part {
    Part {
        shape: SharedShape::capsule_z(0.5 * length - radius, radius),
        pose: Pose::translation(0.0, 0.0, z),
    }
}

impl Walker2d {
    /// The walker with episodes of `episode_length` steps, simulated with `physics` (see
    /// [`physics`] for the walker's).
    pub fn new(episode_length: u32, physics: Physics) -> Self {
        let mut b = Builder::new(physics);
        b.ground();
        let torso = b.body(3.665_191_4, 1.0, &[capsule_z(0.5, 0.05, 0.0)]);
        let axis = Vector::new(0.0, -1.0, 0.0);
        let hip_knee = [-150f32.to_radians(), 0.0];
        let ankle = [-45f32.to_radians(), 45f32.to_radians()];
        for _leg in 0..2 {
            let thigh = b.body(4.057_890_4, 1.0, &[capsule_z(0.55, 0.05, -0.225)]);
            let leg = b.body(2.781_356_8, 1.0, &[capsule_z(0.58, 0.04, 0.0)]);
            let foot = b.body(
                3.166_725_4,
                1.0,
                &[Part {
                    shape: SharedShape::capsule_x(0.16 - 0.06, 0.06),
                    pose: Pose::translation(-0.1, 0.0, -0.1),
                }],
            );
            b.foot(foot);
            let hinge = |parent, child, parent_z: f32, child_offset: Vector, limits| HingeSpec {
                parent,
                child,
                parent_offset: Vector::new(0.0, 0.0, parent_z),
                child_offset,
                axis,
                limits,
                strength: STRENGTH,
                damping: 0.0,
            };
            b.hinge(hinge(torso, thigh, -0.2, Vector::ZERO, hip_knee));
            b.hinge(hinge(
                thigh,
                leg,
                -0.45,
                Vector::new(0.0, 0.0, 0.25),
                hip_knee,
            ));
            b.hinge(hinge(leg, foot, -0.25, Vector::new(-0.2, 0.0, -0.1), ankle));
        }
        Self {
            episode_length,
            body: b.build(),
        }
    }

    /// The simulated bodies (torso 0, then thigh, leg and foot of the right and left leg).
    pub fn articulation(&self) -> &Articulation {
        &self.body
    }

    /// The torso's pitch, brax's Tait-Bryan `y` angle.
    pub fn pitch(&self) -> f32 {
        let q = self.body.body(TORSO).rotation();
        libm::asinf((2.0 * (q.x * q.z + q.w * q.y)).clamp(-1.0, 1.0))
    }

    /// [`Articulation::motion_bounds`] of the torso over an episode: its reset position is
    /// within 2 of the origin in every coordinate.
    fn motion(&self) -> (f64, f64) {
        self.body.motion_bounds(2.0, self.episode_length)
    }

    fn observe(&self, obs: &mut [f32]) {
        let torso = self.body.body(TORSO);
        obs[0] = torso.translation().z;
        obs[1] = self.pitch();
        for j in 0..ACTIONS {
            obs[2 + j] = self.body.angle(j);
            obs[11 + j] = self.body.angular_velocity(j);
        }
        let v = torso.linvel();
        obs[8] = v.x;
        obs[9] = v.z;
        obs[10] = torso.angvel().y;
    }
}

impl Environment for Walker2d {
    fn interface(&self) -> Interface<'_> {
        Interface::new(NAME, OBS, &LOW, &HIGH, self.episode_length)
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let root = Pose::translation(0.0, 0.0, TORSO_HEIGHT);
        self.body
            .reset_with_noise(seed, root, &[0.0; ACTIONS], RESET_NOISE, None);
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let x_before = self.body.body(TORSO).translation().x;
        self.body.step(action);
        self.observe(obs);
        let p = self.body.body(TORSO).translation();
        let ctrl = CTRL_COST * action.iter().map(|a| a * a).sum::<f32>();
        let reward = (p.x - x_before) / DT + HEALTHY_REWARD - ctrl;
        let pitch = obs[1];
        let healthy = (0.7..=2.0).contains(&p.z) && (-1.0..=1.0).contains(&pitch);
        Step {
            reward,
            done: !healthy,
        }
    }

    /// QDax's reward offset of `walker2d_uni`, its experimentally determined minimum.
    fn min_reward_per_step(&self) -> f32 {
        -1.413
    }

    /// The forward velocity is at most the torso's largest move in a step
    /// ([`Articulation::motion_bounds`]: Rapier's 400 m/s speed cap) over `dt` in
    /// magnitude; plus the healthy reward 1, minus the control cost, at most `10⁻³ · 6`
    /// (all actions at ±1). The end points are computed in the step's own f32
    /// operations, which are monotone.
    fn reward_bounds(&self) -> (f32, f32) {
        let (_, step) = self.motion();
        let forward = step / f64::from(DT) * (1.0 + 2f64.powi(-20));
        let ctrl = CTRL_COST * ACTIONS as f32;
        (
            rounding::at_most(-forward) + HEALTHY_REWARD - ctrl,
            rounding::at_least(forward) + HEALTHY_REWARD,
        )
    }

    /// The height is in `[0.7, 2]` at every state but the last (the reset puts the torso at
    /// 1.19) and at most one step's move ([`Articulation::motion_bounds`]) outside at the
    /// last; the pitch is `asin` of a value clamped to `[−1, 1]`, within `±π/2` (`libm`'s
    /// `asinf` returns at most the f32 `π/2`); joint angles are `2 atan2(·, ·)`, within
    /// `±2π`. The velocities are unbounded (Rapier's speed cap is applied before later
    /// solver passes change them).
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        use std::f32::consts::{FRAC_PI_2, TAU};
        low.fill(f32::NEG_INFINITY);
        high.fill(f32::INFINITY);
        let (_, step) = self.motion();
        low[0] = rounding::at_most(0.7 - step);
        high[0] = rounding::at_least(2.0 + step);
        low[1] = -FRAC_PI_2;
        high[1] = FRAC_PI_2;
        low[2..2 + ACTIONS].fill(-TAU);
        high[2..2 + ACTIONS].fill(TAU);
    }

    fn feet(&self) -> usize {
        self.body.feet()
    }

    fn feet_contact(&self, out: &mut [f32]) {
        self.body.feet_contact(out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed;
    use rand::Rng;

    fn walker() -> Walker2d {
        Walker2d::new(DEFAULT_EPISODE_LENGTH, physics())
    }

    #[test]
    fn rapier_caps_the_torso_speed_that_bounds_the_reward() {
        let mut env = Walker2d::new(30, physics());
        let mut obs = vec![0.0; OBS];
        env.reset(0, &mut obs);
        env.body.add_force(TORSO, Vector::new(1e9, 0.0, 0.0));
        let (_, step) = env.motion();
        let (low, high) = env.reward_bounds();
        let mut fastest = 0.0f32;
        for _ in 0..30 {
            let before = env.body.body(TORSO).translation();
            let s = env.step(&[1.0; ACTIONS], &mut obs);
            let d = env.body.body(TORSO).translation() - before;
            assert!(f64::from(d.x.abs().max(d.z.abs())) <= step, "{d:?} {step}");
            fastest = fastest.max(d.x.abs());
            assert!(
                low <= s.reward && s.reward <= high,
                "{low} {} {high}",
                s.reward
            );
        }
        assert!(fastest > 0.9 * 400.0 * DT, "{fastest}");
    }

    #[test]
    fn zero_action_walker_falls_and_terminates_within_the_episode() {
        let mut env = walker();
        let mut obs = vec![0.0; OBS];
        for seed in [0, 1, 2] {
            env.reset(seed, &mut obs);
            assert_eq!(obs[0], TORSO_HEIGHT);
            let mut feet = [0.0; 2];
            let (mut done_at, mut standing) = (None, 0u32);
            for t in 0..DEFAULT_EPISODE_LENGTH {
                let step = env.step(&[0.0; ACTIONS], &mut obs);
                env.feet_contact(&mut feet);
                assert!(feet.iter().all(|&f| f == 0.0 || f == 1.0), "{feet:?}");
                standing += u32::from(feet == [1.0, 1.0]);
                if step.done {
                    done_at = Some(t);
                    break;
                }
            }
            let t = done_at.expect("a walker without torques must fall");
            // Both feet stand on the ground (the ground pushes them) while the walker
            // collapses on its knees, but for a few steps (the reset pose settling, the
            // fall shifting the weight).
            assert!(
                standing >= t * 9 / 10,
                "seed {seed}: {standing} of {t} steps"
            );
            assert!(
                t > 20,
                "seed {seed}: fell at once ({t} steps), unstable solver?"
            );
            assert!(obs[0] < 0.7 || obs[1].abs() > 1.0, "{obs:?}");
        }
    }

    #[test]
    fn random_actions_stay_planar_finite_and_within_limits() {
        let mut env = walker();
        let mut obs = vec![0.0; OBS];
        let mut rng = seed::rng(11);
        let limits = [
            [-150f32.to_radians(), 0.0],
            [-150f32.to_radians(), 0.0],
            [-45f32.to_radians(), 45f32.to_radians()],
        ];
        let mut a = [0.0; ACTIONS];
        let mut steps = 0;
        for seed in 0..20 {
            env.reset(seed, &mut obs);
            for _ in 0..DEFAULT_EPISODE_LENGTH {
                a.iter_mut().for_each(|x| *x = rng.random_range(-1.0..=1.0));
                let step = env.step(&a, &mut obs);
                steps += 1;
                assert!(obs.iter().all(|v| v.is_finite()), "{obs:?}");
                for j in 0..ACTIONS {
                    let [low, high] = limits[j % 3];
                    let angle = obs[2 + j];
                    assert!(
                        (low - 0.1..=high + 0.1).contains(&angle),
                        "joint {j} at {angle}"
                    );
                }
                for i in 0..7 {
                    let body = env.articulation().body(i);
                    let q = body.rotation();
                    assert_eq!((body.translation().y, q.x, q.z), (0.0, 0.0, 0.0));
                }
                if step.done {
                    break;
                }
            }
        }
        assert!(
            steps > 20 * 10,
            "episodes end too early: {steps} steps in 20"
        );
    }

    #[test]
    fn episodes_are_reproducible() {
        let run = |env: &mut Walker2d, seed| {
            let mut obs = vec![0.0; OBS];
            env.reset(seed, &mut obs);
            let mut out = obs.clone();
            let mut rng = seed::rng(3);
            for _ in 0..100 {
                let a: Vec<f32> = (0..ACTIONS).map(|_| rng.random_range(-1.0..=1.0)).collect();
                let done = env.step(&a, &mut obs).done;
                out.extend_from_slice(&obs);
                if done {
                    break;
                }
            }
            out.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
        };
        let mut env = walker();
        let first = run(&mut env, 4);
        assert_ne!(first, run(&mut env, 5));
        assert_eq!(first, run(&mut env, 4));
        assert_eq!(first, run(&mut walker(), 4));
    }
}
