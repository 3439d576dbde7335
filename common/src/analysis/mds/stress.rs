//! Stress of an embedding and its verbal band (thesis Table A.1, after Kruskal 1964).

use std::fmt;

use nalgebra::DMatrix;

use crate::analysis::AnalysisError;
use crate::analysis::matrix::DistanceMatrix;

/// How well an embedding reproduces a dissimilarity matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stress {
    /// Raw stress `σ = Σ_{i<j} (‖z_i − z_j‖ − d_ij)²` (scikit-learn's `stress_` with
    /// `normalized_stress=False`).
    pub raw: f64,
    /// `σ / Σ_{i<j} d_ij²` (0 when every `d_ij` is 0); the value the thesis reports.
    pub normalized: f64,
    /// Kruskal's Stress-1, `sqrt(normalized)`.
    pub stress1: f64,
}

impl Stress {
    /// The normalised stress and Stress-1 of raw stress `raw` against `d`.
    pub(super) fn from_raw(raw: f64, d: &DistanceMatrix) -> Self {
        let denominator = d.sum_squares();
        let normalized = if denominator > 0.0 {
            raw / denominator
        } else {
            0.0
        };
        Self {
            raw,
            normalized,
            stress1: normalized.sqrt(),
        }
    }
}

/// The stress of `embedding` (one row per point) against the dissimilarities `d`.
pub fn stress(d: &DMatrix<f64>, embedding: &DMatrix<f64>) -> Result<Stress, AnalysisError> {
    let d = DistanceMatrix::from_dmatrix(d)?;
    if embedding.nrows() != d.len() {
        return Err(AnalysisError::EmbeddingShape {
            rows: embedding.nrows(),
            points: d.len(),
        });
    }
    let k = embedding.ncols();
    let mut x = vec![0.0; d.len() * k];
    for i in 0..d.len() {
        for c in 0..k {
            let value = embedding[(i, c)];
            if !value.is_finite() {
                return Err(AnalysisError::BadParameter {
                    name: "embedding",
                    value: format!("{value} at ({i}, {c})"),
                    reason: "coordinates must be finite",
                });
            }
            x[i * k + c] = value;
        }
    }
    Ok(Stress::from_raw(raw_stress(&d, &x, k), &d))
}

/// `Σ_{i<j} (‖x_i − x_j‖ − d_ij)²` of the row-major `n × k` configuration `x`.
pub(super) fn raw_stress(d: &DistanceMatrix, x: &[f64], k: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..d.len() {
        for j in i + 1..d.len() {
            let r = distance(x, k, i, j) - d.get(i, j);
            s += r * r;
        }
    }
    s
}

/// `‖x_i − x_j‖` in the row-major configuration `x` of dimension `k`.
#[inline]
pub(super) fn distance(x: &[f64], k: usize, i: usize, j: usize) -> f64 {
    let (a, b) = (&x[i * k..(i + 1) * k], &x[j * k..(j + 1) * k]);
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt()
}

/// Verbal band of a stress value (thesis Table A.1, after Kruskal 1964: 20% poor,
/// 10% fair, 5% good, 2.5% excellent, 0% perfect).
///
/// Kruskal's table grades Stress-1 ([`Stress::stress1`]); the thesis applies it to the
/// normalised stress ([`Stress::normalized`]). [`StressBand::of`] takes any value, so a
/// caller chooses which to grade.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StressBand {
    /// Exactly 0.
    Perfect,
    /// In (0, 0.025].
    Excellent,
    /// In (0.025, 0.05].
    Good,
    /// In (0.05, 0.10].
    Fair,
    /// Above 0.10 (Kruskal's "poor" is 0.20; everything worse than fair lands here).
    Poor,
}

impl StressBand {
    /// Upper end of the excellent band.
    pub const EXCELLENT: f64 = 0.025;
    /// Upper end of the good band.
    pub const GOOD: f64 = 0.05;
    /// Upper end of the fair band.
    pub const FAIR: f64 = 0.10;

    /// The band of a (non-negative) stress value; NaN is [`StressBand::Poor`].
    pub fn of(value: f64) -> Self {
        if value == 0.0 {
            Self::Perfect
        } else if value <= Self::EXCELLENT {
            Self::Excellent
        } else if value <= Self::GOOD {
            Self::Good
        } else if value <= Self::FAIR {
            Self::Fair
        } else {
            Self::Poor
        }
    }

    /// `"perfect"`, `"excellent"`, `"good"`, `"fair"` or `"poor"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Perfect => "perfect",
            Self::Excellent => "excellent",
            Self::Good => "good",
            Self::Fair => "fair",
            Self::Poor => "poor",
        }
    }
}

impl fmt::Display for StressBand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}
