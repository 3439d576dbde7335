//! Persistent storage of runs in one SQLite file (many runs per file).
//!
//! The store knows nothing of the algorithm: it keeps plain records ([`NewRun`], [`EliteRecord`],
//! [`GenerationRecord`], ...) that the engine converts to and from its own types. One committed
//! generation is one transaction: the generation row (metrics and checkpoint), the changed
//! elites of the current archive, the run's row and, for runs with a gradient learner, the
//! learner state and the replay buffer's new rows move together or not at all.
//!
//! Replay buffer: a run's FIFO buffer is stored as a rolling window of per-generation
//! [`ReplayChunk`]s. Each commit appends the chunk of rows that generation inserted and deletes
//! the chunks whose rows the FIFO has all overwritten, so a commit writes one chunk, never the
//! whole buffer. SQLite reuses the pages freed by the deletes (within the same transaction),
//! so the file settles at about the size of one full buffer per run and does not grow further.
//!
//! Durability: the database runs in WAL mode with `synchronous=NORMAL`. A committed generation
//! survives the death of the process (including `SIGKILL`); an operating-system crash or power
//! loss may lose the most recent commits but never corrupts the file.
//!
//! Ownership: every database created here carries `PRAGMA application_id =`
//! [`APPLICATION_ID`]. Opening an existing file that is not an elites database fails with
//! [`StoreError::NotOurs`] before anything is written, leaving the file byte for byte unchanged.
//!
//! Schema: the migrations in `coordinator/migrations` are applied on open by a runner of ours,
//! not by sqlx's `Migrator::run`, which takes no lock on SQLite: several processes may create or
//! upgrade one file at the same moment, and the runner applies every pending migration, with
//! the probe and the application id of a fresh file, in one `BEGIN IMMEDIATE` transaction. It
//! keeps sqlx's bookkeeping (`_sqlx_migrations`) exactly, so databases of earlier builds open
//! unchanged; see the `schema` module.

mod claims;
mod codec;
mod error;
mod records;
mod schema;
#[cfg(test)]
mod tests;

use std::collections::HashSet;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteConnection, SqliteJournalMode, SqlitePool, SqlitePoolOptions,
    SqliteRow, SqliteSynchronous,
};
use sqlx::{Connection, Row};
use tokio_stream::StreamExt;

use codec::Corruption;
pub use error::StoreError;
pub use records::{
    Blob2d, EliteRecord, GenerationRecord, LearnerCommit, LearnerRecord, NewRun,
    ParseRunStateError, ReplayChunk, RunState, RunSummary, StoredRun,
};

/// `PRAGMA application_id` of an elites database (`"ELIT"` in ASCII).
pub const APPLICATION_ID: i32 = 0x454C_4954;

/// How long a statement waits for another connection's write lock before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(10);

/// Upper bound on pooled connections; SQLite serialises writers anyway.
const MAX_CONNECTIONS: u32 = 4;

/// The first 16 bytes of every SQLite database file.
const SQLITE_HEADER: &[u8; 16] = b"SQLite format 3\0";

/// Primary result code of `SQLITE_NOTADB`.
const SQLITE_NOTADB: i64 = 26;

static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations");

/// Columns of a run summary, joined with the run's latest generation (prefixed `g_`).
const SUMMARY_SELECT: &str = "SELECT r.run_id, r.state, r.seed, r.generations_total, \
     r.last_generation, r.created_at_ms, r.heartbeat_at_ms, r.spec_hash, \
     r.archive_cells, r.config_toml, \
     g.generation AS g_generation, g.filled AS g_filled, g.coverage AS g_coverage, \
     g.qd_score AS g_qd_score, g.max_fitness AS g_max_fitness, g.mean_fitness AS g_mean_fitness, \
     g.solved AS g_solved, g.evaluations AS g_evaluations, g.archive_digest AS g_archive_digest, \
     g.rng_state AS g_rng_state, g.committed_at_ms AS g_committed_at_ms, \
     g.duration_ms AS g_duration_ms, g.critic_loss AS g_critic_loss, g.mean_q AS g_mean_q, \
     g.greedy_fitness AS g_greedy_fitness, g.replay_size AS g_replay_size, \
     g.critic_steps AS g_critic_steps, g.policy_failures AS g_policy_failures \
     FROM runs r LEFT JOIN generations g \
     ON g.run_id = r.run_id AND g.generation = r.last_generation";

const GENERATION_COLUMNS: &str = "generation, filled, coverage, qd_score, max_fitness, \
     mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, duration_ms, \
     critic_loss, mean_q, greedy_fitness, replay_size, critic_steps, policy_failures";

const ELITE_COLUMNS: &str = "cell, fitness, descriptor, genome, reached_goal, generation";

/// A handle on one run database. Cheap to clone; clones share one connection pool and one
/// owner token (see [`Store::owner`]).
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    path: Arc<PathBuf>,
    owner: Arc<str>,
}

impl Store {
    /// Opens the database at `path`, creating it (and its schema) if the file is missing or
    /// empty, and applies pending migrations.
    ///
    /// An existing file that is not an elites database (not SQLite, another application id,
    /// or foreign tables) gives [`StoreError::NotOurs`] and is not modified.
    pub async fn open(path: &Path) -> Result<Store, StoreError> {
        Self::open_with(path, true).await
    }

