//! The AVX-512 intrinsics kernels of [`super::product`]: [`tile`] (a whole register
//! tile), [`narrow`] (outputs of at most [`NARROW`] columns) and [`stream`] (whole
//! column blocks, short inner dimension). Each does the same operations in the same
//! order as the portable tile (initial value, one fused multiply-add per element and
//! step, then the fused ReLU and mask), without the bounds checks and index registers
//! that make the portable loops issue-bound at 16 lanes.
//!
//! Each takes an [`Avx512`] token, which only a successful run-time detection creates,
//! and asserts the bounds of the accesses it makes, so all of them are safe to call.

use super::NR;
use super::product::{Product, extent};
use crate::kernels::dispatch::Avx512;
use crate::kernels::gemm::Op;
use std::arch::x86_64::{
    __m512, __mmask16, _CMP_GT_OQ, _mm512_add_ps, _mm512_cmp_ps_mask, _mm512_fmadd_ps,
    _mm512_loadu_ps, _mm512_maskz_loadu_ps, _mm512_maskz_mov_ps, _mm512_max_ps, _mm512_set1_ps,
    _mm512_setzero_ps, _mm512_shuffle_f32x4, _mm512_shuffle_ps, _mm512_storeu_ps,
    _mm512_unpackhi_ps, _mm512_unpacklo_ps,
};

/// Widest output (columns) that [`narrow`] computes.
pub(super) const NARROW: usize = 8;

/// The transpose of the 16 x 16 block whose rows are `r` (lane `j` of `r[i]` is
/// element `(i, j)`): lane `i` of result `j` is element `(i, j)`.
#[inline(always)]
fn transpose(_cpu: Avx512, r: &[__m512; 16]) -> [__m512; 16] {
    // SAFETY: register-only intrinsics of AVX-512F, which the CPU has (the token).
    unsafe {
        let zero = _mm512_setzero_ps();
        // Per 128-bit lane `l`: `u[4g + c]` holds column `4l + c` of rows `4g .. 4g + 4`.
        let mut u = [zero; 16];
        for g in 0..4 {
            let lo0 = _mm512_unpacklo_ps(r[4 * g], r[4 * g + 1]);
            let hi0 = _mm512_unpackhi_ps(r[4 * g], r[4 * g + 1]);
            let lo1 = _mm512_unpacklo_ps(r[4 * g + 2], r[4 * g + 3]);
            let hi1 = _mm512_unpackhi_ps(r[4 * g + 2], r[4 * g + 3]);
            u[4 * g] = _mm512_shuffle_ps::<0x44>(lo0, lo1);
            u[4 * g + 1] = _mm512_shuffle_ps::<0xEE>(lo0, lo1);
            u[4 * g + 2] = _mm512_shuffle_ps::<0x44>(hi0, hi1);
            u[4 * g + 3] = _mm512_shuffle_ps::<0xEE>(hi0, hi1);
        }
        let mut out = [zero; 16];
        for c in 0..4 {
            let a = _mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]);
            let b = _mm512_shuffle_f32x4::<0xDD>(u[c], u[4 + c]);
            let a2 = _mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]);
            let b2 = _mm512_shuffle_f32x4::<0xDD>(u[8 + c], u[12 + c]);
            out[c] = _mm512_shuffle_f32x4::<0x88>(a, a2);
            out[8 + c] = _mm512_shuffle_f32x4::<0xDD>(a, a2);
            out[4 + c] = _mm512_shuffle_f32x4::<0x88>(b, b2);
            out[12 + c] = _mm512_shuffle_f32x4::<0xDD>(b, b2);
        }
        out
    }
}

