//! The gRPC task source: a remote coordinator's `elites.v1.WorkerService`.
//!
//! Message sizes: the coordinator tells at registration the largest request it accepts
//! and the largest reply it sends (both sized from its run's spec). This source accepts
//! replies up to that size and splits reports into requests below it; a single result
//! too large to send is replaced by a failure saying so, which the coordinator counts
//! toward the task's retry limit, so that the run stops with that message instead of
//! retrying forever.

use crate::source::{PollOutcome, Registration, SourceError, TaskSource};
use elites_common::ids::WorkerId;
use elites_common::task::{SpecBundle, Verdict, WorkResult, WorkTask};
use elites_proto::PROTOCOL_VERSION;
use elites_proto::convert::{spec_from_proto, verdicts_from_proto};
use elites_proto::v1::worker_service_client::WorkerServiceClient;
use elites_proto::v1::{self as pb, task_result::Outcome as WireOutcome};
use prost::Message;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Status};

/// gRPC's default message limit, used until the coordinator tells its own.
const DEFAULT_LIMIT: usize = 4 << 20;

/// Bytes of a report request besides its results (worker id, version, framing).
const REQUEST_OVERHEAD: usize = 1024;

/// The message limits in force, as the coordinator told them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Limits {
    /// Largest request the coordinator accepts.
    request: usize,
    /// Largest reply the coordinator sends (and this worker accepts).
    reply: usize,
}

/// A coordinator reached over gRPC. Cheap to clone; reconnects by itself.
#[derive(Debug, Clone)]
pub struct GrpcSource {
    channel: Channel,
    hostname: String,
    limits: Arc<Mutex<Limits>>,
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
            channel: endpoint.connect_lazy(),
            hostname,
            limits: Arc::new(Mutex::new(Limits {
                request: DEFAULT_LIMIT,
                reply: DEFAULT_LIMIT,
            })),
        })
    }

    fn limits(&self) -> Limits {
        *self.limits.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A client with the limits in force.
    fn client(&self) -> WorkerServiceClient<Channel> {
        let limits = self.limits();
        WorkerServiceClient::new(self.channel.clone())
            .max_decoding_message_size(limits.reply)
            .max_encoding_message_size(limits.request)
    }

    /// Sends one report request holding `results`; a request the coordinator refuses as
    /// a whole (every result rejected) gives a rejection verdict for each.
    async fn send(
        &self,
        worker: WorkerId,
        results: Vec<pb::TaskResult>,
    ) -> Result<Vec<Verdict>, SourceError> {
        let n = results.len();
        let reply = self
            .client()
            .report_results(pb::ReportRequest {
                worker_id: worker.0,
                protocol_version: PROTOCOL_VERSION,
                results,
            })
            .await;
        let reply = match reply {
            Ok(r) => r.into_inner(),
            Err(s)
                if matches!(s.code(), Code::InvalidArgument | Code::NotFound)
                    && !is_unknown_worker(&s) =>
            {
                return Ok(vec![Verdict::Rejected(s.message().to_string()); n]);
            }
            Err(s) => {
                return Err(map_status(
                    &s,
                    Some(worker),
                    Direction::Request(self.limits()),
                ));
            }
        };
        Ok(verdicts_from_proto(reply))
    }
}

/// Which way a message too large for its limit was going.
#[derive(Debug, Clone, Copy)]
enum Direction {
    /// A request of this worker, against the coordinator's limit.
    Request(Limits),
    /// A reply of the coordinator, against this worker's limit.
    Reply(Limits),
    /// A call whose messages are small.
    Small,
}

fn is_unknown_worker(status: &Status) -> bool {
    status.code() == Code::NotFound && status.message().starts_with("unknown worker")
}

fn map_status(status: &Status, worker: Option<WorkerId>, direction: Direction) -> SourceError {
    let too_large =
        status.code() == Code::OutOfRange && status.message().contains("message length too large");
    match status.code() {
        _ if too_large => SourceError::TooLarge(match direction {
            Direction::Request(l) => format!(
                "a request exceeded the coordinator's limit of {} bytes per message: {}",
                l.request,
                status.message()
            ),
            Direction::Reply(l) => format!(
                "a reply of the coordinator exceeded this worker's limit of {} bytes per \
                 message (the limit the coordinator announced at registration): {}",
                l.reply,
                status.message()
            ),
            Direction::Small => format!("message too large: {}", status.message()),
        }),
        Code::FailedPrecondition => SourceError::VersionMismatch(status.message().to_string()),
        Code::NotFound if worker.is_some() && is_unknown_worker(status) => {
            SourceError::UnknownWorker(worker.unwrap_or(WorkerId(0)))
        }
        Code::InvalidArgument | Code::NotFound | Code::OutOfRange => {
            SourceError::Rejected(status.message().to_string())
        }
        _ => SourceError::Unavailable(format!("{}: {}", status.code(), status.message())),
    }
}

/// Bytes `result` adds to a report request (the field's tag and length included).
fn wire_len(result: &pb::TaskResult) -> usize {
    let len = result.encoded_len();
    len + prost::length_delimiter_len(len) + 1
}

