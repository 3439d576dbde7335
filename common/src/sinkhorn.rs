//! The Sinkhorn distance between occupancy histograms (thesis Section 6.1.4).
//!
//! Entropic optimal transport [Cuturi 2013] between two histograms `a` (length
//! `rows`) and `b` (length `cols`) under a ground cost `C` (`rows x cols`; for
//! occupancy histograms the Euclidean distances between the occupancy centroids):
//! the entropic plan `P = diag(u) K diag(v)`, `K = exp(-C / reg)`, is found by
//! Sinkhorn's alternating scaling, and the distance returned is its **linear
//! transport cost** `<P, C> = sum_ij P_ij C_ij`, without the entropy term: what POT
//! 0.9.7 `ot.sinkhorn2(a, b, C, reg)` returns.
//!
//! # Iteration and convergence (as POT's `sinkhorn_knopp`)
//!
//! From `u = 1/n`, iteration `ii = 0, 1, ..` sets `v = b / (K^T u)`, then
//! `u = a / (K v)` (so the rows of `P` sum to `a`); when `ii % 10 == 0` it measures
//! the violation of the other marginal, `err = ||P^T 1 - b||_2`, and stops when
//! `err < tol`. [`SinkhornOutcome::iterations`] counts the iterations done (POT's
//! `log["niter"]` is that minus one). Mathematically this is POT's loop; the
//! floating-point trajectory differs only by rounding, and, when `a` has zero bins,
//! in the first half-iteration (POT lets the zero rows take part in the first
//! `K^T u`; here they are removed, see below).
//!
//! # Zero bins and normalisation
//!
//! The problem is restricted to the supports of `a` and `b`: zero-mass bins get
//! exactly zero rows / columns of `P` (POT's `u_i = 1/inf = 0`), and cost nothing.
//! This is also the main speed-up for sparse episode histograms. Both histograms are
//! normalised to unit mass (in `f64`) first, so `f32` descriptors whose sums differ
//! from 1 by rounding still define a balanced problem; for probability vectors this
//! changes nothing beyond rounding.
//!
//! # Numerical stability
//!
//! The iteration runs on scaling vectors over a kernel `K~_ij = exp((f_i + g_j -
//! C_ij) / reg)` whose dual potentials `f`, `g` absorb the scalings whenever these
//! leave `[1e-150, 1e150]` (absorption-stabilised Sinkhorn, as in Schmitzer 2019
//! and POT's `sinkhorn_stabilized`): `P` is unchanged by an absorption, so the
//! iteration is still POT's. If a scaling update nevertheless meets a zero or
//! non-finite value, that half-iteration is done in the log domain (log-sum-exp)
//! and the kernel rebuilt. Small `reg` (0.05 with costs of order 1 to 10, or far
//! smaller) is therefore safe; each iteration costs one pass over the kernel (the
//! `K v` for `u` and the `K^T u` for the next `v` and for the convergence check
//! are fused).
//!
//! # Nearest centroid
//!
//! [`nearest`] finds the archive centroid nearest to a query histogram under this
//! distance, pruning with exact lower bounds on the transport cost of any coupling
//! (see [`nearest`] for the guarantee); [`nearest_batch`] does so for many queries
//! in parallel with results independent of the number of threads.

use std::fmt;

use rayon::prelude::*;
use thiserror::Error;

use crate::linalg::{Isa, multiversion};

/// Default entropic regularisation `reg` (the thesis' alpha): 0.05, small against
/// occupancy costs of order 1.
pub const DEFAULT_REG: f64 = 0.05;
/// Default stopping threshold on `||P^T 1 - b||_2` (POT's `stopThr` default).
pub const DEFAULT_TOL: f64 = 1e-9;
/// Default iteration cap (POT's `numItermax` default).
pub const DEFAULT_MAX_ITER: usize = 1000;

/// How often the marginal violation is checked, as in POT (`ii % 10 == 0`).
const CHECK_EVERY: usize = 10;
/// Scalings beyond `[1 / ABSORB, ABSORB]` are absorbed into the potentials.
const ABSORB: f64 = 1e150;
/// Below this `range(C) / reg` the kernel is `exp(-(C - min C) / reg)` directly
/// (entries above `e^-300`); above it the initial kernel is column-normalised.
const SAFE_EXPONENT: f64 = 300.0;
/// Number of landmark bins for the dual lower bounds of [`nearest`].
const LANDMARKS: usize = 8;

/// Errors of the Sinkhorn distance.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SinkhornError {
    /// `reg` is not a positive finite number.
    #[error("reg must be positive and finite, got {0}")]
    InvalidReg(f64),
    /// `tol` is not a positive number.
    #[error("tol must be positive, got {0}")]
    InvalidTol(f64),
    /// `max_iter` is zero.
    #[error("max_iter must be at least 1")]
    ZeroMaxIter,
    /// The cost matrix has no rows or no columns.
    #[error("the cost matrix is empty ({rows} x {cols})")]
    EmptyCost {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// The cost data does not hold `rows * cols` entries.
    #[error("cost data has {len} entries, expected {rows} x {cols}")]
    CostShape {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
        /// Entries given.
        len: usize,
    },
    /// A cost entry is NaN or infinite.
    #[error("cost entry ({row}, {col}) is not finite: {value}")]
    NonFiniteCost {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The entry.
        value: f64,
    },
    /// Point coordinates for [`CostMatrix::euclidean`] are malformed.
    #[error("points: {0}")]
    Points(String),
    /// A histogram's length does not match the cost matrix.
    #[error("{which} has {len} bins, the cost matrix expects {expected}")]
    HistogramLength {
        /// Which histogram.
        which: Operand,
        /// Its length.
        len: usize,
        /// The length the cost matrix expects.
        expected: usize,
    },
    /// A histogram weight is negative, NaN or infinite.
    #[error("{which} bin {bin} is negative or not finite: {value}")]
    InvalidWeight {
        /// Which histogram.
        which: Operand,
        /// The bin.
        bin: usize,
        /// Its weight.
        value: f64,
    },
    /// A histogram has zero total mass.
    #[error("{which} has no mass")]
    ZeroMass {
        /// Which histogram.
        which: Operand,
    },
    /// [`nearest`] needs a square cost matrix (query and centroids on the same bins).
    #[error("nearest needs a square cost matrix, got {rows} x {cols}")]
    NotSquare {
        /// Rows of the cost matrix.
        rows: usize,
        /// Columns of the cost matrix.
        cols: usize,
    },
    /// [`nearest`] was given no centroids.
    #[error("no centroids to search")]
    NoCentroids,
}

