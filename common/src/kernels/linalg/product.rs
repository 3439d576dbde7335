//! [`Product`], the description of one small product, its bounds check, and the entry
//! points [`product`] and [`product_on`], which pick the kernel for the SIMD level.

use super::tile::Intrinsics;
use super::tiling::rows_of_tiles;
use super::{NR, padded};
#[cfg(target_arch = "x86_64")]
use super::{ymm, zmm};
#[cfg(target_arch = "x86_64")]
use crate::kernels::dispatch::Avx2;
use crate::kernels::dispatch::{Isa, multiversion};
use crate::kernels::gemm::Op;

/// One small product `c (m x n) = init + op(a) * b` for [`product`], optionally through
/// a ReLU and/or a ReLU-gradient mask, optionally with the column sums of `b`.
///
/// Tiles of output are stored whole when they fit (`n` a multiple of [`NR`] and all their
/// rows present), through a slower path otherwise: padded outputs are fastest.
///
/// - `a` is read as `m x k`: with `Op::N`, element `(i, p)` is `a[i * lda + p]`; with
///   `Op::T`, it is `a[p * lda + i]` (the row-major storage of its `k x m` transpose,
///   which must then hold `k` full rows of `lda` values; columns past `m` may be read
///   and hold anything).
/// - `b` is `k x n`, stored as `k` full rows of `ldb` values, **padded**: `ldb >=
///   padded(n)`, and the columns past `n` may hold anything (they only reach output
///   columns that are not stored).
/// - `bias`, when given, is the initial value of every row (at least `padded(n)` values,
///   the same caveat); otherwise the initial value is zero.
#[derive(Debug, Clone, Copy)]
pub struct Product<'a> {
    /// Rows of the output.
    pub m: usize,
    /// The inner dimension.
    pub k: usize,
    /// Columns of the output.
    pub n: usize,
    /// The left operand.
    pub a: &'a [f32],
    /// Row stride of `a` as stored.
    pub lda: usize,
    /// Whether `a` is stored transposed.
    pub op_a: Op,
    /// The right operand, `k x padded(n)` readable.
    pub b: &'a [f32],
    /// Row stride of `b`.
    pub ldb: usize,
    /// Initial value of each output row, or zero.
    pub bias: Option<&'a [f32]>,
    /// Initial value of each output element, laid out like the output (row stride
    /// `ldc`, `m x n` read), instead of `bias`: `init + op(a) * b` continues a product
    /// over more rows of `b` exactly as if they had been one (the same operations in the
    /// same order).
    pub init: Option<&'a [f32]>,
    /// Whether outputs go through `max(0, z)` (NaN maps to 0).
    pub relu: bool,
    /// When given (laid out like the output: row stride `ldc`), an output is kept where
    /// the mask is `> 0` and set to zero elsewhere (the backward pass through a ReLU whose
    /// outputs are the mask).
    pub mask: Option<&'a [f32]>,
    /// Whether to also write the column sums of `b`, `sum over q of b[q][j]` (`q`
    /// increasing, from zero), as an extra output row `m` (then `c` holds `m + 1` rows):
    /// the bias gradient next to a weight gradient `x^T d`, at little extra cost. Only
    /// with `op_a == Op::T`.
    pub sums: bool,
}

impl Product<'_> {
    /// Panics unless every access of the kernels stays inside the operands.
    pub(super) fn check(&self, c: &[f32], ldc: usize) {
        let (m, k, n) = (self.m, self.k, self.n);
        if m == 0 || n == 0 {
            return;
        }
        let np = padded(n);
        assert!(ldc >= n, "product: ldc < n");
        assert!(
            !self.sums || self.op_a == Op::T,
            "product: sums need a transposed a"
        );
        let rows = if self.sums { m + 1 } else { m };
        assert!(c.len() >= extent(rows - 1, ldc, n), "product: c too short");
        if let Some(bias) = self.bias {
            assert!(bias.len() >= np, "product: bias shorter than padded(n)");
        }
        if let Some(init) = self.init {
            assert!(self.bias.is_none(), "product: both bias and init");
            assert!(
                init.len() >= extent(m - 1, ldc, n),
                "product: init too short"
            );
        }
        if let Some(mask) = self.mask {
            assert!(
                mask.len() >= extent(m - 1, ldc, n),
                "product: mask too short"
            );
        }
        if k == 0 {
            return;
        }
        match self.op_a {
            Op::N => {
                assert!(self.lda >= k, "product: lda < k");
                assert!(
                    self.a.len() >= extent(m - 1, self.lda, k),
                    "product: a too short"
                );
            }
            Op::T => {
                assert!(self.lda >= m, "product: lda < m");
                assert!(
                    self.a.len() >= extent(k, self.lda, 0),
                    "product: a too short"
                );
            }
        }
        assert!(self.ldb >= np, "product: ldb < padded(n)");
        assert!(
            self.b.len() >= extent(k, self.ldb, 0),
            "product: b too short"
        );
    }
}

