//! The generation loop: ask, lease, collect, tell in task order, commit.

use crate::blocking::cpu_bound;
use crate::config::RunConfig;
use crate::engine::{Engine, GenerationState, GenerationTasks, TaskOutput};
use crate::heartbeat::Heartbeat;
use crate::learner::{self, Learner, LearnerError};
use crate::setup::PreparedRun;
use crate::status::{LearnerReport, StatusReport, descriptor_name};
use crate::storage::{EliteRecord, GenerationRecord, LearnerRecord, RunState, Store, StoreError};
use crate::untrusted::{MAX_MESSAGE_CHARS, shown};
use elites_common::archive::{AddStatus, Archive, Elite, Insertion};
use elites_common::emitter::IsoLineEmitter;
use elites_common::evaluation::Evaluation;
use elites_common::ids::CellIndex;
use elites_common::ids::RunId;
use elites_common::metrics::ArchiveMetrics;
use elites_common::policy;
use elites_common::seed::{self, Stream};
use elites_common::td3::TrainStats;
use rand::Rng;
use std::collections::BTreeSet;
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

/// The checkpoint of the random streams: every stream is derived from the run seed
/// and counters, so the next generation number is the whole state.
fn rng_checkpoint(seed: u64, next_generation: u64) -> Vec<u8> {
    serde_json::json!({ "scheme": "derive-v1", "seed": seed, "next_generation": next_generation })
        .to_string()
        .into_bytes()
}

/// A run in memory, positioned at its next generation.
pub struct Driver {
    run_id: RunId,
    prepared: PreparedRun,
    emitter: IsoLineEmitter,
    next_generation: u64,
    evaluations: u64,
    learner: Option<Learner>,
    learner_record: Option<LearnerRecord>,
    /// Offspring of the run so far whose evaluation failed because of their policy.
    policy_failures: u64,
    heartbeat_every: Duration,
}

