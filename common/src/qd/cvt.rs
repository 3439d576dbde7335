//! Centroidal Voronoi tessellations: centroids, nearest-centroid search, k-means.
//!
//! # Exactness and determinism
//!
//! The reference distance is [`distance`]: a plain left-to-right `f32` sum over the
//! coordinates. [`Centroids::nearest`] is its argmin with ties to the lowest index, and
//! every fast path of [`Centroids::nearest_batch`] returns exactly that index:
//!
//! - the blocked kernel lays centroids out in groups of 16 and sums each lane in
//!   the same order as [`distance`], so its values are bit-identical;
//! - the GEMM kernel (L2, `||x||^2 - 2 x.c + ||c||^2` through [`crate::kernels::gemm::gemm`])
//!   and the sparse kernel (only the non-zero coordinates of `x`, with precomputed norms)
//!   are used as filters: every centroid whose filtered value is within a rigorous
//!   floating-point error bound of the smallest one is re-measured with [`distance`],
//!   and the argmin is taken over those exact values.
//!
//! [`kmeans`] uses the same filter-and-re-measure scheme with its own fixed kernel (see
//! there). The filters' rounding depends on the CPU (FMA or not, SIMD width), the final
//! answer does not. Parallel loops only split independent outputs; every reduction runs
//! in a fixed order. So all results are pure functions of the inputs (and seed),
//! independent of the thread count, the scheduling and the machine.

use crate::kernels::gemm::Op;
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Distance used to find the nearest centroid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Sum of absolute differences.
    L1,
    /// Euclidean distance (compared squared).
    L2,
}

/// Width of the blocked centroid layout and of the lane-wise accumulators.
const LANES: usize = 16;

/// Unit roundoff of `f32` (2^-24).
const UNIT_ROUNDOFF: f32 = f32::EPSILON / 2.0;

/// Safety factor of the filter margins over the derived worst-case error bounds.
const MARGIN_FACTOR: f32 = 16.0;

/// Fewest rows for which the L2 search goes through GEMM.
const GEMM_MIN_ROWS: usize = 8;

/// Smallest dimension for which the L2 search goes through GEMM (below it the blocked
/// kernel is faster than a thin matrix product).
const GEMM_MIN_DIM: usize = 24;

/// Most rows per GEMM call.
const GEMM_BLOCK_ROWS: usize = 2048;

/// Values of the `rows x centroids` GEMM scratch matrix (8 MiB).
const GEMM_SCRATCH: usize = 2 << 20;

/// Rows per GEMM call against `k` centroids.
fn gemm_block_rows(k: usize) -> usize {
    (GEMM_SCRATCH / k.max(1)).clamp(64, GEMM_BLOCK_ROWS)
}

/// Magnitudes (squared norms for L2, L1 norms for L1) above this disable the filtered
/// kernels so that no intermediate can overflow; the exact kernel is used instead.
const MAX_FILTER_MAGNITUDE: f32 = f32::MAX / 64.0;

/// A set of `k` centroids of dimension `dim`, stored row-major.
///
/// Construction also prepares the layouts of the fast nearest-centroid kernels (a blocked
/// copy and the norms), so build it once and reuse it.
#[derive(Clone)]
pub struct Centroids {
    dim: usize,
    data: Vec<f32>,
    /// Blocks of 16 centroids: value `(b * dim + t) * LANES + l` is coordinate `t`
    /// of centroid `b * LANES + l`; padding centroids are at infinity.
    blocks: Vec<f32>,
    /// `sum_t c_t^2` per centroid, padded with zeros to a whole number of blocks.
    sq_norms: Vec<f32>,
    /// `sum_t |c_t|` per centroid, padded with zeros to a whole number of blocks.
    abs_norms: Vec<f32>,
    max_sq_norm: f32,
    max_abs_norm: f32,
    /// Every coordinate is `>= 0` (enables the cheaper sparse L1 identity).
    non_negative: bool,
}

impl PartialEq for Centroids {
    fn eq(&self, other: &Self) -> bool {
        self.dim == other.dim && self.data == other.data
    }
}

