//! Checks DTW and FastDTW against the reference fixture `tests/fixtures/dtw.json` (exact DTW
//! with its warping path, and fastdtw 0.3.4's `fastdtw` with a large radius and radius 1).

mod support;

use elites_common::dtw::{DtwWorkspace, PointMetric, Series};
use serde::Deserialize;
use std::collections::BTreeMap;
use support::Clouds;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: BTreeMap<String, String>,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    #[serde(flatten)]
    clouds: Clouds,
    l1: Expected,
    l2: Expected,
}

#[derive(Deserialize)]
struct Expected {
    dtw: f64,
    path: Vec<(usize, usize)>,
    fastdtw_large_radius: f64,
    fastdtw_radius1: Option<f64>,
}

fn fixture() -> Fixture {
    support::fixture("dtw.json")
}

/// Calls `check(case index, x, y, metric, expected)` for every case and metric of the
/// fixture.
fn for_each_case(mut check: impl FnMut(usize, Series<'_>, Series<'_>, PointMetric, &Expected)) {
    let fixture = fixture();
    for (c, case) in fixture.cases.iter().enumerate() {
        let (x, y) = case.clouds.flat();
        let d = case.clouds.d;
        let (x, y) = (Series::new(&x, d).unwrap(), Series::new(&y, d).unwrap());
        check(c, x, y, PointMetric::L1, &case.l1);
        check(c, x, y, PointMetric::L2, &case.l2);
    }
}

#[test]
fn fixture_is_the_expected_one() {
    let fixture = fixture();
    support::assert_about(&fixture.about, &["D[0][0]=0", "fastdtw_radius1"]);
    assert_eq!(fixture.versions["fastdtw"], "0.3.4 (pure-python build)");
    assert_eq!(fixture.cases.len(), 3);
}

#[test]
fn dtw_equals_reference_exactly() {
    let mut ws = DtwWorkspace::new();
    let mut path = Vec::new();
    for_each_case(|c, x, y, metric, expected| {
        assert_eq!(
            ws.dtw(x, y, metric).unwrap(),
            expected.dtw,
            "case {c} {metric:?}"
        );
        let value = ws.dtw_with_path(x, y, metric, &mut path).unwrap();
        assert_eq!(value, expected.dtw, "case {c} {metric:?}");
        assert_eq!(path, expected.path, "case {c} {metric:?}");
    });
}

#[test]
fn fastdtw_large_radius_equals_dtw() {
    let mut ws = DtwWorkspace::new();
    let mut path = Vec::new();
    for_each_case(|c, x, y, metric, expected| {
        let radius = x.len().max(y.len()) + 2;
        assert_eq!(
            ws.fastdtw(x, y, metric, radius).unwrap(),
            expected.fastdtw_large_radius,
            "case {c} {metric:?}"
        );
        assert_eq!(expected.fastdtw_large_radius, expected.dtw);
        let value = ws
            .fastdtw_with_path(x, y, metric, radius, &mut path)
            .unwrap();
        assert_eq!(value, expected.dtw, "case {c} {metric:?}");
    });
}

#[test]
fn fastdtw_radius1_equals_fastdtw_package() {
    let mut ws = DtwWorkspace::new();
    let mut compared = 0;
    let mut approximate = 0;
    for_each_case(|c, x, y, metric, expected| {
        let Some(reference) = expected.fastdtw_radius1 else {
            return;
        };
        let value = ws.fastdtw(x, y, metric, 1).unwrap();
        assert_eq!(value, reference, "case {c} {metric:?}");
        assert!(value >= expected.dtw);
        compared += 1;
        approximate += usize::from(value > expected.dtw);
    });
    assert_eq!(compared, 6);
    // The fixture has one case where radius 1 misses the optimum (case 1, L2).
    assert!(approximate >= 1);
}

#[derive(Deserialize)]
struct CrossCase {
    d: usize,
    x: Vec<f64>,
    y: Vec<f64>,
    metric: u8,
    radius: usize,
    /// `None` where fastdtw 0.3.4 raised.
    value: Option<f64>,
    path: Option<Vec<(usize, usize)>>,
}

/// Optional wider cross-check: `ELITES_FASTDTW_CROSSCHECK=FILE cargo test -p elites-common
/// --test dtw_reference -- --ignored`, with FILE a JSON list of
/// `{d, x, y, metric, radius, value, path}` written by running the PyPI `fastdtw` 0.3.4
/// `fastdtw(x, y, radius=radius, dist=metric)` on random series (`value`/`path` null where it
/// raised). Compares L1 values with `==`, L2 values to 1e-12 relative (BLAS rounding) and
/// all paths exactly.
#[test]
#[ignore = "needs a file made with the Python fastdtw package"]
fn fastdtw_crosscheck_file() {
    let Ok(file) = std::env::var("ELITES_FASTDTW_CROSSCHECK") else {
        eprintln!("ELITES_FASTDTW_CROSSCHECK not set; nothing to check");
        return;
    };
    let cases: Vec<CrossCase> =
        serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    let mut ws = DtwWorkspace::new();
    let mut path = Vec::new();
    let (mut ok, mut raised, mut l2_rounding) = (0, 0, 0);
    for (c, case) in cases.iter().enumerate() {
        let metric = if case.metric == 1 {
            PointMetric::L1
        } else {
            PointMetric::L2
        };
        let (x, y) = (
            Series::new(&case.x, case.d).unwrap(),
            Series::new(&case.y, case.d).unwrap(),
        );
        let got = ws.fastdtw_with_path(x, y, metric, case.radius, &mut path);
        match (&case.value, &case.path) {
            (Some(value), Some(expected)) if metric == PointMetric::L1 => {
                assert_eq!(got, Ok(*value), "case {c}");
                assert_eq!(&path, expected, "case {c}");
                assert_eq!(
                    ws.fastdtw(x, y, metric, case.radius),
                    Ok(*value),
                    "case {c}"
                );
                ok += 1;
            }
            (Some(value), Some(expected)) => {
                // numpy's `norm(v, 2)` is `sqrt(v.dot(v))` through BLAS, whose kernel (and
                // its use of FMA) depends on the machine: equal up to rounding only.
                let got = got.unwrap();
                assert!(
                    (got - value).abs() <= 1e-12 * value,
                    "case {c}: {got} vs {value}"
                );
                assert_eq!(&path, expected, "case {c}");
                l2_rounding += usize::from(got != *value);
                ok += 1;
            }
            _ => {
                assert!(got.is_err(), "case {c}: fastdtw raised, we gave {got:?}");
                raised += 1;
            }
        }
    }
    eprintln!(
        "{ok} cases equal ({l2_rounding} L2 values differ by rounding), {raised} cases where \
         both fail"
    );
}
