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
//! # Iteration and convergence
//!
//! From `u = 1/n`, iteration `ii = 0, 1, ..` sets `v = b / (K^T u)`, then
//! `u = a / (K v)` (so the rows of `P` sum to `a`); when `ii % 10 == 0` it measures
//! the violation of the other marginal, `err = ||P^T 1 - b||_2`, and stops when
//! `err < tol`. [`SinkhornOutcome::iterations`] counts the iterations done (POT's
//! `log["niter"]` is that minus one).
//!
//! With [`SinkhornConfig::overrelaxation`] off this is POT's `sinkhorn_knopp` loop;
//! the floating-point trajectory differs only by rounding, and, when `a` has zero
//! bins, in the first half-iteration (POT lets the zero rows take part in the first
//! `K^T u`; here they are removed, see below). With it on (the default), the updates
//! between checks are over-relaxed, `u <- u^(1 - w) (a / K v)^w` and likewise `v`,
//! with a factor `w` in `[1, 1.95]` adapted from the measured errors (successive
//! over-relaxation [Thibault et al. 2017]; see `Overrelaxation`): the fixed point,
//! the stopping rule and the cost returned are the same, in about 4 to 5 times
//! fewer iterations at `reg = 0.05`. The `u` update of every check iteration is
//! plain, so a converged plan's rows still sum to `a` exactly.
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
//! C_ij) / reg)` (each row shifted so that its largest entry is 1) whose dual
//! potentials `f`, `g` absorb the scalings whenever `v` or `u / a` leave
//! `[1e-150, 1e150]` (absorption-stabilised Sinkhorn, as in Schmitzer 2019 and
//! POT's `sinkhorn_stabilized`): `P` is unchanged by an absorption, so the
//! iteration is still the same. If a scaling update nevertheless meets a zero or
//! non-finite value, that half-iteration is done in the log domain (log-sum-exp)
//! and the kernel rebuilt. Small `reg` (0.05 with costs of order 1 to 10, or far
//! smaller) is therefore safe. Each iteration costs one pass over the kernel: the
//! `K v` for `u` and the `K^T u` for the next `v` and for the convergence check are
//! fused, with fused multiply-adds in a fixed order of lanes (the same bits at every
//! SIMD level; AVX-512 intrinsics for the dot products).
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

use crate::kernels::dispatch::{Isa, multiversion};
use crate::kernels::elementwise::exp_in_place;

mod batch;
mod kernels;
mod nearest;
mod overrelaxation;

use kernels::*;
pub use nearest::{NearestOutcome, all_costs, nearest, nearest_batch, nearest_with_stats};
use overrelaxation::*;

/// Default entropic regularisation `reg`: 0.05, small against occupancy costs of order 1.
/// Our choice: POT's `sinkhorn2` has no default `reg`. It is not the thesis's α (eq. 6.8's
/// α bounds the plan's entropy); it plays the part of 1/λ in eq. 6.9.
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
    /// Adaptive over-relaxation of the scaling updates (see the module docs): the
    /// same fixed point in fewer iterations. `false` runs POT's plain loop. Default
    /// `true`.
    pub overrelaxation: bool,
}

impl Default for SinkhornConfig {
    fn default() -> Self {
        Self {
            reg: DEFAULT_REG,
            tol: DEFAULT_TOL,
            max_iter: DEFAULT_MAX_ITER,
            overrelaxation: true,
        }
    }
}

