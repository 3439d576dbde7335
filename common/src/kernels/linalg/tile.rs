//! One register tile of a small product in portable code (fixed-size arrays that LLVM
//! vectorises at every SIMD level): its initial value, the inner loop over `a` read
//! row-wise or column-wise, and the stores with the fused ReLU and mask. Whole tiles go
//! to the AVX-512 or AVX2 intrinsics kernel instead when the caller holds the detection
//! token ([`Intrinsics`]).

use super::{NR, Product, lanes, relu};
#[cfg(target_arch = "x86_64")]
use super::{ymm, zmm};
use crate::kernels::dispatch::{Avx2, Avx512};
use crate::kernels::gemm::Op;

/// The intrinsics kernel that whole tiles go to, with the detection token it needs.
#[derive(Debug, Clone, Copy)]
#[allow(dead_code)] // Off x86-64 no token can be made.
pub(super) enum Intrinsics {
    /// `zmm::tile` (AVX-512F and FMA).
    Zmm(Avx512),
    /// `ymm::tile` (AVX2 and FMA).
    Ymm(Avx2),
}

/// `0, 1, .., 15`, read through [`std::hint::black_box`] by [`k_loop_cols`].
const LANE_INDEX: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];

/// An accumulator tile: `MR` rows of `NB` blocks of `NR` columns.
type Tile<const MR: usize, const NB: usize> = [[[f32; NR]; NB]; MR];

