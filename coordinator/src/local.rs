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
    use elites_common::evaluation::EvaluationSpec;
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
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let descriptor_dim = spec.descriptor_dim().unwrap();
        let layout = spec.transition_layout().unwrap();
        let genome = elites_common::policy::init_genome(
            &spec.layout().unwrap(),
            &spec.policy,
            &mut elites_common::seed::rng(4),
        );
        let evaluation = elites_common::evaluation::Evaluator::new(&spec, None)
            .unwrap()
            .evaluate(&genome, 1)
            .unwrap();
        let bundle = Arc::new(SpecBundle::new(spec, None).unwrap());
        let run = RunId("r".into());
        engine.serve_run(run.clone(), Arc::clone(&bundle));
        engine.begin_generation(GenerationTasks {
            run_id: run.clone(),
            generation: 0,
            spec_hash: bundle.hash.clone(),
            descriptor_dim,
            genomes: vec![Arc::from(genome)],
            seeds: vec![1],
        });
        let source = LocalSource::new(engine.clone());
        assert_eq!(source.spec(&bundle.hash).await.unwrap().spec, bundle.spec);
        let w = source.register(1).await.unwrap().worker_id;
        let task = source.poll(w, 1).await.unwrap().tasks.remove(0);
        assert_eq!(
            layout.rows(&evaluation.transitions),
            evaluation.steps as usize
        );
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
