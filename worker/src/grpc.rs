//! The gRPC task source: a remote coordinator's `elites.v1.WorkerService`.

use crate::source::{PollOutcome, Registration, SourceError, TaskSource};
use crate::task::{SpecBundle, Verdict, WorkResult, WorkTask};
use elites_common::cvt::Centroids;
use elites_common::ids::{RunId, TaskId, WorkerId};
use elites_proto::v1::worker_service_client::WorkerServiceClient;
use elites_proto::v1::{self as pb, task_result::Outcome};
use elites_proto::{PROTOCOL_VERSION, bytes_to_f32s, f32s_to_bytes};
use std::time::Duration;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Status};

/// A coordinator reached over gRPC. Cheap to clone; reconnects by itself.
#[derive(Debug, Clone)]
pub struct GrpcSource {
    client: WorkerServiceClient<Channel>,
    hostname: String,
}

/// The coordinator address is not a valid URL.
#[derive(Debug, thiserror::Error)]
#[error(
    "invalid coordinator address `{address}`: {message} (expected e.g. http://127.0.0.1:50051)"
)]
pub struct AddressError {
    address: String,
    message: String,
}

impl GrpcSource {
    /// A source for the coordinator at `address` (e.g. `http://10.0.0.5:50051`). Connects lazily.
    pub fn new(address: &str) -> Result<Self, AddressError> {
        let endpoint = Endpoint::from_shared(address.to_string())
            .map_err(|e| AddressError {
                address: address.to_string(),
                message: e.to_string(),
            })?
            .connect_timeout(Duration::from_secs(5))
            .tcp_nodelay(true)
            .http2_keep_alive_interval(Duration::from_secs(10))
            .keep_alive_timeout(Duration::from_secs(20));
        let hostname = std::env::var("HOSTNAME").unwrap_or_default();
        Ok(Self {
            client: WorkerServiceClient::new(endpoint.connect_lazy()),
            hostname,
        })
    }
}

fn map_status(status: &Status, worker: Option<WorkerId>) -> SourceError {
    match status.code() {
        Code::FailedPrecondition => SourceError::VersionMismatch(status.message().to_string()),
        Code::NotFound if worker.is_some() && status.message().contains("worker") => {
            SourceError::UnknownWorker(worker.unwrap_or(WorkerId(0)))
        }
        Code::InvalidArgument | Code::NotFound | Code::OutOfRange => {
            SourceError::Rejected(status.message().to_string())
        }
        _ => SourceError::Unavailable(format!("{}: {}", status.code(), status.message())),
    }
}

fn task_from_proto(t: pb::Task) -> Result<WorkTask, SourceError> {
    let genome = bytes_to_f32s(&t.genome).ok_or_else(|| {
        SourceError::Rejected(format!(
            "task g{}/t{} has a malformed genome",
            t.generation, t.index
        ))
    })?;
    Ok(WorkTask {
        run_id: RunId(t.run_id),
        task: TaskId {
            generation: t.generation,
            index: t.index,
        },
        attempt: t.attempt,
        spec_hash: t.spec_hash,
        genome: genome.into(),
        seed: t.seed,
    })
}

/// The wire form of a result: float arrays (descriptor, transitions) as little-endian bytes.
pub fn result_to_proto(r: WorkResult) -> pb::TaskResult {
    let outcome = match r.outcome {
        Ok(e) => Outcome::Evaluation(pb::Evaluation {
            fitness: e.fitness,
            descriptor: f32s_to_bytes(&e.descriptor),
            reached_goal: e.reached_goal,
            steps: e.steps,
            transitions: f32s_to_bytes(&e.transitions),
        }),
        Err(message) => Outcome::Error(message),
    };
    pb::TaskResult {
        run_id: r.run_id.0,
        generation: r.task.generation,
        index: r.task.index,
        attempt: r.attempt,
        outcome: Some(outcome),
    }
}

/// Rebuilds a spec bundle from its wire form, checking its content hash.
pub fn spec_from_proto(
    expected_hash: &str,
    spec: pb::EvaluationSpec,
) -> Result<SpecBundle, SourceError> {
    let occupancy = if spec.occupancy_centroids.is_empty() {
        None
    } else {
        let data = bytes_to_f32s(&spec.occupancy_centroids)
            .ok_or_else(|| SourceError::Rejected("occupancy centroids are not f32 bytes".into()))?;
        Some(
            Centroids::new(spec.occupancy_dim as usize, data)
                .map_err(|e| SourceError::Rejected(e.to_string()))?,
        )
    };
    SpecBundle::from_parts(expected_hash, &spec.spec_json, occupancy)
        .map_err(|e| SourceError::Rejected(e.to_string()))
}

