//! PointMaze: a point in the square `[-1, 1]^2` with two walls, reproducing QDax 0.5.0.
//!
//! This is the `PointMaze` of QDax 0.5.0 (`qdax/tasks/brax/v1/envs/pointmaze.py`, default
//! constructor), computed in `f32` with the same operations in the same order as the
//! program XLA compiles from it, so that positions, rewards and done flags agree with QDax
//! (jax 0.5, float32, CPU) bit for bit on the recorded trajectories. Two XLA rewrites
//! matter for the last bit: a division by the constant 10 becomes a multiplication by
//! `0.1f32`, and a multiplication followed by an addition is fused into one correctly
//! rounded multiply-add. So the move is `fma(clip(a), 0.1, x_old)`, the reward
//! `-sqrt(fma(dx, dx, dy * dy))`, and the wall crossing `fma((c - y_old) / (y - y_old),
//! x - x_old, x_old)`. Fused multiply-adds use `libm::fmaf`, identical on every machine.
//!
//! * Observation: the position `(x, y)`. Action: a displacement in `[-1, 1]^2`, clipped to
//!   that box and divided by 10.
//! * Reset: `x = U(-1, 1) / 10`, `y = U(-1, -0.7)`, drawn from [`crate::seed::rng`].
//! * Walls: a lower wall at `y = -0.5` covering `x >= -0.5` and an upper wall at `y = 0.2`
//!   covering `x <= 0.5`, each of height 0.01. After a move, the lower then the upper wall
//!   rule is applied to `y`, then both coordinates are clamped to the arena.
//! * Reward: minus the Euclidean distance to the goal centre `(-0.5, 0.8)`.
//! * Done: when the position lies in the goal square of side 0.1 (bounds inclusive).
//!
//! # Why a closed form and not a physics engine
//!
//! QDax's PointMaze is not physically simulated: its wall rule is itself a closed form.
//! It finds where the segment from the old to the new position crosses a wall's line,
//! `x_hit = (wall_y - y_old) / (y - y_old) * (x - x_old) + x_old`, and snaps `y` onto a
//! wall face when the conditions hold, leaving `x` untouched. Those conditions are
//! asymmetric and partly surprising: the two faces of a wall use different thresholds
//! (`wall_y` from one side, `wall_y + 0.01` from the other), the upper wall's rule reads
//! the `y` already corrected by the lower wall, a move that does not change `y` makes
//! `x_hit` NaN or infinite and every comparison with NaN is false, and the clamp to the
//! arena comes only after both rules. A Rapier collider with a query pipeline would stop
//! the point on first contact, slide it along the face, and treat both faces alike, so its
//! trajectories would drift from QDax's within a few steps of the first contact. Results
//! (archives, QD scores) are only comparable with the literature if the dynamics match
//! exactly, so the rule is written out as QDax states it.
//!
//! Constants are computed in `f64` and then rounded to `f32`, as jax does with Python
//! floats combined with float32 arrays.

use rand::Rng;

use super::{Environment, Interface, Step};
use crate::seed;

/// Registry name.
pub const NAME: &str = "point_maze";
/// Default number of steps of an episode.
pub const DEFAULT_EPISODE_LENGTH: u32 = 200;
/// Lowest reward of a step: minus the distance from the goal centre to the farthest
/// corner `(1, -1)`, `sqrt(1.5^2 + 1.8^2)`, rounded down.
pub const MIN_REWARD_PER_STEP: f32 = -2.3431;

const X_MIN: f32 = -1.0;
const X_MAX: f32 = 1.0;
const Y_MIN: f32 = -1.0;
const Y_MAX: f32 = 1.0;
/// `1 / scale_action_space` (10), as XLA rewrites the division.
const INV_SCALE_ACTION: f32 = 0.1;

const ZONE_WIDTH: f64 = 0.1;
/// Goal centre, x (`x_min + 0.5`).
const ZONE_X: f64 = -1.0 + 0.5;
/// Goal centre, y (`y_max - 0.2`).
const ZONE_Y: f64 = 1.0 + -0.2;

const WALL_HEIGHT: f64 = 0.01;
/// `(x_max - x_min) * 0.75`.
const WALL_WIDTH: f64 = (1.0 - -1.0) * 0.75;
const UPPER_WALL_Y: f64 = 0.2;
const LOWER_WALL_Y: f64 = -0.5;

const LOWER_Y: f32 = LOWER_WALL_Y as f32;
const LOWER_Y_TOP: f32 = (LOWER_WALL_Y + WALL_HEIGHT) as f32;
/// The lower wall spans `x >= x_max - wall_width`.
const LOWER_X_FROM: f32 = (1.0 - WALL_WIDTH) as f32;
const UPPER_Y: f32 = UPPER_WALL_Y as f32;
const UPPER_Y_TOP: f32 = (UPPER_WALL_Y + WALL_HEIGHT) as f32;
/// The upper wall spans `x <= x_min + wall_width`.
const UPPER_X_TO: f32 = (-1.0 + WALL_WIDTH) as f32;

