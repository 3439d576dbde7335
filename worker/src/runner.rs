//! The worker loop: register, poll, evaluate on rollout threads, report, drain.
//!
//! The poller and the reporter run concurrently so that a long poll never delays
//! results. Evaluations run on dedicated OS threads, off the async runtime, each
//! with its own evaluator cached by spec hash. A worker holds no state that
//! matters: killing it at any moment only makes the coordinator hand its leases
//! out again.

use crate::source::{SourceError, TaskSource};
use elites_common::ids::WorkerId;
use elites_common::task::{Outcome, SpecBundle, TaskEvaluator, Verdict, WorkResult, WorkTask};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;
use tokio::sync::{Notify, mpsc as amsc};
use tokio_util::sync::CancellationToken;

/// Options of a worker.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Rollout threads.
    pub threads: usize,
    /// Tasks held per thread (queued ahead to hide round trips).
    pub tasks_per_thread: usize,
    /// First reconnection delay; doubles up to `max_backoff`.
    pub min_backoff: Duration,
    /// Longest reconnection delay.
    pub max_backoff: Duration,
    /// Extra time spent on each task, to simulate slow workers in fault-injection tests.
    pub task_delay: Duration,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        Self {
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            tasks_per_thread: 4,
            min_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_secs(5),
            task_delay: Duration::ZERO,
        }
    }
}

/// Counters of a worker's life, returned when it stops.
#[derive(Debug, Clone, Default)]
pub struct WorkerStats {
    /// Tasks evaluated.
    pub evaluated: u64,
    /// Results the coordinator accepted.
    pub accepted: u64,
    /// Results the coordinator dropped as stale.
    pub stale: u64,
    /// Tasks that failed on this worker.
    pub failed: u64,
    /// Evaluations the policy made invalid (reported as policy failures).
    pub policy_failures: u64,
    /// Results the coordinator rejected.
    pub rejected: u64,
}

/// Fatal errors of a worker.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The coordinator refused this worker for good.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A rollout thread could not be started.
    #[error("cannot start rollout thread: {0}")]
    Thread(#[from] std::io::Error),
}

struct Job {
    task: WorkTask,
    spec: Arc<SpecBundle>,
}

struct Shared {
    in_flight: AtomicUsize,
    freed: Notify,
    worker: Mutex<Option<WorkerId>>,
    evaluated: AtomicU64,
    accepted: AtomicU64,
    stale: AtomicU64,
    failed: AtomicU64,
    policy_failures: AtomicU64,
    rejected: AtomicU64,
}

impl Shared {
    fn worker(&self) -> Option<WorkerId> {
        *self.worker.lock().unwrap_or_else(|e| e.into_inner())
    }
    fn set_worker(&self, id: Option<WorkerId>) {
        *self.worker.lock().unwrap_or_else(|e| e.into_inner()) = id;
    }
}

