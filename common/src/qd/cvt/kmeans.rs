//! Lloyd's k-means with k-means++ seeding (scikit-learn's algorithm), exact and
//! deterministic: bounds skip distance computations without changing any assignment.

use super::*;

// ---------------------------------------------------------------------------------------
// k-means.

/// Parameters of [`kmeans`].
///
/// `k` has no meaningful default: [`KMeansParams::new`] sets it, and the `Default` value
/// (`k = 0`) is only a base for `..Default::default()` and is rejected by [`kmeans`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KMeansParams {
    /// Number of clusters (centroids).
    pub k: usize,
    /// Cap on Lloyd iterations (0 returns the k-means++ seeds).
    pub max_iter: usize,
    /// Relative tolerance, as in scikit-learn: Lloyd stops when the sum over clusters of
    /// the squared centre shifts is at most `tol * mean_t var_t(samples)`.
    pub tol: f64,
}

impl KMeansParams {
    /// `k` clusters, `max_iter` 300, `tol` 1e-4.
    pub fn new(k: usize) -> Self {
        Self {
            k,
            ..Self::default()
        }
    }
}

impl Default for KMeansParams {
    fn default() -> Self {
        Self {
            k: 0,
            max_iter: 300,
            tol: 1e-4,
        }
    }
}

/// Outcome of [`kmeans`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KMeansReport {
    /// Lloyd iterations run (centre updates).
    pub iterations: usize,
    /// Sum over samples of the squared distance to the nearest final centroid.
    pub inertia: f64,
    /// True if the assignments stopped changing or the shift fell to the threshold
    /// before `max_iter`.
    pub converged: bool,
}

/// Progress of [`kmeans`], reported on the calling thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KMeansProgress {
    /// k-means++ has chosen `done` of `total` seeds (reported after every seed).
    Seeding { done: usize, total: usize },
    /// Lloyd iteration `iteration` (from 1) moved the centres by `shift` (sum of squared
    /// shifts); the run stops once `shift <= threshold`.
    Iteration {
        iteration: usize,
        shift: f64,
        threshold: f64,
    },
}

/// Seeding refreshes the exact nearest-seed distances once the number of seeds not yet
/// folded in reaches `max(1, seeds / REFRESH_DIVISOR)` (capped at [`MAX_PENDING`]).
pub(super) const REFRESH_DIVISOR: usize = 4;
/// Most seeds between two refreshes.
pub(super) const MAX_PENDING: usize = 256;
/// Consecutive rejected proposals that force a refresh.
pub(super) const MAX_REJECTIONS: usize = 32;
/// Seed batches smaller than this are folded in without GEMM.
pub(super) const GEMM_MIN_PENDING: usize = 8;

/// k-means of `samples` (row-major, `dim` columns) into `params.k` centroids, L2.
///
/// **Seeding** is k-means++ (D^2 sampling, one candidate per seed, no greedy local
/// trials): the first seed is a uniform sample, each next seed is drawn with probability
/// proportional to its squared distance to the nearest seed so far. The draw is exact but
/// lazy: candidates are proposed from distances that may lag a few seeds behind and are
/// accepted with probability (current distance / lagging distance), which yields the
/// k-means++ distribution while scanning all samples only O(log k) times. Draw order from
/// `seed::rng(seed)`: one uniform integer (`random_range(0..n as u64)`) for the first
/// seed, then per proposal two `f64` (position, acceptance); if all remaining distances
/// are zero (fewer distinct samples than `k`), a uniform integer picks the seed.
///
/// **Lloyd iterations** assign each sample to its nearest centre, move every centre to the
/// mean of its samples (summed in `f64` in sample order), and relocate empty clusters to
/// the samples farthest from their centres (as scikit-learn does). They stop when the
/// assignment no longer changes, or when the sum of squared centre shifts is at most
/// `tol * mean_t var_t(samples)`, or after `max_iter` iterations. "Nearest" is the exact
/// argmin, ties to the lowest index, of a fixed `f32` kernel: [`distance`] below 16
/// dimensions, a 16-lane sum from 16 up. Samples whose assignment provably cannot
/// change are skipped using triangle-inequality bounds (Elkan's per-centre lower bounds
/// from 16 dimensions while `samples x k` fits in 2^26 entries, Hamerly's single bound
/// below 16), with floating-point error margins so that skipping never alters a result.
///
/// The result is a pure function of the inputs and `seed`, on any machine and thread
/// count.
pub fn kmeans(
    samples: &[f32],
    dim: usize,
    params: &KMeansParams,
    seed: u64,
    progress: &mut dyn FnMut(KMeansProgress),
) -> Result<(Centroids, KMeansReport), CvtError> {
    kmeans_impl(samples, dim, params, seed, progress, true)
}

