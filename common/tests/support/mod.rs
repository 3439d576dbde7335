//! Shared by the reference tests (each file of `tests/` is its own crate and uses what
//! it needs of this module): loading a fixture and the point-cloud pairs of its cases.

#![allow(dead_code)]

use serde::Deserialize;
use serde::de::DeserializeOwned;

/// The fixture `tests/fixtures/{name}`, parsed.
pub fn fixture<T: DeserializeOwned>(name: &str) -> T {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {path}: {e}"))
}

/// Asserts that a fixture's `about` text mentions each of `needles`.
pub fn assert_about(about: &str, needles: &[&str]) {
    for needle in needles {
        assert!(about.contains(needle), "{needle:?} not in {about:?}");
    }
}

/// Two point clouds of a fixture case: `n` points `x` and `m` points `y`, each of
/// dimension `d`.
#[derive(Deserialize)]
pub struct Clouds {
    pub n: usize,
    pub m: usize,
    pub d: usize,
    pub x: Vec<Vec<f64>>,
    pub y: Vec<Vec<f64>>,
}

impl Clouds {
    /// `x` and `y`, each flattened point after point, once their sizes are checked.
    pub fn flat(&self) -> (Vec<f64>, Vec<f64>) {
        assert_eq!((self.x.len(), self.y.len()), (self.n, self.m));
        let (x, y) = (self.x.concat(), self.y.concat());
        assert_eq!((x.len(), y.len()), (self.n * self.d, self.m * self.d));
        (x, y)
    }
}
