//! Large general products: [`gemm`] over `matrixmultiply::sgemm` (the CVT distance
//! filter), and [`Op`], how an operand of a product is read.
//!
//! `sgemm` picks AVX-512/AVX2 FMA or SSE kernels at run time and accumulates each output
//! element in the same order for a given CPU whatever the number of threads, so results
//! are reproducible on one machine; machines with different SIMD features (FMA or not)
//! may differ in the last bits (unlike [`crate::kernels::linalg::product`]).

/// How an operand is read: as stored, or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// The stored row-major matrix.
    N,
    /// Its transpose.
    T,
}

/// `c (m x n) = alpha * op(a) * op(b) + beta * c`, all matrices row-major and contiguous.
///
/// `a` is stored as `m x k` (`Op::N`) or `k x m` (`Op::T`); `b` as `k x n` (`Op::N`) or
/// `n x k` (`Op::T`). With `beta == 0` the previous content of `c` is ignored.
///
/// # Panics
/// If a slice length does not match its shape (a programming error of the caller).
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: &[f32],
    op_a: Op,
    b: &[f32],
    op_b: Op,
    beta: f32,
    c: &mut [f32],
) {
    assert_eq!(a.len(), m * k, "gemm: a does not hold m x k values");
    assert_eq!(b.len(), k * n, "gemm: b does not hold k x n values");
    assert_eq!(c.len(), m * n, "gemm: c does not hold m x n values");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if beta == 0.0 {
            c.fill(0.0);
        } else {
            c.iter_mut().for_each(|v| *v *= beta);
        }
        return;
    }
    let (rsa, csa) = match op_a {
        Op::N => (k as isize, 1),
        Op::T => (1, m as isize),
    };
    let (rsb, csb) = match op_b {
        Op::N => (n as isize, 1),
        Op::T => (1, k as isize),
    };
    sgemm(
        m, k, n, alpha, a, rsa, csa, b, rsb, csb, beta, c, n as isize,
    );
}

/// `matrixmultiply` takes raw pointers and strides.
#[allow(unsafe_code, clippy::too_many_arguments)]
fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: &[f32],
    rsa: isize,
    csa: isize,
    b: &[f32],
    rsb: isize,
    csb: isize,
    beta: f32,
    c: &mut [f32],
    rsc: isize,
) {
    // SAFETY: `gemm` checked that `a` holds m*k, `b` k*n and `c` m*n values; the strides
    // describe row-major storage of exactly those shapes (transposed reads swap the
    // strides), so every index stays inside its slice. `c` is a unique borrow and so does
    // not alias `a` or `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa,
            csa,
            b.as_ptr(),
            rsb,
            csb,
            beta,
            c.as_mut_ptr(),
            rsc,
            1,
        );
    }
}
