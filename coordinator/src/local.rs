//! The in-process task source of embedded workers: the same engine calls as the
//! gRPC worker service, without the network.

use crate::engine::{Engine, EngineError};
use elites_common::ids::WorkerId;
use elites_worker::{
    PollOutcome, Registration, SourceError, SpecBundle, TaskSource, Verdict, WorkResult,
};

/// Embedded workers' view of the engine.
#[derive(Debug, Clone)]
pub struct LocalSource {
    engine: Engine,
}

impl LocalSource {
    /// A source over `engine`.
    pub fn new(engine: Engine) -> Self {
        Self { engine }
    }
}

fn map(e: EngineError) -> SourceError {
    match e {
        EngineError::UnknownWorker(w) => SourceError::UnknownWorker(w),
        other => SourceError::Rejected(other.to_string()),
    }
}

impl TaskSource for LocalSource {
    async fn register(&self, _threads: u32) -> Result<Registration, SourceError> {
        Ok(Registration {
            worker_id: self.engine.register(),
            heartbeat: self.engine.heartbeat(),
        })
    }

    async fn poll(&self, worker: WorkerId, free_slots: u32) -> Result<PollOutcome, SourceError> {
        let tasks = self.engine.poll(worker, free_slots).await.map_err(map)?;
        Ok(PollOutcome {
            tasks,
            retry_after: std::time::Duration::ZERO,
        })
    }

    async fn report(
        &self,
        worker: WorkerId,
        results: Vec<WorkResult>,
    ) -> Result<Vec<Verdict>, SourceError> {
        self.engine.report(worker, results).map_err(map)
    }

    async fn spec(&self, hash: &str) -> Result<SpecBundle, SourceError> {
        self.engine
            .spec(hash)
            .map(|s| (*s).clone())
            .ok_or_else(|| SourceError::Rejected(format!("unknown evaluation spec {hash}")))
    }

    async fn goodbye(&self, worker: WorkerId) -> Result<(), SourceError> {
        self.engine.goodbye(worker);
        Ok(())
    }
}
