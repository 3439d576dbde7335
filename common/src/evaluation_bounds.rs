//! What an honest [`Evaluation`] of a spec can be: the check the coordinator applies to
//! every reported result, and workers to their own before reporting them.
//!
//! An honest evaluation always passes; an evaluation fails when no evaluation of its spec
//! can produce it, or when the policy made it degenerate (NaN or infinite values, from an
//! overflowing policy or physics). The bounds come from the code of the evaluation: the
//! environment's guaranteed ranges ([`Environment::reward_bounds`],
//! [`Environment::return_bounds`], [`Environment::observation_bounds`],
//! [`Environment::position_range`]), the policy's action range
//! ([`Policy::action_range`]), the rollout (every episode takes 1 to `episode_length`
//! steps) and the way each descriptor is computed ([`crate::qd::descriptor`]). f32 rounding
//! is accounted for exactly where the computation allows it (a bound is rounded outward
//! to f32 once; sums and means of values inside f32 bounds stay inside them, rounding
//! being monotone) and with proven slack elsewhere.
//!
//! [`EvaluationBounds::check`] tests, in this order:
//!
//! * `steps`: from `episodes` (every episode takes a step) to `episodes × episode_length`;
//! * `fitness`: finite, and within the mean returns of `steps` steps of rewards in the
//!   reward bounds, intersected with the return bounds;
//! * `reached_goal`: present exactly when the environment has a goal;
//! * the descriptor: its length, finiteness and, per kind,
//!   - `occupancy_l1`, `occupancy_sinkhorn`: every bin a whole number of steps divided by
//!     `steps`, the numbers adding up to `steps` (so the bins are non-negative and sum
//!     to 1; beyond `2^23` steps: bins in `[0, 1]` summing to 1 within `2^-22`);
//!   - `final_xy`: within [`Environment::position_bounds`], the box the descriptor clips
//!     positions to, intersected with [`Environment::position_range`] (a position of the
//!     range clipped to the box stays in both when they overlap);
//!   - `last_state_action`, `snapshots`: per coordinate within `tanh` of the observation
//!     bounds and of the action range (so within `[-1, 1]`);
//!   - `signature`: level 1 (the path's increment) within the width of each squashed
//!     coordinate's range, the diagonal entries `k…k` of level `j` (`D_k^j / j!`) within
//!     the width's power, every entry of level `j` within `V^j / j!` for the largest
//!     variation `V` of a path of `episode_length` points;
//!   - `feet_contact`: in `[0, 1]`; with one episode, every value a whole number of steps
//!     divided by `steps`;
//!   - `random`: in `[0, 1)`, a multiple of `2^-24`;
//! * the reference descriptor `φ′` of the projected metrics ([`crate::qd::projected`]):
//!   empty for environments without a reference space, otherwise checked as its kind
//!   (`final_xy` or `feet_contact`) above;
//! * the transitions: none unless the spec asks for them; otherwise
//!   [`TransitionLayout::validate`] (`steps` finite rows, terminal flags 0 or 1), every
//!   observation and next observation within the observation bounds, every action within
//!   the action range, every reward within the reward bounds, the rows splitting into the
//!   spec's episodes (ending at a terminal flag or after the episode length), within
//!   which each row's next observation is the next row's observation, and the fitness
//!   bit for bit the mean return of the rows' rewards.
//!
//! A check allocates nothing; it reads each value a small constant number of times.

mod descriptor;
mod invalid;
mod transitions;

pub use invalid::InvalidEvaluation;

use crate::env::{self, Environment};
use crate::evaluation::{EvalError, Evaluation, EvaluationSpec};
use crate::kernels::rounding;
use crate::qd::projected;
use crate::rl::policy::{MlpLayout, Policy};
use crate::rl::transition::TransitionLayout;
use descriptor::DescriptorBounds;
use transitions::TransitionBounds;

/// Means over fewer episodes than this of values inside f32 bounds stay inside them
/// exactly: `episodes × bound` is exact in f64 for a bound of 24 significant bits.
const EXACT_MEANS: u32 = 1 << 29;

/// Everything an honest evaluation of one spec can be; built once per spec.
#[derive(Debug, Clone)]
pub struct EvaluationBounds {
    env: &'static str,
    episodes: u32,
    episode_length: u32,
    min_steps: u32,
    max_steps: u32,
    has_goal: bool,
    reward: (f32, f32),
    episode_return: (f32, f32),
    descriptor: DescriptorBounds,
    /// The bounds of the reference descriptor `φ′` and its length (0 and `None` without a
    /// reference space).
    projected: Option<(usize, DescriptorBounds)>,
    transitions: Option<TransitionBounds>,
}

