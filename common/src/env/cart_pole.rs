//! CartPole: Gymnasium's `CartPole-v1` (Barto, Sutton and Anderson's cart and pole),
//! computed in `f64` with Gymnasium's operations in Gymnasium's order.
//!
//! * State `[x, x_dot, theta, theta_dot]` in `f64`: cart position (m) and velocity, pole
//!   angle from the vertical (rad) and angular velocity. The observation is the state
//!   rounded to `f32`, as Gymnasium returns it ([`CartPole::state`] gives the `f64` state).
//! * Action: the policy outputs one value in `[-1, 1]`; it maps onto Gymnasium's discrete
//!   action by [`Push::from_output`]: an output `> 0` pushes right (Gymnasium's action 1,
//!   force `+10` N), anything else (`<= 0`, NaN) pushes left (action 0, force `-10` N).
//!   [`CartPole::push`] takes the discrete action directly.
//! * Dynamics: one explicit Euler step of `tau = 0.02` s with `masscart = 1.0`,
//!   `masspole = 0.1`, `total_mass = masspole + masscart`, `polemass_length = 0.05`
//!   (`masspole` times the default `length`; see [`PoleMassLength`] for other lengths),
//!   exactly in Gymnasium's order:
//!   `temp = (force + polemass_length * (theta_dot * theta_dot) * sin) / total_mass`,
//!   `thetaacc = (gravity * sin - cos * temp) / (length * (4.0 / 3.0 - masspole * (cos * cos)
//!   / total_mass))`, `xacc = temp - polemass_length * thetaacc * cos / total_mass`, then
//!   `x += tau * x_dot`, `x_dot += tau * xacc`, `theta += tau * theta_dot`,
//!   `theta_dot += tau * thetaacc` (each update reading the old values). Open-loop
//!   CartPole is unstable, so the order matters: re-associating a single product
//!   (`(polemass_length * theta_dot) * theta_dot`) drifts by more than `1e-9` from
//!   Gymnasium within 145 to 391 steps of a 500-step episode.
//! * Termination: `|x| > 2.4` or `|theta| > 12 * 2 * pi / 360` (12 degrees) after a step.
//!   Truncation: after [`DEFAULT_EPISODE_LENGTH`] (500) steps, unless configured otherwise;
//!   it is not a termination ([`Step::done`] is false).
//! * Reward: `1.0` for every step up to and including the terminating one, as Gymnasium's
//!   default; `0.0` for steps taken after termination (Gymnasium warns there).
//! * Reset: each coordinator `U(-0.05, 0.05)`, drawn from [`crate::seed::rng`] (Gymnasium
//!   draws from its own seeded generator; [`CartPole::set_state`] starts from a given state).
//!
//! # Physics parameters
//!
//! `gravity` (m/s², default 9.8), `pole_half_length` (m, default 0.5) and the
//! `pole_mass_length` reading can be set ([`Physics`]; `env.gravity`,
//! `env.pole_half_length` and `env.pole_mass_length` of a run config).
//! `pole_half_length` is Gymnasium's `length` attribute, which is **half** the pole's
//! length (the default pole is 1 m long). Gymnasium computes `polemass_length = masspole *
//! length` once, in `__init__`; what it is for another length depends on how the length was
//! changed, hence [`PoleMassLength`]:
//!
//! * [`PoleMassLength::Fixed`] (the default of a run config): `polemass_length` stays
//!   `0.1 * 0.5 = 0.05` whatever `pole_half_length` is, as assigning
//!   `env.unwrapped.length = l` after `gymnasium.make` leaves it. Only the `length` factor
//!   of `thetaacc`'s denominator sees the new length.
//! * [`PoleMassLength::FollowsLength`]: `polemass_length = masspole * pole_half_length`, as
//!   if the pole were built with that length (and what runs of earlier builds, which had no
//!   choice, computed).
//!
//! Both agree at the default length. The modified CartPole of the thesis (Definition 24, a
//! grid `g_i = 5i - 2.5`, `l_j = 0.5j - 0.25`) sets `gravity = g_i` and
//! `pole_half_length = l_j` (a pole `2 l_j` long); the thesis does not say how
//! `polemass_length` was treated, and assigning Gymnasium's attributes, the likely way, is
//! the `Fixed` reading. Both readings are checked against Gymnasium
//! (`common/tests/cart_pole_gymnasium.rs`: `tests/fixtures/cartpole.json` also assigns
//! `polemass_length = masspole * l`, `tests/fixtures/cartpole_fixed.json`, made by
//! `scripts/cartpole_fixed_fixture.py`, does not). Masses, force, `tau` and the
//! termination thresholds are fixed.
//!
//! # sin and cos
//!
//! `sin` and `cos` come from the `libm` crate (a port of musl's libm), so that every
//! machine computes the same bits. Gymnasium computes them with the platform's C library
//! (glibc on Linux), which Rust's `f64::sin`/`f64::cos` also call: with them every
//! reference state is reproduced bit for bit on Linux, but results would differ between
//! platforms. `libm` and glibc differ in the last bit for about 1.2% of `sin` and 0.4% of
//! `cos` arguments with `|theta| < 0.25`; on the 41 reference episodes of
//! `cartpole.json` (random actions, 500-step controller episodes, modified gravity and pole
//! length; `common/tests/cart_pole_gymnasium.rs`) this leaves 39 episodes bit-exact and two
//! random-action episodes with modified physics at most 1.2e-16 from Gymnasium's states,
//! with the same termination and truncation steps everywhere: well inside the required
//! absolute `1e-12`. On the 24 episodes of `cartpole_fixed.json` (modified lengths, `Fixed`),
//! 2528 of 2534 states are bit-exact and the others at most 4.5e-16 from Gymnasium's.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{EnvError, Environment, Interface, ParameterProblem, Step};
use crate::kernels::rounding;
use crate::seed;

