//! Analysis of policy populations: multidimensional scaling and the separation test.

mod error;
pub mod mds;
pub mod separation;

pub use error::AnalysisError;
