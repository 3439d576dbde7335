//! A hand-driven worker for fault injection: registers, leases tasks and reports what
//! the test decides, honest evaluations (computed by the library, as a worker would) or
//! forged ones.

use anyhow::Context;
use elites_common::evaluation::Evaluator;
use elites_common::ids::{RunId, TaskId};
use elites_common::task::{Outcome, WorkResult};
use elites_proto::convert::spec_from_proto;
use elites_proto::v1::{self as pb, worker_service_client::WorkerServiceClient};
use elites_proto::{PROTOCOL_VERSION, bytes_to_f32s, f32s_to_bytes};
use tonic::transport::Channel;

/// Messages up to this size are accepted from the coordinator.
const MAX_REPLY: usize = 256 << 20;

/// A registered worker driven by the test.
pub struct Prober {
    pub client: WorkerServiceClient<Channel>,
    pub id: u64,
    pub registration: pb::RegisterReply,
}

impl Prober {
    /// Connects to `addr` and registers as `hostname`.
    pub async fn register(addr: &str, hostname: &str) -> anyhow::Result<Self> {
        let mut client = WorkerServiceClient::connect(addr.to_string())
            .await?
            .max_decoding_message_size(MAX_REPLY)
            .max_encoding_message_size(MAX_REPLY);
        let registration = client
            .register(pb::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                hostname: hostname.to_string(),
                threads: 1,
            })
            .await?
            .into_inner();
        Ok(Self {
            client,
            id: registration.worker_id,
            registration,
        })
    }

    /// One poll with `free_slots`.
    pub async fn poll(&mut self, free_slots: u32) -> anyhow::Result<Vec<pb::Task>> {
        Ok(self
            .client
            .poll_work(pb::PollRequest {
                worker_id: self.id,
                protocol_version: PROTOCOL_VERSION,
                free_slots,
            })
            .await?
            .into_inner()
            .tasks)
    }

    /// Polls until it holds at least one task.
    pub async fn lease(&mut self, free_slots: u32) -> anyhow::Result<Vec<pb::Task>> {
        for _ in 0..2000 {
            let tasks = self.poll(free_slots).await?;
            if !tasks.is_empty() {
                return Ok(tasks);
            }
        }
        anyhow::bail!("no task handed out")
    }

    /// An evaluator of the task's spec, as a worker builds it.
    pub async fn evaluator(&mut self, task: &pb::Task) -> anyhow::Result<Evaluator> {
        let spec = self
            .client
            .get_evaluation_spec(pb::GetEvaluationSpecRequest {
                spec_hash: task.spec_hash.clone(),
            })
            .await?
            .into_inner();
        let bundle = spec_from_proto(&task.spec_hash, spec)?;
        Ok(Evaluator::new(&bundle.spec, bundle.occupancy)?)
    }

    /// The honest result of `task`, in its wire form.
    pub fn honest(evaluator: &mut Evaluator, task: &pb::Task) -> anyhow::Result<pb::TaskResult> {
        let genome = bytes_to_f32s(&task.genome).context("genome bytes")?;
        let evaluation = evaluator.evaluate(&genome, task.seed)?;
        Ok(pb::TaskResult::from(WorkResult {
            run_id: RunId(task.run_id.clone()),
            task: TaskId {
                generation: task.generation,
                index: task.index,
            },
            attempt: task.attempt,
            outcome: Outcome::Evaluated(evaluation),
        }))
    }

    /// A forged evaluation of `task`.
    pub fn forged(task: &pb::Task, fitness: f32, descriptor: &[f32]) -> pb::TaskResult {
        pb::TaskResult {
            run_id: task.run_id.clone(),
            generation: task.generation,
            index: task.index,
            attempt: task.attempt,
            outcome: Some(pb::task_result::Outcome::Evaluation(pb::Evaluation {
                fitness,
                descriptor: f32s_to_bytes(descriptor),
                projected: Vec::new(),
                reached_goal: Some(false),
                steps: 1,
                transitions: Vec::new(),
            })),
        }
    }

    /// Reports `results`.
    pub async fn report(
        &mut self,
        results: Vec<pb::TaskResult>,
    ) -> Result<pb::ReportReply, tonic::Status> {
        self.client
            .report_results(pb::ReportRequest {
                worker_id: self.id,
                protocol_version: PROTOCOL_VERSION,
                results,
            })
            .await
            .map(tonic::Response::into_inner)
    }
}
