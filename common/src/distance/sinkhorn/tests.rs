//! Unit tests of the Sinkhorn distance and its nearest-centroid search.

use super::*;
use proptest::prelude::*;

fn tight(reg: f64) -> SinkhornConfig {
    SinkhornConfig {
        reg,
        tol: 1e-12,
        max_iter: 200_000,
        overrelaxation: true,
    }
}

/// `n` points in `[-1, 1]^2`, their distance matrix and two histograms (some
/// zero bins) from proptest-drawn numbers.
fn problem() -> impl Strategy<Value = (CostMatrix, Vec<f64>, Vec<f64>)> {
    (2usize..7).prop_flat_map(|n| {
        (
            proptest::collection::vec(-1.0f64..1.0, 2 * n),
            proptest::collection::vec(0.0f64..1.0, n),
            proptest::collection::vec(0.0f64..1.0, n),
        )
            .prop_filter_map("positive mass", |(x, a, b)| {
                let zero = |w: Vec<f64>| -> Vec<f64> {
                    w.into_iter()
                        .map(|x| if x < 0.2 { 0.0 } else { x })
                        .collect()
                };
                let (a, b) = (zero(a), zero(b));
                if a.iter().sum::<f64>() <= 0.0 || b.iter().sum::<f64>() <= 0.0 {
                    return None;
                }
                Some((CostMatrix::euclidean(&x, &x, 2).ok()?, a, b))
            })
    })
}

fn unit(h: &[f64]) -> Vec<f64> {
    let s: f64 = h.iter().sum();
    h.iter().map(|x| x / s).collect()
}