/// Names a histogram in a [`SinkhornError`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operand {
    /// The source histogram `a` (rows of the cost).
    Source,
    /// The target histogram `b` (columns of the cost).
    Target,
    /// The query of [`nearest`] / [`nearest_batch`] (this index in the batch).
    Query(usize),
    /// The centroid of [`nearest`] with this index.
    Centroid(usize),
}

impl fmt::Display for Operand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Operand::Source => write!(f, "histogram a"),
            Operand::Target => write!(f, "histogram b"),
            Operand::Query(i) => write!(f, "query {i}"),
            Operand::Centroid(i) => write!(f, "centroid {i}"),
        }
    }
}

/// Parameters of the Sinkhorn iteration (the names of POT's `reg`, `stopThr`,
/// `numItermax`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinkhornConfig {
    /// Entropic regularisation, `> 0` and finite. Default [`DEFAULT_REG`] (0.05).
    pub reg: f64,
    /// Stop when `||P^T 1 - b||_2 < tol` (checked every 10th iteration), `> 0`.
    /// Default [`DEFAULT_TOL`] (1e-9).
    pub tol: f64,
    /// Iteration cap, `>= 1`. Default [`DEFAULT_MAX_ITER`] (1000).
    pub max_iter: usize,
}

impl Default for SinkhornConfig {
    fn default() -> Self {
        Self {
            reg: DEFAULT_REG,
            tol: DEFAULT_TOL,
            max_iter: DEFAULT_MAX_ITER,
        }
    }
}

impl SinkhornConfig {
    /// Checks `reg > 0` finite, `tol > 0`, `max_iter >= 1`.
    pub fn validate(&self) -> Result<(), SinkhornError> {
        if !(self.reg > 0.0 && self.reg.is_finite()) {
            return Err(SinkhornError::InvalidReg(self.reg));
        }
        if self.tol.is_nan() || self.tol <= 0.0 {
            return Err(SinkhornError::InvalidTol(self.tol));
        }
        if self.max_iter == 0 {
            return Err(SinkhornError::ZeroMaxIter);
        }
        Ok(())
    }
}

/// A validated ground cost matrix (`rows x cols`, row-major, finite entries), with
/// the statistics the lower bounds of [`nearest`] need, computed once.
#[derive(Debug, Clone)]
pub struct CostMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
    max_abs: f64,
    /// Square matrices only: bound data for [`nearest`].
    bounds: Option<Bounds>,
}

/// Lower-bound data of a square cost matrix.
#[derive(Debug, Clone)]
struct Bounds {
    /// `min_i C_ii`.
    diag_min: f64,
    /// `min_{i != j} C_ij` (`diag_min` for a 1 x 1 matrix).
    off_min: f64,
    /// Landmark columns `k`: `col[i] = C_ik`, with their slack.
    landmarks: Vec<Landmark>,
}

#[derive(Debug, Clone)]
struct Landmark {
    /// `C_ik` for every row `i`.
    col: Vec<f64>,
    /// `max_ij (|C_ik - C_jk| - C_ij)^+` plus rounding: how far the potentials
    /// `(C_.k, -C_.k)` and `(-C_.k, C_.k)` are from dual feasibility.
    violation: f64,
    /// `max_i C_ik - min_i C_ik`.
    range: f64,
}

impl CostMatrix {
    /// Validates `data` (`rows x cols`, row-major, all finite).
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self, SinkhornError> {
        if rows == 0 || cols == 0 {
            return Err(SinkhornError::EmptyCost { rows, cols });
        }
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(SinkhornError::CostShape {
                rows,
                cols,
                len: data.len(),
            });
        }
        if let Some(k) = data.iter().position(|x| !x.is_finite()) {
            return Err(SinkhornError::NonFiniteCost {
                row: k / cols,
                col: k % cols,
                value: data[k],
            });
        }
        let max_abs = data.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let bounds = (rows == cols).then(|| Bounds::new(rows, &data, max_abs));
        Ok(Self {
            rows,
            cols,
            data,
            max_abs,
            bounds,
        })
    }

    /// Euclidean distances `C_ij = ||x_i - y_j||_2` between the points `x` (rows)
    /// and `y` (columns), each given row-major with `dim` coordinates per point.
    pub fn euclidean(x: &[f64], y: &[f64], dim: usize) -> Result<Self, SinkhornError> {
        if dim == 0 || !x.len().is_multiple_of(dim) || !y.len().is_multiple_of(dim) {
            return Err(SinkhornError::Points(format!(
                "{} and {} coordinates are not whole points of dimension {dim}",
                x.len(),
                y.len()
            )));
        }
        if x.iter().chain(y).any(|c| !c.is_finite()) {
            return Err(SinkhornError::Points("a coordinate is not finite".into()));
        }
        let (n, m) = (x.len() / dim, y.len() / dim);
        let mut data = Vec::with_capacity(n * m);
        for p in x.chunks_exact(dim) {
            for q in y.chunks_exact(dim) {
                let d2: f64 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
                data.push(d2.sqrt());
            }
        }
        Self::new(n, m, data)
    }

    /// Number of rows (bins of `a`).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (bins of `b`).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The entries, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// Entry `(i, j)`; `None` out of range.
    pub fn get(&self, i: usize, j: usize) -> Option<f64> {
        (i < self.rows && j < self.cols).then(|| self.data[i * self.cols + j])
    }

    /// The transposed matrix.
    pub fn transpose(&self) -> Self {
        let mut data = Vec::with_capacity(self.data.len());
        for j in 0..self.cols {
            for i in 0..self.rows {
                data.push(self.data[i * self.cols + j]);
            }
        }
        let bounds = self
            .bounds
            .as_ref()
            .map(|_| Bounds::new(self.rows, &data, self.max_abs));
        Self {
            rows: self.cols,
            cols: self.rows,
            data,
            max_abs: self.max_abs,
            bounds,
        }
    }

    /// An exact lower bound on `<P, C>` over all couplings `P` of the unit-mass
    /// normalisations of `p` and `q` (square matrices only, else `None`):
    /// the larger of the mass bound `d + (c - d) * ||p - q||_1 / 2` (`d = min_i C_ii`,
    /// `c = min_{i != j} C_ij`, if `c >= d`; else `c`) and the dual bounds
    /// `|sum_i (p_i - q_i) C_ik| - violation_k` for a few landmark bins `k`
    /// (`violation_k` = how far `C_ik - C_jk <= C_ij` fails; 0 up to rounding for a
    /// metric). Inputs must be validated, equal length, nonnegative, unit mass.
    fn lower_bound(&self, p: &[f64], q: &[f64], marginal_l1_slack: f64) -> f64 {
        let Some(bounds) = &self.bounds else {
            return f64::NEG_INFINITY;
        };
        let tv = 0.5 * p.iter().zip(q).map(|(x, y)| (x - y).abs()).sum::<f64>();
        let mut best = bounds.mass_bound(tv, marginal_l1_slack);
        for lm in &bounds.landmarks {
            let e: f64 = p
                .iter()
                .zip(q)
                .zip(&lm.col)
                .map(|((x, y), c)| (x - y) * c)
                .sum();
            best = best.max(e.abs() - lm.violation - 0.5 * marginal_l1_slack * lm.range);
        }
        best - 1e-12 * self.max_abs
    }
}

