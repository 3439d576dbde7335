//! Dense single-precision matrix products on row-major slices.
//!
//! Two entry points:
//!
//! - [`gemm`](crate::kernels::gemm::gemm) (in [`crate::kernels::gemm`]), over `matrixmultiply::sgemm` (which picks AVX-512/AVX2 FMA or SSE kernels
//!   at run time), for large general products (the CVT distance filter). Each output
//!   element is accumulated in the same order for a given CPU whatever the number of
//!   threads, so results are reproducible on one machine; machines with different SIMD
//!   features (FMA or not) may differ in the last bits.
//! - [`product`], hand-written register-blocked kernels for the small products of the
//!   learner's networks (a batch of a few hundred rows through layers a few dozen wide),
//!   where packing, allocation and dispatch of a general GEMM cost more than the
//!   arithmetic. They are **bit-identical on every machine**: each output element is its
//!   initial value (zero or a bias) followed by `acc = fma(a[i][q], b[q][j], acc)` for
//!   `q = 0, 1, .., k - 1`, each a correctly rounded fused multiply-add. The tile shape
//!   and the SIMD level chosen at run time ([`Isa`]) only change how many elements are
//!   computed side by side, never the operations of one element; CPUs without FMA
//!   instructions compute the same fused operation in software (correct, much slower).
//!
//! The kernels are written once, generically, on fixed-size arrays that LLVM vectorises,
//! and compiled for several SIMD levels by the `multiversion!` macro, which picks the
//! widest the CPU has at run time. On AVX-512, hand-written intrinsics take over: products
//! with `a` read row-wise and whole 16-column blocks stream the output rows past a block
//! of `b` held in registers (16 inner rows at a time, so each row's broadcasts sit at
//! constant offsets from one pointer; register tiles of many rows run out of index
//! registers there), products with at most 8 output columns run with lanes over rows
//! (16 x 16 blocks of `a` transposed in registers), where a tile would compute mostly
//! padding, and the remaining whole tiles (mostly transposed `a`: weight gradients) go
//! through an intrinsics version of the tile loop. A product can continue another over
//! more inner rows ([`Product::init`]), which lets the learner compute the states' share
//! of the critic's first layer once per minibatch. The module also holds the learner's other
//! vectorised element-wise kernels: [`column_sums`] and the narrow-row
//! [`copy_rows`] ([`tanh`](crate::kernels::elementwise::tanh) and `exp` are in
//! [`elementwise`](crate::kernels::elementwise)).

use crate::kernels::dispatch::{Avx512, Isa, multiversion};
use crate::kernels::gemm::Op;

// ---------------------------------------------------------------------------------------
// Small products.

/// Column tile width of [`product`], and the unit to which padded operands are rounded.
pub const NR: usize = 16;

/// `n` rounded up to a multiple of [`NR`].
pub fn padded(n: usize) -> usize {
    n.div_ceil(NR) * NR
}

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
    fn check(&self, c: &[f32], ldc: usize) {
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
            assert!(init.len() >= extent(m - 1, ldc, n), "product: init too short");
        }
        if let Some(mask) = self.mask {
            assert!(mask.len() >= extent(m - 1, ldc, n), "product: mask too short");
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
                assert!(self.a.len() >= extent(k, self.lda, 0), "product: a too short");
            }
        }
        assert!(self.ldb >= np, "product: ldb < padded(n)");
        assert!(self.b.len() >= extent(k, self.ldb, 0), "product: b too short");
    }
}

/// `rows * ld + cols`: the values that `rows` rows of stride `ld`, then `cols` more,
/// take up.
///
/// # Panics
/// If that overflows `usize` (no slice is so long).
#[inline(always)]
fn extent(rows: usize, ld: usize, cols: usize) -> usize {
    rows.checked_mul(ld)
        .and_then(|v| v.checked_add(cols))
        .expect("product: extent overflows usize")
}

/// Computes `p` into `c` (row stride `ldc`; only the `m x n` output is written), on the
/// widest SIMD level of the CPU. See [`Product`] and the module documentation for the
/// (machine-independent) order of operations.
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
    // in all: 16 zmm accumulators on AVX-512 (8 x 2 blocks; of 32 registers), 8 ymm on
    // AVX (4 x 1; of 16) and 8 xmm on SSE2 (2 x 1; of 16), leaving room for the `b` row
    // and the broadcasts; short products (few rows) trade rows for column blocks.
    fn product_kernel(p: &Product<'_>, c: &mut [f32], ldc: usize) {
        // One column block: 16 rows per tile (16 accumulators), half the tiles.
        avx512(cpu) => if p.op_a == Op::N && p.n <= zmm::NARROW {
            zmm::narrow(cpu, p, c, ldc)
        } else if p.op_a == Op::N && p.k >= 1 && p.n.is_multiple_of(NR) {
            zmm::stream(cpu, p, c, ldc)
        } else if p.n <= NR {
            rows_of_tiles::<16, 16>(Some(cpu), p, c, ldc)
        } else {
            rows_of_tiles::<8, 16>(Some(cpu), p, c, ldc)
        },
        avx2 => rows_of_tiles::<4, 4>(None, p, c, ldc),
        avx => rows_of_tiles::<4, 4>(None, p, c, ldc),
        base => rows_of_tiles::<2, 2>(None, p, c, ldc),
    }
}

