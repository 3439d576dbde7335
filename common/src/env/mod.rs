//! Environments behind one [`Environment`] trait, and the registry that builds them by name.
//!
//! An environment is a deterministic function of its reset seed and the actions it is
//! given: the same seed and actions always produce the same observations, rewards and
//! done flags, bit for bit, on every machine.

use serde::{Deserialize, Serialize};

pub mod ant;
pub mod articulation;
pub mod cart_pole;
pub mod contact;
pub mod point_maze;
pub mod square_maze;
pub mod walker2d;

pub use ant::Ant;
use articulation::Physics;
pub use cart_pole::CartPole;
pub use point_maze::PointMaze;
pub use square_maze::SquareMaze;
pub use walker2d::Walker2d;

/// The outcome of one environment step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Reward of the transition.
    pub reward: f32,
    /// True when the episode ends with this step.
    pub done: bool,
}

/// What an environment is, apart from its dynamics: its name, the sizes of its
/// observations and actions, the bounds of its actions and the length of its episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interface<'a> {
    /// Registry name of the environment.
    pub name: &'static str,
    /// Length of an observation.
    pub obs_dim: usize,
    /// Lower bounds of the policy output, one per action coordinate.
    pub action_low: &'a [f32],
    /// Upper bounds of the policy output, one per action coordinate; as long as
    /// `action_low`.
    pub action_high: &'a [f32],
    /// Maximum number of steps of an episode.
    pub episode_length: u32,
}

impl<'a> Interface<'a> {
    /// The interface with these fields; `action_low` and `action_high` must be equally long.
    pub fn new(
        name: &'static str,
        obs_dim: usize,
        action_low: &'a [f32],
        action_high: &'a [f32],
        episode_length: u32,
    ) -> Self {
        debug_assert_eq!(action_low.len(), action_high.len());
        Self {
            name,
            obs_dim,
            action_low,
            action_high,
            episode_length,
        }
    }
}

/// A reinforcement-learning environment with continuous observations and actions.
pub trait Environment: Send {
    /// Name, observation and action sizes, action bounds and episode length, from which
    /// the methods [`Environment::name`] to [`Environment::episode_length`] read.
    fn interface(&self) -> Interface<'_>;
    /// Registry name of the environment.
    fn name(&self) -> &'static str {
        self.interface().name
    }
    /// Length of an observation.
    fn obs_dim(&self) -> usize {
        self.interface().obs_dim
    }
    /// Length of an action.
    fn action_dim(&self) -> usize {
        self.interface().action_low.len()
    }
    /// Lower bounds of the policy output, one per action coordinate.
    fn action_low(&self) -> &[f32] {
        self.interface().action_low
    }
    /// Upper bounds of the policy output, one per action coordinate.
    fn action_high(&self) -> &[f32] {
        self.interface().action_high
    }
    /// Maximum number of steps of an episode.
    fn episode_length(&self) -> u32 {
        self.interface().episode_length
    }
    /// Starts a new episode from `seed` and writes the first observation into `obs`.
    ///
    /// `obs.len()` must equal [`Environment::obs_dim`].
    fn reset(&mut self, seed: u64, obs: &mut [f32]);
    /// Applies `action` and writes the next observation into `obs`.
    ///
    /// `action.len()` must equal [`Environment::action_dim`] and `obs.len()`
    /// [`Environment::obs_dim`].
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step;
    /// A lower bound of the reward of any step, used to offset the QD score.
    ///
    /// For the Rapier robots this is QDax's offset, an empirical minimum that honest steps
    /// can go below; [`Environment::reward_bounds`] is the guaranteed range.
    fn min_reward_per_step(&self) -> f32;
    /// Bounds `(low, high)` of the reward of every step of a *played episode*: an episode
    /// from [`Environment::reset`] up to and including its first done step (or its
    /// episode length), as [`crate::rollout`] plays it, with actions in
    /// `[action_low, action_high]`. Infinite where the reward is unbounded. Unlike
    /// [`Environment::min_reward_per_step`], these hold for every such step; the result
    /// checks of [`crate::evaluation_bounds`] rely on them. Steps with a NaN action may
    /// have a NaN reward.
    fn reward_bounds(&self) -> (f32, f32) {
        (f32::NEG_INFINITY, f32::INFINITY)
    }
    /// Bounds `(low, high)` of the return of a played episode (see
    /// [`Environment::reward_bounds`]), its rewards summed in `f64` in step order, where
    /// the environment bounds it more tightly than its episode length times the reward
    /// bounds; infinite otherwise.
    fn return_bounds(&self) -> (f32, f32) {
        (f32::NEG_INFINITY, f32::INFINITY)
    }
    /// Writes, per coordinate, bounds of every observation of a played episode (see
    /// [`Environment::reward_bounds`]): the reset observation and the observation after
    /// every step, the last one included. `-inf`/`+inf` where the coordinate is
    /// unbounded. `low.len()` and `high.len()` must equal [`Environment::obs_dim`]. A NaN
    /// action may make observations NaN.
    fn observation_bounds(&self, low: &mut [f32], high: &mut [f32]) {
        low.fill(f32::NEG_INFINITY);
        high.fill(f32::INFINITY);
    }
    /// Current position in the plane, for environments that have one.
    fn position(&self) -> Option<[f32; 2]> {
        None
    }
    /// Bounds `(low, high)` of [`Environment::position`], for environments that have one:
    /// the nominal box of the `final_xy` descriptor, which the positions of some
    /// environments can leave (see [`Environment::position_range`]) and the descriptor
    /// clips them to, as QDax does.
    fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])> {
        None
    }
    /// The box `(low, high)` that [`Environment::position`] never leaves during a played
    /// episode (see [`Environment::reward_bounds`]), for environments that have a
    /// position; infinite where the position is unbounded.
    fn position_range(&self) -> Option<([f32; 2], [f32; 2])> {
        self.position_bounds()
            .map(|_| ([f32::NEG_INFINITY; 2], [f32::INFINITY; 2]))
    }
    /// Whether the last step ended in the goal; `None` for environments without a goal.
    fn reached_goal(&self) -> Option<bool> {
        None
    }
    /// Number of feet whose ground contact [`Environment::feet_contact`] reports; 0 for
    /// environments without feet.
    fn feet(&self) -> usize {
        0
    }
    /// Writes, for each foot, 1.0 if it touched the ground at the end of the last step and
    /// 0.0 if not. `out.len()` must equal [`Environment::feet`].
    fn feet_contact(&self, out: &mut [f32]) {
        let _ = out;
    }
}

