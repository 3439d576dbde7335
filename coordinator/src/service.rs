//! gRPC adapters: decode the message, call the engine or the store, encode the reply.
//! Prost types stop here.

use crate::driver::unix_ms;
use crate::engine::{Engine, EngineError};
use crate::status::{StatusReport, report_from_summary};
use crate::storage::{EliteRecord, Store, StoreError};
use crate::untrusted::quoted_id;
use crate::wire_limits::WireLimits;
use elites_common::archive::Elite;
use elites_common::ids::{CellIndex, WorkerId};
use elites_common::task::WorkResult;
use elites_proto::PROTOCOL_VERSION;
use elites_proto::convert::{elite_to_proto, task_to_proto, verdicts_to_proto};
use elites_proto::v1 as pb;
use elites_proto::v1::status_service_server::{StatusService, StatusServiceServer};
use elites_proto::v1::worker_service_server::{WorkerService, WorkerServiceServer};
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
                .map(|t| task_to_proto(t, lease_ms))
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
            .map(WorkResult::try_from)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| Status::invalid_argument(e.to_string()))?;
        let verdicts = self
            .engine
            .report(WorkerId(r.worker_id), results)
            .map_err(engine_status)?;
        Ok(Response::new(verdicts_to_proto(verdicts)))
    }

    async fn get_evaluation_spec(
        &self,
        request: Request<pb::GetEvaluationSpecRequest>,
    ) -> Result<Response<pb::EvaluationSpec>, Status> {
        let hash = request.into_inner().spec_hash;
        let spec = self.engine.spec(&hash).ok_or_else(|| {
            Status::not_found(format!("unknown evaluation spec {}", quoted_id(&hash)))
        })?;
        Ok(Response::new(pb::EvaluationSpec::from(spec.as_ref())))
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

/// The wire form of a stored elite, with its genome only when `include_genome`; the
/// record's vectors move into the archive's [`Elite`], they are not copied.
fn stored_elite_to_proto(e: EliteRecord, include_genome: bool) -> pb::Elite {
    let elite = Elite {
        genome: e.genome,
        fitness: e.fitness,
        descriptor: e.descriptor,
        projected: e.projected.unwrap_or_default(),
        reached_goal: e.reached_goal,
        generation: e.generation,
    };
    elite_to_proto(CellIndex(e.cell), elite, include_genome)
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
        if let Some(live) = self.engine.status(run_id) {
            return Ok(live);
        }
        let summary = self.store.run_summary(run_id).await.map_err(store_status)?;
        Ok(report_from_summary(&summary, unix_ms()))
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
                .map(move |e| Ok(stored_elite_to_proto(e, include))),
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
            .map(|e| Response::new(stored_elite_to_proto(e, true)))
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
