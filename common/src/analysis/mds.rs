//! Metric multidimensional scaling by SMACOF (thesis Appendix A.1), as scikit-learn's
//! `MDS(metric_mds=True, init='random', dissimilarity='precomputed')`.
//!
//! [`mds`] embeds `n` points in `n_components` dimensions so that their Euclidean
//! distances approximate an `n × n` dissimilarity matrix `d`, minimising the raw stress
//! `σ(X) = Σ_{i<j} (‖x_i − x_j‖ − d_ij)²`. Each of `n_init` runs is scikit-learn 1.9's
//! `_smacof_single` for metric MDS:
//!
//! 1. `X⁰` uniform in `[0, 1)^(n × n_components)`, drawn row after row from a ChaCha8
//!    stream of its own per run (see [`MdsOptions::seed`]);
//! 2. at iteration `t = 1, 2, …, max_iter`, the Guttman transform `Xᵗ = B(Xᵗ⁻¹) Xᵗ⁻¹ / n`
//!    with `B_ij = −d_ij / dist_ij` (`i ≠ j`) and `B_ii = −Σ_{j≠i} B_ij`, where
//!    `dist_ij = ‖x_i − x_j‖` and a zero distance counts as `1e-5` (scikit-learn's
//!    guard, [`ZERO_DISTANCE_FILL`]), then `σᵗ = σ(Xᵗ)`;
//! 3. from the second iteration on, stop when `(σᵗ⁻¹ − σᵗ) / Σ_{i<j} dist_ij(Xᵗ)² < eps`
//!    (scikit-learn ≥ 1.7: the decrease of the stress relative to the sum of squared
//!    embedding distances). One deviation: a configuration collapsed to a single point
//!    (`Σ dist² = 0`, which happens only when every `d_ij` is 0) stops at once, where
//!    scikit-learn's `0/0` would run on to `max_iter` without changing anything.
//!
//! The run of lowest final stress is kept (ties: the lowest run index). Runs go in
//! parallel on rayon's pool; each is sequential and seeded by its index, so the result
//! is the same, bit for bit, whatever the number of threads. The random numbers are not
//! NumPy's, so embeddings differ from scikit-learn's draw by draw; stresses are
//! comparable.
//!
//! [`MdsInit::Classical`] starts a single run from [`classical_mds`] instead.

mod classical;
mod stress;

use nalgebra::DMatrix;
use rand::Rng;
use rayon::prelude::*;

pub use super::matrix::SYMMETRY_TOLERANCE;
pub use classical::classical_mds;
pub use stress::{Stress, StressBand, stress};

use super::matrix::DistanceMatrix;
use crate::analysis::AnalysisError;
use crate::seed;
use stress::{distance, raw_stress};

/// A zero embedding distance is replaced by this in the Guttman transform
/// (scikit-learn's `distances[distances == 0] = 1e-5`).
pub const ZERO_DISTANCE_FILL: f64 = 1e-5;

/// Domain tag of the initial configurations (ASCII `"mds-init"`). It takes the place of
/// a [`seed::Stream`] discriminant in the derivation: the analysis is no part of a run,
/// and a large tag cannot meet the small discriminants of the run's streams.
const INIT_DOMAIN: u64 = u64::from_be_bytes(*b"mds-init");

/// Starting configuration of the SMACOF runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MdsInit {
    /// `n_init` runs from uniform random configurations (scikit-learn's `init='random'`).
    #[default]
    Random,
    /// One run from the classical (Torgerson) solution; `n_init` and `seed` are unused.
    Classical,
    /// The `n_init` random runs and one more (index `n_init`) from the classical solution;
    /// the lowest stress of all is kept. Never worse than either alone, and less often
    /// caught in a poor local minimum than four random starts (what `elites analyze`
    /// uses).
    RandomAndClassical,
}

/// Options of [`mds`]; the defaults are scikit-learn 1.9's `MDS` with `init='random'`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdsOptions {
    /// Dimension of the embedding (default 2).
    pub n_components: usize,
    /// Number of random starts (default 4).
    pub n_init: usize,
    /// Iterations of one run at most (default 300).
    pub max_iter: usize,
    /// Convergence tolerance on the relative decrease of the stress (default `1e-6`).
    pub eps: f64,
    /// Seed of the random starts: run `r` draws from
    /// `seed::rng(h(seed, r))`, `h` the scheme of [`seed::derive`] with its own domain
    /// tag (default 0).
    pub seed: u64,
    /// Starting configuration (default [`MdsInit::Random`]).
    pub init: MdsInit,
}

