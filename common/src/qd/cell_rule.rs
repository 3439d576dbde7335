//! How the archive finds the cell of a descriptor: nearest centroid under a metric, or
//! under the Sinkhorn distance between occupancy histograms.

use crate::distance::sinkhorn::{self, CostMatrix, SinkhornConfig};
use crate::qd::cvt::{Centroids, Metric};
use crate::qd::elite::ArchiveError;
use std::sync::Arc;

/// How the archive finds the cell of a descriptor.
#[derive(Debug, Clone)]
pub enum CellRule {
    /// The nearest centroid under a metric ([`Centroids::nearest`]).
    Metric(Metric),
    /// The nearest centroid under the Sinkhorn distance between occupancy histograms
    /// (thesis Section 6.1.4): the transport cost `<P, C>` of the entropic plan, with `C`
    /// the distances between the occupancy centroids, found by [`sinkhorn::nearest_batch`]
    /// (exact with respect to the computed costs, ties to the lowest index; in parallel,
    /// the same on any number of threads).
    Sinkhorn {
        /// Ground cost between occupancy bins.
        cost: Arc<CostMatrix>,
        /// Iteration parameters.
        config: SinkhornConfig,
    },
}

impl PartialEq for CellRule {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::Metric(a), Self::Metric(b)) => a == b,
            (
                Self::Sinkhorn { cost, config },
                Self::Sinkhorn {
                    cost: other_cost,
                    config: other_config,
                },
            ) => {
                config == other_config
                    && cost.rows() == other_cost.rows()
                    && cost.as_slice() == other_cost.as_slice()
            }
            _ => false,
        }
    }
}

impl From<Metric> for CellRule {
    fn from(metric: Metric) -> Self {
        Self::Metric(metric)
    }
}

impl CellRule {
    /// The cell of each row of `flat` (rows of `centroids.dim()` values).
    pub fn nearest_batch(
        &self,
        centroids: &Centroids,
        flat: &[f32],
    ) -> Result<Vec<usize>, ArchiveError> {
        match self {
            Self::Metric(metric) => Ok(centroids.nearest_batch(flat, *metric)),
            Self::Sinkhorn { cost, config } => {
                let dim = centroids.dim();
                let queries: Vec<&[f32]> = flat.chunks_exact(dim).collect();
                let rows: Vec<&[f32]> = (0..centroids.len()).map(|i| centroids.row(i)).collect();
                let found =
                    sinkhorn::nearest_batch(&queries, &rows, cost, config).map_err(|e| {
                        ArchiveError::CellSearch {
                            reason: e.to_string(),
                        }
                    })?;
                Ok(found.into_iter().map(|o| o.index).collect())
            }
        }
    }

    /// The cell of one descriptor.
    pub fn nearest(&self, centroids: &Centroids, x: &[f32]) -> Result<usize, ArchiveError> {
        match self {
            Self::Metric(metric) => Ok(centroids.nearest(x, *metric)),
            Self::Sinkhorn { .. } => Ok(self.nearest_batch(centroids, x)?[0]),
        }
    }
}
