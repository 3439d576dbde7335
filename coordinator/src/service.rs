//! gRPC adapters: decode the message, call the engine or the store, encode the reply.
//! Prost types stop here.

use crate::driver::unix_ms;
use crate::engine::{Engine, EngineError};
use crate::status::StatusReport;
use crate::storage::{EliteRecord, Store, StoreError};
use crate::untrusted::quoted_id;
use crate::wire_limits::WireLimits;
use elites_common::evaluation::Evaluation;
use elites_common::ids::{RunId, TaskId, WorkerId};
use elites_proto::v1::status_service_server::{StatusService, StatusServiceServer};
use elites_proto::v1::worker_service_server::{WorkerService, WorkerServiceServer};
use elites_proto::v1::{self as pb, task_result::Outcome as WireOutcome};
use elites_proto::{PROTOCOL_VERSION, bytes_to_f32s, f32s_to_bytes};
use elites_worker::{Outcome, Verdict, WorkResult, bounded_message};
use std::future::Future;
use std::pin::Pin;
use tokio_stream::Stream;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::{Request, Response, Status};

fn engine_status(e: EngineError) -> Status {
    match e {
        EngineError::UnknownWorker(_) => Status::not_found(e.to_string()),
        EngineError::TooManyWorkers(_) => Status::resource_exhausted(e.to_string()),
        EngineError::UnknownRun(_) | EngineError::UnknownTask { .. } => {
            Status::not_found(e.to_string())
        }
        EngineError::InvalidResult { .. } => Status::invalid_argument(e.to_string()),
    }
}

fn store_status(e: StoreError) -> Status {
    match e {
        StoreError::UnknownRun { run, .. } => {
            Status::not_found(format!("unknown run {}", quoted_id(&run)))
        }
        other => Status::internal(other.to_string()),
    }
}

fn check_version(v: u32) -> Result<(), Status> {
    if v == PROTOCOL_VERSION {
        Ok(())
    } else {
        Err(Status::failed_precondition(format!(
            "protocol version {v} is not supported: this coordinator speaks version {PROTOCOL_VERSION}"
        )))
    }
}

/// The worker service over the engine.
#[derive(Debug, Clone)]
pub struct WorkerApi {
    engine: Engine,
}

/// A reported result from its wire form. Only the wire format is checked here (float
/// arrays must be whole f32s); the engine checks the content against the run.
fn result_from_proto(r: pb::TaskResult) -> Result<WorkResult, Status> {
    let task = TaskId {
        generation: r.generation,
        index: r.index,
    };
    let outcome = match r.outcome {
        Some(WireOutcome::Evaluation(e)) => {
            let descriptor = bytes_to_f32s(&e.descriptor).ok_or_else(|| {
                Status::invalid_argument(format!(
                    "invalid result for task {task}: descriptor of {} bytes is not a whole number of f32",
                    e.descriptor.len()
                ))
            })?;
            let transitions = bytes_to_f32s(&e.transitions).ok_or_else(|| {
                Status::invalid_argument(format!(
                    "invalid result for task {task}: transitions of {} bytes are not a whole number of f32",
                    e.transitions.len()
                ))
            })?;
            Outcome::Evaluated(Evaluation {
                fitness: e.fitness,
                descriptor,
                reached_goal: e.reached_goal,
                steps: e.steps,
                transitions,
            })
        }
        Some(WireOutcome::Error(message)) => Outcome::Failed(bounded_message(message)),
        Some(WireOutcome::PolicyFailure(reason)) => Outcome::PolicyFailed(bounded_message(reason)),
        None => {
            return Err(Status::invalid_argument(format!(
                "invalid result for task {task}: neither an evaluation nor an error"
            )));
        }
    };
    Ok(WorkResult {
        run_id: RunId(r.run_id),
        task,
        attempt: r.attempt,
        outcome,
    })
}

#[tonic::async_trait]
impl WorkerService for WorkerApi {
    async fn register(
        &self,
        request: Request<pb::RegisterRequest>,
    ) -> Result<Response<pb::RegisterReply>, Status> {
        let peer = request
            .remote_addr()
            .map_or_else(|| "unknown".to_string(), |a| a.ip().to_string());
        let r = request.into_inner();
        check_version(r.protocol_version)?;
        let id = self
            .engine
            .register(&peer, &r.hostname)
            .map_err(engine_status)?;
        let limits = self.engine.wire_limits();
        Ok(Response::new(pb::RegisterReply {
            worker_id: id.0,
            heartbeat_interval_ms: u32::try_from(self.engine.heartbeat().as_millis())
                .unwrap_or(u32::MAX),
            max_request_bytes: limits.max_request_bytes as u64,
            max_reply_bytes: limits.max_reply_bytes as u64,
            max_leases: self.engine.max_leases_per_worker(),
        }))
    }

