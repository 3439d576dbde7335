//! Unit tests of the CVT: centroids, nearest search, sampling and k-means.

use super::*;
use crate::seed;

#[test]
fn nearest_breaks_ties_to_lowest_index() {
    let c = Centroids::new(1, vec![0.0, 2.0, 2.0, -2.0]).unwrap();
    assert_eq!(c.nearest(&[1.0], Metric::L1), 0);
    assert_eq!(c.nearest(&[2.0], Metric::L2), 1);
    assert_eq!(c.nearest(&[-1.0], Metric::L1), 0);
    assert_eq!(c.nearest(&[-1.5], Metric::L1), 3);
}

#[test]
fn rejects_bad_shapes() {
    assert_eq!(
        Centroids::new(2, vec![1.0; 3]),
        Err(CvtError::BadShape { len: 3, dim: 2 })
    );
    assert_eq!(Centroids::new(2, vec![]), Err(CvtError::Empty));
    assert_eq!(
        Centroids::new(1, vec![0.0, f32::NAN]),
        Err(CvtError::NotFinite { index: 1 })
    );
}

/// Occupancy-like histograms: `steps` visits spread over a random support.
fn occupancy(rows: usize, dim: usize, steps: usize, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = vec![0.0f32; rows * dim];
    for row in out.chunks_exact_mut(dim) {
        let support: Vec<usize> = (0..rng.random_range(1..=steps.min(dim)))
            .map(|_| rng.random_range(0..dim))
            .collect();
        for _ in 0..steps {
            row[support[rng.random_range(0..support.len())]] += 1.0 / steps as f32;
        }
    }
    out
}

/// Centroids with exact ties: pairs `v + d e_t`, `v - d e_t` and duplicates.
fn tied_centroids(dim: usize, rng: &mut impl Rng) -> (Centroids, Vec<f32>) {
    let v: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut data = Vec::new();
    for t in 0..dim.min(12) {
        for sign in [1.0f32, -1.0] {
            let mut c = v.clone();
            c[t] += sign * 0.5;
            data.extend_from_slice(&c);
        }
    }
    let first = data[..dim].to_vec();
    data.extend_from_slice(&first);
    (Centroids::new(dim, data).unwrap(), v)
}

fn check_batch(c: &Centroids, xs: &[f32]) {
    for metric in [Metric::L1, Metric::L2] {
        let fast = c.nearest_batch_with_distance(xs, metric);
        for (x, (i, d)) in xs.chunks_exact(c.dim()).zip(&fast) {
            let j = c.nearest(x, metric);
            assert_eq!(*i, j, "{metric:?}");
            assert_eq!(d.to_bits(), distance(x, c.row(j), metric).to_bits());
        }
        // A single row goes through the per-row kernels, not GEMM.
        for x in xs.chunks_exact(c.dim()).take(4) {
            assert_eq!(c.nearest_batch(x, metric), vec![c.nearest(x, metric)]);
        }
    }
}

#[test]
fn nearest_batch_equals_nearest_on_random_sparse_and_tied_inputs() {
    let mut rng = seed::rng(1);
    for &(dim, k) in &[
        (1usize, 1usize),
        (3, 5),
        (4, 40),
        (30, 17),
        (64, 100),
        (500, 64),
    ] {
        let data: Vec<f32> = (0..dim * k).map(|_| rng.random_range(0.0..1.0)).collect();
        let c = Centroids::new(dim, data).unwrap();
        let mut xs: Vec<f32> = (0..dim * 40).map(|_| rng.random_range(-0.5..1.5)).collect();
        xs.extend(occupancy(40, dim, 20, &mut rng));
        xs.extend_from_slice(c.as_slice());
        check_batch(&c, &xs);
        let simplex = Centroids::new(dim, sample_dirichlet_ones(k, dim, &mut rng)).unwrap();
        check_batch(&simplex, &occupancy(60, dim, 200, &mut rng));
    }
    for dim in [2, 30, 200] {
        let (c, v) = tied_centroids(dim, &mut rng);
        let mut xs = v.clone();
        xs.extend_from_slice(c.as_slice());
        xs.extend(std::iter::repeat_n(v, 10).flatten());
        check_batch(&c, &xs);
        // The query at the centre of the pairs is equidistant from all of them.
        assert_eq!(c.nearest_batch(&xs[..dim], Metric::L2), vec![0]);
    }
}

