//! The generation loop: ask, lease the tasks to workers, await their results, tell in
//! task order, commit. The ask/tell step itself is [`crate::generation`]'s.

use crate::blocking::cpu_bound;
use crate::config::RunConfig;
use crate::engine::{Engine, TaskOutput};
use crate::generation::{Asked, GenerationStep, Told};
use crate::heartbeat::Heartbeat;
use crate::learner::{self, Learner, LearnerError};
use crate::setup::PreparedRun;
use crate::status::{LearnerReport, StatusReport, descriptor_name, learner_report};
use crate::storage::{LearnerCommit, LearnerRecord, RunState, Store, StoreError};
use elites_common::archive::Archive;
use elites_common::ids::RunId;
use elites_common::metrics::ArchiveMetrics;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio_util::sync::CancellationToken;

/// Errors that stop a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The database refused a write.
    #[error("storage: {0}")]
    Store(#[from] StoreError),
    /// A task failed on workers too many times.
    #[error("{0}")]
    TaskFailed(String),
    /// The evaluation spec does not give a policy layout.
    #[error("evaluation spec: {0}")]
    Spec(#[from] elites_common::evaluation::EvalError),
    /// The emitter could not make offspring.
    #[error("emitter: {0}")]
    Emitter(#[from] elites_common::emitter::EmitterError),
    /// The archive refused the generation's offspring.
    #[error("archive: {0}")]
    Archive(#[from] elites_common::archive::ArchiveError),
    /// The policy-gradient learner failed.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// An inserted offspring or an elite could not be projected onto the reference space.
    #[error("projected metrics: {0}")]
    Projected(#[from] elites_common::projected::ProjectedError),
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunOutcome {
    /// Every generation is committed.
    Finished,
    /// Stopped at a generation boundary on request; resume continues it.
    Interrupted,
}

/// One committed generation, for progress displays.
#[derive(Debug, Clone)]
pub struct GenerationReport {
    /// The generation.
    pub generation: u64,
    /// Generations of the run.
    pub generations_total: u64,
    /// Archive metrics after it.
    pub metrics: ArchiveMetrics,
    /// Evaluations so far.
    pub evaluations: u64,
    /// Evaluations of this generation per second of its wall time.
    pub evaluations_per_second: f64,
    /// Archive digest after it.
    pub digest: String,
}

/// How often a running coordinator writes its run's heartbeat.
pub const HEARTBEAT_EVERY: Duration = Duration::from_secs(2);

/// Milliseconds since the Unix epoch.
pub fn unix_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// A run in memory, positioned at its next generation.
pub struct Driver {
    run_id: RunId,
    step: GenerationStep,
    next_generation: u64,
    learner: Option<Learner>,
    learner_record: Option<LearnerRecord>,
    heartbeat_every: Duration,
}

impl Driver {
    /// A driver for `prepared`, continuing after `last_generation` (None: from the start).
    ///
    /// `learner` is the run's policy-gradient learner when the config enables it (in the
    /// state committed with `last_generation`), and `learner_record` its last figures.
    pub fn new(
        run_id: RunId,
        prepared: PreparedRun,
        last_generation: Option<u64>,
        evaluations: u64,
        learner: Option<Learner>,
        learner_record: Option<LearnerRecord>,
    ) -> Result<Self, RunError> {
        Ok(Self {
            run_id,
            step: GenerationStep::new(prepared, evaluations, 0)?,
            next_generation: last_generation.map_or(0, |g| g + 1),
            learner,
            learner_record,
            heartbeat_every: HEARTBEAT_EVERY,
        })
    }

    /// Continues counting policy failures from `count` (a resumed run's committed count).
    pub fn with_policy_failures(mut self, count: u64) -> Self {
        self.step.continue_policy_failures(count);
        self
    }

    /// Writes the run's heartbeat every `every` instead of [`HEARTBEAT_EVERY`].
    pub fn with_heartbeat_every(mut self, every: Duration) -> Self {
        self.heartbeat_every = every;
        self
    }

    /// The run id.
    pub fn run_id(&self) -> &RunId {
        &self.run_id
    }

    /// The archive in its current state.
    pub fn archive(&self) -> &Archive {
        self.step.archive()
    }

    /// The run's configuration.
    pub fn config(&self) -> &RunConfig {
        self.step.config()
    }

    /// The evaluation spec workers receive.
    pub fn spec(&self) -> &elites_common::task::SpecBundle {
        &self.step.prepared().spec
    }

    /// The run's status for status queries (the live worker count is the engine's).
    fn status(&self, state: RunState, metrics: &ArchiveMetrics, digest: String) -> StatusReport {
        let c = self.step.config();
        let projected = self.step.projected_metrics();
        StatusReport {
            run_id: self.run_id.0.clone(),
            state: state.as_str().to_string(),
            generation: self.next_generation.checked_sub(1),
            generations_total: c.generations,
            coverage: metrics.coverage,
            qd_score: metrics.qd_score,
            max_fitness: metrics.max_fitness,
            mean_fitness: metrics.mean_fitness,
            solved: metrics.solved,
            archive_digest: digest,
            evaluations: self.step.evaluations(),
            policy_failures: self.step.policy_failures(),
            filled: metrics.filled as u64,
            cells: metrics.cells as u64,
            connected_workers: None,
            environment: c.env.name.clone(),
            descriptor: descriptor_name(c),
            seed: c.seed,
            learner: self.learner_report(),
            projected_coverage: projected.map(|p| p.projected.coverage),
            projected_qd_score: projected.map(|p| p.projected.qd_score),
            accumulated_projected_coverage: projected.map(|p| p.accumulated.coverage),
            accumulated_projected_qd_score: projected.map(|p| p.accumulated.qd_score),
        }
    }

    fn learner_report(&self) -> Option<LearnerReport> {
        let capacity = self.learner.as_ref()?.capacity();
        self.learner_record
            .as_ref()
            .map(|r| learner_report(r, capacity))
    }

    fn publish(&self, engine: &Engine, state: RunState) {
        let prepared = self.step.prepared();
        let metrics = prepared.archive.metrics(prepared.fitness_offset);
        engine.set_status(self.status(state, &metrics, prepared.archive.digest()));
    }

    /// The genomes of generation `g`, with the learner's offspring when it has one
    /// (trained and emitted on its thread).
    async fn ask(&self, g: u64) -> Result<Asked, RunError> {
        let learned = match &self.learner {
            Some(learner) if g > 0 => Some(learner.emit(g, self.step.pg_parents(g)).await?),
            _ => None,
        };
        cpu_bound(|| self.step.ask(g, learned))
    }

    /// Runs generations until the last one is committed or `shutdown` is cancelled, then
    /// records the run `finished` or `interrupted` (an error interrupts it), which releases its
    /// claim. This store must own the run (it created or claimed it).
    ///
    /// A timer task writes the heartbeat every [`HEARTBEAT_EVERY`] meanwhile. If another
    /// process takes the run over, the run stops with [`StoreError::ClaimLost`] and nothing
    /// more is written.
    pub async fn run(
        mut self,
        engine: &Engine,
        store: &Store,
        shutdown: &CancellationToken,
        progress: &mut (dyn FnMut(&GenerationReport) + Send),
    ) -> Result<(RunOutcome, Self), RunError> {
        engine.serve_run(self.run_id.clone(), Arc::clone(&self.step.prepared().spec));
        self.publish(engine, RunState::Running);
        let total = self.step.config().generations;
        // The heartbeat is not tied to the generation's phases: a long set-up, insertion or
        // learner step does not make the run look dead.
        let stop = shutdown.child_token();
        let heartbeat = Heartbeat::start(
            store.clone(),
            self.run_id.0.clone(),
            self.heartbeat_every,
            stop.clone(),
        );
        let result = self
            .generations(engine, store, &stop, progress, total)
            .await;
        engine.end_generation(&self.run_id);
        // A run taken over by another process is left as the new owner has it.
        if let Some(lost) = heartbeat.stop().await {
            return Err(lost.into());
        }
        if let Err(RunError::Store(StoreError::ClaimLost { .. })) = result {
            return result.map(|o| (o, self));
        }
        let outcome = match &result {
            Ok(RunOutcome::Finished) => RunState::Finished,
            _ => RunState::Interrupted,
        };
        store.set_state(&self.run_id.0, outcome, unix_ms()).await?;
        self.publish(engine, outcome);
        result.map(|o| (o, self))
    }

    async fn generations(
        &mut self,
        engine: &Engine,
        store: &Store,
        shutdown: &CancellationToken,
        progress: &mut (dyn FnMut(&GenerationReport) + Send),
        total: u64,
    ) -> Result<RunOutcome, RunError> {
        while self.next_generation < total {
            if shutdown.is_cancelled() {
                return Ok(RunOutcome::Interrupted);
            }
            let g = self.next_generation;
            let started = Instant::now();
            let asked = self.ask(g).await?;
            engine.begin_generation(self.step.tasks(&self.run_id, g, &asked));
            let results = tokio::select! {
                r = engine.generation_results(&self.run_id) => r.map_err(RunError::TaskFailed)?,
                () = shutdown.cancelled() => return Ok(RunOutcome::Interrupted),
            };
            engine.end_generation(&self.run_id);
            let n = results.len();
            let (told, commit) = self.tell(g, asked, results, started).await?;
            // The commit is the generation boundary: once it returns, the generation
            // survives a crash; before, resume redoes it identically.
            store
                .commit_generation(&self.run_id.0, &told.record, &told.changed, commit.as_ref())
                .await?;
            if told.record.learner.is_some() {
                self.learner_record = told.record.learner.clone();
            }
            self.next_generation = g + 1;
            let digest = told.record.archive_digest;
            engine.set_status(self.status(RunState::Running, &told.metrics, digest.clone()));
            progress(&GenerationReport {
                generation: g,
                generations_total: total,
                metrics: told.metrics,
                evaluations: self.step.evaluations(),
                evaluations_per_second: n as f64 / started.elapsed().as_secs_f64().max(1e-9),
                digest,
            });
        }
        Ok(RunOutcome::Finished)
    }

    /// Tells the step the generation's results (off the async runtime's threads: with
    /// `occupancy_sinkhorn` the insertion takes seconds), then the learner its transitions.
    async fn tell(
        &mut self,
        g: u64,
        asked: Asked,
        results: Vec<TaskOutput>,
        started: Instant,
    ) -> Result<(Told, Option<LearnerCommit>), RunError> {
        let step = &mut self.step;
        let with_transitions = self.learner.is_some();
        let mut told = cpu_bound(|| step.tell(g, asked, results, with_transitions, started))?;
        let mut commit = None;
        if let (Some(learner), Some(rows)) = (&self.learner, told.transitions.take()) {
            let learned = learner.tell(g, rows).await?;
            told.record.learner = told
                .stats
                .filter(|s| s.critic_steps > 0)
                .map(|s| learner::record(&learned, &s, told.greedy_fitness));
            commit = Some(learned.commit);
        }
        told.record.duration_ms = started.elapsed().as_millis() as i64;
        Ok((told, commit))
    }
}
