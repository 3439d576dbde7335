//! Unit tests of exact optimal transport.

use super::*;
use proptest::collection::{SizeRange, vec};
use proptest::prelude::*;

fn weights(len: impl Into<SizeRange>) -> impl Strategy<Value = Vec<f64>> {
    vec(prop_oneof![1 => Just(0.0), 4 => 0.01f64..1.0], len)
        .prop_filter("positive mass", |w| w.iter().sum::<f64>() > 0.0)
}

/// Histograms of up to `max` bins (some zero) with equal masses, and a cost matrix.
fn problem(max: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Vec<f64>)> {
    (1..=max, 1..=max)
        .prop_flat_map(|(n, m)| (weights(n), weights(m), vec(0.0f64..10.0, n * m)))
        .prop_map(|(a, mut b, c)| {
            let ratio = a.iter().sum::<f64>() / b.iter().sum::<f64>();
            for w in &mut b {
                *w *= ratio;
            }
            (a, b, c)
        })
}

fn points(max: usize, dim: usize) -> impl Strategy<Value = Vec<f64>> {
    (1..=max).prop_flat_map(move |n| vec(-3.0f64..3.0, n * dim))
}

fn transpose(c: &[f64], n: usize, m: usize) -> Vec<f64> {
    (0..n * m).map(|k| c[(k % n) * m + k / n]).collect()
}

fn close(x: f64, y: f64, tol: f64) -> bool {
    (x - y).abs() <= tol * (1.0 + x.abs().max(y.abs()))
}

