//! The in-process task source of embedded workers: the same engine calls as the
//! gRPC worker service, without the network.

use crate::engine::{Engine, EngineError, LOCAL_PEER};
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
        EngineError::TooManyWorkers(e) => SourceError::Unavailable(e.to_string()),
        other => SourceError::Rejected(other.to_string()),
    }
}

impl TaskSource for LocalSource {
    async fn register(&self, _threads: u32) -> Result<Registration, SourceError> {
        Ok(Registration {
            worker_id: self.engine.register(LOCAL_PEER, "").map_err(map)?,
            heartbeat: self.engine.heartbeat(),
            max_leases: Some(self.engine.max_leases_per_worker()),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{EngineOptions, GenerationState, GenerationTasks, TaskOutput};
    use crate::wire_limits::WireLimits;
    use elites_common::evaluation::{Evaluation, EvaluationSpec};
    use elites_common::ids::RunId;
    use elites_common::lease::LeaseConfig;
    use elites_worker::Outcome;
    use std::sync::Arc;
    use std::time::Duration;

    #[tokio::test]
    async fn evaluations_pass_unchanged() {
        let engine = Engine::new(EngineOptions {
            lease: LeaseConfig {
                lease_timeout_ms: 10_000,
                worker_timeout_ms: 10_000,
                max_failures: 2,
                ..LeaseConfig::default()
            },
            heartbeat: Duration::from_millis(100),
            long_poll: Duration::from_millis(100),
            wire: WireLimits::default(),
        });
        let spec = EvaluationSpec {
            transitions: true,
            ..Default::default()
        };
        let descriptor_dim = spec.descriptor_dim().unwrap();
        let layout = spec.transition_layout().unwrap();
        let bundle = Arc::new(SpecBundle::new(spec, None).unwrap());
        let run = RunId("r".into());
        engine.serve_run(run.clone(), Arc::clone(&bundle));
        engine.begin_generation(GenerationTasks {
            run_id: run.clone(),
            generation: 0,
            spec_hash: bundle.hash.clone(),
            descriptor_dim,
            genomes: vec![Arc::from(vec![0.0f32; 3])],
            seeds: vec![1],
        });
        let source = LocalSource::new(engine.clone());
        assert_eq!(source.spec(&bundle.hash).await.unwrap().spec, bundle.spec);
        let w = source.register(1).await.unwrap().worker_id;
        let task = source.poll(w, 1).await.unwrap().tasks.remove(0);
        let mut transitions = Vec::new();
        for t in 0..3 {
            transitions.extend_from_slice(&[t as f32, 1.0, 0.5, -0.5, -1.0, 2.0, 3.0, 0.0]);
        }
        layout.validate(&transitions, 3).unwrap();
        let evaluation = Evaluation {
            fitness: -1.5,
            descriptor: vec![1.0 / descriptor_dim as f32; descriptor_dim],
            reached_goal: Some(false),
            steps: 3,
            transitions,
        };
        let result = WorkResult {
            run_id: run,
            task: task.task,
            attempt: task.attempt,
            outcome: Outcome::Evaluated(evaluation.clone()),
        };
        assert_eq!(
            source.report(w, vec![result]).await.unwrap(),
            vec![Verdict::Accepted]
        );
        let GenerationState::Complete(results) = engine.check_generation() else {
            panic!("generation should be complete");
        };
        assert_eq!(results, vec![TaskOutput::Evaluated(evaluation)]);
    }
}
