//! Unit tests of descriptor configuration and accumulation.

use super::*;
use crate::env::{EnvConfig, make};
use crate::rollout::rollout_actions;
use crate::rollout::tests::{Feet, Walk};
use proptest::prelude::{any, prop_assert, prop_assert_eq, proptest};

fn random_centroids(k: usize, dim: usize, seed: u64) -> Centroids {
    let mut rng = seed::rng(seed);
    Centroids::new(
        dim,
        (0..k * dim)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    )
    .unwrap()
}

/// The occupancy of Definition 29 written out directly.
fn naive_occupancy(centroids: &Centroids, episodes: &[Episode]) -> Vec<f32> {
    let mut counts = vec![0u64; centroids.len()];
    let mut n = 0u64;
    for ep in episodes {
        for t in 0..ep.len() {
            let x: Vec<f32> = ep
                .observation(t)
                .iter()
                .chain(ep.action(t))
                .map(|&v| libm::tanhf(v))
                .collect();
            let mut best = 0;
            let mut best_d = f32::INFINITY;
            for i in 0..centroids.len() {
                let d: f32 = x
                    .iter()
                    .zip(centroids.row(i))
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum();
                if d < best_d {
                    best_d = d;
                    best = i;
                }
            }
            counts[best] += 1;
            n += 1;
        }
    }
    counts
        .iter()
        .map(|&c| (c as f64 / n as f64) as f32)
        .collect()
}

fn episode_from(obs_dim: usize, action_dim: usize, values: &[f32], steps: usize) -> Episode {
    let mut ep = Episode {
        obs_dim,
        action_dim,
        ..Default::default()
    };
    let w = obs_dim + action_dim;
    for t in 0..steps {
        let row = &values[t * w..(t + 1) * w];
        ep.observations.extend_from_slice(&row[..obs_dim]);
        ep.actions.extend_from_slice(&row[obs_dim..]);
        ep.rewards.push(0.0);
        ep.dones.push(false);
    }
    ep.final_observation = vec![0.0; obs_dim];
    ep.final_position = Some([values[0], values[1 % values.len()]]);
    ep.last_step_position = ep.final_position;
    ep
}

#[test]
fn fast_nearest_equals_cvt_nearest_including_ties() {
    for &(k, dim) in &[(1, 1), (7, 2), (8, 4), (9, 3), (500, 4), (33, 5)] {
        let c = random_centroids(k, dim, k as u64);
        let occ = Occupancy::new(&c);
        let mut rng = seed::rng(99);
        for _ in 0..500 {
            let x: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.2f32..1.2)).collect();
            let want = c.nearest(&x, Metric::L2);
            assert_eq!(occ.nearest(&x), want);
        }
        // Exact ties: duplicated centroids and a centroid itself as query.
        let mut data = c.as_slice().to_vec();
        data.extend_from_slice(c.as_slice());
        let dup = Centroids::new(dim, data).unwrap();
        let occ = Occupancy::new(&dup);
        for i in 0..k {
            assert_eq!(occ.nearest(dup.row(i)), dup.nearest(dup.row(i), Metric::L2));
            assert!(occ.nearest(dup.row(k + i)) < k);
        }
    }
    // A shuffled grid: queries at cell centres and edge midpoints are equidistant to
    // several centroids, exactly.
    let mut grid: Vec<[f32; 2]> = Vec::new();
    for i in 0..9 {
        for j in 0..9 {
            grid.push([-1.0 + 0.25 * i as f32, -1.0 + 0.25 * j as f32]);
        }
    }
    let mut rng = seed::rng(5);
    for i in (1..grid.len()).rev() {
        grid.swap(i, rng.random_range(0..=i));
    }
    let c = Centroids::new(2, grid.concat()).unwrap();
    let occ = Occupancy::new(&c);
    for i in 0..17 {
        for j in 0..17 {
            let x = [-1.0 + 0.125 * i as f32, -1.0 + 0.125 * j as f32];
            let want = c.nearest(&x, Metric::L2);
            assert_eq!(occ.nearest(&x), want, "{x:?}");
        }
    }
    let c = Centroids::new(1, vec![1.0, -1.0, 0.5, -0.5, 0.0]).unwrap();
    let occ = Occupancy::new(&c);
    assert_eq!(occ.nearest(&[0.25]), 2);
    assert_eq!(occ.nearest(&[-0.75]), 1);
    assert_eq!(occ.nearest(&[f32::NAN]), 0);
    assert_eq!(
        occ.nearest(&[f32::INFINITY]),
        c.nearest(&[f32::INFINITY], Metric::L2)
    );
    assert_eq!(occ.nearest(&[f32::MAX]), c.nearest(&[f32::MAX], Metric::L2));
}