const GOAL_X: f32 = ZONE_X as f32;
const GOAL_Y: f32 = ZONE_Y as f32;
const GOAL_X_LOW: f32 = (ZONE_X - ZONE_WIDTH / 2.0) as f32;
const GOAL_X_HIGH: f32 = (ZONE_X + ZONE_WIDTH / 2.0) as f32;
const GOAL_Y_LOW: f32 = (ZONE_Y - ZONE_WIDTH / 2.0) as f32;
const GOAL_Y_HIGH: f32 = (ZONE_Y + ZONE_WIDTH / 2.0) as f32;

const ACTION_LOW: [f32; 2] = [-1.0, -1.0];
const ACTION_HIGH: [f32; 2] = [1.0, 1.0];

/// The QDax PointMaze (see the module documentation).
#[derive(Debug, Clone)]
pub struct PointMaze {
    episode_length: u32,
    position: [f32; 2],
    in_goal: bool,
}

impl PointMaze {
    /// A maze whose episodes last at most `episode_length` steps, positioned at the origin
    /// until the first [`Environment::reset`].
    pub fn new(episode_length: u32) -> Self {
        Self {
            episode_length,
            position: [0.0, 0.0],
            in_goal: false,
        }
    }

    /// Moves the point to `position` (as QDax's tests overwrite the observation) and clears
    /// the goal flag. Subsequent steps start from there.
    pub fn set_position(&mut self, position: [f32; 2]) {
        self.position = position;
        self.in_goal = false;
    }

    /// Applies one action to the current position and returns the step outcome; the slice
    /// form is [`Environment::step`].
    pub fn step_xy(&mut self, action: [f32; 2]) -> Step {
        let [x_old, y_old] = self.position;
        let ax = action[0].clamp(ACTION_LOW[0], ACTION_HIGH[0]);
        let ay = action[1].clamp(ACTION_LOW[1], ACTION_HIGH[1]);
        let x = libm::fmaf(ax, INV_SCALE_ACTION, x_old);
        let y = libm::fmaf(ay, INV_SCALE_ACTION, y_old);
        let y = collision_lower_wall(y, y_old, x, x_old);
        let y = collision_upper_wall(y, y_old, x, x_old);
        let x = x.clamp(X_MIN, X_MAX);
        let y = y.clamp(Y_MIN, Y_MAX);
        let dx = x - GOAL_X;
        let dy = y - GOAL_Y;
        let reward = -libm::fmaf(dx, dx, dy * dy).sqrt();
        let in_goal = in_zone(x, y);
        self.position = [x, y];
        self.in_goal = in_goal;
        Step {
            reward,
            done: in_goal,
        }
    }
}

/// QDax `_collision_lower_wall`, condition for condition.
// The comparisons mirror QDax's source term for term.
#[allow(clippy::manual_range_contains)]
#[inline]
fn collision_lower_wall(y: f32, y_old: f32, x: f32, x_old: f32) -> f32 {
    let x_hitting_wall = libm::fmaf((LOWER_Y - y_old) / (y - y_old), x - x_old, x_old);
    let x_contact = x_hitting_wall >= LOWER_X_FROM;
    let mut new_y = y;
    // From below.
    if y_old <= LOWER_Y && LOWER_Y < y && x_contact {
        new_y = LOWER_Y;
    }
    // From above (tested on the original `y`, overriding the previous update).
    if y < LOWER_Y_TOP && LOWER_Y_TOP <= y_old && y_old < UPPER_Y && x_contact {
        new_y = LOWER_Y_TOP;
    }
    new_y
}

/// QDax `_collision_upper_wall`, condition for condition.
// The comparisons mirror QDax's source term for term.
#[allow(clippy::manual_range_contains)]
#[inline]
fn collision_upper_wall(y: f32, y_old: f32, x: f32, x_old: f32) -> f32 {
    let x_hitting_wall = libm::fmaf((UPPER_Y - y_old) / (y - y_old), x - x_old, x_old);
    let x_contact = x_hitting_wall <= UPPER_X_TO;
    let mut new_y = y;
    // From above.
    if y_old >= UPPER_Y_TOP && UPPER_Y_TOP > y && x_contact {
        new_y = UPPER_Y_TOP;
    }
    // From below (tested on the incoming `y`, overriding the previous update).
    if y > UPPER_Y && UPPER_Y >= y_old && y_old > LOWER_Y && x_contact {
        new_y = UPPER_Y;
    }
    new_y
}

