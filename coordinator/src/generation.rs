//! One generation as a synchronous ask/tell step over a run's quality-diversity state:
//! [`GenerationStep::ask`] gives the generation's genomes, [`GenerationStep::tell`] takes
//! their results in task order and gives what to commit. No I/O and no waiting: the driver
//! calls it off the async runtime's threads, the generation benchmark calls it directly.
//! The learner's part (policy-gradient offspring, replay buffer) is the caller's: the
//! step takes its offspring and hands back the generation's transitions.

use crate::config::RunConfig;
use crate::driver::{RunError, unix_ms};
use crate::engine::{GenerationTasks, TaskOutput};
use crate::learner::{self, Emitted};
use crate::setup::PreparedRun;
use crate::storage::{EliteRecord, GenerationRecord, ProjectedCell, ProjectedRecord};
use elites_common::archive::{AddStatus, Archive, Elite, Insertion};
use elites_common::emitter::IsoLineEmitter;
use elites_common::evaluation::Evaluation;
use elites_common::ids::{CellIndex, RunId};
use elites_common::metrics::ArchiveMetrics;
use elites_common::policy;
use elites_common::projected::{self, ProjectedError, ProjectedMetrics, ReferenceRepertoire};
use elites_common::seed::{self, Stream};
use elites_common::td3::TrainStats;
use rand::Rng;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Instant;

/// A run's quality-diversity state between generations: its prepared archive and spec,
/// the Iso+LineDD emitter, and the counts that go into each generation's record.
pub struct GenerationStep {
    prepared: PreparedRun,
    emitter: IsoLineEmitter,
    evaluations: u64,
    policy_failures: u64,
    /// Projected metrics of the archive as it is now; `None` without a reference space.
    projected: Option<ProjectedMetrics>,
}

/// The genomes of a generation and where they came from.
#[derive(Debug, Clone)]
pub struct Asked {
    /// One genome per task, in task order.
    pub genomes: Vec<Arc<[f32]>>,
    /// Task index of the greedy actor, if it is evaluated this generation.
    pub greedy: Option<usize>,
    /// The learner's training figures of this generation.
    pub stats: Option<TrainStats>,
}

/// What telling a generation gave.
#[derive(Debug)]
pub struct Told {
    /// The generation's record (its learner figures are the caller's to add).
    pub record: GenerationRecord,
    /// The cells the generation changed, in stored form.
    pub changed: Vec<EliteRecord>,
    /// Archive metrics after the generation.
    pub metrics: ArchiveMetrics,
    /// The generation's transitions in task order, when asked for (for the learner).
    pub transitions: Option<Vec<f32>>,
    /// The greedy actor's fitness, if it was evaluated and its policy did not fail.
    pub greedy_fitness: Option<f32>,
    /// The learner's training figures of this generation.
    pub stats: Option<TrainStats>,
}

impl GenerationStep {
    /// The step of `prepared`, with `evaluations` and `policy_failures` so far.
    ///
    /// Fails when an elite's φ′ does not fit the run's reference tessellation.
    pub fn new(
        prepared: PreparedRun,
        evaluations: u64,
        policy_failures: u64,
    ) -> Result<Self, ProjectedError> {
        let emitter = IsoLineEmitter::new(prepared.config.emitter.iso_line());
        let projected = prepared
            .accumulated
            .as_ref()
            .map(|accumulated| {
                projected_metrics(&prepared.archive, accumulated, prepared.fitness_offset)
            })
            .transpose()?;
        Ok(Self {
            prepared,
            emitter,
            evaluations,
            policy_failures,
            projected,
        })
    }

    /// Projected and accumulated projected metrics of the archive as it is now; `None`
    /// when the run has no reference space.
    pub fn projected_metrics(&self) -> Option<ProjectedMetrics> {
        self.projected
    }

    /// Continues counting policy failures from `count` (a resumed run's committed count).
    pub fn continue_policy_failures(&mut self, count: u64) {
        self.policy_failures = count;
    }

    /// The run as prepared (archive in its current state, spec, configuration).
    pub fn prepared(&self) -> &PreparedRun {
        &self.prepared
    }

    /// The run's configuration.
    pub fn config(&self) -> &RunConfig {
        &self.prepared.config
    }

    /// The archive in its current state.
    pub fn archive(&self) -> &Archive {
        &self.prepared.archive
    }

    /// Evaluations so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// Offspring so far whose evaluation failed because of their policy.
    pub fn policy_failures(&self) -> u64 {
        self.policy_failures
    }

    /// How many policy-gradient offspring (the greedy actor included) a generation has.
    pub fn pg_offspring(&self) -> usize {
        let c = &self.prepared.config;
        c.pga.pg_offspring(c.emitter.batch_size)
    }