/// The genomes of a generation and where they came from.
struct Asked {
    genomes: Vec<Arc<[f32]>>,
    /// Task index of the greedy actor, if it is evaluated this generation.
    greedy: Option<usize>,
    /// The learner's training figures of this generation.
    stats: Option<TrainStats>,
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
    ) -> Self {
        let emitter = IsoLineEmitter::new(prepared.config.emitter.iso_line());
        Self {
            run_id,
            emitter,
            next_generation: last_generation.map_or(0, |g| g + 1),
            evaluations,
            prepared,
            learner,
            learner_record,
            policy_failures: 0,
            heartbeat_every: HEARTBEAT_EVERY,
        }
    }

    /// Continues counting policy failures from `count` (a resumed run's committed count).
    pub fn with_policy_failures(mut self, count: u64) -> Self {
        self.policy_failures = count;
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
        &self.prepared.archive
    }

    /// The run's configuration.
    pub fn config(&self) -> &RunConfig {
        &self.prepared.config
    }

    /// The evaluation spec workers receive.
    pub fn spec(&self) -> &elites_common::task::SpecBundle {
        &self.prepared.spec
    }

    /// The run's status for status queries (the live worker count is the engine's).
    fn status(&self, state: RunState, metrics: &ArchiveMetrics, digest: String) -> StatusReport {
        let c = &self.prepared.config;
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
            evaluations: self.evaluations,
            policy_failures: self.policy_failures,
            filled: metrics.filled as u64,
            cells: metrics.cells as u64,
            connected_workers: None,
            environment: c.env.name.clone(),
            descriptor: descriptor_name(c),
            seed: c.seed,
            learner: self.learner_report(),
        }
    }

    fn learner_report(&self) -> Option<LearnerReport> {
        let capacity = self.learner.as_ref()?.capacity();
        self.learner_record
            .as_ref()
            .map(|r| LearnerReport::from_record(r, capacity))
    }

    fn publish(&self, engine: &Engine, state: RunState) {
        let metrics = self.prepared.archive.metrics(self.prepared.fitness_offset);
        engine.set_status(self.status(state, &metrics, self.prepared.archive.digest()));
    }

    /// The genomes of generation `g`: the random initial population; then, with the
    /// learner, its policy-gradient offspring and the greedy actor, and Iso+LineDD
    /// offspring for the rest of the batch.
    ///
    /// Should every offspring so far have failed because of its policy, the archive is
    /// empty and Iso+LineDD has no parents: its share of the batch is then drawn at random
    /// like the initial population, from streams of generation `g`.
    async fn ask(&self, g: u64) -> Result<Asked, RunError> {
        let c = &self.prepared.config;
        if g == 0 {
            let genomes = self.random_genomes(c.emitter.initial_batch, |i| vec![i])?;
            return Ok(Asked {
                genomes,
                greedy: None,
                stats: None,
            });
        }
        let batch = c.emitter.batch_size;
        let mut genomes = Vec::with_capacity(batch);
        let (mut greedy, mut stats) = (None, None);
        if let Some(learner) = &self.learner {
            let n_pg = c.pga.pg_offspring(batch);
            let parents = self.pg_parents(g, n_pg.saturating_sub(1));
            let emitted = learner.emit(g, parents).await?;
            genomes.extend(emitted.offspring);
            if n_pg > 0 {
                greedy = Some(genomes.len());
                genomes.push(emitted.greedy);
            }
            stats = Some(emitted.stats);
        }
        let rest = batch - genomes.len();
        if self.prepared.archive.is_empty() {
            genomes.extend(self.random_genomes(rest, |i| vec![g, i])?);
        } else {
            let mut rng = seed::rng(seed::derive(c.seed, Stream::Emitter, &[g]));
            let offspring = self.emitter.ask(&self.prepared.archive, rest, &mut rng)?;
            genomes.extend(offspring.into_iter().map(Into::into));
        }
        Ok(Asked {
            genomes,
            greedy,
            stats,
        })
    }

    /// `n` random genomes of the policy's initialisation, genome `i` from the initial
    /// population stream at `path(i)`.
    fn random_genomes(
        &self,
        n: usize,
        path: impl Fn(u64) -> Vec<u64>,
    ) -> Result<Vec<Arc<[f32]>>, RunError> {
        let c = &self.prepared.config;
        let layout = self.prepared.spec.spec.layout()?;
        Ok((0..n as u64)
            .map(|i| {
                let mut rng = seed::rng(seed::derive(c.seed, Stream::InitialPopulation, &path(i)));
                policy::init_genome(&layout, &c.policy, &mut rng).into()
            })
            .collect())
    }

    /// `n` elites drawn uniformly with replacement from the filled cells (in cell order),
    /// one `random_range` each from the generation's parent stream.
    fn pg_parents(&self, g: u64, n: usize) -> Vec<Arc<[f32]>> {
        let c = &self.prepared.config;
        let filled: Vec<&[f32]> = self
            .prepared
            .archive
            .iter()
            .map(|(_, e)| e.genome.as_slice())
            .collect();
        if filled.is_empty() {
            return Vec::new();
        }
        let mut rng = seed::rng(seed::derive(
            c.seed,
            Stream::Learner,
            &[learner::PARENTS, g],
        ));
        (0..n)
            .map(|_| filled[rng.random_range(0..filled.len())].into())
            .collect()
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
        engine.serve_run(self.run_id.clone(), Arc::clone(&self.prepared.spec));
        self.publish(engine, RunState::Running);
        let total = self.prepared.config.generations;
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
        engine.end_generation();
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
            let genomes = asked.genomes.clone();
            let c = &self.prepared.config;
            let seeds: Vec<u64> = (0..genomes.len() as u32)
                .map(|i| seed::task_seed(c.seed, g, i))
                .collect();
            engine.begin_generation(GenerationTasks {
                run_id: self.run_id.clone(),
                generation: g,
                spec_hash: self.prepared.spec.hash.clone(),
                descriptor_dim: self.prepared.descriptor_dim,
                genomes: genomes.clone(),
                seeds,
            });
            let results = loop {
                match engine.check_generation() {
                    GenerationState::Complete(r) => break r,
                    GenerationState::Failed(why) => return Err(RunError::TaskFailed(why)),
                    GenerationState::Waiting => {}
                }
                tokio::select! {
                    () = engine.wait_progress(Duration::from_millis(200)) => {}
                    () = shutdown.cancelled() => return Ok(RunOutcome::Interrupted),
                }
                engine.tick();
            };
            engine.end_generation();
            let n = results.len();
            let told = self.tell(g, asked, results, started).await?;
            // The commit is the generation boundary: once it returns, the generation
            // survives a crash; before, resume redoes it identically.
            store
                .commit_generation(
                    &self.run_id.0,
                    &told.record,
                    &told.changed,
                    told.learner.as_ref(),
                )
                .await?;
            if told.record.learner.is_some() {
                self.learner_record = told.record.learner.clone();
            }
            self.policy_failures = told.record.policy_failures;
            self.next_generation = g + 1;
            let digest = told.record.archive_digest;
            engine.set_status(self.status(RunState::Running, &told.metrics, digest.clone()));
            progress(&GenerationReport {
                generation: g,
                generations_total: total,
                metrics: told.metrics,
                evaluations: self.evaluations,
                evaluations_per_second: n as f64 / started.elapsed().as_secs_f64().max(1e-9),
                digest,
            });
        }
        Ok(RunOutcome::Finished)
    }

    /// Inserts the generation's results in task order and hands their transitions to
    /// the learner. Offspring whose evaluation failed because of their policy are not
    /// inserted and give no transitions; they are counted in the run's policy failures.
    async fn tell(
        &mut self,
        g: u64,
        asked: Asked,
        mut results: Vec<TaskOutput>,
        started: Instant,
    ) -> Result<Told, RunError> {
        let n = results.len() as u64;
        let policy_failures = self.policy_failures + note_policy_failures(g, &results);
        let transitions = self.learner.as_ref().map(|_| {
            let total = results
                .iter()
                .map(|r| evaluated(r).map_or(0, |e| e.transitions.len()))
                .sum();
            let mut rows = Vec::with_capacity(total);
            for r in &mut results {
                if let TaskOutput::Evaluated(e) = r {
                    rows.extend_from_slice(&e.transitions);
                    e.transitions = Vec::new();
                }
            }
            rows
        });
        let greedy_fitness = asked
            .greedy
            .and_then(|i| results.get(i))
            .and_then(evaluated)
            .map(|e| e.fitness);
        let batch: Vec<Elite> = asked
            .genomes
            .into_iter()
            .zip(results)
            .filter_map(|(genome, r)| match r {
                TaskOutput::Evaluated(e) => Some(Elite {
                    genome: genome.to_vec(),
                    fitness: e.fitness,
                    descriptor: e.descriptor,
                    reached_goal: e.reached_goal,
                    generation: g,
                }),
                TaskOutput::PolicyFailed(_) => None,
            })
            .collect();
        // A few milliseconds of CPU (the nearest-cell search is parallel inside).
        let archive = &mut self.prepared.archive;
        let insertions = cpu_bound(|| archive.insert_batch(batch))?;
        self.evaluations += n;
        let metrics = archive.metrics(self.prepared.fitness_offset);
        let changed = changed_elites(archive, &insertions);
        let (learner_commit, learner_record) = match (&self.learner, transitions) {
            (Some(learner), Some(rows)) => {
                let told = learner.tell(g, rows).await?;
                let record = asked
                    .stats
                    .filter(|s| s.critic_steps > 0)
                    .map(|s| learner::record(&told, &s, greedy_fitness));
                (Some(told.commit), record)
            }
            _ => (None, None),
        };
        let archive = &self.prepared.archive;
        let mut record = generation_record(
            archive,
            &metrics,
            g,
            self.evaluations,
            rng_checkpoint(self.prepared.config.seed, g + 1),
            started.elapsed().as_millis() as i64,
        );
        record.learner = learner_record;
        record.policy_failures = policy_failures;
        Ok(Told {
            changed,
            record,
            metrics,
            learner: learner_commit,
        })
    }
}