/// Registry name.
pub const NAME: &str = "cart_pole";
/// Default number of steps of an episode (`CartPole-v1`'s time limit).
pub const DEFAULT_EPISODE_LENGTH: u32 = 500;
/// Default gravitational acceleration, m/s².
pub const DEFAULT_GRAVITY: f64 = 9.8;
/// Default half length of the pole (Gymnasium's `length`), m.
pub const DEFAULT_POLE_HALF_LENGTH: f64 = 0.5;

const MASSCART: f64 = 1.0;
const MASSPOLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
/// `12 * 2 * math.pi / 360`, evaluated left to right as in Gymnasium.
pub const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// Cart position beyond which an episode terminates, m.
pub const X_THRESHOLD: f64 = 2.4;
/// Half width of the uniform reset distribution of each state coordinate.
const RESET_BOUND: f64 = 0.05;

const ACTION_LOW: [f32; 1] = [-1.0];
const ACTION_HIGH: [f32; 1] = [1.0];

/// Gymnasium's discrete CartPole action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Push {
    /// Action 0: force `-10` N.
    Left,
    /// Action 1: force `+10` N.
    Right,
}

impl Push {
    /// The action rule for a continuous policy output: `Right` if `output > 0`, else
    /// `Left` (including `0` and NaN).
    #[inline]
    pub fn from_output(output: f32) -> Self {
        if output > 0.0 {
            Self::Right
        } else {
            Self::Left
        }
    }

    /// Gymnasium's action index: 0 for `Left`, 1 for `Right`.
    pub fn index(self) -> u8 {
        match self {
            Self::Left => 0,
            Self::Right => 1,
        }
    }

    #[inline]
    fn force(self) -> f64 {
        match self {
            Self::Left => -FORCE_MAG,
            Self::Right => FORCE_MAG,
        }
    }
}