impl Bounds {
    fn new(n: usize, data: &[f64], max_abs: f64) -> Self {
        let mut diag_min = f64::INFINITY;
        let mut off_min = f64::INFINITY;
        for i in 0..n {
            for j in 0..n {
                let c = data[i * n + j];
                if i == j {
                    diag_min = diag_min.min(c);
                } else {
                    off_min = off_min.min(c);
                }
            }
        }
        if n == 1 {
            off_min = diag_min;
        }
        // Landmarks by farthest-point traversal from bin 0 (along column distances).
        let mut picked: Vec<usize> = Vec::new();
        let mut dist = vec![f64::INFINITY; n];
        let mut next = 0;
        for _ in 0..LANDMARKS.min(n) {
            picked.push(next);
            for (i, d) in dist.iter_mut().enumerate() {
                *d = d.min(data[i * n + next].abs());
            }
            next = (0..n)
                .filter(|i| !picked.contains(i))
                .max_by(|&x, &y| dist[x].total_cmp(&dist[y]).then(y.cmp(&x)))
                .unwrap_or(0);
        }
        let landmarks = picked
            .into_iter()
            .map(|k| {
                let col: Vec<f64> = (0..n).map(|i| data[i * n + k]).collect();
                let mut violation = 0.0f64;
                for i in 0..n {
                    for j in 0..n {
                        violation = violation.max((col[i] - col[j]).abs() - data[i * n + j]);
                    }
                }
                let (lo, hi) = col
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &c| {
                        (l.min(c), h.max(c))
                    });
                Landmark {
                    col,
                    violation: violation.max(0.0) + 8.0 * f64::EPSILON * max_abs,
                    range: hi - lo,
                }
            })
            .collect();
        Self {
            diag_min,
            off_min,
            landmarks,
        }
    }

    /// `min <P, C>` bound from the mass that cannot stay on the diagonal.
    fn mass_bound(&self, tv: f64, marginal_l1_slack: f64) -> f64 {
        let (c, d) = (self.off_min, self.diag_min);
        if c >= d {
            // At most 1 - tv (+ half the marginal error) stays on the diagonal.
            d + (c - d) * (tv - 0.5 * marginal_l1_slack).max(0.0)
        } else {
            c
        }
    }
}

/// The result of one Sinkhorn run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinkhornOutcome {
    /// `<P, C>` of the returned plan (what POT's `sinkhorn2` returns).
    pub cost: f64,
    /// Iterations done (POT's `log["niter"] + 1`).
    pub iterations: usize,
    /// Whether `||P^T 1 - b||_2 < tol` was reached within `max_iter` iterations.
    pub converged: bool,
    /// `||P^T 1 - b||_2` of the returned plan (for unit-mass `a`, `b`).
    pub marginal_error: f64,
}

/// Reusable workspace for Sinkhorn runs with one [`SinkhornConfig`]; holds only
/// buffers, so results never depend on what it computed before.
#[derive(Debug, Clone)]
pub struct Sinkhorn {
    config: SinkhornConfig,
    isa: Isa,
    rows: usize,
    cols: usize,
    ia: Vec<usize>,
    ib: Vec<usize>,
    a: Vec<f64>,
    b: Vec<f64>,
    cost: Vec<f64>,
    kernel: Vec<f64>,
    f: Vec<f64>,
    g: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
}

