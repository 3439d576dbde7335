//! Checks the Mann–Whitney U test against scipy 1.17.1 `scipy.stats.mannwhitneyu(x, y,
//! alternative='two-sided', method='asymptotic')` (recorded in
//! `tests/fixtures/mannwhitney.json`, a copy of `shared/refdata/public/mannwhitney.json`).
//!
//! Every pair's `U1` (scipy's statistic) and its p-values with and without the
//! continuity correction must match to 1e-12 (absolute). The fixture's `p_exact`
//! (scipy's `method='exact'`) is not implemented here and not checked.

use elites_common::stats::{MannWhitneyOptions, mann_whitney_u};
use serde::Deserialize;

mod support;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: Versions,
    pairs: Vec<Pair>,
}

#[derive(Deserialize)]
struct Versions {
    scipy: String,
}

#[derive(Deserialize)]
struct Pair {
    name: String,
    x: Vec<f64>,
    y: Vec<f64>,
    #[serde(rename = "U1")]
    u1: f64,
    p_asymptotic_cc: f64,
    p_asymptotic_nocc: f64,
    has_ties: bool,
}

fn fixture() -> Fixture {
    let f: Fixture = support::fixture("mannwhitney.json");
    support::assert_about(&f.about, &["mannwhitneyu", "two-sided", "use_continuity"]);
    assert_eq!(f.versions.scipy, "1.17.1");
    f
}

const TOL: f64 = 1e-12;

#[test]
fn every_pair_matches_scipy() {
    let f = fixture();
    assert!(f.pairs.len() >= 5, "{} pairs", f.pairs.len());
    assert!(f.pairs.iter().any(|p| p.has_ties));
    for pair in &f.pairs {
        let cc = mann_whitney_u(&pair.x, &pair.y, MannWhitneyOptions { continuity: true })
            .unwrap_or_else(|e| panic!("{}: {e}", pair.name));
        let nocc = mann_whitney_u(&pair.x, &pair.y, MannWhitneyOptions { continuity: false })
            .unwrap_or_else(|e| panic!("{}: {e}", pair.name));
        assert_eq!(
            (cc.n1, cc.n2),
            (pair.x.len(), pair.y.len()),
            "{}",
            pair.name
        );
        assert!(
            (cc.u1 - pair.u1).abs() < TOL,
            "{}: U1 {} vs {}",
            pair.name,
            cc.u1,
            pair.u1
        );
        assert_eq!(cc.u1, nocc.u1);
        assert!(
            (cc.p - pair.p_asymptotic_cc).abs() < TOL,
            "{}: p (continuity) {:e} vs scipy {:e}",
            pair.name,
            cc.p,
            pair.p_asymptotic_cc
        );
        assert!(
            (nocc.p - pair.p_asymptotic_nocc).abs() < TOL,
            "{}: p (no continuity) {:e} vs scipy {:e}",
            pair.name,
            nocc.p,
            pair.p_asymptotic_nocc
        );
    }
}

#[test]
fn thesis_example_is_present() {
    let f = fixture();
    let pair = f
        .pairs
        .iter()
        .find(|p| p.name == "thesis_example")
        .expect("thesis_example pair");
    assert_eq!(pair.p_asymptotic_cc, 0.5707503880581739);
    let r = mann_whitney_u(&pair.x, &pair.y, MannWhitneyOptions::default()).unwrap();
    assert_eq!((r.u1, r.u), (42.0, 58.0));
    assert!((r.p - 0.5707503880581739).abs() < TOL, "{}", r.p);
}
