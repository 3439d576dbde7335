use super::*;
use crate::env::EnvConfig;
use crate::evaluation::Evaluator;
use crate::qd::cvt::Centroids;
use crate::qd::descriptor::{DescriptorConfig, DescriptorKind};
use crate::rl::policy::{Init, PolicyConfig, init_genome};
use crate::rl::transition::Column;
use crate::rollout::{Episode, rollout_actions};
use crate::seed;
use proptest::prelude::*;
use rand::Rng;

/// Occupancy centroids of the tests' specs.
const CENTROIDS: usize = 32;

/// Every descriptor kind.
const KINDS: [DescriptorKind; 8] = [
    DescriptorKind::OccupancyL1,
    DescriptorKind::OccupancySinkhorn,
    DescriptorKind::FinalXy,
    DescriptorKind::LastStateAction,
    DescriptorKind::FeetContact,
    DescriptorKind::Snapshots,
    DescriptorKind::Signature,
    DescriptorKind::Random,
];

/// The initialisations tried: QDax's, and N(0, σ) with σ = 1, 10, 100 (which saturate the
/// policy's tanh).
const INITS: [(Init, f32); 4] = [
    (Init::LecunUniform, 1.0),
    (Init::Normal, 1.0),
    (Init::Normal, 10.0),
    (Init::Normal, 100.0),
];

fn env_config(name: &str, episode_length: Option<u32>) -> EnvConfig {
    EnvConfig {
        name: name.into(),
        episode_length,
        ..Default::default()
    }
}

fn spec(
    env: EnvConfig,
    kind: DescriptorKind,
    episodes: u32,
    transitions: bool,
    (init, init_std): (Init, f32),
) -> EvaluationSpec {
    EvaluationSpec {
        env,
        policy: PolicyConfig {
            hidden: vec![8, 8],
            init,
            init_std,
        },
        descriptor: DescriptorConfig {
            kind,
            occupancy_centroids: CENTROIDS,
            random_dim: 3,
            snapshots: Some(4),
            signature_depth: Some(3),
            ..Default::default()
        },
        episodes,
        transitions,
    }
}

/// Random occupancy centroids of `spec`'s state-action space.
fn centroids(spec: &EvaluationSpec) -> Centroids {
    let env = env::make(&spec.env).unwrap();
    let dim = DescriptorConfig::occupancy_dim(env.as_ref());
    let mut rng = seed::rng(17);
    let data = (0..CENTROIDS * dim)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    Centroids::new(dim, data).unwrap()
}

/// The honest evaluation of a genome of `spec` drawn from `genome_seed` on the task
/// `task_seed`.
fn honest(spec: &EvaluationSpec, genome_seed: u64, task_seed: u64) -> Evaluation {
    let occupancy = spec
        .descriptor
        .needs_occupancy_centroids()
        .then(|| centroids(spec));
    let mut evaluator = Evaluator::new(spec, occupancy).unwrap();
    let layout = spec.layout().unwrap();
    let genome = init_genome(&layout, &spec.policy, &mut seed::rng(genome_seed));
    evaluator.evaluate(&genome, task_seed).unwrap()
}

/// Evaluates honestly and checks; a failure shows the evaluation's spec and the error.
fn assert_honest_passes(spec: &EvaluationSpec, genome_seed: u64, task_seed: u64) {
    let e = honest(spec, genome_seed, task_seed);
    let bounds = EvaluationBounds::new(spec).unwrap();
    if let Err(err) = bounds.check(&e) {
        panic!(
            "honest evaluation rejected: {err}\nspec {}\nfitness {} steps {} descriptor {:?}",
            serde_json::to_string(spec).unwrap(),
            e.fitness,
            e.steps,
            &e.descriptor[..e.descriptor.len().min(16)]
        );
    }
}

/// The descriptor kinds `env` supports.
fn kinds_of(env: &EnvConfig) -> Vec<DescriptorKind> {
    let env = env::make(env).unwrap();
    KINDS
        .into_iter()
        .filter(|&kind| {
            DescriptorConfig {
                kind,
                ..Default::default()
            }
            .space(env.as_ref())
            .is_ok()
        })
        .collect()
}

fn init_strategy() -> impl Strategy<Value = (Init, f32)> {
    prop::sample::select(INITS.to_vec())
}

/// The draws every honest-evaluation property shares.
#[derive(Debug, Clone)]
struct Draws {
    /// Index, modulo their number, into the descriptor kinds the environment supports.
    kind: usize,
    episodes: u32,
    transitions: bool,
    init: (Init, f32),
    genome_seed: u64,
    task_seed: u64,
}

prop_compose! {
    fn draws()(
        kind in 0usize..8,
        episodes in 1u32..=3,
        transitions in any::<bool>(),
        init in init_strategy(),
        genome_seed in any::<u64>(),
        task_seed in any::<u64>(),
    ) -> Draws {
        Draws { kind, episodes, transitions, init, genome_seed, task_seed }
    }
}

