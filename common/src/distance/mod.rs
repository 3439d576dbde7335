//! Distances between distributions and between episodes: exact optimal transport, the
//! Sinkhorn distance between occupancy histograms, dynamic time warping and truncated
//! path signatures.

pub mod dtw;
pub mod ot;
pub mod signature;
pub mod sinkhorn;
