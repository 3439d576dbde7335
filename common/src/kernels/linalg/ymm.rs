//! The AVX2 intrinsics kernels of [`super::product`], the 256-bit counterparts of
//! `zmm.rs`: [`tile`] (a whole register tile, each column block of [`NR`] in two
//! registers), [`narrow`] (outputs of at most [`NARROW`] columns, lanes over 8 rows) and
//! [`stream`] (whole column blocks, `b` held in registers [`STREAM_K`] rows at a time).
//! Each does the same operations in the same order as the portable tile (initial value,
//! one fused multiply-add per element and step, then the fused ReLU and mask), so every
//! SIMD level still gives the same bits.
//!
//! Each takes an [`Avx2`] token, which only a successful run-time detection creates, and
//! asserts the bounds of the accesses it makes, so all of them are safe to call.

use super::NR;
use super::product::{Product, extent};
use crate::kernels::dispatch::Avx2;
use crate::kernels::gemm::Op;
use std::arch::x86_64::{
    __m256, _CMP_GT_OQ, _mm256_add_ps, _mm256_and_ps, _mm256_cmp_ps, _mm256_fmadd_ps,
    _mm256_loadu_ps, _mm256_max_ps, _mm256_permute2f128_ps, _mm256_set1_ps, _mm256_setzero_ps,
    _mm256_shuffle_ps, _mm256_storeu_ps, _mm256_unpackhi_ps, _mm256_unpacklo_ps,
};

/// Lanes of one register.
const LANES: usize = 8;

/// Registers per column block of [`NR`].
const HALVES: usize = NR / LANES;

/// Widest output (columns) that [`narrow`] computes.
pub(super) const NARROW: usize = 8;

/// Deepest chunk of the inner dimension whose `b` block [`stream`] holds in registers
/// (two registers per row: ten, beside two accumulators, the broadcast and zero, of
/// sixteen).
pub(super) const STREAM_K: usize = 5;

/// The transpose of the 8 x 8 block whose rows are `r` (lane `j` of `r[i]` is element
/// `(i, j)`): lane `i` of result `j` is element `(i, j)`.
#[inline(always)]
fn transpose(_cpu: Avx2, r: &[__m256; 8]) -> [__m256; 8] {
    // SAFETY: register-only intrinsics of AVX, which the CPU has (the token).
    unsafe {
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        // Per 128-bit half `h`: `u[c]` (rows 0..4) and `u[4 + c]` (rows 4..8) hold
        // column `4h + c`.
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        [
            _mm256_permute2f128_ps::<0x20>(u0, u4),
            _mm256_permute2f128_ps::<0x20>(u1, u5),
            _mm256_permute2f128_ps::<0x20>(u2, u6),
            _mm256_permute2f128_ps::<0x20>(u3, u7),
            _mm256_permute2f128_ps::<0x31>(u0, u4),
            _mm256_permute2f128_ps::<0x31>(u1, u5),
            _mm256_permute2f128_ps::<0x31>(u2, u6),
            _mm256_permute2f128_ps::<0x31>(u3, u7),
        ]
    }
}

/// `v` where `mask > 0`, zero elsewhere (NaN masks give zero), as the portable store.
///
/// # Safety
/// Register-only AVX intrinsics: the caller holds an [`Avx2`] token.
#[inline(always)]
unsafe fn keep_where_positive(v: __m256, mask: __m256) -> __m256 {
    // SAFETY: AVX, which the caller's token proves.
    unsafe {
        let zero = _mm256_setzero_ps();
        _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(mask, zero), v)
    }
}

