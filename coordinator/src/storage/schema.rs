//! Making an opened file a ready elites database: the ownership probe and the schema
//! migrations, under one write lock.
//!
//! Why the migration runner is ours: sqlx's `Migrator::run` takes no lock on SQLite (its
//! `Migrate::lock` is a no-op there), so two processes creating the same new database at once
//! both apply migration 1 and one of them fails ("table runs already exists", "duplicate column
//! name"). Here the probe, the application id of a fresh file and every pending migration run in
//! one `BEGIN IMMEDIATE` transaction: the first process to take the write lock does the work,
//! the others wait for it (busy timeout), look again under the lock and find nothing left to do.
//!
//! The bookkeeping is exactly sqlx's, so that both runners accept each other's databases: the
//! `_sqlx_migrations` table as `sqlx-sqlite` 0.8 creates it, one row per applied migration with
//! the checksum `sqlx::migrate!` computed (SHA-384 of the migration's SQL) and `success` TRUE.
//! Databases migrated by earlier builds (through `Migrator::run`) open unchanged, and a database
//! migrated here passes `Migrator::run` untouched. The same cases sqlx refuses are refused here,
//! before anything is written: a migration recorded as failed, a migration whose checksum
//! differs from this build's, and an applied version this build does not know.

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use sqlx::migrate::Migration;
use sqlx::sqlite::SqliteConnection;
use sqlx::{Connection, Executor, Row};

use super::error::StoreError;
use super::{APPLICATION_ID, BUSY_TIMEOUT, MIGRATOR, not_ours, open_error};

/// sqlx's bookkeeping table, in the words of `sqlx-sqlite` 0.8 (SQLite keeps the text of the
/// definition, so the same words give the same schema).
const MIGRATIONS_TABLE: &str = r#"
CREATE TABLE IF NOT EXISTS _sqlx_migrations (
    version BIGINT PRIMARY KEY,
    description TEXT NOT NULL,
    installed_on TIMESTAMP NOT NULL DEFAULT CURRENT_TIMESTAMP,
    success BOOLEAN NOT NULL,
    checksum BLOB NOT NULL,
    execution_time BIGINT NOT NULL
);
                "#;

/// Primary result code of `SQLITE_BUSY`.
const SQLITE_BUSY: i64 = 5;

/// Pause between two tries of a lock that the busy timeout does not wait for.
const BUSY_RETRY: Duration = Duration::from_millis(20);

/// What a first look at an existing database found.
enum Probe {
    /// Carries our application id.
    Ours,
    /// No application id and no schema objects: a fresh database.
    Empty,
    /// Someone else's database; the reason says why.
    Foreign(String),
}

/// What opening still has to write.
struct Todo {
    /// The file is a fresh database: give it our application id.
    stamp: bool,
    /// This build's migrations that the database lacks, in order.
    pending: Vec<&'static Migration>,
}

impl Todo {
    fn is_empty(&self) -> bool {
        !self.stamp && self.pending.is_empty()
    }
}

/// Makes the database on `conn` (the file at `path`) an up-to-date elites database: checks
/// that it is ours (or, with `create`, a fresh database, which it then stamps) and applies the
/// pending migrations. A foreign database gives [`StoreError::NotOurs`] and is not written.
///
/// A foreign or up-to-date database is only read. Otherwise the work is done in one
/// `BEGIN IMMEDIATE` transaction, after looking again under the write lock: a concurrent opener
/// may have done it meanwhile.
pub(super) async fn prepare(
    conn: &mut SqliteConnection,
    path: &Path,
    create: bool,
) -> Result<(), StoreError> {
    // A first look in a read transaction (one snapshot: the probe's statements must not see a
    // concurrent opener's commit in between) settles the common cases without the write lock.
    let mut read = conn.begin().await.map_err(|e| open_error(path, e))?;
    let first = inspect(&mut read, path, create).await;
    read.rollback().await.map_err(|e| open_error(path, e))?;
    if first?.is_empty() {
        return Ok(());
    }
    let mut tx = conn
        .begin_with("BEGIN IMMEDIATE")
        .await
        .map_err(|e| open_error(path, e))?;
    let done = match inspect(&mut tx, path, create).await {
        Ok(todo) => apply(&mut tx, path, &todo).await,
        Err(e) => Err(e),
    };
    match done {
        Ok(()) => tx.commit().await.map_err(|e| open_error(path, e)),
        Err(e) => {
            if let Err(rollback) = tx.rollback().await {
                tracing::debug!("rollback after a failed open: {rollback}");
            }
            Err(e)
        }
    }
}

/// Puts the database in WAL mode (persistent; a no-op when it already is).
///
/// Entering WAL mode takes a lock that SQLite's busy timeout does not wait for, so while
/// another connection holds the database (a concurrent opener), the change is tried again
/// until [`BUSY_TIMEOUT`].
pub(super) async fn enable_wal(conn: &mut SqliteConnection, path: &Path) -> Result<(), StoreError> {
    let deadline = Instant::now() + BUSY_TIMEOUT;
    loop {
        let set = sqlx::query_scalar::<_, String>("PRAGMA journal_mode = WAL")
            .fetch_one(&mut *conn)
            .await;
        match set {
            Ok(_) => return Ok(()),
            Err(e) if is_busy(&e) && Instant::now() < deadline => {
                tokio::time::sleep(BUSY_RETRY).await;
            }
            Err(e) => return Err(open_error(path, e)),
        }
    }
}