/// `rows * ld + cols`: the values that `rows` rows of stride `ld`, then `cols` more,
/// take up.
///
/// # Panics
/// If that overflows `usize` (no slice is so long).
#[inline(always)]
pub(super) fn extent(rows: usize, ld: usize, cols: usize) -> usize {
    rows.checked_mul(ld)
        .and_then(|v| v.checked_add(cols))
        .expect("product: extent overflows usize")
}

/// Computes `p` into `c` (row stride `ldc`; only the `m x n` output is written), on the
/// widest SIMD level of the CPU. See [`Product`] and the [module documentation](super)
/// for the (machine-independent) order of operations.
///
/// # Panics
/// If an operand is too short for its shape and strides.
pub fn product(p: &Product<'_>, c: &mut [f32], ldc: usize) {
    product_on(Isa::detect(), p, c, ldc);
}

/// [`product`] on at most the SIMD level `isa` (for tests and benchmarks: every level
/// gives the same bits).
///
/// # Panics
/// As [`product`].
pub fn product_on(isa: Isa, p: &Product<'_>, c: &mut [f32], ldc: usize) {
    p.check(c, ldc);
    if p.m == 0 || p.n == 0 {
        return;
    }
    product_kernel(isa, p, c, ldc);
}

multiversion! {
    // Register tiles of `MR` rows x `NB` column blocks of `NR`, at most `BUDGET` blocks
    // in all: 16 zmm accumulators on AVX-512 (8 x 2 blocks; of 32 registers), 12 ymm on
    // AVX2 (6 x 1 or 3 x 2 blocks of two registers; of 16), 8 ymm on AVX (4 x 1) and 8
    // xmm on SSE2 (2 x 1; of 16), leaving room for the `b` row and the broadcasts; short
    // products (few rows) trade rows for column blocks. Narrow outputs and whole column
    // blocks with `a` row-wise go to the intrinsics kernels of their own shape.
    fn product_kernel(p: &Product<'_>, c: &mut [f32], ldc: usize) {
        // One column block: 16 rows per tile (16 accumulators), half the tiles.
        avx512(cpu) => if p.op_a == Op::N && p.n <= zmm::NARROW {
            zmm::narrow(cpu, p, c, ldc)
        } else if p.op_a == Op::N && p.k >= 1 && p.n.is_multiple_of(NR) {
            zmm::stream(cpu, p, c, ldc)
        } else if p.n <= NR {
            rows_of_tiles::<16, 16>(Some(Intrinsics::Zmm(cpu)), p, c, ldc)
        } else {
            rows_of_tiles::<8, 16>(Some(Intrinsics::Zmm(cpu)), p, c, ldc)
        },
        avx2 => avx2_kernel(p, c, ldc),
        avx => rows_of_tiles::<4, 4>(None, p, c, ldc),
        base => rows_of_tiles::<2, 2>(None, p, c, ldc),
    }
}

/// The AVX2 variant of `product_kernel` (inlined into it): the AVX2 intrinsics kernels,
/// reached with the token of a detection (cached by the standard library, so a load
/// and a branch).
#[inline(always)]
fn avx2_kernel(p: &Product<'_>, c: &mut [f32], ldc: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(cpu) = Avx2::detect() {
        if p.op_a == Op::N && p.n <= ymm::NARROW {
            ymm::narrow(cpu, p, c, ldc)
        } else if p.op_a == Op::N && p.k >= 1 && p.n.is_multiple_of(NR) {
            ymm::stream(cpu, p, c, ldc)
        } else if p.n <= NR {
            rows_of_tiles::<6, 6>(Some(Intrinsics::Ymm(cpu)), p, c, ldc)
        } else {
            rows_of_tiles::<3, 6>(Some(Intrinsics::Ymm(cpu)), p, c, ldc)
        }
        return;
    }
    rows_of_tiles::<4, 4>(None, p, c, ldc)
}
