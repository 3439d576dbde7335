//! Traces: one episode recorded in full for inspection, with the descriptor it earns.
//!
//! A trace holds every observation (the initial one included), every action as the
//! environment applied it (after the policy's scaling to the action bounds), rewards and
//! done flags, for environments with feet their ground contacts in every state (after the
//! reset and after every step, like the observations), and the
//! descriptor of the spec's kind computed from this one episode by the same code an
//! evaluation uses. With one episode per evaluation, tracing a genome from the
//! reset seed of its evaluation's episode gives exactly its fitness
//! ([`Trace::total_return`] rounded to `f32`) and descriptor.

use serde::Serialize;

use crate::env;
use crate::evaluation::{EvalError, EvaluationSpec};
use crate::qd::cvt::Centroids;
use crate::qd::descriptor::{DescriptorAccumulator, DescriptorError};
use crate::rl::policy::{MlpLayout, Policy, PolicyError};
use crate::rollout::{Episode, rollout, rollout_actions};

/// What chooses the actions of a traced episode.
#[derive(Debug, Clone, Copy)]
pub enum Controls<'a> {
    /// A genome of the spec's policy layout, acting closed loop.
    Policy(&'a [f32]),
    /// A fixed sequence of actions, one row of `action_dim` values per step, replayed open
    /// loop: the episode ends at a done step, after the last row or at the episode length.
    Actions(&'a [Vec<f32>]),
}

/// One recorded episode (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trace {
    /// Registry name of the environment.
    pub environment: String,
    /// The reset seed.
    pub seed: u64,
    /// Number of steps taken.
    pub steps: usize,
    /// Undiscounted return, summed in `f64` in step order.
    pub total_return: f64,
    /// Whether the episode ended in the goal; `None` for environments without a goal.
    pub reached_goal: Option<bool>,
    /// The position after the last step, for environments with a position. (The
    /// `final_xy` descriptor is not this: it takes the position before the last step,
    /// clipped to the environment's position bounds.)
    pub final_position: Option<[f32; 2]>,
    /// The descriptor of this episode, of the spec's kind.
    pub descriptor: Vec<f32>,
    /// `steps + 1` observations: the one after reset, then the one after each step.
    pub observations: Vec<Vec<f32>>,
    /// The `steps` actions as applied to the environment.
    pub actions: Vec<Vec<f32>>,
    /// The `steps` rewards.
    pub rewards: Vec<f32>,
    /// The `steps` done flags; only the last can be set.
    pub dones: Vec<bool>,
    /// For environments with feet, `steps + 1` rows of one value per foot, like the
    /// observations: row 0 after the reset, row `t + 1` after step `t`; 1.0 if it touched
    /// the ground, 0.0 if not. The `feet_contact` descriptor averages the first `steps`
    /// rows, the states the actions were taken in. `None` (and left out of the JSON) for
    /// environments without feet.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feet_contact: Option<Vec<Vec<f32>>>,
}

/// Errors of tracing an episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
    /// The spec is invalid, or the genome does not fit it.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The policy could not be built or run.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The descriptor could not be computed.
    #[error(transparent)]
    Descriptor(#[from] DescriptorError),
    /// An open-loop episode needs at least one action.
    #[error("the action sequence is empty")]
    NoActions,
    /// An action row does not have the environment's action length.
    #[error("action {step} has {got} values, but {env} takes {expected}")]
    ActionLength {
        /// Index of the row.
        step: usize,
        /// The environment's name.
        env: &'static str,
        /// The environment's action length.
        expected: usize,
        /// The row's length.
        got: usize,
    },
    /// An action value is NaN or infinite.
    #[error("value {index} of action {step} is not finite")]
    NonFiniteAction {
        /// Index of the row.
        step: usize,
        /// Position of the value in the row.
        index: usize,
    },
}

/// Plays one episode of the environment of `spec` from reset seed `seed` with `controls`,
/// and records it.
///
/// The descriptor is of `spec.descriptor`'s kind, over this one episode; the occupancy
/// descriptor needs `occupancy` (the centroids of the run), the random descriptor is drawn
/// from `task_seed`, other descriptors ignore both. `spec.episodes` is not used.
pub fn trace(
    spec: &EvaluationSpec,
    occupancy: Option<&Centroids>,
    controls: Controls<'_>,
    seed: u64,
    task_seed: u64,
) -> Result<Trace, TraceError> {
    spec.validate()?;
    let mut environment = env::make(&spec.env).map_err(EvalError::from)?;
    let mut descriptor =
        DescriptorAccumulator::new(&spec.descriptor, environment.as_ref(), occupancy)?;
    let mut episode = Episode::default();
    match controls {
        Controls::Policy(genome) => {
            let layout = MlpLayout::new(
                environment.obs_dim(),
                &spec.policy.hidden,
                environment.action_dim(),
            )?;
            let expected = layout.num_params();
            if genome.len() != expected {
                return Err(EvalError::GenomeLength {
                    expected,
                    got: genome.len(),
                }
                .into());
            }
            if let Some(index) = genome.iter().position(|v| !v.is_finite()) {
                return Err(EvalError::NonFiniteGenome { index }.into());
            }
            let mut policy =
                Policy::new(layout, environment.action_low(), environment.action_high())?;
            rollout(
                environment.as_mut(),
                &mut policy,
                genome,
                seed,
                &mut episode,
            )?;
        }
        Controls::Actions(rows) => {
            let flat = flatten_actions(rows, environment.name(), environment.action_dim())?;
            rollout_actions(environment.as_mut(), &flat, seed, &mut episode);
        }
    }
    descriptor.add_episode(&episode)?;
    let mut values = Vec::with_capacity(descriptor.dim());
    descriptor.finish(task_seed, &mut values)?;
    Ok(Trace::new(environment.name(), seed, &episode, values))
}