/// [`kmeans`]; `use_bounds = false` re-measures every sample every iteration (the
/// reference the bounds must reproduce exactly).
pub(super) fn kmeans_impl(
    samples: &[f32],
    dim: usize,
    params: &KMeansParams,
    seed: u64,
    progress: &mut dyn FnMut(KMeansProgress),
    use_bounds: bool,
) -> Result<(Centroids, KMeansReport), CvtError> {
    let k = params.k;
    if k == 0 || dim == 0 {
        return Err(CvtError::NothingToCluster { k, dim });
    }
    if !samples.len().is_multiple_of(dim) {
        return Err(CvtError::SampleShape {
            len: samples.len(),
            dim,
        });
    }
    let n = samples.len() / dim;
    if n < k {
        return Err(CvtError::TooFewSamples { samples: n, k });
    }
    if !(params.tol.is_finite() && params.tol >= 0.0) {
        return Err(CvtError::InvalidTolerance { tol: params.tol });
    }
    if let Some(index) = samples.iter().position(|v| !v.is_finite()) {
        return Err(CvtError::SampleNotFinite { index });
    }
    let norms: Vec<f32> = samples.par_chunks_exact(dim).map(sq_norm_fast).collect();
    if let Some(row) = norms
        .iter()
        .position(|v| v.is_nan() || *v > MAX_FILTER_MAGNITUDE)
    {
        return Err(CvtError::SampleTooLarge { row });
    }
    let threshold = params.tol * mean_variance(samples, dim);

    let mut rng = crate::seed::rng(seed);
    let seeds = seed_plus_plus(samples, dim, &norms, k, &mut rng, progress);
    let mut data = Vec::with_capacity(k * dim);
    for &s in &seeds {
        data.extend_from_slice(&samples[s * dim..(s + 1) * dim]);
    }
    let mut centroids = Centroids::prepare(dim, data);
    let mut lloyd = Lloyd::new(samples, dim, &norms, &centroids, use_bounds);
    let mut iterations = 0;
    let mut converged = false;
    for iteration in 1..=params.max_iter {
        let updated = lloyd.update_centres(&centroids);
        let shifts = shifts(&centroids, &updated);
        let shift: f64 = shifts.iter().map(|s| s * s).sum();
        centroids = Centroids::prepare(dim, updated);
        let changed = lloyd.reassign(&centroids, &shifts);
        iterations = iteration;
        progress(KMeansProgress::Iteration {
            iteration,
            shift,
            threshold,
        });
        if !changed || shift <= threshold {
            converged = true;
            break;
        }
    }
    lloyd.refresh_distances(&centroids);
    let inertia = lloyd.dist.iter().map(|&d| f64::from(d)).sum();
    Ok((
        centroids,
        KMeansReport {
            iterations,
            inertia,
            converged,
        },
    ))
}

/// Rows per chunk of the fixed-order parallel reductions.
pub(super) const REDUCE_ROWS: usize = 1024;