proptest! {
    #[test]
    fn occupancy_nearest_matches_definition(
        dim in 1usize..6,
        k in 1usize..600,
        coarse in any::<bool>(),
        seed in any::<u64>(),
    ) {
        // Coarse coordinates (multiples of 0.5) produce duplicates and exact ties.
        let mut rng = seed::rng(seed);
        let draw = |rng: &mut rand_chacha::ChaCha8Rng| {
            if coarse {
                0.5 * rng.random_range(-2i32..=2) as f32
            } else {
                rng.random_range(-1.0f32..1.0)
            }
        };
        let data: Vec<f32> = (0..k * dim).map(|_| draw(&mut rng)).collect();
        let c = Centroids::new(dim, data).unwrap();
        let occ = Occupancy::new(&c);
        for _ in 0..50 {
            let x: Vec<f32> = (0..dim).map(|_| draw(&mut rng) * 1.25).collect();
            let want = c.nearest(&x, Metric::L2);
            prop_assert_eq!(occ.nearest(&x), want);
        }
    }

    #[test]
    fn occupancy_matches_naive_and_sums_to_one(
        k in 1usize..40,
        values in proptest::collection::vec(-3.0f32..3.0, 4..400),
        split in 1usize..4,
        seed in any::<u64>(),
    ) {
        let env = make(&EnvConfig::default()).unwrap();
        let centroids = random_centroids(k, 4, seed);
        let config = DescriptorConfig { occupancy_centroids: k, ..Default::default() };
        let mut acc = DescriptorAccumulator::new(&config, env.as_ref(), Some(&centroids)).unwrap();
        let steps = values.len() / 4;
        let per = steps.div_ceil(split);
        let mut episodes = Vec::new();
        for chunk in values[..steps * 4].chunks(per * 4) {
            let ep = episode_from(2, 2, chunk, chunk.len() / 4);
            acc.add_episode(&ep).unwrap();
            episodes.push(ep);
        }
        let mut out = Vec::new();
        acc.finish(seed, &mut out).unwrap();
        prop_assert_eq!(&out, &naive_occupancy(&centroids, &episodes));
        let total: f64 = out.iter().map(|&v| f64::from(v)).sum();
        prop_assert!((total - 1.0).abs() < 1e-5, "sum {}", total);
        prop_assert!(out.iter().all(|&v| v >= 0.0));
    }
}

