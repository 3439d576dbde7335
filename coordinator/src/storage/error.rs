//! Errors returned by the run store.

use std::path::PathBuf;

/// Everything that can go wrong while opening, reading or writing a run database.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The file exists but is not an elites database; it was left untouched.
    #[error("`{}` is not an elites database: {reason}", path.display())]
    NotOurs { path: PathBuf, reason: String },

    /// [`Store::open_existing`](super::Store::open_existing) was given a path with no file.
    #[error("no elites database at `{}`: the file does not exist", path.display())]
    NotFound { path: PathBuf },

    /// The file could not be opened as a database (permissions, missing directory, locking).
    #[error("cannot open `{}`", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: sqlx::Error,
    },

    /// No run with this id exists in the database.
    #[error("no run `{run}` in {}", path.display())]
    UnknownRun { run: String, path: PathBuf },

    /// A run with this id already exists in the database.
    #[error("run `{run}` already exists in {}", path.display())]
    DuplicateRun { run: String, path: PathBuf },

    /// Another process advances the run: it is `running` and its heartbeat, `heartbeat_age_ms`
    /// old, is fresh. The claim was refused and nothing was written.
    #[error(
        "run `{run}` in {} is being advanced by another process: its heartbeat is {:.1} s old",
        path.display(),
        *heartbeat_age_ms as f64 / 1e3
    )]
    RunBusy {
        run: String,
        heartbeat_age_ms: i64,
        path: PathBuf,
    },

    /// The run is finished: there is nothing to claim it for.
    #[error("run `{run}` in {} is finished", path.display())]
    RunFinished { run: String, path: PathBuf },

    /// This store no longer owns the run: another process took it over (or it was released).
    /// Nothing was written.
    #[error(
        "run `{run}` in {} is no longer owned by this process (another process took it over); \
         nothing was written",
        path.display()
    )]
    ClaimLost { run: String, path: PathBuf },

    /// A generation was committed out of sequence; nothing was written.
    #[error(
        "run `{run}`: generation {got} is out of order (last committed: {}, expected {expected})",
        last.map_or_else(|| "none".to_owned(), |g| g.to_string())
    )]
    OutOfOrder {
        run: String,
        last: Option<u64>,
        expected: u64,
        got: u64,
    },

    /// The stored replay chunks of a run do not cover one contiguous range of rows: the chunk
    /// after the one ending at row `expected` starts at row `found`.
    #[error(
        "run `{run}` in {}: replay chunks are not contiguous: a chunk ends before row \
         {expected} but the next one starts at row {found}",
        path.display()
    )]
    ReplayGap {
        run: String,
        expected: u64,
        found: u64,
        path: PathBuf,
    },

    /// A record handed to the store cannot be stored faithfully; nothing was written.
    #[error("invalid record: {what}")]
    Invalid { what: String },

    /// Data read back from the database is malformed.
    #[error("corrupt data in {}: {what}", path.display())]
    Corrupt { what: String, path: PathBuf },

    /// An error reported by SQLite or the connection pool.
    #[error(transparent)]
    Sqlx(#[from] sqlx::Error),

    /// The database records a schema migration as failed (`success` false in
    /// `_sqlx_migrations`): it was left half-migrated, and is not touched.
    #[error(
        "`{}`: schema migration {version} is recorded as failed; the database needs repair \
         (restore a backup) before elites can use it",
        path.display()
    )]
    MigrationDirty { version: i64, path: PathBuf },

    /// A schema migration was applied from other contents than this build's (its checksum
    /// differs); the database is not touched.
    #[error(
        "`{}`: schema migration {version} was applied from other contents than this build of \
         elites has (checksum mismatch)",
        path.display()
    )]
    MigrationChanged { version: i64, path: PathBuf },

    /// The database has a schema migration this build does not know (it was written by a
    /// newer build); it is not touched.
    #[error(
        "`{}` has schema migration {version}, which this build of elites does not know: it was \
         written by a newer version",
        path.display()
    )]
    MigrationUnknown { version: i64, path: PathBuf },

    /// Applying a schema migration failed; nothing of the open was kept.
    #[error("`{}`: applying schema migration {version} ({description}) failed", path.display())]
    MigrationFailed {
        version: i64,
        description: String,
        path: PathBuf,
        #[source]
        source: sqlx::Error,
    },

    /// Reading the file header failed.
    #[error("cannot read `{}`", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