/// Mean over features of the per-feature (population) variance, in `f64`.
pub(super) fn mean_variance(samples: &[f32], dim: usize) -> f64 {
    let n = samples.len() / dim;
    let sum_cols = |f: &(dyn Fn(usize, f32) -> f64 + Sync)| -> Vec<f64> {
        let parts: Vec<Vec<f64>> = samples
            .par_chunks(REDUCE_ROWS * dim)
            .map(|chunk| {
                let mut acc = vec![0.0f64; dim];
                for row in chunk.chunks_exact(dim) {
                    for (t, (a, &v)) in acc.iter_mut().zip(row).enumerate() {
                        *a += f(t, v);
                    }
                }
                acc
            })
            .collect();
        let mut total = vec![0.0f64; dim];
        for p in parts {
            for (t, v) in total.iter_mut().zip(p) {
                *t += v;
            }
        }
        total
    };
    let means: Vec<f64> = sum_cols(&|_, v| f64::from(v))
        .into_iter()
        .map(|s| s / n as f64)
        .collect();
    let vars = sum_cols(&|t, v| {
        let d = f64::from(v) - means[t];
        d * d
    });
    vars.iter().map(|v| v / n as f64).sum::<f64>() / dim as f64
}

/// Euclidean shift of every centre, in `f64`, inflated by [`BOUND_SLACK`].
pub(super) fn shifts(old: &Centroids, new: &[f32]) -> Vec<f64> {
    let dim = old.dim;
    old.data
        .par_chunks_exact(dim)
        .zip(new.par_chunks_exact(dim))
        .map(|(a, b)| {
            let s: f64 = a
                .iter()
                .zip(b)
                .map(|(&x, &y)| {
                    let d = f64::from(x) - f64::from(y);
                    d * d
                })
                .sum();
            s.sqrt() * (1.0 + BOUND_SLACK)
        })
        .collect()
}

/// Relative slack applied to every bound update (covers `f64` rounding many times over).
pub(super) const BOUND_SLACK: f64 = 1e-9;
/// Largest `samples x k` for which Elkan's per-centre lower bounds are kept (as `f32`).
pub(super) const MAX_BOUND_ENTRIES: usize = 1 << 26;
/// From this dimension on, k-means uses the lane-wise kernel, GEMM and Elkan's bounds.
pub(super) const HIGH_DIM: usize = 16;

/// `f32` at most `x`.
#[inline]
pub(super) fn f32_down(x: f64) -> f32 {
    let t = x as f32;
    if f64::from(t) > x { t.next_down() } else { t }
}

/// `f32` at least `x`.
#[inline]
pub(super) fn f32_up(x: f64) -> f32 {
    let t = x as f32;
    if f64::from(t) < x { t.next_up() } else { t }
}

/// Factors that absorb a few `f32` roundings (each at most 2^-24 relative) of products
/// and sums of non-negative values: `GROW * (a + b) >= a + b` and `SHRINK * (a + b) <= a + b`
/// after rounding.
pub(super) const GROW: f32 = 1.0 + 1.0 / (1 << 20) as f32;
pub(super) const SHRINK: f32 = 1.0 - 1.0 / (1 << 20) as f32;

/// Lower bound of a true distance whose squared kernel value `v` is within `err`.
#[inline]
pub(super) fn lower_from(v: f32, err: f64) -> f64 {
    (f64::from(v) - err).max(0.0).sqrt() * (1.0 - BOUND_SLACK)
}

/// Upper bound of a true distance whose squared kernel value `v` is within `err`.
#[inline]
pub(super) fn upper_from(v: f32, err: f64) -> f64 {
    (f64::from(v) + err).sqrt() * (1.0 + BOUND_SLACK)
}

/// How samples are re-assigned after the centres moved.
enum Bounds {
    /// Elkan: `lower[i * k + j] - cum[j]` bounds the distance from sample `i` to centre
    /// `j` from below; `cum[j]` is the cumulative (inflated) shift of centre `j`.
    Elkan { lower: Vec<f32>, cum: Vec<f64> },
    /// No room for per-centre bounds: every sample is re-measured every iteration.
    Full,
    /// Hamerly: `second[i]` bounds the distance to every centre but the assigned one.
    Hamerly { second: Vec<f64> },
}

/// Lloyd state: assignment, kernel distance to the assigned centre, upper bound of the
/// true distance to it, and the lower bounds.
pub(super) struct Lloyd<'a> {
    samples: &'a [f32],
    dim: usize,
    norms: &'a [f32],
    labels: Vec<usize>,
    /// Kernel distance to the assigned centre when last measured (may be stale).
    dist: Vec<f32>,
    upper: Vec<f64>,
    bounds: Bounds,
}