impl EvaluationBounds {
    /// The bounds of the evaluations of `spec`, which must be valid
    /// ([`EvaluationSpec::validate`]); builds the spec's environment once.
    pub fn new(spec: &EvaluationSpec) -> Result<Self, EvalError> {
        spec.validate()?;
        let env = env::make(&spec.env)?;
        let env: &dyn Environment = env.as_ref();
        let layout = MlpLayout::new(env.obs_dim(), &spec.policy.hidden, env.action_dim())?;
        let policy = Policy::new(layout, env.action_low(), env.action_high())?;
        let actions: Vec<(f32, f32)> = policy.action_range().collect();
        let episodes = spec.episodes;
        let episode_length = env.episode_length();
        let max_steps = u64::from(episodes) * u64::from(episode_length);
        let reward = env.reward_bounds();
        let transitions = spec.transitions.then(|| {
            let mut low = vec![0.0; env.obs_dim()];
            let mut high = vec![0.0; env.obs_dim()];
            env.observation_bounds(&mut low, &mut high);
            let obs: Vec<(f32, f32)> = low.into_iter().zip(high).collect();
            TransitionBounds::new(
                TransitionLayout::new(env.obs_dim(), env.action_dim()),
                &obs,
                &actions,
                reward,
                episodes,
                episode_length,
            )
        });
        let (return_low, return_high) = env.return_bounds();
        Ok(Self {
            env: env.name(),
            episodes,
            episode_length,
            min_steps: episodes,
            max_steps: u32::try_from(max_steps).unwrap_or(u32::MAX),
            has_goal: env.reached_goal().is_some(),
            reward,
            episode_return: mean_range(f64::from(return_low), f64::from(return_high), episodes),
            descriptor: DescriptorBounds::new(&spec.descriptor, env, episodes, &actions),
            projected: projected::reference_config(env).map(|config| {
                (
                    config.dim(env),
                    DescriptorBounds::new(&config, env, episodes, &actions),
                )
            }),
            transitions,
        })
    }

    /// Checks `e` against the bounds (see the module documentation); the error names the
    /// first defect found.
    pub fn check(&self, e: &Evaluation) -> Result<(), InvalidEvaluation> {
        if !(self.min_steps..=self.max_steps).contains(&e.steps) {
            return Err(InvalidEvaluation::Steps {
                steps: e.steps,
                episodes: self.episodes,
                episode_length: self.episode_length,
                min: self.min_steps,
                max: self.max_steps,
            });
        }
        if !e.fitness.is_finite() {
            return Err(InvalidEvaluation::FitnessNotFinite { value: e.fitness });
        }
        let (low, high) = self.fitness_range(e.steps);
        if !(low..=high).contains(&e.fitness) {
            return Err(InvalidEvaluation::Fitness {
                value: e.fitness,
                low,
                high,
                steps: e.steps,
                env: self.env,
            });
        }
        if e.reached_goal.is_some() != self.has_goal {
            return Err(InvalidEvaluation::ReachedGoal {
                got: e.reached_goal,
                has_goal: self.has_goal,
                env: self.env,
            });
        }
        self.descriptor.check(&e.descriptor, e.steps)?;
        let expected = self.projected.as_ref().map_or(0, |(dim, _)| *dim);
        if e.projected.len() != expected {
            return Err(InvalidEvaluation::ProjectedLength {
                expected,
                got: e.projected.len(),
            });
        }
        if let Some((_, bounds)) = &self.projected {
            bounds
                .check(&e.projected, e.steps)
                .map_err(|why| InvalidEvaluation::Projected(Box::new(why)))?;
        }
        match &self.transitions {
            Some(t) => t.check(&e.transitions, e.steps, e.fitness),
            None if !e.transitions.is_empty() => Err(InvalidEvaluation::UnexpectedTransitions {
                len: e.transitions.len(),
            }),
            None => Ok(()),
        }
    }

    /// The range of honest fitnesses of evaluations of `steps` steps (`steps` at least
    /// the episodes): the mean over the episodes of their returns, each summed in f64 from
    /// rewards within the reward bounds and within the return bounds.
    ///
    /// Summing `steps` rewards of at least `r` gives at least the same sum of copies of
    /// `r` (f64 addition is monotone in each operand), which is exactly `steps · r` below
    /// [`EXACT_MEANS`] steps; dividing by the episodes and rounding to f32 are monotone too.
    fn fitness_range(&self, steps: u32) -> (f32, f32) {
        let bound = |r: f32| {
            let b = f64::from(steps) * f64::from(r) / f64::from(self.episodes);
            let slack = if steps < EXACT_MEANS {
                0.0
            } else {
                b.abs() * 2f64.powi(-20)
            };
            (b - slack, b + slack)
        };
        let low = (bound(self.reward.0).0 as f32).max(self.episode_return.0);
        let high = (bound(self.reward.1).1 as f32).min(self.episode_return.1);
        (low, high)
    }
}

/// f32 bounds of the mean over `episodes` episodes, summed in f64 in episode order then
/// rounded to f32, of per-episode f64 values in `[low, high]`: the bounds rounded outward
/// to f32, which a mean of values inside them cannot leave (below [`EXACT_MEANS`]
/// episodes; widened by `2^-20` relative beyond).
fn mean_range(low: f64, high: f64, episodes: u32) -> (f32, f32) {
    let slack = |b: f64| {
        if episodes < EXACT_MEANS {
            0.0
        } else {
            b.abs() * 2f64.powi(-20)
        }
    };
    (
        rounding::at_most(low - slack(low)),
        rounding::at_least(high + slack(high)),
    )
}

#[cfg(test)]
mod tests;
