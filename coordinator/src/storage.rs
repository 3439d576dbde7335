//! Persistent storage of runs in one SQLite file (many runs per file).
//!
//! The store knows nothing of the algorithm: it keeps plain records ([`NewRun`], [`EliteRecord`],
//! [`GenerationRecord`], ...) that the engine converts to and from its own types. One committed
//! generation is one transaction: the generation row (metrics and checkpoint), the changed
//! elites of the current archive, the run's row and, for runs with a gradient learner, the
//! learner state and the replay buffer's new rows, and for runs with projected metrics the
//! reference cells the accumulated projected repertoire raised, move together or not at all.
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
//!
//! Files: this one opens and closes the store; `schema` probes and migrates, `writes` creates
//! runs and commits generations, `reads` reads them back, `claims` holds the run claims and
//! heartbeats, `codec` the column encodings, `records` the plain records, `error` the errors.

mod claims;
mod codec;
mod error;
mod reads;
mod records;
mod schema;
mod studies;
#[cfg(test)]
mod tests;
mod writes;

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
    ParseRunStateError, ProjectedCell, ProjectedRecord, ReplayChunk, RunState, RunSummary,
    StoredRun,
};
pub use studies::{PlannedRunRecord, RunStudy, StudyRecord};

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
     r.archive_cells, r.population, r.config_toml, \
     g.generation AS g_generation, g.filled AS g_filled, g.coverage AS g_coverage, \
     g.qd_score AS g_qd_score, g.max_fitness AS g_max_fitness, g.mean_fitness AS g_mean_fitness, \
     g.solved AS g_solved, g.evaluations AS g_evaluations, g.archive_digest AS g_archive_digest, \
     g.rng_state AS g_rng_state, g.committed_at_ms AS g_committed_at_ms, \
     g.duration_ms AS g_duration_ms, g.critic_loss AS g_critic_loss, g.mean_q AS g_mean_q, \
     g.greedy_fitness AS g_greedy_fitness, g.replay_size AS g_replay_size, \
     g.critic_steps AS g_critic_steps, g.policy_failures AS g_policy_failures, \
     g.projected_coverage AS g_projected_coverage, g.projected_qd_score AS g_projected_qd_score, \
     g.accumulated_projected_coverage AS g_accumulated_projected_coverage, \
     g.accumulated_projected_qd_score AS g_accumulated_projected_qd_score \
     FROM runs r LEFT JOIN generations g \
     ON g.run_id = r.run_id AND g.generation = r.last_generation";

const GENERATION_COLUMNS: &str = "generation, filled, coverage, qd_score, max_fitness, \
     mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, duration_ms, \
     critic_loss, mean_q, greedy_fitness, replay_size, critic_steps, policy_failures, \
     projected_coverage, projected_qd_score, accumulated_projected_coverage, \
     accumulated_projected_qd_score";

const ELITE_COLUMNS: &str =
    "cell, fitness, descriptor, genome, reached_goal, generation, projected";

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