/// What Gymnasium's `polemass_length` is when the pole's length is not the default
/// (`env.pole_mass_length`: `"fixed"` or `"follows_length"`; see the module
/// documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoleMassLength {
    /// `polemass_length = masspole * 0.5 = 0.05` whatever the length, as after assigning
    /// `env.unwrapped.length` in Gymnasium.
    #[default]
    Fixed,
    /// `polemass_length = masspole * pole_half_length` (the reading of earlier builds).
    FollowsLength,
}

impl PoleMassLength {
    /// The config value: `"fixed"` or `"follows_length"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::FollowsLength => "follows_length",
        }
    }

    /// Gymnasium's `polemass_length` for a pole of half length `pole_half_length`.
    pub fn polemass_length(self, pole_half_length: f64) -> f64 {
        match self {
            Self::Fixed => MASSPOLE * DEFAULT_POLE_HALF_LENGTH,
            Self::FollowsLength => MASSPOLE * pole_half_length,
        }
    }
}

/// The adjustable physical parameters (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physics {
    /// Gravitational acceleration, m/s² (Gymnasium's `gravity`).
    pub gravity: f64,
    /// Half the pole's length, m (Gymnasium's `length`).
    pub pole_half_length: f64,
    /// How `polemass_length` follows `pole_half_length`.
    pub pole_mass_length: PoleMassLength,
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            gravity: DEFAULT_GRAVITY,
            pole_half_length: DEFAULT_POLE_HALF_LENGTH,
            pole_mass_length: PoleMassLength::Fixed,
        }
    }
}

impl Physics {
    /// Checks that both parameters are finite and positive; errors name the config key.
    pub fn validate(&self) -> Result<(), EnvError> {
        for (key, value) in [
            ("env.gravity", self.gravity),
            ("env.pole_half_length", self.pole_half_length),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnvError::Parameter {
                    key,
                    problem: ParameterProblem::NotPositive { value },
                });
            }
        }
        Ok(())
    }
}

/// The outcome of one [`CartPole::push`], with Gymnasium's flags.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartStep {
    /// Reward of the step.
    pub reward: f64,
    /// The cart or the pole left its bounds.
    pub terminated: bool,
    /// The episode reached its step limit.
    pub truncated: bool,
}

/// Gymnasium's `CartPole-v1` (see the module documentation).
#[derive(Debug, Clone)]
pub struct CartPole {
    episode_length: u32,
    gravity: f64,
    length: f64,
    pole_mass_length: PoleMassLength,
    polemass_length: f64,
    state: [f64; 4],
    /// Steps since the last reset or [`CartPole::set_state`].
    elapsed: u32,
    terminated: bool,
}

impl CartPole {
    /// A cart-pole whose episodes last at most `episode_length` steps, at rest in the
    /// upright state until the first [`Environment::reset`].
    pub fn new(episode_length: u32, physics: Physics) -> Result<Self, EnvError> {
        physics.validate()?;
        Ok(Self {
            episode_length,
            gravity: physics.gravity,
            length: physics.pole_half_length,
            pole_mass_length: physics.pole_mass_length,
            polemass_length: physics
                .pole_mass_length
                .polemass_length(physics.pole_half_length),
            state: [0.0; 4],
            elapsed: 0,
            terminated: false,
        })
    }

    /// The physical parameters.
    pub fn physics(&self) -> Physics {
        Physics {
            gravity: self.gravity,
            pole_half_length: self.length,
            pole_mass_length: self.pole_mass_length,
        }
    }

