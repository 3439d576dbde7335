//! Sinkhorn runs of one source histogram against many target histograms at once
//! (the archive's nearest-centroid search), as matrix products.
//!
//! The source `a` (support `S`, `k` bins) is shared, so is the kernel
//! `K = exp(-(C_S - min_j C_Sj) / reg)` (`k x n`, each row shifted to largest entry
//! 1). The scalings of all targets are the columns of `U` (`k x w`) and `V`
//! (`n x w`), and each iteration is two products, `K^T U` and `K V`, computed by a
//! register-tiled kernel ([`product`]) that reuses every kernel entry across 32
//! targets instead of streaming the kernel once per target. Per target (column) the
//! iteration is exactly [`super::Sinkhorn`]'s: POT's start and stopping rule, the
//! same adaptive over-relaxation, plain `u` updates at the checks and at the cap.
//! Converged targets leave the batch at each check.
//!
//! There are no potentials to absorb the scalings, so the batch runs only when the
//! kernel's exponents stay within [`super::SAFE_EXPONENT`]; a target whose scalings
//! nevertheless become zero or non-finite is handed back (`None`) for the
//! stabilised single solver. Results agree with the single solver's to within the
//! tolerance (the sums are the same in exact arithmetic, in another order).

use super::{CHECK_EVERY, CostMatrix, LINEAR_RELAX, Overrelaxation, SAFE_EXPONENT, SinkhornConfig};
use crate::kernels::dispatch::{Isa, multiversion};
use crate::kernels::elementwise::exp_in_place;

/// Targets per register tile (the padded width of the scaling matrices).
const NB: usize = 32;
/// Rows per register tile.
const MR: usize = 4;

/// The result of one target's run in a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BatchOutcome {
    /// `<P, C>` of its plan.
    pub cost: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Whether `||P^T 1 - b||_2 < tol` was reached.
    pub converged: bool,
}

/// Buffers of batched runs (reused across queries; results never depend on them).
#[derive(Debug, Clone, Default)]
pub(super) struct Batch {
    kern: Vec<f64>,
    kern_t: Vec<f64>,
    weighted: Vec<f64>,
    u0: Vec<f64>,
    active: Vec<usize>,
    bt: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    t1: Vec<f64>,
    t2: Vec<f64>,
    omega: Vec<Overrelaxation>,
    column: Vec<f64>,
    scratch: Vec<f64>,
    factors: Vec<f64>,
    flags: Vec<bool>,
    errors: Vec<f64>,
}