impl fmt::Debug for Centroids {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Centroids")
            .field("len", &self.len())
            .field("dim", &self.dim)
            .finish_non_exhaustive()
    }
}

/// Errors of CVT construction and k-means.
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
    /// The sample buffer does not hold a whole number of samples.
    #[error("sample buffer of {len} values is not a multiple of dimension {dim}")]
    SampleShape { len: usize, dim: usize },
    /// k-means was asked for zero clusters or the samples have dimension zero.
    #[error("k-means needs k >= 1 clusters of dimension >= 1 (k = {k}, dimension = {dim})")]
    NothingToCluster { k: usize, dim: usize },
    /// Fewer samples than clusters.
    #[error("k-means needs at least k = {k} samples, got {samples}")]
    TooFewSamples { samples: usize, k: usize },
    /// The tolerance is negative or not finite.
    #[error("k-means tolerance must be finite and non-negative, got {tol}")]
    InvalidTolerance { tol: f64 },
    /// A sample coordinate is NaN or infinite.
    #[error("sample value {index} is not finite")]
    SampleNotFinite { index: usize },
    /// A sample is so large that distances to it could overflow `f32`.
    #[error("sample {row} is too large: its squared norm exceeds f32::MAX / 64")]
    SampleTooLarge { row: usize },
}

impl Centroids {
    /// Wraps a row-major buffer of centroids of dimension `dim`.
    pub fn new(dim: usize, data: Vec<f32>) -> Result<Self, CvtError> {
        if dim == 0 || data.is_empty() {
            return Err(CvtError::Empty);
        }
        if !data.len().is_multiple_of(dim) {
            return Err(CvtError::BadShape {
                len: data.len(),
                dim,
            });
        }
        if let Some(index) = data.iter().position(|v| !v.is_finite()) {
            return Err(CvtError::NotFinite { index });
        }
        Ok(Self::prepare(dim, data))
    }

