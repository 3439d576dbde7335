//! Persistent storage of runs in one SQLite file (many runs per file).
//!
//! The store knows nothing of the algorithm: it keeps plain records ([`NewRun`], [`EliteRecord`],
//! [`GenerationRecord`], ...) that the engine converts to and from its own types. One committed
//! generation is one transaction: the generation row (metrics and checkpoint), the changed
//! elites of the current archive and the run's row move together or not at all.
//!
//! Durability: the database runs in WAL mode with `synchronous=NORMAL`. A committed generation
//! survives the death of the process (including `SIGKILL`); an operating-system crash or power
//! loss may lose the most recent commits but never corrupts the file.
//!
//! Ownership: every database created here carries `PRAGMA application_id =`
//! [`APPLICATION_ID`]. Opening an existing file that is not an elites database fails with
//! [`StoreError::NotOurs`] before anything is written, leaving the file byte for byte unchanged.

mod codec;
mod error;
mod records;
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

use codec::Corruption;
pub use error::StoreError;
pub use records::{
    Blob2d, EliteRecord, GenerationRecord, NewRun, ParseRunStateError, RunState, RunSummary,
    StoredRun,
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
     g.duration_ms AS g_duration_ms \
     FROM runs r LEFT JOIN generations g \
     ON g.run_id = r.run_id AND g.generation = r.last_generation";

const GENERATION_COLUMNS: &str = "generation, filled, coverage, qd_score, max_fitness, \
     mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, duration_ms";

const ELITE_COLUMNS: &str = "cell, fitness, descriptor, genome, reached_goal, generation";

/// What a first look at an existing database found.
enum Probe {
    /// Carries our application id.
    Ours,
    /// No application id and no schema objects: a fresh database.
    Empty,
    /// Someone else's database; the reason says why.
    Foreign(String),
}

/// A handle on one run database. Cheap to clone; clones share one connection pool.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    path: Arc<PathBuf>,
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

        // Look before touching: this connection sets no persistent pragma, so a foreign
        // database is only read.
        let probe_options = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(create);
        let mut conn = SqliteConnection::connect_with(&probe_options)
            .await
            .map_err(|e| open_error(&path, e))?;
        let probed = probe(&mut conn).await;
        let outcome = match probed {
            Ok(Probe::Ours) => Ok(()),
            Ok(Probe::Empty) if create => {
                sqlx::query(&format!("PRAGMA application_id = {APPLICATION_ID}"))
                    .execute(&mut conn)
                    .await
                    .map(drop)
                    .map_err(|e| open_error(&path, e))
            }
            Ok(Probe::Empty) => Err(not_ours(&path, "it is an empty database")),
            Ok(Probe::Foreign(reason)) => Err(not_ours(&path, &reason)),
            Err(e) => Err(open_error(&path, e)),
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
        MIGRATOR.run(&pool).await?;
        Ok(Store {
            pool,
            path: Arc::new(path),
        })
    }

    /// Records a new run in state `running`, with no generation and its heartbeat at
    /// `created_at_ms`. Fails with [`StoreError::DuplicateRun`] if the id is taken.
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
             archive_dim, archive_centroids, occupancy_dim, occupancy_centroids) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, NULL, 0, ?, ?, ?, ?, ?)",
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

    /// Commits one generation in a single transaction: checks that `record.generation` follows
    /// the last committed one (0 for the first), upserts the `changed` elites into the current
    /// archive, appends the generation row and updates the run (last generation, evaluations,
    /// state `running`, heartbeat at `record.committed_at_ms`). On any error nothing changes.
    pub async fn commit_generation(
        &self,
        run_id: &str,
        record: &GenerationRecord,
        changed: &[EliteRecord],
    ) -> Result<(), StoreError> {
        let generation = EncodedGeneration::new(record)?;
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
        let row = sqlx::query("SELECT last_generation, archive_cells FROM runs WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| self.unknown_run(run_id))?;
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
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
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
        .execute(&mut *tx)
        .await?;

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

    /// Sets the run's state and its heartbeat to `now_ms`.
    pub async fn set_state(
        &self,
        run_id: &str,
        state: RunState,
        now_ms: i64,
    ) -> Result<(), StoreError> {
        let done = sqlx::query("UPDATE runs SET state = ?, heartbeat_at_ms = ? WHERE run_id = ?")
            .bind(state.as_str())
            .bind(now_ms)
            .bind(run_id)
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(self.unknown_run(run_id));
        }
        Ok(())
    }

    /// Records that the run's coordinator is alive at `now_ms`.
    pub async fn heartbeat(&self, run_id: &str, now_ms: i64) -> Result<(), StoreError> {
        let done = sqlx::query("UPDATE runs SET heartbeat_at_ms = ? WHERE run_id = ?")
            .bind(now_ms)
            .bind(run_id)
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(self.unknown_run(run_id));
        }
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
        Ok(RunSummary {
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
        Ok(EncodedGeneration {
            generation: codec::u64_to_i64(record.generation, "generation")?,
            filled: codec::u64_to_i64(record.filled, "filled cell count")?,
            evaluations: codec::u64_to_i64(record.evaluations, "evaluations")?,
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
    })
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

/// Reads the application id and the schema, writing nothing.
async fn probe(conn: &mut SqliteConnection) -> Result<Probe, sqlx::Error> {
    let application_id: i64 = sqlx::query_scalar("PRAGMA application_id")
        .fetch_one(&mut *conn)
        .await?;
    if application_id == i64::from(APPLICATION_ID) {
        return Ok(Probe::Ours);
    }
    if application_id != 0 {
        return Ok(Probe::Foreign(format!(
            "its application id is {application_id:#010x}, not elites' {APPLICATION_ID:#010x}"
        )));
    }
    let names: Vec<String> = sqlx::query_scalar(
        "SELECT name FROM sqlite_master WHERE name NOT LIKE 'sqlite\\_%' ESCAPE '\\' \
         ORDER BY name LIMIT 6",
    )
    .fetch_all(&mut *conn)
    .await?;
    if names.is_empty() {
        return Ok(Probe::Empty);
    }
    let mut listed = names
        .iter()
        .take(5)
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ");
    if names.len() > 5 {
        listed.push_str(", ...");
    }
    Ok(Probe::Foreign(format!(
        "it holds other data ({listed}) and no elites application id"
    )))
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