/// The rows of `actions` concatenated, each checked to have `action_dim` finite values.
fn flatten_actions(
    actions: &[Vec<f32>],
    env: &'static str,
    action_dim: usize,
) -> Result<Vec<f32>, TraceError> {
    if actions.is_empty() {
        return Err(TraceError::NoActions);
    }
    let mut flat = Vec::with_capacity(actions.len() * action_dim);
    for (step, row) in actions.iter().enumerate() {
        if row.len() != action_dim {
            return Err(TraceError::ActionLength {
                step,
                env,
                expected: action_dim,
                got: row.len(),
            });
        }
        if let Some(index) = row.iter().position(|v| !v.is_finite()) {
            return Err(TraceError::NonFiniteAction { step, index });
        }
        flat.extend_from_slice(row);
    }
    Ok(flat)
}

impl Trace {
    /// The trace of `episode`, played from `seed` in `environment`, with its descriptor.
    fn new(environment: &str, seed: u64, episode: &Episode, descriptor: Vec<f32>) -> Self {
        let steps = episode.len();
        let mut observations: Vec<Vec<f32>> = (0..steps)
            .map(|t| episode.observation(t).to_vec())
            .collect();
        observations.push(episode.final_observation.clone());
        Self {
            environment: environment.to_owned(),
            seed,
            steps,
            total_return: episode.total_reward(),
            reached_goal: episode.reached_goal,
            final_position: episode.final_position,
            descriptor,
            observations,
            actions: (0..steps).map(|t| episode.action(t).to_vec()).collect(),
            rewards: episode.rewards.clone(),
            dones: episode.dones.clone(),
            feet_contact: (episode.feet > 0).then(|| {
                (0..=steps)
                    .map(|t| episode.feet_contact(t).to_vec())
                    .collect()
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EnvConfig;
    use crate::evaluation::Evaluator;
    use crate::evaluation::tests::{genome, occupancy};
    use crate::qd::descriptor::{DescriptorConfig, DescriptorKind};
    use crate::seed::{self, Stream};

    fn with_kind(kind: DescriptorKind) -> EvaluationSpec {
        EvaluationSpec {
            descriptor: DescriptorConfig {
                kind,
                ..Default::default()
            },
            ..Default::default()
        }
    }

    #[test]
    fn records_every_step_consistently() {
        let spec = EvaluationSpec::default();
        let centroids = occupancy(500);
        let g = genome(&spec, 1);
        let t = trace(&spec, Some(&centroids), Controls::Policy(&g), 9, 0).unwrap();
        assert_eq!(t.environment, "point_maze");
        assert_eq!(t.seed, 9);
        assert!(t.steps > 0 && t.steps <= 200);
        assert_eq!(t.observations.len(), t.steps + 1);
        assert_eq!(t.actions.len(), t.steps);
        assert_eq!(t.rewards.len(), t.steps);
        assert_eq!(t.dones.len(), t.steps);
        assert!(t.dones[..t.steps - 1].iter().all(|d| !d));
        assert!(t.observations.iter().all(|o| o.len() == 2));
        assert!(t.actions.iter().all(|a| a.len() == 2));
        assert_eq!(
            t.final_position.map(|p| p.to_vec()).as_ref(),
            t.observations.last()
        );
        let sum: f64 = t.rewards.iter().map(|&r| f64::from(r)).sum();
        assert_eq!(t.total_return, sum);
        assert_eq!(t.descriptor.len(), 500);
        // Replaying its actions open loop gives the same trace.
        let open = trace(&spec, Some(&centroids), Controls::Actions(&t.actions), 9, 0).unwrap();
        assert_eq!(open, t);
    }

    #[test]
    fn matches_the_evaluation_of_its_episode_seed() {
        let centroids = occupancy(500);
        for kind in [
            DescriptorKind::OccupancyL1,
            DescriptorKind::FinalXy,
            DescriptorKind::LastStateAction,
            DescriptorKind::Random,
        ] {
            let spec = with_kind(kind);
            let g = genome(&spec, 2);
            let mut ev = Evaluator::new(&spec, Some(centroids.clone())).unwrap();
            let task_seed = 77;
            let evaluation = ev.evaluate(&g, task_seed).unwrap();
            let episode_seed = seed::derive(task_seed, Stream::Episode, &[0]);
            let t = trace(
                &spec,
                Some(&centroids),
                Controls::Policy(&g),
                episode_seed,
                task_seed,
            )
            .unwrap();
            assert_eq!(
                (t.total_return as f32).to_bits(),
                evaluation.fitness.to_bits()
            );
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&t.descriptor),
                bits(&evaluation.descriptor),
                "{kind:?}"
            );
            assert_eq!(t.reached_goal, evaluation.reached_goal);
            assert_eq!(t.steps, evaluation.steps as usize);
        }
    }

    #[test]
    fn feet_contacts_are_written_only_for_environments_with_feet() {
        use crate::rollout::tests::Feet;
        let mut episode = Episode::default();
        let actions = Feet::actions([&[true, false, true], &[false, false, true]]);
        rollout_actions(&mut Feet::new(u32::MAX), &actions, 0, &mut episode);
        let t = Trace::new("feet", 0, &episode, vec![1.0 / 3.0, 0.0]);
        // The reset state's row, then one after each step.
        let rows = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.0],
            vec![0.0, 0.0],
            vec![1.0, 1.0],
        ];
        assert_eq!(t.feet_contact.as_ref(), Some(&rows));
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["feet_contact"], serde_json::json!(rows));
        // Without feet the schema is unchanged: no `feet_contact` key.
        let spec = with_kind(DescriptorKind::FinalXy);
        let t = trace(&spec, None, Controls::Actions(&[vec![0.0; 2]]), 3, 0).unwrap();
        assert_eq!(t.feet_contact, None);
        let json = serde_json::to_value(&t).unwrap();
        assert!(json.get("feet_contact").is_none(), "{json}");
    }

    #[test]
    fn zero_actions_keep_the_point_at_its_reset_position() {
        let spec = with_kind(DescriptorKind::FinalXy);
        let t = trace(&spec, None, Controls::Actions(&vec![vec![0.0; 2]; 5]), 3, 0).unwrap();
        assert_eq!(t.steps, 5);
        assert!(t.observations.iter().all(|o| *o == t.observations[0]));
        assert_eq!(t.descriptor, t.observations[0]);
        assert_eq!(t.reached_goal, Some(false));
        // A sequence longer than the episode is cut at the episode length.
        let short = EvaluationSpec {
            env: EnvConfig {
                episode_length: Some(4),
                ..Default::default()
            },
            ..spec.clone()
        };
        let t = trace(
            &short,
            None,
            Controls::Actions(&vec![vec![0.0; 2]; 9]),
            3,
            0,
        )
        .unwrap();
        assert_eq!(t.steps, 4);
    }

    #[test]
    fn rejects_bad_genomes_and_actions() {
        let spec = with_kind(DescriptorKind::FinalXy);
        let n = spec.genome_len().unwrap();
        assert_eq!(
            trace(&spec, None, Controls::Policy(&vec![0.0; n + 1]), 0, 0),
            Err(TraceError::Eval(EvalError::GenomeLength {
                expected: n,
                got: n + 1
            }))
        );
        let mut bad = vec![0.0; n];
        bad[5] = f32::INFINITY;
        assert_eq!(
            trace(&spec, None, Controls::Policy(&bad), 0, 0),
            Err(TraceError::Eval(EvalError::NonFiniteGenome { index: 5 }))
        );
        assert_eq!(
            trace(&spec, None, Controls::Actions(&[]), 0, 0),
            Err(TraceError::NoActions)
        );
        let err = trace(
            &spec,
            None,
            Controls::Actions(&[vec![0.0, 0.0], vec![1.0]]),
            0,
            0,
        )
        .unwrap_err();
        assert_eq!(
            err,
            TraceError::ActionLength {
                step: 1,
                env: "point_maze",
                expected: 2,
                got: 1
            }
        );
        assert_eq!(
            err.to_string(),
            "action 1 has 1 values, but point_maze takes 2"
        );
        assert_eq!(
            trace(&spec, None, Controls::Actions(&[vec![0.0, f32::NAN]]), 0, 0),
            Err(TraceError::NonFiniteAction { step: 0, index: 1 })
        );
        // The occupancy descriptor needs its centroids.
        let occupancy_spec = EvaluationSpec::default();
        assert_eq!(
            trace(
                &occupancy_spec,
                None,
                Controls::Actions(&[vec![0.0; 2]]),
                0,
                0
            ),
            Err(TraceError::Descriptor(DescriptorError::MissingOccupancy))
        );
    }
}
