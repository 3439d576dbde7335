//! Pure computation for elites: no async, no I/O, no wall clock, no global RNG.
//!
//! Everything that decides the results of a run is a pure function of
//! (config, run seed, generation, task index) and lives here.

pub mod archive;
pub mod cvt;
pub mod descriptor;
pub mod dtw;
pub mod emitter;
pub mod env;
pub mod evaluation;
pub mod evaluation_bounds;
pub mod ids;
pub mod lease;
pub mod linalg;
pub mod metrics;
pub mod nn;
pub mod normal;
pub mod ot;
pub mod policy;
pub mod replay;
pub mod rollout;
pub mod rounding;
pub mod seed;
pub mod signature;
pub mod sinkhorn;
pub mod td3;
pub mod trace;
pub mod transition;