impl Draws {
    /// The spec of `env` with these draws.
    fn spec(&self, env: EnvConfig) -> EvaluationSpec {
        let kinds = kinds_of(&env);
        let kind = kinds[self.kind % kinds.len()];
        spec(env, kind, self.episodes, self.transitions, self.init)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn honest_point_maze_evaluations_pass(
        length in prop::sample::select(vec![None, Some(1), Some(3), Some(40)]),
        d in draws(),
    ) {
        let spec = d.spec(env_config("point_maze", length));
        assert_honest_passes(&spec, d.genome_seed, d.task_seed);
    }

    #[test]
    fn honest_cart_pole_evaluations_pass(
        length in prop::sample::select(vec![None, Some(1), Some(30)]),
        gravity in prop::option::of(0.5f64..30.0),
        pole_half_length in prop::option::of(0.02f64..3.0),
        d in draws(),
    ) {
        let spec = d.spec(EnvConfig {
            gravity,
            pole_half_length,
            ..env_config("cart_pole", length)
        });
        assert_honest_passes(&spec, d.genome_seed, d.task_seed);
    }

    /// SquareMaze ignores the task seed; task 0 stands for all.
    #[test]
    fn honest_square_maze_evaluations_pass(
        n in prop::sample::select(vec![2u32, 3, 6, 10]),
        maze_seed in any::<u64>(),
        length in prop::sample::select(vec![None, Some(1), Some(20)]),
        d in draws(),
    ) {
        let spec = d.spec(EnvConfig {
            maze_size: Some(n),
            maze_seed: Some(maze_seed),
            ..env_config("square_maze", length)
        });
        assert_honest_passes(&spec, d.genome_seed, 0);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn honest_rapier_evaluations_pass(
        name in prop::sample::select(vec![
            "ant", "ant_uni", "ant_omni", "ant_trap", "ant_maze", "walker2d_uni",
        ]),
        length in 1u32..=25,
        substeps in prop::option::of(1u32..=3),
        solver_iterations in prop::option::of(1u32..=8),
        d in draws(),
    ) {
        let mut spec = d.spec(EnvConfig {
            substeps,
            solver_iterations,
            ..env_config(name, Some(length))
        });
        // Depth 2 keeps the ants' signatures (d = 35 or 37) small.
        spec.descriptor.signature_depth = Some(2);
        assert_honest_passes(&spec, d.genome_seed, d.task_seed);
    }

    /// The environments' own bounds hold for random and saturated actions.
    #[test]
    fn played_episodes_stay_within_the_environment_bounds(
        name in prop::sample::select(vec![
            "point_maze", "cart_pole", "square_maze", "ant_uni", "ant_omni", "ant_trap",
            "ant_maze", "walker2d_uni",
        ]),
        saturated in any::<bool>(),
        action_seed in any::<u64>(),
        reset_seed in any::<u64>(),
    ) {
        let mut env = env::make(&env_config(name, Some(60))).unwrap();
        let (od, ad) = (env.obs_dim(), env.action_dim());
        let (low, high) = (env.action_low().to_vec(), env.action_high().to_vec());
        let mut rng = seed::rng(action_seed);
        let actions: Vec<f32> = (0..60 * ad)
            .map(|i| {
                let (l, h) = (low[i % ad], high[i % ad]);
                if saturated {
                    if rng.random::<bool>() { h } else { l }
                } else {
                    rng.random_range(l..=h)
                }
            })
            .collect();
        let mut ep = Episode::default();
        rollout_actions(env.as_mut(), &actions, reset_seed, &mut ep);
        let (mut obs_low, mut obs_high) = (vec![0.0; od], vec![0.0; od]);
        env.observation_bounds(&mut obs_low, &mut obs_high);
        let inside = |obs: &[f32]| {
            obs.iter()
                .zip(obs_low.iter().zip(&obs_high))
                .all(|(v, (l, h))| l <= v && v <= h)
        };
        for t in 0..ep.len() {
            prop_assert!(inside(ep.observation(t)), "{name} step {t}: {:?}", ep.observation(t));
        }
        prop_assert!(inside(&ep.final_observation), "{name}: {:?}", ep.final_observation);
        let (r_low, r_high) = env.reward_bounds();
        for &r in &ep.rewards {
            prop_assert!(r_low <= r && r <= r_high, "{name}: reward {r}");
        }
        let (ret_low, ret_high) = env.return_bounds();
        let total = ep.total_reward();
        prop_assert!(
            f64::from(ret_low) <= total && total <= f64::from(ret_high),
            "{name}: return {total}"
        );
        if let (Some(p), Some((lo, hi))) = (ep.final_position, env.position_range()) {
            prop_assert!((0..2).all(|k| lo[k] <= p[k] && p[k] <= hi[k]), "{name}: {p:?}");
        }
    }
}

#[test]
fn long_saturated_episodes_pass() {
    for (name, length) in [
        ("point_maze", None),
        ("cart_pole", None),
        ("square_maze", None),
        ("ant_omni", Some(300)),
        ("walker2d_uni", Some(300)),
    ] {
        let env = env_config(name, length);
        for kind in kinds_of(&env) {
            let s = spec(env.clone(), kind, 2, true, (Init::Normal, 100.0));
            for genome_seed in 0..2 {
                assert_honest_passes(&s, genome_seed, 5);
            }
        }
    }
}

/// An honest evaluation of `spec` and its bounds.
fn fixture(spec: &EvaluationSpec) -> (EvaluationBounds, Evaluation) {
    let bounds = EvaluationBounds::new(spec).unwrap();
    let e = honest(spec, 3, 4);
    bounds.check(&e).unwrap();
    (bounds, e)
}

/// A spec of the environment `name` with episodes of `episode_length` (`None`: its
/// default) and the first of [`INITS`].
fn env_spec(
    name: &str,
    episode_length: Option<u32>,
    kind: DescriptorKind,
    episodes: u32,
    transitions: bool,
) -> EvaluationSpec {
    let env = env_config(name, episode_length);
    spec(env, kind, episodes, transitions, INITS[0])
}

fn point_maze(kind: DescriptorKind, episodes: u32, transitions: bool) -> EvaluationSpec {
    env_spec("point_maze", None, kind, episodes, transitions)
}

/// Asserts that `e` with descriptor value `index` set to `value` is rejected as outside
/// the descriptor's range.
fn assert_out_of_range(bounds: &EvaluationBounds, e: &Evaluation, index: usize, value: f32) {
    let (err, _) = forged(bounds, e, |e| e.descriptor[index] = value);
    assert!(
        matches!(err, InvalidEvaluation::DescriptorRange { index: i, .. } if i == index),
        "{err:?}"
    );
}

/// Asserts that `e` with fitness `value` is rejected as outside the return bounds.
fn assert_fitness_rejected(bounds: &EvaluationBounds, e: &Evaluation, value: f32) {
    let (err, _) = forged(bounds, e, |e| e.fitness = value);
    assert!(matches!(err, InvalidEvaluation::Fitness { .. }), "{err:?}");
}

/// The error of checking `e` changed by `forge`, and its message.
fn forged(
    bounds: &EvaluationBounds,
    e: &Evaluation,
    forge: impl FnOnce(&mut Evaluation),
) -> (InvalidEvaluation, String) {
    let mut e = e.clone();
    forge(&mut e);
    let err = bounds.check(&e).unwrap_err();
    let message = err.to_string();
    (err, message)
}

#[test]
fn zero_negative_and_fractional_occupancy_is_rejected() {
    for kind in [
        DescriptorKind::OccupancyL1,
        DescriptorKind::OccupancySinkhorn,
    ] {
        let (bounds, e) = fixture(&point_maze(kind, 2, false));
        let (err, msg) = forged(&bounds, &e, |e| e.descriptor.fill(0.0));
        assert!(
            matches!(
                err,
                InvalidEvaluation::OccupancyMass {
                    sum: 0.0,
                    steps: 400
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains("total mass 0") && msg.contains("400 steps"),
            "{msg}"
        );

        let (err, msg) = forged(&bounds, &e, |e| {
            let i = e.descriptor.iter().position(|&v| v > 0.0).unwrap();
            e.descriptor[i] = -e.descriptor[i];
        });
        assert!(
            matches!(
                err,
                InvalidEvaluation::DescriptorRange {
                    low: 0.0,
                    high: 1.0,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains(kind.name()) && msg.contains("outside [0, 1]"),
            "{msg}"
        );

        // Mass 1 but not made of counts of 400 steps.
        let (err, msg) = forged(&bounds, &e, |e| {
            e.descriptor.fill(0.0);
            e.descriptor[0] = 0.1234;
            e.descriptor[1] = 0.8766;
        });
        assert_eq!(
            err,
            InvalidEvaluation::NotAStepFraction {
                kind: kind.name(),
                index: 0,
                value: 0.1234,
                steps: 400
            }
        );
        assert!(msg.contains("value 0 is 0.1234"), "{msg}");

        // Counts, but not of all steps.
        let (err, _) = forged(&bounds, &e, |e| {
            e.descriptor.fill(0.0);
            e.descriptor[5] = 0.5;
        });
        assert!(
            matches!(err, InvalidEvaluation::OccupancyMass { sum: 0.5, .. }),
            "{err:?}"
        );

        // Moving one step between bins stays honest-looking; a negative zero is no count.
        let mut moved = e.clone();
        let full = moved.descriptor.iter().position(|&v| v > 0.0).unwrap();
        let empty = moved.descriptor.iter().position(|&v| v == 0.0).unwrap();
        let c = (moved.descriptor[full] * 400.0).round() as u64;
        moved.descriptor[full] = ((c - 1) as f64 / 400.0) as f32;
        moved.descriptor[empty] = (1.0f64 / 400.0) as f32;
        bounds.check(&moved).unwrap();
        let (err, _) = forged(&bounds, &e, |e| e.descriptor[empty] = -0.0);
        assert!(
            matches!(err, InvalidEvaluation::NotAStepFraction { .. }),
            "{err:?}"
        );
    }
}

#[test]
fn final_xy_outside_the_position_bounds_is_rejected() {
    let (bounds, e) = fixture(&point_maze(DescriptorKind::FinalXy, 1, false));
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[1] = 1.5);
    assert_eq!(
        err,
        InvalidEvaluation::DescriptorRange {
            kind: "final_xy",
            index: 1,
            value: 1.5,
            low: -1.0,
            high: 1.0
        }
    );
    assert_eq!(msg, "descriptor final_xy value 1 is 1.5, outside [-1, 1]");
    let maze = env_spec("square_maze", None, DescriptorKind::FinalXy, 1, false);
    let (bounds, e) = fixture(&maze);
    let (err, _) = forged(&bounds, &e, |e| e.descriptor[0] = 6.01);
    assert!(
        matches!(err, InvalidEvaluation::DescriptorRange { high: 6.0, .. }),
        "{err:?}"
    );
    // The ants' torso positions leave the nominal box [-30, 30]² (Rapier's 400 m/s speed
    // cap lets the torso reach 100 m in 5 steps of 0.05 s), but the descriptor clips them
    // to it, as QDax does: the box bounds the descriptor.
    let ant = env_spec("ant_omni", Some(5), DescriptorKind::FinalXy, 1, false);
    let (bounds, mut e) = fixture(&ant);
    e.descriptor = vec![30.0, -30.0];
    bounds.check(&e).unwrap();
    let (err, _) = forged(&bounds, &e, |e| e.descriptor[1] = -30.5);
    assert!(
        matches!(
            err,
            InvalidEvaluation::DescriptorRange {
                index: 1,
                low: -30.0,
                high: 30.0,
                ..
            }
        ),
        "{err:?}"
    );
    // `ant_trap`'s box is [0, 30] × [-8, 8].
    let trap = env_spec("ant_trap", Some(5), DescriptorKind::FinalXy, 1, false);
    let (bounds, e) = fixture(&trap);
    let (err, _) = forged(&bounds, &e, |e| e.descriptor[0] = -0.5);
    assert!(
        matches!(
            err,
            InvalidEvaluation::DescriptorRange {
                index: 0,
                low: 0.0,
                high: 30.0,
                ..
            }
        ),
        "{err:?}"
    );
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[0] = f32::INFINITY);
    assert!(
        matches!(err, InvalidEvaluation::DescriptorNotFinite { index: 0, .. }),
        "{err:?}"
    );
    assert_eq!(msg, "descriptor final_xy value 0 is inf, not finite");
}

#[test]
fn feet_contact_outside_the_unit_interval_or_not_counting_steps_is_rejected() {
    let walker = |episodes| {
        env_spec(
            "walker2d_uni",
            Some(20),
            DescriptorKind::FeetContact,
            episodes,
            false,
        )
    };
    let (bounds, e) = fixture(&walker(2));
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[1] = 1.5);
    assert!(
        matches!(
            err,
            InvalidEvaluation::DescriptorRange {
                index: 1,
                value: 1.5,
                low: 0.0,
                high: 1.0,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(msg.contains("feet_contact value 1 is 1.5"), "{msg}");
    // With several episodes the mean of fractions need not count the total steps.
    let mut mean = e.clone();
    mean.descriptor[0] = 0.123_456;
    bounds.check(&mean).unwrap();
    // With one, it does.
    let (bounds, e) = fixture(&walker(1));
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[0] = 0.123_456);
    assert!(
        matches!(err, InvalidEvaluation::NotAStepFraction { steps, .. } if steps == e.steps),
        "{err:?}"
    );
    assert!(msg.contains("whole number of steps"), "{msg}");
}

#[test]
fn squashed_descriptors_outside_tanh_of_the_bounds_are_rejected() {
    // PointMaze observations and actions lie in [-1, 1], so their tanh in ±tanh(1).
    let (bounds, e) = fixture(&point_maze(DescriptorKind::LastStateAction, 1, false));
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[2] = 0.9);
    match err {
        InvalidEvaluation::DescriptorRange { index: 2, high, .. } => {
            assert!((high - 1f32.tanh()).abs() < 1e-5, "{high}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        msg.starts_with("descriptor last_state_action value 2 is 0.9"),
        "{msg}"
    );
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Snapshots, 1, false));
    assert_out_of_range(&bounds, &e, 7, -1.5);
    // The ant's velocities are unbounded: their tanh can be anywhere in [-1, 1].
    let ant = env_spec(
        "ant_uni",
        Some(5),
        DescriptorKind::LastStateAction,
        1,
        false,
    );
    let (bounds, mut e) = fixture(&ant);
    e.descriptor[13] = -1.0;
    bounds.check(&e).unwrap();
    let (err, _) = forged(&bounds, &e, |e| e.descriptor[13] = -1.01);
    assert!(
        matches!(
            err,
            InvalidEvaluation::DescriptorRange {
                index: 13,
                low: -1.0,
                ..
            }
        ),
        "{err:?}"
    );
    // Its joint angles are within ±2π, so their tanh within ±tanh(2π).
    assert_out_of_range(&bounds, &e, 5, 1.0);
}

#[test]
fn signature_levels_outside_their_bounds_are_rejected() {
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Signature, 2, false));
    // d = 4: level 1 at 0..4, level 2 at 4..20 (diagonal every 5), level 3 at 20..84.
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[1] = 3.0);
    match err {
        InvalidEvaluation::DescriptorRange {
            index: 1,
            low,
            high,
            ..
        } => {
            // The increment of a coordinate in ±tanh(1).
            assert!(
                (high - 2.0 * 1f32.tanh()).abs() < 1e-5 && low == -high,
                "{low} {high}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(
        msg.starts_with("descriptor signature value 1 is 3"),
        "{msg}"
    );
    // A diagonal level-2 entry is D²/2 >= 0.
    assert_out_of_range(&bounds, &e, 4 + 5, -0.01);
    // Off the diagonal only the variation bounds it, still far below 1e30.
    let mut area = e.clone();
    area.descriptor[5] = 10.0;
    bounds.check(&area).unwrap();
    assert_out_of_range(&bounds, &e, 30, 1e30);
}

#[test]
fn random_descriptors_must_be_draws() {
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Random, 1, false));
    assert_out_of_range(&bounds, &e, 0, 1.0);
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor[2] = 0.1);
    assert_eq!(
        err,
        InvalidEvaluation::RandomResolution {
            index: 2,
            value: 0.1
        }
    );
    assert!(msg.contains("2^-24"), "{msg}");
    let (err, msg) = forged(&bounds, &e, |e| e.descriptor.push(0.5));
    assert_eq!(
        err,
        InvalidEvaluation::DescriptorLength {
            kind: "random",
            expected: 3,
            got: 4
        }
    );
    assert_eq!(msg, "descriptor random has 4 values, expected 3");
    let (err, _) = forged(&bounds, &e, |e| e.descriptor[1] = f32::NAN);
    assert!(
        matches!(err, InvalidEvaluation::DescriptorNotFinite { index: 1, .. }),
        "{err:?}"
    );
}

