//! Where a worker gets its tasks: the coordinator over gRPC, or in-process.

use elites_common::ids::WorkerId;
use elites_common::task::{SpecBundle, Verdict, WorkResult, WorkTask};
use std::future::Future;
use std::time::Duration;

/// Errors of talking to a task source.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The coordinator cannot be reached now; retry with backoff.
    #[error("coordinator unavailable: {0}")]
    Unavailable(String),
    /// The coordinator does not know this worker (it restarted, or lost the worker).
    #[error("the coordinator does not know worker {0}")]
    UnknownWorker(WorkerId),
    /// Worker and coordinator speak different protocol versions.
    #[error("protocol version mismatch: {0}")]
    VersionMismatch(String),
    /// The coordinator refused the request as invalid.
    #[error("the coordinator refused the request: {0}")]
    Rejected(String),
    /// The evaluation spec received does not decode or does not match its hash.
    #[error("the coordinator's evaluation spec is unusable: {0}")]
    BadSpec(#[from] elites_proto::convert::WireError),
    /// A leased task does not decode.
    #[error("the coordinator sent an unusable task: {0}")]
    BadTask(#[from] elites_proto::convert::MessageError),
    /// A message exceeded a size limit; the text says whose.
    #[error("{0}")]
    TooLarge(String),
}

impl SourceError {
    /// Whether the worker should give up instead of retrying.
    pub fn is_fatal(&self) -> bool {
        matches!(self, SourceError::VersionMismatch(_))
    }
}

/// A successful registration.
#[derive(Debug, Clone, Copy)]
pub struct Registration {
    /// The id to use in every later call.
    pub worker_id: WorkerId,
    /// How often to poll even with no free slot.
    pub heartbeat: Duration,
    /// Most leases the coordinator lets this worker hold at once, if it says.
    pub max_leases: Option<u32>,
}

/// The answer to a poll.
#[derive(Debug, Clone, Default)]
pub struct PollOutcome {
    /// Leased tasks.
    pub tasks: Vec<WorkTask>,
    /// With no task: how long to wait before polling again.
    pub retry_after: Duration,
}

/// A source of tasks and a sink for their results.
///
/// Implementations: [`crate::grpc::GrpcSource`] for remote coordinators, and the
/// coordinator's in-process source for its embedded workers.
pub trait TaskSource: Clone + Send + Sync + 'static {
    /// Registers the worker.
    fn register(
        &self,
        threads: u32,
    ) -> impl Future<Output = Result<Registration, SourceError>> + Send;
    /// Asks for up to `free_slots` tasks; also the worker's heartbeat.
    fn poll(
        &self,
        worker: WorkerId,
        free_slots: u32,
    ) -> impl Future<Output = Result<PollOutcome, SourceError>> + Send;
    /// Reports results; one verdict per result, in order.
    fn report(
        &self,
        worker: WorkerId,
        results: Vec<WorkResult>,
    ) -> impl Future<Output = Result<Vec<Verdict>, SourceError>> + Send;
    /// Fetches the evaluation spec with content hash `hash`.
    fn spec(&self, hash: &str) -> impl Future<Output = Result<SpecBundle, SourceError>> + Send;
    /// Says the worker stops.
    fn goodbye(&self, worker: WorkerId) -> impl Future<Output = Result<(), SourceError>> + Send;
}