/// The whole product for outputs of at most [`NARROW`] columns and `a` read row-wise:
/// lanes run over 8 rows at a time (not over the few columns, most of which a tile would
/// compute for nothing); `a` is read 8 x 8 values at a time and transposed in registers.
/// Each element sees the operations of [`tile`] in the same order.
///
/// # Panics
/// If `p` does not pass `Product::check` for `c` and `ldc`, `p.op_a` is not `Op::N` or
/// `p.n` is not in `1..=NARROW`.
#[inline(always)]
pub(super) fn narrow(cpu: Avx2, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    p.check(c, ldc);
    assert!(
        p.op_a == Op::N && (1..=NARROW).contains(&p.n),
        "ymm: not narrow"
    );
    if p.m == 0 {
        return;
    }
    // SAFETY: `p` was checked just above (with `m >= 1`, so all of it), `p.op_a` is
    // `Op::N` and `N == p.n`.
    unsafe {
        match p.n {
            1 => narrow_n::<1>(cpu, p, c, ldc),
            2 => narrow_n::<2>(cpu, p, c, ldc),
            3 => narrow_n::<3>(cpu, p, c, ldc),
            4 => narrow_n::<4>(cpu, p, c, ldc),
            5 => narrow_n::<5>(cpu, p, c, ldc),
            6 => narrow_n::<6>(cpu, p, c, ldc),
            7 => narrow_n::<7>(cpu, p, c, ldc),
            _ => narrow_n::<NARROW>(cpu, p, c, ldc),
        }
    }
}

/// [`narrow`] for `N == p.n` output columns (accumulators in registers).
///
/// # Safety
/// `p` passed `Product::check` for `c` and `ldc`, `p.m >= 1`, `p.op_a` is `Op::N` and
/// `N == p.n`.
#[inline(always)]
unsafe fn narrow_n<const N: usize>(cpu: Avx2, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    let (m, k, lda, ldb) = (p.m, p.k, p.lda, p.ldb);
    debug_assert!(p.n == N);
    // SAFETY: the CPU has AVX2 and FMA (the token). `a` is read at rows `< m` and
    // columns `< k` only (inside the checked `(m - 1) * lda + k`; partial blocks go
    // through a zeroed buffer); `b` and `bias` are read in columns `< n`; `c`, `init`
    // and the mask are accessed at `(i, j)` with `i < m`, `j < n` only.
    unsafe {
        let zero = _mm256_setzero_ps();
        let mut start = [zero; N];
        if let Some(bias) = p.bias {
            for (j, v) in start.iter_mut().enumerate() {
                *v = _mm256_set1_ps(*bias.get_unchecked(j));
            }
        }
        let a = p.a.as_ptr();
        let out = c.as_mut_ptr();
        let mut i0 = 0;
        while i0 < m {
            let rows = (m - i0).min(LANES);
            let mut acc = start;
            if let Some(init) = p.init {
                let mut lanes = [[0.0f32; LANES]; N];
                for i in 0..rows {
                    for (j, v) in lanes.iter_mut().enumerate() {
                        v[i] = *init.get_unchecked((i0 + i) * ldc + j);
                    }
                }
                for (acc, v) in acc.iter_mut().zip(&lanes) {
                    *acc = _mm256_loadu_ps(v.as_ptr());
                }
            }
            let mut q0 = 0;
            while q0 < k {
                let cols = (k - q0).min(LANES);
                let mut r = [zero; LANES];
                if cols == LANES && rows == LANES {
                    for (i, r) in r.iter_mut().enumerate() {
                        *r = _mm256_loadu_ps(a.add((i0 + i) * lda + q0));
                    }
                } else {
                    for (i, r) in r.iter_mut().enumerate().take(rows) {
                        let mut part = [0.0f32; LANES];
                        let src = a.add((i0 + i) * lda + q0);
                        for (q, v) in part.iter_mut().enumerate().take(cols) {
                            *v = *src.add(q);
                        }
                        *r = _mm256_loadu_ps(part.as_ptr());
                    }
                }
                let at = transpose(cpu, &r);
                let b = p.b.as_ptr().add(q0 * ldb);
                for (q, &x) in at.iter().enumerate().take(cols) {
                    let b = b.add(q * ldb);
                    for (j, acc) in acc.iter_mut().enumerate() {
                        *acc = _mm256_fmadd_ps(x, _mm256_set1_ps(*b.add(j)), *acc);
                    }
                }
                q0 += cols;
            }
            if p.relu {
                // `max(v, 0)` maps NaN and -0 to 0, as `relu` does.
                for acc in acc.iter_mut() {
                    *acc = _mm256_max_ps(*acc, zero);
                }
            }
            let mut lanes = [[0.0f32; LANES]; N];
            for (o, &v) in lanes.iter_mut().zip(&acc) {
                _mm256_storeu_ps(o.as_mut_ptr(), v);
            }
            match p.mask {
                None => {
                    for i in 0..rows {
                        let row = out.add((i0 + i) * ldc);
                        for (j, o) in lanes.iter().enumerate() {
                            *row.add(j) = o[i];
                        }
                    }
                }
                Some(mask) => {
                    for i in 0..rows {
                        let at = (i0 + i) * ldc;
                        for (j, o) in lanes.iter().enumerate() {
                            let keep = *mask.get_unchecked(at + j) > 0.0;
                            *out.add(at + j) = if keep { o[i] } else { 0.0 };
                        }
                    }
                }
            }
            i0 += rows;
        }
    }
}