    /// The exact state `[x, x_dot, theta, theta_dot]`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Starts a new episode from `state` (as Gymnasium's `env.unwrapped.state` after a
    /// reset).
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.elapsed = 0;
        self.terminated = false;
    }

    /// The observation: the state rounded to `f32`.
    pub fn observe(&self, obs: &mut [f32]) {
        for (o, &s) in obs.iter_mut().zip(&self.state) {
            *o = s as f32;
        }
    }

    /// Bounds of `|x|`, `|x_dot|`, `|theta|` and `|theta_dot|` over every state of a played
    /// episode (from a reset up to and including its first terminating step, or its
    /// episode length; see [`Environment::reward_bounds`]), for these physics.
    ///
    /// Every state but the last is inside the termination thresholds (`|x| <= 2.4`,
    /// `|theta| <= 12°`; reset states are within 0.05), so a state whose successor is
    /// inside too moves at most the width of the thresholds in one step of `tau`:
    /// `|x_dot| <= 4.8 / 0.02 = 240` m/s and `|theta_dot| <= 2 · 12° / 0.02` rad/s. The
    /// last two states' velocities exceed these by at most `tau` times the largest
    /// accelerations an inside state with such velocities has (from the dynamics with
    /// `|sin theta| <= sin 12°`, `cos theta <= 1` and the denominator at least
    /// `length · (4/3 − masspole / total_mass)`), and the last state's position and
    /// angle exceed the thresholds by at most `tau` times its predecessor's velocities.
    /// Widened by `1e-6` relative for rounding. Steps after termination (which a played
    /// episode never takes) are not covered.
    pub fn state_bounds(&self) -> [f64; 4] {
        let sin_max = libm::sin(THETA_THRESHOLD_RADIANS);
        let denominator = self.length * (4.0 / 3.0 - MASSPOLE / TOTAL_MASS);
        // Largest |theta_acc| and |x_acc| of an inside state with |theta_dot| <= w.
        let acc = |w: f64| {
            let temp = (FORCE_MAG + self.polemass_length * (w * w) * sin_max) / TOTAL_MASS;
            let theta_acc = (self.gravity * sin_max + temp) / denominator;
            let x_acc = temp + self.polemass_length * theta_acc / TOTAL_MASS;
            (x_acc, theta_acc)
        };
        let v0 = (2.0 * X_THRESHOLD / TAU).max(RESET_BOUND);
        let w0 = (2.0 * THETA_THRESHOLD_RADIANS / TAU).max(RESET_BOUND);
        // The last inside state.
        let (x_acc, theta_acc) = acc(w0);
        let v1 = v0 + TAU * x_acc;
        let w1 = w0 + TAU * theta_acc;
        // The state after the last step.
        let (x_acc, theta_acc) = acc(w1);
        let bounds = [
            X_THRESHOLD + TAU * v1,
            v1 + TAU * x_acc,
            THETA_THRESHOLD_RADIANS + TAU * w1,
            w1 + TAU * theta_acc,
        ];
        bounds.map(|b| b * (1.0 + 1e-6))
    }

    /// Applies Gymnasium's discrete action; [`Environment::step`] maps a policy output
    /// through [`Push::from_output`] and calls this.
    pub fn push(&mut self, push: Push) -> CartStep {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = push.force();
        let costheta = libm::cos(theta);
        let sintheta = libm::sin(theta);
        let temp = (force + self.polemass_length * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (self.gravity * sintheta - costheta * temp)
            / (self.length * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - self.polemass_length * thetaacc * costheta / TOTAL_MASS;
        let x = x + TAU * x_dot;
        let x_dot = x_dot + TAU * xacc;
        let theta = theta + TAU * theta_dot;
        let theta_dot = theta_dot + TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];
        // Gymnasium's comparisons, so that NaN does not terminate.
        #[allow(clippy::manual_range_contains)]
        let out = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD_RADIANS
            || theta > THETA_THRESHOLD_RADIANS;
        let reward = if self.terminated { 0.0 } else { 1.0 };
        self.terminated |= out;
        self.elapsed = self.elapsed.saturating_add(1);
        CartStep {
            reward,
            terminated: out,
            truncated: self.elapsed >= self.episode_length,
        }
    }
}

