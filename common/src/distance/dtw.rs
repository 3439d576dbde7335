//! Dynamic time warping (thesis eq. 4.3) and FastDTW (Salvador & Chan 2007) between
//! multivariate time series of possibly different lengths.
//!
//! Exact DTW: `D[0][0] = 0`, `D[i][0] = D[0][j] = inf`,
//! `D[i][j] = c(x_{i-1}, y_{j-1}) + min(D[i-1][j-1], D[i-1][j], D[i][j-1])`, and the
//! distance is `D[n][m]`: the sum of point costs along an optimal warping path, with no
//! window and no normalisation. The point cost `c` is [`PointMetric::L1`] or
//! [`PointMetric::L2`], summed over coordinates in order. The distance alone needs
//! `O(n + m)` memory ([`DtwWorkspace::dtw`]); the warping path needs the whole matrix
//! ([`DtwWorkspace::dtw_with_path`]).
//!
//! The distance runs on SIMD lanes, each row keeping its serial chain
//! `D[i][j-1] -> D[i][j]`: the columns are cut into 16 bands (two vectors of 8
//! `f64` lanes, one band per lane; 8 bands for small inputs), and in step `s` band `b`
//! computes row `s - b` of its columns, left to right, with the point costs in the same
//! loop. A step is thus a plain loop of vector updates, two independent chains in flight,
//! and a band reads its left neighbours `D[i][.]`, `D[i-1][.]` from the last column of
//! the band before it in the previous two steps (a skewed wavefront of at most `n + 15`
//! steps). Each cell still does the textbook operations in the textbook order (cost summed
//! over coordinates in order, then `c + min` of the same three neighbours), so the value
//! is bit for bit that of the plain row loop, on every SIMD level ([`crate::kernels::dispatch::Isa`]).
//! On the 2-core AVX-512 Xeon of `bench/README.md`, two 500 x 4 series take about 1.0 ns
//! per cell with L2 (half of it the `sqrt` of every cell) and 0.45 ns with L1; the former
//! two-row loop took 2.4 to 3.6 ns.
//!
//! FastDTW follows the PyPI `fastdtw` 0.3.4 package step for step, so that its
//! approximate value is reproduced bit for bit: if either series has fewer than
//! `radius + 2` points, exact DTW; otherwise both series are coarsened by averaging
//! consecutive pairs (`(x[2i] + x[2i+1]) / 2`, an odd last point dropped), FastDTW
//! recurses on the coarse pair, the coarse warping path is widened by `radius` cells in
//! every direction, each coarse cell becomes its 2x2 block of fine cells, and DTW is
//! run inside that window. Its path breaks exact ties of `c + D[...]` as the package
//! does: `(i-1, j)` first, then `(i, j-1)`, then the diagonal. The result is the cost of
//! a valid warping path, so it is never below exact DTW, and equals it when
//! `radius + 2 > min(n, m)` (no coarsening at all).
//!
//! All buffers live in a [`DtwWorkspace`]; once grown, repeated calls do not allocate.
//!
//! The thesis aggregates several episodes for DTW by the mean episode (Section 4.2.4,
//! Table 4.1 "Mean of Episodes": the mean of each time step over the episodes, which
//! needs episodes of equal length): [`mean_episode`].

use crate::kernels::dispatch::{Isa, multiversion};

/// Errors of DTW and FastDTW.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum DtwError {
    /// The point dimension is zero.
    #[error("time series need a dimension of at least 1")]
    ZeroDimension,
    /// The flat buffer does not hold a whole number of points.
    #[error("series buffer of {len} values is not a multiple of dimension {dim}")]
    BadShape { len: usize, dim: usize },
    /// A series has no point.
    #[error("time series has no points")]
    Empty,
    /// A coordinate is NaN or infinite.
    #[error("series value {index} is not finite")]
    NotFinite { index: usize },
    /// The two series have different point dimensions.
    #[error("series dimensions differ: {x} and {y}")]
    DimensionMismatch { x: usize, y: usize },
    /// FastDTW's window does not reach the last cell (radius 0 with an odd length: the
    /// dropped last point is never covered; `fastdtw` 0.3.4 raises here too).
    #[error("FastDTW window of radius {radius} does not reach the end of the series")]
    WindowMissesEnd { radius: usize },
    /// The mean of no episode was asked for.
    #[error("no episode to average")]
    NoEpisodes,
    /// Episodes to average differ in length or dimension.
    #[error(
        "episode {episode} has {len} points of dimension {dim}, expected {expected_len} of {expected_dim}"
    )]
    EpisodeShape {
        episode: usize,
        len: usize,
        dim: usize,
        expected_len: usize,
        expected_dim: usize,
    },
}