#[test]
fn dims_spaces_and_metrics() {
    let env = make(&EnvConfig::default()).unwrap();
    let env = env.as_ref();
    let occ = DescriptorConfig::default();
    assert_eq!(occ.dim(env), 500);
    assert_eq!(
        occ.space(env).unwrap(),
        DescriptorSpace::Simplex { dim: 500 }
    );
    assert_eq!(occ.archive_metric(), Metric::L1);
    assert!(occ.needs_occupancy_centroids());
    assert_eq!(DescriptorConfig::occupancy_dim(env), 4);
    let xy = DescriptorConfig {
        kind: DescriptorKind::FinalXy,
        ..Default::default()
    };
    assert_eq!(xy.dim(env), 2);
    assert_eq!(
        xy.space(env).unwrap(),
        DescriptorSpace::Box {
            low: vec![-1.0, -1.0],
            high: vec![1.0, 1.0]
        }
    );
    assert_eq!(xy.archive_metric(), Metric::L2);
    assert!(!xy.needs_occupancy_centroids());
    let lsa = DescriptorConfig {
        kind: DescriptorKind::LastStateAction,
        ..Default::default()
    };
    assert_eq!(lsa.dim(env), 4);
    assert_eq!(lsa.space(env).unwrap().dim(), 4);
    let rnd = DescriptorConfig {
        kind: DescriptorKind::Random,
        random_dim: 3,
        ..Default::default()
    };
    assert_eq!(rnd.dim(env), 3);
    assert_eq!(rnd.space(env).unwrap().dim(), 3);
}

#[test]
fn validation_errors() {
    let zero = DescriptorConfig {
        occupancy_centroids: 0,
        ..Default::default()
    };
    assert_eq!(zero.validate(), Err(DescriptorError::ZeroCentroids));
    let few = DescriptorConfig {
        occupancy_cvt_samples: 10,
        ..Default::default()
    };
    assert!(matches!(
        few.validate(),
        Err(DescriptorError::TooFewCvtSamples { .. })
    ));
    let rnd = DescriptorConfig {
        kind: DescriptorKind::Random,
        random_dim: 0,
        ..Default::default()
    };
    assert_eq!(rnd.validate(), Err(DescriptorError::ZeroRandomDim));
    let ok = DescriptorConfig {
        kind: DescriptorKind::FinalXy,
        occupancy_centroids: 0,
        ..Default::default()
    };
    assert!(ok.validate().is_ok());

    let env = make(&EnvConfig::default()).unwrap();
    let occ = DescriptorConfig {
        occupancy_centroids: 5,
        ..Default::default()
    };
    assert_eq!(
        DescriptorAccumulator::new(&occ, env.as_ref(), None).err(),
        Some(DescriptorError::MissingOccupancy)
    );
    let wrong_dim = random_centroids(5, 3, 0);
    assert!(matches!(
        DescriptorAccumulator::new(&occ, env.as_ref(), Some(&wrong_dim)),
        Err(DescriptorError::OccupancyShape { .. })
    ));
    let wrong_len = random_centroids(6, 4, 0);
    assert!(DescriptorAccumulator::new(&occ, env.as_ref(), Some(&wrong_len)).is_err());
    let acc =
        DescriptorAccumulator::new(&occ, env.as_ref(), Some(&random_centroids(5, 4, 0))).unwrap();
    assert_eq!(
        acc.finish(0, &mut Vec::new()),
        Err(DescriptorError::NoEpisodes)
    );
}

#[test]
fn final_xy_and_last_state_action_average_over_episodes() {
    let env = make(&EnvConfig::default()).unwrap();
    let a = episode_from(2, 2, &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8], 2);
    let mut b = episode_from(2, 2, &[-0.5, 0.1, 0.0, 1.0], 1);
    b.last_step_position = Some([0.3, -0.2]);
    let xy = DescriptorConfig {
        kind: DescriptorKind::FinalXy,
        ..Default::default()
    };
    let mut acc = DescriptorAccumulator::new(&xy, env.as_ref(), None).unwrap();
    acc.add_episode(&a).unwrap();
    acc.add_episode(&b).unwrap();
    let mut out = Vec::new();
    acc.finish(0, &mut out).unwrap();
    let mean = |p: f32, q: f32| ((f64::from(p) + f64::from(q)) / 2.0) as f32;
    assert_eq!(out, [mean(0.1, 0.3), mean(0.2, -0.2)]);

    let lsa = DescriptorConfig {
        kind: DescriptorKind::LastStateAction,
        ..Default::default()
    };
    let mut acc = DescriptorAccumulator::new(&lsa, env.as_ref(), None).unwrap();
    acc.add_episode(&a).unwrap();
    acc.finish(0, &mut out).unwrap();
    let expected: Vec<f32> = [0.5f32, 0.6, 0.7, 0.8]
        .iter()
        .map(|&v| libm::tanhf(v))
        .collect();
    assert_eq!(out, expected);
    acc.reset();
    acc.add_episode(&b).unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out[0], libm::tanhf(-0.5));
}