/// All output rows in tiles of `MR` rows, then the leftover rows in tiles of 4, 2, 1;
/// `BUDGET` is the number of `NR`-wide accumulator rows a tile may hold; with an
/// [`Avx512`] token, whole tiles run on the AVX-512 intrinsics kernel.
#[inline(always)]
fn rows_of_tiles<const MR: usize, const BUDGET: usize>(
    avx512: Option<Avx512>,
    p: &Product<'_>,
    c: &mut [f32],
    ldc: usize,
) {
    let m = p.m;
    let mut i0 = 0;
    while i0 + MR <= m {
        tile_row_sums::<MR, BUDGET>(avx512, p, i0, MR, c, ldc);
        i0 += MR;
    }
    if i0 == m {
        return;
    }
    // A transposed `a` padded to at least `i0 + MR` columns: one full tile whose extra
    // rows read padding and are not stored (unless most of it would be padding).
    if p.op_a == Op::T && i0 + MR <= p.lda && (MR <= 8 || 2 * (m - i0) > MR) {
        tile_row_sums::<MR, BUDGET>(avx512, p, i0, m - i0, c, ldc);
        return;
    }
    if MR > 8 {
        while i0 + 8 <= m {
            tile_row_sums::<8, BUDGET>(avx512, p, i0, 8, c, ldc);
            i0 += 8;
        }
        if i0 == m {
            return;
        }
        if p.op_a == Op::T && i0 + 8 <= p.lda {
            tile_row_sums::<8, BUDGET>(avx512, p, i0, m - i0, c, ldc);
            return;
        }
    }
    if MR > 4 {
        while i0 + 4 <= m {
            tile_row_sums::<4, BUDGET>(avx512, p, i0, 4, c, ldc);
            i0 += 4;
        }
    }
    if MR > 2 {
        while i0 + 2 <= m {
            tile_row_sums::<2, BUDGET>(avx512, p, i0, 2, c, ldc);
            i0 += 2;
        }
    }
    while i0 < m {
        tile_row_sums::<1, BUDGET>(avx512, p, i0, 1, c, ldc);
        i0 += 1;
    }
}

/// [`tile_row`], with the column sums (`S = 1`) if asked for and this is the first row
/// of tiles.
#[inline(always)]
fn tile_row_sums<const MR: usize, const BUDGET: usize>(
    avx512: Option<Avx512>,
    p: &Product<'_>,
    i0: usize,
    rows: usize,
    c: &mut [f32],
    ldc: usize,
) {
    if p.sums && i0 == 0 {
        tile_row::<MR, BUDGET, 1>(avx512, p, i0, rows, c, ldc);
    } else {
        tile_row::<MR, BUDGET, 0>(avx512, p, i0, rows, c, ldc);
    }
}

/// Output rows `i0 .. i0 + rows` (`rows <= MR`), all columns: groups of `NB = BUDGET /
/// MR` (at most 4) column blocks, then single blocks; with `S = 1`, also the column sums
/// of `b` into row `m`.
#[inline(always)]
fn tile_row<const MR: usize, const BUDGET: usize, const S: usize>(
    avx512: Option<Avx512>,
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
            tile::<MR, 4, S>(avx512, p, i0, rows, j * NR, c, ldc);
            j += 4;
        }
    }
    if BUDGET / MR >= 2 {
        while j + 2 <= blocks {
            tile::<MR, 2, S>(avx512, p, i0, rows, j * NR, c, ldc);
            j += 2;
        }
    }
    while j < blocks {
        tile::<MR, 1, S>(avx512, p, i0, rows, j * NR, c, ldc);
        j += 1;
    }
}

/// `0, 1, .., 15`, read through [`std::hint::black_box`] by [`k_loop_cols`].
const LANE_INDEX: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];

/// An accumulator tile: `MR` rows of `NB` blocks of `NR` columns.
type Tile<const MR: usize, const NB: usize> = [[[f32; NR]; NB]; MR];

/// The tile at rows `i0 .. i0 + rows` (`rows <= MR`; the tile computes `MR`) and columns
/// `j0 .. j0 + NB * NR` (those below `n` are stored); with `S = 1`, also the column sums
/// of `b` over these columns, into row `m`.
#[inline(always)]
fn tile<const MR: usize, const NB: usize, const S: usize>(
    avx512: Option<Avx512>,
    p: &Product<'_>,
    i0: usize,
    rows: usize,
    j0: usize,
    c: &mut [f32],
    ldc: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if let Some(cpu) = avx512
        && rows == MR
        && j0 + NB * NR <= p.n
    {
        zmm::tile::<MR, NB, S>(cpu, p, i0, j0, c, ldc);
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = avx512;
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

/// The first `NR` values of `v`.
#[inline(always)]
fn lanes(v: &[f32]) -> [f32; NR] {
    v[..NR].try_into().unwrap()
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

/// [`tile`] for whole tiles, written with AVX-512 intrinsics: the same operations in the
/// same order as the generic code (initial value, then one fused multiply-add per element
/// and step, then the fused ReLU and mask), with the tile kept in registers throughout
/// and without the bounds checks and index registers that make the generic loops
/// issue-bound at 16 lanes.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod zmm;

/// ReLU; maps NaN to 0 like the policy's forward pass.
#[inline(always)]
fn relu(z: f32) -> f32 {
    if z > 0.0 { z } else { 0.0 }
}

// ---------------------------------------------------------------------------------------
// Element-wise kernels of the learner.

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
    fn column_sums_kernel(d: &[f32], ld: usize, rows: usize, out: &mut [f32]) {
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

/// `rows` rows of `n` values from `src` (row stride `src_ld`) to `dst` (row stride
/// `dst_ld`), for narrow rows (no `memcpy` call per row): whole blocks of [`NR`] values
/// are moved, so up to `padded(n) - n` values past each destination row receive junk.
/// Rows are copied in increasing order, so that the junk lands where a later row is then
/// written, or in the padding columns of a padded destination (which [`product`] never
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
    fn copy_rows_kernel(src: &[f32], src_ld: usize, dst: &mut [f32], dst_ld: usize, n: usize, rows: usize) {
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
#[cfg(test)]
mod tests;