/// The whole product for `a` read row-wise and whole column blocks (`n` a multiple of
/// [`NR`]), for short inner dimensions: for each block of 16 columns and each chunk of
/// at most [`STREAM_K`] inner rows, that `b` block stays in registers while the output
/// rows stream past it; a chunk after the first continues from the partial sums stored
/// in `c`, the last one applies the ReLU and the mask. Each element sees the operations
/// of [`tile`] in the same order.
///
/// # Panics
/// If `p` does not pass `Product::check` for `c` and `ldc`, `p.op_a` is not `Op::N`,
/// `p.k` is 0 or `p.n` is not a multiple of [`NR`].
#[inline(always)]
pub(super) fn stream(cpu: Avx2, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    p.check(c, ldc);
    assert!(
        p.op_a == Op::N && p.k >= 1 && p.n.is_multiple_of(NR),
        "ymm: not a stream shape"
    );
    if p.m == 0 {
        return;
    }
    for j0 in (0..p.n).step_by(NR) {
        let mut q0 = 0;
        while q0 < p.k {
            let kc = (p.k - q0).min(STREAM_K);
            // SAFETY: `p` was checked above (with `m, k >= 1`, so all of it) and has the
            // shape `stream_chunk` takes; `q0 + kc <= k`, `j0 + NR <= n`.
            unsafe {
                match kc {
                    1 => stream_chunk::<1>(cpu, p, c, ldc, j0, q0),
                    2 => stream_chunk::<2>(cpu, p, c, ldc, j0, q0),
                    3 => stream_chunk::<3>(cpu, p, c, ldc, j0, q0),
                    4 => stream_chunk::<4>(cpu, p, c, ldc, j0, q0),
                    _ => stream_chunk::<STREAM_K>(cpu, p, c, ldc, j0, q0),
                }
            }
            q0 += kc;
        }
    }
}