fn feet_config() -> DescriptorConfig {
    DescriptorConfig {
        kind: DescriptorKind::FeetContact,
        ..Default::default()
    }
}

/// The episode of [`Feet`] whose foot `i` has the contacts `contacts[i]` after the steps
/// (none after the reset).
fn feet_episode(contacts: [&[bool]; 2]) -> Episode {
    feet_episode_in(&mut Feet::new(u32::MAX), contacts)
}

/// The episode of `env` whose foot `i` has the contacts `contacts[i]` after the steps.
fn feet_episode_in(env: &mut Feet, contacts: [&[bool]; 2]) -> Episode {
    let mut ep = Episode::default();
    rollout_actions(env, &Feet::actions(contacts), 0, &mut ep);
    assert_eq!(ep.len(), contacts[0].len().min(env.done_at as usize));
    ep
}

#[test]
fn feet_contact_space_and_metric() {
    let feet = feet_config();
    let env = Feet::new(u32::MAX);
    assert_eq!(feet.dim(&env), 2);
    assert_eq!(
        feet.space(&env).unwrap(),
        DescriptorSpace::Box {
            low: vec![0.0, 0.0],
            high: vec![1.0, 1.0]
        }
    );
    assert_eq!(feet.archive_metric(), Metric::L2);
    assert!(!feet.needs_occupancy_centroids());
    assert!(feet.validate().is_ok());
    assert_eq!(
        serde_json::to_value(DescriptorKind::FeetContact).unwrap(),
        "feet_contact"
    );
}

#[test]
fn kind_names_are_the_config_names() {
    for kind in [
        DescriptorKind::OccupancyL1,
        DescriptorKind::OccupancySinkhorn,
        DescriptorKind::FinalXy,
        DescriptorKind::LastStateAction,
        DescriptorKind::FeetContact,
        DescriptorKind::Snapshots,
        DescriptorKind::Signature,
        DescriptorKind::Random,
    ] {
        assert_eq!(serde_json::to_value(kind).unwrap(), kind.name());
    }
}

#[test]
fn feet_contact_needs_feet() {
    let feet = feet_config();
    let env = make(&EnvConfig::default()).unwrap();
    assert_eq!(feet.dim(env.as_ref()), 0);
    let err = DescriptorError::NoFeet { env: "point_maze" };
    assert_eq!(feet.space(env.as_ref()), Err(err.clone()));
    assert_eq!(
        DescriptorAccumulator::new(&feet, env.as_ref(), None).err(),
        Some(err.clone())
    );
    assert_eq!(
        err.to_string(),
        "descriptor feet_contact needs an environment that reports foot contacts, \
         which environment \"point_maze\" does not"
    );
    // An episode without the environment's feet is refused.
    let mut acc = DescriptorAccumulator::new(&feet, &Feet::new(u32::MAX), None).unwrap();
    let mut footless = episode_from(1, 2, &[0.5, 0.1, 0.2], 1);
    assert_eq!(
        acc.add_episode(&footless),
        Err(DescriptorError::EpisodeFeet { feet: 2, got: 0 })
    );
    footless.feet = 2;
    // One step needs two rows: the reset state's and the one after the step.
    footless.feet_contact = vec![1.0, 0.0];
    let err = acc.add_episode(&footless).unwrap_err();
    assert_eq!(
        err,
        DescriptorError::FeetContactRows {
            expected: 2,
            feet: 2,
            got: 2
        }
    );
    assert_eq!(
        err.to_string(),
        "episode records 2 foot-contact values, expected 2 rows of 2 feet"
    );
    footless.feet_contact = vec![1.0, 0.0, 0.0, 1.0];
    acc.add_episode(&footless).unwrap();
    let mut out = Vec::new();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [1.0, 0.0]);
}

