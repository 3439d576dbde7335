//! SquareMaze: a particle in a procedural `n × n` maze (thesis Section 6.3.5, after
//! \[FG23\]), with the walls as Rapier colliders.
//!
//! * Maze: the square `[0, n]²` is parcelled into `n × n` unit cells; cell `(i, j)`
//!   (row `i`, column `j`) is `[i, i + 1] × [j, j + 1]`. Walls are knocked down by an
//!   iterative randomised depth-first search from the start cell `(0, 0)`: the newest
//!   visited cell picks a uniformly random unvisited neighbour (in the order up, down,
//!   left, right), the wall between them is knocked down and the neighbour becomes the
//!   newest cell; a cell without unvisited neighbours is popped. The result is a spanning
//!   tree of the cells (exactly `n² − 1` walls knocked down, every cell reachable). The
//!   draws come from [`crate::seed::rng`]`(maze_seed)` (ChaCha8), so a maze seed gives the
//!   same maze on every machine. The episode's reset seed is not used: the maze and the
//!   start are fixed by the configuration.
//! * Coordinates: as in the thesis' action example, coordinate 0 is vertical (the row,
//!   growing downwards) and coordinate 1 horizontal (the column, growing to the right),
//!   both in cell units: one unit is one cell. [`Environment::position`] is this position
//!   in `[0, n]²` ([`Environment::position_bounds`]), so `final_xy` works as with
//!   PointMaze. The observation is the same position rescaled to `[-1, 1]²`
//!   (`2 p / n − 1`), so that the occupancy descriptor's `tanh` does not saturate.
//! * Start: the middle of the upper-left cell, `(0.5, 0.5)`.
//! * Goal: the lower-right cell `(n − 1, n − 1)`, the cell opposite the start. The
//!   episode is done when the particle is in that cell (`p ≥ n − 1` in both coordinates);
//!   distances are measured to its centre `(n − 0.5, n − 0.5)`.
//! * Action: two values, each capped to `[-0.5, 0.5]` (NaN counts as 0). The move is
//!   resolved as two axis moves, the coordinate with the larger magnitude first (on a
//!   tie, coordinate 0 first): the action `(0.4, 0.2)` moves 0.4 vertically, then 0.2
//!   horizontally. Each axis move casts a ray through the Rapier query pipeline; when it
//!   hits a wall, the particle stops 0.1 before the wall's centre plane (or stays put if
//!   it is already closer), otherwise it moves the full length.
//! * Reward: `(‖p_t − g‖ − ‖p_{t+1} − g‖) / ‖g − s‖` with `g` the goal centre and `s` the
//!   start, so the rewards of an episode telescope to `1 − ‖p_end − g‖ / ‖g − s‖ ≤ 1`.
//! * Episode length: [`default_episode_length`]`(n) = 4 n²` steps (144, 256 and 400 for
//!   `n` = 6, 8 and 10). The longest possible path through a perfect maze visits all `n²`
//!   cells, and an unobstructed traversal of a cell takes two moves of 0.5, so `2 n²`
//!   steps suffice for any maze at full speed; the factor 2 leaves room for detours.
//!
//! # Walls in Rapier
//!
//! Walls are fixed cuboids in the plane `z = 0` (world x = coordinate 0, world y =
//! coordinate 1), [`WALL_HALF_THICKNESS`] thick on either side of a cell boundary and
//! reaching over the corners so that no gap is left; the outer boundary is walled like any
//! closed cell side. The collider set and its BVH are built once per maze (in
//! [`SquareMaze::new`]); [`Environment::reset`] only moves the particle, and
//! [`Environment::step`] borrows the query pipeline without allocating. Rapier is built
//! with `enhanced-determinism` (libm maths), so the queries agree across machines.
//! Rapier 3-D is used rather than 2-D so that the project has one physics crate for this
//! and the 3-D locomotion environments.

use rand::Rng;
use rapier3d::prelude::{
    BroadPhaseBvh, ColliderBuilder, ColliderSet, IntegrationParameters, NarrowPhase, QueryFilter,
    Ray, RigidBodySet, Vector,
};

use super::{EnvError, Environment, Interface, ParameterProblem, Step};
use crate::kernels::rounding;
use crate::seed;

