//! Evaluation of a genome: episodes, fitness and descriptor of one task.
//!
//! Episode `e` of a task with seed `task_seed` resets the environment with
//! `seed::derive(task_seed, Stream::Episode, &[e])`. The fitness is the undiscounted return,
//! averaged over episodes (returns summed in `f64` in step order, averaged in episode order,
//! then rounded to `f32`). The result is a pure function of the spec, the occupancy
//! centroids, the genome and the task seed.
//!
//! With [`EvaluationSpec::transitions`] set, the evaluation also carries every step of its
//! episodes, packed as described in [`crate::rl::transition`].

use serde::{Deserialize, Serialize};

use crate::env::{self, EnvConfig, EnvError, Environment};
use crate::qd::cvt::Centroids;
use crate::qd::descriptor::{DescriptorAccumulator, DescriptorConfig, DescriptorError};
use crate::qd::projected;
use crate::rl::policy::{MlpLayout, Policy, PolicyConfig, PolicyError};
use crate::rl::transition::TransitionLayout;
use crate::rollout::{Episode, rollout};
use crate::seed::{self, Stream};

/// Everything that defines how a genome is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationSpec {
    /// The environment.
    pub env: EnvConfig,
    /// The policy network.
    pub policy: PolicyConfig,
    /// The behavioural descriptor.
    pub descriptor: DescriptorConfig,
    /// Episodes per evaluation (at least 1).
    pub episodes: u32,
    /// Return packed transitions with the evaluation (see [`crate::rl::transition`]).
    ///
    /// Left out of the JSON when false, so the spec (and its content hash) of runs that do
    /// not ask for transitions is what it was before the field existed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub transitions: bool,
}

impl Default for EvaluationSpec {
    fn default() -> Self {
        Self {
            env: EnvConfig::default(),
            policy: PolicyConfig::default(),
            descriptor: DescriptorConfig::default(),
            episodes: 1,
            transitions: false,
        }
    }
}