/// Plain log-domain Sinkhorn (POT's loop, checked every iteration), as a reference.
fn log_reference(a: &[f64], b: &[f64], c: &CostMatrix, reg: f64) -> f64 {
    let (a, b) = (unit(a), unit(b));
    let (n, m) = (a.len(), b.len());
    let mut f = vec![0.0; n];
    let mut g = vec![0.0; m];
    let cij = |i: usize, j: usize| c.as_slice()[i * m + j];
    for _ in 0..200_000 {
        for j in 0..m {
            if b[j] > 0.0 {
                let l = log_sum_exp(
                    (0..n)
                        .filter(|&i| a[i] > 0.0)
                        .map(|i| (f[i] - cij(i, j)) / reg),
                );
                g[j] = reg * (b[j].ln() - l);
            }
        }
        for i in 0..n {
            if a[i] > 0.0 {
                let l = log_sum_exp(
                    (0..m)
                        .filter(|&j| b[j] > 0.0)
                        .map(|j| (g[j] - cij(i, j)) / reg),
                );
                f[i] = reg * (a[i].ln() - l);
            }
        }
        let p = |i: usize, j: usize| {
            if a[i] > 0.0 && b[j] > 0.0 {
                ((f[i] + g[j] - cij(i, j)) / reg).exp()
            } else {
                0.0
            }
        };
        let err: f64 = (0..m)
            .map(|j| ((0..n).map(|i| p(i, j)).sum::<f64>() - b[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        if err < 1e-13 {
            return (0..n)
                .flat_map(|i| (0..m).map(move |j| (i, j)))
                .map(|(i, j)| p(i, j) * cij(i, j))
                .sum();
        }
    }
    f64::NAN
}

#[test]
fn config_is_validated() {
    let ok = SinkhornConfig::default();
    assert_eq!(ok.validate(), Ok(()));
    for (reg, tol, max_iter) in [
        (0.0, 1e-9, 10),
        (-1.0, 1e-9, 10),
        (f64::NAN, 1e-9, 10),
        (f64::INFINITY, 1e-9, 10),
        (0.1, 0.0, 10),
        (0.1, f64::NAN, 10),
        (0.1, 1e-9, 0),
    ] {
        let c = SinkhornConfig {
            reg,
            tol,
            max_iter,
            overrelaxation: true,
        };
        assert!(c.validate().is_err(), "{c:?}");
        assert!(Sinkhorn::new(c).is_err());
    }
}

#[test]
fn inputs_are_validated() {
    let cost = CostMatrix::new(2, 2, vec![0.0, 1.0, 1.0, 0.0]).unwrap();
    let mut ws = Sinkhorn::new(SinkhornConfig::default()).unwrap();
    assert!(matches!(
        ws.transport_cost(&[1.0, 0.0, 0.0], &[0.5, 0.5], &cost),
        Err(SinkhornError::HistogramLength { .. })
    ));
    assert!(matches!(
        ws.transport_cost(&[1.0, -0.1], &[0.5, 0.5], &cost),
        Err(SinkhornError::InvalidWeight { .. })
    ));
    assert!(matches!(
        ws.transport_cost(&[0.0, 0.0], &[0.5, 0.5], &cost),
        Err(SinkhornError::ZeroMass { .. })
    ));
    assert!(CostMatrix::new(2, 2, vec![0.0; 3]).is_err());
    assert!(CostMatrix::new(1, 1, vec![f64::NAN]).is_err());
    assert!(CostMatrix::new(0, 1, vec![]).is_err());
    let rect = CostMatrix::new(1, 2, vec![0.0, 1.0]).unwrap();
    assert!(matches!(
        nearest(&[1.0], &[vec![1.0]], &rect, &mut ws),
        Err(SinkhornError::NotSquare { .. })
    ));
    let empty: [Vec<f64>; 0] = [];
    assert!(matches!(
        nearest(&[1.0, 0.0], &empty, &cost, &mut ws),
        Err(SinkhornError::NoCentroids)
    ));
}

#[test]
fn tiny_reg_is_stable_and_matches_log_domain() {
    // range(C) / reg = 2.8 / 0.004 = 700: plain exp(-C / reg) underflows.
    let x = [-1.0, -1.0, 1.0, 1.0, 0.3, -0.2, -0.5, 0.9, 0.1, 0.1];
    let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
    let a = [0.1, 0.2, 0.3, 0.0, 0.4];
    let b = [0.3, 0.0, 0.2, 0.25, 0.25];
    for reg in [0.004, 0.02, 0.05] {
        let mut ws = Sinkhorn::new(tight(reg)).unwrap();
        let out = ws.transport_cost(&a, &b, &cost).unwrap();
        assert!(out.converged && out.cost.is_finite(), "{reg}: {out:?}");
        let r = log_reference(&a, &b, &cost, reg);
        assert!(
            (out.cost - r).abs() < 1e-9 * r,
            "{reg}: {} vs {r}",
            out.cost
        );
    }
}

#[test]
fn zero_bins_are_exact() {
    let x = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
    let mut ws = Sinkhorn::new(tight(0.1)).unwrap();
    let small = ws.transport_cost(&[0.5, 0.5], &[0.2, 0.8], &{
        CostMatrix::new(2, 2, vec![0.0, 1.0, 1.0, 0.0]).unwrap()
    });
    let padded = ws.transport_cost(&[0.5, 0.5, 0.0], &[0.2, 0.8, 0.0], &cost);
    assert_eq!(small.unwrap(), padded.unwrap());
    let plan = ws.last_plan();
    assert!(plan[2] == 0.0 && plan[5] == 0.0 && plan[6..].iter().all(|&p| p == 0.0));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn symmetric_under_transpose((cost, a, b) in problem(), reg in 0.05f64..1.0) {
        let mut ws = Sinkhorn::new(tight(reg)).unwrap();
        let x = ws.transport_cost(&a, &b, &cost).unwrap();
        let y = ws.transport_cost(&b, &a, &cost.transpose()).unwrap();
        prop_assert!(x.converged && y.converged);
        prop_assert!((x.cost - y.cost).abs() <= 1e-9 * (1.0 + x.cost), "{x:?} {y:?}");
    }

    #[test]
    fn at_least_the_lower_bound((cost, a, b) in problem(), reg in 0.05f64..1.0) {
        let mut ws = Sinkhorn::new(tight(reg)).unwrap();
        let out = ws.transport_cost(&a, &b, &cost).unwrap();
        let lb = cost.lower_bound(&unit(&a), &unit(&b), 0.0);
        prop_assert!(out.cost >= lb, "{} < {lb}", out.cost);
    }

    #[test]
    fn cost_grows_with_reg((cost, a, b) in problem()) {
        // Including identical inputs, whose cost is positive for reg > 0 and falls
        // towards 0 with reg.
        let mut last = f64::NEG_INFINITY;
        for reg in [0.05, 0.1, 0.2, 0.5, 1.0] {
            let mut ws = Sinkhorn::new(tight(reg)).unwrap();
            let out = ws.transport_cost(&a, &b, &cost).unwrap();
            prop_assert!(out.cost >= last - 1e-9, "reg {reg}: {} < {last}", out.cost);
            last = out.cost;
            let same = ws.transport_cost(&a, &a, &cost).unwrap().cost;
            prop_assert!(same >= 0.0);
        }
    }

    #[test]
    fn marginals_match((cost, a, b) in problem(), reg in 0.05f64..1.0) {
        let cfg = SinkhornConfig { reg, tol: 1e-9, max_iter: 100_000, overrelaxation: true };
        let mut ws = Sinkhorn::new(cfg).unwrap();
        let out = ws.transport_cost(&a, &b, &cost).unwrap();
        prop_assert!(out.converged);
        let n = a.len();
        let (pa, pb) = (unit(&a), unit(&b));
        let plan = ws.last_plan();
        let mut col_err = 0.0;
        for i in 0..n {
            let r: f64 = plan[i * n..(i + 1) * n].iter().sum();
            prop_assert!((r - pa[i]).abs() < 1e-12, "row {i}: {r} vs {}", pa[i]);
        }
        for j in 0..n {
            let c: f64 = (0..n).map(|i| plan[i * n + j]).sum();
            col_err += (c - pb[j]).powi(2);
        }
        prop_assert!(col_err.sqrt() < cfg.tol);
        prop_assert!((col_err.sqrt() - out.marginal_error).abs() < 1e-12);
    }

    #[test]
    fn nearest_is_brute_force_argmin(
        seed in 0u64..1_000_000,
        n in 3usize..12,
        count in 1usize..25,
        reg in prop_oneof![Just(0.05), Just(0.2), Just(1.0)],
    ) {
        let (cost, centroids, query) = nearest_case(seed, n, count);
        let cfg = SinkhornConfig { reg, tol: 1e-9, max_iter: 5000, overrelaxation: true };
        let mut ws = Sinkhorn::new(cfg).unwrap();
        let all = all_costs(&query, &centroids, &cost, &mut ws).unwrap();
        let (mut bi, mut bc) = (0, f64::INFINITY);
        for (k, &c) in all.iter().enumerate() {
            if c < bc {
                (bi, bc) = (k, c);
            }
        }
        let got = nearest_with_stats(&query, &centroids, &cost, &mut ws).unwrap();
        prop_assert_eq!((got.index, got.cost), (bi, bc));
        prop_assert!(got.evaluations <= count);
        let batch = nearest_batch(&[query.clone(), query], &centroids, &cost, &cfg).unwrap();
        prop_assert_eq!(batch[0], got);
        prop_assert_eq!(batch[1], got);
    }
}

#[test]
fn batched_costs_match_single_runs() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let n = 70;
    let x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
    let mut h = |zeros: bool| -> Vec<f64> {
        (0..n)
            .map(|_| {
                if zeros && rng.random_bool(0.5) {
                    0.0
                } else {
                    rng.random_range(0.0..1.0)
                }
            })
            .collect()
    };
    let centroids: Vec<Vec<f64>> = (0..45).map(|i| h(i % 3 == 0)).collect();
    let query = h(true);
    // 0.008 puts the kernel's exponents out of the batch's range: the stabilised
    // single solver takes over.
    for (reg, overrelaxation) in [(0.05, true), (0.05, false), (1.0, true), (0.008, true)] {
        let cfg = SinkhornConfig {
            reg,
            tol: 1e-10,
            max_iter: 20_000,
            overrelaxation,
        };
        let widest = (0..n)
            .filter(|&i| query[i] > 0.0)
            .map(|i| {
                let row = &cost.as_slice()[i * n..(i + 1) * n];
                let hi = row.iter().fold(f64::NEG_INFINITY, |m, &c| m.max(c));
                let lo = row.iter().fold(f64::INFINITY, |m, &c| m.min(c));
                hi - lo
            })
            .fold(0.0, f64::max);
        assert_eq!(
            widest / reg > SAFE_EXPONENT,
            reg < 0.01,
            "reg {reg}: {widest}"
        );
        let mut ws = Sinkhorn::new(cfg).unwrap();
        let batched = all_costs(&query, &centroids, &cost, &mut ws).unwrap();
        for (c, &b) in centroids.iter().zip(&batched) {
            let single = ws.transport_cost(&query, c, &cost).unwrap();
            assert!(
                single.converged,
                "reg {reg} overrelaxation {overrelaxation}: {single:?}"
            );
            let rel = (b - single.cost).abs() / single.cost;
            assert!(
                rel < 1e-7,
                "reg {reg}: batch {b} single {} ({rel:e})",
                single.cost
            );
        }
    }
}

#[test]
fn batch_is_independent_of_thread_count() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let n = 30;
    let x: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let cost = CostMatrix::euclidean(&x, &x, 3).unwrap();
    let mut h = || -> Vec<f64> { (0..n).map(|_| rng.random_range(0.0..1.0)).collect() };
    let centroids: Vec<Vec<f64>> = (0..40).map(|_| h()).collect();
    let queries: Vec<Vec<f64>> = (0..9).map(|_| h()).collect();
    let cfg = SinkhornConfig::default();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| nearest_batch(&queries, &centroids, &cost, &cfg).unwrap())
    };
    assert_eq!(run(1), run(3));
}