#[test]
fn feet_contact_is_the_fraction_of_states_acted_in_where_each_foot_touched() {
    // QDax's timing: the states s_0 (the reset's) to s_{len-1}, each the state an action
    // was taken in; the contacts after the last step do not count.
    let (f, t) = (false, true);
    let env = Feet::new(u32::MAX);
    let mut acc = DescriptorAccumulator::new(&feet_config(), &env, None).unwrap();
    assert_eq!(acc.dim(), 2);
    let mut out = Vec::new();
    // States: foot 0 [0 (reset), 1, 0, 1], foot 1 [0, 0, 0, 1]; after the last step
    // (1, 0), left out.
    acc.add_episode(&feet_episode([&[t, f, t, t], &[f, f, t, f]]))
        .unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [0.5, 0.25]);
    acc.reset();
    // Foot 0 [0, 1, 1], foot 1 [0, 0, 0].
    acc.add_episode(&feet_episode([&[t, t, t], &[f, f, f]]))
        .unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [(2.0f64 / 3.0) as f32, 0.0]);
    acc.reset();
    // A one-step episode is described by its reset state alone.
    acc.add_episode(&feet_episode([&[t], &[t]])).unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [0.0, 0.0]);
    acc.reset();
    // The reset state's contacts count as the environment reports them.
    let mut grounded = Feet::new(u32::MAX);
    grounded.reset_contact = [1.0, 0.0];
    acc.add_episode(&feet_episode_in(&mut grounded, [&[t], &[t]]))
        .unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [1.0, 0.0]);
    acc.reset();
    // Foot 0 [1, 0, 0], foot 1 [0, 1, 1].
    acc.add_episode(&feet_episode_in(&mut grounded, [&[f, f, t], &[t, t, f]]))
        .unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [(1.0f64 / 3.0) as f32, (2.0f64 / 3.0) as f32]);
    acc.reset();
    // Ended by termination at step 2 (of 4 actions): the states s_0 and s_1; the
    // terminating step counts as a step, its successor state does not.
    let mut ends = Feet::new(2);
    ends.reset_contact = [0.0, 1.0];
    let ep = feet_episode_in(&mut ends, [&[t, t, f, f], &[f, t, t, t]]);
    assert_eq!(ep.dones, [false, true]);
    acc.add_episode(&ep).unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [0.5, 0.5]);
    acc.reset();
    // Foot 0 [0, 1, 0], foot 1 [0, 0, 1].
    let a = feet_episode([&[t, f, t], &[f, t, f]]);
    acc.add_episode(&a).unwrap();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [(1.0f64 / 3.0) as f32, (1.0f64 / 3.0) as f32]);

    // Several episodes: the mean of the per-episode fractions (not of the pooled
    // steps), in f64. Foot 0 [0, 1, 0, 0, 0, 0, 0], foot 1 [0, 1, 1, 1, 1, 1, 1].
    let b = feet_episode([&[t, f, f, f, f, f, f], &[t, t, t, t, t, t, f]]);
    acc.add_episode(&b).unwrap();
    acc.finish(0, &mut out).unwrap();
    let mean = |p: f64, q: f64| ((p + q) / 2.0) as f32;
    assert_eq!(
        out,
        [mean(1.0 / 3.0, 1.0 / 7.0), mean(1.0 / 3.0, 6.0 / 7.0)]
    );
    assert_ne!(out[0], (2.0f64 / 10.0) as f32);
}

fn final_xy_config() -> DescriptorConfig {
    DescriptorConfig {
        kind: DescriptorKind::FinalXy,
        ..Default::default()
    }
}

