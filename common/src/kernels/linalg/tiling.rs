//! How a small product's output is cut into register tiles: rows of tiles of `MR`
//! rows (then of 8, 4, 2 or 1 for the rest), each row of tiles in groups of up to 4
//! column blocks of [`NR`].

use super::tile::{Intrinsics, tile};
use super::{NR, Product, padded};
use crate::kernels::gemm::Op;

/// All output rows in tiles of `MR` rows, then the leftover rows in tiles of 4, 2, 1;
/// `BUDGET` is the number of `NR`-wide accumulator rows a tile may hold; with an
/// [`Intrinsics`] kernel, whole tiles run on it.
#[inline(always)]
pub(super) fn rows_of_tiles<const MR: usize, const BUDGET: usize>(
    whole: Option<Intrinsics>,
    p: &Product<'_>,
    c: &mut [f32],
    ldc: usize,
) {
    let m = p.m;
    let mut i0 = 0;
    while i0 + MR <= m {
        tile_row_sums::<MR, BUDGET>(whole, p, i0, MR, c, ldc);
        i0 += MR;
    }
    if i0 == m {
        return;
    }
    // A transposed `a` padded to at least `i0 + MR` columns: one full tile whose extra
    // rows read padding and are not stored (unless most of it would be padding).
    if p.op_a == Op::T && i0 + MR <= p.lda && (MR <= 8 || 2 * (m - i0) > MR) {
        tile_row_sums::<MR, BUDGET>(whole, p, i0, m - i0, c, ldc);
        return;
    }
    if MR > 8 {
        while i0 + 8 <= m {
            tile_row_sums::<8, BUDGET>(whole, p, i0, 8, c, ldc);
            i0 += 8;
        }
        if i0 == m {
            return;
        }
        if p.op_a == Op::T && i0 + 8 <= p.lda {
            tile_row_sums::<8, BUDGET>(whole, p, i0, m - i0, c, ldc);
            return;
        }
    }
    if MR > 4 {
        while i0 + 4 <= m {
            tile_row_sums::<4, BUDGET>(whole, p, i0, 4, c, ldc);
            i0 += 4;
        }
    }
    if MR > 2 {
        while i0 + 2 <= m {
            tile_row_sums::<2, BUDGET>(whole, p, i0, 2, c, ldc);
            i0 += 2;
        }
    }
    while i0 < m {
        tile_row_sums::<1, BUDGET>(whole, p, i0, 1, c, ldc);
        i0 += 1;
    }
}

/// [`tile_row`], with the column sums (`S = 1`) if asked for and this is the first row
/// of tiles.
#[inline(always)]
fn tile_row_sums<const MR: usize, const BUDGET: usize>(
    whole: Option<Intrinsics>,
    p: &Product<'_>,
    i0: usize,
    rows: usize,
    c: &mut [f32],
    ldc: usize,
) {
    if p.sums && i0 == 0 {
        tile_row::<MR, BUDGET, 1>(whole, p, i0, rows, c, ldc);
    } else {
        tile_row::<MR, BUDGET, 0>(whole, p, i0, rows, c, ldc);
    }
}

/// Output rows `i0 .. i0 + rows` (`rows <= MR`), all columns: groups of `NB = BUDGET /
/// MR` (at most 4) column blocks, then single blocks; with `S = 1`, also the column sums
/// of `b` into row `m`.
#[inline(always)]
fn tile_row<const MR: usize, const BUDGET: usize, const S: usize>(
    whole: Option<Intrinsics>,
    p: &Product<'_>,
    i0: usize,
    rows: usize,
    c: &mut [f32],
    ldc: usize,
) {
    let blocks = padded(p.n) / NR;
    let mut j = 0;
    if BUDGET / MR >= 4 {
        while j + 4 <= blocks {
            tile::<MR, 4, S>(whole, p, i0, rows, j * NR, c, ldc);
            j += 4;
        }
    }
    if BUDGET / MR >= 2 {
        while j + 2 <= blocks {
            tile::<MR, 2, S>(whole, p, i0, rows, j * NR, c, ldc);
            j += 2;
        }
    }
    while j < blocks {
        tile::<MR, 1, S>(whole, p, i0, rows, j * NR, c, ldc);
        j += 1;
    }
}
