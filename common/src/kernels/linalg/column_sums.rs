//! [`column_sums`]: the bias gradients of the learner's layers, in a fixed order.

use super::{NR, lanes, padded};
use crate::kernels::dispatch::{Isa, multiversion};

/// `out[j] = sum over rows i of d[i * ld + j]` for `j < out.len()`, rows `0..rows` in
/// increasing order (one separately rounded add per row, starting from zero).
///
/// # Panics
/// If `ld < padded(out.len())` or `d` holds fewer than `rows` padded rows.
pub fn column_sums(d: &[f32], ld: usize, rows: usize, out: &mut [f32]) {
    let n = out.len();
    assert!(ld >= padded(n), "column_sums: ld < padded(n)");
    if rows > 0 {
        assert!(
            d.len() >= (rows - 1) * ld + padded(n),
            "column_sums: d too short"
        );
    }
    column_sums_kernel(Isa::detect(), d, ld, rows, out);
}

multiversion! {
    pub(super) fn column_sums_kernel(d: &[f32], ld: usize, rows: usize, out: &mut [f32]) {
        all => column_sums_generic(d, ld, rows, out)
    }
}

/// Four column tiles at a time, so that four independent add chains are in flight.
#[inline(always)]
fn column_sums_generic(d: &[f32], ld: usize, rows: usize, out: &mut [f32]) {
    const GROUP: usize = 4;
    let n = out.len();
    let mut j0 = 0;
    while j0 < n {
        let tiles = padded(n - j0).min(GROUP * NR) / NR;
        let mut acc = [[0.0f32; NR]; GROUP];
        for row in d.chunks(ld).take(rows) {
            // Constant bounds (with a test inside) keep `acc` in registers.
            for (t, acc) in acc.iter_mut().enumerate() {
                if t < tiles {
                    let v = lanes(&row[j0 + t * NR..]);
                    for (a, &v) in acc.iter_mut().zip(&v) {
                        *a += v;
                    }
                }
            }
        }
        for (t, acc) in acc.iter().enumerate() {
            for (j, &s) in acc.iter().enumerate() {
                if let Some(dst) = out.get_mut(j0 + t * NR + j) {
                    *dst = s;
                }
            }
        }
        j0 += GROUP * NR;
    }
}