/// Registry name.
pub const NAME: &str = "square_maze";
/// Default maze size `n`.
pub const DEFAULT_SIZE: u32 = 6;
/// Smallest maze size.
pub const MIN_SIZE: u32 = 2;
/// Largest maze size (`n²` cells, each with up to four wall colliders).
pub const MAX_SIZE: u32 = 100;
/// Default maze seed.
pub const DEFAULT_SEED: u64 = 0;
/// Largest magnitude of each action coordinate.
pub const MAX_ACTION: f32 = 0.5;
/// A blocked move stops this far before the wall.
pub const STOP_DISTANCE: f32 = 0.1;
/// Half the thickness of a wall collider.
pub const WALL_HALF_THICKNESS: f32 = 0.01;

const ACTION_LOW: [f32; 2] = [-MAX_ACTION, -MAX_ACTION];
const ACTION_HIGH: [f32; 2] = [MAX_ACTION, MAX_ACTION];

/// Default episode length of a maze of size `n`: `4 n²` (see the module documentation).
pub fn default_episode_length(n: u32) -> u32 {
    4 * n * n
}

/// The wall layout of an `n × n` maze.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Maze {
    n: usize,
    /// `open_down[i * n + j]`: no wall between cells `(i, j)` and `(i + 1, j)`.
    open_down: Vec<bool>,
    /// `open_right[i * n + j]`: no wall between cells `(i, j)` and `(i, j + 1)`.
    open_right: Vec<bool>,
}

impl Maze {
    /// Carves an `n × n` maze by randomised depth-first search from `seed`.
    pub fn generate(n: usize, seed: u64) -> Self {
        let mut maze = Self {
            n,
            open_down: vec![false; n * n],
            open_right: vec![false; n * n],
        };
        let mut rng = seed::rng(seed);
        let mut visited = vec![false; n * n];
        let mut stack = vec![(0usize, 0usize)];
        visited[0] = true;
        let mut options = Vec::with_capacity(4);
        while let Some(&(i, j)) = stack.last() {
            options.clear();
            if i > 0 && !visited[(i - 1) * n + j] {
                options.push((i - 1, j));
            }
            if i + 1 < n && !visited[(i + 1) * n + j] {
                options.push((i + 1, j));
            }
            if j > 0 && !visited[i * n + j - 1] {
                options.push((i, j - 1));
            }
            if j + 1 < n && !visited[i * n + j + 1] {
                options.push((i, j + 1));
            }
            if options.is_empty() {
                stack.pop();
                continue;
            }
            let (a, b) = options[rng.random_range(0..options.len())];
            maze.knock_down((i, j), (a, b));
            visited[a * n + b] = true;
            stack.push((a, b));
        }
        maze
    }

    fn knock_down(&mut self, (i, j): (usize, usize), (a, b): (usize, usize)) {
        let n = self.n;
        if a == i {
            self.open_right[i * n + j.min(b)] = true;
        } else {
            self.open_down[i.min(a) * n + j] = true;
        }
    }

    /// The size `n`.
    pub fn size(&self) -> usize {
        self.n
    }

    /// Whether there is no wall between `(i, j)` and `(i + 1, j)`.
    pub fn is_open_down(&self, i: usize, j: usize) -> bool {
        self.open_down[i * self.n + j]
    }

    /// Whether there is no wall between `(i, j)` and `(i, j + 1)`.
    pub fn is_open_right(&self, i: usize, j: usize) -> bool {
        self.open_right[i * self.n + j]
    }

    /// Number of walls knocked down.
    pub fn open_count(&self) -> usize {
        self.open_down
            .iter()
            .chain(&self.open_right)
            .filter(|&&o| o)
            .count()
    }

    /// Wall segments as `(axis, at, from)`: a unit wall perpendicular to coordinate `axis`
    /// at `at` along it, covering `[from, from + 1]` of the other coordinate. Includes the
    /// outer boundary.
    fn walls(&self) -> Vec<(usize, usize, usize)> {
        let n = self.n;
        let mut walls = Vec::new();
        for k in 0..n {
            walls.extend([(0, 0, k), (0, n, k), (1, 0, k), (1, n, k)]);
        }
        for i in 0..n {
            for j in 0..n {
                if i + 1 < n && !self.is_open_down(i, j) {
                    walls.push((0, i + 1, j));
                }
                if j + 1 < n && !self.is_open_right(i, j) {
                    walls.push((1, j + 1, i));
                }
            }
        }
        walls
    }
}

/// The Rapier scene of a maze's walls: fixed colliders in a BVH, queried by ray casts.
struct Walls {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
}