    /// Builds the fast layouts; `data` must be valid.
    fn prepare(dim: usize, data: Vec<f32>) -> Self {
        let len = data.len() / dim;
        let n_blocks = len.div_ceil(LANES);
        let mut blocks = vec![f32::INFINITY; n_blocks * dim * LANES];
        let mut sq_norms = vec![0.0f32; n_blocks * LANES];
        let mut abs_norms = vec![0.0f32; n_blocks * LANES];
        for (i, row) in data.chunks_exact(dim).enumerate() {
            let (b, l) = (i / LANES, i % LANES);
            for (t, &c) in row.iter().enumerate() {
                blocks[(b * dim + t) * LANES + l] = c;
            }
            sq_norms[i] = sq_norm_fast(row);
            abs_norms[i] = abs_sum_fast(row);
        }
        let max_sq_norm = sq_norms.iter().fold(0.0f32, |m, &v| m.max(v));
        let max_abs_norm = abs_norms.iter().fold(0.0f32, |m, &v| m.max(v));
        let non_negative = data.iter().all(|&v| v >= 0.0);
        Self {
            dim,
            data,
            blocks,
            sq_norms,
            abs_norms,
            max_sq_norm,
            max_abs_norm,
            non_negative,
        }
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

    /// Consumes the centroids, returning the row-major coordinates.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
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

    /// [`Centroids::nearest`] of every row of the row-major batch `xs`, in parallel.
    ///
    /// Returns exactly what `nearest` returns for each row (ties to the lowest index
    /// included), whatever the thread count. `xs.len()` must be a multiple of
    /// [`Centroids::dim`]; a trailing partial row is ignored.
    pub fn nearest_batch(&self, xs: &[f32], metric: Metric) -> Vec<usize> {
        self.nearest_batch_with_distance(xs, metric)
            .into_iter()
            .map(|(i, _)| i)
            .collect()
    }

    /// Like [`Centroids::nearest_batch`], with the [`distance`] to the chosen centroid
    /// (infinite when no distance compares below infinity, e.g. for NaN rows).
    pub fn nearest_batch_with_distance(&self, xs: &[f32], metric: Metric) -> Vec<(usize, f32)> {
        debug_assert_eq!(xs.len() % self.dim, 0);
        let rows = xs.len() / self.dim;
        let xs = &xs[..rows * self.dim];
        if metric == Metric::L2 && self.gemm_worthwhile(rows) {
            let norms: Vec<f32> = xs.par_chunks_exact(self.dim).map(sq_norm_fast).collect();
            self.nearest_l2_gemm(xs, &norms)
        } else {
            xs.par_chunks_exact(self.dim)
                .map_init(
                    || vec![0.0f32; self.blocks.len() / self.dim],
                    |buf, x| self.nearest_one(x, metric, buf),
                )
                .collect()
        }
    }

    fn gemm_worthwhile(&self, rows: usize) -> bool {
        rows >= GEMM_MIN_ROWS && self.dim >= GEMM_MIN_DIM && self.len() >= LANES
    }

    /// One row: the sparse filter when it is cheaper and safe, else the exact blocked kernel.
    fn nearest_one(&self, x: &[f32], metric: Metric, buf: &mut [f32]) -> (usize, f32) {
        let mut nnz = 0usize;
        let mut finite = true;
        for &v in x {
            nnz += usize::from(v != 0.0);
            finite &= v.is_finite();
        }
        if finite && 2 * nnz <= self.dim {
            let (mag, max_mag) = match metric {
                Metric::L1 => (abs_sum_fast(x), self.max_abs_norm),
                Metric::L2 => (sq_norm_fast(x), self.max_sq_norm),
            };
            if mag + max_mag <= MAX_FILTER_MAGNITUDE {
                self.sparse_filter(x, metric, mag, buf);
                let margin = self.margin(mag + max_mag);
                return self.recheck(x, metric, &buf[..self.len()], margin);
            }
        }
        self.nearest_blocked(x, metric)
    }

    /// Error margin of the filtered kernels, `16 (d + 8) u mag + (d + 8) f32::MIN_POSITIVE`
    /// where `mag` is `|x| + max |c|` (L1 norms, or squared L2 norms) and `u = 2^-24`. The
    /// argmin of [`distance`] is within `2 (filter error + distance error)` of the smallest
    /// filter value; for every filter here that is at most `(8 d + 20) u mag` (worst-case
    /// recursive-summation bounds), so the margin has a factor 2 of slack, and the second
    /// term covers underflow.
    fn margin(&self, mag: f32) -> f32 {
        let terms = (self.dim + 8) as f32;
        MARGIN_FACTOR * terms * UNIT_ROUNDOFF * mag + terms * f32::MIN_POSITIVE
    }

    /// Exact nearest centroid with the blocked layout (bit-identical to [`distance`]).
    ///
    /// Each lane keeps its first strict minimum over the blocks; the lowest index among
    /// the lanes holding the overall minimum is then the first minimum overall, as in
    /// [`Centroids::nearest`].
    fn nearest_blocked(&self, x: &[f32], metric: Metric) -> (usize, f32) {
        let dim = self.dim;
        let mut best_d = [f32::INFINITY; LANES];
        let mut best_i = [0u32; LANES];
        for (b, block) in self.blocks.chunks_exact(dim * LANES).enumerate() {
            let acc = block_distances(block, x, metric);
            // Padding centroids are at infinity and never compare below.
            let base = (b * LANES) as u32;
            for l in 0..LANES {
                let less = acc[l] < best_d[l];
                best_d[l] = if less { acc[l] } else { best_d[l] };
                best_i[l] = if less { base + l as u32 } else { best_i[l] };
            }
        }
        let (best, min, _) = lowest_lane(&best_d, &best_i);
        (best, min)
    }

    /// Exact L2 nearest centroid (as [`Centroids::nearest`]) with its distance and the
    /// smallest distance to any other centroid (infinite if there is none).
    fn nearest2_l2(&self, x: &[f32]) -> (usize, f32, f32) {
        let dim = self.dim;
        let mut best_d = [f32::INFINITY; LANES];
        let mut best_i = [0u32; LANES];
        let mut second = [f32::INFINITY; LANES];
        for (b, block) in self.blocks.chunks_exact(dim * LANES).enumerate() {
            let acc = block_distances(block, x, Metric::L2);
            let base = (b * LANES) as u32;
            for l in 0..LANES {
                let less = acc[l] < best_d[l];
                second[l] = if less {
                    best_d[l]
                } else {
                    second[l].min(acc[l])
                };
                best_d[l] = if less { acc[l] } else { best_d[l] };
                best_i[l] = if less { base + l as u32 } else { best_i[l] };
            }
        }
        let (best, min, lane) = lowest_lane(&best_d, &best_i);
        let mut next = f32::INFINITY;
        for l in 0..LANES {
            next = next.min(second[l]);
            if l != lane {
                next = next.min(best_d[l]);
            }
        }
        (best, min, next)
    }

    /// Filter values of a sparse row into `out` (one per padded centroid), from the
    /// non-zero coordinates of `x` only:
    /// - L1, `x` and all centroids non-negative:
    ///   `|c|_1 + |x|_1 - 2 sum_{x_t != 0} min(x_t, c_t)`;
    /// - L1 otherwise: `|c|_1 + sum_{x_t != 0} (|x_t - c_t| - |c_t|)`;
    /// - L2: `|c|^2 + |x|^2 - 2 sum_{x_t != 0} x_t c_t`.
    ///
    /// All are exact identities for `|x - c|_1` and `|x - c|^2`; the rounding differs
    /// from [`distance`], which [`Centroids::recheck`] accounts for.
    /// `x_mag` is `abs_sum_fast(x)` for L1 and `sq_norm_fast(x)` for L2.
    fn sparse_filter(&self, x: &[f32], metric: Metric, x_mag: f32, out: &mut [f32]) {
        let dim = self.dim;
        let support: Vec<(usize, f32)> = x
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0.0)
            .map(|(t, &v)| (t, v))
            .collect();
        let non_negative = self.non_negative && support.iter().all(|&(_, v)| v > 0.0);
        for (b, (block, acc)) in self
            .blocks
            .chunks_exact(dim * LANES)
            .zip(out.chunks_exact_mut(LANES))
            .enumerate()
        {
            let lanes = b * LANES..(b + 1) * LANES;
            let mut a = [0.0f32; LANES];
            match metric {
                Metric::L1 if non_negative => {
                    for &(t, xt) in &support {
                        let row = &block[t * LANES..(t + 1) * LANES];
                        for l in 0..LANES {
                            a[l] += if xt < row[l] { xt } else { row[l] };
                        }
                    }
                    for ((o, &s), &n) in acc.iter_mut().zip(&a).zip(&self.abs_norms[lanes]) {
                        *o = (n + x_mag) - 2.0 * s;
                    }
                }
                Metric::L1 => {
                    for &(t, xt) in &support {
                        let row = &block[t * LANES..(t + 1) * LANES];
                        for l in 0..LANES {
                            a[l] += (xt - row[l]).abs() - row[l].abs();
                        }
                    }
                    for ((o, &s), &n) in acc.iter_mut().zip(&a).zip(&self.abs_norms[lanes]) {
                        *o = n + s;
                    }
                }
                Metric::L2 => {
                    for &(t, xt) in &support {
                        let row = &block[t * LANES..(t + 1) * LANES];
                        for l in 0..LANES {
                            a[l] += xt * row[l];
                        }
                    }
                    for ((o, &s), &n) in acc.iter_mut().zip(&a).zip(&self.sq_norms[lanes]) {
                        *o = (n + x_mag) - 2.0 * s;
                    }
                }
            }
        }
    }