impl Sinkhorn {
    /// A workspace for `config` (validated).
    pub fn new(config: SinkhornConfig) -> Result<Self, SinkhornError> {
        config.validate()?;
        Ok(Self {
            config,
            isa: Isa::detect(),
            rows: 0,
            cols: 0,
            ia: Vec::new(),
            ib: Vec::new(),
            a: Vec::new(),
            b: Vec::new(),
            cost: Vec::new(),
            kernel: Vec::new(),
            f: Vec::new(),
            g: Vec::new(),
            u: Vec::new(),
            v: Vec::new(),
            w: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SinkhornConfig {
        &self.config
    }

    /// `<P, C>` of the entropic plan between `a` (length `cost.rows()`) and `b`
    /// (length `cost.cols()`), both normalised to unit mass; weights must be finite
    /// and nonnegative with positive sums. `f32` or `f64` weights.
    pub fn transport_cost<T: Copy + Into<f64>>(
        &mut self,
        a: &[T],
        b: &[T],
        cost: &CostMatrix,
    ) -> Result<SinkhornOutcome, SinkhornError> {
        gather(a, cost.rows, Operand::Source, &mut self.ia, &mut self.a)?;
        gather(b, cost.cols, Operand::Target, &mut self.ib, &mut self.b)?;
        self.rows = cost.rows;
        self.cols = cost.cols;
        let (n, m) = (self.ia.len(), self.ib.len());
        self.cost.clear();
        self.cost.reserve(n * m);
        for &i in &self.ia {
            let row = &cost.data[i * cost.cols..(i + 1) * cost.cols];
            self.cost.extend(self.ib.iter().map(|&j| row[j]));
        }
        Ok(self.solve())
    }

    /// The full `rows x cols` plan `P` (row-major) of the last successful
    /// [`Sinkhorn::transport_cost`] call (for unit-mass `a`, `b`); empty before one.
    pub fn last_plan(&self) -> Vec<f64> {
        let mut plan = vec![0.0; self.rows * self.cols];
        let m = self.ib.len();
        if m == 0 {
            return plan;
        }
        for (r, (&i, krow)) in self.ia.iter().zip(self.kernel.chunks_exact(m)).enumerate() {
            for (c, (&j, k)) in self.ib.iter().zip(krow).enumerate() {
                plan[i * self.cols + j] = self.u[r] * k * self.v[c];
            }
        }
        plan
    }

    /// Sinkhorn on the gathered support problem (`a`, `b`, `cost`).
    fn solve(&mut self) -> SinkhornOutcome {
        let (n, m) = (self.a.len(), self.b.len());
        let reg = self.config.reg;
        let (lo, hi) = self
            .cost
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &c| {
                (l.min(c), h.max(c))
            });
        self.f.clear();
        self.g.clear();
        if (hi - lo) / reg <= SAFE_EXPONENT {
            // exp(-(C - lo) / reg): the constant shift only rescales u.
            self.f.resize(n, lo);
            self.g.resize(m, 0.0);
        } else {
            // Column-normalised: every column of the kernel has a 1.
            self.f.resize(n, 0.0);
            self.g.resize(m, f64::INFINITY);
            for row in self.cost.chunks_exact(m) {
                for (g, &c) in self.g.iter_mut().zip(row) {
                    *g = g.min(c);
                }
            }
        }
        self.rebuild_kernel();
        self.u.clear();
        self.u.resize(n, 1.0 / n as f64);
        self.v.clear();
        self.v.resize(m, 1.0);
        self.w.clear();
        self.w.resize(m, 0.0);
        weighted_column_sums(self.isa, &self.kernel, m, &self.u, &mut self.w);

        let mut iterations = 0;
        let mut converged = false;
        let mut err = f64::INFINITY;
        for ii in 0..self.config.max_iter {
            iterations = ii + 1;
            // v = b / (K^T u).
            let mut ok = true;
            for ((v, &b), &w) in self.v.iter_mut().zip(&self.b).zip(&self.w) {
                *v = b / w;
                ok &= v.is_finite() && *v > 0.0;
            }
            if !ok {
                self.log_v_update();
            }
            // u = a / (K v), fused with w = K^T u.
            if !scale_pass(
                self.isa,
                &self.kernel,
                m,
                &self.v,
                &self.a,
                &mut self.u,
                &mut self.w,
            ) {
                self.log_u_update();
            }
            if ii.is_multiple_of(CHECK_EVERY) {
                err = self.marginal_error();
                if err < self.config.tol {
                    converged = true;
                    break;
                }
            }
            if out_of_range(&self.u) || out_of_range(&self.v) {
                self.absorb();
            }
        }
        if !converged {
            err = self.marginal_error();
        }
        let m = self.b.len();
        let mut total = 0.0;
        for ((krow, crow), &u) in self
            .kernel
            .chunks_exact(m)
            .zip(self.cost.chunks_exact(m))
            .zip(&self.u)
        {
            let s: f64 = krow
                .iter()
                .zip(crow)
                .zip(&self.v)
                .map(|((k, c), v)| k * v * c)
                .sum();
            total += u * s;
        }
        SinkhornOutcome {
            cost: total,
            iterations,
            converged,
            marginal_error: err,
        }
    }

    /// `||v * w - b||_2`, the violation of the `b` marginal (`w = K^T u`).
    fn marginal_error(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.w)
            .zip(&self.b)
            .map(|((v, w), b)| {
                let e = v * w - b;
                e * e
            })
            .sum::<f64>()
            .sqrt()
    }

    /// `K~_ij = exp((f_i + g_j - C_ij) / reg)`.
    fn rebuild_kernel(&mut self) {
        let m = self.g.len();
        let inv = 1.0 / self.config.reg;
        self.kernel.clear();
        self.kernel.reserve(self.cost.len());
        for (crow, &f) in self.cost.chunks_exact(m).zip(&self.f) {
            self.kernel.extend(
                crow.iter()
                    .zip(&self.g)
                    .map(|(&c, &g)| ((f + g - c) * inv).exp()),
            );
        }
    }

    /// Moves the scalings into the potentials (`P` unchanged); `w` follows.
    fn absorb(&mut self) {
        let reg = self.config.reg;
        for (f, u) in self.f.iter_mut().zip(self.u.iter_mut()) {
            *f += reg * u.ln();
            *u = 1.0;
        }
        for ((g, v), w) in self
            .g
            .iter_mut()
            .zip(self.v.iter_mut())
            .zip(self.w.iter_mut())
        {
            *g += reg * v.ln();
            *w *= *v;
            *v = 1.0;
        }
        self.rebuild_kernel();
    }

    /// The `v` update in the log domain from the current (finite, positive) `u`;
    /// leaves `u = v = 1` on a rebuilt kernel.
    fn log_v_update(&mut self) {
        let reg = self.config.reg;
        let m = self.b.len();
        for (f, u) in self.f.iter_mut().zip(self.u.iter_mut()) {
            *f += reg * u.ln();
            *u = 1.0;
        }
        for j in 0..m {
            let lse = log_sum_exp(
                self.f
                    .iter()
                    .enumerate()
                    .map(|(i, &f)| (f - self.cost[i * m + j]) / reg),
            );
            self.g[j] = reg * (self.b[j].ln() - lse);
        }
        self.v.fill(1.0);
        self.rebuild_kernel();
    }

    /// The `u` update in the log domain from the current (finite, positive) `v`;
    /// leaves `u = v = 1` on a rebuilt kernel and `w = K~^T 1`.
    fn log_u_update(&mut self) {
        let reg = self.config.reg;
        let m = self.b.len();
        for (g, v) in self.g.iter_mut().zip(self.v.iter_mut()) {
            *g += reg * v.ln();
            *v = 1.0;
        }
        for (i, crow) in self.cost.chunks_exact(m).enumerate() {
            let lse = log_sum_exp(crow.iter().zip(&self.g).map(|(&c, &g)| (g - c) / reg));
            self.f[i] = reg * (self.a[i].ln() - lse);
        }
        self.u.fill(1.0);
        self.rebuild_kernel();
        self.w.fill(0.0);
        weighted_column_sums(self.isa, &self.kernel, m, &self.u, &mut self.w);
    }
}

/// Whether some scaling left `[1 / ABSORB, ABSORB]`.
fn out_of_range(xs: &[f64]) -> bool {
    xs.iter().any(|x| !(1.0 / ABSORB..=ABSORB).contains(x))
}

/// `ln sum exp(x)`, stably.
fn log_sum_exp(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let top = xs.clone().fold(f64::NEG_INFINITY, f64::max);
    if top == f64::NEG_INFINITY {
        return top;
    }
    top + xs.map(|x| (x - top).exp()).sum::<f64>().ln()
}

/// Validates `h` (length `len`) and stores its support and unit-mass weights.
fn gather<T: Copy + Into<f64>>(
    h: &[T],
    len: usize,
    which: Operand,
    idx: &mut Vec<usize>,
    w: &mut Vec<f64>,
) -> Result<(), SinkhornError> {
    if h.len() != len {
        return Err(SinkhornError::HistogramLength {
            which,
            len: h.len(),
            expected: len,
        });
    }
    idx.clear();
    w.clear();
    let mut mass = 0.0;
    for (bin, &x) in h.iter().enumerate() {
        let x: f64 = x.into();
        if !(x.is_finite() && x >= 0.0) {
            return Err(SinkhornError::InvalidWeight {
                which,
                bin,
                value: x,
            });
        }
        if x > 0.0 {
            idx.push(bin);
            w.push(x);
            mass += x;
        }
    }
    if !(mass > 0.0 && mass.is_finite()) {
        return Err(SinkhornError::ZeroMass { which });
    }
    let inv = 1.0 / mass;
    w.iter_mut().for_each(|x| *x *= inv);
    Ok(())
}

/// Lanes of the dot product (fixed, so results do not depend on the SIMD level):
/// two independent accumulators of 8 hide the latency of the additions.
const LANES: usize = 16;

#[inline(always)]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    let xc = x.chunks_exact(LANES);
    let yc = y.chunks_exact(LANES);
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (xs, ys) in xc.zip(yc) {
        for l in 0..LANES {
            acc[l] += xs[l] * ys[l];
        }
    }
    let mut tail = 0.0;
    for (a, b) in xr.iter().zip(yr) {
        tail += a * b;
    }
    let mut half = [0.0f64; 8];
    for l in 0..8 {
        half[l] = acc[l] + acc[l + 8];
    }
    let s =
        ((half[0] + half[4]) + (half[1] + half[5])) + ((half[2] + half[6]) + (half[3] + half[7]));
    s + tail
}