/// Inner rows `q0 .. q0 + K` of the column block at `j0`, for every output row (see
/// [`stream`]).
///
/// # Safety
/// `p` passed `Product::check` for `c` and `ldc`, `p.m >= 1`, `p.op_a` is `Op::N`,
/// `p.n` is a multiple of [`NR`], `q0 + K <= p.k` and `j0 + NR <= p.n`.
#[inline(always)]
unsafe fn stream_chunk<const K: usize>(
    _cpu: Avx2,
    p: &Product<'_>,
    c: &mut [f32],
    ldc: usize,
    j0: usize,
    q0: usize,
) {
    let (m, lda, ldb) = (p.m, p.lda, p.ldb);
    debug_assert!(q0 + K <= p.k && j0 + NR <= p.n);
    let first = q0 == 0;
    let last = q0 + K == p.k;
    // SAFETY: the CPU has AVX2 and FMA (the token). With `Product::check`: `a` is read
    // at `(i, q)` with `i < m`, `q < k`; `b` at rows `< k`, columns `j0 .. j0 + 16 <= n
    // <= ldb`; `bias` at columns below `padded(n)`; `c`, `init` and `mask` at `(i, j)`,
    // `i < m`, `j < n`. `c` is read (partial sums) and written through one raw pointer.
    unsafe {
        let zero = _mm256_setzero_ps();
        let mut w = [[zero; HALVES]; K];
        for (q, w) in w.iter_mut().enumerate() {
            for (h, w) in w.iter_mut().enumerate() {
                *w = _mm256_loadu_ps(p.b.as_ptr().add((q0 + q) * ldb + j0 + h * LANES));
            }
        }
        let out = c.as_mut_ptr().add(j0);
        let mut bias = [zero; HALVES];
        if let Some(b) = p.bias.filter(|_| first) {
            for (h, v) in bias.iter_mut().enumerate() {
                *v = _mm256_loadu_ps(b.as_ptr().add(j0 + h * LANES));
            }
        }
        let init: Option<*const f32> = if first {
            p.init.map(|init| init.as_ptr().add(j0))
        } else {
            Some(out.cast_const())
        };
        let relu = last && p.relu;
        let mask = p.mask.filter(|_| last).map(|mask| mask.as_ptr().add(j0));
        let a = p.a.as_ptr().add(q0);
        for i in 0..m {
            let row = a.add(i * lda);
            let mut acc = bias;
            if let Some(init) = init {
                for (h, v) in acc.iter_mut().enumerate() {
                    *v = _mm256_loadu_ps(init.add(i * ldc + h * LANES));
                }
            }
            for (q, w) in w.iter().enumerate() {
                let x = _mm256_set1_ps(*row.add(q));
                for (acc, &w) in acc.iter_mut().zip(w) {
                    *acc = _mm256_fmadd_ps(x, w, *acc);
                }
            }
            for (h, acc) in acc.iter_mut().enumerate() {
                if relu {
                    *acc = _mm256_max_ps(*acc, zero);
                }
                if let Some(mask) = mask {
                    *acc =
                        keep_where_positive(*acc, _mm256_loadu_ps(mask.add(i * ldc + h * LANES)));
                }
                _mm256_storeu_ps(out.add(i * ldc + h * LANES), *acc);
            }
        }
    }
}