    /// Exact argmin over the centroids whose filter value is within `margin` of the
    /// smallest filter value.
    fn recheck(&self, x: &[f32], metric: Metric, values: &[f32], margin: f32) -> (usize, f32) {
        let min = min_fast(values);
        let limit = min + margin;
        let mut best = 0usize;
        let mut best_d = f32::INFINITY;
        for (j, &v) in values.iter().enumerate() {
            if v <= limit {
                let d = distance(x, self.row(j), metric);
                if d < best_d {
                    best_d = d;
                    best = j;
                }
            }
        }
        (best, best_d)
    }

    /// L2 search of many rows: GEMM filter, exact re-check. `norms[i] = |x_i|^2`.
    fn nearest_l2_gemm(&self, xs: &[f32], norms: &[f32]) -> Vec<(usize, f32)> {
        let dim = self.dim;
        let k = self.len();
        let rows = xs.len() / dim;
        let mut out = Vec::with_capacity(rows);
        let block_rows = gemm_block_rows(k);
        let mut scratch = vec![0.0f32; block_rows.min(rows) * k];
        for start in (0..rows).step_by(block_rows) {
            let end = (start + block_rows).min(rows);
            let m = end - start;
            let block = &xs[start * dim..end * dim];
            let dots = &mut scratch[..m * k];
            gemm_abt(block, m, dim, &self.data, k, dots);
            let part: Vec<(usize, f32)> = dots
                .par_chunks_mut(k)
                .zip(block.par_chunks_exact(dim))
                .zip(norms[start..end].par_iter())
                .map(|((g, x), &xn)| {
                    let mag = xn + self.max_sq_norm;
                    if !(x.iter().all(|v| v.is_finite()) && mag <= MAX_FILTER_MAGNITUDE) {
                        return self.nearest_blocked(x, Metric::L2);
                    }
                    for (gj, &cn) in g.iter_mut().zip(&self.sq_norms) {
                        *gj = xn - 2.0 * *gj + cn;
                    }
                    self.recheck(x, Metric::L2, g, self.margin(mag))
                })
                .collect();
            out.extend(part);
        }
        out
    }
}