/// The final-xy descriptor of one episode of `env` replaying `actions`.
fn final_xy_of(env: &mut Walk, actions: &[f32]) -> Vec<f32> {
    let mut acc = DescriptorAccumulator::new(&final_xy_config(), env, None).unwrap();
    let mut ep = Episode::default();
    rollout_actions(env, actions, 0, &mut ep);
    acc.add_episode(&ep).unwrap();
    let mut out = Vec::new();
    acc.finish(0, &mut out).unwrap();
    out
}

#[test]
fn final_xy_is_the_clipped_position_before_the_last_step() {
    // QDax's timing and clipping. [`Walk`] starts at (0.5, 0) with bounds [0, 1] × [-1, 1].
    let mut walk = Walk::new(f32::INFINITY);
    // Positions s_0 = (0.5, 0), s_1 = (0.75, 0.5), after the last step (1.75, -1.5):
    // s_1 is the one.
    assert_eq!(final_xy_of(&mut walk, &[0.25, 0.5, 1.0, -2.0]), [0.75, 0.5]);
    // A one-step episode: the reset position.
    assert_eq!(final_xy_of(&mut walk, &[3.0, 3.0]), [0.5, 0.0]);
    // Outside the bounds: clipped coordinate-wise. s_2 = (1.5, -1.25) -> (1, -1).
    let out = final_xy_of(&mut walk, &[0.5, -0.5, 0.5, -0.75, -5.0, 5.0]);
    assert_eq!(out, [1.0, -1.0]);
    // s_1 = (-1.5, 2) -> (0, 1).
    assert_eq!(final_xy_of(&mut walk, &[-2.0, 2.0, 0.0, 0.0]), [0.0, 1.0]);
    // Ended by the length limit (10 steps): s_9 = (0.5 + 9 × 0.05, 9 × -0.05).
    let ten: Vec<f32> = [0.05f32, -0.05].repeat(12);
    let mut ep = Episode::default();
    rollout_actions(&mut walk, &ten, 0, &mut ep);
    assert_eq!(ep.len(), 10);
    let s9 = ep.observation(9).to_vec();
    assert_eq!(final_xy_of(&mut walk, &ten), s9);
    assert!(
        (s9[0] - 0.95).abs() < 1e-6 && (s9[1] + 0.45).abs() < 1e-6,
        "{s9:?}"
    );
    // Ended by termination (x beyond 1 at step 3 of 4): the position the terminating
    // step was taken from, s_2 = (0.9, 0.2), not the one it reached, (1.3, 0.3).
    let mut done = Walk::new(1.0);
    let actions = [0.2, 0.1, 0.2, 0.1, 0.4, 0.1, 0.0, 0.0];
    rollout_actions(&mut done, &actions, 0, &mut ep);
    assert_eq!(ep.dones, [false, false, true]);
    let out = final_xy_of(&mut done, &actions);
    assert_eq!(out, ep.observation(2));
    assert!(
        (out[0] - 0.9).abs() < 1e-6 && (out[1] - 0.2).abs() < 1e-6,
        "{out:?}"
    );
    // Several episodes: the mean of the clipped positions.
    let mut acc = DescriptorAccumulator::new(&final_xy_config(), &walk, None).unwrap();
    for actions in [[-2.0, 2.0, 0.0, 0.0], [0.25, 0.5, 0.0, 0.0]] {
        rollout_actions(&mut walk, &actions, 0, &mut ep);
        acc.add_episode(&ep).unwrap();
    }
    let mut out = Vec::new();
    acc.finish(0, &mut out).unwrap();
    assert_eq!(out, [0.375, 0.75]);
    // An episode without the position before its last step cannot be described.
    ep.last_step_position = None;
    assert_eq!(
        acc.add_episode(&ep),
        Err(DescriptorError::NoPosition { env: "walk" })
    );
}

