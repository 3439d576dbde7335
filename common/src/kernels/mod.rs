//! Numerical kernels: SIMD level dispatch, dense and small matrix products, fixed-order
//! dot products, element-wise `exp`/`tanh`, and outward rounding of `f64` bounds to
//! `f32`.
//!
//! Every kernel but [`gemm`] computes each element with the same sequence of separately
//! rounded operations whatever SIMD level the CPU has, so results are bit-identical
//! across machines.
//!
//! All of the crate's `unsafe` code is here: the AVX-512 intrinsics (`linalg/zmm.rs`,
//! `dot.rs`), which need a detection token to be called; the call of each
//! `#[target_feature]` variant in `multiversion!` (`dispatch.rs`), after detection; and
//! the call of `matrixmultiply::sgemm` (`gemm.rs`).

pub mod dispatch;
pub(crate) mod dot;
pub mod elementwise;
pub mod gemm;
pub mod linalg;
pub mod rounding;