impl Batch {
    /// Runs source `a` (unit weights on the `support` rows of the square `cost`)
    /// against every target (dense unit histograms of length `n`).
    /// `None` for targets the batch could not run (see the module docs); all `None`
    /// when the kernel's exponents are out of range.
    pub(super) fn run(
        &mut self,
        isa: Isa,
        config: &SinkhornConfig,
        cost: &CostMatrix,
        support: &[usize],
        a: &[f64],
        targets: &[&[f64]],
    ) -> Vec<Option<BatchOutcome>> {
        let n = cost.cols;
        let mut out = vec![None; targets.len()];
        let k = support.len();
        if k == 0 || targets.is_empty() || !self.prepare(config, &cost.data, n, support) {
            return out;
        }
        self.active.clear();
        self.active.extend(0..targets.len());
        self.omega.clear();
        self.omega
            .extend((0..targets.len()).map(|_| Overrelaxation::new(config.overrelaxation)));
        self.load(n, k, targets);
        let mut failed = vec![false; targets.len()];
        let mut pending_check = false;
        for ii in 0..config.max_iter {
            let w = padded(self.active.len());
            // T1 = K^T U: the column sums for the v update and for the last check.
            product(isa, n, k, w, &self.kern_t, &self.u, &mut self.t1);
            if pending_check {
                self.finish_converged(config, n, k, ii, &mut out);
                if self.active.is_empty() {
                    return out;
                }
            }
            let w = padded(self.active.len());
            // V = B / T1, over-relaxed.
            let count = self.active.len();
            self.factors.clear();
            self.factors
                .extend(self.active.iter().map(|&t| self.omega[t].factor()));
            for j in 0..n {
                let r = j * w..j * w + count;
                if !relax_row(
                    isa,
                    &mut self.v[r.clone()],
                    &self.bt[r.clone()],
                    0.0,
                    &self.t1[r],
                    &self.factors,
                    &mut self.flags,
                ) {
                    mark(&self.flags, &self.active, &mut failed);
                }
            }
            // T2 = K V; U = a / T2, plain at the checks and at the cap.
            product(isa, k, n, w, &self.kern, &self.v, &mut self.t2);
            pending_check = ii.is_multiple_of(CHECK_EVERY);
            if pending_check || ii + 1 == config.max_iter {
                self.factors.fill(1.0);
            }
            for (i, &ai) in a.iter().enumerate() {
                let r = i * w..i * w + count;
                if !relax_row(
                    isa,
                    &mut self.u[r.clone()],
                    &[],
                    ai,
                    &self.t2[r],
                    &self.factors,
                    &mut self.flags,
                ) {
                    mark(&self.flags, &self.active, &mut failed);
                }
            }
            if self.active.iter().any(|&t| failed[t]) {
                let keep: Vec<usize> = self
                    .active
                    .iter()
                    .copied()
                    .filter(|&t| !failed[t])
                    .collect();
                self.compact(n, k, &keep);
                if self.active.is_empty() {
                    return out;
                }
            }
        }
        // The cap: the final state's error decides convergence.
        let w = padded(self.active.len());
        product(isa, n, k, w, &self.kern_t, &self.u, &mut self.t1);
        self.errors(n, w);
        for c in 0..self.active.len() {
            let err = self.errors[c];
            let t = self.active[c];
            out[t] = Some(BatchOutcome {
                cost: self.cost_of(n, k, w, c),
                iterations: config.max_iter,
                converged: err < config.tol,
            });
        }
        out
    }

