//! Checks the signature transform against iisignature 0.24's `sig(path, depth)` for depths
//! 1 to 4 (fixture `tests/fixtures/signature.json`, copied from the shared reference data).

mod support;

use elites_common::signature::{SignatureWorkspace, signature_len};
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    layout: String,
    versions: BTreeMap<String, String>,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    d: usize,
    length: usize,
    path: Vec<Vec<f64>>,
    sig: BTreeMap<String, Vec<f64>>,
}

/// Relative tolerance suggested by the fixture.
const RELATIVE: f64 = 1e-10;
/// Absolute floor for entries near zero: an entry passes if it is within `RELATIVE` of
/// iisignature's value or within `ABSOLUTE` of it. The fixture's entries are up to about
/// 10 in magnitude; `1e-14` is some 50 ulps of 1.
const ABSOLUTE: f64 = 1e-14;

#[test]
fn matches_iisignature() {
    let fixture: Fixture = support::fixture("signature.json");
    assert!(fixture.about.contains("iisignature.sig"));
    assert!(fixture.layout.contains("first letter most significant"));
    assert_eq!(fixture.versions["iisignature"], "0.24");
    assert_eq!(fixture.cases.len(), 5);
    let (mut worst_relative, mut worst_absolute) = (0.0f64, 0.0f64);
    let mut floored = 0;
    let mut checked = 0;
    for (c, case) in fixture.cases.iter().enumerate() {
        assert_eq!(case.path.len(), case.length);
        let flat: Vec<f64> = case.path.iter().flatten().copied().collect();
        assert_eq!(flat.len(), case.length * case.d);
        for (depth, expected) in &case.sig {
            let depth: usize = depth.parse().unwrap();
            assert_eq!(expected.len(), signature_len(case.d, depth).unwrap());
            let mut ws = SignatureWorkspace::new(case.d, depth).unwrap();
            let got = ws.compute(&flat).unwrap();
            let mut start = 0;
            let mut level_len = 1;
            for level in 1..=depth {
                level_len *= case.d;
                for i in start..start + level_len {
                    let (g, e) = (got[i], expected[i]);
                    let error = (g - e).abs();
                    assert!(
                        error <= RELATIVE * e.abs() || error <= ABSOLUTE,
                        "case {c} (d {}, length {}), depth {depth}, level {level}, entry {i}: \
                         got {g:e}, iisignature {e:e}",
                        case.d,
                        case.length
                    );
                    floored += usize::from(error > RELATIVE * e.abs());
                    worst_relative = worst_relative.max(error / e.abs());
                    worst_absolute = worst_absolute.max(error);
                    checked += 1;
                }
                start += level_len;
            }
            assert_eq!(start, got.len());
        }
    }
    eprintln!(
        "{checked} entries; worst relative error {worst_relative:e}, worst absolute error \
         {worst_absolute:e}; {floored} passed only by the absolute floor"
    );
}