/// The cost of matching two points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PointMetric {
    /// `sum_k |a_k - b_k|` (the thesis's Figure 4.2, `fastdtw`'s `dist=1`).
    L1,
    /// `sqrt(sum_k (a_k - b_k)^2)` (`fastdtw`'s `dist=2`).
    L2,
}

impl PointMetric {
    /// The cost of matching `a` with `b` (equal lengths), coordinates summed in order.
    #[inline]
    pub fn cost(self, a: &[f64], b: &[f64]) -> f64 {
        match self {
            Self::L1 => a.iter().zip(b).fold(0.0, |s, (x, y)| s + (x - y).abs()),
            Self::L2 => a
                .iter()
                .zip(b)
                .fold(0.0, |s, (x, y)| {
                    let d = x - y;
                    s + d * d
                })
                .sqrt(),
        }
    }
}

/// A validated, borrowed time series: `len` points of dimension `dim`, row-major.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Series<'a> {
    data: &'a [f64],
    dim: usize,
}

impl<'a> Series<'a> {
    /// Wraps `data` (row-major, `points x dim`); needs at least one point and finite
    /// values.
    pub fn new(data: &'a [f64], dim: usize) -> Result<Self, DtwError> {
        if dim == 0 {
            return Err(DtwError::ZeroDimension);
        }
        if !data.len().is_multiple_of(dim) {
            return Err(DtwError::BadShape {
                len: data.len(),
                dim,
            });
        }
        if data.is_empty() {
            return Err(DtwError::Empty);
        }
        if let Some(index) = data.iter().position(|v| !v.is_finite()) {
            return Err(DtwError::NotFinite { index });
        }
        Ok(Self { data, dim })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Always false: a series has at least one point.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Point dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The flat row-major values.
    pub fn data(&self) -> &'a [f64] {
        self.data
    }

    /// Point `i` (panics if out of range, like slice indexing).
    pub fn point(&self, i: usize) -> &'a [f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
}

fn check_dims(x: &Series<'_>, y: &Series<'_>) -> Result<(), DtwError> {
    if x.dim != y.dim {
        return Err(DtwError::DimensionMismatch { x: x.dim, y: y.dim });
    }
    Ok(())
}

/// Runs `$body` with `$cost` bound to the point cost of `$metric` in dimension `$dim`:
/// unrolled for dimensions 1 to 8, generic above. All variants sum in coordinate order, so
/// they give the same bits as [`PointMetric::cost`].
macro_rules! with_cost {
    ($metric:expr, $dim:expr, $cost:ident => $body:expr) => {
        match ($metric, $dim) {
            (PointMetric::L1, 1) => {
                let $cost = fixed_cost::<1, false>;
                $body
            }
            (PointMetric::L1, 2) => {
                let $cost = fixed_cost::<2, false>;
                $body
            }
            (PointMetric::L1, 3) => {
                let $cost = fixed_cost::<3, false>;
                $body
            }
            (PointMetric::L1, 4) => {
                let $cost = fixed_cost::<4, false>;
                $body
            }
            (PointMetric::L1, 5) => {
                let $cost = fixed_cost::<5, false>;
                $body
            }
            (PointMetric::L1, 6) => {
                let $cost = fixed_cost::<6, false>;
                $body
            }
            (PointMetric::L1, 7) => {
                let $cost = fixed_cost::<7, false>;
                $body
            }
            (PointMetric::L1, 8) => {
                let $cost = fixed_cost::<8, false>;
                $body
            }
            (PointMetric::L2, 1) => {
                let $cost = fixed_cost::<1, true>;
                $body
            }
            (PointMetric::L2, 2) => {
                let $cost = fixed_cost::<2, true>;
                $body
            }
            (PointMetric::L2, 3) => {
                let $cost = fixed_cost::<3, true>;
                $body
            }
            (PointMetric::L2, 4) => {
                let $cost = fixed_cost::<4, true>;
                $body
            }
            (PointMetric::L2, 5) => {
                let $cost = fixed_cost::<5, true>;
                $body
            }
            (PointMetric::L2, 6) => {
                let $cost = fixed_cost::<6, true>;
                $body
            }
            (PointMetric::L2, 7) => {
                let $cost = fixed_cost::<7, true>;
                $body
            }
            (PointMetric::L2, 8) => {
                let $cost = fixed_cost::<8, true>;
                $body
            }
            (metric, _) => {
                let $cost = |a: &[f64], b: &[f64]| metric.cost(a, b);
                $body
            }
        }
    };
}