#[test]
fn steps_outside_one_to_the_episode_length_per_episode_are_rejected() {
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Random, 2, false));
    let (err, msg) = forged(&bounds, &e, |e| e.steps = 0);
    assert_eq!(
        err,
        InvalidEvaluation::Steps {
            steps: 0,
            episodes: 2,
            episode_length: 200,
            min: 2,
            max: 400
        }
    );
    assert_eq!(
        msg,
        "steps is 0, but 2 episodes of 1 to 200 steps take from 2 to 400"
    );
    for steps in [401, 1] {
        let (err, _) = forged(&bounds, &e, |e| e.steps = steps);
        assert!(
            matches!(err, InvalidEvaluation::Steps { steps: s, .. } if s == steps),
            "{err:?}"
        );
    }
}

#[test]
fn fitness_beyond_the_return_bounds_is_rejected() {
    // PointMaze: rewards in [-2.3431, 0].
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Random, 1, false));
    let (err, msg) = forged(&bounds, &e, |e| e.fitness = 0.5);
    assert!(
        matches!(
            err,
            InvalidEvaluation::Fitness {
                value: 0.5,
                high: 0.0,
                steps: 200,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(msg.starts_with("fitness 0.5 is outside [-468.62"), "{msg}");
    assert_fitness_rejected(&bounds, &e, -500.0);
    let (err, msg) = forged(&bounds, &e, |e| e.fitness = f32::NAN);
    assert!(
        matches!(err, InvalidEvaluation::FitnessNotFinite { .. }),
        "{err:?}"
    );
    assert_eq!(msg, "fitness NaN is not finite");
    // CartPole: every step earns 1, so the fitness is the mean episode length.
    let cart = spec(
        env_config("cart_pole", None),
        DescriptorKind::Random,
        3,
        false,
        INITS[3],
    );
    let (bounds, e) = fixture(&cart);
    assert_eq!(e.fitness, (f64::from(e.steps) / 3.0) as f32);
    assert_fitness_rejected(&bounds, &e, e.fitness.next_up());
    // SquareMaze: returns telescope to at most 1, whatever the length.
    let maze = env_spec("square_maze", None, DescriptorKind::Random, 1, false);
    let (bounds, e) = fixture(&maze);
    assert_fitness_rejected(&bounds, &e, 1.01);
    assert_fitness_rejected(&bounds, &e, -0.25);
    // The walker: at most (400 m/s + 1) per step.
    let walker = env_spec("walker2d_uni", Some(10), DescriptorKind::Random, 1, false);
    let (bounds, e) = fixture(&walker);
    let (err, _) = forged(&bounds, &e, |e| e.fitness = 4020.0);
    match err {
        InvalidEvaluation::Fitness { high, .. } => {
            assert!(
                f64::from(high) >= 4010.0 && f64::from(high) < 4020.0,
                "{high}"
            )
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn reached_goal_must_match_whether_the_environment_has_a_goal() {
    let cart = env_spec("cart_pole", Some(20), DescriptorKind::Random, 1, false);
    let (bounds, e) = fixture(&cart);
    assert_eq!(e.reached_goal, None);
    let (err, msg) = forged(&bounds, &e, |e| e.reached_goal = Some(true));
    assert_eq!(
        err,
        InvalidEvaluation::ReachedGoal {
            got: Some(true),
            has_goal: false,
            env: "cart_pole"
        }
    );
    assert_eq!(
        msg,
        "reached_goal is Some(true), but environment cart_pole has no goal, so it must be absent"
    );
    let (bounds, e) = fixture(&point_maze(DescriptorKind::Random, 1, false));
    let (err, msg) = forged(&bounds, &e, |e| e.reached_goal = None);
    assert!(
        matches!(err, InvalidEvaluation::ReachedGoal { has_goal: true, .. }),
        "{err:?}"
    );
    assert!(msg.contains("has a goal, so it must be present"), "{msg}");
}

/// Row `row`, column `column` of `e`'s transitions.
fn cell<'a>(
    spec: &EvaluationSpec,
    e: &'a mut Evaluation,
    row: usize,
    column: usize,
) -> &'a mut f32 {
    let width = spec.transition_layout().unwrap().width();
    &mut e.transitions[row * width + column]
}

#[test]
fn transitions_outside_the_environment_bounds_are_rejected() {
    let s = point_maze(DescriptorKind::Random, 2, true);
    let (bounds, e) = fixture(&s);
    // Row: obs 0..2 | action 2..4 | reward 4 | next obs 5..7 | terminal 7.
    for (column, value, field, low, high) in [
        (4, 3e38, Column::Reward, -2.3431, 0.0),
        (1, 1.5, Column::Obs(1), -1.0, 1.0),
        (6, -1.01, Column::NextObs(1), -1.0, 1.0),
        (3, 1.5, Column::Action(1), -1.0, 1.0),
    ] {
        let (err, msg) = forged(&bounds, &e, |e| *cell(&s, e, 7, column) = value);
        assert_eq!(
            err,
            InvalidEvaluation::TransitionRange {
                row: 7,
                column,
                field,
                value,
                low,
                high
            }
        );
        assert!(
            msg.starts_with(&format!("transition row 7, column {column} ({field}) is")),
            "{msg}"
        );
    }
    let (err, msg) = forged(&bounds, &e, |e| *cell(&s, e, 2, 4) = f32::INFINITY);
    assert!(matches!(err, InvalidEvaluation::Transitions(_)), "{err:?}");
    assert_eq!(msg, "transition row 2, column 4 (reward) is not finite");
    let (err, _) = forged(&bounds, &e, |e| {
        e.transitions.pop();
    });
    assert!(matches!(err, InvalidEvaluation::Transitions(_)), "{err:?}");
    // SquareMaze actions are capped to ±0.5 by the policy's scaling.
    let maze = spec(
        env_config("square_maze", Some(10)),
        DescriptorKind::Random,
        1,
        true,
        INITS[3],
    );
    let (bounds, e) = fixture(&maze);
    let (err, _) = forged(&bounds, &e, |e| *cell(&maze, e, 0, 2) = 0.51);
    assert!(
        matches!(err, InvalidEvaluation::TransitionRange { high: 0.5, .. }),
        "{err:?}"
    );
    // Ant velocities are unbounded: a large finite one passes, an angle beyond 2π does not.
    let ant = env_spec("ant_trap", Some(6), DescriptorKind::Random, 1, true);
    let (bounds, mut e) = fixture(&ant);
    // ant_trap: position 0..2, height 2, quaternion 3..7, angles 7..15, velocities 15..29.
    *cell(&ant, &mut e, 0, 15) = 1e30;
    bounds.check(&e).unwrap();
    *cell(&ant, &mut e, 0, 15) = e.transitions[15];
    let (err, _) = forged(&bounds, &e, |e| *cell(&ant, e, 3, 7) = 7.0);
    assert!(
        matches!(
            err,
            InvalidEvaluation::TransitionRange {
                field: Column::Obs(7),
                ..
            }
        ),
        "{err:?}"
    );
    // Rapier's speed cap bounds the forward-velocity reward: 3e38 is far outside.
    let (err, _) = forged(&bounds, &e, |e| *cell(&ant, e, 2, 29 + 8) = 3e38);
    match err {
        InvalidEvaluation::TransitionRange {
            row: 2,
            field: Column::Reward,
            low,
            high,
            ..
        } => assert!((400.0..402.0).contains(&high) && (-404.0..-403.0).contains(&low)),
        other => panic!("{other:?}"),
    }
    let mut fast = e.clone();
    // The last row's next observation has no successor row to agree with.
    *cell(&ant, &mut fast, 5, 29 + 8 + 1 + 15) = 1e30;
    bounds.check(&fast).unwrap();
}

#[test]
fn transitions_must_form_the_episodes_and_the_fitness() {
    let s = point_maze(DescriptorKind::Random, 2, true);
    let (bounds, e) = fixture(&s);
    // Within an episode, a next observation is the next row's observation.
    let (err, msg) = forged(&bounds, &e, |e| {
        let v = cell(&s, e, 10, 5);
        *v = if *v > 0.0 { *v - 0.01 } else { *v + 0.01 };
    });
    assert!(
        matches!(
            err,
            InvalidEvaluation::TransitionDiscontinuity {
                row: 10,
                index: 0,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        msg.starts_with("transition row 10: next_obs[0] is"),
        "{msg}"
    );
    // A reward changed within its bounds no longer sums to the fitness.
    let (err, msg) = forged(&bounds, &e, |e| {
        let v = cell(&s, e, 3, 4);
        *v *= 0.5;
    });
    assert!(
        matches!(err, InvalidEvaluation::FitnessMismatch { .. }),
        "{err:?}"
    );
    assert!(
        msg.contains("mean return of the transitions' rewards"),
        "{msg}"
    );
    let (err, _) = forged(&bounds, &e, |e| e.fitness = e.fitness.next_down());
    assert!(
        matches!(err, InvalidEvaluation::FitnessMismatch { .. }),
        "{err:?}"
    );
    // A terminal flag in the middle moves the next episode's start, which then runs
    // across the real boundary.
    let (err, _) = forged(&bounds, &e, |e| *cell(&s, e, 50, 7) = 1.0);
    assert!(
        matches!(
            err,
            InvalidEvaluation::TransitionDiscontinuity { row: 199, .. }
        ),
        "{err:?}"
    );
    // A row short: the second episode is incomplete.
    let (err, msg) = forged(&bounds, &e, |e| {
        e.steps -= 1;
        e.transitions.truncate(399 * 8);
    });
    assert!(
        matches!(
            err,
            InvalidEvaluation::TransitionTail {
                start: 200,
                end: 399,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        msg,
        "transition rows 200..399 end neither with a terminal flag nor after the episode length 200"
    );
    // Terminal flags at the ends of four quarters: four episodes.
    let (err, msg) = forged(&bounds, &e, |e| {
        for row in [99, 199, 299, 399] {
            *cell(&s, e, row, 7) = 1.0;
        }
    });
    assert_eq!(
        err,
        InvalidEvaluation::TransitionEpisodes {
            found: 4,
            expected: 2,
            episode_length: 200
        }
    );
    assert!(msg.starts_with("transitions hold 4 episodes"), "{msg}");
    // Transitions the spec does not ask for.
    let plain = point_maze(DescriptorKind::Random, 2, false);
    let bounds = EvaluationBounds::new(&plain).unwrap();
    let (err, msg) = forged(&bounds, &e, |_| {});
    assert_eq!(err, InvalidEvaluation::UnexpectedTransitions { len: 3200 });
    assert_eq!(
        msg,
        "3200 transition values reported, but the spec asks for none"
    );
}

#[test]
fn ant_omni_saturated_actions_earn_less_than_the_qd_offset() {
    let mut env = env::make(&env_config("ant_omni", Some(40))).unwrap();
    let mut ep = Episode::default();
    rollout_actions(env.as_mut(), &[1.0; 40 * 8], 0, &mut ep);
    let (low, high) = env.reward_bounds();
    let min = ep.rewards.iter().copied().fold(f32::INFINITY, f32::min);
    assert!(min < env.min_reward_per_step(), "{min}");
    assert!(
        low <= min && ep.rewards.iter().all(|&r| r <= high),
        "{min} {low}"
    );
    // 1 − 0.5·8 − 5·10⁻⁴·3·10: all actions at ±1, every contact term of the 10 bodies at 1.
    assert!((-3.0151..-3.0149).contains(&low), "{low}");
}

#[test]
fn cart_pole_state_bounds_cover_the_last_state() {
    let cart = crate::env::CartPole::new(500, crate::env::cart_pole::Physics::default()).unwrap();
    let [x, x_dot, theta, theta_dot] = cart.state_bounds();
    assert!((7.0..7.5).contains(&x), "{x}");
    assert!((240.0..241.0).contains(&x_dot), "{x_dot}");
    assert!((0.6..0.7).contains(&theta), "{theta}");
    assert!((21.0..23.0).contains(&theta_dot), "{theta_dot}");
    let mut env = env::make(&env_config("cart_pole", None)).unwrap();
    let (mut low, mut high) = ([0.0; 4], [0.0; 4]);
    env.observation_bounds(&mut low, &mut high);
    assert_eq!(low, high.map(|h| -h));
    // Pushing one way until the pole falls ends inside the bounds.
    let mut ep = Episode::default();
    rollout_actions(env.as_mut(), &[1.0; 500], 3, &mut ep);
    assert!(ep.dones[ep.len() - 1]);
    assert!(
        ep.final_observation
            .iter()
            .zip(&high)
            .all(|(v, h)| v.abs() <= *h)
    );
}

#[test]
fn bounds_are_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<EvaluationBounds>();
    assert_send_sync::<InvalidEvaluation>();
}

#[test]
fn bounds_need_a_valid_spec() {
    let s = EvaluationSpec {
        episodes: 0,
        ..Default::default()
    };
    assert_eq!(
        EvaluationBounds::new(&s).unwrap_err(),
        EvalError::ZeroEpisodes
    );
    let s = env_spec("cart_pole", None, DescriptorKind::FinalXy, 1, false);
    assert!(matches!(
        EvaluationBounds::new(&s),
        Err(EvalError::Descriptor(_))
    ));
}

#[test]
fn a_long_pga_result_checks_in_one_pass() {
    // 18,000 rows of 68 values (ant_trap: 29 observations, 8 actions), one episode.
    let s = env_spec(
        "ant_trap",
        Some(18_000),
        DescriptorKind::FeetContact,
        1,
        true,
    );
    let bounds = EvaluationBounds::new(&s).unwrap();
    let layout = s.transition_layout().unwrap();
    assert_eq!(layout.width(), 68);
    let e = Evaluation {
        fitness: 0.0,
        descriptor: vec![0.5; 4],
        projected: vec![1.0, 0.0],
        reached_goal: None,
        steps: 18_000,
        transitions: vec![0.0; 18_000 * 68],
    };
    bounds.check(&e).unwrap();
}

/// φ′ is checked as its kind: present exactly when the environment has a reference space,
/// of its length, within the reference box (`final_xy` on PointMaze, `feet_contact` on the
/// walker), whatever the archive's descriptor.
#[test]
fn projected_descriptor_is_checked_as_its_reference_kind() {
    for (name, length) in [("point_maze", 30), ("walker2d_uni", 20), ("cart_pole", 20)] {
        let spec = EvaluationSpec {
            env: EnvConfig {
                name: name.into(),
                episode_length: Some(length),
                ..Default::default()
            },
            descriptor: DescriptorConfig {
                kind: DescriptorKind::Random,
                ..Default::default()
            },
            ..Default::default()
        };
        let bounds = EvaluationBounds::new(&spec).unwrap();
        let mut ev = Evaluator::new(&spec, None).unwrap();
        let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(3));
        let honest = ev.evaluate(&genome, 5).unwrap();
        bounds.check(&honest).unwrap();
        let mut longer = honest.clone();
        longer.projected.push(0.5);
        assert!(
            matches!(
                bounds.check(&longer),
                Err(InvalidEvaluation::ProjectedLength { .. })
            ),
            "{name}"
        );
        if honest.projected.is_empty() {
            continue;
        }
        let mut outside = honest.clone();
        outside.projected[0] = 7.0;
        let err = bounds.check(&outside).unwrap_err();
        assert!(
            matches!(err, InvalidEvaluation::Projected(_)),
            "{name}: {err}"
        );
        assert!(
            err.to_string().starts_with("projected descriptor φ′: "),
            "{err}"
        );
        let mut missing = honest;
        missing.projected.clear();
        assert!(matches!(
            bounds.check(&missing),
            Err(InvalidEvaluation::ProjectedLength { got: 0, .. })
        ));
    }
}