    async fn poll_work(
        &self,
        request: Request<pb::PollRequest>,
    ) -> Result<Response<pb::PollReply>, Status> {
        let r = request.into_inner();
        check_version(r.protocol_version)?;
        let tasks = self
            .engine
            .poll(WorkerId(r.worker_id), r.free_slots)
            .await
            .map_err(engine_status)?;
        let lease_ms = u32::try_from(self.engine.lease_timeout().as_millis()).unwrap_or(u32::MAX);
        Ok(Response::new(pb::PollReply {
            retry_after_ms: if tasks.is_empty() { 50 } else { 0 },
            tasks: tasks
                .into_iter()
                .map(|t| pb::Task {
                    run_id: t.run_id.0,
                    generation: t.task.generation,
                    index: t.task.index,
                    attempt: t.attempt,
                    spec_hash: t.spec_hash,
                    genome: f32s_to_bytes(&t.genome),
                    seed: t.seed,
                    lease_ms,
                })
                .collect(),
        }))
    }

    async fn report_results(
        &self,
        request: Request<pb::ReportRequest>,
    ) -> Result<Response<pb::ReportReply>, Status> {
        let r = request.into_inner();
        check_version(r.protocol_version)?;
        let results = r
            .results
            .into_iter()
            .map(result_from_proto)
            .collect::<Result<Vec<_>, _>>()?;
        let verdicts = self
            .engine
            .report(WorkerId(r.worker_id), results)
            .map_err(engine_status)?;
        let mut rejections = Vec::new();
        let verdicts = verdicts
            .into_iter()
            .map(|v| match v {
                Verdict::Accepted => pb::ResultVerdict::Accepted as i32,
                Verdict::Stale => pb::ResultVerdict::Stale as i32,
                Verdict::Rejected(why) => {
                    rejections.push(why);
                    pb::ResultVerdict::Rejected as i32
                }
            })
            .collect();
        Ok(Response::new(pb::ReportReply {
            verdicts,
            rejections,
        }))
    }

    async fn get_evaluation_spec(
        &self,
        request: Request<pb::GetEvaluationSpecRequest>,
    ) -> Result<Response<pb::EvaluationSpec>, Status> {
        let hash = request.into_inner().spec_hash;
        let spec = self.engine.spec(&hash).ok_or_else(|| {
            Status::not_found(format!("unknown evaluation spec {}", quoted_id(&hash)))
        })?;
        Ok(Response::new(pb::EvaluationSpec {
            spec_hash: spec.hash.clone(),
            spec_json: spec.spec_json.clone(),
            occupancy_centroids: spec
                .occupancy
                .as_ref()
                .map_or_else(Vec::new, |c| f32s_to_bytes(c.as_slice())),
            occupancy_dim: spec.occupancy.as_ref().map_or(0, |c| c.dim() as u32),
        }))
    }

    async fn goodbye(
        &self,
        request: Request<pb::GoodbyeRequest>,
    ) -> Result<Response<pb::GoodbyeReply>, Status> {
        let id = WorkerId(request.into_inner().worker_id);
        self.engine.goodbye(id);
        Ok(Response::new(pb::GoodbyeReply {}))
    }
}

/// The status service over the engine (live figures) and the store (everything committed).
#[derive(Debug, Clone)]
pub struct StatusApi {
    engine: Engine,
    store: Store,
}

fn elite_to_proto(e: EliteRecord, include_genome: bool) -> pb::Elite {
    pb::Elite {
        cell: e.cell,
        fitness: e.fitness,
        descriptor: f32s_to_bytes(&e.descriptor),
        genome: if include_genome {
            f32s_to_bytes(&e.genome)
        } else {
            Vec::new()
        },
        reached_goal: e.reached_goal,
        generation: e.generation,
    }
}

impl StatusApi {
    fn run_or_served(&self, run_id: String) -> Result<String, Status> {
        if !run_id.is_empty() {
            return Ok(run_id);
        }
        self.engine.served_run().map(|r| r.0).ok_or_else(|| {
            Status::failed_precondition("no run is being served; name one with run_id")
        })
    }

    async fn report_for(&self, run_id: &str) -> Result<StatusReport, Status> {
        if let Some(live) = self.engine.status()
            && live.run_id == run_id
        {
            return Ok(live);
        }
        let summary = self.store.run_summary(run_id).await.map_err(store_status)?;
        Ok(StatusReport::from_summary(&summary, unix_ms()))
    }
}

