//! The engine: the one owner of the lease table and of the generation in progress.
//!
//! Services and the in-process source are thin adapters over [`Engine`]; the
//! generation loop ([`crate::driver`]) hands it a batch of tasks and waits for all of
//! their results. Results are kept per task index and handed back in task order, so
//! nothing about arrival order, worker count or timing reaches the archive.

use crate::status::StatusReport;
use elites_common::evaluation::Evaluation;
use elites_common::ids::{RunId, TaskId, WorkerId};
use elites_common::lease::{Completion, FailureOutcome, LeaseConfig, LeaseTable};
use elites_common::transition::TransitionLayout;
use elites_worker::{SpecBundle, Verdict, WorkResult, WorkTask};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// Errors of engine calls made on behalf of workers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    /// The worker id is not registered (the coordinator restarted or lost it).
    #[error("unknown worker {0}: register again")]
    UnknownWorker(WorkerId),
    /// The result names a run this coordinator does not serve.
    #[error("unknown run `{0}`")]
    UnknownRun(String),
    /// The result names a task that does not exist.
    #[error("unknown task {task} of run `{run}`")]
    UnknownTask { run: String, task: TaskId },
    /// The result is malformed.
    #[error("invalid result for task {task}: {reason}")]
    InvalidResult { task: TaskId, reason: String },
}

/// Engine timing.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    /// Lease and worker timeouts, retry limit.
    pub lease: LeaseConfig,
    /// How often a busy worker must poll.
    pub heartbeat: Duration,
    /// How long a poll with free slots waits for tasks before returning empty.
    pub long_poll: Duration,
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

struct Generation {
    tasks: GenerationTasks,
    /// The row shape results' transitions must have, when the spec asks for them.
    transitions: Option<TransitionLayout>,
    results: Vec<Option<Evaluation>>,
}

struct State {
    lease: LeaseTable,
    next_worker: u64,
    specs: HashMap<String, Arc<SpecBundle>>,
    current: Option<Generation>,
    served_run: Option<RunId>,
    failure: Option<String>,
    status: Option<StatusReport>,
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
    Complete(Vec<Evaluation>),
    /// A task failed on workers too many times.
    Failed(String),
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
                    specs: HashMap::new(),
                    current: None,
                    served_run: None,
                    failure: None,
                    status: None,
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

    /// Makes `spec` available to workers by its hash and marks `run` as served.
    pub fn serve_run(&self, run: RunId, spec: Arc<SpecBundle>) {
        let mut s = self.lock();
        s.specs.insert(spec.hash.clone(), spec);
        s.served_run = Some(run);
    }

    /// The run being served, if any.
    pub fn served_run(&self) -> Option<RunId> {
        self.lock().served_run.clone()
    }

    /// Registers a worker.
    pub fn register(&self) -> WorkerId {
        let now = self.now_ms();
        let mut s = self.lock();
        let id = WorkerId(self.shared.worker_epoch | s.next_worker);
        s.next_worker += 1;
        s.lease.touch(id, now);
        id
    }

    /// Forgets a worker that says goodbye; its leases go back to pending.
    pub fn goodbye(&self, worker: WorkerId) {
        let returned = self.lock().lease.remove_worker(worker);
        if !returned.is_empty() {
            tracing::info!(%worker, tasks = returned.len(), "worker left; its tasks go back to pending");
            self.shared.work.notify_waiters();
        }
    }

    /// Workers heard from within the worker timeout.
    pub fn connected_workers(&self) -> usize {
        self.lock().lease.connected_workers()
    }

    /// The evaluation spec with content hash `hash`.
    pub fn spec(&self, hash: &str) -> Option<Arc<SpecBundle>> {
        self.lock().specs.get(hash).cloned()
    }