/// The tile at rows `i0 .. i0 + rows` (`rows <= MR`; the tile computes `MR`) and columns
/// `j0 .. j0 + NB * NR` (those below `n` are stored); with `S = 1`, also the column sums
/// of `b` over these columns, into row `m`.
#[inline(always)]
pub(super) fn tile<const MR: usize, const NB: usize, const S: usize>(
    whole: Option<Intrinsics>,
    p: &Product<'_>,
    i0: usize,
    rows: usize,
    j0: usize,
    c: &mut [f32],
    ldc: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if let Some(kernel) = whole
        && rows == MR
        && j0 + NB * NR <= p.n
    {
        match kernel {
            Intrinsics::Zmm(cpu) => zmm::tile::<MR, NB, S>(cpu, p, i0, j0, c, ldc),
            Intrinsics::Ymm(cpu) => ymm::tile::<MR, NB, S>(cpu, p, i0, j0, c, ldc),
        }
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = whole;
    let mut acc: Tile<MR, NB> = match (p.bias, p.init) {
        (Some(bias), _) => [blocks::<NB>(&bias[j0..j0 + NB * NR]); MR],
        (None, Some(init)) => init_part(init, i0, rows, j0, p.n, ldc),
        (None, None) => [[[0.0; NR]; NB]; MR],
    };
    let mut sums: Tile<S, NB> = [[[0.0; NR]; NB]; S];
    if p.k > 0 {
        (acc, sums) = match p.op_a {
            Op::N => (k_loop_rows(p, i0, j0, acc), sums),
            Op::T => k_loop_cols(p, i0, j0, std::hint::black_box(&LANE_INDEX), acc, sums),
        };
    }
    let cols = (NB * NR).min(p.n - j0);
    for sums in &sums {
        let start = p.m * ldc + j0;
        if cols == NB * NR {
            for (t, sums) in sums.iter().enumerate() {
                let at = start + t * NR;
                let dst: &mut [f32; NR] = (&mut c[at..at + NR]).try_into().unwrap();
                *dst = *sums;
            }
        } else {
            store_sums_part(*sums, &mut c[start..start + cols]);
        }
    }
    let at = (i0 * ldc + j0, ldc);
    if rows == MR && cols == NB * NR {
        // Full tile. Block-wise stores (with the activation fused in), so that LLVM
        // vectorises along rows and keeps `acc` in registers.
        for (r, acc) in acc.iter().enumerate() {
            let start = at.0 + r * ldc;
            let dst = &mut c[start..start + NB * NR];
            match p.mask {
                None => {
                    for (t, acc) in acc.iter().enumerate() {
                        let dst: &mut [f32; NR] =
                            (&mut dst[t * NR..t * NR + NR]).try_into().unwrap();
                        for (d, &v) in dst.iter_mut().zip(acc) {
                            *d = if p.relu { relu(v) } else { v };
                        }
                    }
                }
                Some(mask) => {
                    let mask = &mask[start..start + NB * NR];
                    for (t, acc) in acc.iter().enumerate() {
                        let dst: &mut [f32; NR] =
                            (&mut dst[t * NR..t * NR + NR]).try_into().unwrap();
                        let mask = lanes(&mask[t * NR..]);
                        for ((d, &v), &x) in dst.iter_mut().zip(acc).zip(&mask) {
                            let v = if p.relu { relu(v) } else { v };
                            *d = if x > 0.0 { v } else { 0.0 };
                        }
                    }
                }
            }
        }
    } else {
        store_part(acc, rows, cols, p, c, at);
    }
}

/// The initial tile from an `init` matrix: rows `i0 .. i0 + rows`, columns `j0 ..` below
/// `n` (zero elsewhere). Out of line and by value, as [`store_part`].
#[inline(never)]
fn init_part<const MR: usize, const NB: usize>(
    init: &[f32],
    i0: usize,
    rows: usize,
    j0: usize,
    n: usize,
    ldc: usize,
) -> Tile<MR, NB> {
    let mut acc = [[[0.0; NR]; NB]; MR];
    let cols = (NB * NR).min(n - j0);
    for (r, acc) in acc.iter_mut().enumerate().take(rows) {
        let start = (i0 + r) * ldc + j0;
        for (a, &v) in acc.iter_mut().flatten().zip(&init[start..start + cols]) {
            *a = v;
        }
    }
    acc
}

/// The first `rows x cols` values of a tile at `c[at.0..]` (row stride `at.1`). Out of
/// line and by value, so that its dynamic loops do not push the caller's accumulators
/// into memory.
#[inline(never)]
fn store_part<const MR: usize, const NB: usize>(
    acc: Tile<MR, NB>,
    rows: usize,
    cols: usize,
    p: &Product<'_>,
    c: &mut [f32],
    at: (usize, usize),
) {
    for (r, acc) in acc.iter().enumerate().take(rows) {
        let start = at.0 + r * at.1;
        for (j, (d, &v)) in c[start..start + cols]
            .iter_mut()
            .zip(acc.iter().flatten())
            .enumerate()
        {
            let v = if p.relu { relu(v) } else { v };
            *d = match p.mask {
                Some(mask) if mask[start + j] > 0.0 => v,
                Some(_) => 0.0,
                None => v,
            };
        }
    }
}

/// The first `dst.len()` column sums of a tile (out of line and by value, as
/// [`store_part`]).
#[inline(never)]
fn store_sums_part<const NB: usize>(sums: [[f32; NR]; NB], dst: &mut [f32]) {
    for (d, &v) in dst.iter_mut().zip(sums.iter().flatten()) {
        *d = v;
    }
}

/// `acc[r][.][j] += a(i0 + r, q) * b[q][j0 + j]` for `q = 0..k`, `a` read row-wise: `a(i,
/// q) = a[i * lda + q]`.
///
/// The tile goes in and out by value: behind a `&mut`, LLVM keeps it in memory and
/// stores it on every step.
#[inline(always)]
fn k_loop_rows<const MR: usize, const NB: usize>(
    p: &Product<'_>,
    i0: usize,
    j0: usize,
    mut acc: Tile<MR, NB>,
) -> Tile<MR, NB> {
    let (k, lda, ldb) = (p.k, p.lda, p.ldb);
    // Step `q` reads `a_col[r * lda]`, `a_col` the `span` values from `(i0, q)` on; the
    // offsets, reduced modulo `span` (which leaves them unchanged), are provably inside
    // it, so the loop has no bounds checks.
    let span = (MR - 1) * lda + 1;
    let mut offsets = [0usize; MR];
    for (r, o) in offsets.iter_mut().enumerate() {
        *o = (r * lda) % span;
    }
    let a = &p.a[i0 * lda..];
    for q in 0..k {
        let a_col = &a[q..q + span];
        let b_row = &p.b[q * ldb + j0..q * ldb + j0 + NB * NR];
        let bp = blocks::<NB>(b_row);
        for (acc, &o) in acc.iter_mut().zip(&offsets) {
            let x = a_col[o];
            for (acc, bp) in acc.iter_mut().zip(&bp) {
                for (c, &y) in acc.iter_mut().zip(bp) {
                    *c = x.mul_add(y, *c);
                }
            }
        }
    }
    acc
}

/// `acc[r][.][j] += a(i0 + r, q) * b[q][j0 + j]` for `q = 0..k`, `a` read column-wise:
/// `a(i, q) = a[q * lda + i]`, so the `MR` values of one step are adjacent in memory.
///
/// They are read through the opaque `lane_index` (the identity): seeing adjacent loads,
/// LLVM's SLP vectoriser would otherwise vectorise across the tile's rows (narrow
/// vectors, broadcasts of `b`, spilled accumulators) instead of along `b`'s row.
#[inline(always)]
fn k_loop_cols<const MR: usize, const NB: usize, const S: usize>(
    p: &Product<'_>,
    i0: usize,
    j0: usize,
    lane_index: &[usize; 16],
    mut acc: Tile<MR, NB>,
    mut sums: Tile<S, NB>,
) -> (Tile<MR, NB>, Tile<S, NB>) {
    // Plain loops rather than `std::array::from_fn` here and below: an out-of-line
    // `from_fn` would hide the bounds that make the loop free of checks.
    let mut lane = [0usize; MR];
    for (r, l) in lane.iter_mut().enumerate() {
        *l = lane_index[r % 16] % MR;
    }
    let a_rows = p.a.chunks_exact(p.lda);
    for (a_row, b_row) in a_rows.zip(p.b.chunks_exact(p.ldb)).take(p.k) {
        let ap: &[f32; MR] = a_row[i0..i0 + MR].try_into().unwrap();
        let b_row = &b_row[j0..j0 + NB * NR];
        let bp = blocks::<NB>(b_row);
        for (acc, &l) in acc.iter_mut().zip(&lane) {
            let x = ap[l];
            for (acc, bp) in acc.iter_mut().zip(&bp) {
                for (c, &y) in acc.iter_mut().zip(bp) {
                    *c = x.mul_add(y, *c);
                }
            }
        }
        add_rows(&mut sums, &bp);
    }
    (acc, sums)
}

/// The `NB` blocks of [`NR`] values of `row` (`NB * NR` long).
#[inline(always)]
fn blocks<const NB: usize>(row: &[f32]) -> [[f32; NR]; NB] {
    let mut bp = [[0.0; NR]; NB];
    for (b, chunk) in bp.iter_mut().zip(row.chunks_exact(NR)) {
        *b = lanes(chunk);
    }
    bp
}

/// `sums[s][t][j] += bp[t][j]` (for the `S <= 1` rows of column sums).
#[inline(always)]
fn add_rows<const S: usize, const NB: usize>(sums: &mut Tile<S, NB>, bp: &[[f32; NR]; NB]) {
    for sums in sums.iter_mut() {
        for (acc, bp) in sums.iter_mut().zip(bp) {
            for (c, &y) in acc.iter_mut().zip(bp) {
                *c += y;
            }
        }
    }
}