impl std::fmt::Debug for dyn Environment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Environment")
            .field("name", &self.name())
            .finish_non_exhaustive()
    }
}

/// Which environment to build, how long its episodes are, and its physical parameters.
///
/// A parameter left out (`None`) keeps the environment's default and is left out of the
/// JSON, so specs that do not set it serialise (and hash) as before it existed. Setting a
/// parameter the environment does not have is an error of [`make`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// Registry name (see [`names`]).
    #[serde(default = "default_env_name")]
    pub name: String,
    /// Episode length; `None` uses the environment's default.
    #[serde(default)]
    pub episode_length: Option<u32>,
    /// Gravitational acceleration in m/s² (`cart_pole`, default 9.8; the ant tasks, default
    /// 9.8; `walker2d_uni`, default 9.81).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity: Option<f64>,
    /// Half the pole's length in m, Gymnasium's `length` (`cart_pole` only; default 0.5,
    /// a pole 1 m long).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pole_half_length: Option<f64>,
    /// What Gymnasium's `polemass_length` is for a pole of another length (`cart_pole`
    /// only; see [`cart_pole::PoleMassLength`]). Unlike the other parameters, `None` is
    /// not the run configuration's default (`fixed`, which the coordinator writes into
    /// every `cart_pole` config it resolves) but the reading of the builds before the key
    /// existed, `follows_length`: a spec without the key evaluates, and hashes, as those
    /// builds' specs did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pole_mass_length: Option<cart_pole::PoleMassLength>,
    /// Maze size `n`, an `n × n` maze (`square_maze` only; default 6, from 2 to 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maze_size: Option<u32>,
    /// Seed of the maze layout (`square_maze` only; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maze_seed: Option<u64>,
    /// Rapier steps per action (the Rapier environments only: ant tasks default 2,
    /// `walker2d_uni` 1; from 1 to 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub substeps: Option<u32>,
    /// Rapier solver iterations per Rapier step (the Rapier environments only: ant tasks
    /// default 6, `walker2d_uni` 4; from 1 to 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_iterations: Option<u32>,
    /// End the observation with brax v1's contact block, the clipped velocity changes due
    /// to contacts of every body (the ant tasks only; default false; see [`ant`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_forces: Option<bool>,
}

/// The physics keys of the Rapier environments.
const RAPIER_KEYS: &[&str] = &["env.substeps", "env.solver_iterations", "env.gravity"];

/// The keys of the ant tasks: the physics and the contact block.
const ANT_KEYS: &[&str] = &[
    "env.substeps",
    "env.solver_iterations",
    "env.gravity",
    "env.contact_forces",
];

/// Largest value of `env.substeps` and `env.solver_iterations`.
pub const MAX_SOLVER_STEPS: u32 = 100;