/// Distance between two points under `metric` (squared for L2, which preserves order).
///
/// The reference for every nearest-centroid search: terms are summed left to right in
/// `f32`.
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

// ---------------------------------------------------------------------------------------
// Fast deterministic kernels: LANES independent accumulators, combined in a fixed tree.

#[inline]
fn combine(mut acc: [f32; LANES], tail: f32) -> f32 {
    let mut w = LANES;
    while w > 1 {
        w /= 2;
        for l in 0..w {
            acc[l] += acc[l + w];
        }
    }
    acc[0] + tail
}

/// The overall minimum of per-lane minima `best_d` at centroid indices `best_i`:
/// `(index, distance, lane)`, the lowest index among the lanes holding the minimum (so
/// the first minimum overall when each lane kept its first); `(0, inf, 0)` when every lane
/// is infinite.
#[inline]
fn lowest_lane(best_d: &[f32; LANES], best_i: &[u32; LANES]) -> (usize, f32, usize) {
    let mut best = 0usize;
    let mut lane = 0usize;
    let mut min = f32::INFINITY;
    for l in 0..LANES {
        let i = best_i[l] as usize;
        if best_d[l] < min || (best_d[l] == min && min < f32::INFINITY && i < best) {
            min = best_d[l];
            best = i;
            lane = l;
        }
    }
    (best, min, lane)
}

/// Distances of `x` to the [`LANES`] centroids of one block of the blocked layout
/// (coordinate-major: `block[t * LANES + l]` is coordinate `t` of centroid `l`), each
/// summed over coordinates in order, as [`distance`] does.
#[inline]
fn block_distances(block: &[f32], x: &[f32], metric: Metric) -> [f32; LANES] {
    let mut acc = [0.0f32; LANES];
    match metric {
        Metric::L1 => {
            for (row, &xt) in block.chunks_exact(LANES).zip(x) {
                for l in 0..LANES {
                    acc[l] += (xt - row[l]).abs();
                }
            }
        }
        Metric::L2 => {
            for (row, &xt) in block.chunks_exact(LANES).zip(x) {
                for l in 0..LANES {
                    let d = xt - row[l];
                    acc[l] += d * d;
                }
            }
        }
    }
    acc
}

/// `sum_t x_t^2`, lane-wise.
#[inline]
fn sq_norm_fast(x: &[f32]) -> f32 {
    let chunks = x.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().map(|v| v * v).sum();
    let mut acc = [0.0f32; LANES];
    for c in chunks {
        for l in 0..LANES {
            acc[l] += c[l] * c[l];
        }
    }
    combine(acc, tail)
}

