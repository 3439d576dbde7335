//! Numerical kernels: SIMD level dispatch, dense and small matrix products, AVX-512
//! paths, element-wise `exp`/`tanh`, and outward rounding of `f64` bounds to `f32`.
//!
//! Every kernel computes each element with the same sequence of separately rounded
//! operations whatever SIMD level the CPU has, so results are bit-identical across
//! machines. The crate's `unsafe` (intrinsics) belongs here.

pub mod dispatch;
pub(crate) mod dot;
pub mod elementwise;
pub mod gemm;
pub mod linalg;
pub mod rounding;