fn is_busy(error: &sqlx::Error) -> bool {
    let sqlx::Error::Database(db) = error else {
        return false;
    };
    db.code()
        .and_then(|c| c.parse::<i64>().ok())
        .is_some_and(|c| c & 0xff == SQLITE_BUSY)
}

/// Reads what the database lacks, writing nothing; refuses foreign databases and migration
/// records this build cannot continue from.
async fn inspect(
    conn: &mut SqliteConnection,
    path: &Path,
    create: bool,
) -> Result<Todo, StoreError> {
    let stamp = match probe(conn).await.map_err(|e| open_error(path, e))? {
        Probe::Ours => false,
        Probe::Empty if create => true,
        Probe::Empty => return Err(not_ours(path, "it is an empty database")),
        Probe::Foreign(reason) => return Err(not_ours(path, &reason)),
    };
    let applied = applied_migrations(conn, path).await?;
    for version in applied.keys() {
        if !MIGRATOR.version_exists(*version) {
            return Err(StoreError::MigrationUnknown {
                version: *version,
                path: path.to_path_buf(),
            });
        }
    }
    let mut pending = Vec::new();
    for migration in MIGRATOR.iter() {
        if migration.migration_type.is_down_migration() {
            continue;
        }
        match applied.get(&migration.version) {
            Some(checksum) if checksum.as_slice() != &*migration.checksum => {
                return Err(StoreError::MigrationChanged {
                    version: migration.version,
                    path: path.to_path_buf(),
                });
            }
            Some(_) => {}
            None => pending.push(migration),
        }
    }
    Ok(Todo { stamp, pending })
}

/// The checksums of the applied migrations by version; none when the bookkeeping table is
/// missing. A migration recorded as failed gives [`StoreError::MigrationDirty`].
async fn applied_migrations(
    conn: &mut SqliteConnection,
    path: &Path,
) -> Result<HashMap<i64, Vec<u8>>, StoreError> {
    let has_table = sqlx::query(
        "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations'",
    )
    .fetch_optional(&mut *conn)
    .await
    .map_err(|e| open_error(path, e))?
    .is_some();
    if !has_table {
        return Ok(HashMap::new());
    }
    let dirty: Option<i64> = sqlx::query_scalar(
        "SELECT version FROM _sqlx_migrations WHERE success = false ORDER BY version LIMIT 1",
    )
    .fetch_optional(&mut *conn)
    .await
    .map_err(|e| open_error(path, e))?;
    if let Some(version) = dirty {
        return Err(StoreError::MigrationDirty {
            version,
            path: path.to_path_buf(),
        });
    }
    let rows = sqlx::query("SELECT version, checksum FROM _sqlx_migrations ORDER BY version")
        .fetch_all(&mut *conn)
        .await
        .map_err(|e| open_error(path, e))?;
    rows.iter()
        .map(|row| Ok((row.try_get("version")?, row.try_get("checksum")?)))
        .collect::<Result<_, sqlx::Error>>()
        .map_err(|e| open_error(path, e))
}

/// Writes what `todo` lists, inside the caller's transaction.
async fn apply(conn: &mut SqliteConnection, path: &Path, todo: &Todo) -> Result<(), StoreError> {
    if todo.stamp {
        sqlx::query(&format!("PRAGMA application_id = {APPLICATION_ID}"))
            .execute(&mut *conn)
            .await
            .map_err(|e| open_error(path, e))?;
    }
    if todo.pending.is_empty() {
        return Ok(());
    }
    conn.execute(MIGRATIONS_TABLE)
        .await
        .map_err(|e| open_error(path, e))?;
    for migration in &todo.pending {
        let started = Instant::now();
        let applied = apply_one(conn, migration, started).await;
        applied.map_err(|source| StoreError::MigrationFailed {
            version: migration.version,
            description: migration.description.to_string(),
            path: path.to_path_buf(),
            source,
        })?;
    }
    Ok(())
}

/// Runs one migration and records it as sqlx does.
async fn apply_one(
    conn: &mut SqliteConnection,
    migration: &Migration,
    started: Instant,
) -> Result<(), sqlx::Error> {
    conn.execute(&*migration.sql).await?;
    // sqlx records the execution time in nanoseconds.
    let nanos = i64::try_from(started.elapsed().as_nanos()).unwrap_or(i64::MAX);
    sqlx::query(
        "INSERT INTO _sqlx_migrations (version, description, success, checksum, \
         execution_time) VALUES (?1, ?2, TRUE, ?3, ?4)",
    )
    .bind(migration.version)
    .bind(&*migration.description)
    .bind(&*migration.checksum)
    .bind(nanos)
    .execute(&mut *conn)
    .await?;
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