type EliteStream = Pin<Box<dyn Stream<Item = Result<pb::Elite, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl StatusService for StatusApi {
    async fn list_runs(
        &self,
        _: Request<pb::ListRunsRequest>,
    ) -> Result<Response<pb::ListRunsReply>, Status> {
        let runs = self.store.list_runs().await.map_err(store_status)?;
        let mut out = Vec::with_capacity(runs.len());
        for r in runs {
            out.push(self.report_for(&r.run_id).await?.into());
        }
        Ok(Response::new(pb::ListRunsReply { runs: out }))
    }

    async fn get_run_status(
        &self,
        request: Request<pb::GetRunStatusRequest>,
    ) -> Result<Response<pb::RunStatus>, Status> {
        let run_id = self.run_or_served(request.into_inner().run_id)?;
        Ok(Response::new(self.report_for(&run_id).await?.into()))
    }

    type StreamElitesStream = EliteStream;

    async fn stream_elites(
        &self,
        request: Request<pb::StreamElitesRequest>,
    ) -> Result<Response<Self::StreamElitesStream>, Status> {
        let r = request.into_inner();
        let run_id = self.run_or_served(r.run_id)?;
        let elites = self.store.elites(&run_id).await.map_err(store_status)?;
        let include = r.include_genome;
        let stream = tokio_stream::iter(
            elites
                .into_iter()
                .map(move |e| Ok(elite_to_proto(e, include))),
        );
        Ok(Response::new(Box::pin(stream)))
    }

    async fn get_elite(
        &self,
        request: Request<pb::GetEliteRequest>,
    ) -> Result<Response<pb::Elite>, Status> {
        let r = request.into_inner();
        let run_id = self.run_or_served(r.run_id)?;
        let elite = self
            .store
            .elite(&run_id, r.cell)
            .await
            .map_err(store_status)?;
        elite
            .map(|e| Response::new(elite_to_proto(e, true)))
            .ok_or_else(|| {
                Status::not_found(format!(
                    "cell {} of run {} holds no elite",
                    r.cell,
                    quoted_id(&run_id)
                ))
            })
    }
}

