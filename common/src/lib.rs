//! Pure computation for elites: no async, no I/O, no wall clock, no global RNG.
//!
//! Everything that decides the results of a run is a pure function of
//! (config, run seed, generation, task index) and lives here.
//!
//! Modules are grouped by role: [`kernels`] (SIMD dispatch, products, element-wise
//! functions; the crate's intrinsics), [`distance`] (OT, Sinkhorn, DTW, signatures),
//! [`qd`] (CVT, archive, metrics, emitters, descriptors), [`rl`] (policy, networks, TD3,
//! replay), [`env`](mod@env) (environments), [`analysis`] (behavioural distances of
//! populations, MDS, separation, farthest point sampling, robustness); evaluation (rollouts, traces, result checks) and the shared
//! vocabulary (ids, leases, seeds) stay at the root. Every older module is also
//! re-exported at the root under its old flat path (e.g. `elites_common::archive`).

pub mod analysis;
pub mod codec;
pub mod distance;
pub mod env;
pub mod evaluation;
pub mod evaluation_bounds;
pub mod ids;
pub mod kernels;
pub mod lease;
pub mod qd;
pub mod rl;
pub mod rollout;
pub mod run_status;
pub mod seed;
pub mod stats;
pub mod task;
pub mod trace;

pub use distance::{dtw, ot, signature, sinkhorn};
pub use kernels::{linalg, rounding};
pub use qd::{archive, cvt, descriptor, dns, emitter, metrics, projected};
pub use rl::{nn, normal, policy, replay, td3, transition};