    /// Opens an existing elites database; never creates a file. A missing path gives
    /// [`StoreError::NotFound`]; an empty file or empty database gives [`StoreError::NotOurs`].
    pub async fn open_existing(path: &Path) -> Result<Store, StoreError> {
        Self::open_with(path, false).await
    }

    /// The path this store was opened with.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes all connections, checkpointing the WAL. Other clones become unusable.
    pub async fn close(&self) {
        // Fold the write-ahead log into the main file, so that after a clean exit the
        // database is one self-contained file. A failure here loses nothing: the WAL
        // stays and SQLite replays it on the next open.
        if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&self.pool)
            .await
        {
            tracing::debug!("checkpoint on close failed: {e}");
        }
        self.pool.close().await;
    }

    async fn open_with(path: &Path, create: bool) -> Result<Store, StoreError> {
        let path = path.to_path_buf();
        match std::fs::metadata(&path) {
            Ok(meta) if !meta.is_file() => {
                return Err(not_ours(&path, "it is not a regular file"));
            }
            Ok(meta) => check_header(&path, meta.len(), create)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if !create {
                    return Err(StoreError::NotFound { path });
                }
            }
            Err(source) => return Err(StoreError::Io { path, source }),
        }

        // Look before touching: until the file is known to be ours (or fresh), this connection
        // sets no persistent pragma and writes nothing, so a foreign database is only read.
        let probe_options = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(create)
            .busy_timeout(BUSY_TIMEOUT);
        let mut conn = SqliteConnection::connect_with(&probe_options)
            .await
            .map_err(|e| open_error(&path, e))?;
        let outcome = match schema::prepare(&mut conn, &path, create).await {
            Ok(()) => schema::enable_wal(&mut conn, &path).await,
            Err(e) => Err(e),
        };
        let closed = conn.close().await;
        outcome?;
        closed.map_err(|e| open_error(&path, e))?;

        let options = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(false)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        let pool = SqlitePoolOptions::new()
            .max_connections(MAX_CONNECTIONS)
            .connect_with(options)
            .await
            .map_err(|e| open_error(&path, e))?;
        Ok(Store {
            pool,
            path: Arc::new(path),
            owner: claims::new_owner_token().into(),
        })
    }

    /// Records a new run in state `running`, owned by this store (see [`Self::claim_run`]),
    /// with no generation and its heartbeat at `created_at_ms`. Fails with
    /// [`StoreError::DuplicateRun`] if the id is taken.
    pub async fn create_run(&self, run: &NewRun) -> Result<(), StoreError> {
        if run.run_id.is_empty() {
            return Err(StoreError::Invalid {
                what: "run id is empty".to_owned(),
            });
        }
        let cells = codec::check_blob2d(&run.archive_centroids, "archive centroids")?;
        if cells == 0 {
            return Err(StoreError::Invalid {
                what: "archive centroids have no rows".to_owned(),
            });
        }
        let cells = codec::u64_to_i64(cells as u64, "archive cell count")?;
        let archive_dim = codec::u64_to_i64(run.archive_centroids.dim as u64, "archive dim")?;
        let occupancy = match &run.occupancy_centroids {
            Some(blob) => {
                codec::check_blob2d(blob, "occupancy centroids")?;
                let dim = codec::u64_to_i64(blob.dim as u64, "occupancy dim")?;
                Some((dim, codec::f32s_to_bytes(&blob.data)))
            }
            None => None,
        };
        let generations_total = codec::u64_to_i64(run.generations_total, "generations total")?;

        let inserted = sqlx::query(
            "INSERT INTO runs (run_id, state, config_toml, seed, generations_total, spec_hash, \
             created_at_ms, heartbeat_at_ms, last_generation, evaluations, archive_cells, \
             archive_dim, archive_centroids, occupancy_dim, occupancy_centroids, owner) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, NULL, 0, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&run.run_id)
        .bind(RunState::Running.as_str())
        .bind(&run.config_toml)
        .bind(codec::seed_to_i64(run.seed))
        .bind(generations_total)
        .bind(&run.spec_hash)
        .bind(run.created_at_ms)
        .bind(run.created_at_ms)
        .bind(cells)
        .bind(archive_dim)
        .bind(codec::f32s_to_bytes(&run.archive_centroids.data))
        .bind(occupancy.as_ref().map(|(dim, _)| *dim))
        .bind(occupancy.map(|(_, bytes)| bytes))
        .bind(&*self.owner)
        .execute(&self.pool)
        .await;
        match inserted {
            Ok(_) => Ok(()),
            Err(sqlx::Error::Database(e)) if e.is_unique_violation() => {
                Err(StoreError::DuplicateRun {
                    run: run.run_id.clone(),
                    path: self.path.to_path_buf(),
                })
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Commits one generation in a single transaction: checks that this store owns the run
    /// ([`StoreError::ClaimLost`] otherwise) and that `record.generation` follows the last
    /// committed one (0 for the first), upserts the `changed` elites into the current
    /// archive, appends the generation row and updates the run (last generation, evaluations,
    /// state `running`, heartbeat at `record.committed_at_ms`). On any error nothing changes.
    ///
    /// With `learner`, the same transaction also replaces the run's learner state (see
    /// [`Self::learner_state`]), appends its replay chunk and deletes the run's chunks that lie
    /// wholly before [`LearnerCommit::keep_from_row`]. The chunk must belong to
    /// `record.generation`, start where the run's stored chunks end and have their row width,
    /// and `keep_from_row` must not pass the end of the rows; otherwise
    /// [`StoreError::Invalid`]. Once a run has committed learner state, every later commit must
    /// carry it, so that the stored state never lags the archive.
    pub async fn commit_generation(
        &self,
        run_id: &str,
        record: &GenerationRecord,
        changed: &[EliteRecord],
        learner: Option<&LearnerCommit>,
    ) -> Result<(), StoreError> {
        let generation = EncodedGeneration::new(record)?;
        let learner = learner
            .map(|commit| EncodedLearnerCommit::new(commit, record.generation))
            .transpose()?;
        let mut seen = HashSet::with_capacity(changed.len());
        let elites = changed
            .iter()
            .map(|elite| {
                if !seen.insert(elite.cell) {
                    return Err(StoreError::Invalid {
                        what: format!("cell {} appears twice in one generation", elite.cell),
                    });
                }
                EncodedElite::new(elite)
            })
            .collect::<Result<Vec<_>, _>>()?;

        // IMMEDIATE takes the write lock up front, so the order check cannot race another writer.
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row =
            sqlx::query("SELECT last_generation, archive_cells, owner FROM runs WHERE run_id = ?")
                .bind(run_id)
                .fetch_optional(&mut *tx)
                .await?
                .ok_or_else(|| self.unknown_run(run_id))?;
        if row.try_get::<Option<String>, _>("owner")?.as_deref() != Some(&*self.owner) {
            return Err(self.claim_lost(run_id));
        }
        let last = row
            .try_get::<Option<i64>, _>("last_generation")?
            .map(|g| codec::i64_to_u64(g, "last generation"))
            .transpose()
            .map_err(|c| self.corrupt(c))?;
        let cells: i64 = row.try_get("archive_cells")?;
        let expected = last.map_or(0, |g| g + 1);
        if record.generation != expected {
            return Err(StoreError::OutOfOrder {
                run: run_id.to_owned(),
                last,
                expected,
                got: record.generation,
            });
        }
        if let Some(elite) = elites.iter().find(|e| e.cell >= cells) {
            return Err(StoreError::Invalid {
                what: format!(
                    "cell {} is outside the archive of run `{run_id}` ({cells} cells)",
                    elite.cell
                ),
            });
        }
        if let Some(learner) = &learner {
            self.check_replay_chunk(&mut tx, run_id, learner).await?;
        } else if self.has_learner_state(&mut tx, run_id).await? {
            return Err(StoreError::Invalid {
                what: format!(
                    "run `{run_id}` has a learner, but generation {} was committed without its \
                     learner state",
                    record.generation
                ),
            });
        }

        for elite in &elites {
            sqlx::query(
                "INSERT INTO elites (run_id, cell, fitness, descriptor, genome, reached_goal, \
                 generation) VALUES (?, ?, ?, ?, ?, ?, ?) \
                 ON CONFLICT (run_id, cell) DO UPDATE SET fitness = excluded.fitness, \
                 descriptor = excluded.descriptor, genome = excluded.genome, \
                 reached_goal = excluded.reached_goal, generation = excluded.generation",
            )
            .bind(run_id)
            .bind(elite.cell)
            .bind(elite.fitness)
            .bind(&elite.descriptor)
            .bind(&elite.genome)
            .bind(elite.reached_goal)
            .bind(elite.generation)
            .execute(&mut *tx)
            .await?;
        }

        sqlx::query(&format!(
            "INSERT INTO generations (run_id, {GENERATION_COLUMNS}) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
        ))
        .bind(run_id)
        .bind(generation.generation)
        .bind(generation.filled)
        .bind(record.coverage)
        .bind(record.qd_score)
        .bind(record.max_fitness)
        .bind(record.mean_fitness)
        .bind(record.solved.map(codec::bool_to_i64))
        .bind(generation.evaluations)
        .bind(&record.archive_digest)
        .bind(&record.rng_state)
        .bind(record.committed_at_ms)
        .bind(record.duration_ms)
        .bind(record.learner.as_ref().map(|l| l.critic_loss))
        .bind(record.learner.as_ref().map(|l| l.mean_q))
        .bind(record.learner.as_ref().and_then(|l| l.greedy_fitness))
        .bind(generation.learner.as_ref().map(|l| l.replay_size))
        .bind(generation.learner.as_ref().map(|l| l.critic_steps))
        .bind(generation.policy_failures)
        .execute(&mut *tx)
        .await?;

        if let Some(learner) = &learner {
            // After the generation row: both learner tables reference it.
            sqlx::query(
                "INSERT INTO learner_state (run_id, generation, state) VALUES (?, ?, ?) \
                 ON CONFLICT (run_id) DO UPDATE SET generation = excluded.generation, \
                 state = excluded.state",
            )
            .bind(run_id)
            .bind(generation.generation)
            .bind(learner.state)
            .execute(&mut *tx)
            .await?;
            // Delete before inserting, so that the new chunk reuses the freed pages.
            sqlx::query("DELETE FROM replay_chunks WHERE run_id = ? AND first_row + rows <= ?")
                .bind(run_id)
                .bind(learner.keep_from_row)
                .execute(&mut *tx)
                .await?;
            if let Some(chunk) = &learner.chunk
                && chunk.end_row > learner.keep_from_row
            {
                sqlx::query(
                    "INSERT INTO replay_chunks (run_id, generation, first_row, rows, data) \
                     VALUES (?, ?, ?, ?, ?)",
                )
                .bind(run_id)
                .bind(generation.generation)
                .bind(chunk.first_row)
                .bind(chunk.rows)
                .bind(chunk.data)
                .execute(&mut *tx)
                .await?;
            }
        }

        sqlx::query(
            "UPDATE runs SET last_generation = ?, evaluations = ?, state = ?, \
             heartbeat_at_ms = ? WHERE run_id = ?",
        )
        .bind(generation.generation)
        .bind(generation.evaluations)
        .bind(RunState::Running.as_str())
        .bind(record.committed_at_ms)
        .bind(run_id)
        .execute(&mut *tx)
        .await?;

        tx.commit().await?;
        Ok(())
    }

    /// Summaries of all runs, in creation order.
    pub async fn list_runs(&self) -> Result<Vec<RunSummary>, StoreError> {
        let rows = sqlx::query(&format!("{SUMMARY_SELECT} ORDER BY r.seq"))
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|row| self.decode_summary(row)).collect()
    }

    /// Summary of one run.
    pub async fn run_summary(&self, run_id: &str) -> Result<RunSummary, StoreError> {
        let mut conn = self.pool.acquire().await?;
        self.summary_on(&mut conn, run_id).await
    }

    /// Everything needed to resume a run, read from one consistent snapshot.
    pub async fn load_run(&self, run_id: &str) -> Result<StoredRun, StoreError> {
        let mut tx = self.pool.begin().await?;
        let summary = self.summary_on(&mut tx, run_id).await?;
        let row = sqlx::query(
            "SELECT config_toml, archive_dim, archive_centroids, occupancy_dim, \
             occupancy_centroids FROM runs WHERE run_id = ?",
        )
        .bind(run_id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or_else(|| self.unknown_run(run_id))?;
        let config_toml: String = row.try_get("config_toml")?;
        let archive_centroids = codec::decode_blob2d(
            row.try_get("archive_dim")?,
            &row.try_get::<Vec<u8>, _>("archive_centroids")?,
            "archive centroids",
        )
        .map_err(|c| self.corrupt(c))?;
        let occupancy_dim: Option<i64> = row.try_get("occupancy_dim")?;
        let occupancy_bytes: Option<Vec<u8>> = row.try_get("occupancy_centroids")?;
        let occupancy_centroids = match (occupancy_dim, occupancy_bytes) {
            (Some(dim), Some(bytes)) => Some(
                codec::decode_blob2d(dim, &bytes, "occupancy centroids")
                    .map_err(|c| self.corrupt(c))?,
            ),
            (None, None) => None,
            _ => {
                return Err(self.corrupt(Corruption(format!(
                    "run `{run_id}`: occupancy centroids and their dimension disagree"
                ))));
            }
        };
        let elites = self.elites_on(&mut tx, run_id).await?;
        tx.commit().await?;
        Ok(StoredRun {
            summary,
            config_toml,
            archive_centroids,
            occupancy_centroids,
            elites,
        })
    }

    /// The current elites of a run, in cell order.
    pub async fn elites(&self, run_id: &str) -> Result<Vec<EliteRecord>, StoreError> {
        let mut tx = self.pool.begin().await?;
        self.require_run(&mut tx, run_id).await?;
        let elites = self.elites_on(&mut tx, run_id).await?;
        tx.commit().await?;
        Ok(elites)
    }

    /// The current elite of one cell, `None` if the cell is empty.
    pub async fn elite(&self, run_id: &str, cell: u32) -> Result<Option<EliteRecord>, StoreError> {
        let mut tx = self.pool.begin().await?;
        self.require_run(&mut tx, run_id).await?;
        let row = sqlx::query(&format!(
            "SELECT {ELITE_COLUMNS} FROM elites WHERE run_id = ? AND cell = ?"
        ))
        .bind(run_id)
        .bind(i64::from(cell))
        .fetch_optional(&mut *tx)
        .await?;
        tx.commit().await?;
        row.map(|row| self.decode_elite(&row)).transpose()
    }

    /// All committed generations of a run, in order (the metrics history).
    pub async fn generations(&self, run_id: &str) -> Result<Vec<GenerationRecord>, StoreError> {
        let mut tx = self.pool.begin().await?;
        self.require_run(&mut tx, run_id).await?;
        let rows = sqlx::query(&format!(
            "SELECT {GENERATION_COLUMNS} FROM generations WHERE run_id = ? ORDER BY generation"
        ))
        .bind(run_id)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        rows.iter()
            .map(|row| decode_generation(row, "").map_err(|c| self.corrupt(c)))
            .collect()
    }

    /// The run's learner state and the generation that committed it; `None` for a run that
    /// never committed one.
    pub async fn learner_state(&self, run_id: &str) -> Result<Option<(u64, Vec<u8>)>, StoreError> {
        let mut tx = self.pool.begin().await?;
        self.require_run(&mut tx, run_id).await?;
        let row = sqlx::query("SELECT generation, state FROM learner_state WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        let Some(row) = row else {
            return Ok(None);
        };
        let generation = codec::i64_to_u64(row.try_get("generation")?, "learner state generation")
            .map_err(|c| self.corrupt(c))?;
        Ok(Some((generation, row.try_get("state")?)))
    }

    /// The run's stored replay chunks, in row order; empty for a run without a learner.
    ///
    /// The chunks are checked to be contiguous (each starts at the end row of the previous
    /// one; [`StoreError::ReplayGap`] otherwise) and of one row width. The first chunk may
    /// start before the FIFO's oldest live row: chunks are only deleted once wholly
    /// overwritten. Rows are streamed from SQLite, so the peak memory is about the result.
    pub async fn replay_chunks(&self, run_id: &str) -> Result<Vec<ReplayChunk>, StoreError> {
        let mut tx = self.pool.begin().await?;
        self.require_run(&mut tx, run_id).await?;
        let mut chunks: Vec<ReplayChunk> = Vec::new();
        {
            let mut rows = sqlx::query(
                "SELECT generation, first_row, rows, data FROM replay_chunks \
                 WHERE run_id = ? ORDER BY first_row",
            )
            .bind(run_id)
            .fetch(&mut *tx);
            while let Some(row) = rows.next().await {
                let chunk = self.decode_chunk(run_id, &row?)?;
                if let Some(previous) = chunks.last() {
                    if chunk.first_row != previous.end_row() {
                        return Err(StoreError::ReplayGap {
                            run: run_id.to_owned(),
                            expected: previous.end_row(),
                            found: chunk.first_row,
                            path: self.path.to_path_buf(),
                        });
                    }
                    if row_width(&chunk) != row_width(previous) {
                        return Err(self.corrupt(Corruption(format!(
                            "run `{run_id}`: replay chunk of generation {} has rows of {} \
                             bytes, the previous one of {}",
                            chunk.generation,
                            row_width(&chunk),
                            row_width(previous)
                        ))));
                    }
                }
                chunks.push(chunk);
            }
        }
        tx.commit().await?;
        Ok(chunks)
    }

    /// Whether the run has committed learner state.
    async fn has_learner_state(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
    ) -> Result<bool, StoreError> {
        Ok(sqlx::query("SELECT 1 FROM learner_state WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(conn)
            .await?
            .is_some())
    }

    /// Checks a learner commit against the run's newest stored chunk: the new chunk continues
    /// it with rows of the same width, and `keep_from_row` does not pass the end of the rows.
    async fn check_replay_chunk(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
        learner: &EncodedLearnerCommit<'_>,
    ) -> Result<(), StoreError> {
        let last = sqlx::query(
            "SELECT first_row + rows AS end_row, length(data) / rows AS width \
             FROM replay_chunks WHERE run_id = ? ORDER BY first_row DESC LIMIT 1",
        )
        .bind(run_id)
        .fetch_optional(conn)
        .await?
        .map(|row| {
            Ok::<_, sqlx::Error>((
                row.try_get::<i64, _>("end_row")?,
                row.try_get::<i64, _>("width")?,
            ))
        })
        .transpose()?;
        let invalid = |what: String| StoreError::Invalid {
            what: format!("run `{run_id}`: {what}"),
        };
        if let (Some(chunk), Some((end_row, width))) = (&learner.chunk, last) {
            if chunk.first_row != end_row {
                return Err(invalid(format!(
                    "the replay chunk of generation {} starts at row {}, but the stored chunks \
                     end at row {end_row}",
                    chunk.generation, chunk.first_row
                )));
            }
            if chunk.width != width {
                return Err(invalid(format!(
                    "the replay chunk of generation {} has rows of {} bytes, the stored ones \
                     of {width}",
                    chunk.generation, chunk.width
                )));
            }
        }
        let end_row = learner
            .chunk
            .as_ref()
            .map(|c| c.end_row)
            .or(last.map(|(end_row, _)| end_row));
        if let Some(end_row) = end_row
            && learner.keep_from_row > end_row
        {
            return Err(invalid(format!(
                "keep_from_row {} is past the end of the replay rows ({end_row})",
                learner.keep_from_row
            )));
        }
        Ok(())
    }

    fn decode_chunk(&self, run_id: &str, row: &SqliteRow) -> Result<ReplayChunk, StoreError> {
        let generation: i64 = row.try_get("generation")?;
        let first_row: i64 = row.try_get("first_row")?;
        let rows: i64 = row.try_get("rows")?;
        let data: Vec<u8> = row.try_get("data")?;
        let decoded = (|| {
            let what = format!("replay chunk of generation {generation} of run `{run_id}`");
            let chunk = ReplayChunk {
                generation: codec::i64_to_u64(generation, &what)?,
                first_row: codec::i64_to_u64(first_row, &format!("first row of the {what}"))?,
                rows: codec::i64_to_u64(rows, &format!("row count of the {what}"))?,
                data,
            };
            let row_multiple = chunk.rows.checked_mul(4).filter(|n| *n > 0);
            if !row_multiple.is_some_and(|n| (chunk.data.len() as u64).is_multiple_of(n)) {
                return Err(Corruption(format!(
                    "the {what} has {} bytes for {} rows",
                    chunk.data.len(),
                    chunk.rows
                )));
            }
            Ok(chunk)
        })();
        decoded.map_err(|c| self.corrupt(c))
    }

    async fn summary_on(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
    ) -> Result<RunSummary, StoreError> {
        let row = sqlx::query(&format!("{SUMMARY_SELECT} WHERE r.run_id = ?"))
            .bind(run_id)
            .fetch_optional(conn)
            .await?
            .ok_or_else(|| self.unknown_run(run_id))?;
        self.decode_summary(&row)
    }

    async fn require_run(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
    ) -> Result<(), StoreError> {
        sqlx::query("SELECT 1 FROM runs WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(conn)
            .await?
            .map(drop)
            .ok_or_else(|| self.unknown_run(run_id))
    }

    async fn elites_on(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
    ) -> Result<Vec<EliteRecord>, StoreError> {
        let rows = sqlx::query(&format!(
            "SELECT {ELITE_COLUMNS} FROM elites WHERE run_id = ? ORDER BY cell"
        ))
        .bind(run_id)
        .fetch_all(conn)
        .await?;
        rows.iter().map(|row| self.decode_elite(row)).collect()
    }

    fn decode_summary(&self, row: &SqliteRow) -> Result<RunSummary, StoreError> {
        let run_id: String = row.try_get("run_id")?;
        let state: String = row.try_get("state")?;
        let state = state
            .parse::<RunState>()
            .map_err(|e| self.corrupt(Corruption(format!("run `{run_id}`: {e}"))))?;
        let last_generation = row
            .try_get::<Option<i64>, _>("last_generation")?
            .map(|g| codec::i64_to_u64(g, "last generation"))
            .transpose()
            .map_err(|c| self.corrupt(c))?;
        let latest = match last_generation {
            None => None,
            Some(last) => {
                if row.try_get::<Option<i64>, _>("g_generation")?.is_none() {
                    return Err(self.corrupt(Corruption(format!(
                        "run `{run_id}`: last generation {last} has no generation row"
                    ))));
                }
                Some(decode_generation(row, "g_").map_err(|c| self.corrupt(c))?)
            }
        };
        let learner = latest.as_ref().and_then(|g| g.learner.clone());
        Ok(RunSummary {
            learner,
            state,
            seed: codec::seed_from_i64(row.try_get("seed")?),
            generations_total: codec::i64_to_u64(
                row.try_get("generations_total")?,
                "generations total",
            )
            .map_err(|c| self.corrupt(c))?,
            last_generation,
            latest,
            created_at_ms: row.try_get("created_at_ms")?,
            heartbeat_at_ms: row.try_get("heartbeat_at_ms")?,
            spec_hash: row.try_get("spec_hash")?,
            archive_cells: codec::i64_to_u64(row.try_get("archive_cells")?, "archive cells")
                .map_err(|c| self.corrupt(c))?,
            config_toml: row.try_get("config_toml")?,
            run_id,
        })
    }

    fn decode_elite(&self, row: &SqliteRow) -> Result<EliteRecord, StoreError> {
        let cell: i64 = row.try_get("cell")?;
        let fitness: f64 = row.try_get("fitness")?;
        let descriptor: Vec<u8> = row.try_get("descriptor")?;
        let genome: Vec<u8> = row.try_get("genome")?;
        let reached_goal: Option<i64> = row.try_get("reached_goal")?;
        let generation: i64 = row.try_get("generation")?;
        let decoded = (|| {
            let cell = u32::try_from(cell)
                .map_err(|_| Corruption(format!("elite cell {cell} is not a u32")))?;
            Ok::<_, Corruption>(EliteRecord {
                cell,
                fitness: codec::f64_to_f32(fitness, &format!("fitness of cell {cell}"))?,
                descriptor: codec::bytes_to_f32s(
                    &descriptor,
                    &format!("descriptor of cell {cell}"),
                )?,
                genome: codec::bytes_to_f32s(&genome, &format!("genome of cell {cell}"))?,
                reached_goal: reached_goal
                    .map(|v| codec::i64_to_bool(v, "reached_goal"))
                    .transpose()?,
                generation: codec::i64_to_u64(generation, "elite generation")?,
            })
        })();
        decoded.map_err(|c| self.corrupt(c))
    }

    fn unknown_run(&self, run_id: &str) -> StoreError {
        StoreError::UnknownRun {
            run: run_id.to_owned(),
            path: self.path.to_path_buf(),
        }
    }

    fn claim_lost(&self, run_id: &str) -> StoreError {
        StoreError::ClaimLost {
            run: run_id.to_owned(),
            path: self.path.to_path_buf(),
        }
    }

    fn corrupt(&self, corruption: Corruption) -> StoreError {
        StoreError::Corrupt {
            what: corruption.0,
            path: self.path.to_path_buf(),
        }
    }
}

/// Integer fields of a generation record, range-checked before the transaction starts.
struct EncodedGeneration {
    generation: i64,
    filled: i64,
    evaluations: i64,
    policy_failures: i64,
    learner: Option<EncodedLearnerRecord>,
}

/// Integer fields of a learner record.
struct EncodedLearnerRecord {
    replay_size: i64,
    critic_steps: i64,
}

impl EncodedGeneration {
    fn new(record: &GenerationRecord) -> Result<Self, StoreError> {
        codec::check_not_nan(record.coverage, "coverage")?;
        codec::check_not_nan(record.qd_score, "QD score")?;
        if let Some(v) = record.max_fitness {
            codec::check_not_nan(v, "max fitness")?;
        }
        if let Some(v) = record.mean_fitness {
            codec::check_not_nan(v, "mean fitness")?;
        }
        let learner = match &record.learner {
            Some(learner) => {
                codec::check_not_nan(learner.critic_loss, "critic loss")?;
                codec::check_not_nan(learner.mean_q, "mean Q")?;
                if let Some(v) = learner.greedy_fitness {
                    codec::check_not_nan(v, "greedy fitness")?;
                }
                Some(EncodedLearnerRecord {
                    replay_size: codec::u64_to_i64(learner.replay_size, "replay size")?,
                    critic_steps: codec::u64_to_i64(learner.critic_steps, "critic steps")?,
                })
            }
            None => None,
        };
        Ok(EncodedGeneration {
            generation: codec::u64_to_i64(record.generation, "generation")?,
            filled: codec::u64_to_i64(record.filled, "filled cell count")?,
            evaluations: codec::u64_to_i64(record.evaluations, "evaluations")?,
            policy_failures: codec::u64_to_i64(record.policy_failures, "policy failures")?,
            learner,
        })
    }
}

/// A learner commit, range-checked before the transaction starts.
struct EncodedLearnerCommit<'a> {
    state: &'a [u8],
    chunk: Option<EncodedChunk<'a>>,
    keep_from_row: i64,
}

/// A replay chunk as bound to SQL parameters.
struct EncodedChunk<'a> {
    generation: u64,
    first_row: i64,
    rows: i64,
    end_row: i64,
    /// Bytes per row.
    width: i64,
    data: &'a [u8],
}

impl<'a> EncodedLearnerCommit<'a> {
    fn new(commit: &'a LearnerCommit, generation: u64) -> Result<Self, StoreError> {
        let chunk = match &commit.chunk {
            Some(chunk) => {
                let what = format!("replay chunk of generation {}", chunk.generation);
                let invalid = |why: String| StoreError::Invalid {
                    what: format!("{what}: {why}"),
                };
                if chunk.generation != generation {
                    return Err(invalid(format!(
                        "it is committed with generation {generation}"
                    )));
                }
                if chunk.rows == 0 {
                    return Err(invalid(
                        "it has no rows (commit `chunk: None` instead)".to_owned(),
                    ));
                }
                let len = chunk.data.len() as u64;
                if len == 0
                    || !chunk
                        .rows
                        .checked_mul(4)
                        .is_some_and(|n| len.is_multiple_of(n))
                {
                    return Err(invalid(format!(
                        "its {len} bytes are not {} rows of little-endian f32",
                        chunk.rows
                    )));
                }
                let end_row = chunk.first_row.checked_add(chunk.rows).ok_or_else(|| {
                    invalid(format!(
                        "its end row overflows (first row {})",
                        chunk.first_row
                    ))
                })?;
                Some(EncodedChunk {
                    generation: chunk.generation,
                    first_row: codec::u64_to_i64(chunk.first_row, &format!("first row of {what}"))?,
                    rows: codec::u64_to_i64(chunk.rows, &format!("row count of {what}"))?,
                    end_row: codec::u64_to_i64(end_row, &format!("end row of {what}"))?,
                    width: codec::u64_to_i64(len / chunk.rows, &format!("row width of {what}"))?,
                    data: &chunk.data,
                })
            }
            None => None,
        };
        Ok(EncodedLearnerCommit {
            state: &commit.state,
            chunk,
            keep_from_row: codec::u64_to_i64(commit.keep_from_row, "keep_from_row")?,
        })
    }
}

/// An elite as bound to SQL parameters.
struct EncodedElite {
    cell: i64,
    fitness: f64,
    descriptor: Vec<u8>,
    genome: Vec<u8>,
    reached_goal: Option<i64>,
    generation: i64,
}

impl EncodedElite {
    fn new(elite: &EliteRecord) -> Result<Self, StoreError> {
        let fitness = codec::check_not_nan(
            f64::from(elite.fitness),
            &format!("fitness of cell {}", elite.cell),
        )?;
        Ok(EncodedElite {
            cell: i64::from(elite.cell),
            fitness,
            descriptor: codec::f32s_to_bytes(&elite.descriptor),
            genome: codec::f32s_to_bytes(&elite.genome),
            reached_goal: elite.reached_goal.map(codec::bool_to_i64),
            generation: codec::u64_to_i64(elite.generation, "elite generation")?,
        })
    }
}

/// Reads a generation record from columns named `{prefix}generation`, `{prefix}filled`, ...
fn decode_generation(row: &SqliteRow, prefix: &str) -> Result<GenerationRecord, Corruption> {
    let get_err = |e: sqlx::Error| Corruption(format!("generation row: {e}"));
    let col = |name: &str| format!("{prefix}{name}");
    let int = |name: &str| row.try_get::<i64, _>(col(name).as_str()).map_err(get_err);
    let real = |name: &str| row.try_get::<f64, _>(col(name).as_str()).map_err(get_err);
    let opt_real = |name: &str| {
        row.try_get::<Option<f64>, _>(col(name).as_str())
            .map_err(get_err)
    };
    let generation = codec::i64_to_u64(int("generation")?, "generation")?;
    Ok(GenerationRecord {
        generation,
        filled: codec::i64_to_u64(int("filled")?, "filled cell count")?,
        coverage: real("coverage")?,
        qd_score: real("qd_score")?,
        max_fitness: opt_real("max_fitness")?,
        mean_fitness: opt_real("mean_fitness")?,
        solved: row
            .try_get::<Option<i64>, _>(col("solved").as_str())
            .map_err(get_err)?
            .map(|v| codec::i64_to_bool(v, "solved"))
            .transpose()?,
        evaluations: codec::i64_to_u64(int("evaluations")?, "evaluations")?,
        archive_digest: row
            .try_get(col("archive_digest").as_str())
            .map_err(get_err)?,
        rng_state: row.try_get(col("rng_state").as_str()).map_err(get_err)?,
        committed_at_ms: int("committed_at_ms")?,
        duration_ms: int("duration_ms")?,
        policy_failures: codec::i64_to_u64(int("policy_failures")?, "policy failures")?,
        learner: decode_learner(row, prefix, generation)?,
    })
}

/// Reads the learner columns of a generation row: all NULL (no learner) or all set, except
/// `greedy_fitness`, which may be NULL on its own.
fn decode_learner(
    row: &SqliteRow,
    prefix: &str,
    generation: u64,
) -> Result<Option<LearnerRecord>, Corruption> {
    let get_err = |e: sqlx::Error| Corruption(format!("generation row {generation}: {e}"));
    let col = |name: &str| format!("{prefix}{name}");
    let opt_real = |name: &str| {
        row.try_get::<Option<f64>, _>(col(name).as_str())
            .map_err(get_err)
    };
    let opt_int = |name: &str| {
        row.try_get::<Option<i64>, _>(col(name).as_str())
            .map_err(get_err)
    };
    let greedy_fitness = opt_real("greedy_fitness")?;
    match (
        opt_real("critic_loss")?,
        opt_real("mean_q")?,
        opt_int("replay_size")?,
        opt_int("critic_steps")?,
    ) {
        (None, None, None, None) if greedy_fitness.is_none() => Ok(None),
        (Some(critic_loss), Some(mean_q), Some(replay_size), Some(critic_steps)) => {
            Ok(Some(LearnerRecord {
                critic_loss,
                mean_q,
                greedy_fitness,
                replay_size: codec::i64_to_u64(replay_size, "replay size")?,
                critic_steps: codec::i64_to_u64(critic_steps, "critic steps")?,
            }))
        }
        _ => Err(Corruption(format!(
            "generation row {generation}: learner figures are partly NULL"
        ))),
    }
}

/// Bytes per row of a (validated) replay chunk.
fn row_width(chunk: &ReplayChunk) -> u64 {
    chunk.data.len() as u64 / chunk.rows
}

/// Refuses, from the first bytes alone, a file that cannot be a SQLite database.
fn check_header(path: &Path, len: u64, create: bool) -> Result<(), StoreError> {
    if len == 0 {
        return if create {
            Ok(())
        } else {
            Err(not_ours(path, "the file is empty"))
        };
    }
    let mut header = Vec::with_capacity(SQLITE_HEADER.len());
    std::fs::File::open(path)
        .and_then(|file| {
            file.take(SQLITE_HEADER.len() as u64)
                .read_to_end(&mut header)
        })
        .map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    if header.as_slice() != SQLITE_HEADER.as_slice() {
        return Err(not_ours(path, "it is not a SQLite database file"));
    }
    Ok(())
}

fn not_ours(path: &Path, reason: &str) -> StoreError {
    StoreError::NotOurs {
        path: path.to_path_buf(),
        reason: reason.to_owned(),
    }
}

/// Maps a connection error; SQLite's "file is not a database" means the file is not ours.
fn open_error(path: &Path, error: sqlx::Error) -> StoreError {
    if let sqlx::Error::Database(db) = &error {
        let code = db.code().and_then(|c| c.parse::<i64>().ok());
        if code.is_some_and(|c| c & 0xff == SQLITE_NOTADB) {
            return not_ours(path, db.message());
        }
    }
    StoreError::Open {
        path: path.to_path_buf(),
        source: error,
    }
}