/// The whole tile at rows `i0 .. i0 + MR`, columns `j0 .. j0 + NB * NR` (all below
/// `p.n`), and with `S = 1` the column sums of `b` into row `p.m`.
///
/// Fast only inlined into code compiled for AVX2 (the AVX2 variant of
/// `product_kernel`, which holds the token).
///
/// # Panics
/// If an access would leave its operand (`p` must have passed `Product::check` for `c`
/// and `ldc`, and the tile must be whole).
#[inline(always)]
pub(super) fn tile<const MR: usize, const NB: usize, const S: usize>(
    _cpu: Avx2,
    p: &Product<'_>,
    i0: usize,
    j0: usize,
    c: &mut [f32],
    ldc: usize,
) {
    const { assert!(MR >= 1 && NB >= 1) };
    let (k, lda, ldb) = (p.k, p.lda, p.ldb);
    let width = NB * NR;
    // Every access below is inside these bounds, which follow from `Product::check`
    // (run by `product_on` before any kernel) for a whole tile; they are checked here
    // all the same (a few comparisons per tile), so that no caller can make the loads
    // and stores below leave their slices.
    assert!(
        MR <= p.m && i0 <= p.m - MR && width <= p.n && j0 <= p.n - width,
        "ymm: not a whole tile"
    );
    let c_end = extent(i0 + MR - 1, ldc, j0 + width);
    assert!(c_end <= c.len(), "ymm: c out of bounds");
    assert!(
        S == 0 || extent(p.m, ldc, j0 + width) <= c.len(),
        "ymm: sums out of bounds"
    );
    assert!(
        p.mask.is_none_or(|mask| c_end <= mask.len()),
        "ymm: mask out of bounds"
    );
    assert!(
        p.bias.is_none_or(|bias| j0 + width <= bias.len())
            && p.init.is_none_or(|init| c_end <= init.len()),
        "ymm: bias or init out of bounds"
    );
    assert!(
        k == 0 || extent(k - 1, ldb, j0 + width) <= p.b.len(),
        "ymm: b out of bounds"
    );
    assert!(
        k == 0
            || match p.op_a {
                Op::N => extent(i0 + MR - 1, lda, k) <= p.a.len(),
                Op::T => extent(k - 1, lda, i0 + MR) <= p.a.len(),
            },
        "ymm: a out of bounds"
    );
    // SAFETY (all loads and stores): inside the bounds asserted above; the intrinsics
    // need AVX2 and FMA, which the CPU has (the token).
    unsafe {
        let zero = _mm256_setzero_ps();
        // Register `t * HALVES + h` holds columns `j0 + t * NR + h * LANES ..`.
        let mut init = [[zero; HALVES]; NB];
        if let Some(bias) = p.bias {
            for (t, v) in init.iter_mut().enumerate() {
                for (h, v) in v.iter_mut().enumerate() {
                    *v = _mm256_loadu_ps(bias.as_ptr().add(j0 + t * NR + h * LANES));
                }
            }
        }
        let mut acc: [[[__m256; HALVES]; NB]; MR] = [init; MR];
        if let Some(init) = p.init {
            for (r, acc) in acc.iter_mut().enumerate() {
                let row = init.as_ptr().add((i0 + r) * ldc + j0);
                for (t, v) in acc.iter_mut().enumerate() {
                    for (h, v) in v.iter_mut().enumerate() {
                        *v = _mm256_loadu_ps(row.add(t * NR + h * LANES));
                    }
                }
            }
        }
        let mut sums: [[[__m256; HALVES]; NB]; S] = [[[zero; HALVES]; NB]; S];
        let b = p.b.as_ptr().add(j0);
        let mut bq = [[zero; HALVES]; NB];
        let load_b = |bq: &mut [[__m256; HALVES]; NB], q: usize| {
            for (t, v) in bq.iter_mut().enumerate() {
                for (h, v) in v.iter_mut().enumerate() {
                    *v = _mm256_loadu_ps(b.add(q * ldb + t * NR + h * LANES));
                }
            }
        };
        match p.op_a {
            Op::N => {
                // Row offsets as independent index registers (not a chain of
                // additions, which would bound the loop at one row per cycle).
                let mut offsets = [0usize; MR];
                for (r, o) in offsets.iter_mut().enumerate() {
                    *o = std::hint::black_box(r * lda);
                }
                let a = p.a.as_ptr().add(i0 * lda);
                for q in 0..k {
                    load_b(&mut bq, q);
                    let a_q = a.add(q);
                    for (acc, &o) in acc.iter_mut().zip(&offsets) {
                        let x = _mm256_set1_ps(*a_q.add(o));
                        for (acc, y) in acc.iter_mut().zip(&bq) {
                            for (acc, &y) in acc.iter_mut().zip(y) {
                                *acc = _mm256_fmadd_ps(x, y, *acc);
                            }
                        }
                    }
                }
            }
            Op::T => {
                let a = p.a.as_ptr().add(i0);
                for q in 0..k {
                    load_b(&mut bq, q);
                    for (r, acc) in acc.iter_mut().enumerate() {
                        let x = _mm256_set1_ps(*a.add(q * lda + r));
                        for (acc, y) in acc.iter_mut().zip(&bq) {
                            for (acc, &y) in acc.iter_mut().zip(y) {
                                *acc = _mm256_fmadd_ps(x, y, *acc);
                            }
                        }
                    }
                    for sums in sums.iter_mut() {
                        for (s, y) in sums.iter_mut().zip(&bq) {
                            for (s, &y) in s.iter_mut().zip(y) {
                                *s = _mm256_add_ps(*s, y);
                            }
                        }
                    }
                }
            }
        }
        for sums in &sums {
            let dst = c.as_mut_ptr().add(p.m * ldc + j0);
            for (t, v) in sums.iter().enumerate() {
                for (h, &v) in v.iter().enumerate() {
                    _mm256_storeu_ps(dst.add(t * NR + h * LANES), v);
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let at = (i0 + r) * ldc + j0;
            let dst = c.as_mut_ptr().add(at);
            for (t, v) in acc.iter().enumerate() {
                for (h, &v) in v.iter().enumerate() {
                    let off = t * NR + h * LANES;
                    // `max(v, 0)` returns its second operand (0) for NaN and for -0, as
                    // `relu` does.
                    let mut v = if p.relu { _mm256_max_ps(v, zero) } else { v };
                    if let Some(mask) = p.mask {
                        v = keep_where_positive(v, _mm256_loadu_ps(mask.as_ptr().add(at + off)));
                    }
                    _mm256_storeu_ps(dst.add(off), v);
                }
            }
        }
    }
}
