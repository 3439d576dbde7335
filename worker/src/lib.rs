//! The stateless elites worker: pulls rollout tasks, evaluates policies, reports results.
//!
//! [`run_worker`] drives any [`TaskSource`]: a remote coordinator over gRPC
//! ([`grpc::GrpcSource`]) or the coordinator's own in-process source in embedded mode.

pub mod cli;
pub mod grpc;
pub mod runner;
pub mod source;
pub mod task;

pub use runner::{WorkerOptions, WorkerStats, run_worker};
pub use source::{PollOutcome, Registration, SourceError, TaskSource};
pub use task::{
    MAX_MESSAGE_BYTES, Outcome, SpecBundle, Verdict, WorkResult, WorkTask, bounded_message,
    spec_hash,
};
