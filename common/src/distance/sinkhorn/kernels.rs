//! The Sinkhorn scaling kernels: fixed-order dot products (with an AVX-512 path), fused
//! `axpy` sweeps, the scaling pass and weighted column sums, each with one result
//! whatever the SIMD level.

use super::*;

/// Lanes of the dot product (fixed, so results do not depend on the SIMD level):
/// four independent accumulators of 8 hide the latency of the additions.
const LANES: usize = 32;

/// `sum_j k_j y_j`: lane `l` of `LANES` accumulates the entries `j = l (mod LANES)`
/// by fused multiply-adds (the last partial chunk as if padded with zeros), then
/// [`reduce`] adds the lanes in a fixed order. [`zmm::dot`] does the same with
/// AVX-512 registers.
#[inline(always)]
fn dot(k: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    let kc = k.chunks_exact(LANES);
    let yc = y.chunks_exact(LANES);
    let (kr, yr) = (kc.remainder(), yc.remainder());
    for (ks, ys) in kc.zip(yc) {
        for l in 0..LANES {
            acc[l] = ks[l].mul_add(ys[l], acc[l]);
        }
    }
    for (l, (&a, &b)) in kr.iter().zip(yr).enumerate() {
        acc[l] = a.mul_add(b, acc[l]);
    }
    reduce(&acc)
}

/// The fixed reduction of [`dot`]'s accumulators: the four groups of 8 lanes
/// pairwise, then the 8 lanes as `((0 + 4) + (1 + 5)) + ((2 + 6) + (3 + 7))`.
#[inline(always)]
fn reduce(acc: &[f64; LANES]) -> f64 {
    let mut half = [0.0f64; 8];
    for l in 0..8 {
        half[l] = (acc[l] + acc[l + 8]) + (acc[l + 16] + acc[l + 24]);
    }
    ((half[0] + half[4]) + (half[1] + half[5])) + ((half[2] + half[6]) + (half[3] + half[7]))
}

/// [`dot`] with AVX-512 intrinsics (LLVM vectorises the generic loop poorly): the
/// same operations in the same order.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod zmm {
    use super::{LANES, reduce};
    use std::arch::x86_64::{
        __m512d, _mm512_fmadd_pd, _mm512_loadu_pd, _mm512_maskz_loadu_pd, _mm512_setzero_pd,
        _mm512_storeu_pd,
    };

    /// [`super::dot`].
    ///
    /// # Safety
    /// The CPU must have AVX-512F and FMA, and the caller must be compiled with them.
    #[inline(always)]
    pub(super) unsafe fn dot(k: &[f64], y: &[f64]) -> f64 {
        let n = k.len().min(y.len());
        let whole = n - n % LANES;
        // SAFETY: AVX-512F and FMA (the caller's guarantee); full loads read 8 entries
        // at `i + 8 q + 8 <= whole <= n` of both slices, masked loads only the
        // `count` entries before `n`.
        unsafe {
            let mut acc: [__m512d; 4] = [_mm512_setzero_pd(); 4];
            let (kp, yp) = (k.as_ptr(), y.as_ptr());
            let mut i = 0;
            while i < whole {
                for (q, a) in acc.iter_mut().enumerate() {
                    let x = _mm512_loadu_pd(kp.add(i + 8 * q));
                    *a = _mm512_fmadd_pd(x, _mm512_loadu_pd(yp.add(i + 8 * q)), *a);
                }
                i += LANES;
            }
            // The partial chunk, as if padded with zeros (fma(0, 0, a) = a).
            for (q, a) in acc.iter_mut().enumerate() {
                let start = whole + 8 * q;
                if start >= n {
                    break;
                }
                let mask = ((1u32 << (n - start).min(8)) - 1) as u8;
                let x = _mm512_maskz_loadu_pd(mask, kp.add(start));
                let z = _mm512_maskz_loadu_pd(mask, yp.add(start));
                *a = _mm512_fmadd_pd(x, z, *a);
            }
            let mut lanes = [0.0f64; LANES];
            for (q, a) in acc.iter().enumerate() {
                _mm512_storeu_pd(lanes.as_mut_ptr().add(8 * q), *a);
            }
            reduce(&lanes)
        }
    }
}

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
        // SAFETY: the AVX-512 variant runs only on CPUs with AVX-512F and FMA.
        avx512(_) => scale_pass_body(kernel, m, v, a, omega, u, w, |k, y| {
            #[allow(unsafe_code)]
            unsafe { zmm::dot(k, y) }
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