#[test]
fn nearest_batch_handles_huge_and_non_finite_rows() {
    let mut rng = seed::rng(2);
    let dim = 32;
    let data: Vec<f32> = (0..dim * 20).map(|_| rng.random_range(-1.0..1.0)).collect();
    let c = Centroids::new(dim, data).unwrap();
    let mut xs: Vec<f32> = (0..dim * 12).map(|_| rng.random_range(-1.0..1.0)).collect();
    xs[3] = 1e30;
    xs[dim + 1] = f32::NAN;
    xs[2 * dim] = f32::INFINITY;
    for x in xs[3 * dim..4 * dim].iter_mut() {
        *x = 0.0;
    }
    xs[3 * dim + 5] = -3e19;
    for metric in [Metric::L1, Metric::L2] {
        let fast = c.nearest_batch(&xs, metric);
        let slow: Vec<usize> = xs.chunks_exact(dim).map(|x| c.nearest(x, metric)).collect();
        assert_eq!(fast, slow);
    }
}

#[test]
fn sparse_filter_matches_dense_l1_and_l2() {
    let mut rng = seed::rng(3);
    let (dim, k) = (500, 100);
    let c = Centroids::new(dim, sample_dirichlet_ones(k, dim, &mut rng)).unwrap();
    let xs = occupancy(50, dim, 200, &mut rng);
    let mut buf = vec![0.0f32; k.div_ceil(LANES) * LANES];
    for x in xs.chunks_exact(dim) {
        for metric in [Metric::L1, Metric::L2] {
            let mag = match metric {
                Metric::L1 => abs_sum_fast(x),
                Metric::L2 => sq_norm_fast(x),
            };
            c.sparse_filter(x, metric, mag, &mut buf);
            for (j, &v) in buf.iter().enumerate().take(k) {
                let exact = distance(x, c.row(j), metric);
                assert!(
                    (v - exact).abs() <= 1e-5 * (1.0 + exact),
                    "{metric:?} {v} {exact}"
                );
            }
            let argmin = (0..k).fold(0, |b, j| if buf[j] < buf[b] { j } else { b });
            let exact = c.nearest(x, metric);
            // Same cell unless the two are within rounding of a tie.
            let gap = distance(x, c.row(argmin), metric) - distance(x, c.row(exact), metric);
            assert!(argmin == exact || gap <= 1e-5, "{metric:?}");
            assert_eq!(c.nearest_batch(x, metric), vec![exact]);
        }
    }
}

#[test]
fn nearest_batch_is_independent_of_the_thread_count() {
    let mut rng = seed::rng(4);
    let dim = 500;
    let c = Centroids::new(dim, sample_dirichlet_ones(300, dim, &mut rng)).unwrap();
    let xs = occupancy(200, dim, 200, &mut rng);
    let dense: Vec<f32> = sample_dirichlet_ones(200, dim, &mut rng);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                (
                    c.nearest_batch(&xs, Metric::L1),
                    c.nearest_batch(&dense, Metric::L2),
                )
            })
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn dirichlet_samples_lie_on_the_simplex() {
    let mut rng = seed::rng(5);
    let (n, dim) = (2000, 50);
    let xs = sample_dirichlet_ones(n, dim, &mut rng);
    assert_eq!(xs.len(), n * dim);
    let mut mean = vec![0.0f64; dim];
    for row in xs.chunks_exact(dim) {
        assert!(row.iter().all(|v| (0.0..=1.0).contains(v)));
        let s: f64 = row.iter().map(|&v| f64::from(v)).sum();
        assert!((s - 1.0).abs() < 1e-5, "{s}");
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += f64::from(v) / n as f64;
        }
    }
    // E[x_t] = 1/dim, sd of the mean of n draws ~ 1/(dim sqrt(n)).
    assert!(
        mean.iter().all(|m| (m - 1.0 / dim as f64).abs() < 5e-3),
        "{mean:?}"
    );
    assert_eq!(xs, sample_dirichlet_ones(n, dim, &mut seed::rng(5)));
    assert!(sample_dirichlet_ones(3, 0, &mut rng).is_empty());
}

#[test]
fn uniform_box_samples_stay_inside() {
    let mut rng = seed::rng(6);
    let (low, high) = ([-1.0f32, 0.0, 5.0], [1.0f32, 0.5, 5.0]);
    let xs = sample_uniform_box(1000, &low, &high, &mut rng);
    assert_eq!(xs.len(), 3000);
    for row in xs.chunks_exact(3) {
        for t in 0..3 {
            assert!(row[t] >= low[t] && row[t] <= high[t]);
        }
    }
    assert!(xs.chunks_exact(3).any(|r| r[0] < -0.9) && xs.chunks_exact(3).any(|r| r[0] > 0.9));
}

