//! Centroidal Voronoi tessellations: centroids, nearest-centroid search, k-means.

use serde::{Deserialize, Serialize};

/// Distance used to find the nearest centroid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Sum of absolute differences.
    L1,
    /// Euclidean distance (compared squared).
    L2,
}

/// A set of `k` centroids of dimension `dim`, stored row-major in `data`.
#[derive(Debug, Clone, PartialEq)]
pub struct Centroids {
    dim: usize,
    data: Vec<f32>,
}

/// Errors of CVT construction.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CvtError {
    /// The flat buffer does not hold a whole number of centroids.
    #[error("centroid buffer of {len} values is not a multiple of dimension {dim}")]
    BadShape { len: usize, dim: usize },
    /// Zero dimension or zero centroids.
    #[error("a tessellation needs at least one centroid of dimension at least 1")]
    Empty,
    /// A centroid coordinate is NaN or infinite.
    #[error("centroid coordinate {index} is not finite")]
    NotFinite { index: usize },
}

impl Centroids {
    /// Wraps a row-major buffer of centroids of dimension `dim`.
    pub fn new(dim: usize, data: Vec<f32>) -> Result<Self, CvtError> {
        if dim == 0 || data.is_empty() {
            return Err(CvtError::Empty);
        }
        if data.len() % dim != 0 {
            return Err(CvtError::BadShape { len: data.len(), dim });
        }
        if let Some(index) = data.iter().position(|v| !v.is_finite()) {
            return Err(CvtError::NotFinite { index });
        }
        Ok(Self { dim, data })
    }

    /// Number of centroids.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Always false: a tessellation has at least one centroid.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Dimension of each centroid.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Row-major coordinates.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Centroid `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }

    /// Index of the centroid nearest to `x` under `metric`; ties go to the lowest index.
    ///
    /// `x.len()` must equal [`Centroids::dim`].
    pub fn nearest(&self, x: &[f32], metric: Metric) -> usize {
        debug_assert_eq!(x.len(), self.dim);
        let mut best = 0usize;
        let mut best_d = f32::INFINITY;
        for (i, c) in self.data.chunks_exact(self.dim).enumerate() {
            let d = distance(x, c, metric);
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        best
    }
}

/// Distance between two points under `metric` (squared for L2, which preserves order).
#[inline]
pub fn distance(a: &[f32], b: &[f32], metric: Metric) -> f32 {
    match metric {
        Metric::L1 => a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum(),
        Metric::L2 => a
            .iter()
            .zip(b)
            .map(|(x, y)| {
                let d = x - y;
                d * d
            })
            .sum(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_breaks_ties_to_lowest_index() {
        let c = Centroids::new(1, vec![0.0, 2.0, 2.0, -2.0]).unwrap();
        assert_eq!(c.nearest(&[1.0], Metric::L1), 0);
        assert_eq!(c.nearest(&[2.0], Metric::L2), 1);
        assert_eq!(c.nearest(&[-1.0], Metric::L1), 0);
        assert_eq!(c.nearest(&[-1.5], Metric::L1), 3);
    }

    #[test]
    fn rejects_bad_shapes() {
        assert_eq!(Centroids::new(2, vec![1.0; 3]), Err(CvtError::BadShape { len: 3, dim: 2 }));
        assert_eq!(Centroids::new(2, vec![]), Err(CvtError::Empty));
        assert_eq!(
            Centroids::new(1, vec![0.0, f32::NAN]),
            Err(CvtError::NotFinite { index: 1 })
        );
    }
}
