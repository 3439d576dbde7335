//! Environments behind one [`Environment`] trait, and the registry that builds them by name.
//!
//! An environment is a deterministic function of its reset seed and the actions it is
//! given: the same seed and actions always produce the same observations, rewards and
//! done flags, bit for bit, on every machine.

use serde::{Deserialize, Serialize};

pub mod point_maze;

pub use point_maze::PointMaze;

/// The outcome of one environment step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Reward of the transition.
    pub reward: f32,
    /// True when the episode ends with this step.
    pub done: bool,
}

/// A reinforcement-learning environment with continuous observations and actions.
pub trait Environment: Send {
    /// Registry name of the environment.
    fn name(&self) -> &'static str;
    /// Length of an observation.
    fn obs_dim(&self) -> usize;
    /// Length of an action.
    fn action_dim(&self) -> usize;
    /// Lower bounds of the policy output, one per action coordinate.
    fn action_low(&self) -> &[f32];
    /// Upper bounds of the policy output, one per action coordinate.
    fn action_high(&self) -> &[f32];
    /// Maximum number of steps of an episode.
    fn episode_length(&self) -> u32;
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
    fn min_reward_per_step(&self) -> f32;
    /// Current position in the plane, for environments that have one.
    fn position(&self) -> Option<[f32; 2]>;
    /// Bounds `(low, high)` of [`Environment::position`], for environments that have one.
    fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])>;
    /// Whether the last step ended in the goal; `None` for environments without a goal.
    fn reached_goal(&self) -> Option<bool>;
}

impl std::fmt::Debug for dyn Environment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Environment")
            .field("name", &self.name())
            .finish_non_exhaustive()
    }
}

/// Which environment to build and how long its episodes are.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// Registry name (see [`names`]).
    #[serde(default = "default_env_name")]
    pub name: String,
    /// Episode length; `None` uses the environment's default.
    #[serde(default)]
    pub episode_length: Option<u32>,
}

fn default_env_name() -> String {
    point_maze::NAME.to_owned()
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            name: default_env_name(),
            episode_length: None,
        }
    }
}

/// Errors of environment construction.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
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
}

/// Names of all registered environments.
pub fn names() -> &'static [&'static str] {
    &[point_maze::NAME]
}

/// Builds the environment described by `config`.
pub fn make(config: &EnvConfig) -> Result<Box<dyn Environment>, EnvError> {
    if config.episode_length == Some(0) {
        return Err(EnvError::ZeroEpisodeLength {
            name: config.name.clone(),
        });
    }
    match config.name.as_str() {
        point_maze::NAME => {
            let length = config
                .episode_length
                .unwrap_or(point_maze::DEFAULT_EPISODE_LENGTH);
            Ok(Box::new(PointMaze::new(length)))
        }
        other => Err(EnvError::Unknown {
            name: other.to_owned(),
            known: names().to_vec(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_builds_known_and_rejects_unknown() {
        let env = make(&EnvConfig::default()).unwrap();
        assert_eq!(env.name(), "point_maze");
        assert_eq!(env.episode_length(), 200);
        let env = make(&EnvConfig {
            episode_length: Some(50),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(env.episode_length(), 50);
        let err = make(&EnvConfig {
            name: "ant".into(),
            episode_length: None,
        })
        .err()
        .unwrap();
        let msg = err.to_string();
        assert!(
            msg.contains("\"ant\"") && msg.contains("point_maze"),
            "{msg}"
        );
        assert!(
            make(&EnvConfig {
                episode_length: Some(0),
                ..Default::default()
            })
            .is_err()
        );
        for name in names() {
            let env = make(&EnvConfig {
                name: (*name).to_owned(),
                episode_length: None,
            })
            .unwrap();
            assert_eq!(env.name(), *name);
        }
    }

    #[test]
    fn config_serde_defaults_and_rejects_unknown_fields() {
        let c: EnvConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c, EnvConfig::default());
        assert!(serde_json::from_str::<EnvConfig>(r#"{"nme":"x"}"#).is_err());
    }
}