impl Default for MdsOptions {
    fn default() -> Self {
        Self {
            n_components: 2,
            n_init: 4,
            max_iter: 300,
            eps: 1e-6,
            seed: 0,
            init: MdsInit::Random,
        }
    }
}

/// The embedding of the best run and its stress.
#[derive(Debug, Clone, PartialEq)]
pub struct Mds {
    /// `n × n_components`, one row per point.
    pub embedding: DMatrix<f64>,
    /// Raw stress `Σ_{i<j} (‖z_i − z_j‖ − d_ij)²` of [`Mds::embedding`].
    pub stress: f64,
    /// `stress / Σ_{i<j} d_ij²` (0 when every `d_ij` is 0).
    pub normalized_stress: f64,
    /// Kruskal's Stress-1, `sqrt(normalized_stress)`.
    pub stress1: f64,
    /// Guttman transforms of the best run.
    pub iterations: usize,
    /// Index of the best run.
    pub best_init: usize,
}

impl Mds {
    /// The band of the normalised stress, as the thesis grades it (Table A.1).
    pub fn band(&self) -> StressBand {
        StressBand::of(self.normalized_stress)
    }

    /// The band of Stress-1, as Kruskal's table grades it.
    pub fn stress1_band(&self) -> StressBand {
        StressBand::of(self.stress1)
    }

    /// The embedding as planar points, if it has two components.
    pub fn points_2d(&self) -> Option<Vec<[f64; 2]>> {
        (self.embedding.ncols() == 2).then(|| {
            (0..self.embedding.nrows())
                .map(|i| [self.embedding[(i, 0)], self.embedding[(i, 1)]])
                .collect()
        })
    }
}

/// Metric MDS of the dissimilarity matrix `d` (`n × n`, symmetric within
/// [`SYMMETRY_TOLERANCE`], finite, non-negative, zero diagonal) by SMACOF.
///
/// A row-major slice `s` of `n * n` entries is `DMatrix::from_row_slice(n, n, s)`.
/// One point is embedded at the origin with zero stress.
pub fn mds(d: &DMatrix<f64>, options: &MdsOptions) -> Result<Mds, AnalysisError> {
    check_options(options)?;
    let d = DistanceMatrix::from_dmatrix(d)?;
    let (n, k) = (d.len(), options.n_components);
    if n == 1 {
        return Ok(finish(&d, vec![0.0; k], k, 0, 0));
    }
    let classical_start = || -> Result<Vec<f64>, AnalysisError> {
        let init = classical::classical(&d, k.min(n))?;
        let mut x = vec![0.0; n * k];
        for i in 0..n {
            for c in 0..init.ncols() {
                x[i * k + c] = init[(i, c)];
            }
        }
        Ok(x)
    };
    let random_runs = |classical: Option<Vec<f64>>| -> Result<Run, AnalysisError> {
        let runs: Vec<Run> = (0..options.n_init + usize::from(classical.is_some()))
            .into_par_iter()
            .map(|r| {
                let start = match &classical {
                    Some(x) if r == options.n_init => x.clone(),
                    _ => random_start(options.seed, r, n * k),
                };
                Run {
                    init: r,
                    ..smacof_single(&d, start, k, options)
                }
            })
            .collect();
        // In run order, so ties keep the lowest index.
        runs.into_iter()
            .reduce(|best, run| if run.stress < best.stress { run } else { best })
            .ok_or(AnalysisError::BadParameter {
                name: "n_init",
                value: options.n_init.to_string(),
                reason: "must be at least 1",
            })
    };
    let best = match options.init {
        MdsInit::Classical => smacof_single(&d, classical_start()?, k, options),
        MdsInit::Random => random_runs(None)?,
        MdsInit::RandomAndClassical => random_runs(Some(classical_start()?))?,
    };
    Ok(finish(&d, best.x, k, best.iterations, best.init))
}