impl Walls {
    fn new(maze: &Maze) -> Self {
        let bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut broad_phase = BroadPhaseBvh::new();
        let narrow_phase = NarrowPhase::new();
        let params = IntegrationParameters::default();
        let long_half = 0.5 + WALL_HALF_THICKNESS;
        for (axis, at, from) in maze.walls() {
            let along = from as f32 + 0.5;
            let at = at as f32;
            let (half, centre) = if axis == 0 {
                ([WALL_HALF_THICKNESS, long_half], [at, along])
            } else {
                ([long_half, WALL_HALF_THICKNESS], [along, at])
            };
            let collider = ColliderBuilder::cuboid(half[0], half[1], 0.5)
                .translation(Vector::new(centre[0], centre[1], 0.0))
                .build();
            let aabb = collider.compute_aabb();
            let handle = colliders.insert(collider);
            broad_phase.set_aabb(&params, handle, aabb);
        }
        Self {
            bodies,
            colliders,
            broad_phase,
            narrow_phase,
        }
    }

    /// Distance from `origin` along coordinate `axis` in direction `sign` (±1) to the
    /// first wall face within `max`, if any.
    fn cast(&self, origin: [f32; 2], axis: usize, sign: f32, max: f32) -> Option<f32> {
        let query = self.broad_phase.as_query_pipeline(
            self.narrow_phase.query_dispatcher(),
            &self.bodies,
            &self.colliders,
            QueryFilter::default(),
        );
        let mut dir = [0.0f32; 2];
        dir[axis] = sign;
        let ray = Ray::new(
            Vector::new(origin[0], origin[1], 0.0),
            Vector::new(dir[0], dir[1], 0.0),
        );
        query.cast_ray(&ray, max, true).map(|(_, toi)| toi)
    }
}

/// The SquareMaze environment (see the module documentation).
pub struct SquareMaze {
    episode_length: u32,
    maze: Maze,
    walls: Walls,
    position: [f32; 2],
    in_goal: bool,
    goal: [f32; 2],
    /// `1 / ‖goal − start‖`.
    inv_start_distance: f32,
}

impl std::fmt::Debug for SquareMaze {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SquareMaze")
            .field("episode_length", &self.episode_length)
            .field("maze", &self.maze)
            .field("position", &self.position)
            .finish_non_exhaustive()
    }
}

const START: [f32; 2] = [0.5, 0.5];

impl SquareMaze {
    /// The maze of size `n` carved from `maze_seed`, with episodes of at most
    /// `episode_length` steps. Fails with [`EnvError::Parameter`] (key `env.maze_size`)
    /// when `n` is outside `MIN_SIZE..=MAX_SIZE`.
    pub fn new(episode_length: u32, n: u32, maze_seed: u64) -> Result<Self, EnvError> {
        if !(MIN_SIZE..=MAX_SIZE).contains(&n) {
            return Err(EnvError::Parameter {
                key: "env.maze_size",
                problem: ParameterProblem::IntegerOutOfRange {
                    value: u64::from(n),
                    min: u64::from(MIN_SIZE),
                    max: u64::from(MAX_SIZE),
                },
            });
        }
        let maze = Maze::generate(n as usize, maze_seed);
        let walls = Walls::new(&maze);
        let g = n as f32 - 0.5;
        let start_distance = (f64::from(n) - 1.0) * std::f64::consts::SQRT_2;
        Ok(Self {
            episode_length,
            maze,
            walls,
            position: START,
            in_goal: false,
            goal: [g, g],
            inv_start_distance: (1.0 / start_distance) as f32,
        })
    }

    /// The maze layout.
    pub fn maze(&self) -> &Maze {
        &self.maze
    }

    /// Moves the particle to `position` (cell units) and clears the goal flag.
    pub fn set_position(&mut self, position: [f32; 2]) {
        self.position = position;
        self.in_goal = false;
    }

    fn goal_distance(&self, p: [f32; 2]) -> f32 {
        let d0 = p[0] - self.goal[0];
        let d1 = p[1] - self.goal[1];
        libm::sqrtf(d0 * d0 + d1 * d1)
    }

    /// One axis move of signed length `delta` along coordinate `axis`.
    fn move_axis(&mut self, axis: usize, delta: f32) {
        if delta == 0.0 {
            return;
        }
        let length = delta.abs();
        let sign = delta.signum();
        let travelled = match self
            .walls
            .cast(self.position, axis, sign, length + STOP_DISTANCE)
        {
            // Stop 0.1 before the wall's centre plane, never backwards.
            Some(toi) => (toi + WALL_HALF_THICKNESS - STOP_DISTANCE).clamp(0.0, length),
            None => length,
        };
        self.position[axis] += sign * travelled;
    }