/// Outcome of re-checking one sample.
#[derive(Clone, Copy)]
enum Recheck {
    Same,
    Changed,
    /// Too many candidate centres: re-measure the row against all centres.
    Full,
}

impl<'a> Lloyd<'a> {
    pub(super) fn new(
        samples: &'a [f32],
        dim: usize,
        norms: &'a [f32],
        centroids: &Centroids,
        use_bounds: bool,
    ) -> Self {
        let n = norms.len();
        let k = centroids.len();
        let bounds = if !use_bounds {
            Bounds::Full
        } else if dim < HIGH_DIM {
            Bounds::Hamerly {
                second: vec![0.0; n],
            }
        } else if n.saturating_mul(k) <= MAX_BOUND_ENTRIES {
            Bounds::Elkan {
                lower: vec![0.0; n * k],
                cum: vec![0.0; k],
            }
        } else {
            Bounds::Full
        };
        let mut s = Self {
            samples,
            dim,
            norms,
            labels: vec![0; n],
            dist: vec![0.0; n],
            upper: vec![0.0; n],
            bounds,
        };
        let all: Vec<usize> = (0..n).collect();
        s.measure_rows(centroids, &all);
        s
    }

    /// Kernel of the assignment: squared distance, bit-identical to [`distance`] below
    /// [`HIGH_DIM`] (all coordinates fall in the lane kernel's sequential tail).
    #[inline]
    pub(super) fn kernel(x: &[f32], c: &[f32]) -> f32 {
        sq_dist_fast(x, c)
    }

    /// Bound on `|kernel - true squared distance|` for sample `i` (see [`self_err`]).
    #[inline]
    pub(super) fn err(&self, i: usize, centroids: &Centroids) -> f64 {
        self_err(self.dim, self.norms[i], centroids)
    }