/// Minimum cost over all vertices of the transportation polytope: every set of
/// `n + m - 1` cells that forms a spanning tree has one basic solution, found by
/// peeling leaves; the feasible ones (non-negative flows) include an optimum.
fn brute_force(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    let (n, m) = (a.len(), b.len());
    let cells = n * m;
    assert!(cells <= 16);
    let mut best = f64::INFINITY;
    for mask in 0u32..(1 << cells) {
        if mask.count_ones() as usize != n + m - 1 {
            continue;
        }
        let (mut ra, mut rb) = (a.to_vec(), b.to_vec());
        let mut active: Vec<usize> = (0..cells).filter(|k| mask >> k & 1 == 1).collect();
        let mut total = 0.0;
        let mut feasible = true;
        while !active.is_empty() {
            let row_deg = |i: usize, act: &[usize]| act.iter().filter(|&&k| k / m == i).count();
            let col_deg = |j: usize, act: &[usize]| act.iter().filter(|&&k| k % m == j).count();
            let leaf = active
                .iter()
                .position(|&k| row_deg(k / m, &active) == 1 || col_deg(k % m, &active) == 1);
            let Some(pos) = leaf else {
                feasible = false; // a cycle: not a tree
                break;
            };
            let k = active.swap_remove(pos);
            let (i, j) = (k / m, k % m);
            // The leaf's remaining weight goes through its only cell.
            let x = if col_deg(j, &active) > 0 {
                ra[i]
            } else if row_deg(i, &active) > 0 {
                rb[j]
            } else {
                ra[i].min(rb[j])
            };
            if x < -1e-12 {
                feasible = false;
                break;
            }
            ra[i] -= x;
            rb[j] -= x;
            total += x * c[k];
        }
        if feasible && ra.iter().chain(&rb).all(|r| r.abs() < 1e-9) {
            best = best.min(total);
        }
    }
    best
}

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn symmetric_under_transposition((a, b, c) in problem(12)) {
        let mut ws = EmdWorkspace::new();
        let ab = emd(&a, &b, &c, &mut ws).unwrap();
        let ba = emd(&b, &a, &transpose(&c, a.len(), b.len()), &mut ws).unwrap();
        prop_assert!(close(ab, ba, 1e-12), "{ab} vs {ba}");
    }

    #[test]
    fn zero_on_identical_histograms(a in weights(1..15), seed in vec(0.0f64..5.0, 225)) {
        let n = a.len();
        let c: Vec<f64> = (0..n * n).map(|k| if k / n == k % n { 0.0 } else { seed[k] }).collect();
        let mut ws = EmdWorkspace::new();
        let v = emd(&a, &a, &c, &mut ws).unwrap();
        prop_assert!(v.abs() <= 1e-13, "{v}");
    }

    #[test]
    fn matches_vertex_enumeration((a, b, c) in problem(3)) {
        let mut ws = EmdWorkspace::new();
        let v = emd(&a, &b, &c, &mut ws).unwrap();
        let want = brute_force(&a, &b, &c);
        prop_assert!(want.is_finite());
        prop_assert!(close(v, want, 1e-10), "{v} vs brute force {want}");
    }

    #[test]
    fn plan_is_an_optimal_coupling((a, b, c) in problem(15)) {
        let (n, m) = (a.len(), b.len());
        let mut ws = EmdWorkspace::new();
        let mut plan = Vec::new();
        let v = emd_with_plan(&a, &b, &c, &mut ws, &mut plan).unwrap();
        prop_assert!(plan.len() < n + m);
        let (mut rows, mut cols, mut total) = (std::vec![0.0; n], std::vec![0.0; m], 0.0);
        for e in &plan {
            prop_assert!(e.mass > 0.0 && a[e.i] > 0.0 && b[e.j] > 0.0, "{e:?}");
            rows[e.i] += e.mass;
            cols[e.j] += e.mass;
            total += e.mass * c[e.i * m + e.j];
        }
        let mass = a.iter().sum::<f64>();
        for (r, w) in rows.iter().zip(&a).chain(cols.iter().zip(&b)) {
            prop_assert!((r - w).abs() <= 1e-12 * mass, "marginal {r} vs {w}");
        }
        prop_assert!(close(total, v, 1e-12), "plan cost {total} vs {v}");
    }

    #[test]
    fn zero_bins_change_nothing((a, b, c) in problem(8), extra in 0usize..4) {
        let (n, m) = (a.len(), b.len());
        let mut ws = EmdWorkspace::new();
        let v = emd(&a, &b, &c, &mut ws).unwrap();
        // Append `extra` zero rows with arbitrary costs.
        let mut a2 = a.clone();
        a2.extend(std::iter::repeat_n(0.0, extra));
        let mut c2 = c.clone();
        c2.extend((0..extra * m).map(|k| k as f64));
        prop_assert_eq!(emd(&a2, &b, &c2, &mut ws).unwrap().to_bits(), v.to_bits());
        prop_assert_eq!(n + extra, a2.len());
    }

    #[test]
    fn one_dimensional_clouds_match_sorted_matching(xy in (1usize..40).prop_flat_map(|n| (vec(-5.0f64..5.0, n), vec(-5.0f64..5.0, n)))) {
        let (x, y) = xy;
        let (xs, ys) = (sorted(&x), sorted(&y));
        let n = x.len() as f64;
        let w1: f64 = xs.iter().zip(&ys).map(|(s, t)| (s - t).abs()).sum::<f64>() / n;
        let w2: f64 = xs.iter().zip(&ys).map(|(s, t)| (s - t) * (s - t)).sum::<f64>() / n;
        let mut ws = EmdWorkspace::new();
        let e1 = emd_point_clouds(&x, &y, 1, Ground::Euclidean, &mut ws).unwrap();
        let e2 = emd_point_clouds(&x, &y, 1, Ground::SquaredEuclidean, &mut ws).unwrap();
        prop_assert!(close(e1, w1, 1e-12), "W1 {e1} vs {w1}");
        prop_assert!(close(e2, w2, 1e-12), "W2² {e2} vs {w2}");
    }

    #[test]
    fn w1_point_clouds_behave_like_a_metric(
        dim in 1usize..4,
        seeds in (points(8, 3), points(8, 3), points(8, 3)),
    ) {
        // Truncate each cloud to whole points of dimension `dim`.
        let cut = |p: &Vec<f64>| p[..p.len() / 3 * 3].chunks(3).flat_map(|q| q[..dim].to_vec()).collect::<Vec<f64>>();
        let (x, y, z) = (cut(&seeds.0), cut(&seeds.1), cut(&seeds.2));
        let mut ws = EmdWorkspace::new();
        let mut w1 = |p: &[f64], q: &[f64]| emd_point_clouds(p, q, dim, Ground::Euclidean, &mut ws).unwrap();
        let (xy, yz, xz, yx, xx) = (w1(&x, &y), w1(&y, &z), w1(&x, &z), w1(&y, &x), w1(&x, &x));
        prop_assert!(xx.abs() <= 1e-13, "W1(x, x) = {xx}");
        prop_assert!(close(xy, yx, 1e-12), "{xy} vs {yx}");
        prop_assert!(xz <= xy + yz + 1e-12, "{xz} > {xy} + {yz}");
        // Jensen: ‖mean x - mean y‖ <= W1 <= W2.
        let mean = |p: &[f64]| {
            let k = (p.len() / dim) as f64;
            (0..dim).map(|d| p.iter().skip(d).step_by(dim).sum::<f64>() / k).collect::<Vec<f64>>()
        };
        let gap = mean(&x).iter().zip(mean(&y)).map(|(s, t)| (s - t) * (s - t)).sum::<f64>().sqrt();
        let w2 = emd_point_clouds(&x, &y, dim, Ground::SquaredEuclidean, &mut ws).unwrap().sqrt();
        prop_assert!(gap <= xy + 1e-12 && xy <= w2 + 1e-12, "{gap} <= {xy} <= {w2}");
    }
}