/// `sum_t |x_t|`, lane-wise.
#[inline]
fn abs_sum_fast(x: &[f32]) -> f32 {
    let chunks = x.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().map(|v| v.abs()).sum();
    let mut acc = [0.0f32; LANES];
    for c in chunks {
        for l in 0..LANES {
            acc[l] += c[l].abs();
        }
    }
    combine(acc, tail)
}

/// `sum_t (a_t - b_t)^2`, lane-wise.
#[inline]
fn sq_dist_fast(a: &[f32], b: &[f32]) -> f32 {
    let ca = a.chunks_exact(LANES);
    let cb = b.chunks_exact(LANES);
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| {
            let d = x - y;
            d * d
        })
        .sum();
    let mut acc = [0.0f32; LANES];
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            let d = x[l] - y[l];
            acc[l] += d * d;
        }
    }
    combine(acc, tail)
}

/// Smallest value (NaN-free input), lane-wise.
#[inline]
fn min_fast(v: &[f32]) -> f32 {
    let chunks = v.chunks_exact(LANES);
    let mut m = chunks
        .remainder()
        .iter()
        .fold(f32::INFINITY, |m, &x| m.min(x));
    let mut acc = [f32::INFINITY; LANES];
    for c in chunks {
        for l in 0..LANES {
            acc[l] = acc[l].min(c[l]);
        }
    }
    for a in acc {
        m = m.min(a);
    }
    m
}

/// `out (m x n) = a (m x k) * b^T` where `b` is `n x k`, all row-major.
fn gemm_abt(a: &[f32], m: usize, k: usize, b: &[f32], n: usize, out: &mut [f32]) {
    crate::kernels::gemm::gemm(m, k, n, 1.0, a, Op::N, b, Op::T, 0.0, out);
}

// ---------------------------------------------------------------------------------------
// Sampling of CVT inputs.

/// `n` points uniform in the box `[low, high)`, row-major (`n * low.len()` values).
///
/// Draws one `f32` per coordinate, row by row, coordinate by coordinate:
/// `low[t] + (high[t] - low[t]) * u`.
///
/// # Panics
/// If `low` and `high` differ in length (validate the configuration first).
pub fn sample_uniform_box(n: usize, low: &[f32], high: &[f32], rng: &mut impl Rng) -> Vec<f32> {
    assert_eq!(low.len(), high.len(), "box bounds of different dimensions");
    let mut out = Vec::with_capacity(n * low.len());
    for _ in 0..n {
        for (&lo, &hi) in low.iter().zip(high) {
            let u: f32 = rng.random();
            out.push(lo + (hi - lo) * u);
        }
    }
    out
}

/// `n` points from Dirichlet(1, ..., 1) in `dim` dimensions (uniform on the simplex),
/// row-major: each row is `dim` draws of Exp(1) (`-ln(1 - u)`, `u` uniform in [0, 1),
/// evaluated with `libm` in `f64`) divided by their sum. Every row is non-negative and
/// sums to 1 up to `f32` rounding.
pub fn sample_dirichlet_ones(n: usize, dim: usize, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * dim);
    let mut row = vec![0.0f64; dim];
    for _ in 0..n {
        let mut sum = 0.0f64;
        for e in row.iter_mut() {
            let u: f64 = rng.random();
            *e = -libm::log(1.0 - u);
            sum += *e;
        }
        if sum > 0.0 {
            out.extend(row.iter().map(|&e| (e / sum) as f32));
        } else {
            // Every draw was exactly zero (probability ~2^-53 per coordinate): use the
            // barycentre so the row still lies on the simplex.
            out.extend(std::iter::repeat_n(1.0 / dim as f32, dim));
        }
    }
    out
}

mod kmeans;
pub use kmeans::{KMeansParams, KMeansProgress, KMeansReport, kmeans};
#[cfg(test)]
use kmeans::{Lloyd, Seeding, kmeans_impl};

#[cfg(test)]
mod tests;
