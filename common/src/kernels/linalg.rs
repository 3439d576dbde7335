//! Small dense single-precision products on row-major slices, for the learner's networks
//! (a batch of a few hundred rows through layers a few dozen wide), where packing and
//! dispatch of a general GEMM ([`gemm`](crate::kernels::gemm::gemm)) cost more than the
//! arithmetic; and the learner's row helpers.
//!
//! [`product`] is **bit-identical on every machine**: each output element is its initial
//! value (zero, a bias or an `init` matrix) followed by `acc = fma(a[i][q], b[q][j],
//! acc)` for `q = 0, 1, .., k - 1`, each a correctly rounded fused multiply-add. The
//! kernel and the SIMD level chosen at run time
//! ([`Isa`](crate::kernels::dispatch::Isa)) only change how many elements are computed
//! side by side, never the operations of one element; CPUs without FMA instructions
//! compute the same fused operation in software (correct, much slower).
//!
//! - `product.rs`: [`Product`], its bounds check, [`product`] and the choice of kernel
//!   for each SIMD level;
//! - `tiling.rs`: the output cut into register tiles;
//! - `tile.rs`: one tile in portable code, compiled for every level by `multiversion!`;
//! - `zmm.rs`: the AVX-512 intrinsics kernels (whole tiles; outputs of at most 8 columns,
//!   with lanes over rows; whole 16-column blocks, streaming the rows past a block of `b`
//!   held in registers), reached only with a successful run-time detection;
//! - `ymm.rs`: the same three kernels with AVX2 intrinsics (8 lanes, 16 registers);
//! - `column_sums.rs`, `copy.rs`: [`column_sums`], [`copy_rows`] and [`copy_rows_exact`].

mod column_sums;
mod copy;
mod product;
mod tile;
mod tiling;
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod ymm;
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod zmm;

pub use column_sums::column_sums;
pub use copy::{copy_rows, copy_rows_exact};
pub use product::{Product, product, product_on};

/// Column tile width of [`product`], and the unit to which padded operands are rounded.
pub const NR: usize = 16;

/// `n` rounded up to a multiple of [`NR`].
pub fn padded(n: usize) -> usize {
    n.div_ceil(NR) * NR
}

/// ReLU; maps NaN to 0 like the policy's forward pass.
#[inline(always)]
fn relu(z: f32) -> f32 {
    if z > 0.0 { z } else { 0.0 }
}

/// The first `NR` values of `v`.
#[inline(always)]
fn lanes(v: &[f32]) -> [f32; NR] {
    v[..NR].try_into().unwrap()
}

#[cfg(test)]
mod tests;