#[test]
fn two_by_two_closed_form() {
    // P = [[t, a0 - t], [b0 - t, 1 - a0 - b0 + t]]: cost linear in t, optimal at an end.
    let (a, b) = ([0.3, 0.7], [0.6, 0.4]);
    let c = [1.0, 4.0, 2.0, 0.5];
    let cost =
        |t: f64| t * c[0] + (a[0] - t) * c[1] + (b[0] - t) * c[2] + (1.0 - a[0] - b[0] + t) * c[3];
    let want = cost(0.0).min(cost(0.3));
    let mut ws = EmdWorkspace::new();
    assert!(close(emd(&a, &b, &c, &mut ws).unwrap(), want, 1e-15));
}

#[test]
fn degenerate_uniform_problems_reuse_the_workspace() {
    // Uniform weights and integer costs: many ties and degenerate pivots.
    let n = 40;
    let a = std::vec![1.0; n];
    let c: Vec<f64> = (0..n * n).map(|k| ((k * 7919) % 5) as f64).collect();
    let mut ws = EmdWorkspace::new();
    let first = emd(&a, &a, &c, &mut ws).unwrap();
    let ct = transpose(&c, n, n);
    assert!(close(emd(&a, &a, &ct, &mut ws).unwrap(), first, 1e-14));
    let small = emd(&[1.0], &[0.5, 0.5], &[1.0, 3.0], &mut ws).unwrap();
    assert_eq!(small, 2.0);
    assert_eq!(emd(&a, &a, &c, &mut ws).unwrap(), first);
    // Costs 0..5 with a zero in every row (k * 7919 % 5 cycles), uniform mass 1:
    // the value is an integer-valued assignment cost.
    assert_eq!(first, first.round());
}

#[test]
fn invalid_inputs_are_rejected() {
    let mut ws = EmdWorkspace::new();
    let c = [0.0; 4];
    assert_eq!(
        emd(&[], &[1.0], &[], &mut ws),
        Err(OtError::Empty { which: "a" })
    );
    assert_eq!(
        emd(&[0.5, 0.5], &[0.5, 0.5], &[0.0; 3], &mut ws),
        Err(OtError::CostShape {
            rows: 2,
            cols: 2,
            got: 3
        })
    );
    assert!(matches!(
        emd(&[0.5, -0.5], &[0.5, 0.5], &c, &mut ws),
        Err(OtError::InvalidWeight {
            which: "a",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        emd(&[0.5, 0.5], &[f64::NAN, 0.5], &c, &mut ws),
        Err(OtError::InvalidWeight {
            which: "b",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        emd(
            &[0.5, 0.5],
            &[0.5, 0.5],
            &[0.0, 1.0, f64::INFINITY, 0.0],
            &mut ws
        ),
        Err(OtError::InvalidCost { index: 2, .. })
    ));
    assert!(matches!(
        emd(&[0.5, 0.5], &[0.5, 0.5], &[0.0, -1.0, 0.0, 0.0], &mut ws),
        Err(OtError::InvalidCost { index: 1, .. })
    ));
    assert_eq!(
        emd(&[0.0, 0.0], &[0.5, 0.5], &c, &mut ws),
        Err(OtError::ZeroMass { which: "a" })
    );
    assert!(matches!(
        emd(&[0.5, 0.5], &[0.5, 0.5 + 1e-8], &c, &mut ws),
        Err(OtError::MassMismatch { .. })
    ));
    // Within the tolerance nothing is renormalised: the problem is solved as given.
    assert!(
        emd(
            &[0.5, 0.5],
            &[0.5, 0.5 + 1e-10],
            &[0.0, 1.0, 1.0, 0.0],
            &mut ws
        )
        .is_ok()
    );
    assert_eq!(
        emd_point_clouds(&[0.0], &[1.0], 0, Ground::Euclidean, &mut ws),
        Err(OtError::ZeroDimension)
    );
    assert_eq!(
        emd_point_clouds(&[0.0, 1.0, 2.0], &[1.0, 2.0], 2, Ground::Euclidean, &mut ws),
        Err(OtError::PointShape {
            which: "x",
            len: 3,
            dim: 2
        })
    );
    assert!(matches!(
        emd_point_clouds(&[0.0, 1.0], &[1.0, f64::NAN], 2, Ground::Euclidean, &mut ws),
        Err(OtError::InvalidPoint {
            which: "y",
            index: 1,
            ..
        })
    ));
    assert_eq!(
        emd_point_clouds(&[], &[1.0], 1, Ground::Euclidean, &mut ws),
        Err(OtError::Empty { which: "x" })
    );
}

#[test]
fn iteration_limit_is_reported() {
    let n = 30;
    let a = std::vec![1.0; n];
    let c: Vec<f64> = (0..n * n).map(|k| ((k * 31) % 17) as f64).collect();
    let mut ws = EmdWorkspace::new();
    ws.set_max_iterations(Some(1));
    assert_eq!(
        emd(&a, &a, &c, &mut ws),
        Err(OtError::IterationLimit { iterations: 1 })
    );
    ws.set_max_iterations(None);
    assert!(emd(&a, &a, &c, &mut ws).is_ok());
    assert!(ws.last_iterations() > 1);
}
