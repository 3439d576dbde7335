//! A checked dissimilarity matrix: square, finite, non-negative, zero diagonal, symmetric.

use nalgebra::DMatrix;

use crate::analysis::AnalysisError;

/// Relative symmetry tolerance: `d[i][j]` and `d[j][i]` may differ by at most
/// `SYMMETRY_TOLERANCE * max(1, |d[i][j]|, |d[j][i]|)` (scikit-learn's `check_symmetric`
/// allows an absolute `1e-10`). Within it the two are averaged.
pub const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// A dissimilarity matrix that passed [`Dissimilarities::new`], row-major.
pub(super) struct Dissimilarities {
    /// Number of points.
    pub n: usize,
    /// `n * n` entries, row-major, exactly symmetric.
    pub d: Vec<f64>,
}

impl Dissimilarities {
    /// Checks `d` and symmetrises it (`(d[i][j] + d[j][i]) / 2`, exact for equal entries).
    pub fn new(d: &DMatrix<f64>) -> Result<Self, AnalysisError> {
        let (rows, cols) = d.shape();
        if rows != cols {
            return Err(AnalysisError::NotSquare { rows, cols });
        }
        let n = rows;
        if n == 0 {
            return Err(AnalysisError::TooFewPoints {
                what: "the dissimilarity matrix",
                got: 0,
                min: 1,
            });
        }
        for i in 0..n {
            for j in 0..n {
                let value = d[(i, j)];
                if !value.is_finite() {
                    return Err(AnalysisError::NonFiniteEntry { i, j, value });
                }
                if value < 0.0 {
                    return Err(AnalysisError::NegativeEntry { i, j, value });
                }
            }
        }
        for i in 0..n {
            let value = d[(i, i)];
            if value != 0.0 {
                return Err(AnalysisError::NonZeroDiagonal { i, value });
            }
        }
        let mut out = vec![0.0; n * n];
        for i in 0..n {
            for j in i + 1..n {
                let (upper, lower) = (d[(i, j)], d[(j, i)]);
                let scale = upper.max(lower).max(1.0);
                if (upper - lower).abs() > SYMMETRY_TOLERANCE * scale {
                    return Err(AnalysisError::NotSymmetric { i, j, upper, lower });
                }
                let mean = if upper == lower {
                    upper
                } else {
                    0.5 * (upper + lower)
                };
                out[i * n + j] = mean;
                out[j * n + i] = mean;
            }
        }
        Ok(Self { n, d: out })
    }

    /// `d[i][j]`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.d[i * self.n + j]
    }

    /// `Σ_{i<j} d_ij²`, the denominator of the normalised stress.
    pub fn sum_squares(&self) -> f64 {
        let mut s = 0.0;
        for i in 0..self.n {
            for j in i + 1..self.n {
                s += self.get(i, j) * self.get(i, j);
            }
        }
        s
    }
}
