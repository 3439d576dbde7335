//! The stateless elites worker: pulls rollout tasks, evaluates policies, reports results.
//!
//! [`run_worker`] drives any [`TaskSource`], today a coordinator over gRPC
//! ([`grpc::GrpcSource`]). Tasks are evaluated by
//! [`elites_common::task::TaskEvaluator`], as by the coordinator's embedded workers.

pub mod cli;
pub mod grpc;
pub mod runner;
pub mod source;

pub use runner::{WorkerOptions, WorkerStats, run_worker};
pub use source::{PollOutcome, Registration, SourceError, TaskSource};