    pub(super) fn row(&self, i: usize) -> &'a [f32] {
        &self.samples[i * self.dim..(i + 1) * self.dim]
    }

    /// Measures `rows` against every centre and resets their bounds; returns whether any
    /// label changed.
    pub(super) fn measure_rows(&mut self, centroids: &Centroids, rows: &[usize]) -> bool {
        if rows.is_empty() {
            return false;
        }
        if self.dim < HIGH_DIM {
            return self.measure_rows_blocked(centroids, rows);
        }
        let dim = self.dim;
        let k = centroids.len();
        let block_rows = gemm_block_rows(k);
        let scratch_rows = block_rows.min(rows.len());
        let mut gathered = vec![0.0f32; scratch_rows * dim];
        let mut dots = vec![0.0f32; scratch_rows * k];
        let mut changed = false;
        for chunk in rows.chunks(block_rows) {
            let m = chunk.len();
            for (dst, &i) in gathered.chunks_exact_mut(dim).zip(chunk) {
                dst.copy_from_slice(self.row(i));
            }
            gemm_abt(
                &gathered[..m * dim],
                m,
                dim,
                &centroids.data,
                k,
                &mut dots[..m * k],
            );
            let results: Vec<(usize, f32)> = dots[..m * k]
                .par_chunks_mut(k)
                .zip(chunk.par_iter())
                .map(|(g, &i)| {
                    let x = self.row(i);
                    let xn = self.norms[i];
                    for (gj, &cn) in g.iter_mut().zip(&centroids.sq_norms) {
                        *gj = xn - 2.0 * *gj + cn;
                    }
                    let limit = min_fast(g) + centroids.margin(xn + centroids.max_sq_norm);
                    let mut best = (0usize, f32::INFINITY);
                    for (j, &v) in g.iter().enumerate() {
                        if v <= limit {
                            let d = Self::kernel(x, centroids.row(j));
                            if d < best.1 {
                                best = (j, d);
                            }
                        }
                    }
                    best
                })
                .collect();
            if let Bounds::Elkan { lower, cum } = &mut self.bounds {
                // Rows are distinct, so their bound rows can be written in parallel.
                let mut rows_of: Vec<(usize, &mut [f32])> = Vec::with_capacity(m);
                let mut rest: &mut [f32] = lower;
                let mut base = 0usize;
                for &i in chunk {
                    let (_, tail) = rest.split_at_mut((i - base) * k);
                    let (mine, tail) = tail.split_at_mut(k);
                    rows_of.push((i, mine));
                    rest = tail;
                    base = i + 1;
                }
                // In f32: sqrt(max(0, v - e)) + cum, shrunk to stay below the true bound.
                let err: Vec<f32> = chunk
                    .iter()
                    .map(|&i| f32_up(self_err(dim, self.norms[i], centroids)))
                    .collect();
                let cum_down: Vec<f32> = cum
                    .iter()
                    .map(|&c| f32_down(c * (1.0 - BOUND_SLACK)))
                    .collect();
                rows_of
                    .into_par_iter()
                    .zip(dots[..m * k].par_chunks(k))
                    .zip(err.par_iter())
                    .for_each(|(((_, lrow), g), &e)| {
                        for ((l, &v), &c) in lrow.iter_mut().zip(g).zip(&cum_down) {
                            *l = ((v - e).max(0.0).sqrt() * SHRINK + c) * SHRINK;
                        }
                    });
            }
            for (&i, (j, d)) in chunk.iter().zip(results) {
                changed |= self.labels[i] != j;
                self.labels[i] = j;
                self.dist[i] = d;
                self.upper[i] = upper_from(d, self.err(i, centroids));
            }
        }
        changed
    }

    /// Low-dimensional rows: exact blocked kernel with the two smallest distances.
    pub(super) fn measure_rows_blocked(&mut self, centroids: &Centroids, rows: &[usize]) -> bool {
        let results: Vec<(usize, f32, f32)> = rows
            .par_iter()
            .map(|&i| centroids.nearest2_l2(self.row(i)))
            .collect();
        let mut changed = false;
        for (&i, (j, d, second)) in rows.iter().zip(results) {
            let e = self.err(i, centroids);
            changed |= self.labels[i] != j;
            self.labels[i] = j;
            self.dist[i] = d;
            self.upper[i] = upper_from(d, e);
            if let Bounds::Hamerly { second: s } = &mut self.bounds {
                s[i] = lower_from(second, e);
            }
        }
        changed
    }

    /// Re-assigns every sample after the centres moved by `shifts`; returns whether any
    /// label changed.
    pub(super) fn reassign(&mut self, centroids: &Centroids, shifts: &[f64]) -> bool {
        let k = centroids.len();
        let n = self.labels.len();
        let dim = self.dim;
        let samples = self.samples;
        let norms = self.norms;
        let outcome: Vec<Recheck> = match &mut self.bounds {
            Bounds::Full => vec![Recheck::Full; n],
            Bounds::Elkan { lower, cum } => {
                for (c, s) in cum.iter_mut().zip(shifts) {
                    *c += s;
                }
                let cum_up: Vec<f32> = cum
                    .iter()
                    .map(|&c| f32_up(c * (1.0 + 2.0 * BOUND_SLACK)))
                    .collect();
                let cum: &[f64] = cum;
                let max_evals = (k / 8).max(16);
                lower
                    .par_chunks_mut(k)
                    .zip(self.labels.par_iter_mut())
                    .zip(self.dist.par_iter_mut())
                    .zip(self.upper.par_iter_mut())
                    .enumerate()
                    .map_init(Vec::new, |viol, (i, (((lrow, label), dist), upper))| {
                        let x = &samples[i * dim..(i + 1) * dim];
                        let e = self_err(dim, norms[i], centroids);
                        let a = *label;
                        *upper = (*upper + shifts[a]) * (1.0 + BOUND_SLACK);
                        let reach =
                            |u: f64| f32_up((u * u + 2.0 * e).sqrt() * (1.0 + 2.0 * BOUND_SLACK));
                        let mut up = reach(*upper);
                        viol.clear();
                        for (j, (&l, &c)) in lrow.iter().zip(&cum_up).enumerate() {
                            if l <= (up + c) * GROW && j != a {
                                viol.push(j);
                            }
                        }
                        if viol.is_empty() {
                            return Recheck::Same;
                        }
                        let da = Self::kernel(x, centroids.row(a));
                        *dist = da;
                        *upper = upper_from(da, e);
                        up = reach(*upper);
                        viol.retain(|&j| lrow[j] <= (up + cum_up[j]) * GROW);
                        if viol.is_empty() {
                            return Recheck::Same;
                        }
                        if viol.len() > max_evals {
                            return Recheck::Full;
                        }
                        let mut best = (a, da);
                        for &j in viol.iter() {
                            let d = Self::kernel(x, centroids.row(j));
                            lrow[j] = f32_down((lower_from(d, e) + cum[j]) * (1.0 - BOUND_SLACK));
                            if d < best.1 || (d == best.1 && j < best.0) {
                                best = (j, d);
                            }
                        }
                        if best.0 == a {
                            return Recheck::Same;
                        }
                        lrow[a] = f32_down((lower_from(da, e) + cum[a]) * (1.0 - BOUND_SLACK));
                        *label = best.0;
                        *dist = best.1;
                        *upper = upper_from(best.1, e);
                        Recheck::Changed
                    })
                    .collect()
            }
            Bounds::Hamerly { second } => {
                let (mut top, mut top_i, mut next) = (0.0f64, 0usize, 0.0f64);
                for (j, &s) in shifts.iter().enumerate() {
                    if s > top {
                        next = top;
                        top = s;
                        top_i = j;
                    } else if s > next {
                        next = s;
                    }
                }
                second
                    .par_iter_mut()
                    .zip(self.labels.par_iter())
                    .zip(self.dist.par_iter_mut())
                    .zip(self.upper.par_iter_mut())
                    .enumerate()
                    .map(|(i, (((s, &a), dist), upper))| {
                        let e = self_err(dim, norms[i], centroids);
                        let other = if a == top_i { next } else { top };
                        *s = *s - other * (1.0 + BOUND_SLACK) - BOUND_SLACK * s.abs();
                        *upper = (*upper + shifts[a]) * (1.0 + BOUND_SLACK);
                        let reach = |u: f64| (u * u + 2.0 * e).sqrt() * (1.0 + 2.0 * BOUND_SLACK);
                        if *s > reach(*upper) {
                            return Recheck::Same;
                        }
                        let da = Self::kernel(&samples[i * dim..(i + 1) * dim], centroids.row(a));
                        *dist = da;
                        *upper = upper_from(da, e);
                        if *s > reach(*upper) {
                            Recheck::Same
                        } else {
                            Recheck::Full
                        }
                    })
                    .collect()
            }
        };
        let mut changed = outcome.iter().any(|o| matches!(o, Recheck::Changed));
        let full: Vec<usize> = outcome
            .iter()
            .enumerate()
            .filter_map(|(i, o)| matches!(o, Recheck::Full).then_some(i))
            .collect();
        changed |= self.measure_rows(centroids, &full);
        changed
    }

    /// Re-measures the kernel distance of every sample to its assigned centre.
    pub(super) fn refresh_distances(&mut self, centroids: &Centroids) {
        let dim = self.dim;
        let samples = self.samples;
        self.dist
            .par_iter_mut()
            .zip(self.labels.par_iter())
            .enumerate()
            .for_each(|(i, (d, &a))| {
                *d = Self::kernel(&samples[i * dim..(i + 1) * dim], centroids.row(a))
            });
    }

    /// New centres: means of the assigned samples, empty clusters relocated to the
    /// samples farthest from their centres.
    pub(super) fn update_centres(&mut self, centroids: &Centroids) -> Vec<f32> {
        let (samples, dim) = (self.samples, self.dim);
        let k = centroids.len();
        let mut labels = self.labels.clone();
        let mut counts = vec![0usize; k];
        for &l in &labels {
            counts[l] += 1;
        }
        let empty: Vec<usize> = (0..k).filter(|&c| counts[c] == 0).collect();
        if !empty.is_empty() {
            self.refresh_distances(centroids);
            // Farthest samples first, ties to the lowest index.
            let mut order: Vec<usize> = (0..labels.len()).collect();
            let dist = &self.dist;
            order.sort_by(|&a, &b| dist[b].total_cmp(&dist[a]).then(a.cmp(&b)));
            let mut far = order.into_iter();
            for &e in &empty {
                for s in far.by_ref() {
                    let old = labels[s];
                    if counts[old] > 1 {
                        counts[old] -= 1;
                        counts[e] = 1;
                        labels[s] = e;
                        break;
                    }
                }
            }
        }
        // Counting sort of sample indices by cluster (stable: index order within a cluster).
        let mut offsets = vec![0usize; k + 1];
        for &l in &labels {
            offsets[l + 1] += 1;
        }
        for c in 0..k {
            offsets[c + 1] += offsets[c];
        }
        let mut cursor = offsets.clone();
        let mut members = vec![0usize; labels.len()];
        for (s, &l) in labels.iter().enumerate() {
            members[cursor[l]] = s;
            cursor[l] += 1;
        }
        let mut out = vec![0.0f32; k * dim];
        out.par_chunks_mut(dim).enumerate().for_each_init(
            || vec![0.0f64; dim],
            |acc, (c, centre)| {
                let mine = &members[offsets[c]..offsets[c + 1]];
                if mine.is_empty() {
                    // Only if there were more empty clusters than movable samples.
                    centre.copy_from_slice(centroids.row(c));
                    return;
                }
                acc.fill(0.0);
                for &s in mine {
                    for (a, &v) in acc.iter_mut().zip(&samples[s * dim..(s + 1) * dim]) {
                        *a += f64::from(v);
                    }
                }
                let count = mine.len() as f64;
                for (o, a) in centre.iter_mut().zip(acc.iter()) {
                    *o = (a / count) as f32;
                }
            },
        );
        out
    }
}