impl SinkhornConfig {
    /// POT's `sinkhorn_knopp` loop with these parameters (no over-relaxation).
    pub fn plain(reg: f64, tol: f64, max_iter: usize) -> Self {
        Self {
            reg,
            tol,
            max_iter,
            overrelaxation: false,
        }
    }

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
    /// `exp((f_i + g_j - C_ij) / reg)`, every row's largest entry 1.
    kernel: Vec<f64>,
    f: Vec<f64>,
    g: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    batch: batch::Batch,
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
            batch: batch::Batch::default(),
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
        for (r, &i) in self.ia.iter().enumerate() {
            for (c, &j) in self.ib.iter().enumerate() {
                plan[i * self.cols + j] = self.u[r] * self.kernel[r * m + c] * self.v[c];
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
            // POT's start, u = 1/n on exp(-(C - lo) / reg): the shift only rescales u.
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
        self.u.clear();
        self.u.resize(n, 1.0 / n as f64);
        self.v.clear();
        self.v.resize(m, 1.0);
        self.w.clear();
        self.w.resize(m, 0.0);
        self.rebuild_kernel();

        let mut omega = Overrelaxation::new(self.config.overrelaxation);
        let mut iterations = 0;
        let mut converged = false;
        let mut err = f64::INFINITY;
        for ii in 0..self.config.max_iter {
            iterations = ii + 1;
            let w = omega.factor();
            // v = b / (K^T u), over-relaxed.
            let mut ok = true;
            for ((v, &b), &s) in self.v.iter_mut().zip(&self.b).zip(&self.w) {
                *v = relax(*v, b / s, w);
                ok &= v.is_finite() && *v > 0.0;
            }
            if !ok {
                self.log_v_update();
            }
            // u = a / (K v), over-relaxed, fused with w = K^T u; plain at the checks
            // and at the cap, so the plan returned has rows summing to `a` exactly.
            let check = ii.is_multiple_of(CHECK_EVERY);
            let w = if check || ii + 1 == self.config.max_iter {
                1.0
            } else {
                w
            };
            if !scale_pass(
                self.isa,
                &self.kernel,
                m,
                &self.v,
                &self.a,
                w,
                &mut self.u,
                &mut self.w,
            ) {
                self.log_u_update();
            }
            if check {
                err = self.marginal_error();
                if err < self.config.tol {
                    converged = true;
                    break;
                }
                omega.observe(err);
            }
            if self.drifted() {
                self.absorb();
            }
        }
        if !converged {
            err = self.marginal_error();
        }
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

    /// Whether the scalings have moved far enough from the kernel's potentials that
    /// they should be absorbed: `v` or `u / a` outside `[1 / ABSORB, ABSORB]` (each
    /// row of the kernel has largest entry 1, so `u_i / a_i` stays near `1 / v`).
    fn drifted(&self) -> bool {
        let out = |x: f64| !(1.0 / ABSORB..=ABSORB).contains(&x);
        self.v.iter().any(|&v| out(v)) || self.u.iter().zip(&self.a).any(|(&u, &a)| out(u / a))
    }

    /// `K~_ij = exp((f_i + g_j - C_ij) / reg)`, each row shifted so that its largest
    /// entry is 1 (`f_i = min_j (C_ij - g_j)`; `u_i` takes the shift, so `P` is
    /// unchanged).
    fn rebuild_kernel(&mut self) {
        let m = self.g.len();
        let inv = 1.0 / self.config.reg;
        self.kernel.clear();
        self.kernel.reserve(self.cost.len());
        for ((crow, f), u) in self
            .cost
            .chunks_exact(m)
            .zip(self.f.iter_mut())
            .zip(self.u.iter_mut())
        {
            let top = crow
                .iter()
                .zip(&self.g)
                .fold(f64::INFINITY, |t, (&c, &g)| t.min(c - g));
            *u *= ((*f - top) * inv).exp();
            *f = top;
            let start = self.kernel.len();
            self.kernel
                .extend(crow.iter().zip(&self.g).map(|(&c, &g)| (top + g - c) * inv));
            exp_in_place(&mut self.kernel[start..]);
        }
    }

    /// Moves the scalings into the potentials (`P` unchanged); `w` follows.
    fn absorb(&mut self) {
        let reg = self.config.reg;
        for (f, u) in self.f.iter_mut().zip(self.u.iter_mut()) {
            *f += reg * u.ln();
            *u = 1.0;
        }
        for (g, v) in self.g.iter_mut().zip(self.v.iter_mut()) {
            *g += reg * v.ln();
            *v = 1.0;
        }
        self.rebuild_kernel();
        self.refresh_column_sums();
    }

    /// `w = K~^T u` from scratch.
    fn refresh_column_sums(&mut self) {
        self.w.fill(0.0);
        weighted_column_sums(self.isa, &self.kernel, self.b.len(), &self.u, &mut self.w);
    }

    /// The plain `v` update in the log domain from the current (finite, positive)
    /// `u`; leaves `v = 1` on a rebuilt kernel.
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

    /// The plain `u` update in the log domain from the current (finite, positive)
    /// `v`; leaves a rebuilt kernel and `w = K~^T u`.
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
        self.refresh_column_sums();
    }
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

#[cfg(test)]
mod tests;
