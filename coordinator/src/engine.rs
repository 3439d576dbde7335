//! The engine: the one owner of the lease table and of the generations in progress.
//!
//! Services and the in-process source are thin adapters over [`Engine`]; the
//! generation loop of each served run ([`crate::driver`]) hands it a batch of tasks and
//! waits for all of their results. An engine serves any number of runs at once (a study
//! runs several on one set of workers), each with at most one generation in progress
//! in a lane of its own; workers take tasks of whichever generation began first.
//! Results are kept per run and task index and handed back in task order, so nothing
//! about arrival order, worker count, timing or the other runs reaches an archive.
//!
//! What a reported result becomes:
//! - a valid evaluation, or a policy failure (the worker evaluated honestly, and the
//!   policy made the result invalid), is the task's result;
//! - a result that fails the checks (wrong shape, non-finite, out of the environment's
//!   bounds) is rejected and counts as a failure of its attempt, like a failure the worker
//!   reports; the report's other results are applied all the same;
//! - a task that fails `max_failures` times ends the generation with an error, which
//!   stops the run (it is never left waiting).
//!
//! Text from workers (host names, error messages) is logged bounded and escaped, at most
//! [`crate::log_limit::LINES_PER_WINDOW`] lines per peer and window.

use crate::log_limit::{Admit, LogLimiter};
use crate::status::StatusReport;
use crate::untrusted::{MAX_HOSTNAME_CHARS, MAX_MESSAGE_CHARS, quoted_id, shown};
use crate::wire_limits::WireLimits;
use elites_common::evaluation::Evaluation;
use elites_common::evaluation_bounds::EvaluationBounds;
use elites_common::ids::{RunId, TaskId, WorkerId};
use elites_common::lease::{Completion, FailureOutcome, Lane, LeaseConfig, LeaseTable};
use elites_common::task::{Outcome, SpecBundle, Verdict, WorkResult, WorkTask};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// Errors of engine calls made on behalf of workers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    /// The worker id is not registered (the coordinator restarted or lost it).
    #[error("unknown worker {0}: register again")]
    UnknownWorker(WorkerId),
    /// The coordinator serves as many workers as it may.
    #[error("{0}")]
    TooManyWorkers(#[from] elites_common::lease::TooManyWorkers),
    /// The result names a run this coordinator does not serve.
    #[error("unknown run {}", quoted_id(.0))]
    UnknownRun(String),
    /// The result names a task that does not exist.
    #[error("unknown task {task} of run {}", quoted_id(.run))]
    UnknownTask { run: String, task: TaskId },
    /// The result is malformed.
    #[error("invalid result for task {task}: {reason}")]
    InvalidResult { task: TaskId, reason: String },
}

/// Engine timing and limits.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    /// Lease and worker timeouts, retry limit, leases per worker, workers.
    pub lease: LeaseConfig,
    /// How often a busy worker must poll.
    pub heartbeat: Duration,
    /// How long a poll with free slots waits for tasks before returning empty.
    pub long_poll: Duration,
    /// Message-size limits of the served run (tasks per poll reply among them).
    pub wire: WireLimits,
}

/// The tasks of one generation, in task order.
#[derive(Debug, Clone)]
pub struct GenerationTasks {
    /// The run.
    pub run_id: RunId,
    /// The generation.
    pub generation: u64,
    /// Content hash of the evaluation spec.
    pub spec_hash: String,
    /// Length every result's descriptor must have.
    pub descriptor_dim: usize,
    /// Genome of each task.
    pub genomes: Vec<Arc<[f32]>>,
    /// Seed of each task.
    pub seeds: Vec<u64>,
}

/// The result of one task of a complete generation.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskOutput {
    /// A valid evaluation.
    Evaluated(Evaluation),
    /// The policy made the evaluation invalid; the reason, as the worker gave it.
    PolicyFailed(String),
}

struct Generation {
    tasks: GenerationTasks,
    /// What an honest evaluation of the generation's spec can be; `None` only when the
    /// bounds could not be built (the generation then fails).
    bounds: Option<Arc<EvaluationBounds>>,
    results: Vec<Option<TaskOutput>>,
}

/// What the engine knows of a registered worker, for its log lines.
struct WorkerInfo {
    /// The peer it registered from (an address, or `local`), the key of log limiting.
    peer: String,
    /// Its host name as it gave it, escaped and bounded.
    hostname: String,
}