/// The whole product for outputs of at most [`NARROW`] columns and `a` read row-wise:
/// lanes run over 16 rows at a time (not over the few columns, most of which a tile
/// would compute for nothing), `a` is read 16 x 16 values at a time and transposed
/// in registers. Each element sees the operations of [`tile`] in the same order.
///
/// # Panics
/// If `p` does not pass `Product::check` for `c` and `ldc`, `p.op_a` is not `Op::N` or
/// `p.n` is not in `1..=NARROW`.
#[inline(always)]
pub(super) fn narrow(cpu: Avx512, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    p.check(c, ldc);
    assert!(
        p.op_a == Op::N && (1..=NARROW).contains(&p.n),
        "zmm: not narrow"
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
unsafe fn narrow_n<const N: usize>(cpu: Avx512, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    let (m, k, lda, ldb) = (p.m, p.k, p.lda, p.ldb);
    debug_assert!(p.n == N);
    // SAFETY: the CPU has AVX-512F and FMA (the token). Loads of `a` are masked to rows
    // `< m` and columns `< k` (inside the checked `(m - 1) * lda + k`); `b` and `bias`
    // are read in columns `< n`; `c`, `init` and the mask are accessed at `(i, j)` with
    // `i < m`, `j < n` only.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut start = [zero; N];
        if let Some(bias) = p.bias {
            for (j, v) in start.iter_mut().enumerate() {
                *v = _mm512_set1_ps(*bias.get_unchecked(j));
            }
        }
        let a = p.a.as_ptr();
        let out = c.as_mut_ptr();
        let mut i0 = 0;
        while i0 < m {
            let rows = (m - i0).min(16);
            let mut acc = start;
            if let Some(init) = p.init {
                let mut lanes = [[0.0f32; 16]; N];
                for i in 0..rows {
                    for (j, v) in lanes.iter_mut().enumerate() {
                        v[i] = *init.get_unchecked((i0 + i) * ldc + j);
                    }
                }
                for (acc, v) in acc.iter_mut().zip(&lanes) {
                    *acc = _mm512_loadu_ps(v.as_ptr());
                }
            }
            let mut q0 = 0;
            while q0 < k {
                let cols = (k - q0).min(16);
                let mut r = [zero; 16];
                if cols == 16 && rows == 16 {
                    for (i, r) in r.iter_mut().enumerate() {
                        *r = _mm512_loadu_ps(a.add((i0 + i) * lda + q0));
                    }
                } else {
                    let lanes: __mmask16 = if cols == 16 { !0 } else { (1 << cols) - 1 };
                    for (i, r) in r.iter_mut().enumerate().take(rows) {
                        *r = _mm512_maskz_loadu_ps(lanes, a.add((i0 + i) * lda + q0));
                    }
                }
                let at = transpose(cpu, &r);
                let b = p.b.as_ptr().add(q0 * ldb);
                for (q, &x) in at.iter().enumerate().take(cols) {
                    let b = b.add(q * ldb);
                    for (j, acc) in acc.iter_mut().enumerate() {
                        *acc = _mm512_fmadd_ps(x, _mm512_set1_ps(*b.add(j)), *acc);
                    }
                }
                q0 += cols;
            }
            if p.relu {
                // `max(v, 0)` maps NaN and -0 to 0, as `relu` does.
                for acc in acc.iter_mut() {
                    *acc = _mm512_max_ps(*acc, zero);
                }
            }
            let mut lanes = [[0.0f32; 16]; N];
            for (o, &v) in lanes.iter_mut().zip(&acc) {
                _mm512_storeu_ps(o.as_mut_ptr(), v);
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

/// Deepest chunk of the inner dimension whose `b` block [`stream`] holds in registers.
pub(super) const STREAM_K: usize = 16;

/// The whole product for `a` read row-wise and whole column blocks (`n` a multiple
/// of [`NR`]), for short inner dimensions: for each block of 16 columns and each
/// chunk of at most [`STREAM_K`] inner rows, that `b` block stays in registers while
/// the output rows stream past it, one row at a time (its broadcasts at constant
/// offsets from one pointer, so no index register per row); a chunk after the first
/// continues from the partial sums stored in `c`, the last one applies the ReLU and
/// the mask. Each element sees the operations of [`tile`] in the same order.
///
/// # Panics
/// If `p` does not pass `Product::check` for `c` and `ldc`, `p.op_a` is not `Op::N`,
/// `p.k` is 0 or `p.n` is not a multiple of [`NR`].
#[inline(always)]
pub(super) fn stream(cpu: Avx512, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    p.check(c, ldc);
    assert!(
        p.op_a == Op::N && p.k >= 1 && p.n.is_multiple_of(NR),
        "zmm: not a stream shape"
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
                    5 => stream_chunk::<5>(cpu, p, c, ldc, j0, q0),
                    6 => stream_chunk::<6>(cpu, p, c, ldc, j0, q0),
                    7 => stream_chunk::<7>(cpu, p, c, ldc, j0, q0),
                    8 => stream_chunk::<8>(cpu, p, c, ldc, j0, q0),
                    9 => stream_chunk::<9>(cpu, p, c, ldc, j0, q0),
                    10 => stream_chunk::<10>(cpu, p, c, ldc, j0, q0),
                    11 => stream_chunk::<11>(cpu, p, c, ldc, j0, q0),
                    12 => stream_chunk::<12>(cpu, p, c, ldc, j0, q0),
                    13 => stream_chunk::<13>(cpu, p, c, ldc, j0, q0),
                    14 => stream_chunk::<14>(cpu, p, c, ldc, j0, q0),
                    15 => stream_chunk::<15>(cpu, p, c, ldc, j0, q0),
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
    _cpu: Avx512,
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
    // SAFETY: the CPU has AVX-512F and FMA (the token). With `Product::check`: `a` is
    // read at `(i, q)` with `i < m`, `q < k`; `b` at rows `< k`, columns `j0 .. j0 + 16
    // <= n <= ldb`; `bias` at columns below `padded(n)`; `c`, `init` and `mask` at
    // `(i, j)`, `i < m`, `j < n`. `c` is read (partial sums) and written through one raw
    // pointer.
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut w = [zero; K];
        for (q, w) in w.iter_mut().enumerate() {
            *w = _mm512_loadu_ps(p.b.as_ptr().add((q0 + q) * ldb + j0));
        }
        let out = c.as_mut_ptr().add(j0);
        let bias = match p.bias {
            Some(bias) if first => _mm512_loadu_ps(bias.as_ptr().add(j0)),
            _ => zero,
        };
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
            let mut acc = match init {
                Some(init) => _mm512_loadu_ps(init.add(i * ldc)),
                None => bias,
            };
            for (q, &w) in w.iter().enumerate() {
                acc = _mm512_fmadd_ps(_mm512_set1_ps(*row.add(q)), w, acc);
            }
            if relu {
                acc = _mm512_max_ps(acc, zero);
            }
            if let Some(mask) = mask {
                let keep = _mm512_loadu_ps(mask.add(i * ldc));
                acc = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(keep, zero), acc);
            }
            _mm512_storeu_ps(out.add(i * ldc), acc);
        }
    }
}

/// The whole tile at rows `i0 .. i0 + MR`, columns `j0 .. j0 + NB * NR` (all below
/// `p.n`), and with `S = 1` the column sums of `b` into row `p.m`.
///
/// Fast only inlined into code compiled for AVX-512 (the AVX-512 variant of
/// `product_kernel`, which holds the token).
///
/// # Panics
/// If an access would leave its operand (`p` must have passed `Product::check` for `c`
/// and `ldc`, and the tile must be whole).
#[inline(always)]
pub(super) fn tile<const MR: usize, const NB: usize, const S: usize>(
    _cpu: Avx512,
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
    // (run by `product_on` before any kernel) for a whole tile: `i0 + MR <= m` and
    // `j0 + NB * NR <= n`, so also `i0 + MR <= lda` when `a` is transposed. They are
    // checked here all the same (a few comparisons per tile, no overflow), so that no
    // caller can make the loads and stores below leave their slices.
    assert!(
        MR <= p.m && i0 <= p.m - MR && width <= p.n && j0 <= p.n - width,
        "zmm: not a whole tile"
    );
    let c_end = extent(i0 + MR - 1, ldc, j0 + width);
    assert!(c_end <= c.len(), "zmm: c out of bounds");
    assert!(
        S == 0 || extent(p.m, ldc, j0 + width) <= c.len(),
        "zmm: sums out of bounds"
    );
    assert!(
        p.mask.is_none_or(|mask| c_end <= mask.len()),
        "zmm: mask out of bounds"
    );
    assert!(
        p.bias.is_none_or(|bias| j0 + width <= bias.len())
            && p.init.is_none_or(|init| c_end <= init.len()),
        "zmm: bias or init out of bounds"
    );
    assert!(
        k == 0 || extent(k - 1, ldb, j0 + width) <= p.b.len(),
        "zmm: b out of bounds"
    );
    assert!(
        k == 0
            || match p.op_a {
                Op::N => extent(i0 + MR - 1, lda, k) <= p.a.len(),
                Op::T => extent(k - 1, lda, i0 + MR) <= p.a.len(),
            },
        "zmm: a out of bounds"
    );
    // SAFETY (all loads and stores): inside the bounds asserted above; the intrinsics
    // need AVX-512F and FMA, which the CPU has (the token).
    unsafe {
        let zero = _mm512_setzero_ps();
        let mut init = [zero; NB];
        if let Some(bias) = p.bias {
            for (t, v) in init.iter_mut().enumerate() {
                *v = _mm512_loadu_ps(bias.as_ptr().add(j0 + t * NR));
            }
        }
        let mut acc: [[__m512; NB]; MR] = [init; MR];
        if let Some(init) = p.init {
            for (r, acc) in acc.iter_mut().enumerate() {
                let row = init.as_ptr().add((i0 + r) * ldc + j0);
                for (t, v) in acc.iter_mut().enumerate() {
                    *v = _mm512_loadu_ps(row.add(t * NR));
                }
            }
        }
        let mut sums: [[__m512; NB]; S] = [[zero; NB]; S];
        let b = p.b.as_ptr().add(j0);
        let mut bq = [zero; NB];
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
                    for (t, v) in bq.iter_mut().enumerate() {
                        *v = _mm512_loadu_ps(b.add(q * ldb + t * NR));
                    }
                    let a_q = a.add(q);
                    for (acc, &o) in acc.iter_mut().zip(&offsets) {
                        let x = _mm512_set1_ps(*a_q.add(o));
                        for (acc, &y) in acc.iter_mut().zip(&bq) {
                            *acc = _mm512_fmadd_ps(x, y, *acc);
                        }
                    }
                }
            }
            Op::T => {
                let a = p.a.as_ptr().add(i0);
                for q in 0..k {
                    for (t, v) in bq.iter_mut().enumerate() {
                        *v = _mm512_loadu_ps(b.add(q * ldb + t * NR));
                    }
                    for (r, acc) in acc.iter_mut().enumerate() {
                        let x = _mm512_set1_ps(*a.add(q * lda + r));
                        for (acc, &y) in acc.iter_mut().zip(&bq) {
                            *acc = _mm512_fmadd_ps(x, y, *acc);
                        }
                    }
                    for sums in sums.iter_mut() {
                        for (s, &y) in sums.iter_mut().zip(&bq) {
                            *s = _mm512_add_ps(*s, y);
                        }
                    }
                }
            }
        }
        for sums in &sums {
            let dst = c.as_mut_ptr().add(p.m * ldc + j0);
            for (t, &v) in sums.iter().enumerate() {
                _mm512_storeu_ps(dst.add(t * NR), v);
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let at = (i0 + r) * ldc + j0;
            let dst = c.as_mut_ptr().add(at);
            for (t, &v) in acc.iter().enumerate() {
                // `max(v, 0)` returns its second operand (0) for NaN and for -0, as
                // `relu` does.
                let mut v = if p.relu { _mm512_max_ps(v, zero) } else { v };
                if let Some(mask) = p.mask {
                    let m = _mm512_loadu_ps(mask.as_ptr().add(at + t * NR));
                    v = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(m, zero), v);
                }
                _mm512_storeu_ps(dst.add(t * NR), v);
            }
        }
    }
}
