//! Plain data records exchanged with the store. They carry no algorithm types; the engine converts.

use std::fmt;
use std::str::FromStr;

/// Lifecycle state of a run as recorded in the database.
///
/// A process killed without warning leaves its run in [`RunState::Running`]; compare
/// [`RunSummary::heartbeat_at_ms`] with the current time to tell a live run from a stale one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunState {
    /// The run is (or was, if its heartbeat is stale) being advanced by a coordinator.
    Running,
    /// The run was stopped before its last generation and can be resumed.
    Interrupted,
    /// All generations were committed.
    Finished,
}

impl RunState {
    /// The text stored in the database: `running`, `interrupted` or `finished`.
    pub fn as_str(self) -> &'static str {
        match self {
            RunState::Running => "running",
            RunState::Interrupted => "interrupted",
            RunState::Finished => "finished",
        }
    }
}

impl fmt::Display for RunState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A run state string that is not one of `running`, `interrupted`, `finished`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown run state `{0}` (expected running, interrupted or finished)")]
pub struct ParseRunStateError(pub String);

impl FromStr for RunState {
    type Err = ParseRunStateError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "running" => Ok(RunState::Running),
            "interrupted" => Ok(RunState::Interrupted),
            "finished" => Ok(RunState::Finished),
            other => Err(ParseRunStateError(other.to_owned())),
        }
    }
}

/// A row-major matrix of `f32` with `dim` columns (for example CVT centroids, one per row).
///
/// Stored as little-endian `f32` bytes plus `dim`; values round-trip bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob2d {
    /// Number of columns; must be positive.
    pub dim: usize,
    /// `rows * dim` values, row after row.
    pub data: Vec<f32>,
}

impl Blob2d {
    /// Number of rows (`data.len() / dim`, 0 when `dim` is 0).
    pub fn rows(&self) -> usize {
        self.data.len().checked_div(self.dim).unwrap_or(0)
    }
}

/// Everything fixed when a run is created.
#[derive(Debug, Clone, PartialEq)]
pub struct NewRun {
    /// Unique, non-empty id of the run within the database.
    pub run_id: String,
    /// The run's configuration, verbatim.
    pub config_toml: String,
    /// The run seed; any `u64`, stored exactly.
    pub seed: u64,
    /// Number of generations the run is configured for.
    pub generations_total: u64,
    /// Hash of the specification the run was created from, to detect a changed config on resume.
    pub spec_hash: String,
    /// Creation time, milliseconds since the Unix epoch.
    pub created_at_ms: i64,
    /// Centroids of the archive's cells; the number of rows is the number of cells (none
    /// for a dominated-novelty population).
    pub archive_centroids: Blob2d,
    /// Centroids used by the occupancy descriptor, when it has any.
    pub occupancy_centroids: Option<Blob2d>,
    /// The reference tessellation of the projected metrics, when the environment has a
    /// reference space.
    pub projected_centroids: Option<Blob2d>,
    /// The places of a dominated-novelty population (then `archive_centroids` has no rows);
    /// `None` for a CVT archive.
    pub population: Option<u64>,
}

/// The elite currently held by one archive cell.
#[derive(Debug, Clone, PartialEq)]
pub struct EliteRecord {
    /// Cell index, below the number of archive centroids.
    pub cell: u32,
    /// Fitness; stored exactly (including `-0.0`), NaN is refused.
    pub fitness: f32,
    /// Behaviour descriptor; stored bit for bit.
    pub descriptor: Vec<f32>,
    /// Policy weights; stored bit for bit.
    pub genome: Vec<f32>,
    /// Whether the episode reached the environment's goal, for environments that have one.
    pub reached_goal: Option<bool>,
    /// Generation in which this elite entered the cell.
    pub generation: u64,
    /// Reference descriptor φ′ of the projected metrics; stored bit for bit. `None` for
    /// environments without a reference space and for elites stored before schema 4.
    pub projected: Option<Vec<f32>>,
}

/// One reference cell of the accumulated projected repertoire and its best fitness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedCell {
    /// Reference cell index.
    pub cell: u32,
    /// Best fitness of the policies inserted so far whose φ′ fell in it; stored exactly.
    pub fitness: f32,
}

/// Projected metrics of one generation (thesis Definition 27).
///
/// Floating-point values are stored exactly (including `-0.0`); NaN is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectedRecord {
    /// Projected coverage of the current elites, in percent of the reference cells.
    pub coverage: f64,
    /// Projected QD score of the current elites.
    pub qd_score: f64,
    /// Accumulated projected coverage (every policy inserted so far).
    pub accumulated_coverage: f64,
    /// Accumulated projected QD score.
    pub accumulated_qd_score: f64,
    /// The reference cells whose accumulated best this generation raised, with their new
    /// best, in cell order: written with the generation; a record read back has none (the
    /// whole accumulated repertoire is in [`StoredRun::accumulated_projected`]).
    pub raised: Vec<ProjectedCell>,
}