/// [`PointMetric::cost`] for points of exactly `D` coordinates (L2 if `L2`, else L1).
#[inline(always)]
fn fixed_cost<const D: usize, const L2: bool>(a: &[f64], b: &[f64]) -> f64 {
    let (a, b) = (&a[..D], &b[..D]);
    let mut s = 0.0;
    for k in 0..D {
        let t = a[k] - b[k];
        s += if L2 { t * t } else { t.abs() };
    }
    if L2 { s.sqrt() } else { s }
}

/// Lanes of one vector of the exact-DTW kernel (one AVX-512 register of `f64`).
const LANES: usize = 8;
type Lanes = [f64; LANES];

/// Buffers of the exact-DTW kernel [`bands`] (`B` bands of `w` columns).
#[derive(Debug, Clone, Default)]
struct BandBuffers {
    /// `x` coordinate-major and reversed, between `B` inf points on either side.
    x_rev: Vec<f64>,
    /// `y` as `[column in band][coordinate][band]`, zero past the last column.
    y_bands: Vec<f64>,
    /// Every band's latest row of `D`, as `[column in band][band]`.
    rows: Vec<f64>,
    /// Every band's point of `x` in the current step, as `[coordinate][band]`.
    x_step: Vec<f64>,
}

/// `|a - b|` (or `(a - b)^2` if `L2`) lane by lane.
#[inline(always)]
fn term<const L2: bool>(a: &Lanes, b: &Lanes) -> Lanes {
    let mut out = [0.0; LANES];
    for l in 0..LANES {
        let t = a[l] - b[l];
        out[l] = if L2 { t * t } else { t.abs() };
    }
    out
}

