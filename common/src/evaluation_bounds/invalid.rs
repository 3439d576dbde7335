//! Why a reported [`crate::evaluation::Evaluation`] cannot be an honest one.

use crate::rl::transition::{Column, TransitionError};

/// A defect of a reported evaluation that no honest evaluation of its spec has; each
/// message names the value, its position and the bound it breaks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidEvaluation {
    /// `steps` is not between one step per episode and the episode length per episode.
    #[error(
        "steps is {steps}, but {episodes} episodes of 1 to {episode_length} steps take from {min} to {max}"
    )]
    Steps {
        /// The reported steps.
        steps: u32,
        /// Episodes of the spec.
        episodes: u32,
        /// Episode length of the environment.
        episode_length: u32,
        /// Fewest steps (one per episode).
        min: u32,
        /// Most steps (`episodes × episode_length`, at most `u32::MAX`).
        max: u32,
    },
    /// The fitness is NaN or infinite.
    #[error("fitness {value} is not finite")]
    FitnessNotFinite {
        /// The reported fitness.
        value: f32,
    },
    /// The fitness is outside the range of mean returns of the reported steps.
    #[error(
        "fitness {value} is outside [{low}, {high}], the mean returns {steps} steps over the episodes of {env} can have"
    )]
    Fitness {
        /// The reported fitness.
        value: f32,
        /// Lowest mean return.
        low: f32,
        /// Highest mean return.
        high: f32,
        /// The reported steps the range is computed for.
        steps: u32,
        /// The environment.
        env: &'static str,
    },
    /// `reached_goal` is present for an environment without a goal, or missing for one
    /// with a goal.
    #[error(
        "reached_goal is {got:?}, but environment {env} {}",
        if *has_goal { "has a goal, so it must be present" } else { "has no goal, so it must be absent" }
    )]
    ReachedGoal {
        /// The reported flag.
        got: Option<bool>,
        /// Whether the environment has a goal.
        has_goal: bool,
        /// The environment.
        env: &'static str,
    },
    /// The descriptor has the wrong number of values.
    #[error("descriptor {kind} has {got} values, expected {expected}")]
    DescriptorLength {
        /// The descriptor kind's name.
        kind: &'static str,
        /// Required length.
        expected: usize,
        /// Reported length.
        got: usize,
    },
    /// A descriptor value is NaN or infinite.
    #[error("descriptor {kind} value {index} is {value}, not finite")]
    DescriptorNotFinite {
        /// The descriptor kind's name.
        kind: &'static str,
        /// Position of the first such value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A descriptor value is outside the range its kind takes in this environment.
    #[error("descriptor {kind} value {index} is {value}, outside [{low}, {high}]")]
    DescriptorRange {
        /// The descriptor kind's name.
        kind: &'static str,
        /// Position of the first such value.
        index: usize,
        /// The value.
        value: f32,
        /// Lowest honest value.
        low: f32,
        /// Highest honest value.
        high: f32,
    },
    /// A value that counts steps (an occupancy bin, or a foot's contacts in a single
    /// episode) is not a whole number of steps divided by the steps.
    #[error(
        "descriptor {kind} value {index} is {value}, not a whole number of steps divided by the {steps} steps"
    )]
    NotAStepFraction {
        /// The descriptor kind's name.
        kind: &'static str,
        /// Position of the first such value.
        index: usize,
        /// The value.
        value: f32,
        /// The reported steps.
        steps: u32,
    },
    /// The occupancy histogram does not account for every step (an all-zero histogram
    /// has no mass at all).
    #[error(
        "occupancy descriptor has total mass {sum}, not 1: its bins must count all {steps} steps"
    )]
    OccupancyMass {
        /// Sum of the values.
        sum: f64,
        /// The reported steps.
        steps: u32,
    },
    /// A `random` descriptor value is not one the generator draws (a multiple of
    /// `2^-24`).
    #[error("descriptor random value {index} is {value}, not a multiple of 2^-24 as drawn")]
    RandomResolution {
        /// Position of the first such value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// The reference descriptor `φ′` of the projected metrics has the wrong number of
    /// values (none for an environment without a reference space).
    #[error("projected descriptor φ′ has {got} values, expected {expected}")]
    ProjectedLength {
        /// Required length.
        expected: usize,
        /// Reported length.
        got: usize,
    },
    /// The reference descriptor `φ′` fails the checks of its descriptor kind.
    #[error("projected descriptor φ′: {0}")]
    Projected(Box<InvalidEvaluation>),
    /// Transitions were reported although the spec asks for none.
    #[error("{len} transition values reported, but the spec asks for none")]
    UnexpectedTransitions {
        /// Number of values reported.
        len: usize,
    },
    /// The transitions are not `steps` finite rows with 0/1 terminal flags.
    #[error(transparent)]
    Transitions(#[from] TransitionError),
    /// A transition value is outside the environment's bounds: an observation or next
    /// observation outside the observation bounds, an action outside the policy's
    /// action range, a reward outside the reward bounds.
    #[error("transition row {row}, column {column} ({field}) is {value}, outside [{low}, {high}]")]
    TransitionRange {
        /// Row of the first such value.
        row: usize,
        /// Its column.
        column: usize,
        /// What the column holds.
        field: Column,
        /// The value.
        value: f32,
        /// Lowest honest value.
        low: f32,
        /// Highest honest value.
        high: f32,
    },
    /// Within an episode, a row's next observation is not the next row's observation.
    #[error(
        "transition row {row}: next_obs[{index}] is {next}, but the next row's obs[{index}] is {obs}; within an episode they are one observation"
    )]
    TransitionDiscontinuity {
        /// The row.
        row: usize,
        /// The observation coordinate.
        index: usize,
        /// `next_obs[index]` of the row.
        next: f32,
        /// `obs[index]` of the next row.
        obs: f32,
    },
    /// The last rows form no whole episode: they end neither with a terminal flag nor
    /// after the episode length.
    #[error(
        "transition rows {start}..{end} end neither with a terminal flag nor after the episode length {episode_length}"
    )]
    TransitionTail {
        /// First row of the incomplete episode.
        start: usize,
        /// One past its last row.
        end: usize,
        /// Episode length of the environment.
        episode_length: u32,
    },
    /// The transitions split into another number of episodes than the spec's.
    #[error(
        "transitions hold {found} episodes (each ending at a terminal flag or after {episode_length} steps), the spec has {expected}"
    )]
    TransitionEpisodes {
        /// Episodes found.
        found: usize,
        /// Episodes of the spec.
        expected: u32,
        /// Episode length of the environment.
        episode_length: u32,
    },
    /// The fitness is not the mean return of the transitions' rewards, computed as an
    /// evaluation computes it.
    #[error("fitness {fitness} is not {recomputed}, the mean return of the transitions' rewards")]
    FitnessMismatch {
        /// The reported fitness.
        fitness: f32,
        /// The mean return of the reported rewards.
        recomputed: f32,
    },
}