/// The evaluation of a task's output, unless its policy failed.
fn evaluated(output: &TaskOutput) -> Option<&Evaluation> {
    match output {
        TaskOutput::Evaluated(e) => Some(e),
        TaskOutput::PolicyFailed(_) => None,
    }
}

/// Counts (and logs) the offspring of generation `g` whose policy failed.
fn note_policy_failures(g: u64, results: &[TaskOutput]) -> u64 {
    let mut failed = results.iter().enumerate().filter_map(|(i, r)| match r {
        TaskOutput::PolicyFailed(why) => Some((i, why)),
        TaskOutput::Evaluated(_) => None,
    });
    let Some((first, why)) = failed.next() else {
        return 0;
    };
    let count = 1 + failed.count() as u64;
    tracing::info!(
        generation = g,
        count,
        "offspring failed because of their policy and are not inserted (first: task {first}: {})",
        shown(why, MAX_MESSAGE_CHARS)
    );
    count
}

/// What telling a generation produced.
struct Told {
    record: GenerationRecord,
    changed: Vec<EliteRecord>,
    metrics: ArchiveMetrics,
    learner: Option<crate::storage::LearnerCommit>,
}

/// The committed record of generation `generation` of `archive`.
pub fn generation_record(
    archive: &Archive,
    metrics: &ArchiveMetrics,
    generation: u64,
    evaluations: u64,
    rng_state: Vec<u8>,
    duration_ms: i64,
) -> GenerationRecord {
    GenerationRecord {
        generation,
        filled: metrics.filled as u64,
        coverage: metrics.coverage,
        qd_score: metrics.qd_score,
        max_fitness: metrics.max_fitness,
        mean_fitness: metrics.mean_fitness,
        solved: metrics.solved,
        evaluations,
        archive_digest: archive.digest(),
        rng_state,
        committed_at_ms: unix_ms(),
        duration_ms,
        // Set by the caller, which counts them.
        policy_failures: 0,
        learner: None,
    }
}

/// The stored form of the cells a batch changed (each cell once, in cell order).
pub fn changed_elites(archive: &Archive, insertions: &[Insertion]) -> Vec<EliteRecord> {
    let cells: BTreeSet<CellIndex> = insertions
        .iter()
        .filter(|i| i.status != AddStatus::NotAdded)
        .map(|i| i.cell)
        .collect();
    cells
        .into_iter()
        .filter_map(|cell| {
            let e = archive.get(cell)?;
            Some(EliteRecord {
                cell: cell.0,
                fitness: e.fitness,
                descriptor: e.descriptor.clone(),
                genome: e.genome.clone(),
                reached_goal: e.reached_goal,
                generation: e.generation,
            })
        })
        .collect()
}
