//! The aggregation layer against the kernels on hand-made episodes.

use super::*;
use crate::distance::dtw;
use crate::distance::signature::SignatureWorkspace;

/// An episode of `len` steps with 2 state and 1 action values, shaped by `shift`.
fn episode(len: usize, shift: f32) -> Episode {
    let mut e = Episode {
        obs_dim: 2,
        action_dim: 1,
        ..Episode::default()
    };
    for t in 0..len {
        let x = t as f32 * 0.1 + shift;
        e.observations.extend([x, (x * 3.0).sin()]);
        e.actions.push((x * 2.0).cos());
        e.rewards.push(1.0);
        e.dones.push(false);
    }
    let x = len as f32 * 0.1 + shift;
    e.final_observation = vec![x, (x * 3.0).sin()];
    e
}

fn pairs(e: &Episode) -> Vec<f64> {
    let mut out = Vec::new();
    pairs_into(e, &mut out);
    out
}

fn euclid(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn dist(metric: BehaviourMetric, a: &[&Episode], b: &[&Episode]) -> f64 {
    let (x, y) = (
        sample(metric, a, None).unwrap(),
        sample(metric, b, None).unwrap(),
    );
    distance(metric, &x, &y, None, &mut DistanceWorkspace::default()).unwrap()
}

#[test]
fn metric_names_round_trip_and_bad_names_are_explained() {
    for m in BehaviourMetric::ALL {
        assert_eq!(m.to_string().parse::<BehaviourMetric>().unwrap(), m);
    }
    assert_eq!(
        "snapshots".parse::<BehaviourMetric>().unwrap(),
        BehaviourMetric::Snapshots(100)
    );
    assert_eq!(
        "signature:2".parse::<BehaviourMetric>().unwrap(),
        BehaviourMetric::Signature(2)
    );
    assert_eq!(
        "fastdtw:4".parse::<BehaviourMetric>().unwrap(),
        BehaviourMetric::FastDtw(4)
    );
    for (bad, says) in [
        ("snapshot", "unknown metric"),
        ("snapshots:1", "at least 2"),
        ("signature:x", "integer"),
        ("ot:3", "takes no parameter"),
    ] {
        let e = bad.parse::<BehaviourMetric>().unwrap_err().to_string();
        assert!(e.contains(says), "{bad}: {e}");
    }
}

#[test]
fn one_episode_distances_are_the_kernels() {
    let (a, b) = (episode(30, 0.0), episode(24, 0.35));
    // OT: the exact transport of the two clouds of pairs.
    let want = emd_point_clouds(
        &pairs(&a),
        &pairs(&b),
        3,
        Ground::Euclidean,
        &mut EmdWorkspace::new(),
    )
    .unwrap();
    assert_eq!(dist(BehaviourMetric::Ot, &[&a], &[&b]), want);
    // DTW and FastDTW with the L1 point cost.
    let (pa, pb) = (pairs(&a), pairs(&b));
    let (sa, sb) = (Series::new(&pa, 3).unwrap(), Series::new(&pb, 3).unwrap());
    assert_eq!(
        dist(BehaviourMetric::Dtw, &[&a], &[&b]),
        dtw::dtw(sa, sb, PointMetric::L1).unwrap()
    );
    assert_eq!(
        dist(BehaviourMetric::FastDtw(2), &[&a], &[&b]),
        dtw::fastdtw(sa, sb, PointMetric::L1, 2).unwrap()
    );
    // Signature: the Euclidean distance of the signatures of the pair paths.
    let mut w = SignatureWorkspace::new(3, 3).unwrap();
    let sig_a = w.compute(&pa).unwrap().to_vec();
    let sig_b = w.compute(&pb).unwrap().to_vec();
    assert_eq!(
        dist(BehaviourMetric::Signature(3), &[&a], &[&b]),
        euclid(&sig_a, &sig_b)
    );
    // Last: the final states.
    let fa: Vec<f64> = a.final_observation.iter().map(|&v| f64::from(v)).collect();
    let fb: Vec<f64> = b.final_observation.iter().map(|&v| f64::from(v)).collect();
    assert_eq!(dist(BehaviourMetric::Last, &[&a], &[&b]), euclid(&fa, &fb));
    // Snapshots: states s_floor((j T + 1) / (K - 1)) (Definition 19), s_T included.
    let snaps = |e: &Episode| -> Vec<f64> {
        (0..5)
            .flat_map(|j| state(e, snapshot_index(j, 5, e.len())).to_vec())
            .map(f64::from)
            .collect()
    };
    assert_eq!(
        dist(BehaviourMetric::Snapshots(5), &[&a], &[&b]),
        euclid(&snaps(&a), &snaps(&b))
    );
}

#[test]
fn aggregation_follows_table_4_1() {
    let (a1, a2) = (episode(20, 0.0), episode(20, 0.2));
    let (b1, b2) = (episode(20, 0.5), episode(16, 0.7));
    // OT: the concatenated clouds.
    let cat = |x: &Episode, y: &Episode| [pairs(x), pairs(y)].concat();
    let want = emd_point_clouds(
        &cat(&a1, &a2),
        &cat(&b1, &b2),
        3,
        Ground::Euclidean,
        &mut EmdWorkspace::new(),
    )
    .unwrap();
    assert_eq!(dist(BehaviourMetric::Ot, &[&a1, &a2], &[&b1, &b2]), want);
    // Signature: the mean of the signatures.
    let mut w = SignatureWorkspace::new(3, 2).unwrap();
    let mut mean = |x: &Episode, y: &Episode| -> Vec<f64> {
        let s = w.compute(&pairs(x)).unwrap().to_vec();
        let t = w.compute(&pairs(y)).unwrap().to_vec();
        s.iter().zip(&t).map(|(p, q)| (p + q) / 2.0).collect()
    };
    let (ma, mb) = (mean(&a1, &a2), mean(&b1, &b2));
    let got = dist(BehaviourMetric::Signature(2), &[&a1, &a2], &[&b1, &b2]);
    assert!(
        (got - euclid(&ma, &mb)).abs() <= 1e-12 * got.max(1.0),
        "{got}"
    );
    // DTW: the mean episode per time step; b2 is shorter and repeats its last pair.
    let Sample::Series { data, dim } = sample(BehaviourMetric::Dtw, &[&b1, &b2], None).unwrap()
    else {
        panic!("not a series");
    };
    assert_eq!((data.len(), dim), (20 * 3, 3));
    let (p1, p2) = (pairs(&b1), pairs(&b2));
    for t in 0..20 {
        let u = t.min(15);
        for c in 0..3 {
            assert_eq!(
                data[t * 3 + c],
                (p1[t * 3 + c] + p2[u * 3 + c]) / 2.0,
                "step {t}"
            );
        }
    }
    // Equal lengths: the mean episode is the kernels' own mean.
    let (q1, q2) = (pairs(&a1), pairs(&a2));
    let want =
        dtw::mean_episode(&[Series::new(&q1, 3).unwrap(), Series::new(&q2, 3).unwrap()]).unwrap();
    let Sample::Series { data, .. } = sample(BehaviourMetric::Dtw, &[&a1, &a2], None).unwrap()
    else {
        panic!("not a series");
    };
    assert_eq!(data, want);
    // Last: the mean final state.
    let Sample::Vector(last) = sample(BehaviourMetric::Last, &[&a1, &b2], None).unwrap() else {
        panic!("not a vector");
    };
    for (c, v) in last.iter().enumerate() {
        let want = (f64::from(a1.final_observation[c]) + f64::from(b2.final_observation[c])) / 2.0;
        assert_eq!(*v, want);
    }
}

#[test]
fn occupancy_histograms_pool_the_pairs_and_sum_to_one() {
    let centroids = Centroids::new(
        3,
        vec![
            -0.5, -0.5, -0.5, 0.5, 0.5, 0.5, 0.0, 0.9, -0.9, 0.9, -0.2, 0.3,
        ],
    )
    .unwrap();
    let space =
        OccupancySpace::new(centroids.clone(), SinkhornConfig::plain(0.05, 1e-9, 10_000)).unwrap();
    let (a, b) = (episode(25, -0.4), episode(10, 0.6));
    let Sample::Histogram(h) =
        sample(BehaviourMetric::OccupancyL1, &[&a, &b], Some(&space)).unwrap()
    else {
        panic!("not a histogram");
    };
    assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // Pooled: the counts of both episodes over all 35 pairs.
    let mut counts = [0usize; 4];
    let mut point = [0.0f32; 3];
    for e in [&a, &b] {
        for t in 0..e.len() {
            squash_pair(e.observation(t), e.action(t), &mut point);
            counts[centroids.nearest(&point, Metric::L2)] += 1;
        }
    }
    for (got, &c) in h.iter().zip(&counts) {
        assert_eq!(*got, c as f64 / 35.0);
    }
    let mut w = DistanceWorkspace::default();
    let x = sample(BehaviourMetric::OccupancySinkhorn, &[&a], Some(&space)).unwrap();
    let y = sample(BehaviourMetric::OccupancySinkhorn, &[&b], Some(&space)).unwrap();
    let d = distance(
        BehaviourMetric::OccupancySinkhorn,
        &x,
        &y,
        Some(&space),
        &mut w,
    )
    .unwrap();
    let back = distance(
        BehaviourMetric::OccupancySinkhorn,
        &y,
        &x,
        Some(&space),
        &mut w,
    )
    .unwrap();
    assert!(d > 0.0 && (d - back).abs() < 1e-6, "{d} {back}");
    assert_eq!(
        distance(
            BehaviourMetric::OccupancySinkhorn,
            &x,
            &x,
            Some(&space),
            &mut w
        )
        .map(|v| v < 1e-3),
        Ok(true)
    );
    // Without centroids the occupancy metrics say what they need.
    let e = sample(BehaviourMetric::OccupancyL1, &[&a], None).unwrap_err();
    assert!(e.to_string().contains("occupancy centroids"), "{e}");
}

#[test]
fn bad_samples_are_refused() {
    let a = episode(5, 0.0);
    let mut other = episode(5, 0.0);
    other.obs_dim = 1;
    other.observations.truncate(5);
    other.final_observation.truncate(1);
    assert!(sample(BehaviourMetric::Ot, &[], None).is_err());
    let e = sample(BehaviourMetric::Ot, &[&a, &other], None).unwrap_err();
    assert!(e.to_string().contains("episode 1"), "{e}");
    let x = sample(BehaviourMetric::Ot, &[&a], None).unwrap();
    let y = sample(BehaviourMetric::Last, &[&a], None).unwrap();
    let e = distance(
        BehaviourMetric::Ot,
        &x,
        &y,
        None,
        &mut DistanceWorkspace::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("shape"), "{e}");
}
