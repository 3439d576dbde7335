//! [`DistanceMatrix`], a square matrix of pairwise distances, checked on construction:
//! the input of MDS, farthest point sampling and the separation test.

use super::AnalysisError;
use nalgebra::DMatrix;

/// Relative symmetry tolerance: `d[i][j]` and `d[j][i]` may differ by at most
/// `SYMMETRY_TOLERANCE * max(1, |d[i][j]|, |d[j][i]|)` (scikit-learn's `check_symmetric`
/// allows an absolute `1e-10`). Within it the two are averaged.
pub const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// An `n × n` row-major matrix of distances: at least one point, finite, non-negative,
/// zero on the diagonal and exactly symmetric (entries within [`SYMMETRY_TOLERANCE`] of
/// their mirror are averaged on construction).
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceMatrix {
    n: usize,
    data: Vec<f64>,
}

impl DistanceMatrix {
    /// Checks `data` (`n · n` values, row-major) and symmetrises it.
    pub fn new(n: usize, mut data: Vec<f64>) -> Result<Self, AnalysisError> {
        if n == 0 {
            return Err(AnalysisError::TooFewPoints {
                what: "the dissimilarity matrix",
                got: 0,
                min: 1,
            });
        }
        if data.len() != n * n {
            return Err(AnalysisError::NotSquare {
                rows: n,
                cols: data.len() / n,
            });
        }
        for i in 0..n {
            for j in 0..n {
                let value = data[i * n + j];
                if !value.is_finite() {
                    return Err(AnalysisError::NonFiniteEntry { i, j, value });
                }
                if value < 0.0 {
                    return Err(AnalysisError::NegativeEntry { i, j, value });
                }
            }
        }
        for i in 0..n {
            let value = data[i * n + i];
            if value != 0.0 {
                return Err(AnalysisError::NonZeroDiagonal { i, value });
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                let (upper, lower) = (data[i * n + j], data[j * n + i]);
                let scale = upper.max(lower).max(1.0);
                if (upper - lower).abs() > SYMMETRY_TOLERANCE * scale {
                    return Err(AnalysisError::NotSymmetric { i, j, upper, lower });
                }
                if upper != lower {
                    let mean = 0.5 * (upper + lower);
                    data[i * n + j] = mean;
                    data[j * n + i] = mean;
                }
            }
        }
        Ok(Self { n, data })
    }

    /// A matrix from rows (as read from a CSV file).
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self, AnalysisError> {
        let n = rows.len();
        if let Some(r) = rows.iter().find(|r| r.len() != n) {
            return Err(AnalysisError::NotSquare {
                rows: n,
                cols: r.len(),
            });
        }
        Self::new(n, rows.concat())
    }

    /// A matrix from an `nalgebra` matrix.
    pub fn from_dmatrix(d: &DMatrix<f64>) -> Result<Self, AnalysisError> {
        let (rows, cols) = d.shape();
        if rows != cols {
            return Err(AnalysisError::NotSquare { rows, cols });
        }
        Self::new(rows, d.transpose().as_slice().to_vec())
    }

    /// Number of rows (and columns), at least 1.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a distance matrix has at least one point.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `d_ij`.
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.n + j]
    }

    /// The values, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.n..(i + 1) * self.n]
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

    /// The sub-matrix of the rows and columns `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Result<Self, AnalysisError> {
        if let Some(&index) = indices.iter().find(|&&i| i >= self.n) {
            return Err(AnalysisError::IndexOutOfRange {
                what: "row",
                index,
                len: self.n,
            });
        }
        let data = indices
            .iter()
            .flat_map(|&i| indices.iter().map(move |&j| (i, j)))
            .map(|(i, j)| self.get(i, j))
            .collect();
        Self::new(indices.len(), data)
    }
}