    /// The parents of generation `g`'s policy-gradient offspring (the greedy actor is not
    /// among them): elites drawn uniformly with replacement from the filled cells (in
    /// cell order), one `random_range` each from the generation's parent stream.
    pub fn pg_parents(&self, g: u64) -> Vec<Arc<[f32]>> {
        let n = self.pg_offspring().saturating_sub(1);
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
            self.prepared.config.seed,
            Stream::Learner,
            &[learner::PARENTS, g],
        ));
        (0..n)
            .map(|_| filled[rng.random_range(0..filled.len())].into())
            .collect()
    }

    /// The genomes of generation `g`: the random initial population; then the learner's
    /// policy-gradient offspring and greedy actor (`learned`, emitted from
    /// [`Self::pg_parents`]), and Iso+LineDD offspring for the rest of the batch.
    ///
    /// Should every offspring so far have failed because of its policy, the archive is
    /// empty and Iso+LineDD has no parents: its share of the batch is then drawn at random
    /// like the initial population, from streams of generation `g`.
    pub fn ask(&self, g: u64, learned: Option<Emitted>) -> Result<Asked, RunError> {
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
        if let Some(emitted) = learned {
            genomes.extend(emitted.offspring);
            if self.pg_offspring() > 0 {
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

    /// The tasks of generation `g` of run `run_id`, one per asked genome, with their seeds.
    pub fn tasks(&self, run_id: &RunId, g: u64, asked: &Asked) -> GenerationTasks {
        let c = &self.prepared.config;
        GenerationTasks {
            run_id: run_id.clone(),
            generation: g,
            spec_hash: self.prepared.spec.hash.clone(),
            descriptor_dim: self.prepared.descriptor_dim,
            genomes: asked.genomes.clone(),
            seeds: (0..asked.genomes.len() as u32)
                .map(|i| seed::task_seed(c.seed, g, i))
                .collect(),
        }
    }

    /// Inserts generation `g`'s results (in task order) and gives its record. Offspring
    /// whose evaluation failed because of their policy are not inserted and give no
    /// transitions; they are counted in the run's policy failures. With `transitions`,
    /// the evaluations' transitions are handed back in task order.
    pub fn tell(
        &mut self,
        g: u64,
        asked: Asked,
        mut results: Vec<TaskOutput>,
        transitions: bool,
        started: Instant,
    ) -> Result<Told, RunError> {
        let n = results.len() as u64;
        let policy_failures = self.policy_failures + note_policy_failures(g, &results);
        let transitions = transitions.then(|| take_transitions(&mut results));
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
                    projected: e.projected,
                    reached_goal: e.reached_goal,
                    generation: g,
                }),
                TaskOutput::PolicyFailed(_) => None,
            })
            .collect();
        // φ′ and fitness of each row, for the accumulated projected repertoire.
        let rows: Vec<(Vec<f32>, f32)> = match self.prepared.accumulated {
            Some(_) => batch
                .iter()
                .map(|e| (e.projected.clone(), e.fitness))
                .collect(),
            None => Vec::new(),
        };
        let archive = &mut self.prepared.archive;
        let ties = seed::derive(self.prepared.config.seed, Stream::Survival, &[g]);
        let insertions = archive.insert_generation(batch, ties)?;
        let mut projected = None;
        if let Some(accumulated) = &mut self.prepared.accumulated {
            // Every inserted row (New or Improved), in task order, even one a later row of
            // the batch replaced.
            let mut raised = BTreeMap::new();
            for ((phi, fitness), insertion) in rows.iter().zip(&insertions) {
                if insertion.status != AddStatus::NotAdded
                    && let Some(cell) = accumulated.insert(phi, *fitness)?
                {
                    raised.insert(cell, *fitness);
                }
            }
            let m = projected_metrics(archive, accumulated, self.prepared.fitness_offset)?;
            self.projected = Some(m);
            projected = Some(ProjectedRecord {
                coverage: m.projected.coverage,
                qd_score: m.projected.qd_score,
                accumulated_coverage: m.accumulated.coverage,
                accumulated_qd_score: m.accumulated.qd_score,
                raised: raised
                    .into_iter()
                    .map(|(cell, fitness)| ProjectedCell { cell, fitness })
                    .collect(),
            });
        }
        self.evaluations += n;
        self.policy_failures = policy_failures;
        let metrics = archive.metrics(self.prepared.fitness_offset);
        let changed = changed_elites(archive, &insertions);
        let mut record = generation_record(
            archive,
            &metrics,
            g,
            self.evaluations,
            rng_checkpoint(self.prepared.config.seed, g + 1),
            started.elapsed().as_millis() as i64,
        );
        record.policy_failures = policy_failures;
        record.projected = projected;
        Ok(Told {
            record,
            changed,
            metrics,
            transitions,
            greedy_fitness,
            stats: asked.stats,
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
}

/// The transitions of the evaluated results, in task order, taken out of them.
fn take_transitions(results: &mut [TaskOutput]) -> Vec<f32> {
    let total = results
        .iter()
        .map(|r| evaluated(r).map_or(0, |e| e.transitions.len()))
        .sum();
    let mut rows = Vec::with_capacity(total);
    for r in results {
        if let TaskOutput::Evaluated(e) = r {
            rows.extend_from_slice(&e.transitions);
            e.transitions = Vec::new();
        }
    }
    rows
}

/// The checkpoint of the random streams: every stream is derived from the run seed
/// and counters, so the next generation number is the whole state.
fn rng_checkpoint(seed: u64, next_generation: u64) -> Vec<u8> {
    serde_json::json!({ "scheme": "derive-v1", "seed": seed, "next_generation": next_generation })
        .to_string()
        .into_bytes()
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
        crate::untrusted::shown(why, crate::untrusted::MAX_MESSAGE_CHARS)
    );
    count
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
        projected: None,
    }
}

/// The projected metrics of `archive` (its elites projected onto `accumulated`'s reference
/// tessellation) and of the accumulated repertoire, `offset` added to every fitness.
pub fn projected_metrics(
    archive: &Archive,
    accumulated: &ReferenceRepertoire,
    offset: f64,
) -> Result<ProjectedMetrics, ProjectedError> {
    let current = projected::project(
        accumulated.centroids(),
        archive
            .iter()
            .map(|(_, e)| (e.projected.as_slice(), e.fitness)),
    )?;
    Ok(ProjectedMetrics {
        projected: current.scores(offset),
        accumulated: accumulated.scores(offset),
    })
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
                projected: (!e.projected.is_empty()).then(|| e.projected.clone()),
            })
        })
        .collect()
}