/// Groups `results` into report requests of at most `limit` bytes, in order. A result
/// that alone exceeds the limit is replaced by a failure saying so.
fn split_report(results: Vec<WorkResult>, limit: usize) -> Vec<Vec<pb::TaskResult>> {
    let budget = limit.saturating_sub(REQUEST_OVERHEAD);
    let mut requests = Vec::new();
    let mut current = Vec::new();
    let mut size = 0;
    for r in results {
        let task = r.task;
        let mut wire = pb::TaskResult::from(r);
        let mut len = wire_len(&wire);
        if len > budget {
            let message = format!(
                "the result of task {task} takes {len} bytes, above the coordinator's limit of \
                 {limit} bytes per message; it cannot be reported"
            );
            tracing::error!("{message}");
            wire.outcome = Some(WireOutcome::Error(message));
            len = wire_len(&wire);
        }
        if size + len > budget && !current.is_empty() {
            requests.push(std::mem::take(&mut current));
            size = 0;
        }
        size += len;
        current.push(wire);
    }
    if !current.is_empty() {
        requests.push(current);
    }
    requests
}

/// A limit from a registration reply: 0 (a coordinator that does not say) keeps the default.
fn told_limit(bytes: u64) -> usize {
    if bytes == 0 {
        DEFAULT_LIMIT
    } else {
        usize::try_from(bytes).unwrap_or(usize::MAX)
    }
}

impl TaskSource for GrpcSource {
    async fn register(&self, threads: u32) -> Result<Registration, SourceError> {
        let reply = self
            .client()
            .register(pb::RegisterRequest {
                protocol_version: PROTOCOL_VERSION,
                hostname: self.hostname.clone(),
                threads,
            })
            .await
            .map_err(|s| map_status(&s, None, Direction::Small))?
            .into_inner();
        let limits = Limits {
            request: told_limit(reply.max_request_bytes),
            reply: told_limit(reply.max_reply_bytes),
        };
        *self.limits.lock().unwrap_or_else(|e| e.into_inner()) = limits;
        Ok(Registration {
            worker_id: WorkerId(reply.worker_id),
            heartbeat: Duration::from_millis(u64::from(reply.heartbeat_interval_ms.max(1))),
            max_leases: (reply.max_leases > 0).then_some(reply.max_leases),
        })
    }

    async fn poll(&self, worker: WorkerId, free_slots: u32) -> Result<PollOutcome, SourceError> {
        let reply = self
            .client()
            .poll_work(pb::PollRequest {
                worker_id: worker.0,
                protocol_version: PROTOCOL_VERSION,
                free_slots,
            })
            .await
            .map_err(|s| map_status(&s, Some(worker), Direction::Reply(self.limits())))?
            .into_inner();
        let tasks = reply
            .tasks
            .into_iter()
            .map(WorkTask::try_from)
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
        let mut verdicts = Vec::with_capacity(results.len());
        for request in split_report(results, self.limits().request) {
            verdicts.extend(self.send(worker, request).await?);
        }
        Ok(verdicts)
    }

    async fn spec(&self, hash: &str) -> Result<SpecBundle, SourceError> {
        let reply = self
            .client()
            .get_evaluation_spec(pb::GetEvaluationSpecRequest {
                spec_hash: hash.to_string(),
            })
            .await
            .map_err(|s| map_status(&s, None, Direction::Reply(self.limits())))?
            .into_inner();
        Ok(spec_from_proto(hash, reply)?)
    }

    async fn goodbye(&self, worker: WorkerId) -> Result<(), SourceError> {
        self.client()
            .goodbye(pb::GoodbyeRequest {
                worker_id: worker.0,
            })
            .await
            .map_err(|s| map_status(&s, Some(worker), Direction::Small))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::evaluation::Evaluation;
    use elites_common::ids::{RunId, TaskId};
    use elites_common::task::Outcome;

    /// Task `index` of generation 0 evaluated with `floats` transition values.
    fn big_result(index: u32, floats: usize) -> WorkResult {
        let evaluation = Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5; 2],
            projected: Vec::new(),
            reached_goal: None,
            steps: 1,
            transitions: vec![0.25; floats],
        };
        let task = TaskId {
            generation: 0,
            index,
        };
        WorkResult {
            run_id: RunId("r".into()),
            task,
            attempt: 1,
            outcome: Outcome::Evaluated(evaluation),
        }
    }

    #[test]
    fn reports_are_split_below_the_coordinator_limit_in_order() {
        let limit = 10 << 20;
        // Eight results of about 4.8 MB: two per request.
        let results: Vec<WorkResult> = (0..8).map(|i| big_result(i, 1_200_000)).collect();
        let requests = split_report(results, limit);
        assert_eq!(requests.len(), 4);
        let mut order = Vec::new();
        for r in &requests {
            let request = pb::ReportRequest {
                worker_id: 1,
                protocol_version: PROTOCOL_VERSION,
                results: r.clone(),
            };
            assert!(request.encoded_len() <= limit);
            order.extend(r.iter().map(|t| t.index));
        }
        assert_eq!(order, (0..8).collect::<Vec<_>>());
    }

    #[test]
    fn a_result_above_the_limit_becomes_a_failure_naming_the_limit() {
        let results = vec![
            big_result(0, 10),
            big_result(1, 3_000_000),
            big_result(2, 10),
        ];
        let requests = split_report(results, 4 << 20);
        let all: Vec<&pb::TaskResult> = requests.iter().flatten().collect();
        assert_eq!(all.len(), 3);
        let Some(WireOutcome::Error(m)) = &all[1].outcome else {
            panic!("expected a failure, got {:?}", all[1].outcome);
        };
        assert!(
            m.contains("above the coordinator's limit of 4194304 bytes"),
            "{m}"
        );
        assert!(matches!(all[0].outcome, Some(WireOutcome::Evaluation(_))));
    }
}