/// One SMACOF run: its final configuration, stress and iteration count.
struct Run {
    x: Vec<f64>,
    stress: f64,
    iterations: usize,
    init: usize,
}

/// The options' ranges.
fn check_options(options: &MdsOptions) -> Result<(), AnalysisError> {
    let positive = |name: &'static str, value: usize| {
        if value == 0 {
            Err(AnalysisError::BadParameter {
                name,
                value: value.to_string(),
                reason: "must be at least 1",
            })
        } else {
            Ok(())
        }
    };
    positive("n_components", options.n_components)?;
    positive("n_init", options.n_init)?;
    positive("max_iter", options.max_iter)?;
    if !(options.eps.is_finite() && options.eps >= 0.0) {
        return Err(AnalysisError::BadParameter {
            name: "eps",
            value: options.eps.to_string(),
            reason: "must be finite and non-negative",
        });
    }
    Ok(())
}

/// `len` uniform draws in `[0, 1)` of random start `r`.
fn random_start(seed: u64, r: usize, len: usize) -> Vec<f64> {
    let h = seed::mix64(seed ^ seed::mix64(INIT_DOMAIN));
    let mut rng = seed::rng(seed::mix64(h ^ seed::mix64(r as u64)));
    (0..len).map(|_| rng.random::<f64>()).collect()
}

/// SMACOF from the row-major `n × k` configuration `x` (module doc, steps 2 and 3).
fn smacof_single(d: &DistanceMatrix, mut x: Vec<f64>, k: usize, options: &MdsOptions) -> Run {
    let n = d.len();
    let inv_n = 1.0 / n as f64;
    let mut dist = vec![0.0; n * n];
    let mut next = vec![0.0; n * k];
    let mut row = vec![0.0; k];
    distances(&x, n, k, &mut dist);
    let mut old_stress: Option<f64> = None;
    let mut stress = 0.0;
    let mut iterations = 0;
    for t in 1..=options.max_iter {
        iterations = t;
        for i in 0..n {
            row.fill(0.0);
            let mut ratio_sum = 0.0;
            for j in (0..n).filter(|&j| j != i) {
                let dij = dist[i * n + j];
                let ratio = d.get(i, j) / if dij == 0.0 { ZERO_DISTANCE_FILL } else { dij };
                ratio_sum += ratio;
                for (acc, xj) in row.iter_mut().zip(&x[j * k..(j + 1) * k]) {
                    *acc -= ratio * xj;
                }
            }
            let xi = &x[i * k..(i + 1) * k];
            for ((out, acc), xi) in next[i * k..(i + 1) * k].iter_mut().zip(&row).zip(xi) {
                *out = inv_n * (ratio_sum * xi + acc);
            }
        }
        std::mem::swap(&mut x, &mut next);
        distances(&x, n, k, &mut dist);
        stress = raw_stress(d, &x, k);
        if let Some(old) = old_stress {
            let mut sum_squares = 0.0;
            for i in 0..n {
                for j in i + 1..n {
                    sum_squares += dist[i * n + j] * dist[i * n + j];
                }
            }
            if sum_squares == 0.0 || (old - stress) / sum_squares < options.eps {
                break;
            }
        }
        old_stress = Some(stress);
    }
    Run {
        x,
        stress,
        iterations,
        init: 0,
    }
}

/// All pairwise distances of the row-major `n × k` configuration `x` into `dist`.
fn distances(x: &[f64], n: usize, k: usize, dist: &mut [f64]) {
    for i in 0..n {
        dist[i * n + i] = 0.0;
        for j in i + 1..n {
            let value = distance(x, k, i, j);
            dist[i * n + j] = value;
            dist[j * n + i] = value;
        }
    }
}

/// The result for the final configuration `x`, its stress recomputed.
fn finish(d: &DistanceMatrix, x: Vec<f64>, k: usize, iterations: usize, best_init: usize) -> Mds {
    let s = Stress::from_raw(raw_stress(d, &x, k), d);
    Mds {
        embedding: DMatrix::from_row_slice(d.len(), k, &x),
        stress: s.raw,
        normalized_stress: s.normalized,
        stress1: s.stress1,
        iterations,
        best_init,
    }
}

#[cfg(test)]
mod tests;