/// Runs a worker until `shutdown` is cancelled (then drains: finishes and reports
/// the tasks it holds, says goodbye) or a fatal error.
pub async fn run_worker<S: TaskSource>(
    source: S,
    options: WorkerOptions,
    shutdown: CancellationToken,
) -> Result<WorkerStats, WorkerError> {
    let threads = options.threads.max(1);
    let capacity = threads * options.tasks_per_thread.max(1);
    let shared = Arc::new(Shared {
        in_flight: AtomicUsize::new(0),
        freed: Notify::new(),
        worker: Mutex::new(None),
        evaluated: AtomicU64::new(0),
        accepted: AtomicU64::new(0),
        stale: AtomicU64::new(0),
        failed: AtomicU64::new(0),
        policy_failures: AtomicU64::new(0),
        rejected: AtomicU64::new(0),
    });
    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let job_rx = Arc::new(Mutex::new(job_rx));
    let (result_tx, result_rx) = amsc::unbounded_channel::<WorkResult>();
    let mut handles = Vec::with_capacity(threads);
    for i in 0..threads {
        let rx = Arc::clone(&job_rx);
        let tx = result_tx.clone();
        let shared = Arc::clone(&shared);
        let delay = options.task_delay;
        handles.push(
            std::thread::Builder::new()
                .name(format!("rollout-{i}"))
                .spawn(move || rollout_thread(&rx, &tx, &shared, delay))?,
        );
    }
    drop(result_tx);

    let reporter = tokio::spawn(report_loop(
        source.clone(),
        Arc::clone(&shared),
        result_rx,
        options.clone(),
    ));
    let polled = poll_loop(
        &source, &shared, job_tx, capacity, threads, &options, &shutdown,
    )
    .await;
    // The job sender is dropped: threads finish what they hold, then the result
    // channel closes and the reporter returns after reporting everything.
    let _ = reporter.await;
    for h in handles {
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
    if let Some(id) = shared.worker() {
        let _ = source.goodbye(id).await;
    }
    polled?;
    Ok(WorkerStats {
        evaluated: shared.evaluated.load(Ordering::Relaxed),
        accepted: shared.accepted.load(Ordering::Relaxed),
        stale: shared.stale.load(Ordering::Relaxed),
        failed: shared.failed.load(Ordering::Relaxed),
        policy_failures: shared.policy_failures.load(Ordering::Relaxed),
        rejected: shared.rejected.load(Ordering::Relaxed),
    })
}

fn rollout_thread(
    rx: &Mutex<mpsc::Receiver<Job>>,
    tx: &amsc::UnboundedSender<WorkResult>,
    shared: &Shared,
    delay: Duration,
) {
    let mut evaluator = TaskEvaluator::new();
    loop {
        let job = {
            let guard = rx.lock().unwrap_or_else(|e| e.into_inner());
            guard.recv()
        };
        let Ok(Job { task, spec }) = job else {
            return;
        };
        let result = evaluator.evaluate(&task, &spec);
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        match &result.outcome {
            Outcome::Evaluated(_) => shared.evaluated.fetch_add(1, Ordering::Relaxed),
            Outcome::PolicyFailed(_) => shared.policy_failures.fetch_add(1, Ordering::Relaxed),
            Outcome::Failed(_) => shared.failed.fetch_add(1, Ordering::Relaxed),
        };
        if tx.send(result).is_err() {
            return;
        }
    }
}

async fn sleep_or_cancel(d: Duration, shutdown: &CancellationToken) -> bool {
    tokio::select! {
        () = tokio::time::sleep(d) => true,
        () = shutdown.cancelled() => false,
    }
}

async fn poll_loop<S: TaskSource>(
    source: &S,
    shared: &Arc<Shared>,
    job_tx: mpsc::Sender<Job>,
    capacity: usize,
    threads: usize,
    options: &WorkerOptions,
    shutdown: &CancellationToken,
) -> Result<(), WorkerError> {
    let mut specs: HashMap<String, Arc<SpecBundle>> = HashMap::new();
    let mut backoff = options.min_backoff;
    let mut heartbeat = Duration::from_secs(2);
    let mut capacity = capacity;
    let wanted = capacity;
    while !shutdown.is_cancelled() {
        let worker = match shared.worker() {
            Some(w) => w,
            None => match source.register(threads as u32).await {
                Ok(reg) => {
                    tracing::info!(worker = %reg.worker_id, "registered");
                    shared.set_worker(Some(reg.worker_id));
                    heartbeat = reg.heartbeat;
                    capacity = reg
                        .max_leases
                        .map_or(wanted, |m| wanted.min(m.max(1) as usize));
                    backoff = options.min_backoff;
                    reg.worker_id
                }
                Err(e) if e.is_fatal() => return Err(e.into()),
                Err(e) => {
                    tracing::warn!("cannot register: {e}; retrying in {backoff:?}");
                    if !sleep_or_cancel(backoff, shutdown).await {
                        break;
                    }
                    backoff = (backoff * 2).min(options.max_backoff);
                    continue;
                }
            },
        };
        let free = capacity.saturating_sub(shared.in_flight.load(Ordering::Acquire));
        let polled = tokio::select! {
            r = source.poll(worker, free as u32) => r,
            () = shutdown.cancelled() => break,
        };
        match polled {
            Ok(outcome) => {
                backoff = options.min_backoff;
                let got = outcome.tasks.len();
                for task in outcome.tasks {
                    let spec = match specs.get(&task.spec_hash) {
                        Some(s) => Arc::clone(s),
                        None => match source.spec(&task.spec_hash).await {
                            Ok(bundle) => {
                                let bundle = Arc::new(bundle);
                                specs.insert(task.spec_hash.clone(), Arc::clone(&bundle));
                                bundle
                            }
                            Err(e) if e.is_fatal() => return Err(e.into()),
                            Err(e) => {
                                // The lease expires and the task is handed out again.
                                tracing::warn!(
                                    "cannot fetch evaluation spec {}: {e}",
                                    task.spec_hash
                                );
                                continue;
                            }
                        },
                    };
                    shared.in_flight.fetch_add(1, Ordering::AcqRel);
                    if job_tx.send(Job { task, spec }).is_err() {
                        return Ok(());
                    }
                }
                if free == 0 {
                    // Full: wait for a slot, but poll at least every heartbeat.
                    tokio::select! {
                        () = shared.freed.notified() => {}
                        () = tokio::time::sleep(heartbeat) => {}
                        () = shutdown.cancelled() => break,
                    }
                } else if got == 0 && !outcome.retry_after.is_zero() {
                    let wait = outcome.retry_after.min(heartbeat);
                    if !sleep_or_cancel(wait, shutdown).await {
                        break;
                    }
                }
            }
            Err(SourceError::UnknownWorker(_)) => {
                tracing::info!("coordinator forgot this worker; registering again");
                shared.set_worker(None);
            }
            Err(e) if e.is_fatal() => return Err(e.into()),
            Err(e @ SourceError::TooLarge(_)) => {
                tracing::error!("poll failed: {e}; retrying in {backoff:?}");
                if !sleep_or_cancel(backoff, shutdown).await {
                    break;
                }
                backoff = (backoff * 2).min(options.max_backoff);
            }
            Err(e) => {
                tracing::warn!("poll failed: {e}; retrying in {backoff:?}");
                if !sleep_or_cancel(backoff, shutdown).await {
                    break;
                }
                backoff = (backoff * 2).min(options.max_backoff);
            }
        }
    }
    tracing::info!("draining");
    Ok(())
}

async fn report_loop<S: TaskSource>(
    source: S,
    shared: Arc<Shared>,
    mut results: amsc::UnboundedReceiver<WorkResult>,
    options: WorkerOptions,
) {
    while let Some(first) = results.recv().await {
        let mut batch = vec![first];
        while let Ok(more) = results.try_recv() {
            batch.push(more);
        }
        let n = batch.len();
        let mut backoff = options.min_backoff;
        // A few tries; past them the leases expire and the coordinator redoes the tasks.
        for attempt in 0..5 {
            let Some(worker) = shared.worker() else {
                break;
            };
            match source.report(worker, batch.clone()).await {
                Ok(verdicts) => {
                    for (r, v) in batch.iter().zip(verdicts) {
                        match v {
                            Verdict::Accepted => shared.accepted.fetch_add(1, Ordering::Relaxed),
                            Verdict::Stale => shared.stale.fetch_add(1, Ordering::Relaxed),
                            Verdict::Rejected(why) => {
                                tracing::error!(
                                    "coordinator rejected the result of task {}: {why}",
                                    r.task
                                );
                                shared.rejected.fetch_add(1, Ordering::Relaxed)
                            }
                        };
                    }
                    break;
                }
                Err(SourceError::Rejected(msg)) => {
                    tracing::error!("coordinator rejected {n} results: {msg}");
                    break;
                }
                Err(SourceError::UnknownWorker(_)) => {
                    // The coordinator restarted or gave this worker up: the leases are
                    // gone, the results would be stale. The poller registers again.
                    tracing::info!(
                        "dropping {n} results of leases the coordinator no longer knows"
                    );
                    break;
                }
                Err(e @ SourceError::TooLarge(_)) => {
                    tracing::error!("report of {n} results failed (try {}): {e}", attempt + 1);
                    tokio::time::sleep(backoff).await;
                    backoff = (backoff * 2).min(options.max_backoff);
                }
                Err(e) => {
                    tracing::warn!("report failed (try {}): {e}", attempt + 1);
                    tokio::time::sleep(backoff).await;
                    backoff = (backoff * 2).min(options.max_backoff);
                }
            }
        }
        shared.in_flight.fetch_sub(n, Ordering::AcqRel);
        shared.freed.notify_one();
    }
}