#[inline(always)]
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

#[inline(always)]
fn scale_pass_body(
    kernel: &[f64],
    m: usize,
    v: &[f64],
    a: &[f64],
    u: &mut [f64],
    w: &mut [f64],
) -> bool {
    w.fill(0.0);
    for ((row, &ai), ui) in kernel.chunks_exact(m).zip(a).zip(u.iter_mut()) {
        let x = ai / dot(row, v);
        if !(x.is_finite() && x > 0.0) {
            return false;
        }
        *ui = x;
        axpy(x, row, w);
    }
    true
}

#[inline(always)]
fn column_sums_body(kernel: &[f64], m: usize, u: &[f64], w: &mut [f64]) {
    for (row, &ui) in kernel.chunks_exact(m).zip(u) {
        axpy(ui, row, w);
    }
}

multiversion! {
    /// `u_i = a_i / (K v)_i` and `w = K^T u` in one pass over the kernel; `false` if
    /// some `u_i` is zero or not finite (then `u`, `w` are partial).
    fn scale_pass(
        kernel: &[f64],
        m: usize,
        v: &[f64],
        a: &[f64],
        u: &mut [f64],
        w: &mut [f64],
    ) -> bool {
        all => scale_pass_body(kernel, m, v, a, u, w)
    }
}

multiversion! {
    /// `w += K^T u`.
    fn weighted_column_sums(kernel: &[f64], m: usize, u: &[f64], w: &mut [f64]) {
        all => column_sums_body(kernel, m, u, w)
    }
}

// ---------------------------------------------------------------------------------------
// Nearest centroid.

/// Result of a [`nearest`] search with its work counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestOutcome {
    /// Index of the nearest centroid (lowest index among equal costs).
    pub index: usize,
    /// Its Sinkhorn cost `<P, C>` (query as `a`, centroid as `b`).
    pub cost: f64,
    /// Sinkhorn runs done (the rest were pruned by the lower bound).
    pub evaluations: usize,
    /// Whether every run done converged (the guarantee's condition, see [`nearest`]).
    pub all_converged: bool,
}

/// The centroids normalised to unit mass, validated once.
struct Prepared {
    n: usize,
    /// `M x n`, row-major.
    centroids: Vec<f64>,
}

impl Prepared {
    fn new<C: AsRef<[T]>, T: Copy + Into<f64>>(
        centroids: &[C],
        cost: &CostMatrix,
    ) -> Result<Self, SinkhornError> {
        if cost.rows != cost.cols {
            return Err(SinkhornError::NotSquare {
                rows: cost.rows,
                cols: cost.cols,
            });
        }
        if centroids.is_empty() {
            return Err(SinkhornError::NoCentroids);
        }
        let n = cost.rows;
        let mut out = Vec::with_capacity(centroids.len() * n);
        let mut row = Vec::with_capacity(n);
        for (k, c) in centroids.iter().enumerate() {
            dense_unit(c.as_ref(), n, Operand::Centroid(k), &mut row)?;
            out.extend_from_slice(&row);
        }
        Ok(Self { n, centroids: out })
    }