    /// A poll: up to `free_slots` tasks. With free slots and nothing pending, waits up
    /// to the long-poll time for tasks to appear.
    pub async fn poll(
        &self,
        worker: WorkerId,
        free_slots: u32,
    ) -> Result<Vec<WorkTask>, EngineError> {
        let deadline = tokio::time::Instant::now() + self.shared.options.long_poll;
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
                    let g = s.current.as_ref();
                    return Ok(leases
                        .into_iter()
                        .filter_map(|l| {
                            let t = &g?.tasks;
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

    /// Results reported by `worker`. Every result is checked before any is applied:
    /// a malformed one rejects the whole report (and counts as a failure of its task).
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
        for r in &results {
            if let Err(e) = validate(state, r) {
                if let EngineError::InvalidResult { task, .. } = &e
                    && state.lease.is_current(*task, r.attempt)
                {
                    let _ = state.lease.fail(worker, *task, r.attempt, now);
                    self.shared.work.notify_waiters();
                }
                tracing::warn!(%worker, "rejected report: {e}");
                return Err(e);
            }
        }
        let mut verdicts = Vec::with_capacity(results.len());
        for r in results {
            let verdict = match r.outcome {
                Ok(evaluation) => match state.lease.complete(worker, r.task, r.attempt, now) {
                    Completion::Accepted => {
                        if let Some(g) = state.current.as_mut() {
                            g.results[r.task.index as usize] = Some(evaluation);
                        }
                        Verdict::Accepted
                    }
                    Completion::Stale => {
                        tracing::debug!(%worker, task = %r.task, attempt = r.attempt, "dropped stale result");
                        Verdict::Stale
                    }
                },
                Err(message) => match state.lease.fail(worker, r.task, r.attempt, now) {
                    FailureOutcome::Retried { failures } => {
                        tracing::warn!(%worker, task = %r.task, failures, "task failed on worker: {message}");
                        self.shared.work.notify_waiters();
                        Verdict::Accepted
                    }
                    FailureOutcome::Exhausted => {
                        state.failure = Some(format!(
                            "task {} failed {} times; last error from {worker}: {message}",
                            r.task,
                            state.lease.config().max_failures
                        ));
                        Verdict::Accepted
                    }
                    FailureOutcome::Stale => Verdict::Stale,
                },
            };
            verdicts.push(verdict);
        }
        drop(s);
        self.shared.progress.notify_one();
        Ok(verdicts)
    }

    /// Starts a generation: its tasks become pending.
    ///
    /// Results are checked against the spec served under `tasks.spec_hash` (see
    /// [`Engine::serve_run`]): when it asks for transitions, every result must carry
    /// exactly its `steps` rows of them; otherwise none.
    pub fn begin_generation(&self, tasks: GenerationTasks) {
        let n = tasks.genomes.len();
        let mut s = self.lock();
        let wanted = s.specs.get(&tasks.spec_hash).filter(|b| b.spec.transitions);
        // A layout error cannot happen for a spec that passed validation; should it, the
        // generation fails instead of accepting transitions nobody can check.
        let (transitions, failure) = match wanted.map(|b| b.spec.transition_layout()) {
            None => (None, None),
            Some(Ok(layout)) => (Some(layout), None),
            Some(Err(e)) => (
                None,
                Some(format!("cannot lay out the transitions of the spec: {e}")),
            ),
        };
        s.lease.begin_generation(tasks.generation, n as u32);
        s.failure = failure;
        s.current = Some(Generation {
            tasks,
            transitions,
            results: vec![None; n],
        });
        drop(s);
        self.shared.work.notify_waiters();
    }

    /// Ends the generation in progress (all later results are stale).
    pub fn end_generation(&self) {
        let mut s = self.lock();
        s.lease.end_generation();
        s.current = None;
    }

    /// Expires leases and lost workers; call periodically.
    pub fn tick(&self) {
        let now = self.now_ms();
        let report = self.lock().lease.tick(now);
        for w in &report.lost_workers {
            tracing::warn!(worker = %w, "worker lost (no poll within the worker timeout)");
        }
        if !report.expired.is_empty() {
            tracing::info!(
                tasks = report.expired.len(),
                "leases expired; tasks go back to pending"
            );
            self.shared.work.notify_waiters();
        }
    }

    /// Checks on the generation in progress; takes its results when complete.
    pub fn check_generation(&self) -> GenerationState {
        let mut s = self.lock();
        if let Some(f) = s.failure.take() {
            return GenerationState::Failed(f);
        }
        if !s.lease.is_complete() {
            return GenerationState::Waiting;
        }
        let Some(g) = s.current.as_mut() else {
            return GenerationState::Waiting;
        };
        let results: Option<Vec<Evaluation>> = g.results.iter_mut().map(Option::take).collect();
        match results {
            Some(r) => GenerationState::Complete(r),
            None => GenerationState::Failed(format!(
                "generation {} ended with a task that has no result",
                g.tasks.generation
            )),
        }
    }

    /// Waits until a result arrives or `timeout` passes.
    pub async fn wait_progress(&self, timeout: Duration) {
        let _ = tokio::time::timeout(timeout, self.shared.progress.notified()).await;
    }

    /// Publishes the served run's status.
    pub fn set_status(&self, status: StatusReport) {
        self.lock().status = Some(status);
    }

    /// The served run's status, with the live worker count.
    pub fn status(&self) -> Option<StatusReport> {
        let s = self.lock();
        s.status.clone().map(|mut st| {
            st.connected_workers = Some(s.lease.connected_workers() as u64);
            st
        })
    }
}

fn validate(state: &State, r: &WorkResult) -> Result<(), EngineError> {
    let served = state.served_run.as_ref();
    if served != Some(&r.run_id) {
        return Err(EngineError::UnknownRun(r.run_id.0.clone()));
    }
    let Some(generation) = state
        .current
        .as_ref()
        .filter(|g| g.tasks.generation == r.task.generation)
    else {
        // A task of another generation of the served run: late, or from the future.
        return match state.current.as_ref() {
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
    if let Ok(e) = &r.outcome {
        let invalid = |reason: String| EngineError::InvalidResult {
            task: r.task,
            reason,
        };
        if !e.fitness.is_finite() {
            return Err(invalid(format!("fitness {} is not finite", e.fitness)));
        }
        if e.descriptor.len() != g.descriptor_dim {
            return Err(invalid(format!(
                "descriptor has {} values, the run's descriptor has {}",
                e.descriptor.len(),
                g.descriptor_dim
            )));
        }
        if let Some(i) = e.descriptor.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!("descriptor value {i} is not finite")));
        }
        match generation.transitions {
            Some(layout) => layout
                .validate(&e.transitions, e.steps as usize)
                .map_err(|t| invalid(t.to_string()))?,
            None if !e.transitions.is_empty() => {
                return Err(invalid(format!(
                    "{} transition values reported, but the run's spec asks for none",
                    e.transitions.len()
                )));
            }
            None => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::descriptor::DescriptorConfig;
    use elites_common::env::EnvConfig;
    use elites_common::evaluation::EvaluationSpec;
    use elites_common::policy::PolicyConfig;

    fn engine() -> Engine {
        Engine::new(EngineOptions {
            lease: LeaseConfig {
                lease_timeout_ms: 10_000,
                worker_timeout_ms: 10_000,
                max_failures: 2,
            },
            heartbeat: Duration::from_millis(100),
            long_poll: Duration::from_millis(200),
        })
    }

    fn spec() -> Arc<SpecBundle> {
        spec_with(false)
    }

    /// PointMaze (2-d observations and actions), final-position descriptor, one episode.
    fn spec_with(transitions: bool) -> Arc<SpecBundle> {
        let spec = EvaluationSpec {
            env: EnvConfig::default(),
            policy: PolicyConfig::default(),
            descriptor: DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..DescriptorConfig::default()
            },
            episodes: 1,
            transitions,
        };
        Arc::new(SpecBundle::new(spec, None).unwrap())
    }

    fn start(e: &Engine, n: usize) -> RunId {
        start_with(e, n, spec())
    }

    fn start_with(e: &Engine, n: usize, s: Arc<SpecBundle>) -> RunId {
        let run = RunId("r".into());
        e.serve_run(run.clone(), Arc::clone(&s));
        let genomes = (0..n).map(|i| Arc::from(vec![i as f32; 3])).collect();
        e.begin_generation(GenerationTasks {
            run_id: run.clone(),
            generation: 0,
            spec_hash: s.hash.clone(),
            descriptor_dim: 2,
            genomes,
            seeds: (0..n as u64).collect(),
        });
        run
    }

    fn ok(run: &RunId, t: &WorkTask, descriptor: Vec<f32>) -> WorkResult {
        WorkResult {
            run_id: run.clone(),
            task: t.task,
            attempt: t.attempt,
            outcome: Ok(Evaluation {
                fitness: t.task.index as f32,
                descriptor,
                reached_goal: None,
                steps: 1,
                transitions: Vec::new(),
            }),
        }
    }

    fn with_transitions(run: &RunId, t: &WorkTask, steps: u32, data: Vec<f32>) -> WorkResult {
        let mut r = ok(run, t, vec![0.0, 0.0]);
        if let Ok(e) = r.outcome.as_mut() {
            e.steps = steps;
            e.transitions = data;
        }
        r
    }

    /// Two valid PointMaze transition rows, the second terminal.
    fn two_rows() -> Vec<f32> {
        let row = |terminal: f32| [0.1, 0.2, 0.5, -0.5, -1.0, 0.15, 0.25, terminal];
        let data = [row(0.0), row(1.0)].concat();
        TransitionLayout::new(2, 2).validate(&data, 2).unwrap();
        data
    }

    fn rejection(e: &Engine, w: WorkerId, r: WorkResult) -> String {
        match e.report(w, vec![r]) {
            Err(EngineError::InvalidResult { reason, .. }) => reason,
            other => panic!("expected an invalid result, got {other:?}"),
        }
    }

    #[tokio::test]
    async fn transitions_are_required_and_checked_when_the_spec_asks_for_them() {
        let e = engine();
        let run = start_with(&e, 6, spec_with(true));
        let w = e.register();
        let tasks = e.poll(w, 6).await.unwrap();
        let good = two_rows();
        let mut nan = good.clone();
        nan[8 + 5] = f32::NAN;
        let mut half = good.clone();
        half[7] = 0.5;
        let cases = [
            (Vec::new(), 2, "0 values, expected 2 rows of 8"),
            (good[..8].to_vec(), 2, "8 values, expected 2 rows of 8"),
            (good.clone(), 3, "16 values, expected 3 rows of 8"),
            (nan, 2, "row 1, column 5 (next_obs[0]) is not finite"),
            (half, 2, "row 0, column 7 (terminal) is 0.5"),
        ];
        for (i, (data, steps, needle)) in cases.into_iter().enumerate() {
            let reason = rejection(&e, w, with_transitions(&run, &tasks[i + 1], steps, data));
            assert!(reason.contains(needle), "case {i}: {reason}");
        }
        assert_eq!(
            e.report(w, vec![with_transitions(&run, &tasks[0], 2, good.clone())])
                .unwrap(),
            vec![Verdict::Accepted]
        );
        // Like any malformed result, each rejection failed its attempt: the task is
        // handed out again, and a valid result of the new attempt is accepted.
        let retried = e.poll(w, 6).await.unwrap();
        assert_eq!(retried.len(), 5);
        for t in &retried {
            assert_eq!(t.attempt, tasks[t.task.index as usize].attempt + 1);
        }
        let results = retried
            .iter()
            .map(|t| with_transitions(&run, t, 2, good.clone()))
            .collect();
        assert_eq!(e.report(w, results).unwrap(), vec![Verdict::Accepted; 5]);
        let GenerationState::Complete(results) = e.check_generation() else {
            panic!("generation should be complete");
        };
        assert!(results.iter().all(|r| r.transitions == good));
    }

    #[tokio::test]
    async fn transitions_are_refused_when_the_spec_does_not_ask_for_them() {
        let e = engine();
        let run = start(&e, 2);
        let w = e.register();
        let tasks = e.poll(w, 2).await.unwrap();
        let reason = rejection(&e, w, with_transitions(&run, &tasks[0], 2, two_rows()));
        assert!(reason.contains("asks for none"), "{reason}");
        assert_eq!(
            e.report(w, vec![ok(&run, &tasks[1], vec![0.0, 0.0])])
                .unwrap(),
            vec![Verdict::Accepted]
        );
    }

    #[tokio::test]
    async fn real_evaluations_with_transitions_are_accepted_unchanged() {
        use elites_common::evaluation::Evaluator;
        use elites_common::policy::init_genome;
        let e = engine();
        let bundle = spec_with(true);
        let run = start_with(&e, 2, Arc::clone(&bundle));
        let w = e.register();
        let tasks = e.poll(w, 2).await.unwrap();
        let mut evaluator = Evaluator::new(&bundle.spec, None).unwrap();
        let layout = bundle.spec.transition_layout().unwrap();
        let evaluations: Vec<Evaluation> = tasks
            .iter()
            .map(|t| {
                let mut rng = elites_common::seed::rng(t.seed);
                let genome = init_genome(
                    &bundle.spec.layout().unwrap(),
                    &bundle.spec.policy,
                    &mut rng,
                );
                evaluator.evaluate(&genome, t.seed).unwrap()
            })
            .collect();
        for ev in &evaluations {
            assert_eq!(layout.rows(&ev.transitions), ev.steps as usize);
        }
        let results = tasks
            .iter()
            .zip(&evaluations)
            .map(|(t, ev)| WorkResult {
                run_id: run.clone(),
                task: t.task,
                attempt: t.attempt,
                outcome: Ok(ev.clone()),
            })
            .collect();
        assert_eq!(e.report(w, results).unwrap(), vec![Verdict::Accepted; 2]);
        let GenerationState::Complete(results) = e.check_generation() else {
            panic!("generation should be complete");
        };
        assert_eq!(results, evaluations);
    }

    #[tokio::test]
    async fn unknown_worker_must_register() {
        let e = engine();
        assert!(matches!(
            e.poll(WorkerId(99), 1).await,
            Err(EngineError::UnknownWorker(WorkerId(99)))
        ));
    }

    #[tokio::test]
    async fn results_come_back_in_task_order() {
        let e = engine();
        let run = start(&e, 3);
        let w = e.register();
        let tasks = e.poll(w, 3).await.unwrap();
        assert_eq!(tasks.len(), 3);
        assert_eq!(&*tasks[1].genome, &[1.0; 3]);
        let reversed: Vec<WorkResult> = tasks
            .iter()
            .rev()
            .map(|t| ok(&run, t, vec![0.0, 0.0]))
            .collect();
        assert_eq!(e.report(w, reversed).unwrap(), vec![Verdict::Accepted; 3]);
        let GenerationState::Complete(results) = e.check_generation() else {
            panic!("generation should be complete");
        };
        assert_eq!(
            results.iter().map(|r| r.fitness).collect::<Vec<_>>(),
            vec![0.0, 1.0, 2.0]
        );
    }

    #[tokio::test]
    async fn malformed_results_are_rejected_whole() {
        let e = engine();
        let run = start(&e, 2);
        let w = e.register();
        let tasks = e.poll(w, 2).await.unwrap();
        let good = ok(&run, &tasks[0], vec![0.0, 0.0]);
        let bad = ok(&run, &tasks[1], vec![0.0; 3]);
        assert!(matches!(
            e.report(w, vec![good.clone(), bad]),
            Err(EngineError::InvalidResult { .. })
        ));
        // Nothing was applied: the good result is still accepted afterwards.
        assert_eq!(
            e.report(w, vec![good.clone()]).unwrap(),
            vec![Verdict::Accepted]
        );
        assert_eq!(e.report(w, vec![good]).unwrap(), vec![Verdict::Stale]);
        let mut nan = ok(&run, &tasks[1], vec![0.0, 0.0]);
        nan.attempt += 1;
        if let Ok(ev) = nan.outcome.as_mut() {
            ev.fitness = f32::NAN;
        }
        assert!(matches!(
            e.report(w, vec![nan]),
            Err(EngineError::InvalidResult { .. })
        ));
        let mut foreign = ok(&run, &tasks[1], vec![0.0, 0.0]);
        foreign.run_id = RunId("other".into());
        assert!(matches!(
            e.report(w, vec![foreign]),
            Err(EngineError::UnknownRun(_))
        ));
    }

    #[tokio::test]
    async fn leases_belong_to_their_worker() {
        let e = engine();
        let run = start(&e, 1);
        let w = e.register();
        let t = e.poll(w, 1).await.unwrap().remove(0);
        // A worker of another coordinator process is refused and must register again.
        assert!(matches!(
            e.report(WorkerId(7), vec![ok(&run, &t, vec![0.0, 0.0])]),
            Err(EngineError::UnknownWorker(WorkerId(7)))
        ));
        // Another registered worker cannot complete a lease it does not hold.
        let other = e.register();
        assert_eq!(
            e.report(other, vec![ok(&run, &t, vec![0.0, 0.0])]).unwrap(),
            vec![Verdict::Stale]
        );
        assert_eq!(
            e.report(w, vec![ok(&run, &t, vec![0.0, 0.0])]).unwrap(),
            vec![Verdict::Accepted]
        );
    }

    #[tokio::test]
    async fn long_poll_wakes_when_tasks_appear() {
        let e = engine();
        let w = e.register();
        let waiter = {
            let e = e.clone();
            tokio::spawn(async move { e.poll(w, 4).await })
        };
        tokio::time::sleep(Duration::from_millis(20)).await;
        start(&e, 2);
        let got = waiter.await.unwrap().unwrap();
        assert_eq!(got.len(), 2);
    }

    #[tokio::test]
    async fn repeated_failures_fail_the_generation() {
        let e = engine();
        let run = start(&e, 1);
        let w = e.register();
        for _ in 0..2 {
            let t = e.poll(w, 1).await.unwrap().remove(0);
            let r = WorkResult {
                run_id: run.clone(),
                task: t.task,
                attempt: t.attempt,
                outcome: Err("boom".into()),
            };
            e.report(w, vec![r]).unwrap();
        }
        assert!(matches!(e.check_generation(), GenerationState::Failed(m) if m.contains("boom")));
    }
}
