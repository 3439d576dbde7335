//! The Sinkhorn scaling kernels: fused `axpy` sweeps, the scaling pass (over the
//! fixed-order dot products of [`crate::kernels::dot`]) and weighted column sums, each
//! with one result whatever the SIMD level.

use super::*;
use crate::kernels::dot::dot;

/// `y += alpha * k` (fused multiply-adds).
#[inline(always)]
fn axpy(alpha: f64, k: &[f64], y: &mut [f64]) {
    for (y, &k) in y.iter_mut().zip(k) {
        *y = alpha.mul_add(k, *y);
    }
}

/// Rows of the kernel whose `axpy`s into `w` are done in one sweep (each `w_j` kept in
/// a register across them; the same operations in the same order as one `axpy` per
/// row).
const AXPY_ROWS: usize = 4;

/// `y += alpha_0 k_0 + .. + alpha_3 k_3`, added row after row.
#[inline(always)]
fn axpy4(alpha: [f64; AXPY_ROWS], k: [&[f64]; AXPY_ROWS], y: &mut [f64]) {
    for (j, y) in y.iter_mut().enumerate() {
        let mut t = *y;
        for r in 0..AXPY_ROWS {
            t = alpha[r].mul_add(k[r][j], t);
        }
        *y = t;
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn scale_pass_body(
    kernel: &[f64],
    m: usize,
    v: &[f64],
    a: &[f64],
    omega: f64,
    u: &mut [f64],
    w: &mut [f64],
    dot: impl Fn(&[f64], &[f64]) -> f64,
) -> bool {
    w.fill(0.0);
    let n = a.len();
    let blocks = n / AXPY_ROWS;
    for blk in 0..blocks {
        let i0 = blk * AXPY_ROWS;
        let mut x = [0.0; AXPY_ROWS];
        for (r, x) in x.iter_mut().enumerate() {
            let i = i0 + r;
            let xi = relax(u[i], a[i] / dot(&kernel[i * m..(i + 1) * m], v), omega);
            if !(xi.is_finite() && xi > 0.0) {
                return false;
            }
            u[i] = xi;
            *x = xi;
        }
        let rows: [&[f64]; AXPY_ROWS] =
            std::array::from_fn(|r| &kernel[(i0 + r) * m..(i0 + r + 1) * m]);
        axpy4(x, rows, &mut w[..m]);
    }
    for i in blocks * AXPY_ROWS..n {
        let row = &kernel[i * m..(i + 1) * m];
        let xi = relax(u[i], a[i] / dot(row, v), omega);
        if !(xi.is_finite() && xi > 0.0) {
            return false;
        }
        u[i] = xi;
        axpy(xi, row, w);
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
    /// `u_i = relax(u_i, a_i / (K v)_i, omega)` and `w = K^T u` in one pass over the
    /// kernel; `false` if some `u_i` is zero or not finite (then `u`, `w` are partial).
    pub(super) fn scale_pass(
        kernel: &[f64],
        m: usize,
        v: &[f64],
        a: &[f64],
        omega: f64,
        u: &mut [f64],
        w: &mut [f64],
    ) -> bool {
        avx512(cpu) => scale_pass_body(kernel, m, v, a, omega, u, w, |k, y| {
            crate::kernels::dot::dot_zmm(cpu, k, y)
        }),
        avx2 => scale_pass_body(kernel, m, v, a, omega, u, w, dot),
        avx => scale_pass_body(kernel, m, v, a, omega, u, w, dot),
        base => scale_pass_body(kernel, m, v, a, omega, u, w, dot),
    }
}

multiversion! {
    /// `w += K^T u`.
    pub(super) fn weighted_column_sums(kernel: &[f64], m: usize, u: &[f64], w: &mut [f64]) {
        all => column_sums_body(kernel, m, u, w)
    }
}
