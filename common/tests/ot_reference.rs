//! Exact optimal transport against POT 0.9.7.post1's `ot.emd2` (network simplex).
//!
//! The fixture `fixtures/ot_emd.json` (copied from the shared reference data) holds
//! point clouds `x ~ N(0, I_d)`, `y ~ N(0.5·1, I_d)` with uniform weights and the
//! optimal costs for the Euclidean (`W1`) and squared Euclidean (`W2²`) ground costs,
//! and histograms with zero bins and a given cost matrix. The optimal value is unique,
//! so every case must agree within `1e-9` relative error; the plans (not unique) are
//! only checked for their marginals and their cost.

use elites_common::ot::{
    EmdWorkspace, Ground, PlanEntry, emd, emd_point_clouds, emd_point_clouds_with_plan,
    emd_with_plan,
};
use serde::Deserialize;
use support::Clouds;

mod support;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: Versions,
    point_clouds: Vec<PointCloudCase>,
    histograms: Vec<HistogramCase>,
}

#[derive(Deserialize)]
struct Versions {
    pot: String,
}

#[derive(Deserialize)]
struct PointCloudCase {
    #[serde(flatten)]
    clouds: Clouds,
    emd2_euclidean: f64,
    emd2_sqeuclidean: f64,
}

#[derive(Deserialize)]
struct HistogramCase {
    n: usize,
    cost_kind: String,
    a: Vec<f64>,
    b: Vec<f64>,
    #[serde(rename = "M")]
    cost: Vec<Vec<f64>>,
    emd2: f64,
}

const RELATIVE_TOLERANCE: f64 = 1e-9;

fn fixture() -> Fixture {
    let fixture: Fixture = support::fixture("ot_emd.json");
    assert!(fixture.about.contains("ot.emd2"), "{}", fixture.about);
    assert_eq!(fixture.versions.pot, "0.9.7.post1");
    fixture
}

fn assert_close(got: f64, want: f64, what: &str) {
    let err = (got - want).abs() / want.abs().max(f64::MIN_POSITIVE);
    assert!(
        err <= RELATIVE_TOLERANCE,
        "{what}: got {got:e}, POT {want:e}, relative error {err:e}"
    );
}

/// Row and column sums of a plan and its cost.
fn marginals(
    plan: &[PlanEntry],
    n: usize,
    m: usize,
    cost: impl Fn(usize, usize) -> f64,
) -> (Vec<f64>, Vec<f64>, f64) {
    let mut rows = vec![0.0; n];
    let mut cols = vec![0.0; m];
    let mut total = 0.0;
    for e in plan {
        assert!(e.mass > 0.0, "{e:?}");
        rows[e.i] += e.mass;
        cols[e.j] += e.mass;
        total += e.mass * cost(e.i, e.j);
    }
    (rows, cols, total)
}

#[test]
fn point_clouds_match_pot() {
    let fixture = fixture();
    assert_eq!(fixture.point_clouds.len(), 5);
    let mut ws = EmdWorkspace::new();
    for case in &fixture.point_clouds {
        let (x, y) = case.clouds.flat();
        let Clouds { n, m, d, .. } = case.clouds;
        for (ground, want) in [
            (Ground::Euclidean, case.emd2_euclidean),
            (Ground::SquaredEuclidean, case.emd2_sqeuclidean),
        ] {
            let got = emd_point_clouds(&x, &y, d, ground, &mut ws).expect("solve");
            assert_close(got, want, &format!("{n}x{m} d={d} {ground:?}"));
        }
    }
}

#[test]
fn point_cloud_plans_are_couplings() {
    let fixture = fixture();
    let mut ws = EmdWorkspace::new();
    let mut plan = Vec::new();
    for case in fixture.point_clouds.iter().map(|case| &case.clouds) {
        let (x, y) = case.flat();
        let got = emd_point_clouds_with_plan(&x, &y, case.d, Ground::Euclidean, &mut ws, &mut plan)
            .expect("solve");
        assert!(plan.len() < case.n + case.m);
        let dist = |i: usize, j: usize| {
            case.x[i]
                .iter()
                .zip(&case.y[j])
                .map(|(s, t)| (s - t) * (s - t))
                .sum::<f64>()
                .sqrt()
        };
        let (rows, cols, total) = marginals(&plan, case.n, case.m, dist);
        for r in rows {
            assert!((r - 1.0 / case.n as f64).abs() < 1e-15, "row mass {r}");
        }
        for c in cols {
            assert!((c - 1.0 / case.m as f64).abs() < 1e-15, "column mass {c}");
        }
        assert_close(total, got, "plan cost");
    }
}

#[test]
fn histograms_match_pot() {
    let fixture = fixture();
    assert_eq!(fixture.histograms.len(), 3);
    let mut ws = EmdWorkspace::new();
    let mut plan = Vec::new();
    for case in &fixture.histograms {
        assert_eq!(
            (case.a.len(), case.b.len(), case.cost.len()),
            (case.n, case.n, case.n)
        );
        assert!(
            case.a.iter().chain(&case.b).any(|&w| w == 0.0),
            "{}: zero bins expected",
            case.cost_kind
        );
        let cost: Vec<f64> = case.cost.concat();
        let got = emd(&case.a, &case.b, &cost, &mut ws).expect("solve");
        assert_close(got, case.emd2, &case.cost_kind);

        let with_plan = emd_with_plan(&case.a, &case.b, &cost, &mut ws, &mut plan).expect("solve");
        assert_eq!(with_plan, got);
        let (rows, cols, total) = marginals(&plan, case.n, case.n, |i, j| case.cost[i][j]);
        for (r, a) in rows.iter().zip(&case.a) {
            assert!(
                (r - a).abs() < 1e-15,
                "{}: row mass {r} vs {a}",
                case.cost_kind
            );
        }
        for (c, b) in cols.iter().zip(&case.b) {
            assert!(
                (c - b).abs() < 1e-15,
                "{}: column mass {c} vs {b}",
                case.cost_kind
            );
        }
        assert_close(total, got, "plan cost");
    }
}

#[test]
fn histograms_transposed_match_pot() {
    let fixture = fixture();
    let mut ws = EmdWorkspace::new();
    for case in &fixture.histograms {
        let n = case.n;
        let cost_t: Vec<f64> = (0..n * n).map(|k| case.cost[k % n][k / n]).collect();
        let got = emd(&case.b, &case.a, &cost_t, &mut ws).expect("solve");
        assert_close(got, case.emd2, &format!("{} transposed", case.cost_kind));
    }
}