/// `n` points around each of `centres` (row-major), Gaussian-ish noise of scale `s`.
fn blobs(centres: &[f32], dim: usize, n: usize, s: f32, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = Vec::new();
    for _ in 0..n {
        for c in centres.chunks_exact(dim) {
            for &v in c {
                let noise: f32 = (0..4).map(|_| rng.random_range(-1.0f32..1.0)).sum::<f32>() * 0.5;
                out.push(v + s * noise);
            }
        }
    }
    out
}

fn recovers(dim: usize, k: usize, seed: u64) {
    let mut rng = seed::rng(seed);
    let centres: Vec<f32> = (0..k * dim)
        .map(|_| rng.random_range(-50.0f32..50.0))
        .collect();
    let xs = blobs(&centres, dim, 60, 0.1, &mut rng);
    let (c, report) = kmeans(&xs, dim, &KMeansParams::new(k), seed, &mut |_| {}).unwrap();
    assert!(report.converged);
    for truth in centres.chunks_exact(dim) {
        let j = c.nearest(truth, Metric::L2);
        assert!(
            distance(truth, c.row(j), Metric::L2) < 0.01 * dim as f32,
            "dim {dim}"
        );
    }
    // Inertia ~ samples * dim * var(noise) = 60 k * dim * 0.01 / 3.
    let expected = 60.0 * k as f64 * dim as f64 * 0.01 / 3.0;
    assert!(
        (report.inertia / expected - 1.0).abs() < 0.1,
        "{} vs {expected}",
        report.inertia
    );
}

#[test]
fn kmeans_recovers_separated_blobs() {
    recovers(2, 5, 1);
    recovers(40, 24, 2);
}

#[test]
fn kmeans_is_deterministic_and_thread_independent() {
    let mut rng = seed::rng(8);
    let xs = sample_dirichlet_ones(3000, 40, &mut rng);
    let params = KMeansParams {
        k: 64,
        max_iter: 20,
        tol: 1e-4,
    };
    let run = |threads: usize, seed: u64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| kmeans(&xs, 40, &params, seed, &mut |_| {}).unwrap())
    };
    let (a, ra) = run(2, 11);
    let (b, rb) = run(1, 11);
    let (c, rc) = run(3, 11);
    assert_eq!(a, b);
    assert_eq!(a, c);
    assert_eq!(ra, rb);
    assert_eq!(ra, rc);
    assert_ne!(run(2, 12).0, a);
    let low = sample_uniform_box(4000, &[-1.0; 4], &[1.0; 4], &mut rng);
    let small = KMeansParams {
        k: 50,
        max_iter: 30,
        tol: 1e-4,
    };
    let p = kmeans(&low, 4, &small, 3, &mut |_| {}).unwrap();
    assert_eq!(p, kmeans(&low, 4, &small, 3, &mut |_| {}).unwrap());
}