    fn search<T: Copy + Into<f64>>(
        &self,
        query: &[T],
        which: Operand,
        cost: &CostMatrix,
        ws: &mut Sinkhorn,
    ) -> Result<NearestOutcome, SinkhornError> {
        let mut p = Vec::with_capacity(self.n);
        dense_unit(query, self.n, which, &mut p)?;
        // A run that converged has ||q' - q||_1 <= sqrt(n) ||q' - q||_2 < sqrt(n) tol.
        let slack = (self.n as f64).sqrt() * ws.config.tol;
        let mut order: Vec<(f64, usize)> = self
            .centroids
            .chunks_exact(self.n)
            .map(|q| cost.lower_bound(&p, q, slack))
            .enumerate()
            .map(|(k, lb)| (lb, k))
            .collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let mut best = NearestOutcome {
            index: usize::MAX,
            cost: f64::INFINITY,
            evaluations: 0,
            all_converged: true,
        };
        for &(lb, k) in &order {
            if lb > best.cost {
                break;
            }
            let q = &self.centroids[k * self.n..(k + 1) * self.n];
            let out = ws.transport_cost(&p, q, cost)?;
            best.evaluations += 1;
            best.all_converged &= out.converged;
            if out.cost < best.cost || (out.cost == best.cost && k < best.index) {
                best.cost = out.cost;
                best.index = k;
            }
        }
        Ok(best)
    }
}

/// Validates a histogram of length `n` and writes it normalised to unit mass.
fn dense_unit<T: Copy + Into<f64>>(
    h: &[T],
    n: usize,
    which: Operand,
    out: &mut Vec<f64>,
) -> Result<(), SinkhornError> {
    let mut idx = Vec::new();
    let mut w = Vec::new();
    gather(h, n, which, &mut idx, &mut w)?;
    out.clear();
    out.resize(n, 0.0);
    for (&i, &x) in idx.iter().zip(&w) {
        out[i] = x;
    }
    Ok(())
}

/// The centroid nearest to `query` under the Sinkhorn cost (`query` as `a`, each
/// centroid as `b`, all on the bins of the square `cost`), with `ws`'s config:
/// `(index, cost)`. See [`nearest_with_stats`] for the guarantee.
pub fn nearest<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<(usize, f64), SinkhornError> {
    let out = nearest_with_stats(query, centroids, cost, ws)?;
    Ok((out.index, out.cost))
}

/// [`nearest`], also reporting the number of Sinkhorn runs done.
///
/// # Guarantee
///
/// For each centroid `k` an exact lower bound `LB_k` on `<P, C>` over **all**
/// couplings `P` of (query, centroid) is computed: the larger of the mass bound
/// (with `C_ii = 0` and `c = min_{i != j} C_ij`: `c * ||p - q||_1 / 2`, the mass
/// that must move at least `c`; in general `d + (c - d) ||p - q||_1 / 2` with
/// `d = min_i C_ii`) and the dual bounds `|sum_i (p_i - q_i) C_ik|` of a few
/// landmark bins `k` (valid for any metric cost, by the triangle inequality; for
/// other costs their measured violation is subtracted, so they stay valid). The
/// entropic plan has rows summing to `p` exactly but columns only within the
/// tolerance, so each bound is lowered by what a column-marginal error of
/// `||.||_1 <= sqrt(n) tol` (the most a converged run leaves) and rounding could
/// change. Candidates are evaluated in increasing bound order and the search stops
/// at the first whose bound exceeds the best cost found.
///
/// So the result is **exactly** `argmin_k cost_k` over the Sinkhorn costs as this
/// workspace computes them (each run from the same cold start, so a centroid's cost
/// does not depend on the search), with ties to the lowest index, whenever every
/// skipped centroid's run would have converged (`||P^T 1 - q||_2 < tol` within
/// `max_iter`); a skipped run that would hit `max_iter` could in principle come out
/// below its bound by `(c - d) * ||P^T 1 - q||_1 / 2`. `all_converged` tells
/// whether the runs done converged.
pub fn nearest_with_stats<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<NearestOutcome, SinkhornError> {
    Prepared::new(centroids, cost)?.search(query, Operand::Query(0), cost, ws)
}

/// [`nearest_with_stats`] for every query, in parallel (rayon, one workspace per
/// worker). Each query's search is independent and deterministic, so the results
/// do not depend on the number of threads.
pub fn nearest_batch<Q, C, T>(
    queries: &[Q],
    centroids: &[C],
    cost: &CostMatrix,
    config: &SinkhornConfig,
) -> Result<Vec<NearestOutcome>, SinkhornError>
where
    Q: AsRef<[T]> + Sync,
    C: AsRef<[T]>,
    T: Copy + Into<f64> + Sync,
{
    config.validate()?;
    let prepared = Prepared::new(centroids, cost)?;
    queries
        .par_iter()
        .enumerate()
        .map_init(
            || Sinkhorn::new(*config),
            |ws, (k, q)| match ws {
                Ok(ws) => prepared.search(q.as_ref(), Operand::Query(k), cost, ws),
                Err(e) => Err(e.clone()),
            },
        )
        .collect()
}

