//! Checks the Sinkhorn distance against POT 0.9.7 `ot.sinkhorn2` (recorded in
//! `tests/fixtures/ot_sinkhorn.json`, a copy of `shared/refdata/public/ot_sinkhorn.json`).
//!
//! The fixture records, for point clouds (uniform weights, Euclidean cost) and
//! histograms (given `a`, `b` with zero bins in `a`, given cost), at reg 0.05, 0.1
//! and 1.0, two POT runs: `converged` (stopThr 1e-13, numItermax 500000), which any
//! convergent Sinkhorn must match to ~1e-8 relative, and `pot_default` (stopThr
//! 1e-9, numItermax 1000), which only a port of POT's loop matches (including the
//! iteration count and the unconverged value at the cap).

use std::collections::BTreeMap;

use elites_common::sinkhorn::{CostMatrix, Sinkhorn, SinkhornConfig, SinkhornOutcome};
use serde::Deserialize;
use support::Clouds;

mod support;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    regs: Vec<f64>,
    runs: BTreeMap<String, Run>,
    point_clouds: Vec<PointCloud>,
    histograms: Vec<Histogram>,
}

#[derive(Deserialize, Clone, Copy)]
struct Run {
    #[serde(rename = "numItermax")]
    num_iter_max: usize,
    #[serde(rename = "stopThr")]
    stop_thr: f64,
}

#[derive(Deserialize)]
struct PointCloud {
    #[serde(flatten)]
    clouds: Clouds,
    results: BTreeMap<String, BTreeMap<String, Record>>,
}

#[derive(Deserialize)]
struct Histogram {
    n: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    #[serde(rename = "M")]
    cost: Vec<Vec<f64>>,
    results: BTreeMap<String, BTreeMap<String, Record>>,
}

#[derive(Deserialize)]
struct Record {
    sinkhorn2: f64,
    niter: usize,
    final_err: f64,
}

fn fixture() -> Fixture {
    let f: Fixture = support::fixture("ot_sinkhorn.json");
    assert!(
        f.about.contains("sinkhorn2"),
        "unexpected fixture: {}",
        f.about
    );
    f
}

/// POT's reg keys are Python's `str(float)`.
fn key(reg: f64) -> String {
    format!("{reg:?}")
}

struct Case {
    name: String,
    a: Vec<f64>,
    b: Vec<f64>,
    cost: CostMatrix,
    results: BTreeMap<String, BTreeMap<String, Record>>,
    has_zero_bins: bool,
}

fn cases(f: Fixture) -> Vec<Case> {
    let mut out = Vec::new();
    for pc in f.point_clouds {
        let (x, y) = pc.clouds.flat();
        let Clouds { n, m, d, .. } = pc.clouds;
        out.push(Case {
            name: format!("point_cloud {n}x{m} d={d}"),
            a: vec![1.0 / n as f64; n],
            b: vec![1.0 / m as f64; m],
            cost: CostMatrix::euclidean(&x, &y, d).expect("cost"),
            results: pc.results,
            has_zero_bins: false,
        });
    }
    for h in f.histograms {
        let has_zero_bins = h.a.iter().chain(&h.b).any(|&w| w == 0.0);
        out.push(Case {
            name: format!("histogram n={}", h.n),
            cost: CostMatrix::new(h.n, h.n, h.cost.concat()).expect("cost"),
            a: h.a,
            b: h.b,
            results: h.results,
            has_zero_bins,
        });
    }
    out
}

fn rel(x: f64, y: f64) -> f64 {
    (x - y).abs() / y.abs().max(1e-300)
}

/// One Sinkhorn run of `case` with `config`.
fn solve(case: &Case, config: SinkhornConfig) -> SinkhornOutcome {
    let mut ws = Sinkhorn::new(config).expect("config");
    ws.transport_cost(&case.a, &case.b, &case.cost)
        .expect("run")
}