/// QDax `_in_zone`: inside the goal square, bounds inclusive.
// The comparisons mirror QDax's source term for term.
#[allow(clippy::manual_range_contains)]
#[inline]
fn in_zone(x: f32, y: f32) -> bool {
    GOAL_X_LOW <= x && x <= GOAL_X_HIGH && GOAL_Y_LOW <= y && y <= GOAL_Y_HIGH
}

impl Environment for PointMaze {
    fn interface(&self) -> Interface<'_> {
        Interface::new(NAME, 2, &ACTION_LOW, &ACTION_HIGH, self.episode_length)
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let mut rng = seed::rng(seed);
        let x = rng.random_range(X_MIN..X_MAX) / 10.0;
        let y = rng.random_range(Y_MIN..-0.7f32);
        self.set_position([x, y]);
        obs.copy_from_slice(&self.position);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let step = self.step_xy([action[0], action[1]]);
        obs.copy_from_slice(&self.position);
        step
    }

    fn min_reward_per_step(&self) -> f32 {
        MIN_REWARD_PER_STEP
    }

    /// Minus a distance, so at most 0; at least [`MIN_REWARD_PER_STEP`], the farthest
    /// corner's distance rounded down (the position is clamped to the arena).
    fn reward_bounds(&self) -> (f32, f32) {
        (MIN_REWARD_PER_STEP, 0.0)
    }

    /// The arena `[-1, 1]^2`: the reset position is inside it and every step clamps both
    /// coordinates to it.
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        low.copy_from_slice(&[X_MIN, Y_MIN]);
        high.copy_from_slice(&[X_MAX, Y_MAX]);
    }

    fn position(&self) -> Option<[f32; 2]> {
        Some(self.position)
    }

    fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])> {
        Some(([X_MIN, Y_MIN], [X_MAX, Y_MAX]))
    }

    /// The arena, as for the observation (the position is the observation).
    fn position_range(&self) -> Option<([f32; 2], [f32; 2])> {
        self.position_bounds()
    }

    fn reached_goal(&self) -> Option<bool> {
        Some(self.in_goal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_is_within_bounds_and_deterministic() {
        let mut env = PointMaze::new(DEFAULT_EPISODE_LENGTH);
        let mut a = [0.0f32; 2];
        let mut b = [0.0f32; 2];
        let mut distinct = std::collections::HashSet::new();
        for s in 0..2000u64 {
            env.reset(s, &mut a);
            assert!((-0.1..0.1).contains(&a[0]), "x {}", a[0]);
            assert!((-1.0..-0.7).contains(&a[1]), "y {}", a[1]);
            assert_eq!(env.reached_goal(), Some(false));
            env.reset(s, &mut b);
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
            distinct.insert(a.map(f32::to_bits));
        }
        assert!(distinct.len() > 1990);
    }

    #[test]
    fn constants_match_qdax_geometry() {
        assert_eq!(LOWER_X_FROM, -0.5);
        assert_eq!(UPPER_X_TO, 0.5);
        assert_eq!(GOAL_X, -0.5);
        assert_eq!(GOAL_Y, 0.8f32);
        assert_eq!(GOAL_X_LOW, -0.55f32);
        assert_eq!(GOAL_Y_HIGH, 0.85f32);
        assert_eq!(LOWER_Y_TOP, -0.49f32);
        let farthest = (1.5f64 * 1.5 + 1.8 * 1.8).sqrt() as f32;
        assert!(MIN_REWARD_PER_STEP <= -farthest + 1e-4 && MIN_REWARD_PER_STEP >= -farthest - 1e-3);
    }

    #[test]
    fn walls_block_and_gaps_pass() {
        let mut env = PointMaze::new(DEFAULT_EPISODE_LENGTH);
        env.set_position([0.2, -0.55]);
        env.step_xy([0.0, 1.0]);
        assert_eq!(env.position, [0.2, LOWER_Y]);
        env.set_position([-0.8, -0.55]);
        env.step_xy([0.0, 1.0]);
        assert!(env.position[1] > LOWER_Y);
        env.set_position([-0.2, 0.25]);
        env.step_xy([0.0, -1.0]);
        assert_eq!(env.position, [-0.2, UPPER_Y_TOP]);
        env.set_position([0.9, -0.9]);
        env.step_xy([5.0, -5.0]);
        assert_eq!(env.position, [1.0, -1.0]);
    }

    #[test]
    fn goal_sets_done_and_reward_is_zero_at_centre() {
        let mut env = PointMaze::new(DEFAULT_EPISODE_LENGTH);
        env.set_position([-0.5, 0.7]);
        let s = env.step_xy([0.0, 1.0]);
        assert!(s.done);
        assert!(s.reward.abs() < 1e-6);
        assert_eq!(env.reached_goal(), Some(true));
    }
}
