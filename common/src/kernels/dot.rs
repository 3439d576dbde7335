//! Fixed-order `f64` dot products (the Sinkhorn iteration's `K v`): [`dot`] in portable
//! code and `dot_zmm` with AVX-512 intrinsics, the same operations in the same order, so
//! one result whatever the SIMD level.

#[cfg(target_arch = "x86_64")]
use crate::kernels::dispatch::Avx512;

/// Lanes of the dot product (fixed, so results do not depend on the SIMD level):
/// four independent accumulators of 8 hide the latency of the additions.
const LANES: usize = 32;

/// `sum_j k_j y_j` for slices of equal length: lane `l` of `LANES` accumulates the
/// entries `j = l (mod LANES)` by fused multiply-adds (the last partial chunk as if
/// padded with zeros), then [`reduce`] adds the lanes in a fixed order.
#[inline(always)]
pub fn dot(k: &[f64], y: &[f64]) -> f64 {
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

/// [`dot`] with AVX-512 intrinsics (LLVM vectorises the generic loop poorly): the same
/// operations in the same order. Fastest inlined into code compiled for AVX-512 (the
/// AVX-512 variant of a `multiversion!` function, which hands out `cpu`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn dot_zmm(cpu: Avx512, k: &[f64], y: &[f64]) -> f64 {
    zmm::dot(cpu, k, y)
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod zmm {
    use super::{LANES, reduce};
    use crate::kernels::dispatch::Avx512;
    use std::arch::x86_64::{
        __m512d, _mm512_fmadd_pd, _mm512_loadu_pd, _mm512_maskz_loadu_pd, _mm512_setzero_pd,
        _mm512_storeu_pd,
    };

    /// [`super::dot_zmm`].
    #[inline(always)]
    pub(super) fn dot(_cpu: Avx512, k: &[f64], y: &[f64]) -> f64 {
        let n = k.len().min(y.len());
        let whole = n - n % LANES;
        // SAFETY: the token proves that the CPU has AVX-512F and FMA; full loads read 8
        // entries at `i + 8 q + 8 <= whole <= n` of both slices (`n` the shorter
        // length), masked loads only entries before `n`.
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