/// `f64::min` for the kernel's values, which are never NaN (finite inputs, inf padding,
/// sums of non-negative terms) nor `-0.0`; a single `minpd` where `f64::min` also needs
/// a NaN fix-up.
#[inline(always)]
fn min(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// Exact DTW `D[n][m]` (see the module docs): the columns are cut into `B = 8 K` bands
/// of `w = ceil(m / B)` columns, band `b` being lane `b % 8` of vector `b / 8`. In step
/// `s`, band `b` computes row `s - b` of its columns from left to right, taking
/// `D[i][b w]` and `D[i-1][b w]` from band `b - 1`'s last column of the previous two
/// steps. Bands outside the matrix meet inf points of `x` (rows before 1 or after `n`:
/// inf costs and values, like `D[0][j]`) or zero points of `y` (columns after `m`, which
/// no cell up to column `m` reads). With `D > 0` the dimension is the constant `D`.
#[inline(always)]
fn bands<const K: usize, const D: usize, const L2: bool>(
    buf: &mut BandBuffers,
    x: Series<'_>,
    y: Series<'_>,
) -> f64 {
    debug_assert!(D == 0 || x.dim == D);
    let inf = f64::INFINITY;
    let (n, m, d) = (x.len(), y.len(), if D > 0 { D } else { x.dim });
    let nb = LANES * K;
    let w = m.div_ceil(nb);
    // Point i of x at `n + nb - i`, so that band b reads `n + nb - s + b` in step s.
    let lx = n + 2 * nb;
    buf.x_rev.clear();
    buf.x_rev.resize(d * lx, inf);
    for (i, point) in x.data.chunks_exact(d).enumerate() {
        for (k, &v) in point.iter().enumerate() {
            buf.x_rev[k * lx + n + nb - i] = v;
        }
    }
    buf.y_bands.clear();
    buf.y_bands.resize(w * d * nb, 0.0);
    for (col, point) in y.data.chunks_exact(d).enumerate() {
        let (band, j) = (col / w, col % w);
        for (k, &v) in point.iter().enumerate() {
            buf.y_bands[(j * d + k) * nb + band] = v;
        }
    }
    buf.rows.clear();
    buf.rows.resize(w * nb, inf);
    buf.x_step.clear();
    buf.x_step.resize(d * nb, 0.0);
    let x_rev = &buf.x_rev[..];
    let (y_bands, _) = buf.y_bands.as_chunks::<LANES>();
    let (rows, _) = buf.rows.as_chunks_mut::<LANES>();
    let (x_step, _) = buf.x_step.as_chunks_mut::<LANES>();
    // D[n][m] is column `last_j` of band `last_band`, whose row n is step n - 1 + last_band.
    let last_band = (m - 1) / w;
    let last_j = m - 1 - last_band * w;
    // Per band: its last column in the previous step, and its `D[i][b w]` of the previous
    // step, which is `D[i-1][b w]` now (`D[0][0] = 0` for band 0's first row).
    let mut last = [[inf; LANES]; K];
    let mut left_before = [[inf; LANES]; K];
    left_before[0][0] = 0.0;
    for s in 0..n + last_band {
        // This step's point of x for every band: in registers if D is fixed.
        let at = n + nb - s;
        let mut xs = [[[0.0; LANES]; K]; D];
        for k in 0..d {
            for q in 0..K {
                let v: Lanes = x_rev[k * lx + at + LANES * q..][..LANES]
                    .try_into()
                    .unwrap();
                if D > 0 {
                    xs[k][q] = v;
                } else {
                    x_step[k * K + q] = v;
                }
            }
        }
        // `D[i][b w]`: band b - 1's last column of the previous step, one lane over.
        let mut left: [Lanes; K] = std::array::from_fn(|q| {
            let carry = if q == 0 { inf } else { last[q - 1][LANES - 1] };
            std::array::from_fn(|l| if l == 0 { carry } else { last[q][l - 1] })
        });
        let mut diag = std::mem::replace(&mut left_before, left);
        for (yj, row) in y_bands.chunks_exact(d * K).zip(rows.chunks_exact_mut(K)) {
            // Point costs, coordinates summed in order (the first term is never -0.0,
            // so starting from it gives the bits of `0.0 + ...`).
            let mut c = [[0.0; LANES]; K];
            if D > 0 {
                for (q, c) in c.iter_mut().enumerate() {
                    for k in 0..D {
                        let t = term::<L2>(&xs[k][q], &yj[k * K + q]);
                        for l in 0..LANES {
                            c[l] = if k == 0 { t[l] } else { c[l] + t[l] };
                        }
                    }
                }
            } else {
                // Coordinates outermost: `K` independent sums in flight.
                for q in 0..K {
                    c[q] = term::<L2>(&x_step[q], &yj[q]);
                }
                for k in 1..d {
                    for q in 0..K {
                        let t = term::<L2>(&x_step[k * K + q], &yj[k * K + q]);
                        for l in 0..LANES {
                            c[q][l] += t[l];
                        }
                    }
                }
            }
            for q in 0..K {
                if L2 {
                    for v in &mut c[q] {
                        *v = v.sqrt();
                    }
                }
                let up = row[q];
                let mut new = [0.0; LANES];
                for l in 0..LANES {
                    new[l] = c[q][l] + min(min(up[l], diag[q][l]), left[q][l]);
                }
                row[q] = new;
                diag[q] = up;
                left[q] = new;
            }
        }
        last = left;
    }
    rows[last_j * K + last_band / LANES][last_band % LANES]
}

multiversion! {
    /// [`bands`] compiled for the SIMD level `isa`, with `vectors` (1 or 2) vectors of
    /// bands and the dimension fixed for dimensions 1 to 4 (any dimension works).
    fn bands_on(
        buf: &mut BandBuffers,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
        vectors: usize,
    ) -> f64 {
        all => match vectors {
            1 => bands_for::<1>(buf, x, y, metric),
            _ => bands_for::<2>(buf, x, y, metric),
        }
    }
}

/// [`bands`] with `K` vectors, the metric and small dimensions as constants.
#[inline(always)]
fn bands_for<const K: usize>(
    buf: &mut BandBuffers,
    x: Series<'_>,
    y: Series<'_>,
    metric: PointMetric,
) -> f64 {
    match (metric, x.dim) {
        (PointMetric::L1, 1) => bands::<K, 1, false>(buf, x, y),
        (PointMetric::L1, 2) => bands::<K, 2, false>(buf, x, y),
        (PointMetric::L1, 3) => bands::<K, 3, false>(buf, x, y),
        (PointMetric::L1, 4) => bands::<K, 4, false>(buf, x, y),
        (PointMetric::L1, _) => bands::<K, 0, false>(buf, x, y),
        (PointMetric::L2, 1) => bands::<K, 1, true>(buf, x, y),
        (PointMetric::L2, 2) => bands::<K, 2, true>(buf, x, y),
        (PointMetric::L2, 3) => bands::<K, 3, true>(buf, x, y),
        (PointMetric::L2, 4) => bands::<K, 4, true>(buf, x, y),
        (PointMetric::L2, _) => bands::<K, 0, true>(buf, x, y),
    }
}

/// Moves of the FastDTW matrix, in `fastdtw`'s order of preference.
const UP: u8 = 0;
const LEFT: u8 = 1;
const DIAG: u8 = 2;

/// Reusable buffers of DTW and FastDTW.
#[derive(Debug, Clone, Default)]
pub struct DtwWorkspace {
    /// Exact DTW's buffers.
    bands: BandBuffers,
    /// The full matrix of [`DtwWorkspace::dtw_with_path`].
    matrix: Vec<f64>,
    /// Coarsened series of levels 1.. for x and y, concatenated.
    coarse_x: Vec<f64>,
    coarse_y: Vec<f64>,
    /// Per level: (offset in coarse_x, len x, offset in coarse_y, len y).
    levels: Vec<(usize, usize, usize, usize)>,
    /// Window of the current level: per row the column range `[lo, hi)` and the offset
    /// of its first cell in `cells`.
    rows: Vec<(usize, usize, usize)>,
    cells: Vec<f64>,
    moves: Vec<u8>,
    /// Per coarse row, the first and last column of the coarse path.
    row_span: Vec<(usize, usize)>,
    path: Vec<(usize, usize)>,
}

impl DtwWorkspace {
    /// An empty workspace; it grows to the largest problem it has seen.
    pub fn new() -> Self {
        Self::default()
    }

    /// Exact DTW distance `D[n][m]`, by the band kernel of the module docs (`O(n + m)`
    /// memory).
    pub fn dtw(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
    ) -> Result<f64, DtwError> {
        check_dims(&x, &y)?;
        // Two vectors (16 bands) hide the latency of the row recurrence; one is enough
        // for small problems, where the 16-step ramp and the padding would dominate.
        let vectors = if y.len() >= 128 && x.len() >= 64 {
            2
        } else {
            1
        };
        Ok(bands_on(
            Isa::detect(),
            &mut self.bands,
            x,
            y,
            metric,
            vectors,
        ))
    }

    /// Exact DTW distance and an optimal warping path: 0-based `(i, j)` pairs from
    /// `(0, 0)` to `(n-1, m-1)`, backtracking from `D[n][m]` and preferring on exact ties
    /// of `D` the diagonal, then `(i-1, j)`, then `(i, j-1)`. Needs `(n+1)(m+1)` f64.
    pub fn dtw_with_path(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
        path: &mut Vec<(usize, usize)>,
    ) -> Result<f64, DtwError> {
        check_dims(&x, &y)?;
        let (n, m, d) = (x.len(), y.len(), x.dim);
        let w = m + 1;
        self.matrix.clear();
        self.matrix.resize((n + 1) * w, f64::INFINITY);
        self.matrix[0] = 0.0;
        for (i, a) in x.data.chunks_exact(d).enumerate() {
            let (above, below) = self.matrix.split_at_mut((i + 1) * w);
            let prev = &above[i * w..];
            let curr = &mut below[..w];
            let mut left = f64::INFINITY;
            for (j, b) in y.data.chunks_exact(d).enumerate() {
                let value = metric.cost(a, b) + prev[j].min(prev[j + 1]).min(left);
                curr[j + 1] = value;
                left = value;
            }
        }
        path.clear();
        let (mut i, mut j) = (n, m);
        loop {
            path.push((i - 1, j - 1));
            if i == 1 && j == 1 {
                break;
            }
            let diag = self.matrix[(i - 1) * w + j - 1];
            let up = self.matrix[(i - 1) * w + j];
            let left = self.matrix[i * w + j - 1];
            if diag <= up && diag <= left {
                (i, j) = (i - 1, j - 1);
            } else if up <= left {
                i -= 1;
            } else {
                j -= 1;
            }
        }
        path.reverse();
        Ok(self.matrix[n * w + m])
    }

    /// FastDTW distance with the given radius, as `fastdtw.fastdtw(x, y, radius, dist)`
    /// of `fastdtw` 0.3.4 computes it.
    pub fn fastdtw(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
        radius: usize,
    ) -> Result<f64, DtwError> {
        self.fastdtw_inner(x, y, metric, radius, None)
    }

    /// FastDTW distance and its warping path (0-based pairs from `(0, 0)` to
    /// `(n-1, m-1)`, `fastdtw`'s tie rule: `(i-1, j)`, then `(i, j-1)`, then diagonal).
    pub fn fastdtw_with_path(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
        radius: usize,
        path: &mut Vec<(usize, usize)>,
    ) -> Result<f64, DtwError> {
        self.fastdtw_inner(x, y, metric, radius, Some(path))
    }

    fn fastdtw_inner(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        metric: PointMetric,
        radius: usize,
        out_path: Option<&mut Vec<(usize, usize)>>,
    ) -> Result<f64, DtwError> {
        check_dims(&x, &y)?;
        let d = x.dim;
        let min_size = radius.saturating_add(2);
        // Build the pyramid: level 0 is the input; level l+1 halves level l while both
        // series of level l have at least `radius + 2` points.
        self.levels.clear();
        self.coarse_x.clear();
        self.coarse_y.clear();
        self.levels.push((0, x.len(), 0, y.len()));
        loop {
            let &(ox, nx, oy, ny) = self.levels.last().unwrap_or(&(0, 0, 0, 0));
            if nx < min_size || ny < min_size {
                break;
            }
            let level = self.levels.len() - 1;
            let new_ox = self.coarse_x.len() / d;
            let new_oy = self.coarse_y.len() / d;
            halve(&mut self.coarse_x, level == 0, x.data, ox, nx, d);
            halve(&mut self.coarse_y, level == 0, y.data, oy, ny, d);
            self.levels.push((new_ox, nx / 2, new_oy, ny / 2));
        }
        let top = self.levels.len() - 1;
        if top == 0 && out_path.is_none() {
            return self.dtw(x, y, metric);
        }
        // The coarse series are read while the window buffers are written.
        let coarse_x = std::mem::take(&mut self.coarse_x);
        let coarse_y = std::mem::take(&mut self.coarse_y);
        let result = self.refine(x, y, &coarse_x, &coarse_y, metric, radius);
        self.coarse_x = coarse_x;
        self.coarse_y = coarse_y;
        let value = result?;
        if let Some(out) = out_path {
            let (_, nx, _, ny) = self.levels[0];
            self.backtrack(nx, ny);
            out.clear();
            out.extend_from_slice(&self.path);
        }
        Ok(value)
    }

    /// Runs the levels of the pyramid from the coarsest to the input; returns the value of
    /// the input level, whose window and moves stay in the workspace.
    fn refine(
        &mut self,
        x: Series<'_>,
        y: Series<'_>,
        coarse_x: &[f64],
        coarse_y: &[f64],
        metric: PointMetric,
        radius: usize,
    ) -> Result<f64, DtwError> {
        let d = x.dim;
        let top = self.levels.len() - 1;
        let mut value = f64::INFINITY;
        for level in (0..=top).rev() {
            let (ox, nx, oy, ny) = self.levels[level];
            let (xs, ys) = if level == 0 {
                (x.data, y.data)
            } else {
                (
                    &coarse_x[ox * d..(ox + nx) * d],
                    &coarse_y[oy * d..(oy + ny) * d],
                )
            };
            if level == top {
                self.rows.clear();
                self.rows.extend((0..nx).map(|i| (0, ny, i * ny)));
            } else {
                self.expand_window(nx, ny, radius)?;
            }
            value = with_cost!(metric, d, cost => self.windowed(xs, ys, d, ny, cost));
            if !value.is_finite() {
                return Err(DtwError::WindowMissesEnd { radius });
            }
            if level > 0 {
                self.backtrack(nx, ny);
            }
        }
        Ok(value)
    }

    /// DTW inside the window `self.rows`, `fastdtw`'s way: each cell takes the first of
    /// `c + D[i-1][j]`, `c + D[i][j-1]`, `c + D[i-1][j-1]` that no later one undercuts.
    /// Returns the last cell's value (inf if it is outside the window).
    fn windowed(
        &mut self,
        xs: &[f64],
        ys: &[f64],
        d: usize,
        ny: usize,
        cost: impl Fn(&[f64], &[f64]) -> f64,
    ) -> f64 {
        let total = self.rows.last().map_or(0, |&(lo, hi, off)| off + hi - lo);
        self.cells.clear();
        self.cells.resize(total, f64::INFINITY);
        self.moves.clear();
        self.moves.resize(total, UP);
        let inf = f64::INFINITY;
        let (rows, cells, moves) = (&self.rows, &mut self.cells, &mut self.moves);
        for (i, (&(lo, hi, off), a)) in rows.iter().zip(xs.chunks_exact(d)).enumerate() {
            let (before, current) = cells.split_at_mut(off);
            let current = &mut current[..hi - lo];
            let current_moves = &mut moves[off..off + hi - lo];
            // Row i-1 of the window (empty above the first row).
            let (plo, phi, above) = match i.checked_sub(1).map(|p| rows[p]) {
                Some((plo, phi, poff)) => (plo, phi, &before[poff..poff + phi - plo]),
                None => (0, 0, &before[..0]),
            };
            let above_at = |j: usize| {
                if (plo..phi).contains(&j) {
                    above[j - plo]
                } else {
                    inf
                }
            };
            let mut left = inf;
            for ((j, out), mv_out) in (lo..hi).zip(current.iter_mut()).zip(current_moves) {
                let c = cost(a, &ys[j * d..(j + 1) * d]);
                let up = above_at(j);
                let diag = match j.checked_sub(1) {
                    Some(jj) => above_at(jj),
                    None if i == 0 => 0.0,
                    None => inf,
                };
                let (mut best, mut mv) = (up + c, UP);
                let l = left + c;
                if l < best {
                    (best, mv) = (l, LEFT);
                }
                let g = diag + c;
                if g < best {
                    (best, mv) = (g, DIAG);
                }
                *out = best;
                *mv_out = mv;
                left = best;
            }
        }
        match self.rows.last() {
            Some(&(lo, hi, off)) if hi == ny && lo < hi => self.cells[off + hi - 1 - lo],
            _ => inf,
        }
    }

    /// Backtracks the windowed matrix from `(nx-1, ny-1)` into `self.path`; the last
    /// cell is finite, so every move stays in the window.
    fn backtrack(&mut self, nx: usize, ny: usize) {
        self.path.clear();
        let (mut i, mut j) = (nx - 1, ny - 1);
        loop {
            self.path.push((i, j));
            if i == 0 && j == 0 {
                break;
            }
            let (lo, _, off) = self.rows[i];
            match self.moves[off + j - lo] {
                UP => i -= 1,
                LEFT => j -= 1,
                _ => (i, j) = (i - 1, j - 1),
            }
        }
        self.path.reverse();
    }

    /// `fastdtw`'s `__expand_window`: the coarse path in `self.path` (of the level with
    /// `nx / 2` by `ny / 2` points), widened by `radius` and mapped to 2x2 blocks, as
    /// per-row column ranges of the `nx` by `ny` level.
    fn expand_window(&mut self, nx: usize, ny: usize, radius: usize) -> Result<(), DtwError> {
        let cnx = self.path.last().map_or(0, |&(i, _)| i + 1);
        self.row_span.clear();
        self.row_span.resize(cnx, (usize::MAX, 0));
        for &(i, j) in &self.path {
            let span = &mut self.row_span[i];
            span.0 = span.0.min(j);
            span.1 = span.1.max(j);
        }
        self.rows.clear();
        let mut start_j = 0usize;
        let mut offset = 0usize;
        for i in 0..nx {
            let ci = i / 2;
            // Coarse rows within `radius` of `ci` that the path visits; the path is
            // monotone, so their columns span [min of the first, max of the last].
            let range = if ci >= cnx.saturating_add(radius) {
                None
            } else {
                let first = ci.saturating_sub(radius).min(cnx - 1);
                let last = ci.saturating_add(radius).min(cnx - 1);
                let jmin = self.row_span[first].0.saturating_sub(radius);
                let jmax = self.row_span[last].1.saturating_add(radius);
                let lo = (2 * jmin).max(start_j);
                let hi = jmax.saturating_mul(2).saturating_add(2).min(ny);
                (lo < hi).then_some((lo, hi))
            };
            let Some((lo, hi)) = range else {
                // fastdtw 0.3.4 fails here as well (no cell, no start for the next row).
                return Err(DtwError::WindowMissesEnd { radius });
            };
            self.rows.push((lo, hi, offset));
            offset += hi - lo;
            start_j = lo;
        }
        Ok(())
    }
}

/// Appends the pairwise means of the `n` points of dimension `d` at point offset `off` of
/// either the input (`from_input`) or `buf` itself.
fn halve(buf: &mut Vec<f64>, from_input: bool, input: &[f64], off: usize, n: usize, d: usize) {
    for i in 0..n / 2 {
        for k in 0..d {
            let (a, b) = if from_input {
                (input[(2 * i) * d + k], input[(2 * i + 1) * d + k])
            } else {
                (buf[(off + 2 * i) * d + k], buf[(off + 2 * i + 1) * d + k])
            };
            buf.push((a + b) / 2.0);
        }
    }
}

/// Exact DTW distance with a temporary workspace (use [`DtwWorkspace::dtw`] in loops).
pub fn dtw(x: Series<'_>, y: Series<'_>, metric: PointMetric) -> Result<f64, DtwError> {
    DtwWorkspace::new().dtw(x, y, metric)
}

/// FastDTW distance with a temporary workspace (use [`DtwWorkspace::fastdtw`] in loops).
pub fn fastdtw(
    x: Series<'_>,
    y: Series<'_>,
    metric: PointMetric,
    radius: usize,
) -> Result<f64, DtwError> {
    DtwWorkspace::new().fastdtw(x, y, metric, radius)
}

/// The thesis's aggregation of episodes for DTW (Section 4.2.4, Table 4.1 "Mean of
/// Episodes"): the mean of each time step over all episodes, written row-major to `out`.
/// The episodes must have equal lengths and dimensions (the thesis leaves episodes of
/// different lengths open).
pub fn mean_episode_into(episodes: &[Series<'_>], out: &mut Vec<f64>) -> Result<(), DtwError> {
    let Some(first) = episodes.first() else {
        return Err(DtwError::NoEpisodes);
    };
    for (episode, e) in episodes.iter().enumerate() {
        if e.dim != first.dim || e.len() != first.len() {
            return Err(DtwError::EpisodeShape {
                episode,
                len: e.len(),
                dim: e.dim,
                expected_len: first.len(),
                expected_dim: first.dim,
            });
        }
    }
    out.clear();
    out.extend_from_slice(first.data);
    for e in &episodes[1..] {
        for (o, &v) in out.iter_mut().zip(e.data) {
            *o += v;
        }
    }
    let n = episodes.len() as f64;
    for o in out.iter_mut() {
        *o /= n;
    }
    Ok(())
}

/// [`mean_episode_into`] into a new vector.
pub fn mean_episode(episodes: &[Series<'_>]) -> Result<Vec<f64>, DtwError> {
    let mut out = Vec::new();
    mean_episode_into(episodes, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests;