    /// Builds the kernel, its transpose, `K o C` and POT's start; `false` when the
    /// exponents are out of range.
    fn prepare(
        &mut self,
        config: &SinkhornConfig,
        cost: &[f64],
        n: usize,
        support: &[usize],
    ) -> bool {
        let inv = 1.0 / config.reg;
        let k = support.len();
        let mut lo = f64::INFINITY;
        let mut mins = Vec::with_capacity(k);
        for &s in support {
            let row = &cost[s * n..(s + 1) * n];
            let (l, h) = row
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &c| {
                    (l.min(c), h.max(c))
                });
            if (h - l) * inv > SAFE_EXPONENT {
                return false;
            }
            lo = lo.min(l);
            mins.push(l);
        }
        self.kern.clear();
        self.weighted.clear();
        self.u0.clear();
        for (&s, &l) in support.iter().zip(&mins) {
            let row = &cost[s * n..(s + 1) * n];
            let start = self.kern.len();
            self.kern.extend(row.iter().map(|&c| (l - c) * inv));
            exp_in_place(&mut self.kern[start..]);
            // POT's u = 1/k on exp(-(C - lo) / reg), in terms of the shifted rows.
            let u = ((lo - l) * inv).exp() / k as f64;
            if !(u > 0.0 && u.is_finite()) {
                return false;
            }
            self.u0.push(u);
        }
        for (kr, &s) in self.kern.chunks_exact(n).zip(support) {
            let row = &cost[s * n..(s + 1) * n];
            self.weighted.extend(kr.iter().zip(row).map(|(k, c)| k * c));
        }
        self.kern_t.clear();
        self.kern_t.resize(n * k, 0.0);
        for (i, kr) in self.kern.chunks_exact(n).enumerate() {
            for (j, &x) in kr.iter().enumerate() {
                self.kern_t[j * k + i] = x;
            }
        }
        true
    }

    /// Lays out the targets `active` as columns: `B^T`, `U`
    /// (POT's start) and `V` (ones; `v` is recomputed first).
    fn load(&mut self, n: usize, k: usize, targets: &[&[f64]]) {
        let count = self.active.len();
        let w = padded(count);
        self.bt.clear();
        self.bt.resize(n * w, 0.0);
        for (c, &t) in self.active.iter().enumerate() {
            for (j, &b) in targets[t].iter().enumerate() {
                self.bt[j * w + c] = b;
            }
        }
        self.u.clear();
        self.u.resize(k * w, 0.0);
        for (i, &u) in self.u0.iter().enumerate() {
            self.u[i * w..i * w + count].fill(u);
        }
        self.v.clear();
        self.v.resize(n * w, 0.0);
        for j in 0..n {
            self.v[j * w..j * w + count].fill(1.0);
        }
        self.t1.clear();
        self.t1.resize(n * w, 0.0);
        self.t2.clear();
        self.t2.resize(k * w, 0.0);
    }

    /// At the top of iteration `ii`, after a check iteration: the targets whose
    /// error is below `tol` are finished; the others' errors feed their
    /// over-relaxation.
    fn finish_converged(
        &mut self,
        config: &SinkhornConfig,
        n: usize,
        k: usize,
        ii: usize,
        out: &mut [Option<BatchOutcome>],
    ) {
        let w = padded(self.active.len());
        self.errors(n, w);
        let mut keep = Vec::with_capacity(self.active.len());
        for c in 0..self.active.len() {
            let t = self.active[c];
            let err = self.errors[c];
            if err < config.tol {
                out[t] = Some(BatchOutcome {
                    cost: self.cost_of(n, k, w, c),
                    iterations: ii,
                    converged: true,
                });
            } else {
                self.omega[t].observe(err);
                keep.push(t);
            }
        }
        if keep.len() < self.active.len() {
            self.compact(n, k, &keep);
        }
    }

    /// `||v o (K^T u) - b||_2` of every active column into `errors` (`t1` holds
    /// `K^T U`), accumulated row by row.
    fn errors(&mut self, n: usize, w: usize) {
        let count = self.active.len();
        self.errors.clear();
        self.errors.resize(count, 0.0);
        for j in 0..n {
            let r = j * w..j * w + count;
            for (((e, v), t), b) in self
                .errors
                .iter_mut()
                .zip(&self.v[r.clone()])
                .zip(&self.t1[r.clone()])
                .zip(&self.bt[r])
            {
                let d = v * t - b;
                *e += d * d;
            }
        }
        self.errors.iter_mut().for_each(|e| *e = e.sqrt());
    }

    /// `<P, C> = sum_i u_i sum_j (K o C)_ij v_j` of column `c`.
    fn cost_of(&mut self, n: usize, k: usize, w: usize, c: usize) -> f64 {
        self.column.clear();
        self.column.extend((0..n).map(|j| self.v[j * w + c]));
        let mut total = 0.0;
        for i in 0..k {
            let row = &self.weighted[i * n..(i + 1) * n];
            let s: f64 = row.iter().zip(&self.column).map(|(x, v)| x * v).sum();
            total += self.u[i * w + c] * s;
        }
        total
    }

    /// Keeps only the columns of the targets `keep` (in order).
    fn compact(&mut self, n: usize, k: usize, keep: &[usize]) {
        let old_w = padded(self.active.len());
        // `keep` is a subsequence of `active`.
        let mut pos = Vec::with_capacity(keep.len());
        let mut c = 0;
        for &t in keep {
            while self.active[c] != t {
                c += 1;
            }
            pos.push(c);
        }
        let new_w = padded(keep.len());
        // `t1` too: a compaction at a check is followed by the v update from it.
        for (m, rows) in [
            (&mut self.bt, n),
            (&mut self.u, k),
            (&mut self.v, n),
            (&mut self.t1, n),
        ] {
            self.scratch.clear();
            self.scratch.resize(rows * new_w, 0.0);
            for r in 0..rows {
                for (c, &p) in pos.iter().enumerate() {
                    self.scratch[r * new_w + c] = m[r * old_w + p];
                }
            }
            std::mem::swap(m, &mut self.scratch);
        }
        self.t2.resize(k * new_w, 0.0);
        self.active.clear();
        self.active.extend_from_slice(keep);
    }
}

/// Marks the targets whose `flags` are set as failed.
fn mark(flags: &[bool], active: &[usize], failed: &mut [bool]) {
    for (&f, &t) in flags.iter().zip(active) {
        failed[t] |= f;
    }
}