/// A run the engine serves.
struct ServedRun {
    lane: Lane,
    /// Its generation in progress.
    current: Option<Generation>,
    /// Why its generation in progress failed, once it did.
    failure: Option<String>,
    /// Its status as its driver last published it.
    status: Option<StatusReport>,
}

struct State {
    lease: LeaseTable,
    next_worker: u64,
    workers: HashMap<WorkerId, WorkerInfo>,
    specs: HashMap<String, Arc<SpecBundle>>,
    bounds: HashMap<String, Arc<EvaluationBounds>>,
    runs: BTreeMap<RunId, ServedRun>,
    /// The run of each lane in use.
    lanes: HashMap<Lane, RunId>,
    next_lane: u32,
    /// Runs served earlier and retired: their late results are stale, not unknown.
    retired: HashSet<RunId>,
    /// The run served most recently, the default of status queries.
    last_served: Option<RunId>,
    log_limit: LogLimiter,
}

struct Shared {
    state: Mutex<State>,
    work: Notify,
    progress: Notify,
    epoch: Instant,
    worker_epoch: u64,
    options: EngineOptions,
}

/// Handle on the engine; cheap to clone.
#[derive(Clone)]
pub struct Engine {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine").finish_non_exhaustive()
    }
}

/// What the generation loop learns when it checks on its generation.
#[derive(Debug)]
pub enum GenerationState {
    /// Still waiting for results.
    Waiting,
    /// Every result is in, in task order.
    Complete(Vec<TaskOutput>),
    /// A task failed on workers too many times.
    Failed(String),
}

/// The peer name of embedded workers.
pub const LOCAL_PEER: &str = "local";

/// Longest wait between two expiry checks of leases and workers while a generation runs.
pub const EXPIRY_CHECK: Duration = Duration::from_millis(200);

impl State {
    /// Logs a warning about `worker`, rate-limited per peer.
    fn warn(&mut self, worker: WorkerId, now_ms: u64, message: std::fmt::Arguments<'_>) {
        let (peer, host) = self
            .workers
            .get(&worker)
            .map_or(("unknown", ""), |w| (w.peer.as_str(), w.hostname.as_str()));
        match self.log_limit.admit(peer, now_ms) {
            Admit::Log { suppressed: 0 } => {
                tracing::warn!(%worker, peer, host, "{message}");
            }
            Admit::Log { suppressed } => {
                tracing::warn!(%worker, peer, host, suppressed, "{message} (and {suppressed} more lines of this peer suppressed)");
            }
            Admit::Drop => {}
        }
    }

    /// Counts a failure of (`task`, `attempt`) of `lane` held by `worker`; a task past its
    /// retry limit fails the lane's generation with `message` as the last error.
    fn fail_attempt(
        &mut self,
        worker: WorkerId,
        (lane, task): (Lane, TaskId),
        attempt: u32,
        now_ms: u64,
        message: &str,
    ) -> FailureOutcome {
        let outcome = self.lease.fail(worker, (lane, task), attempt, now_ms);
        let message = shown(message, MAX_MESSAGE_CHARS);
        match outcome {
            FailureOutcome::Retried { failures } => {
                self.warn(
                    worker,
                    now_ms,
                    format_args!("task {task} failed on worker ({failures} so far): {message}"),
                );
            }
            FailureOutcome::Exhausted => {
                let host = self
                    .workers
                    .get(&worker)
                    .map_or_else(String::new, |w| format!(" ({} {})", w.peer, w.hostname));
                let max_failures = self.lease.config().max_failures;
                let run = self.lanes.get(&lane).and_then(|r| self.runs.get_mut(r));
                if let Some(run) = run {
                    run.failure.get_or_insert_with(|| {
                        format!(
                            "task {task} failed {max_failures} times; the last failure, from worker {worker}{host}: {message}"
                        )
                    });
                }
            }
            FailureOutcome::Stale => {}
        }
        outcome
    }
}