/// Errors of evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The environment could not be built.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The policy is misconfigured or does not fit the environment.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// The descriptor is misconfigured or lacks its occupancy centroids.
    #[error(transparent)]
    Descriptor(#[from] DescriptorError),
    /// An evaluation needs at least one episode.
    #[error("episodes must be at least 1")]
    ZeroEpisodes,
    /// A genome value is NaN or infinite.
    #[error("genome value {index} is not finite")]
    NonFiniteGenome {
        /// Position of the first such value.
        index: usize,
    },
    /// The genome does not fit the policy layout.
    #[error("genome has {got} values, the policy layout needs {expected}")]
    GenomeLength {
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

impl EvaluationSpec {
    /// The policy layout: environment observation -> hidden layers -> environment action.
    pub fn layout(&self) -> Result<MlpLayout, EvalError> {
        let env = env::make(&self.env)?;
        Ok(MlpLayout::new(
            env.obs_dim(),
            &self.policy.hidden,
            env.action_dim(),
        )?)
    }

    /// Length of a genome.
    pub fn genome_len(&self) -> Result<usize, EvalError> {
        Ok(self.layout()?.num_params())
    }

    /// Dimension of the descriptor.
    pub fn descriptor_dim(&self) -> Result<usize, EvalError> {
        let env = env::make(&self.env)?;
        Ok(self.descriptor.dim(env.as_ref()))
    }

    /// Dimension of the reference descriptor `φ′` of the projected metrics, 0 for
    /// environments without a reference space.
    pub fn projected_dim(&self) -> Result<usize, EvalError> {
        let env = env::make(&self.env)?;
        Ok(projected::reference_box(env.as_ref()).map_or(0, |(low, _)| low.len()))
    }

    /// The row shape of the transitions of this spec's environment.
    pub fn transition_layout(&self) -> Result<TransitionLayout, EvalError> {
        let env = env::make(&self.env)?;
        Ok(TransitionLayout::new(env.obs_dim(), env.action_dim()))
    }

    /// Lowest possible fitness: the minimum reward per step times the episode length
    /// (`-2.3431 * 200` for the default PointMaze). Minus this is the QD-score offset.
    pub fn min_fitness(&self) -> Result<f32, EvalError> {
        let env = env::make(&self.env)?;
        Ok(env.min_reward_per_step() * env.episode_length() as f32)
    }

    /// Checks the whole spec against the environment it names.
    pub fn validate(&self) -> Result<(), EvalError> {
        if self.episodes == 0 {
            return Err(EvalError::ZeroEpisodes);
        }
        self.policy.validate()?;
        let env = env::make(&self.env)?;
        MlpLayout::new(env.obs_dim(), &self.policy.hidden, env.action_dim())?;
        self.descriptor.space(env.as_ref())?;
        Ok(())
    }
}

/// Result of evaluating one genome on one task.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// Mean undiscounted return over the episodes.
    pub fitness: f32,
    /// The behavioural descriptor.
    pub descriptor: Vec<f32>,
    /// The reference descriptor `φ′` of the projected metrics ([`crate::qd::projected`]),
    /// whatever the archive's descriptor; empty for environments without a reference space.
    pub projected: Vec<f32>,
    /// For environments with a goal: true only if every episode ended in the goal.
    pub reached_goal: Option<bool>,
    /// Environment steps taken, summed over episodes.
    pub steps: u32,
    /// The packed transitions of all episodes, in episode order (`steps` rows of the spec's
    /// [`TransitionLayout`]); empty unless the spec asks for transitions.
    pub transitions: Vec<f32>,
}

/// Evaluates genomes for one [`EvaluationSpec`], reusing its environment, policy scratch,
/// episode buffers and descriptor accumulator across calls.
#[derive(Debug)]
pub struct Evaluator {
    episodes: u32,
    env: Box<dyn Environment>,
    policy: Policy,
    descriptor: DescriptorAccumulator,
    /// The reference descriptor's accumulator, for environments with a reference space.
    reference: Option<DescriptorAccumulator>,
    buffers: Vec<Episode>,
    transitions: Option<TransitionLayout>,
}

impl Evaluator {
    /// An evaluator for `spec`. The occupancy descriptor needs `occupancy`, the occupancy
    /// centroids (`occupancy_centroids` points in `[-1, 1]^(obs_dim + action_dim)`); other
    /// descriptors ignore it.
    pub fn new(spec: &EvaluationSpec, occupancy: Option<Centroids>) -> Result<Self, EvalError> {
        spec.validate()?;
        let env = env::make(&spec.env)?;
        let layout = MlpLayout::new(env.obs_dim(), &spec.policy.hidden, env.action_dim())?;
        let policy = Policy::new(layout, env.action_low(), env.action_high())?;
        let descriptor =
            DescriptorAccumulator::new(&spec.descriptor, env.as_ref(), occupancy.as_ref())?;
        let reference = projected::reference_config(env.as_ref())
            .map(|config| DescriptorAccumulator::new(&config, env.as_ref(), None))
            .transpose()?;
        Ok(Self {
            reference,
            episodes: spec.episodes,
            policy,
            descriptor,
            buffers: Vec::new(),
            transitions: spec
                .transitions
                .then(|| TransitionLayout::new(env.obs_dim(), env.action_dim())),
            env,
        })
    }

    /// Length of the genomes this evaluator takes.
    pub fn genome_len(&self) -> usize {
        self.policy.layout().num_params()
    }

    /// Dimension of the descriptors it produces.
    pub fn descriptor_dim(&self) -> usize {
        self.descriptor.dim()
    }

    /// Dimension of the reference descriptors `φ′` it produces (0 without a reference space).
    pub fn projected_dim(&self) -> usize {
        self.reference
            .as_ref()
            .map_or(0, DescriptorAccumulator::dim)
    }

    /// The transition layout, when the evaluator packs transitions.
    pub fn transition_layout(&self) -> Option<TransitionLayout> {
        self.transitions
    }

    /// The environment (in the state the last episode left it).
    pub fn env(&self) -> &dyn Environment {
        self.env.as_ref()
    }

    /// Evaluates `genome` on the task with seed `task_seed`; genomes of the wrong length or
    /// with non-finite values are rejected. When the spec asks for transitions they are
    /// packed into [`Evaluation::transitions`], one allocation of exactly their size.
    pub fn evaluate(&mut self, genome: &[f32], task_seed: u64) -> Result<Evaluation, EvalError> {
        let mut buffers = std::mem::take(&mut self.buffers);
        let result = self.evaluate_with_episodes(genome, task_seed, &mut buffers);
        self.buffers = buffers;
        result
    }

    /// Position of the first of `task_seeds` on which `genome` evaluates to exactly
    /// `fitness` and `descriptor` (bit for bit); `None` if none does.
    ///
    /// Recovers the task an archived elite was evaluated on from the candidate seeds of its
    /// generation, since an evaluation is a pure function of the genome and the task seed.
    pub fn find_task(
        &mut self,
        genome: &[f32],
        fitness: f32,
        descriptor: &[f32],
        task_seeds: impl IntoIterator<Item = u64>,
    ) -> Result<Option<usize>, EvalError> {
        let same_bits = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        for (i, task_seed) in task_seeds.into_iter().enumerate() {
            let e = self.evaluate(genome, task_seed)?;
            if e.fitness.to_bits() == fitness.to_bits() && same_bits(&e.descriptor, descriptor) {
                return Ok(Some(i));
            }
        }
        Ok(None)
    }

    /// Like [`Evaluator::evaluate`], and leaves the recorded episodes in `episodes` (resized
    /// to the number of episodes, its buffers reused).
    pub fn evaluate_with_episodes(
        &mut self,
        genome: &[f32],
        task_seed: u64,
        episodes: &mut Vec<Episode>,
    ) -> Result<Evaluation, EvalError> {
        let expected = self.genome_len();
        if genome.len() != expected {
            return Err(EvalError::GenomeLength {
                expected,
                got: genome.len(),
            });
        }
        if let Some(index) = genome.iter().position(|v| !v.is_finite()) {
            return Err(EvalError::NonFiniteGenome { index });
        }
        episodes.resize_with(self.episodes as usize, Episode::default);
        self.descriptor.reset();
        if let Some(reference) = &mut self.reference {
            reference.reset();
        }
        let mut returns = 0.0f64;
        let mut steps = 0u32;
        let mut reached_goal: Option<bool> = None;
        for (e, episode) in episodes.iter_mut().enumerate() {
            let seed = seed::derive(task_seed, Stream::Episode, &[e as u64]);
            rollout(self.env.as_mut(), &mut self.policy, genome, seed, episode)?;
            self.descriptor.add_episode(episode)?;
            if let Some(reference) = &mut self.reference {
                reference.add_episode(episode)?;
            }
            returns += episode.total_reward();
            steps = steps.saturating_add(u32::try_from(episode.len()).unwrap_or(u32::MAX));
            reached_goal = match (e, reached_goal, episode.reached_goal) {
                (0, _, r) => r,
                (_, Some(all), Some(r)) => Some(all && r),
                _ => None,
            };
        }
        let fitness = (returns / f64::from(self.episodes)) as f32;
        let mut descriptor = Vec::with_capacity(self.descriptor.dim());
        self.descriptor.finish(task_seed, &mut descriptor)?;
        let mut projected = Vec::new();
        if let Some(reference) = &self.reference {
            projected.reserve_exact(reference.dim());
            reference.finish(task_seed, &mut projected)?;
        }
        // One allocation of exactly the result's size; the episode buffers are the reused ones.
        let transitions = match self.transitions {
            Some(layout) => {
                let rows: usize = episodes.iter().map(Episode::len).sum();
                let mut data = Vec::with_capacity(rows * layout.width());
                for episode in episodes.iter() {
                    layout.pack_episode(episode, &mut data);
                }
                data
            }
            None => Vec::new(),
        };
        Ok(Evaluation {
            fitness,
            descriptor,
            projected,
            reached_goal,
            steps,
            transitions,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::qd::descriptor::DescriptorKind;
    use crate::rl::policy::init_genome;
    use rand::Rng;

    /// `k` random occupancy centroids in `[-1, 1]^4` (PointMaze's state-action space).
    pub(crate) fn occupancy(k: usize) -> Centroids {
        let mut rng = seed::rng(11);
        Centroids::new(
            4,
            (0..k * 4).map(|_| rng.random_range(-1.0f32..1.0)).collect(),
        )
        .unwrap()
    }

    /// A fresh genome of `spec`'s policy from seed `s`.
    pub(crate) fn genome(spec: &EvaluationSpec, s: u64) -> Vec<f32> {
        init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(s))
    }

    fn bits(e: &Evaluation) -> (u32, Vec<u32>, Option<bool>, u32) {
        (
            e.fitness.to_bits(),
            e.descriptor.iter().map(|v| v.to_bits()).collect(),
            e.reached_goal,
            e.steps,
        )
    }

    #[test]
    fn evaluation_is_deterministic_and_seed_dependent() {
        let spec = EvaluationSpec {
            episodes: 2,
            ..Default::default()
        };
        let g = genome(&spec, 1);
        let mut a = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        let mut b = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        let x = a.evaluate(&g, 42).unwrap();
        // A different genome in between must not leak state.
        a.evaluate(&genome(&spec, 2), 7).unwrap();
        let y = a.evaluate(&g, 42).unwrap();
        let z = b.evaluate(&g, 42).unwrap();
        assert_eq!(bits(&x), bits(&y));
        assert_eq!(bits(&x), bits(&z));
        let w = a.evaluate(&g, 43).unwrap();
        assert_ne!(bits(&x), bits(&w));
        assert_eq!(x.descriptor.len(), 500);
        assert_eq!(x.steps, 400);
        assert_eq!(x.reached_goal, Some(false));
        let total: f32 = x.descriptor.iter().sum();
        assert!((total - 1.0).abs() < 1e-4);
        assert!(x.fitness < 0.0 && x.fitness >= spec.min_fitness().unwrap());
    }

    #[test]
    fn fitness_is_the_mean_return_and_episodes_are_handed_back() {
        let spec = EvaluationSpec {
            episodes: 3,
            ..Default::default()
        };
        let g = genome(&spec, 4);
        let mut ev = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        let mut episodes = Vec::new();
        let r = ev.evaluate_with_episodes(&g, 5, &mut episodes).unwrap();
        assert_eq!(episodes.len(), 3);
        let mean = episodes.iter().map(Episode::total_reward).sum::<f64>() / 3.0;
        assert_eq!(r.fitness, mean as f32);
        // Each episode uses its own derived seed.
        assert_ne!(episodes[0].observations[..2], episodes[1].observations[..2]);
        assert_eq!(r, ev.evaluate(&g, 5).unwrap());
    }

    #[test]
    fn errors_on_wrong_genome_and_missing_occupancy() {
        let spec = EvaluationSpec::default();
        assert_eq!(
            spec.genome_len().unwrap(),
            2 * 16 + 16 + 16 * 16 + 16 + 16 * 2 + 2
        );
        assert_eq!(spec.descriptor_dim().unwrap(), 500);
        assert!(matches!(
            Evaluator::new(&spec, None),
            Err(EvalError::Descriptor(DescriptorError::MissingOccupancy))
        ));
        assert!(matches!(
            Evaluator::new(&spec, Some(occupancy(10))),
            Err(EvalError::Descriptor(
                DescriptorError::OccupancyShape { .. }
            ))
        ));
        let mut ev = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        let n = ev.genome_len();
        assert_eq!(
            ev.evaluate(&vec![0.0; n - 1], 0),
            Err(EvalError::GenomeLength {
                expected: n,
                got: n - 1
            })
        );
        let mut bad = vec![0.0; n];
        bad[3] = f32::NAN;
        assert_eq!(
            ev.evaluate(&bad, 0),
            Err(EvalError::NonFiniteGenome { index: 3 })
        );
        let zero = EvaluationSpec {
            episodes: 0,
            ..Default::default()
        };
        assert_eq!(zero.validate(), Err(EvalError::ZeroEpisodes));
        let unknown = EvaluationSpec {
            env: EnvConfig {
                name: "nope".into(),
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(matches!(unknown.validate(), Err(EvalError::Env(_))));
    }

    #[test]
    fn feet_contact_describes_the_rapier_robots_reproducibly() {
        for (name, feet) in [("ant_uni", 4), ("walker2d_uni", 2)] {
            let spec = EvaluationSpec {
                env: EnvConfig {
                    name: name.into(),
                    episode_length: Some(60),
                    ..Default::default()
                },
                descriptor: DescriptorConfig {
                    kind: DescriptorKind::FeetContact,
                    ..Default::default()
                },
                episodes: 2,
                ..Default::default()
            };
            assert_eq!(spec.descriptor_dim().unwrap(), feet);
            let mut ev = Evaluator::new(&spec, None).unwrap();
            let g = genome(&spec, 4);
            let r = ev.evaluate(&g, 9).unwrap();
            assert_eq!(r.descriptor.len(), feet);
            assert!(
                r.descriptor.iter().all(|d| (0.0..=1.0).contains(d)),
                "{r:?}"
            );
            // Standing or falling, a robot's feet touch the ground for part of the time.
            assert!(
                r.descriptor.iter().any(|&d| d > 0.0),
                "{name}: {:?}",
                r.descriptor
            );
            let again = Evaluator::new(&spec, None)
                .unwrap()
                .evaluate(&g, 9)
                .unwrap();
            assert_eq!(r.fitness.to_bits(), again.fitness.to_bits());
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&r.descriptor), bits(&again.descriptor));
            // QDax's timing: the states s_0..s_{T-1}, the reset state's contacts (none on
            // Rapier) included, the contacts after the last step left out.
            let mut eps = Vec::new();
            let mut ev = Evaluator::new(&spec, None).unwrap();
            let r = ev.evaluate_with_episodes(&g, 9, &mut eps).unwrap();
            let mut sums = vec![0.0f64; feet];
            for ep in &eps {
                assert_eq!(ep.feet_contact.len(), (ep.len() + 1) * feet);
                assert!(ep.feet_contact(0).iter().all(|&c| c == 0.0), "{name}");
                for (foot, s) in sums.iter_mut().enumerate() {
                    let touched: f64 = (0..ep.len())
                        .map(|t| f64::from(ep.feet_contact(t)[foot]))
                        .sum();
                    *s += touched / ep.len() as f64;
                }
            }
            let n = eps.len() as f64;
            let expected: Vec<f32> = sums.iter().map(|&s| (s / n) as f32).collect();
            assert_eq!(r.descriptor, expected, "{name}");
        }
    }

    /// φ′ is the `final_xy` (mazes, `ant_omni`, ...) or `feet_contact` (`ant_uni`,
    /// `walker2d_uni`) descriptor of the same episodes, whatever the archive's descriptor;
    /// `cart_pole` has none.
    #[test]
    fn projected_descriptor_is_the_reference_descriptor_of_the_same_episodes() {
        for (name, reference, length) in [
            ("point_maze", DescriptorKind::FinalXy, 50),
            ("square_maze", DescriptorKind::FinalXy, 30),
            ("ant_omni", DescriptorKind::FinalXy, 20),
            ("walker2d_uni", DescriptorKind::FeetContact, 20),
            ("ant_uni", DescriptorKind::FeetContact, 20),
        ] {
            let spec = |kind| EvaluationSpec {
                env: EnvConfig {
                    name: name.into(),
                    episode_length: Some(length),
                    ..Default::default()
                },
                descriptor: DescriptorConfig {
                    kind,
                    ..Default::default()
                },
                episodes: 2,
                ..Default::default()
            };
            let random = spec(DescriptorKind::Random);
            let direct = spec(reference);
            let g = genome(&random, 8);
            let a = Evaluator::new(&random, None)
                .unwrap()
                .evaluate(&g, 3)
                .unwrap();
            let b = Evaluator::new(&direct, None)
                .unwrap()
                .evaluate(&g, 3)
                .unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.projected), bits(&b.descriptor), "{name}");
            assert_eq!(bits(&b.projected), bits(&b.descriptor), "{name}");
            assert_eq!(a.projected.len(), random.projected_dim().unwrap());
            assert_eq!(a.fitness.to_bits(), b.fitness.to_bits());
        }
        let spec = EvaluationSpec {
            env: EnvConfig {
                name: "cart_pole".into(),
                episode_length: Some(20),
                ..Default::default()
            },
            descriptor: DescriptorConfig {
                kind: DescriptorKind::Random,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut ev = Evaluator::new(&spec, None).unwrap();
        assert_eq!(ev.projected_dim(), 0);
        assert!(
            ev.evaluate(&genome(&spec, 1), 2)
                .unwrap()
                .projected
                .is_empty()
        );
    }

    #[test]
    fn other_descriptors_need_no_centroids() {
        for kind in [
            DescriptorKind::FinalXy,
            DescriptorKind::LastStateAction,
            DescriptorKind::Random,
        ] {
            let spec = EvaluationSpec {
                descriptor: DescriptorConfig {
                    kind,
                    ..Default::default()
                },
                ..Default::default()
            };
            let mut ev = Evaluator::new(&spec, None).unwrap();
            let r = ev.evaluate(&genome(&spec, 3), 1).unwrap();
            assert_eq!(r.descriptor.len(), spec.descriptor_dim().unwrap());
            assert_eq!(ev.descriptor_dim(), r.descriptor.len());
        }
        let spec = EvaluationSpec {
            descriptor: DescriptorConfig {
                kind: DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut ev = Evaluator::new(&spec, None).unwrap();
        let mut eps = Vec::new();
        let r = ev
            .evaluate_with_episodes(&genome(&spec, 3), 1, &mut eps)
            .unwrap();
        // PointMaze's observation is its position: the one before the last step, inside
        // the bounds.
        let last = eps[0].len() - 1;
        assert_eq!(r.descriptor, eps[0].observation(last));
    }

    #[test]
    fn find_task_recovers_the_seed_of_an_evaluation() {
        let spec = EvaluationSpec::default();
        let g = genome(&spec, 8);
        let mut ev = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        let seeds: Vec<u64> = (0..6).map(|i| seed::task_seed(3, 2, i)).collect();
        let e = ev.evaluate(&g, seeds[4]).unwrap();
        assert_eq!(
            ev.find_task(&g, e.fitness, &e.descriptor, seeds.iter().copied()),
            Ok(Some(4))
        );
        assert_eq!(
            ev.find_task(&g, e.fitness, &e.descriptor, seeds[..4].iter().copied()),
            Ok(None)
        );
        assert_eq!(
            ev.find_task(&g, e.fitness + 1.0, &e.descriptor, seeds.iter().copied()),
            Ok(None)
        );
    }

    #[test]
    fn spec_serde_defaults() {
        let spec: EvaluationSpec = serde_json::from_str("{}").unwrap();
        assert_eq!(spec, EvaluationSpec::default());
        let json = serde_json::to_string(&spec).unwrap();
        assert_eq!(serde_json::from_str::<EvaluationSpec>(&json).unwrap(), spec);
        assert!(serde_json::from_str::<EvaluationSpec>(r#"{"episode":2}"#).is_err());
    }

    #[test]
    fn transitions_are_packed_in_episode_order_when_asked_for() {
        let spec = EvaluationSpec {
            episodes: 3,
            transitions: true,
            ..Default::default()
        };
        let layout = spec.transition_layout().unwrap();
        assert_eq!(layout, TransitionLayout::new(2, 2));
        let g = genome(&spec, 6);
        let mut ev = Evaluator::new(&spec, Some(occupancy(500))).unwrap();
        assert_eq!(ev.transition_layout(), Some(layout));
        let mut episodes = Vec::new();
        let r = ev.evaluate_with_episodes(&g, 8, &mut episodes).unwrap();
        assert_eq!(r.transitions.len(), r.steps as usize * layout.width());
        assert_eq!(r.transitions.capacity(), r.transitions.len());
        layout.validate(&r.transitions, r.steps as usize).unwrap();
        let mut expected = Vec::new();
        for ep in &episodes {
            layout.pack_episode(ep, &mut expected);
        }
        assert_eq!(r.transitions, expected);
        // Everything else is what an evaluation without transitions gives.
        let plain = EvaluationSpec {
            transitions: false,
            ..spec.clone()
        };
        let mut ev_plain = Evaluator::new(&plain, Some(occupancy(500))).unwrap();
        assert_eq!(ev_plain.transition_layout(), None);
        let p = ev_plain.evaluate(&g, 8).unwrap();
        assert!(p.transitions.is_empty());
        assert_eq!(
            Evaluation {
                transitions: Vec::new(),
                ..r.clone()
            },
            p
        );
        // Reusing the evaluator gives the same transitions.
        assert_eq!(ev.evaluate(&g, 8).unwrap(), r);
    }

    #[test]
    fn transitions_flag_leaves_old_spec_json_alone() {
        let spec = EvaluationSpec::default();
        let json = serde_json::to_string(&spec).unwrap();
        assert!(!json.contains("transitions"), "{json}");
        let on = EvaluationSpec {
            transitions: true,
            ..Default::default()
        };
        let json_on = serde_json::to_string(&on).unwrap();
        assert!(json_on.contains(r#""transitions":true"#), "{json_on}");
        assert_eq!(
            serde_json::from_str::<EvaluationSpec>(&json_on).unwrap(),
            on
        );
        assert_eq!(serde_json::from_str::<EvaluationSpec>(&json).unwrap(), spec);
        let explicit_off: EvaluationSpec =
            serde_json::from_str(r#"{"transitions":false}"#).unwrap();
        assert_eq!(explicit_off, spec);
    }

    #[test]
    fn evaluator_is_send() {
        fn assert_send<T: Send>() {}
        assert_send::<Evaluator>();
    }
}