fn default_env_name() -> String {
    point_maze::NAME.to_owned()
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            name: default_env_name(),
            episode_length: None,
            gravity: None,
            pole_half_length: None,
            pole_mass_length: None,
            maze_size: None,
            maze_seed: None,
            substeps: None,
            solver_iterations: None,
            contact_forces: None,
        }
    }
}

impl EnvConfig {
    /// The physical parameters that are set, with their config keys.
    fn parameters(&self) -> impl Iterator<Item = &'static str> + '_ {
        [
            ("env.gravity", self.gravity.is_some()),
            ("env.pole_half_length", self.pole_half_length.is_some()),
            ("env.pole_mass_length", self.pole_mass_length.is_some()),
            ("env.maze_size", self.maze_size.is_some()),
            ("env.maze_seed", self.maze_seed.is_some()),
            ("env.substeps", self.substeps.is_some()),
            ("env.solver_iterations", self.solver_iterations.is_some()),
            ("env.contact_forces", self.contact_forces.is_some()),
        ]
        .into_iter()
        .filter_map(|(key, set)| set.then_some(key))
    }

    /// This configuration as an evaluation spec carries it: `env.pole_mass_length =
    /// "follows_length"` is left out (`None` reads as it), so that a run of the builds
    /// before the key, whose stored config resolves to `follows_length`, keeps its spec
    /// JSON and hash; `fixed` stays.
    pub fn for_spec(&self) -> Self {
        let mut config = self.clone();
        if config.pole_mass_length == Some(cart_pole::PoleMassLength::FollowsLength) {
            config.pole_mass_length = None;
        }
        config
    }

    /// The physics of a Rapier environment: `defaults` with the config's `env.substeps`,
    /// `env.solver_iterations` and `env.gravity` (a magnitude, pulling down) applied.
    fn rapier_physics(&self, defaults: Physics) -> Result<Physics, EnvError> {
        let check = |key: &'static str, value: u32| {
            if (1..=MAX_SOLVER_STEPS).contains(&value) {
                Ok(value)
            } else {
                Err(EnvError::Parameter {
                    key,
                    problem: ParameterProblem::IntegerOutOfRange {
                        value: u64::from(value),
                        min: 1,
                        max: u64::from(MAX_SOLVER_STEPS),
                    },
                })
            }
        };
        let mut physics = defaults;
        if let Some(v) = self.substeps {
            physics.substeps = check("env.substeps", v)?;
        }
        if let Some(v) = self.solver_iterations {
            physics.solver_iterations = check("env.solver_iterations", v)? as usize;
        }
        if let Some(g) = self.gravity {
            if !(g.is_finite() && g > 0.0) {
                return Err(EnvError::Parameter {
                    key: "env.gravity",
                    problem: ParameterProblem::NotPositive { value: g },
                });
            }
            physics.gravity = -(g as f32);
        }
        Ok(physics)
    }

    /// Fails with [`ParameterProblem::Unsupported`] for the first parameter that is set
    /// and not in `supported`.
    fn reject_unsupported(&self, env: &str, supported: &[&str]) -> Result<(), EnvError> {
        match self.parameters().find(|key| !supported.contains(key)) {
            Some(key) => Err(EnvError::Parameter {
                key,
                problem: ParameterProblem::Unsupported {
                    env: env.to_owned(),
                },
            }),
            None => Ok(()),
        }
    }
}

/// What is wrong with a physical parameter of an environment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParameterProblem {
    /// The environment has no such parameter.
    #[error("is not a parameter of {env}")]
    Unsupported {
        /// The environment name.
        env: String,
    },
    /// The value must be finite and greater than 0.
    #[error("must be a finite number greater than 0, got {value}")]
    NotPositive {
        /// The given value.
        value: f64,
    },
    /// The value must be an integer in `min..=max`.
    #[error("must be an integer from {min} to {max}, got {value}")]
    IntegerOutOfRange {
        /// The given value.
        value: u64,
        /// Smallest allowed value.
        min: u64,
        /// Largest allowed value.
        max: u64,
    },
}

/// Errors of environment construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// No environment is registered under this name.
    #[error("unknown environment {name:?}; known environments: {}", known.join(", "))]
    Unknown {
        /// The requested name.
        name: String,
        /// The registered names.
        known: Vec<&'static str>,
    },
    /// An episode must have at least one step.
    #[error("episode length of environment {name:?} must be at least 1")]
    ZeroEpisodeLength {
        /// The environment name.
        name: String,
    },
    /// A physical parameter is not supported or out of range.
    #[error("{key} {problem}")]
    Parameter {
        /// The config key, such as `env.gravity`.
        key: &'static str,
        /// What is wrong with it.
        problem: ParameterProblem,
    },
}

