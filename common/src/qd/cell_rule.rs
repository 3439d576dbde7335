//! How the archive finds the cell of a descriptor: nearest centroid under a metric, or
//! under the Sinkhorn distance between occupancy histograms.

use crate::distance::sinkhorn::{self, CostMatrix, Sinkhorn, SinkhornConfig};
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

    /// The distance between two descriptors under the rule's metric: L1, Euclidean (not
    /// squared) or the Sinkhorn transport cost, computed in `f64`. `sinkhorn` is a
    /// workspace for the Sinkhorn rule (made on first use; unused otherwise).
    pub fn distance(
        &self,
        a: &[f32],
        b: &[f32],
        sinkhorn: &mut Option<Sinkhorn>,
    ) -> Result<f64, ArchiveError> {
        match self {
            Self::Metric(Metric::L1) => Ok(a
                .iter()
                .zip(b)
                .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
                .sum()),
            Self::Metric(Metric::L2) => Ok(a
                .iter()
                .zip(b)
                .map(|(x, y)| {
                    let d = f64::from(*x) - f64::from(*y);
                    d * d
                })
                .sum::<f64>()
                .sqrt()),
            Self::Sinkhorn { cost, config } => {
                let search = |e: sinkhorn::SinkhornError| ArchiveError::CellSearch {
                    reason: e.to_string(),
                };
                let workspace = match sinkhorn {
                    Some(w) => w,
                    None => sinkhorn.insert(Sinkhorn::new(*config).map_err(search)?),
                };
                Ok(workspace.transport_cost(a, b, cost).map_err(search)?.cost)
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
