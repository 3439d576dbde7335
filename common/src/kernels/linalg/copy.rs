//! Row copies of the learner: [`copy_rows`] by whole blocks of [`NR`] values (junk past
//! each row) and [`copy_rows_exact`] (nothing else written), without a `memcpy` call per
//! narrow row.

use super::{NR, lanes, padded};
use crate::kernels::dispatch::{Isa, multiversion};

/// `rows` rows of `n` values from `src` (row stride `src_ld`) to `dst` (row stride
/// `dst_ld`), for narrow rows (no `memcpy` call per row): whole blocks of [`NR`] values
/// are moved, so up to `padded(n) - n` values past each destination row receive junk.
/// Rows are copied in increasing order, so that the junk lands where a later row is then
/// written, or in the padding columns of a padded destination (which [`product`](super::product) never
/// lets reach a stored result: every lane is computed independently of the others); the
/// last rows, whose blocks would overrun a slice, are copied value by value.
///
/// # Panics
/// If a slice is too short for `rows` rows.
pub fn copy_rows(
    src: &[f32],
    src_ld: usize,
    dst: &mut [f32],
    dst_ld: usize,
    n: usize,
    rows: usize,
) {
    if !copy_fits("copy_rows", (src, src_ld), (dst, dst_ld), n, rows) {
        return;
    }
    copy_rows_kernel(Isa::detect(), src, src_ld, dst, dst_ld, n, rows);
}

/// Whether a row copy has anything to do; panics, naming `what`, unless `rows` rows of
/// `n` values fit both strided slices.
fn copy_fits(
    what: &str,
    (src, src_ld): (&[f32], usize),
    (dst, dst_ld): (&[f32], usize),
    n: usize,
    rows: usize,
) -> bool {
    if rows == 0 || n == 0 {
        return false;
    }
    assert!(src_ld >= n && dst_ld >= n, "{what}: stride below n");
    assert!(
        src.len() >= (rows - 1) * src_ld + n,
        "{what}: src too short"
    );
    assert!(
        dst.len() >= (rows - 1) * dst_ld + n,
        "{what}: dst too short"
    );
    true
}

multiversion! {
    pub(super) fn copy_rows_kernel(src: &[f32], src_ld: usize, dst: &mut [f32], dst_ld: usize, n: usize, rows: usize) {
        all => if !copy_narrow(src, src_ld, dst, dst_ld, n, rows) {
            copy_blocks(src, src_ld, dst, dst_ld, n, rows)
        }
    }
}

/// `rows` rows of `n` values from `src` (row stride `src_ld`) to `dst` (row stride
/// `dst_ld`), writing nothing else: for interleaving narrow fields into wider rows. Rows
/// of 1, 2, 4 or 8 values are moved as fixed-size arrays (no `memcpy` call per row).
///
/// # Panics
/// If a slice is too short for `rows` rows.
pub fn copy_rows_exact(
    src: &[f32],
    src_ld: usize,
    dst: &mut [f32],
    dst_ld: usize,
    n: usize,
    rows: usize,
) {
    if !copy_fits("copy_rows_exact", (src, src_ld), (dst, dst_ld), n, rows) {
        return;
    }
    if !copy_narrow(src, src_ld, dst, dst_ld, n, rows) {
        for (d, s) in dst.chunks_mut(dst_ld).zip(src.chunks(src_ld)).take(rows) {
            d[..n].copy_from_slice(&s[..n]);
        }
    }
}

/// Rows of exactly 1, 2, 4 or 8 values copied as fixed-size arrays; `false` (nothing
/// copied) for other widths.
#[inline(always)]
fn copy_narrow(
    src: &[f32],
    src_ld: usize,
    dst: &mut [f32],
    dst_ld: usize,
    n: usize,
    rows: usize,
) -> bool {
    match n {
        1 => copy_fixed::<1>(src, src_ld, dst, dst_ld, rows),
        2 => copy_fixed::<2>(src, src_ld, dst, dst_ld, rows),
        4 => copy_fixed::<4>(src, src_ld, dst, dst_ld, rows),
        8 => copy_fixed::<8>(src, src_ld, dst, dst_ld, rows),
        _ => return false,
    }
    true
}

/// [`copy_rows`] of rows of exactly `N` values.
#[inline(always)]
fn copy_fixed<const N: usize>(
    src: &[f32],
    src_ld: usize,
    dst: &mut [f32],
    dst_ld: usize,
    rows: usize,
) {
    for (d, s) in dst.chunks_mut(dst_ld).zip(src.chunks(src_ld)).take(rows) {
        let s: [f32; N] = s[..N].try_into().unwrap();
        let d: &mut [f32; N] = (&mut d[..N]).try_into().unwrap();
        *d = s;
    }
}

/// [`copy_rows`] by blocks of [`NR`] values.
#[inline(always)]
fn copy_blocks(src: &[f32], src_ld: usize, dst: &mut [f32], dst_ld: usize, n: usize, rows: usize) {
    let np = padded(n);
    // Rows whose blocks stay inside both slices.
    let fits = |len: usize, ld: usize| if len < np { 0 } else { (len - np) / ld + 1 };
    let blocked = rows
        .min(fits(src.len(), src_ld))
        .min(fits(dst.len(), dst_ld));
    for r in 0..blocked {
        let s = &src[r * src_ld..r * src_ld + np];
        let d = &mut dst[r * dst_ld..r * dst_ld + np];
        for (d, s) in d.chunks_exact_mut(NR).zip(s.chunks_exact(NR)) {
            let d: &mut [f32; NR] = d.try_into().unwrap();
            *d = lanes(s);
        }
    }
    for r in blocked..rows {
        dst[r * dst_ld..r * dst_ld + n].copy_from_slice(&src[r * src_ld..r * src_ld + n]);
    }
}