/// Serves the worker and status services, health checking and reflection on a bound
/// listener until `shutdown` resolves. Messages are limited to the engine's
/// [`WireLimits`]: requests to `max_request_bytes`, replies to `max_reply_bytes`.
pub fn serve(
    listener: tokio::net::TcpListener,
    engine: Engine,
    store: Store,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<impl Future<Output = Result<(), tonic::transport::Error>>, ServeError> {
    let WireLimits {
        max_request_bytes,
        max_reply_bytes,
        ..
    } = engine.wire_limits();
    let (health_reporter, health) = tonic_health::server::health_reporter();
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let worker = WorkerServiceServer::new(WorkerApi {
        engine: engine.clone(),
    })
    .max_decoding_message_size(max_request_bytes)
    .max_encoding_message_size(max_reply_bytes);
    let status = StatusServiceServer::new(StatusApi { engine, store })
        .max_encoding_message_size(max_reply_bytes);
    Ok(async move {
        health_reporter
            .set_serving::<WorkerServiceServer<WorkerApi>>()
            .await;
        health_reporter
            .set_serving::<StatusServiceServer<StatusApi>>()
            .await;
        tonic::transport::Server::builder()
            .tcp_nodelay(true)
            .add_service(health)
            .add_service(reflection)
            .add_service(worker)
            .add_service(status)
            .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
            .await
    })
}

/// The gRPC server could not be built.
#[derive(Debug, thiserror::Error)]
#[error("cannot build the gRPC server: {0}")]
pub struct ServeError(#[from] tonic_reflection::server::Error);

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::evaluation::{EvaluationSpec, Evaluator};
    use elites_common::policy::init_genome;
    use elites_common::rollout::Episode;
    use elites_common::seed::{self, mix64};
    use elites_common::transition::TransitionLayout;
    use prost::Message;

    /// Uniform in `[-scale, scale)`, from a SplitMix64 stream.
    fn uniform(state: &mut u64, scale: f32) -> f32 {
        *state = mix64(*state);
        ((*state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
    }

    /// Uniform in `0..n`, from a SplitMix64 stream.
    fn below(state: &mut u64, n: u64) -> usize {
        *state = mix64(*state);
        (*state % n) as usize
    }

    /// A random episode of the given shapes: random length and values, its last step
    /// terminal or not at random.
    fn random_episode(state: &mut u64, obs_dim: usize, action_dim: usize) -> Episode {
        let len = below(state, 40);
        let done = below(state, 2) == 1;
        let mut v = |n: usize, scale: f32| (0..n).map(|_| uniform(state, scale)).collect();
        Episode {
            obs_dim,
            action_dim,
            feet: 0,
            observations: v(len * obs_dim, 1e3),
            actions: v(len * action_dim, 1.0),
            rewards: v(len, 10.0),
            dones: (0..len).map(|t| done && t + 1 == len).collect(),
            feet_contact: Vec::new(),
            final_observation: v(obs_dim, 1e3),
            final_position: None,
            reached_goal: None,
        }
    }

    fn result(evaluation: Evaluation) -> WorkResult {
        WorkResult {
            run_id: RunId("r".into()),
            task: TaskId {
                generation: 3,
                index: 7,
            },
            attempt: 1,
            outcome: Outcome::Evaluated(evaluation),
        }
    }

    /// Worker encoding -> protobuf bytes -> coordinator decoding.
    fn over_the_wire(r: WorkResult) -> Result<WorkResult, Status> {
        let bytes = elites_worker::grpc::result_to_proto(r).encode_to_vec();
        result_from_proto(pb::TaskResult::decode(bytes.as_slice()).unwrap())
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn random_episodes_round_trip_through_the_wire() {
        let mut state = 0x5eed;
        for case in 0..200 {
            let (obs_dim, action_dim) = (1 + below(&mut state, 6), 1 + below(&mut state, 4));
            let n = 1 + below(&mut state, 3);
            let episodes: Vec<Episode> = (0..n)
                .map(|_| random_episode(&mut state, obs_dim, action_dim))
                .collect();
            let layout = TransitionLayout::new(obs_dim, action_dim);
            let mut data = Vec::new();
            for ep in &episodes {
                layout.pack_episode(ep, &mut data);
            }
            let steps: usize = episodes.iter().map(Episode::len).sum();
            let sent = Evaluation {
                fitness: uniform(&mut state, 100.0),
                descriptor: vec![0.25, -0.5],
                reached_goal: Some(case % 2 == 0),
                steps: steps as u32,
                transitions: data,
            };
            let back = over_the_wire(result(sent.clone())).unwrap();
            let Outcome::Evaluated(got) = back.outcome else {
                panic!("expected an evaluation");
            };
            assert_eq!(
                bits(&got.transitions),
                bits(&sent.transitions),
                "case {case}"
            );
            assert_eq!(got, sent);
            layout
                .validate(&got.transitions, got.steps as usize)
                .unwrap();
            let mut rows = layout.iter_rows(&got.transitions);
            for ep in &episodes {
                for t in 0..ep.len() {
                    let row = rows.next().unwrap();
                    assert_eq!(layout.obs(row), ep.observation(t));
                    assert_eq!(layout.action(row), ep.action(t));
                    assert_eq!(layout.reward(row), ep.rewards[t]);
                    assert_eq!(layout.next_obs(row), ep.next_observation(t));
                    assert_eq!(layout.terminal(row), ep.dones[t]);
                }
            }
            assert!(rows.next().is_none());
        }
    }

    #[test]
    fn real_evaluations_round_trip_through_the_wire() {
        let spec = EvaluationSpec {
            episodes: 2,
            transitions: true,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let layout = spec.transition_layout().unwrap();
        let mut evaluator = Evaluator::new(&spec, None).unwrap();
        for s in 0..4 {
            let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(s));
            let sent = evaluator.evaluate(&genome, s).unwrap();
            let Outcome::Evaluated(got) = over_the_wire(result(sent.clone())).unwrap().outcome
            else {
                panic!("expected an evaluation");
            };
            assert_eq!(got, sent);
            layout
                .validate(&got.transitions, got.steps as usize)
                .unwrap();
        }
    }

    #[test]
    fn evaluations_without_transitions_send_none() {
        let sent = Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5],
            reached_goal: None,
            steps: 10,
            transitions: Vec::new(),
        };
        let proto = elites_worker::grpc::result_to_proto(result(sent.clone()));
        let Some(WireOutcome::Evaluation(e)) = &proto.outcome else {
            panic!("expected an evaluation");
        };
        assert!(e.transitions.is_empty());
        assert_eq!(
            over_the_wire(result(sent.clone())).unwrap().outcome,
            Outcome::Evaluated(sent)
        );
    }

    #[test]
    fn transitions_of_partial_floats_are_refused() {
        let mut proto = elites_worker::grpc::result_to_proto(result(Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5],
            reached_goal: None,
            steps: 1,
            transitions: vec![0.0; 8],
        }));
        if let Some(WireOutcome::Evaluation(e)) = proto.outcome.as_mut() {
            e.transitions.pop();
        }
        let err = result_from_proto(proto).unwrap_err();
        assert_eq!(err.code(), tonic::Code::InvalidArgument);
        assert!(
            err.message().contains("transitions of 31 bytes"),
            "{}",
            err.message()
        );
    }
}