/// A nearest-centroid problem of `n` random bins in the plane: `count` centroids (some
/// sparse; centroid 2 a copy of centroid 0 when there are more than 2) and a sparse query.
fn nearest_case(seed: u64, n: usize, count: usize) -> (CostMatrix, Vec<Vec<f32>>, Vec<f32>) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
    let hist = |rng: &mut rand_chacha::ChaCha8Rng, sparse: bool| -> Vec<f32> {
        let mut h: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
        if sparse {
            h.iter_mut()
                .filter(|_| rng.random_bool(0.6))
                .for_each(|w| *w = 0.0);
        }
        h[rng.random_range(0..n)] += 0.1;
        h
    };
    let mut centroids: Vec<Vec<f32>> = (0..count)
        .map(|_| {
            let sparse = rng.random_bool(0.3);
            hist(&mut rng, sparse)
        })
        .collect();
    if count > 2 {
        centroids[2] = centroids[0].clone(); // an exact tie
    }
    let query = hist(&mut rng, true);
    (cost, centroids, query)
}

/// A search whose best-bound run stops at `max_iter` below its own lower bound still
/// names that centroid (it once named none: index `usize::MAX`, cost infinite).
#[test]
fn a_best_bound_run_below_its_bound_is_still_the_answer() {
    let (cost, centroids, query) = nearest_case(140176, 5, 18);
    let cfg = SinkhornConfig {
        reg: 0.05,
        tol: 1e-9,
        max_iter: 5000,
        overrelaxation: true,
    };
    let mut ws = Sinkhorn::new(cfg).unwrap();
    let all = all_costs(&query, &centroids, &cost, &mut ws).unwrap();
    let got = nearest_with_stats(&query, &centroids, &cost, &mut ws).unwrap();
    assert!(!got.all_converged);
    assert_eq!((got.index, got.cost), (7, all[7]));
}