/// Bound on `|kernel - true squared distance|` of a sample of squared norm `norm` to any
/// centre, which also bounds the GEMM filter's error: `4 (d + 8) u (|x|^2 + max |c|^2)`,
/// twice the derived worst case.
#[inline]
pub(super) fn self_err(dim: usize, norm: f32, centroids: &Centroids) -> f64 {
    4.0 * (dim + 8) as f64
        * f64::from(UNIT_ROUNDOFF)
        * (f64::from(norm) + f64::from(centroids.max_sq_norm))
}

/// State of the lazy k-means++ seeding.
pub(super) struct Seeding<'a> {
    pub(super) samples: &'a [f32],
    pub(super) dim: usize,
    pub(super) norms: &'a [f32],
    /// Squared distance (lane-wise kernel) of each sample to the nearest folded-in seed.
    pub(super) closest: Vec<f32>,
    /// Inclusive prefix sums of `closest` in `f64`.
    pub(super) prefix: Vec<f64>,
    /// Seeds chosen but not yet folded into `closest`.
    pub(super) pending: Vec<usize>,
}

impl Seeding<'_> {
    pub(super) fn row(&self, i: usize) -> &[f32] {
        &self.samples[i * self.dim..(i + 1) * self.dim]
    }

    pub(super) fn total(&self) -> f64 {
        self.prefix.last().copied().unwrap_or(0.0)
    }

    /// Distance of sample `i` to the nearest seed, pending seeds included.
    pub(super) fn current(&self, i: usize) -> f32 {
        let x = self.row(i);
        self.pending
            .iter()
            .fold(self.closest[i], |m, &p| m.min(sq_dist_fast(x, self.row(p))))
    }

    /// Folds the pending seeds into `closest` and rebuilds the prefix sums.
    pub(super) fn refresh(&mut self) {
        let dim = self.dim;
        let samples = self.samples;
        let pending = std::mem::take(&mut self.pending);
        if pending.is_empty() {
            return;
        }
        let seeds: Vec<f32> = pending
            .iter()
            .flat_map(|&p| self.row(p).iter().copied())
            .collect();
        let seed_norms: Vec<f32> = pending.iter().map(|&p| self.norms[p]).collect();
        let max_seed_norm = seed_norms.iter().fold(0.0f32, |m, &v| m.max(v));
        let p = pending.len();
        let terms = (dim + 8) as f32;
        if p >= GEMM_MIN_PENDING && dim >= GEMM_MIN_DIM {
            let rows = samples.len() / dim;
            let block_rows = (GEMM_BLOCK_ROWS * 64 / p).clamp(64, 16 * 1024);
            let mut dots = vec![0.0f32; block_rows.min(rows) * p];
            for start in (0..rows).step_by(block_rows) {
                let end = (start + block_rows).min(rows);
                let m = end - start;
                let block = &samples[start * dim..end * dim];
                let g = &mut dots[..m * p];
                gemm_abt(block, m, dim, &seeds, p, g);
                self.closest[start..end]
                    .par_iter_mut()
                    .zip(g.par_chunks(p))
                    .zip(block.par_chunks_exact(dim))
                    .zip(self.norms[start..end].par_iter())
                    .for_each(|(((c, g), x), &xn)| {
                        // A filtered value can only beat `c` by more than its error bound
                        // if the exact one does; re-measure all others that might.
                        let margin = MARGIN_FACTOR * terms * UNIT_ROUNDOFF * (xn + max_seed_norm)
                            + terms * f32::MIN_POSITIVE;
                        for (j, (&gj, &sn)) in g.iter().zip(&seed_norms).enumerate() {
                            if xn - 2.0 * gj + sn <= *c + margin {
                                let exact = sq_dist_fast(x, &seeds[j * dim..(j + 1) * dim]);
                                if exact < *c {
                                    *c = exact;
                                }
                            }
                        }
                    });
            }
        } else {
            self.closest
                .par_iter_mut()
                .zip(samples.par_chunks_exact(dim))
                .for_each(|(c, x)| {
                    for s in seeds.chunks_exact(dim) {
                        let exact = sq_dist_fast(x, s);
                        if exact < *c {
                            *c = exact;
                        }
                    }
                });
        }
        let mut run = 0.0f64;
        for (pre, &c) in self.prefix.iter_mut().zip(&self.closest) {
            run += f64::from(c);
            *pre = run;
        }
    }
}