/// PointMaze and two episodes of a random 2-8-2 policy (genome from `genome_seed`) from
/// reset seeds `first_seed` and `first_seed + 1`.
fn point_maze_episodes(genome_seed: u64, first_seed: u64) -> (Box<dyn Environment>, [Episode; 2]) {
    use crate::env::{EnvConfig, make};
    use crate::rl::policy::{MlpLayout, Policy, PolicyConfig, init_genome};
    use crate::rollout::rollout;
    let mut env = make(&EnvConfig::default()).unwrap();
    let layout = MlpLayout::new(2, &[8], 2).unwrap();
    let genome = init_genome(
        &layout,
        &PolicyConfig::default(),
        &mut seed::rng(genome_seed),
    );
    let mut policy = Policy::new(layout, env.action_low(), env.action_high()).unwrap();
    let mut episodes = [Episode::default(), Episode::default()];
    for (i, ep) in episodes.iter_mut().enumerate() {
        rollout(
            env.as_mut(),
            &mut policy,
            &genome,
            first_seed + i as u64,
            ep,
        )
        .unwrap();
    }
    (env, episodes)
}

/// Asserts that the descriptor `config` of `episodes` is the mean over them of
/// `of_episode`, summed in `f64` in episode order.
fn assert_mean_descriptor(
    config: &DescriptorConfig,
    env: &dyn Environment,
    episodes: &[Episode],
    mut of_episode: impl FnMut(&Episode) -> Vec<f64>,
) {
    let mut acc = DescriptorAccumulator::new(config, env, None).unwrap();
    let mut sum = vec![0.0f64; config.dim(env)];
    for ep in episodes {
        acc.add_episode(ep).unwrap();
        for (s, v) in sum.iter_mut().zip(of_episode(ep)) {
            *s += v;
        }
    }
    let mut out = Vec::new();
    acc.finish(0, &mut out).unwrap();
    let n = episodes.len() as f64;
    let expected: Vec<f32> = sum.iter().map(|&v| (v / n) as f32).collect();
    assert_eq!(out, expected, "{config:?}");
}

#[test]
fn snapshots_pick_the_states_of_definition_19() {
    let (env, episodes) = point_maze_episodes(1, 10);
    for k in [2, 3, 5, 20] {
        let config = DescriptorConfig {
            kind: DescriptorKind::Snapshots,
            snapshots: Some(k),
            ..Default::default()
        };
        assert_eq!(config.dim(env.as_ref()), 2 * k);
        let snapshots = |ep: &Episode| {
            let len = ep.len();
            let mut squashed = vec![0.0f64; 2 * k];
            for j in 0..k {
                // The literal index formula, on s_0..s_len (s_len the final observation).
                let t = ((j * len + 1) / (k - 1)).min(len);
                let state = if t == len {
                    ep.final_observation.clone()
                } else {
                    ep.observation(t).to_vec()
                };
                for d in 0..2 {
                    squashed[2 * j + d] = f64::from(libm::tanhf(state[d]));
                }
            }
            squashed
        };
        assert_mean_descriptor(&config, env.as_ref(), &episodes, snapshots);
    }
    let bad = DescriptorConfig {
        kind: DescriptorKind::Snapshots,
        snapshots: Some(1),
        ..Default::default()
    };
    assert_eq!(
        bad.validate().unwrap_err().to_string(),
        "snapshots must be at least 2, got 1"
    );
    // Unset, K is left out of the JSON.
    let json = serde_json::to_string(&DescriptorConfig::default()).unwrap();
    assert!(!json.contains("snapshots"), "{json}");
}