/// `x_c = relax(x_c, num_c / den_c, w_c)` along a row of scaling columns (the same
/// operations as [`super::relax`]), with `num_c` the entries of `num` or, when it is
/// empty, the scalar `scalar`; `num_c = 0` gives `x_c = 0`. Returns `false` if some
/// result is non-finite or not positive where `num_c > 0`, and then `flags` marks
/// those entries.
#[inline(always)]
fn relax_row_body(
    x: &mut [f64],
    num: &[f64],
    scalar: f64,
    den: &[f64],
    w: &[f64],
    flags: &mut Vec<bool>,
) -> bool {
    let count = x.len();
    let num_at = |c: usize| if num.is_empty() { scalar } else { num[c] };
    flags.clear();
    flags.resize(count, false);
    // A vectorisable pass for the plain and first-order updates; entries that need
    // `pow` keep their old value and are flagged.
    let mut far = false;
    for c in 0..count {
        let nc = num_at(c);
        let plain = nc / den[c];
        let old = x[c];
        let r = plain / old - 1.0;
        let one = w[c] == 1.0;
        let near = r.abs() <= LINEAR_RELAX;
        let pow = nc != 0.0 && !one && !near;
        far |= pow;
        flags[c] = pow;
        x[c] = if nc == 0.0 {
            0.0
        } else if one {
            plain
        } else if near {
            old * (1.0 + w[c] * r)
        } else {
            old
        };
    }
    if far {
        for c in 0..count {
            if flags[c] {
                let nc = num_at(c);
                x[c] *= (nc / den[c] / x[c]).powf(w[c]);
            }
        }
    }
    let mut ok = true;
    for c in 0..count {
        let nc = num_at(c);
        let good = x[c].is_finite() && (x[c] > 0.0 || nc == 0.0);
        flags[c] = !good;
        ok &= good;
    }
    ok
}

multiversion! {
    /// [`relax_row_body`] on the widest SIMD level.
    fn relax_row(
        x: &mut [f64],
        num: &[f64],
        scalar: f64,
        den: &[f64],
        w: &[f64],
        flags: &mut Vec<bool>,
    ) -> bool {
        all => relax_row_body(x, num, scalar, den, w, flags)
    }
}

/// `count` rounded up to whole tiles.
fn padded(count: usize) -> usize {
    count.div_ceil(NB).max(1) * NB
}

/// `c (m x w) = a (m x inner) * b (inner x w)`, row-major, `w` a multiple of [`NB`]:
/// each element is `fma(a_ip, b_pj, acc)` for `p = 0, 1, ..` from zero, the same bits
/// at every SIMD level.
#[inline(always)]
fn product_body(m: usize, inner: usize, w: usize, a: &[f64], b: &[f64], c: &mut [f64]) {
    for j0 in (0..w).step_by(NB) {
        let mut i0 = 0;
        while i0 + MR <= m {
            let mut acc = [[0.0f64; NB]; MR];
            for p in 0..inner {
                let brow = &b[p * w + j0..p * w + j0 + NB];
                for (r, acc) in acc.iter_mut().enumerate() {
                    let x = a[(i0 + r) * inner + p];
                    for (y, &bv) in acc.iter_mut().zip(brow) {
                        *y = x.mul_add(bv, *y);
                    }
                }
            }
            for (r, acc) in acc.iter().enumerate() {
                c[(i0 + r) * w + j0..(i0 + r) * w + j0 + NB].copy_from_slice(acc);
            }
            i0 += MR;
        }
        for i in i0..m {
            let mut acc = [0.0f64; NB];
            for p in 0..inner {
                let brow = &b[p * w + j0..p * w + j0 + NB];
                let x = a[i * inner + p];
                for (y, &bv) in acc.iter_mut().zip(brow) {
                    *y = x.mul_add(bv, *y);
                }
            }
            c[i * w + j0..i * w + j0 + NB].copy_from_slice(&acc);
        }
    }
}

multiversion! {
    /// [`product_body`] on the widest SIMD level.
    fn product(m: usize, inner: usize, w: usize, a: &[f64], b: &[f64], c: &mut [f64]) {
        all => product_body(m, inner, w, a, b, c)
    }
}