impl Environment for CartPole {
    fn interface(&self) -> Interface<'_> {
        Interface::new(NAME, 4, &ACTION_LOW, &ACTION_HIGH, self.episode_length)
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let mut rng = seed::rng(seed);
        let state = std::array::from_fn(|_| rng.random_range(-RESET_BOUND..RESET_BOUND));
        self.set_state(state);
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        let step = self.push(Push::from_output(action[0]));
        self.observe(obs);
        Step {
            reward: step.reward as f32,
            done: step.terminated,
        }
    }

    /// Rewards are 0 or 1; 0 bounds them and makes the QD score the sum of the returns.
    fn min_reward_per_step(&self) -> f32 {
        0.0
    }

    /// Exactly 1: every step up to and including the terminating one earns 1; the 0 of a
    /// step after termination never occurs in a played episode.
    fn reward_bounds(&self) -> (f32, f32) {
        (1.0, 1.0)
    }

    /// See [`CartPole::state_bounds`].
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        for ((l, h), b) in low.iter_mut().zip(high.iter_mut()).zip(self.state_bounds()) {
            let b = rounding::at_least(b);
            *l = -b;
            *h = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cart() -> CartPole {
        CartPole::new(DEFAULT_EPISODE_LENGTH, Physics::default()).unwrap()
    }

    #[test]
    fn constants_match_gymnasium() {
        assert_eq!(THETA_THRESHOLD_RADIANS, 0.20943951023931953);
        assert_eq!(TOTAL_MASS, 1.1);
        assert_eq!(cart().polemass_length, 0.05);
        let long = |pole_mass_length| {
            CartPole::new(
                500,
                Physics {
                    gravity: 7.5,
                    pole_half_length: 0.75,
                    pole_mass_length,
                },
            )
            .unwrap()
        };
        assert_eq!(
            long(PoleMassLength::FollowsLength).polemass_length,
            0.07500000000000001
        );
        // Gymnasium's value after `env.unwrapped.length = 0.75`.
        let fixed = long(PoleMassLength::Fixed);
        assert_eq!(fixed.polemass_length, 0.05);
        assert_eq!(fixed.length, 0.75);
        assert_eq!(fixed.physics().pole_mass_length, PoleMassLength::Fixed);
    }

    #[test]
    fn pole_mass_length_readings() {
        assert_eq!(Physics::default().pole_mass_length, PoleMassLength::Fixed);
        assert_eq!(PoleMassLength::default(), PoleMassLength::Fixed);
        for (reading, name) in [
            (PoleMassLength::Fixed, "fixed"),
            (PoleMassLength::FollowsLength, "follows_length"),
        ] {
            assert_eq!(reading.as_str(), name);
            let json = serde_json::to_string(&reading).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            assert_eq!(
                serde_json::from_str::<PoleMassLength>(&json).unwrap(),
                reading
            );
            // The readings agree at the default length, bit for bit.
            assert_eq!(reading.polemass_length(DEFAULT_POLE_HALF_LENGTH), 0.05);
        }
        for l in [0.25, 0.75, 1.25, 9.75] {
            assert_eq!(PoleMassLength::Fixed.polemass_length(l), 0.05);
            assert_eq!(PoleMassLength::FollowsLength.polemass_length(l), 0.1 * l);
        }
        let err = serde_json::from_str::<PoleMassLength>("\"follows\"")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`fixed`") && err.contains("`follows_length`"),
            "{err}"
        );
        // A longer pole with a fixed polemass_length falls differently.
        let mut states = Vec::new();
        for reading in [PoleMassLength::Fixed, PoleMassLength::FollowsLength] {
            let physics = Physics {
                pole_half_length: 1.25,
                pole_mass_length: reading,
                ..Physics::default()
            };
            let mut env = CartPole::new(500, physics).unwrap();
            env.set_state([0.0, 0.0, 0.1, 0.5]);
            env.push(Push::Right);
            states.push(env.state());
        }
        assert_ne!(states[0], states[1]);
    }

    #[test]
    fn action_rule_pushes_right_only_for_positive_output() {
        assert_eq!(Push::from_output(1.0), Push::Right);
        assert_eq!(Push::from_output(f32::MIN_POSITIVE), Push::Right);
        assert_eq!(Push::from_output(0.0), Push::Left);
        assert_eq!(Push::from_output(-0.0), Push::Left);
        assert_eq!(Push::from_output(-1e-30), Push::Left);
        assert_eq!(Push::from_output(-1.0), Push::Left);
        assert_eq!(Push::from_output(f32::NAN), Push::Left);
        assert_eq!((Push::Left.index(), Push::Right.index()), (0, 1));
        // The trait step applies the same rule.
        let mut obs = [0.0f32; 4];
        for (output, push) in [(0.3f32, Push::Right), (0.0, Push::Left), (-0.7, Push::Left)] {
            let mut a = cart();
            let mut b = cart();
            a.reset(3, &mut obs);
            b.set_state(a.state());
            a.step(&[output], &mut obs);
            b.push(push);
            assert_eq!(a.state(), b.state());
        }
        let mut a = cart();
        a.push(Push::Right);
        assert!(a.state()[1] > 0.0);
        a.set_state([0.0; 4]);
        a.push(Push::Left);
        assert!(a.state()[1] < 0.0);
    }

    #[test]
    fn physics_must_be_finite_and_positive() {
        for (gravity, pole_half_length, key) in [
            (0.0, 0.5, "env.gravity"),
            (-9.8, 0.5, "env.gravity"),
            (f64::NAN, 0.5, "env.gravity"),
            (f64::INFINITY, 0.5, "env.gravity"),
            (9.8, 0.0, "env.pole_half_length"),
            (9.8, -0.5, "env.pole_half_length"),
            (9.8, f64::NAN, "env.pole_half_length"),
            (9.8, f64::NEG_INFINITY, "env.pole_half_length"),
        ] {
            let physics = Physics {
                gravity,
                pole_half_length,
                ..Physics::default()
            };
            let err = CartPole::new(500, physics).unwrap_err();
            assert_eq!(err.parameter_key(), Some(key));
            let msg = err.to_string();
            assert!(msg.contains(key), "{msg}");
        }
    }

    #[test]
    fn reset_is_within_bounds_and_deterministic() {
        let mut env = cart();
        let mut a = [0.0f32; 4];
        let mut b = [0.0f32; 4];
        let mut distinct = std::collections::HashSet::new();
        for s in 0..2000u64 {
            env.reset(s, &mut a);
            let state = env.state();
            assert!(state.iter().all(|v| (-0.05..0.05).contains(v)), "{state:?}");
            assert_eq!(a, state.map(|v| v as f32));
            env.reset(s, &mut b);
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
            distinct.insert(state.map(f64::to_bits));
        }
        assert_eq!(distinct.len(), 2000);
    }

    #[test]
    fn rewards_flags_and_truncation() {
        let mut env = CartPole::new(3, Physics::default()).unwrap();
        env.set_state([0.0; 4]);
        let s = env.push(Push::Right);
        assert_eq!((s.reward, s.terminated, s.truncated), (1.0, false, false));
        env.push(Push::Left);
        let s = env.push(Push::Right);
        assert_eq!((s.reward, s.terminated, s.truncated), (1.0, false, true));
        // Pushing one way until the pole falls: the terminating step still earns 1.
        let mut env = cart();
        let mut obs = [0.0f32; 4];
        env.set_state([0.0; 4]);
        let mut steps = 0;
        loop {
            steps += 1;
            let s = env.step(&[1.0], &mut obs);
            assert_eq!(s.reward, 1.0);
            if s.done {
                break;
            }
            assert!(steps < 100);
        }
        assert!(env.state()[2].abs() > THETA_THRESHOLD_RADIANS);
        assert_eq!(env.step(&[1.0], &mut obs).reward, 0.0);
        assert_eq!(env.position(), None);
        assert_eq!(env.reached_goal(), None);
    }
}