/// Metrics and checkpoint of one committed generation.
///
/// Floating-point values are stored exactly (including `-0.0`); NaN is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerationRecord {
    /// Generation index, starting at 0.
    pub generation: u64,
    /// Number of filled cells after this generation.
    pub filled: u64,
    /// Percentage of cells filled; `None` for a dominated-novelty population.
    pub coverage: Option<f64>,
    /// QD score after this generation.
    pub qd_score: f64,
    /// Best fitness in the archive, if any cell is filled.
    pub max_fitness: Option<f64>,
    /// Mean fitness over filled cells, if any.
    pub mean_fitness: Option<f64>,
    /// Whether the task counts as solved, for environments that define it.
    pub solved: Option<bool>,
    /// Cumulative number of evaluations up to and including this generation.
    pub evaluations: u64,
    /// Digest of the archive contents after this generation.
    pub archive_digest: String,
    /// Opaque checkpoint bytes for the engine, needed to resume after this generation.
    pub rng_state: Vec<u8>,
    /// Commit time, milliseconds since the Unix epoch.
    pub committed_at_ms: i64,
    /// Wall time the generation took, in milliseconds.
    pub duration_ms: i64,
    /// Offspring of the run so far whose evaluation failed because of the policy (non-finite
    /// or out-of-range results); they are not inserted.
    pub policy_failures: u64,
    /// Figures of the run's gradient learner after this generation; `None` for runs without a
    /// learner (and for every generation committed before schema 2).
    pub learner: Option<LearnerRecord>,
    /// Projected metrics after this generation; `None` for environments without a reference
    /// space (and for every generation committed before schema 4).
    pub projected: Option<ProjectedRecord>,
}

/// Per-generation figures of a PGA-MAP-Elites learner (TD3 critics and greedy actor), stored
/// with the generation row for status and history.
///
/// Floating-point values are stored exactly (including `-0.0`); NaN is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerRecord {
    /// Mean critic loss over this generation's training steps.
    pub critic_loss: f64,
    /// Mean Q value over this generation's training batches.
    pub mean_q: f64,
    /// Fitness of the greedy actor, when it was evaluated in this generation.
    pub greedy_fitness: Option<f64>,
    /// Number of transitions held by the replay buffer after this generation.
    pub replay_size: u64,
    /// Cumulative number of critic training steps up to and including this generation.
    pub critic_steps: u64,
}

/// The transitions one generation appended to a run's FIFO replay buffer.
///
/// Rows are numbered by the buffer's total-insert counter (the first row ever inserted is 0),
/// so the chunk holds rows `first_row .. first_row + rows`. `data` is `rows` rows of equal
/// width, little-endian `f32`, opaque to the store (it only checks that the length is a
/// positive multiple of `4 * rows`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayChunk {
    /// The generation that appended these rows.
    pub generation: u64,
    /// The buffer's total-insert counter before this chunk.
    pub first_row: u64,
    /// Number of rows; positive.
    pub rows: u64,
    /// `rows * width` little-endian `f32` values.
    pub data: Vec<u8>,
}

impl ReplayChunk {
    /// The total-insert counter after this chunk: `first_row + rows`.
    pub fn end_row(&self) -> u64 {
        self.first_row.saturating_add(self.rows)
    }
}

/// The learner's part of one generation commit (see
/// [`Store::commit_generation`](super::Store::commit_generation)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LearnerCommit {
    /// The learner state after this generation (opaque, versioned by its producer); replaces
    /// the run's previous one.
    pub state: Vec<u8>,
    /// The rows this generation appended to the replay buffer; `None` when it appended none.
    /// Its `generation` must be the committed generation and its `first_row` must continue
    /// the run's stored chunks.
    pub chunk: Option<ReplayChunk>,
    /// The oldest row still held by the FIFO (total inserts minus the rows it holds). Every
    /// chunk of the run with `first_row + rows <= keep_from_row` is deleted; a chunk that is
    /// only partly overwritten is kept whole.
    pub keep_from_row: u64,
}

/// What a run listing shows about a run, read from one row per run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Id of the run.
    pub run_id: String,
    /// Recorded state; see [`RunState`] about runs whose process died.
    pub state: RunState,
    /// The run seed.
    pub seed: u64,
    /// Number of generations the run is configured for.
    pub generations_total: u64,
    /// Last committed generation, `None` before the first commit.
    pub last_generation: Option<u64>,
    /// The record of [`Self::last_generation`].
    pub latest: Option<GenerationRecord>,
    /// Creation time, milliseconds since the Unix epoch.
    pub created_at_ms: i64,
    /// Last sign of life (heartbeat, commit or state change), milliseconds since the Unix epoch.
    pub heartbeat_at_ms: i64,
    /// Hash of the specification the run was created from.
    pub spec_hash: String,
    /// Number of archive cells (0 for a dominated-novelty population).
    pub archive_cells: u64,
    /// The places of a dominated-novelty population; `None` for a CVT archive.
    pub population: Option<u64>,
    /// The resolved configuration the run was created with (TOML).
    pub config_toml: String,
    /// Learner figures of [`Self::latest`] (a copy of its `learner`), `None` for runs without
    /// a learner or before the first commit.
    pub learner: Option<LearnerRecord>,
}

/// A run as needed to resume it: summary, fixed data and the current archive.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredRun {
    /// The same summary [`Store::run_summary`](super::Store::run_summary) returns.
    pub summary: RunSummary,
    /// The run's configuration, verbatim.
    pub config_toml: String,
    /// Centroids of the archive's cells.
    pub archive_centroids: Blob2d,
    /// Centroids used by the occupancy descriptor, when it has any.
    pub occupancy_centroids: Option<Blob2d>,
    /// Current elites in cell order.
    pub elites: Vec<EliteRecord>,
    /// The reference tessellation of the projected metrics, if the run has one.
    pub projected_centroids: Option<Blob2d>,
    /// The accumulated projected repertoire: its filled reference cells in cell order.
    pub accumulated_projected: Vec<ProjectedCell>,
}