#[test]
fn signature_is_the_mean_signature_of_the_squashed_state_action_paths() {
    let (env, episodes) = point_maze_episodes(2, 20);
    for depth in [1, 2, 3] {
        let config = DescriptorConfig {
            kind: DescriptorKind::Signature,
            signature_depth: Some(depth),
            ..Default::default()
        };
        let len: usize = (1..=depth).map(|j| 4usize.pow(j as u32)).sum();
        assert_eq!(config.dim(env.as_ref()), len);
        let DescriptorSpace::Box { low, high } = config.space(env.as_ref()).unwrap() else {
            panic!("signature space is a box");
        };
        assert_eq!((low.len(), high.len()), (len, len));
        assert_eq!((low[0], high[0]), (-2.0, 2.0));
        // The top level's bound is 2^k / k!: 2, 2, 4/3.
        let top = [2.0f32, 2.0, (8.0f64 / 6.0) as f32][depth - 1];
        assert_eq!((low[len - 1], high[len - 1]), (-top, top));
        let mut ws = SignatureWorkspace::new(4, depth).unwrap();
        let signature = |ep: &Episode| {
            let mut path = Vec::new();
            let mut point = [0.0f32; 4];
            for t in 0..ep.len() {
                squash_pair(ep.observation(t), ep.action(t), &mut point);
                path.extend_from_slice(&point);
            }
            ws.compute(&path).unwrap().to_vec()
        };
        assert_mean_descriptor(&config, env.as_ref(), &episodes, signature);
    }
    let bad = DescriptorConfig {
        kind: DescriptorKind::Signature,
        signature_depth: Some(0),
        ..Default::default()
    };
    assert!(bad.validate().is_err());
}

proptest! {
    #[test]
    fn snapshot_indices_follow_the_formula(k in 2usize..40, len in 1usize..2000) {
        let idx: Vec<usize> = (0..k).map(|j| snapshot_index(j, k, len)).collect();
        prop_assert!(idx.windows(2).all(|w| w[0] <= w[1]));
        prop_assert!(idx.iter().all(|&t| t <= len));
        for (j, &t) in idx.iter().enumerate() {
            prop_assert_eq!(t, ((j * len + 1) / (k - 1)).min(len));
        }
        if k >= 3 {
            prop_assert_eq!(idx[0], 0);
            prop_assert_eq!(idx[k - 1], len);
        }
    }

    #[test]
    fn feet_contact_lies_in_the_unit_box(
        contacts in proptest::collection::vec(
            proptest::collection::vec(any::<(bool, bool)>(), 1..10),
            1..5,
        ),
    ) {
        let env = Feet::new(u32::MAX);
        let mut acc = DescriptorAccumulator::new(&feet_config(), &env, None).unwrap();
        let mut sums = [0.0f64; 2];
        for episode in &contacts {
            let (a, b): (Vec<bool>, Vec<bool>) = episode.iter().copied().unzip();
            acc.add_episode(&feet_episode([&a, &b])).unwrap();
            for (s, foot) in sums.iter_mut().zip([&a, &b]) {
                // The reset state (no contact) and the states after all but the last step.
                let n = foot[..foot.len() - 1].iter().filter(|&&c| c).count();
                *s += n as f64 / foot.len() as f64;
            }
        }
        let mut out = Vec::new();
        acc.finish(0, &mut out).unwrap();
        let n = contacts.len() as f64;
        prop_assert_eq!(&out, &sums.map(|s| (s / n) as f32).to_vec());
        prop_assert!(out.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}

#[test]
fn random_descriptor_depends_on_task_seed_only() {
    let env = make(&EnvConfig::default()).unwrap();
    let cfg = DescriptorConfig {
        kind: DescriptorKind::Random,
        random_dim: 4,
        ..Default::default()
    };
    let mut acc = DescriptorAccumulator::new(&cfg, env.as_ref(), None).unwrap();
    let a = episode_from(2, 2, &[0.1, 0.2, 0.3, 0.4], 1);
    acc.add_episode(&a).unwrap();
    let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
    acc.finish(7, &mut x).unwrap();
    acc.add_episode(&episode_from(2, 2, &[0.9, 0.9, 0.9, 0.9], 1))
        .unwrap();
    acc.finish(7, &mut y).unwrap();
    acc.finish(8, &mut z).unwrap();
    assert_eq!(x, y);
    assert_ne!(x, z);
    assert_eq!(x.len(), 4);
    assert!(x.iter().all(|v| (0.0..1.0).contains(v)));
}