    /// Applies one action in cell units and returns the step outcome; the slice form is
    /// [`Environment::step`].
    pub fn step_xy(&mut self, action: [f32; 2]) -> Step {
        let cap = |a: f32| {
            if a.is_nan() {
                0.0
            } else {
                a.clamp(-MAX_ACTION, MAX_ACTION)
            }
        };
        let a = [cap(action[0]), cap(action[1])];
        let before = self.goal_distance(self.position);
        let first = if a[1].abs() > a[0].abs() { 1 } else { 0 };
        self.move_axis(first, a[first]);
        self.move_axis(1 - first, a[1 - first]);
        let after = self.goal_distance(self.position);
        let corner = self.maze.n as f32 - 1.0;
        self.in_goal = self.position[0] >= corner && self.position[1] >= corner;
        Step {
            reward: (before - after) * self.inv_start_distance,
            done: self.in_goal,
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let scale = 2.0 / self.maze.n as f32;
        obs[0] = self.position[0] * scale - 1.0;
        obs[1] = self.position[1] * scale - 1.0;
    }
}

impl Environment for SquareMaze {
    fn interface(&self) -> Interface<'_> {
        Interface::new(NAME, 2, &ACTION_LOW, &ACTION_HIGH, self.episode_length)
    }

    fn reset(&mut self, _seed: u64, obs: &mut [f32]) {
        self.set_position(START);
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let step = self.step_xy([action[0], action[1]]);
        self.write_obs(obs);
        step
    }

    /// `−(largest displacement of a step) / ‖goal − start‖ = −(0.5 √2) / ((n − 1) √2)`,
    /// widened by 0.1% for rounding.
    fn min_reward_per_step(&self) -> f32 {
        (-0.5 / (self.maze.n as f64 - 1.0) * 1.001) as f32
    }

    /// `±(0.5 √2) / ((n − 1) √2)`, widened by 0.1%: a step changes the distance to the
    /// goal by at most its displacement, at most `0.5 √2` (both coordinates capped to
    /// `±0.5`); f32 rounding of the distances and the scale adds well under 0.1%.
    fn reward_bounds(&self) -> (f32, f32) {
        let max = 0.5 / (self.maze.n as f64 - 1.0) * 1.001;
        (rounding::at_most(-max), rounding::at_least(max))
    }

    /// The rewards telescope to `(d_start − d_end) / d_start` with `d_start` the
    /// start-to-goal distance `(n − 1) √2` and `0 <= d_end <= (n − 0.5) √2` (the position
    /// stays in `[0, n]²`), so a return lies in `[−0.5 / (n − 1), 1]`. Each step's
    /// distances are rounded once and reused by the next step, so the sum telescopes up to
    /// the rounding of each step's difference and scaling (at most `2^-23` of a step's
    /// largest reward each) and of the start distance and scale (`2^-22`), widened here to
    /// `2^-20` each.
    fn return_bounds(&self) -> (f32, f32) {
        let n = self.maze.n as f64;
        let per_step = 0.5 / (n - 1.0);
        let slack = 2f64.powi(-20) * (1.0 + f64::from(self.episode_length) * per_step);
        (
            rounding::at_most(-per_step - slack),
            rounding::at_least(1.0 + slack),
        )
    }