impl TaskSource for GrpcSource {
    async fn register(&self, threads: u32) -> Result<Registration, SourceError> {
        let reply = self
            .client
            .clone()
            .register(pb::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                hostname: self.hostname.clone(),
                threads,
            })
            .await
            .map_err(|s| map_status(&s, None))?
            .into_inner();
        Ok(Registration {
            worker_id: WorkerId(reply.worker_id),
            heartbeat: Duration::from_millis(u64::from(reply.heartbeat_interval_ms.max(1))),
        })
    }

    async fn poll(&self, worker: WorkerId, free_slots: u32) -> Result<PollOutcome, SourceError> {
        let reply = self
            .client
            .clone()
            .poll_work(pb::PollRequest {
                worker_id: worker.0,
                protocol_version: PROTOCOL_VERSION,
                free_slots,
            })
            .await
            .map_err(|s| map_status(&s, Some(worker)))?
            .into_inner();
        let tasks = reply
            .tasks
            .into_iter()
            .map(task_from_proto)
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PollOutcome {
            tasks,
            retry_after: Duration::from_millis(u64::from(reply.retry_after_ms)),
        })
    }

    async fn report(
        &self,
        worker: WorkerId,
        results: Vec<WorkResult>,
    ) -> Result<Vec<Verdict>, SourceError> {
        let reply = self
            .client
            .clone()
            .report_results(pb::ReportRequest {
                worker_id: worker.0,
                protocol_version: PROTOCOL_VERSION,
                results: results.into_iter().map(result_to_proto).collect(),
            })
            .await
            .map_err(|s| map_status(&s, Some(worker)))?
            .into_inner();
        Ok(reply
            .verdicts
            .into_iter()
            .map(|v| {
                if v == pb::ResultVerdict::Accepted as i32 {
                    Verdict::Accepted
                } else {
                    Verdict::Stale
                }
            })
            .collect())
    }

    async fn spec(&self, hash: &str) -> Result<SpecBundle, SourceError> {
        let reply = self
            .client
            .clone()
            .get_evaluation_spec(pb::GetEvaluationSpecRequest {
                spec_hash: hash.to_string(),
            })
            .await
            .map_err(|s| map_status(&s, None))?
            .into_inner();
        spec_from_proto(hash, reply)
    }

    async fn goodbye(&self, worker: WorkerId) -> Result<(), SourceError> {
        self.client
            .clone()
            .goodbye(pb::GoodbyeRequest {
                worker_id: worker.0,
            })
            .await
            .map_err(|s| map_status(&s, Some(worker)))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::evaluation::{Evaluation, EvaluationSpec, Evaluator};
    use elites_common::policy::init_genome;
    use elites_common::seed;

    fn work_result(outcome: Result<Evaluation, String>) -> WorkResult {
        WorkResult {
            run_id: RunId("r".into()),
            task: TaskId {
                generation: 2,
                index: 5,
            },
            attempt: 3,
            outcome,
        }
    }

    #[test]
    fn results_carry_transitions_as_little_endian_f32() {
        let spec = EvaluationSpec {
            transitions: true,
            episodes: 2,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let layout = spec.transition_layout().unwrap();
        let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(1));
        let evaluation = Evaluator::new(&spec, None)
            .unwrap()
            .evaluate(&genome, 9)
            .unwrap();
        let p = result_to_proto(work_result(Ok(evaluation.clone())));
        assert_eq!((p.generation, p.index, p.attempt), (2, 5, 3));
        let Some(Outcome::Evaluation(e)) = p.outcome else {
            panic!("expected an evaluation");
        };
        assert_eq!(e.steps, evaluation.steps);
        assert_eq!(e.transitions.len(), 4 * evaluation.transitions.len());
        assert_eq!(
            &e.transitions[..4],
            &evaluation.transitions[0].to_le_bytes()
        );
        let back = bytes_to_f32s(&e.transitions).unwrap();
        layout.validate(&back, e.steps as usize).unwrap();
        assert_eq!(back, evaluation.transitions);
        assert_eq!(bytes_to_f32s(&e.descriptor).unwrap(), evaluation.descriptor);
    }

    #[test]
    fn results_without_transitions_send_empty_bytes() {
        let p = result_to_proto(work_result(Ok(Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5, 0.25],
            reached_goal: Some(true),
            steps: 4,
            transitions: Vec::new(),
        })));
        let Some(Outcome::Evaluation(e)) = p.outcome else {
            panic!("expected an evaluation");
        };
        assert!(e.transitions.is_empty());
        let p = result_to_proto(work_result(Err("boom".into())));
        assert_eq!(p.outcome, Some(Outcome::Error("boom".into())));
    }
}