impl EnvError {
    /// The config key of a parameter error.
    pub fn parameter_key(&self) -> Option<&'static str> {
        match self {
            Self::Parameter { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// One registered environment: its name, the configuration keys it takes besides
/// `env.name` and `env.episode_length`, and how it is built from a configuration whose
/// other keys are unset.
struct Registered {
    name: &'static str,
    keys: &'static [&'static str],
    /// Builds it from the configuration and its registered name.
    build: Builder,
}

/// How a registered environment is built from a configuration and its registered name.
type Builder = fn(&EnvConfig, &'static str) -> Result<Box<dyn Environment>, EnvError>;

/// Every environment, in the order the documentation lists them.
const REGISTRY: &[Registered] = &[
    Registered {
        name: point_maze::NAME,
        keys: &[],
        build: |config, _| {
            let length = config
                .episode_length
                .unwrap_or(point_maze::DEFAULT_EPISODE_LENGTH);
            Ok(Box::new(PointMaze::new(length)))
        },
    },
    Registered {
        name: cart_pole::NAME,
        keys: &[
            "env.gravity",
            "env.pole_half_length",
            "env.pole_mass_length",
        ],
        build: |config, _| {
            let length = config
                .episode_length
                .unwrap_or(cart_pole::DEFAULT_EPISODE_LENGTH);
            let physics = cart_pole::Physics {
                gravity: config.gravity.unwrap_or(cart_pole::DEFAULT_GRAVITY),
                pole_half_length: config
                    .pole_half_length
                    .unwrap_or(cart_pole::DEFAULT_POLE_HALF_LENGTH),
                // Unset: the reading of the builds before the key (see the field).
                pole_mass_length: config
                    .pole_mass_length
                    .unwrap_or(cart_pole::PoleMassLength::FollowsLength),
            };
            Ok(Box::new(CartPole::new(length, physics)?))
        },
    },
    Registered {
        name: square_maze::NAME,
        keys: &["env.maze_size", "env.maze_seed"],
        build: |config, _| {
            let n = config.maze_size.unwrap_or(square_maze::DEFAULT_SIZE);
            let seed = config.maze_seed.unwrap_or(square_maze::DEFAULT_SEED);
            let length = config
                .episode_length
                .unwrap_or_else(|| square_maze::default_episode_length(n));
            Ok(Box::new(SquareMaze::new(length, n, seed)?))
        },
    },
    ant(ant::NAME),
    ant(ant::UNI),
    ant(ant::OMNI),
    ant(ant::TRAP),
    ant(ant::MAZE),
    Registered {
        name: walker2d::NAME,
        keys: RAPIER_KEYS,
        build: |config, _| {
            let length = config
                .episode_length
                .unwrap_or(walker2d::DEFAULT_EPISODE_LENGTH);
            let physics = config.rapier_physics(walker2d::physics())?;
            Ok(Box::new(Walker2d::new(length, physics)))
        },
    },
];

/// Names of all registered environments.
pub fn names() -> Vec<&'static str> {
    REGISTRY.iter().map(|r| r.name).collect()
}

/// Builds the environment described by `config`.
pub fn make(config: &EnvConfig) -> Result<Box<dyn Environment>, EnvError> {
    if config.episode_length == Some(0) {
        return Err(EnvError::ZeroEpisodeLength {
            name: config.name.clone(),
        });
    }
    let Some(registered) = REGISTRY.iter().find(|r| r.name == config.name) else {
        return Err(EnvError::Unknown {
            name: config.name.clone(),
            known: names(),
        });
    };
    config.reject_unsupported(registered.name, registered.keys)?;
    (registered.build)(config, registered.name)
}

/// The registry entry of the ant task registered as `name`.
const fn ant(name: &'static str) -> Registered {
    Registered {
        name,
        keys: ANT_KEYS,
        build: build_ant,
    }
}

/// The ant registered as `name` (one of the ant names).
fn build_ant(config: &EnvConfig, name: &'static str) -> Result<Box<dyn Environment>, EnvError> {
    let task = match name {
        ant::OMNI => ant::Task::Omni,
        ant::TRAP => ant::Task::Trap,
        ant::MAZE => ant::Task::Maze,
        _ => ant::Task::Uni,
    };
    let length = config
        .episode_length
        .unwrap_or_else(|| task.default_episode_length());
    let physics = config.rapier_physics(ant::physics())?;
    let contact_forces = config.contact_forces.unwrap_or(false);
    Ok(Box::new(Ant::new(
        task,
        name,
        length,
        physics,
        contact_forces,
    )))
}

#[cfg(test)]
mod tests;