impl Seeding<'_> {
    /// Draws the next seed with probability proportional to its current distance to the
    /// nearest seed (pending seeds included): proposals from the possibly lagging
    /// `closest`, accepted with probability `current / lagging`.
    pub(super) fn draw(&mut self, rng: &mut impl Rng) -> usize {
        let n = self.closest.len();
        let mut rejections = 0;
        loop {
            let total = self.total();
            if total.is_nan() || total <= 0.0 {
                if !self.pending.is_empty() {
                    self.refresh();
                    continue;
                }
                // Every sample coincides with a seed: fewer distinct samples than k.
                return rng.random_range(0..n as u64) as usize;
            }
            let r = rng.random::<f64>() * total;
            let y = self.prefix.partition_point(|&p| p <= r).min(n - 1);
            let lagging = self.closest[y];
            let now = self.current(y);
            let accept: f64 = rng.random();
            if accept * f64::from(lagging) < f64::from(now) {
                return y;
            }
            rejections += 1;
            if rejections >= MAX_REJECTIONS {
                self.refresh();
                rejections = 0;
            }
        }
    }
}

/// Lazy exact k-means++ seeding; returns the sample indices of the `k` seeds.
pub(super) fn seed_plus_plus(
    samples: &[f32],
    dim: usize,
    norms: &[f32],
    k: usize,
    rng: &mut impl Rng,
    progress: &mut dyn FnMut(KMeansProgress),
) -> Vec<usize> {
    let n = norms.len();
    let mut st = Seeding {
        samples,
        dim,
        norms,
        closest: vec![f32::INFINITY; n],
        prefix: vec![0.0; n],
        pending: Vec::new(),
    };
    let first = rng.random_range(0..n as u64) as usize;
    let mut seeds = vec![first];
    st.pending.push(first);
    st.refresh();
    progress(KMeansProgress::Seeding { done: 1, total: k });
    while seeds.len() < k {
        let due = (seeds.len() / REFRESH_DIVISOR).clamp(1, MAX_PENDING);
        if st.pending.len() >= due {
            st.refresh();
        }
        let chosen = st.draw(rng);
        seeds.push(chosen);
        st.pending.push(chosen);
        progress(KMeansProgress::Seeding {
            done: seeds.len(),
            total: k,
        });
    }
    seeds
}