#[test]
fn kmeans_respects_the_iteration_cap_and_the_tolerance() {
    let mut rng = seed::rng(9);
    let xs = sample_uniform_box(3000, &[-1.0; 3], &[1.0; 3], &mut rng);
    let mut events = Vec::new();
    let params = KMeansParams {
        k: 60,
        max_iter: 3,
        tol: 0.0,
    };
    let (_, r) = kmeans(&xs, 3, &params, 1, &mut |p| events.push(p)).unwrap();
    assert_eq!(r.iterations, 3);
    assert!(!r.converged);
    let seeding = events
        .iter()
        .filter(|e| matches!(e, KMeansProgress::Seeding { .. }))
        .count();
    assert_eq!(seeding, 60);
    assert_eq!(
        events[59],
        KMeansProgress::Seeding {
            done: 60,
            total: 60
        }
    );
    let iters: Vec<usize> = events
        .iter()
        .filter_map(|e| match e {
            KMeansProgress::Iteration {
                iteration,
                threshold,
                ..
            } => {
                assert_eq!(*threshold, 0.0);
                Some(*iteration)
            }
            _ => None,
        })
        .collect();
    assert_eq!(iters, vec![1, 2, 3]);

    // A huge tolerance stops after the first update.
    let loose = KMeansParams {
        k: 60,
        max_iter: 300,
        tol: 1e9,
    };
    let (_, r) = kmeans(&xs, 3, &loose, 1, &mut |_| {}).unwrap();
    assert_eq!((r.iterations, r.converged), (1, true));

    // The default tolerance converges well before the cap, and the reported shift of
    // the last iteration is below the threshold (var of U(-1, 1) is 1/3).
    let mut last = None;
    let (c, r) = kmeans(&xs, 3, &KMeansParams::new(60), 1, &mut |p| last = Some(p)).unwrap();
    assert!(r.converged && r.iterations < 300);
    if let Some(KMeansProgress::Iteration {
        iteration,
        shift,
        threshold,
    }) = last
    {
        assert_eq!(iteration, r.iterations);
        assert!((threshold / (1e-4 / 3.0) - 1.0).abs() < 0.05, "{threshold}");
        if shift > threshold {
            // Stopped because the assignment no longer changes: the centres are the
            // means of their own Voronoi cells.
            let norms: Vec<f32> = xs.chunks_exact(3).map(sq_norm_fast).collect();
            let mut lloyd = Lloyd::new(&xs, 3, &norms, &c, true);
            assert_eq!(lloyd.update_centres(&c), c.as_slice());
        }
    } else {
        panic!("no iteration reported");
    }

    // No iteration: the seeds are samples.
    let (c, r) = kmeans(
        &xs,
        3,
        &KMeansParams {
            k: 10,
            max_iter: 0,
            tol: 1e-4,
        },
        5,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((r.iterations, r.converged), (0, false));
    for j in 0..10 {
        assert!(xs.chunks_exact(3).any(|x| x == c.row(j)));
    }
}

/// Naive assignment: argmin of the k-means kernel, ties to the lowest index.
fn naive_inertia(xs: &[f32], c: &Centroids) -> f64 {
    xs.chunks_exact(c.dim())
        .map(|x| {
            let d = (0..c.len())
                .map(|j| Lloyd::kernel(x, c.row(j)))
                .fold(f32::INFINITY, f32::min);
            f64::from(d)
        })
        .sum()
}

#[test]
fn kmeans_inertia_matches_the_final_assignment() {
    let mut rng = seed::rng(10);
    for dim in [3, 32] {
        let xs = sample_dirichlet_ones(2000, dim, &mut rng);
        let (c, r) = kmeans(
            &xs,
            dim,
            &KMeansParams {
                k: 40,
                max_iter: 5,
                tol: 0.0,
            },
            2,
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(r.inertia, naive_inertia(&xs, &c));
    }
    // Below 16 dimensions the kernel is exactly `distance`.
    let xs = sample_uniform_box(500, &[0.0; 15], &[1.0; 15], &mut rng);
    let c = Centroids::new(15, xs[..15 * 7].to_vec()).unwrap();
    for x in xs.chunks_exact(15) {
        for j in 0..7 {
            assert_eq!(
                Lloyd::kernel(x, c.row(j)).to_bits(),
                distance(x, c.row(j), Metric::L2).to_bits()
            );
        }
    }
}

#[test]
fn bounds_never_change_the_result() {
    let mut rng = seed::rng(13);
    let cases: Vec<(Vec<f32>, usize, usize)> = vec![
        (
            sample_uniform_box(3000, &[-1.0; 3], &[1.0; 3], &mut rng),
            3,
            60,
        ),
        (sample_dirichlet_ones(3000, 40, &mut rng), 40, 80),
        (sample_dirichlet_ones(1500, 200, &mut rng), 200, 150),
        (
            blobs(
                &sample_uniform_box(8, &[-5.0; 20], &[5.0; 20], &mut rng),
                20,
                100,
                1.0,
                &mut rng,
            ),
            20,
            30,
        ),
    ];
    for (xs, dim, k) in cases {
        let params = KMeansParams {
            k,
            max_iter: 100,
            tol: 0.0,
        };
        let mut shifts_a = Vec::new();
        let mut shifts_b = Vec::new();
        let a = kmeans_impl(&xs, dim, &params, 5, &mut |p| shifts_a.push(p), true).unwrap();
        let b = kmeans_impl(&xs, dim, &params, 5, &mut |p| shifts_b.push(p), false).unwrap();
        assert_eq!(a, b, "dim {dim}");
        assert_eq!(shifts_a, shifts_b);
        assert!(a.1.iterations > 3, "{:?}", a.1);
    }
}

#[test]
fn kmeans_handles_duplicates_and_k_equal_n() {
    // Four distinct points, k = 6: seeding must still return 6 seeds.
    let xs: Vec<f32> = [
        0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 5.0, 5.0, 1.0, 1.0, 0.0, 0.0, 9.0, 9.0, 5.0, 5.0,
    ]
    .to_vec();
    let (c, r) = kmeans(&xs, 2, &KMeansParams::new(6), 4, &mut |_| {}).unwrap();
    assert_eq!(c.len(), 6);
    assert_eq!(r.inertia, 0.0);
    let (c, _) = kmeans(&xs, 2, &KMeansParams::new(8), 4, &mut |_| {}).unwrap();
    assert_eq!(c.len(), 8);
}

#[test]
fn one_cluster_is_the_mean() {
    let mut rng = seed::rng(14);
    for dim in [1, 15, 16, 64] {
        let xs = sample_uniform_box(300, &vec![0.0; dim], &vec![1.0; dim], &mut rng);
        let (c, r) = kmeans(&xs, dim, &KMeansParams::new(1), 0, &mut |_| {}).unwrap();
        assert!(r.converged && r.iterations <= 2, "{r:?}");
        for t in 0..dim {
            let mean = xs
                .iter()
                .skip(t)
                .step_by(dim)
                .map(|&v| f64::from(v))
                .sum::<f64>()
                / 300.0;
            assert!((f64::from(c.row(0)[t]) - mean).abs() < 1e-6);
        }
        let (c, _) = kmeans(&xs, dim, &KMeansParams::new(2), 0, &mut |_| {}).unwrap();
        assert_eq!(c.len(), 2);
    }
}

#[test]
fn kmeans_rejects_bad_input() {
    let xs = vec![0.0f32; 20];
    let p = |k| KMeansParams::new(k);
    let none = &mut |_| {};
    let mut nan = xs.clone();
    nan[7] = f32::NAN;
    let mut big = xs.clone();
    big[4] = 1e30;
    let bad_tol = KMeansParams { tol: -1.0, ..p(2) };
    for (samples, dim, params, want) in [
        (&xs, 2, p(0), CvtError::NothingToCluster { k: 0, dim: 2 }),
        (&xs, 0, p(1), CvtError::NothingToCluster { k: 1, dim: 0 }),
        (&xs, 3, p(1), CvtError::SampleShape { len: 20, dim: 3 }),
        (
            &xs,
            2,
            p(11),
            CvtError::TooFewSamples { samples: 10, k: 11 },
        ),
        (&xs, 2, bad_tol, CvtError::InvalidTolerance { tol: -1.0 }),
        (&nan, 2, p(2), CvtError::SampleNotFinite { index: 7 }),
        (&big, 2, p(2), CvtError::SampleTooLarge { row: 2 }),
    ] {
        assert_eq!(kmeans(samples, dim, &params, 0, none).unwrap_err(), want);
    }
    assert!(KMeansParams::default().k == 0 && KMeansParams::default().max_iter == 300);
}

/// The lazy draw has the k-means++ law: P(i) proportional to the squared distance to
/// the nearest seed, pending seeds included.
#[test]
fn lazy_draw_has_the_d2_distribution() {
    let xs: Vec<f32> = vec![0.0, 1.0, 2.0, 4.0, 7.0, 11.0, 12.0, 20.0];
    let norms: Vec<f32> = xs.iter().map(|v| v * v).collect();
    let mut st = Seeding {
        samples: &xs,
        dim: 1,
        norms: &norms,
        closest: vec![f32::INFINITY; 8],
        prefix: vec![0.0; 8],
        pending: vec![0],
    };
    st.refresh();
    // Seeds 5 and 3 are pending: the lagging distances only know seed 0.
    st.pending = vec![5, 3];
    let seeds = [0.0f32, 11.0, 4.0];
    let weight: Vec<f64> = xs
        .iter()
        .map(|&x| {
            seeds
                .iter()
                .map(|&s| f64::from((x - s) * (x - s)))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let total: f64 = weight.iter().sum();
    let mut counts = [0usize; 8];
    let mut rng = seed::rng(12);
    let trials = 200_000;
    for _ in 0..trials {
        let saved = (st.closest.clone(), st.prefix.clone(), st.pending.clone());
        counts[st.draw(&mut rng)] += 1;
        (st.closest, st.prefix, st.pending) = saved;
    }
    for i in 0..8 {
        let p = weight[i] / total;
        let got = counts[i] as f64 / trials as f64;
        let sd = (p * (1.0 - p) / trials as f64).sqrt();
        assert!(
            (got - p).abs() <= 5.0 * sd + 1e-9,
            "sample {i}: {got} vs {p}"
        );
    }
}