/// Asserts that elites's cost is within `tol` relative of POT's.
fn assert_matches_pot(elites: f64, pot: f64, tol: f64, what: &str) {
    assert!(
        rel(elites, pot) < tol,
        "{what}: elites {elites} POT {pot} (rel {:e})",
        rel(elites, pot)
    );
}

#[test]
fn converged_runs_match_pot_within_1e_8_relative() {
    let f = fixture();
    let regs = f.regs.clone();
    let run = f.runs["converged"];
    let config = |reg, overrelaxation| SinkhornConfig {
        reg,
        tol: run.stop_thr,
        max_iter: run.num_iter_max,
        overrelaxation,
    };
    let mut checked = 0;
    for case in cases(f) {
        for &reg in &regs {
            let rec = &case.results["converged"][&key(reg)];
            for overrelaxation in [false, true] {
                let out = solve(&case, config(reg, overrelaxation));
                assert!(out.converged, "{} reg {reg}: {out:?}", case.name);
                let what = format!("{} reg {reg} overrelaxation {overrelaxation}", case.name);
                assert_matches_pot(out.cost, rec.sinkhorn2, 1e-8, &what);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 48);
}

#[test]
fn pot_default_runs_match_pot_loop_on_full_supports() {
    let f = fixture();
    let regs = f.regs.clone();
    let run = f.runs["pot_default"];
    let mut checked = 0;
    let mut capped = 0;
    for case in cases(f) {
        // With zero bins in `a`, POT's first K^T u includes the empty rows (see the
        // module docs); the trajectories then differ slightly.
        if case.has_zero_bins {
            continue;
        }
        for &reg in &regs {
            let rec = &case.results["pot_default"][&key(reg)];
            let config = SinkhornConfig::plain(reg, run.stop_thr, run.num_iter_max);
            let out = solve(&case, config);
            assert_eq!(
                out.iterations,
                rec.niter + 1,
                "{} reg {reg}: {out:?}",
                case.name
            );
            let pot_converged = rec.final_err < run.stop_thr;
            assert_eq!(out.converged, pot_converged, "{} reg {reg}", case.name);
            if !pot_converged {
                capped += 1;
            }
            let what = format!("{} reg {reg}", case.name);
            assert_matches_pot(out.cost, rec.sinkhorn2, 1e-9, &what);
            checked += 1;
        }
    }
    assert_eq!(checked, 15);
    assert!(capped >= 1, "the fixture has a run that hits the cap");
}

#[test]
fn pot_default_runs_with_zero_bins_are_close() {
    let f = fixture();
    let regs = f.regs.clone();
    let run = f.runs["pot_default"];
    for case in cases(f).into_iter().filter(|c| c.has_zero_bins) {
        for &reg in &regs {
            let rec = &case.results["pot_default"][&key(reg)];
            let config = SinkhornConfig::plain(reg, run.stop_thr, run.num_iter_max);
            let out = solve(&case, config);
            assert!(out.converged, "{} reg {reg}", case.name);
            let what = format!("{} reg {reg}", case.name);
            assert_matches_pot(out.cost, rec.sinkhorn2, 1e-7, &what);
        }
    }
}

#[test]
fn f32_histograms_agree_with_f64() {
    let f = fixture();
    for case in cases(f).into_iter().filter(|c| c.has_zero_bins) {
        let config = SinkhornConfig {
            reg: 0.1,
            tol: 1e-12,
            max_iter: 100_000,
            overrelaxation: true,
        };
        let mut ws = Sinkhorn::new(config).expect("config");
        let a32: Vec<f32> = case.a.iter().map(|&x| x as f32).collect();
        let b32: Vec<f32> = case.b.iter().map(|&x| x as f32).collect();
        let x = ws
            .transport_cost(&case.a, &case.b, &case.cost)
            .expect("f64");
        let y = ws.transport_cost(&a32, &b32, &case.cost).expect("f32");
        assert!(y.converged);
        // The f32 rounding of the weights (~6e-8 relative) moves the cost a little.
        assert!(rel(y.cost, x.cost) < 1e-5, "{} vs {}", y.cost, x.cost);
    }
}