/// Brute force: every centroid's Sinkhorn cost (query as `a`), in index order.
pub fn all_costs<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<Vec<f64>, SinkhornError> {
    let prepared = Prepared::new(centroids, cost)?;
    let mut p = Vec::with_capacity(prepared.n);
    dense_unit(query, prepared.n, Operand::Query(0), &mut p)?;
    prepared
        .centroids
        .chunks_exact(prepared.n)
        .map(|q| ws.transport_cost(&p, q, cost).map(|o| o.cost))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn tight(reg: f64) -> SinkhornConfig {
        SinkhornConfig {
            reg,
            tol: 1e-12,
            max_iter: 200_000,
        }
    }

    /// `n` points in `[-1, 1]^2`, their distance matrix and two histograms (some
    /// zero bins) from proptest-drawn numbers.
    fn problem() -> impl Strategy<Value = (CostMatrix, Vec<f64>, Vec<f64>)> {
        (2usize..7).prop_flat_map(|n| {
            (
                proptest::collection::vec(-1.0f64..1.0, 2 * n),
                proptest::collection::vec(0.0f64..1.0, n),
                proptest::collection::vec(0.0f64..1.0, n),
            )
                .prop_filter_map("positive mass", |(x, a, b)| {
                    let zero = |w: Vec<f64>| -> Vec<f64> {
                        w.into_iter()
                            .map(|x| if x < 0.2 { 0.0 } else { x })
                            .collect()
                    };
                    let (a, b) = (zero(a), zero(b));
                    if a.iter().sum::<f64>() <= 0.0 || b.iter().sum::<f64>() <= 0.0 {
                        return None;
                    }
                    Some((CostMatrix::euclidean(&x, &x, 2).ok()?, a, b))
                })
        })
    }

    fn unit(h: &[f64]) -> Vec<f64> {
        let s: f64 = h.iter().sum();
        h.iter().map(|x| x / s).collect()
    }

    /// Plain log-domain Sinkhorn (POT's loop, checked every iteration), as a reference.
    fn log_reference(a: &[f64], b: &[f64], c: &CostMatrix, reg: f64) -> f64 {
        let (a, b) = (unit(a), unit(b));
        let (n, m) = (a.len(), b.len());
        let mut f = vec![0.0; n];
        let mut g = vec![0.0; m];
        let cij = |i: usize, j: usize| c.as_slice()[i * m + j];
        for _ in 0..200_000 {
            for j in 0..m {
                if b[j] > 0.0 {
                    let l = log_sum_exp(
                        (0..n)
                            .filter(|&i| a[i] > 0.0)
                            .map(|i| (f[i] - cij(i, j)) / reg),
                    );
                    g[j] = reg * (b[j].ln() - l);
                }
            }
            for i in 0..n {
                if a[i] > 0.0 {
                    let l = log_sum_exp(
                        (0..m)
                            .filter(|&j| b[j] > 0.0)
                            .map(|j| (g[j] - cij(i, j)) / reg),
                    );
                    f[i] = reg * (a[i].ln() - l);
                }
            }
            let p = |i: usize, j: usize| {
                if a[i] > 0.0 && b[j] > 0.0 {
                    ((f[i] + g[j] - cij(i, j)) / reg).exp()
                } else {
                    0.0
                }
            };
            let err: f64 = (0..m)
                .map(|j| ((0..n).map(|i| p(i, j)).sum::<f64>() - b[j]).powi(2))
                .sum::<f64>()
                .sqrt();
            if err < 1e-13 {
                return (0..n)
                    .flat_map(|i| (0..m).map(move |j| (i, j)))
                    .map(|(i, j)| p(i, j) * cij(i, j))
                    .sum();
            }
        }
        f64::NAN
    }

    #[test]
    fn config_is_validated() {
        let ok = SinkhornConfig::default();
        assert_eq!(ok.validate(), Ok(()));
        for (reg, tol, max_iter) in [
            (0.0, 1e-9, 10),
            (-1.0, 1e-9, 10),
            (f64::NAN, 1e-9, 10),
            (f64::INFINITY, 1e-9, 10),
            (0.1, 0.0, 10),
            (0.1, f64::NAN, 10),
            (0.1, 1e-9, 0),
        ] {
            let c = SinkhornConfig { reg, tol, max_iter };
            assert!(c.validate().is_err(), "{c:?}");
            assert!(Sinkhorn::new(c).is_err());
        }
    }

    #[test]
    fn inputs_are_validated() {
        let cost = CostMatrix::new(2, 2, vec![0.0, 1.0, 1.0, 0.0]).unwrap();
        let mut ws = Sinkhorn::new(SinkhornConfig::default()).unwrap();
        assert!(matches!(
            ws.transport_cost(&[1.0, 0.0, 0.0], &[0.5, 0.5], &cost),
            Err(SinkhornError::HistogramLength { .. })
        ));
        assert!(matches!(
            ws.transport_cost(&[1.0, -0.1], &[0.5, 0.5], &cost),
            Err(SinkhornError::InvalidWeight { .. })
        ));
        assert!(matches!(
            ws.transport_cost(&[0.0, 0.0], &[0.5, 0.5], &cost),
            Err(SinkhornError::ZeroMass { .. })
        ));
        assert!(CostMatrix::new(2, 2, vec![0.0; 3]).is_err());
        assert!(CostMatrix::new(1, 1, vec![f64::NAN]).is_err());
        assert!(CostMatrix::new(0, 1, vec![]).is_err());
        let rect = CostMatrix::new(1, 2, vec![0.0, 1.0]).unwrap();
        assert!(matches!(
            nearest(&[1.0], &[vec![1.0]], &rect, &mut ws),
            Err(SinkhornError::NotSquare { .. })
        ));
        let empty: [Vec<f64>; 0] = [];
        assert!(matches!(
            nearest(&[1.0, 0.0], &empty, &cost, &mut ws),
            Err(SinkhornError::NoCentroids)
        ));
    }

    #[test]
    fn tiny_reg_is_stable_and_matches_log_domain() {
        // range(C) / reg = 2.8 / 0.004 = 700: plain exp(-C / reg) underflows.
        let x = [-1.0, -1.0, 1.0, 1.0, 0.3, -0.2, -0.5, 0.9, 0.1, 0.1];
        let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
        let a = [0.1, 0.2, 0.3, 0.0, 0.4];
        let b = [0.3, 0.0, 0.2, 0.25, 0.25];
        for reg in [0.004, 0.02, 0.05] {
            let mut ws = Sinkhorn::new(tight(reg)).unwrap();
            let out = ws.transport_cost(&a, &b, &cost).unwrap();
            assert!(out.converged && out.cost.is_finite(), "{reg}: {out:?}");
            let r = log_reference(&a, &b, &cost, reg);
            assert!(
                (out.cost - r).abs() < 1e-9 * r,
                "{reg}: {} vs {r}",
                out.cost
            );
        }
    }

    #[test]
    fn zero_bins_are_exact() {
        let x = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
        let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
        let mut ws = Sinkhorn::new(tight(0.1)).unwrap();
        let small = ws.transport_cost(&[0.5, 0.5], &[0.2, 0.8], &{
            CostMatrix::new(2, 2, vec![0.0, 1.0, 1.0, 0.0]).unwrap()
        });
        let padded = ws.transport_cost(&[0.5, 0.5, 0.0], &[0.2, 0.8, 0.0], &cost);
        assert_eq!(small.unwrap(), padded.unwrap());
        let plan = ws.last_plan();
        assert!(plan[2] == 0.0 && plan[5] == 0.0 && plan[6..].iter().all(|&p| p == 0.0));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn symmetric_under_transpose((cost, a, b) in problem(), reg in 0.05f64..1.0) {
            let mut ws = Sinkhorn::new(tight(reg)).unwrap();
            let x = ws.transport_cost(&a, &b, &cost).unwrap();
            let y = ws.transport_cost(&b, &a, &cost.transpose()).unwrap();
            prop_assert!(x.converged && y.converged);
            prop_assert!((x.cost - y.cost).abs() <= 1e-9 * (1.0 + x.cost), "{x:?} {y:?}");
        }

        #[test]
        fn at_least_the_lower_bound((cost, a, b) in problem(), reg in 0.05f64..1.0) {
            let mut ws = Sinkhorn::new(tight(reg)).unwrap();
            let out = ws.transport_cost(&a, &b, &cost).unwrap();
            let lb = cost.lower_bound(&unit(&a), &unit(&b), 0.0);
            prop_assert!(out.cost >= lb, "{} < {lb}", out.cost);
        }

        #[test]
        fn cost_grows_with_reg((cost, a, b) in problem()) {
            // Including identical inputs, whose cost is positive for reg > 0 and falls
            // towards 0 with reg.
            let mut last = f64::NEG_INFINITY;
            for reg in [0.05, 0.1, 0.2, 0.5, 1.0] {
                let mut ws = Sinkhorn::new(tight(reg)).unwrap();
                let out = ws.transport_cost(&a, &b, &cost).unwrap();
                prop_assert!(out.cost >= last - 1e-9, "reg {reg}: {} < {last}", out.cost);
                last = out.cost;
                let same = ws.transport_cost(&a, &a, &cost).unwrap().cost;
                prop_assert!(same >= 0.0);
            }
        }

        #[test]
        fn marginals_match((cost, a, b) in problem(), reg in 0.05f64..1.0) {
            let cfg = SinkhornConfig { reg, tol: 1e-9, max_iter: 100_000 };
            let mut ws = Sinkhorn::new(cfg).unwrap();
            let out = ws.transport_cost(&a, &b, &cost).unwrap();
            prop_assert!(out.converged);
            let n = a.len();
            let (pa, pb) = (unit(&a), unit(&b));
            let plan = ws.last_plan();
            let mut col_err = 0.0;
            for i in 0..n {
                let r: f64 = plan[i * n..(i + 1) * n].iter().sum();
                prop_assert!((r - pa[i]).abs() < 1e-12, "row {i}: {r} vs {}", pa[i]);
            }
            for j in 0..n {
                let c: f64 = (0..n).map(|i| plan[i * n + j]).sum();
                col_err += (c - pb[j]).powi(2);
            }
            prop_assert!(col_err.sqrt() < cfg.tol);
            prop_assert!((col_err.sqrt() - out.marginal_error).abs() < 1e-12);
        }

        #[test]
        fn nearest_is_brute_force_argmin(
            seed in 0u64..1_000_000,
            n in 3usize..12,
            count in 1usize..25,
            reg in prop_oneof![Just(0.05), Just(0.2), Just(1.0)],
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let x: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let cost = CostMatrix::euclidean(&x, &x, 2).unwrap();
            let hist = |rng: &mut rand_chacha::ChaCha8Rng, sparse: bool| -> Vec<f32> {
                let mut h: Vec<f32> = (0..n).map(|_| rng.random_range(0.0f32..1.0)).collect();
                if sparse {
                    h.iter_mut().filter(|_| rng.random_bool(0.6)).for_each(|w| *w = 0.0);
                }
                h[rng.random_range(0..n)] += 0.1;
                h
            };
            let centroids: Vec<Vec<f32>> = (0..count)
                .map(|_| {
                    let sparse = rng.random_bool(0.3);
                    hist(&mut rng, sparse)
                })
                .collect();
            let mut centroids = centroids;
            if count > 2 {
                centroids[2] = centroids[0].clone(); // an exact tie
            }
            let query = hist(&mut rng, true);
            let cfg = SinkhornConfig { reg, tol: 1e-9, max_iter: 5000 };
            let mut ws = Sinkhorn::new(cfg).unwrap();
            let all = all_costs(&query, &centroids, &cost, &mut ws).unwrap();
            let (mut bi, mut bc) = (0, f64::INFINITY);
            for (k, &c) in all.iter().enumerate() {
                if c < bc {
                    (bi, bc) = (k, c);
                }
            }
            let got = nearest_with_stats(&query, &centroids, &cost, &mut ws).unwrap();
            prop_assert_eq!((got.index, got.cost), (bi, bc));
            prop_assert!(got.evaluations <= count);
            let batch = nearest_batch(&[query.clone(), query], &centroids, &cost, &cfg).unwrap();
            prop_assert_eq!(batch[0], got);
            prop_assert_eq!(batch[1], got);
        }
    }

    #[test]
    fn batch_is_independent_of_thread_count() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 30;
        let x: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let cost = CostMatrix::euclidean(&x, &x, 3).unwrap();
        let mut h = || -> Vec<f64> { (0..n).map(|_| rng.random_range(0.0..1.0)).collect() };
        let centroids: Vec<Vec<f64>> = (0..40).map(|_| h()).collect();
        let queries: Vec<Vec<f64>> = (0..9).map(|_| h()).collect();
        let cfg = SinkhornConfig::default();
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| nearest_batch(&queries, &centroids, &cost, &cfg).unwrap())
        };
        assert_eq!(run(1), run(3));
    }
}