impl Engine {
    /// A new engine serving no run yet.
    pub fn new(options: EngineOptions) -> Self {
        let mut random = [0u8; 4];
        // Worker ids carry a per-process epoch so that ids of a previous coordinator
        // process are never mistaken for new ones after a restart.
        let _ = getrandom::fill(&mut random);
        let worker_epoch = u64::from(u32::from_le_bytes(random)) << 32;
        Self {
            shared: Arc::new(Shared {
                state: Mutex::new(State {
                    lease: LeaseTable::new(options.lease.clone()),
                    next_worker: 1,
                    workers: HashMap::new(),
                    specs: HashMap::new(),
                    bounds: HashMap::new(),
                    runs: BTreeMap::new(),
                    lanes: HashMap::new(),
                    next_lane: 0,
                    retired: HashSet::new(),
                    last_served: None,
                    log_limit: LogLimiter::new(),
                }),
                work: Notify::new(),
                progress: Notify::new(),
                epoch: Instant::now(),
                worker_epoch,
                options,
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.shared.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn now_ms(&self) -> u64 {
        self.shared.epoch.elapsed().as_millis() as u64
    }

    /// The heartbeat interval workers are told.
    pub fn heartbeat(&self) -> Duration {
        self.shared.options.heartbeat
    }

    /// How long a lease lasts.
    pub fn lease_timeout(&self) -> Duration {
        Duration::from_millis(self.shared.options.lease.lease_timeout_ms)
    }

    /// The message-size limits workers are told.
    pub fn wire_limits(&self) -> WireLimits {
        self.shared.options.wire
    }

    /// Most leases one worker holds at once.
    pub fn max_leases_per_worker(&self) -> u32 {
        self.shared.options.lease.max_leases_per_worker
    }

    /// Makes `spec` available to workers by its hash and serves `run` (it may then
    /// begin generations); serving a served run again only updates its spec.
    pub fn serve_run(&self, run: RunId, spec: Arc<SpecBundle>) {
        let mut s = self.lock();
        s.specs.insert(spec.hash.clone(), spec);
        s.retired.remove(&run);
        if !s.runs.contains_key(&run) {
            let lane = Lane(s.next_lane);
            s.next_lane += 1;
            s.lanes.insert(lane, run.clone());
            s.runs.insert(
                run.clone(),
                ServedRun {
                    lane,
                    current: None,
                    failure: None,
                    status: None,
                },
            );
        }
        s.last_served = Some(run);
    }

    /// Stops serving `run` (finished, or stopped): its generation in progress ends, and
    /// results reported for it later are stale.
    pub fn retire_run(&self, run: &RunId) {
        let mut s = self.lock();
        if let Some(served) = s.runs.remove(run) {
            s.lease.end_generation(served.lane);
            s.lanes.remove(&served.lane);
            s.retired.insert(run.clone());
        }
    }

    /// The run served most recently, if it is still served.
    pub fn served_run(&self) -> Option<RunId> {
        let s = self.lock();
        s.last_served.clone().filter(|r| s.runs.contains_key(r))
    }

    /// Every run being served, in id order.
    pub fn served_runs(&self) -> Vec<RunId> {
        self.lock().runs.keys().cloned().collect()
    }

    /// Registers a worker from `peer` (its address, or [`LOCAL_PEER`]) that calls itself
    /// `hostname`; refused past `max_workers`.
    pub fn register(&self, peer: &str, hostname: &str) -> Result<WorkerId, EngineError> {
        let now = self.now_ms();
        let mut s = self.lock();
        let id = WorkerId(self.shared.worker_epoch | s.next_worker);
        s.lease.register(id, now)?;
        s.next_worker += 1;
        let info = WorkerInfo {
            peer: shown(peer, MAX_HOSTNAME_CHARS),
            hostname: shown(hostname, MAX_HOSTNAME_CHARS),
        };
        if info.peer != LOCAL_PEER
            && matches!(s.log_limit.admit(&info.peer, now), Admit::Log { .. })
        {
            tracing::info!(worker = %id, peer = %info.peer, host = %info.hostname, "worker registered");
        }
        s.workers.insert(id, info);
        Ok(id)
    }

    /// Forgets a worker that says goodbye; its leases go back to pending.
    pub fn goodbye(&self, worker: WorkerId) {
        let mut s = self.lock();
        let returned = s.lease.remove_worker(worker);
        let info = s.workers.remove(&worker);
        drop(s);
        if let Some(info) = info
            && info.peer != LOCAL_PEER
        {
            tracing::info!(%worker, peer = %info.peer, tasks = returned.len(), "worker said goodbye");
        }
        if !returned.is_empty() {
            self.shared.work.notify_waiters();
        }
    }

    /// Workers that polled and were heard from within the worker timeout.
    pub fn connected_workers(&self) -> usize {
        self.lock().lease.connected_workers()
    }

    /// The evaluation spec with content hash `hash`.
    pub fn spec(&self, hash: &str) -> Option<Arc<SpecBundle>> {
        self.lock().specs.get(hash).cloned()
    }

    /// A poll: up to `free_slots` tasks (fewer if the worker's lease cap or the reply's
    /// size limit says so). With free slots and nothing pending, waits up to the
    /// long-poll time for tasks to appear.
    pub async fn poll(
        &self,
        worker: WorkerId,
        free_slots: u32,
    ) -> Result<Vec<WorkTask>, EngineError> {
        let deadline = tokio::time::Instant::now() + self.shared.options.long_poll;
        let free_slots = free_slots.min(self.shared.options.wire.max_tasks_per_reply);
        loop {
            let notified = self.shared.work.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            {
                let now = self.now_ms();
                let mut s = self.lock();
                if !s.lease.knows(worker) {
                    return Err(EngineError::UnknownWorker(worker));
                }
                let leases = s.lease.poll(worker, free_slots, now);
                if !leases.is_empty() {
                    let s = &*s;
                    return Ok(leases
                        .into_iter()
                        .filter_map(|l| {
                            let run = s.runs.get(s.lanes.get(&l.lane)?)?;
                            let t = &run.current.as_ref()?.tasks;
                            let i = l.task.index as usize;
                            Some(WorkTask {
                                run_id: t.run_id.clone(),
                                task: l.task,
                                attempt: l.attempt,
                                spec_hash: t.spec_hash.clone(),
                                genome: Arc::clone(&t.genomes[i]),
                                seed: t.seeds[i],
                            })
                        })
                        .collect());
                }
                if free_slots == 0 {
                    return Ok(Vec::new());
                }
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                return Ok(Vec::new());
            }
        }
    }

    /// Results reported by `worker`, one verdict each, in order.
    ///
    /// Each result is checked on its own: a rejected one counts as a failure of its
    /// attempt and does not keep the others from being applied. A report none of whose
    /// results could be used (every one rejected) fails as a whole with the first
    /// rejection, so that a caller sending one bad result gets an error.
    pub fn report(
        &self,
        worker: WorkerId,
        results: Vec<WorkResult>,
    ) -> Result<Vec<Verdict>, EngineError> {
        let now = self.now_ms();
        let mut s = self.lock();
        if !s.lease.knows(worker) {
            // A worker of an earlier coordinator process, or one given up as lost: its
            // leases are gone; it must register again.
            return Err(EngineError::UnknownWorker(worker));
        }
        let state = &mut *s;
        let mut verdicts = Vec::with_capacity(results.len());
        let mut first_rejection = None;
        let mut requeued = false;
        for r in results {
            let (task, attempt) = (r.task, r.attempt);
            let lane = served_lane(state, &r.run_id);
            let verdict = match validate(state, &r) {
                Err(e) => {
                    if let EngineError::InvalidResult { task, reason } = &e
                        && let Some(lane) = lane
                        && state.lease.is_current(lane, *task, r.attempt)
                    {
                        let outcome =
                            state.fail_attempt(worker, (lane, *task), r.attempt, now, reason);
                        requeued |= matches!(outcome, FailureOutcome::Retried { .. });
                    } else {
                        state.warn(worker, now, format_args!("rejected result: {e}"));
                    }
                    let verdict = Verdict::Rejected(e.to_string());
                    first_rejection.get_or_insert(e);
                    verdict
                }
                // A result of a retired run: late.
                Ok(()) if lane.is_none() => Verdict::Stale,
                Ok(()) => match (lane, task_output(r.outcome)) {
                    (None, _) => Verdict::Stale,
                    (Some(lane), Ok(output)) => {
                        complete(state, worker, (lane, task, attempt), now, output)
                    }
                    (Some(lane), Err(message)) => {
                        match state.fail_attempt(worker, (lane, task), attempt, now, &message) {
                            FailureOutcome::Retried { .. } => {
                                requeued = true;
                                Verdict::Accepted
                            }
                            FailureOutcome::Exhausted => Verdict::Accepted,
                            FailureOutcome::Stale => Verdict::Stale,
                        }
                    }
                },
            };
            verdicts.push(verdict);
        }
        drop(s);
        if requeued {
            self.shared.work.notify_waiters();
        }
        self.shared.progress.notify_one();
        match first_rejection {
            Some(e) if verdicts.iter().all(|v| matches!(v, Verdict::Rejected(_))) => Err(e),
            _ => Ok(verdicts),
        }
    }

    /// Starts a generation of its run (which must be served, see [`Engine::serve_run`]):
    /// its tasks become pending.
    ///
    /// Evaluations are checked against the [`EvaluationBounds`] of the spec served under
    /// `tasks.spec_hash`: shape, finiteness and every range an honest evaluation stays
    /// in, transitions included.
    pub fn begin_generation(&self, tasks: GenerationTasks) {
        let n = tasks.genomes.len();
        let mut s = self.lock();
        let Some(lane) = s.runs.get(&tasks.run_id).map(|r| r.lane) else {
            tracing::error!(run = %tasks.run_id.0, "a generation of a run that is not served");
            return;
        };
        // Bounds cannot fail for a spec that passed validation; should they, the
        // generation fails instead of accepting results nobody can check.
        let (bounds, failure) = match s.bounds.get(&tasks.spec_hash) {
            Some(b) => (Some(Arc::clone(b)), None),
            None => match s
                .specs
                .get(&tasks.spec_hash)
                .map(|b| EvaluationBounds::new(&b.spec))
            {
                Some(Ok(b)) => {
                    let b = Arc::new(b);
                    s.bounds.insert(tasks.spec_hash.clone(), Arc::clone(&b));
                    (Some(b), None)
                }
                Some(Err(e)) => (
                    None,
                    Some(format!("cannot bound the evaluations of the spec: {e}")),
                ),
                None => (
                    None,
                    Some(format!(
                        "generation {} uses evaluation spec {}, which is not served",
                        tasks.generation, tasks.spec_hash
                    )),
                ),
            },
        };
        s.lease.begin_generation(lane, tasks.generation, n as u32);
        if let Some(run) = s.runs.get_mut(&tasks.run_id) {
            run.failure = failure;
            run.current = Some(Generation {
                tasks,
                bounds,
                results: vec![None; n],
            });
        }
        drop(s);
        self.shared.work.notify_waiters();
    }

    /// Ends the generation in progress of `run` (all later results of it are stale).
    pub fn end_generation(&self, run: &RunId) {
        let mut s = self.lock();
        let Some(served) = s.runs.get_mut(run) else {
            return;
        };
        served.current = None;
        let lane = served.lane;
        s.lease.end_generation(lane);
    }

    /// Expires leases and lost workers; call periodically.
    pub fn tick(&self) {
        let now = self.now_ms();
        let mut s = self.lock();
        let report = s.lease.tick(now);
        for w in &report.lost_workers {
            if let Some(info) = s.workers.remove(w)
                && matches!(s.log_limit.admit(&info.peer, now), Admit::Log { .. })
            {
                tracing::warn!(worker = %w, peer = %info.peer, host = %info.hostname, "worker lost (no poll within the worker timeout)");
            }
        }
        drop(s);
        if !report.expired.is_empty() {
            tracing::info!(
                tasks = report.expired.len(),
                "leases expired; tasks go back to pending"
            );
            self.shared.work.notify_waiters();
        }
    }

    /// Checks on the generation in progress of `run`; takes its results when complete.
    pub fn check_generation(&self, run: &RunId) -> GenerationState {
        let mut s = self.lock();
        let state = &mut *s;
        let Some(served) = state.runs.get_mut(run) else {
            return GenerationState::Failed(format!("run {} is not served", run.0));
        };
        if let Some(f) = served.failure.take() {
            return GenerationState::Failed(f);
        }
        if !state.lease.is_complete(served.lane) {
            return GenerationState::Waiting;
        }
        let Some(g) = served.current.as_mut() else {
            return GenerationState::Waiting;
        };
        let results: Option<Vec<TaskOutput>> = g.results.iter_mut().map(Option::take).collect();
        match results {
            Some(r) => GenerationState::Complete(r),
            None => GenerationState::Failed(format!(
                "generation {} ended with a task that has no result",
                g.tasks.generation
            )),
        }
    }

    /// Waits for the generation in progress of `run`: its results in task order once
    /// every task has one, or the reason it failed. Leases and lost workers expire
    /// meanwhile (every [`EXPIRY_CHECK`] at the latest).
    pub async fn generation_results(&self, run: &RunId) -> Result<Vec<TaskOutput>, String> {
        loop {
            match self.check_generation(run) {
                GenerationState::Complete(results) => return Ok(results),
                GenerationState::Failed(why) => return Err(why),
                GenerationState::Waiting => {}
            }
            self.wait_progress(EXPIRY_CHECK).await;
            self.tick();
        }
    }

    /// Waits until a result arrives or `timeout` passes.
    pub async fn wait_progress(&self, timeout: Duration) {
        let _ = tokio::time::timeout(timeout, self.shared.progress.notified()).await;
    }

    /// Publishes the status of a served run (the run its `run_id` names).
    pub fn set_status(&self, status: StatusReport) {
        let mut s = self.lock();
        if let Some(run) = s.runs.get_mut(&RunId(status.run_id.clone())) {
            run.status = Some(status);
        }
    }

    /// The status of the served run `run_id`, with the live worker count.
    pub fn status(&self, run_id: &str) -> Option<StatusReport> {
        let s = self.lock();
        let run = s.runs.get(&RunId(run_id.to_owned()))?;
        run.status.clone().map(|mut st| {
            st.connected_workers = Some(s.lease.connected_workers() as u64);
            st
        })
    }
}

/// The output of a task a worker reports, or the message of its failed attempt.
fn task_output(outcome: Outcome) -> Result<TaskOutput, String> {
    match outcome {
        Outcome::Evaluated(evaluation) => Ok(TaskOutput::Evaluated(evaluation)),
        Outcome::PolicyFailed(reason) => Ok(TaskOutput::PolicyFailed(reason)),
        Outcome::Failed(message) => Err(message),
    }
}

/// The lane of `run` if it is served.
fn served_lane(state: &State, run: &RunId) -> Option<Lane> {
    state.runs.get(run).map(|r| r.lane)
}

/// Records `output` as the result of `task` of `lane` if `attempt` is its current
/// attempt.
fn complete(
    state: &mut State,
    worker: WorkerId,
    (lane, task, attempt): (Lane, TaskId, u32),
    now_ms: u64,
    output: TaskOutput,
) -> Verdict {
    match state.lease.complete(worker, (lane, task), attempt, now_ms) {
        Completion::Accepted => {
            let run = state.lanes.get(&lane).and_then(|r| state.runs.get_mut(r));
            if let Some(g) = run.and_then(|r| r.current.as_mut()) {
                g.results[task.index as usize] = Some(output);
            }
            Verdict::Accepted
        }
        Completion::Stale => {
            tracing::debug!(%worker, %task, attempt, "dropped stale result");
            Verdict::Stale
        }
    }
}

fn validate(state: &State, r: &WorkResult) -> Result<(), EngineError> {
    let Some(served) = state.runs.get(&r.run_id) else {
        if state.retired.contains(&r.run_id) {
            return Ok(());
        }
        return Err(EngineError::UnknownRun(r.run_id.0.clone()));
    };
    let Some(generation) = served
        .current
        .as_ref()
        .filter(|g| g.tasks.generation == r.task.generation)
    else {
        // A task of another generation of the served run: late, or from the future.
        return match served.current.as_ref() {
            Some(g) if r.task.generation > g.tasks.generation => Err(EngineError::UnknownTask {
                run: r.run_id.0.clone(),
                task: r.task,
            }),
            _ => Ok(()),
        };
    };
    let g = &generation.tasks;
    if r.task.index as usize >= g.genomes.len() {
        return Err(EngineError::UnknownTask {
            run: r.run_id.0.clone(),
            task: r.task,
        });
    }
    if let Outcome::Evaluated(e) = &r.outcome {
        let invalid = |reason: String| EngineError::InvalidResult {
            task: r.task,
            reason,
        };
        if e.descriptor.len() != g.descriptor_dim {
            return Err(invalid(format!(
                "descriptor has {} values, the run's descriptor has {}",
                e.descriptor.len(),
                g.descriptor_dim
            )));
        }
        let bounds = generation
            .bounds
            .as_ref()
            .ok_or_else(|| invalid("the run's evaluations cannot be checked".into()))?;
        bounds.check(e).map_err(|why| invalid(why.to_string()))?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests;