    /// `[-1, 1]²`, the rescaled position: the particle starts at `(0.5, 0.5)` and every
    /// axis move stops 0.1 before a wall's centre plane (or does not move), and the outer
    /// walls enclose `[0, n]²`, so `2 p / n − 1` stays at least `0.2 / n` inside the
    /// square, far more than its rounding.
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        low.fill(-1.0);
        high.fill(1.0);
    }

    fn position(&self) -> Option<[f32; 2]> {
        Some(self.position)
    }

    fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])> {
        let n = self.maze.n as f32;
        Some(([0.0, 0.0], [n, n]))
    }

    /// `[0, n]²`: the outer walls enclose it and moves stop 0.1 before any wall.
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

    /// Cells reachable from `(0, 0)` through open walls.
    fn reachable(maze: &Maze) -> usize {
        let n = maze.size();
        let mut seen = vec![false; n * n];
        let mut stack = vec![(0usize, 0usize)];
        seen[0] = true;
        let mut count = 0;
        while let Some((i, j)) = stack.pop() {
            count += 1;
            let mut next = Vec::new();
            if i > 0 && maze.is_open_down(i - 1, j) {
                next.push((i - 1, j));
            }
            if i + 1 < n && maze.is_open_down(i, j) {
                next.push((i + 1, j));
            }
            if j > 0 && maze.is_open_right(i, j - 1) {
                next.push((i, j - 1));
            }
            if j + 1 < n && maze.is_open_right(i, j) {
                next.push((i, j + 1));
            }
            for (a, b) in next {
                if !seen[a * n + b] {
                    seen[a * n + b] = true;
                    stack.push((a, b));
                }
            }
        }
        count
    }

    #[test]
    fn maze_is_a_spanning_tree() {
        for n in [2usize, 6, 8, 10] {
            for seed in 0..20u64 {
                let maze = Maze::generate(n, seed);
                assert_eq!(maze.open_count(), n * n - 1, "n {n} seed {seed}");
                assert_eq!(reachable(&maze), n * n, "n {n} seed {seed}");
                // No wall is opened across the outer boundary.
                for k in 0..n {
                    assert!(!maze.is_open_down(n - 1, k));
                    assert!(!maze.is_open_right(k, n - 1));
                }
            }
        }
    }

    #[test]
    fn maze_seed_determines_maze() {
        for n in [6usize, 8, 10] {
            assert_eq!(Maze::generate(n, 7), Maze::generate(n, 7));
            let distinct: std::collections::HashSet<_> = (0..20u64)
                .map(|s| {
                    let m = Maze::generate(n, s);
                    (m.open_down, m.open_right)
                })
                .collect();
            assert!(distinct.len() >= 19, "n {n}: {}", distinct.len());
        }
        // Pinned layout: the same seed gives the same maze on every machine.
        let m = Maze::generate(6, 0);
        let fingerprint: String = m
            .open_down
            .iter()
            .chain(&m.open_right)
            .map(|&o| if o { '1' } else { '0' })
            .collect();
        assert_eq!(fingerprint.len(), 72);
        assert_eq!(fingerprint, PINNED_6_0, "{fingerprint}");
    }

    /// `open_down` then `open_right` of `Maze::generate(6, 0)`, row-major.
    const PINNED_6_0: &str =
        "000101100010101001011001100101000000111010111010011110101100100110111010";

    fn env(n: u32, seed: u64) -> SquareMaze {
        SquareMaze::new(default_episode_length(n), n, seed).unwrap()
    }

    /// A maze whose cell `(0, 0)` is closed on the right, open below, found by seed.
    fn maze_with(n: u32, pred: impl Fn(&Maze) -> bool) -> SquareMaze {
        (0..1000u64)
            .map(|s| env(n, s))
            .find(|e| pred(e.maze()))
            .expect("some seed has the layout")
    }

    #[test]
    fn blocked_move_stops_before_wall() {
        // Outer wall: up from the start.
        let mut e = env(6, 0);
        e.set_position(START);
        e.step_xy([-0.5, 0.0]);
        assert!((e.position[0] - 0.1).abs() < 1e-6, "{:?}", e.position);
        assert_eq!(e.position[1], 0.5);
        // Bumping again does not move it.
        e.step_xy([-0.5, 0.0]);
        assert!((e.position[0] - 0.1).abs() < 1e-6, "{:?}", e.position);
        // Inner wall to the right of (0, 0).
        let mut e = maze_with(6, |m| !m.is_open_right(0, 0));
        e.set_position([0.5, 0.7]);
        e.step_xy([0.0, 0.5]);
        assert!((e.position[1] - 0.9).abs() < 1e-6, "{:?}", e.position);
        // Open wall: passes.
        let mut e = maze_with(6, |m| m.is_open_right(0, 0));
        e.set_position([0.5, 0.7]);
        e.step_xy([0.0, 0.5]);
        assert!((e.position[1] - 1.2).abs() < 1e-6, "{:?}", e.position);
    }

    #[test]
    fn larger_magnitude_axis_moves_first() {
        // (0, 0) open below, closed on the right; (1, 0) open on the right.
        let layout =
            |m: &Maze| m.is_open_down(0, 0) && !m.is_open_right(0, 0) && m.is_open_right(1, 0);
        let start = [0.8, 0.8];
        // Vertical first (|0.4| > |0.3|): down to 1.2 in row 1, then right freely to 1.1.
        let mut e = maze_with(6, layout);
        e.set_position(start);
        e.step_xy([0.4, 0.3]);
        assert!((e.position[0] - 1.2).abs() < 1e-6, "{:?}", e.position);
        assert!((e.position[1] - 1.1).abs() < 1e-6, "{:?}", e.position);
        // Horizontal first (|0.4| > |0.3|): right is blocked at 0.9, then down to 1.1.
        let mut e = maze_with(6, layout);
        e.set_position(start);
        e.step_xy([0.3, 0.4]);
        assert!((e.position[1] - 0.9).abs() < 1e-6, "{:?}", e.position);
        assert!((e.position[0] - 1.1).abs() < 1e-6, "{:?}", e.position);
    }

    #[test]
    fn actions_are_capped() {
        let mut e = maze_with(6, |m| m.is_open_right(0, 0) && m.is_open_right(0, 1));
        let mut obs = [0.0f32; 2];
        e.reset(0, &mut obs);
        e.step_xy([0.0, 7.0]);
        assert_eq!(e.position, [0.5, 1.0]);
        e.step_xy([0.0, f32::NAN]);
        assert_eq!(e.position, [0.5, 1.0]);
        e.step_xy([0.0, -3.0]);
        assert_eq!(e.position, [0.5, 0.5]);
        assert_eq!(e.action_low(), &[-0.5, -0.5]);
        assert_eq!(e.action_high(), &[0.5, 0.5]);
    }

    #[test]
    fn rewards_telescope_and_are_bounded() {
        for n in [6u32, 8, 10] {
            for seed in 0..5u64 {
                let mut e = env(n, seed);
                let mut rng = seed::rng(seed + 100);
                let mut obs = [0.0f32; 2];
                e.reset(0, &mut obs);
                assert_eq!(obs, [1.0 / n as f32 - 1.0; 2]);
                let d0 = e.goal_distance(START);
                let min = e.min_reward_per_step();
                let mut total = 0.0f64;
                for _ in 0..e.episode_length() {
                    let a = [
                        rng.random_range(-0.6..0.6f32),
                        rng.random_range(-0.6..0.6f32),
                    ];
                    let s = e.step(&a, &mut obs);
                    assert!(s.reward >= min, "{} < {min}", s.reward);
                    total += f64::from(s.reward);
                    let p = e.position().unwrap();
                    assert!(
                        p.iter()
                            .all(|&c| (0.1 - 1e-5..=n as f32 - 0.1 + 1e-5).contains(&c)),
                        "{p:?}"
                    );
                    if s.done {
                        break;
                    }
                }
                let expected = 1.0 - f64::from(e.goal_distance(e.position)) / f64::from(d0);
                assert!(total <= 1.0 + 1e-5, "{total}");
                assert!((total - expected).abs() < 1e-4, "{total} vs {expected}");
            }
        }
    }

    #[test]
    fn reaching_the_goal_ends_the_episode() {
        let mut e = env(6, 3);
        e.set_position([4.5, 4.9]);
        let s = e.step_xy([0.0, 0.3]);
        assert!(!s.done);
        assert_eq!(e.reached_goal(), Some(false));
        // Into the goal cell from the one above or to the left, whichever is open.
        let (from, action) = if e.maze().is_open_down(4, 5) {
            ([4.5, 5.5], [0.5, 0.0])
        } else {
            ([5.5, 4.5], [0.0, 0.5])
        };
        e.set_position(from);
        let s = e.step_xy(action);
        assert!(s.done);
        assert_eq!(e.reached_goal(), Some(true));
        // Reward of a move from 1.0 to 0.5 away from the goal centre.
        let expected = 0.5 / (5.0 * std::f32::consts::SQRT_2);
        assert!((s.reward - expected).abs() < 1e-6, "{}", s.reward);
    }

    #[test]
    fn defaults_and_size_validation() {
        assert_eq!(default_episode_length(6), 144);
        let e = env(10, 0);
        assert_eq!(e.position_bounds(), Some(([0.0, 0.0], [10.0, 10.0])));
        assert!((e.min_reward_per_step() + 0.5 / 9.0).abs() < 1e-3);
        for n in [0u32, 1, MAX_SIZE + 1] {
            let err = SquareMaze::new(10, n, 0).err().unwrap();
            assert_eq!(err.parameter_key(), Some("env.maze_size"));
            assert!(err.to_string().starts_with("env.maze_size"), "{err}");
        }
    }
}
