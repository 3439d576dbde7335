//! Exclusive claims of runs: which process may advance a run.
//!
//! Every opened [`Store`] has an owner token, random per opening (a process opens one store),
//! kept in `runs.owner`. Creating a run makes the store its owner; [`Store::claim_run`] takes
//! an existing run over in one `BEGIN IMMEDIATE` transaction, refused while another process
//! looks alive. Every write that advances a run ([`Store::commit_generation`],
//! [`Store::heartbeat`], [`Store::set_state`]) checks the owner in the transaction of its write:
//! a store whose run was taken over gets [`StoreError::ClaimLost`] and changes nothing. Setting
//! a run `interrupted` or `finished` (a clean stop) releases the claim.
//!
//! A process is alive while its run is `running` and its heartbeat is younger than the stale
//! time the caller gives. Runs of builds before claims have no owner: a `running` one with a
//! fresh heartbeat counts as alive too.

use sqlx::Row;
use sqlx::query::Query;
use sqlx::sqlite::{Sqlite, SqliteArguments};

use super::Store;
use super::error::StoreError;
use super::records::RunState;

/// A random owner token: 128 bits in hex. Should the system's random source fail, the process
/// id and the time still tell processes apart.
pub(super) fn new_owner_token() -> String {
    let mut bytes = [0u8; 16];
    match getrandom::fill(&mut bytes) {
        Ok(()) => format!("o{}", hex::encode(bytes)),
        Err(_) => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos());
            format!("p{}-{nanos}", std::process::id())
        }
    }
}

impl Store {
    /// The owner token this store writes into the runs it creates or claims.
    pub fn owner(&self) -> &str {
        &self.owner
    }

    /// Makes this store the owner of `run_id`: state `running`, heartbeat at `now_ms`.
    ///
    /// Refused with [`StoreError::RunBusy`] when another process looks alive (the run is
    /// `running`, owned by another store or by no one, and its heartbeat is less than
    /// `stale_after_ms` old), unless `force`, which takes the run over: the previous owner's
    /// next write then fails with [`StoreError::ClaimLost`]. A finished run gives
    /// [`StoreError::RunFinished`]. The check and the claim are one `BEGIN IMMEDIATE`
    /// transaction, so of two concurrent claims one wins and the other sees it alive.
    pub async fn claim_run(
        &self,
        run_id: &str,
        now_ms: i64,
        stale_after_ms: i64,
        force: bool,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row = sqlx::query("SELECT state, owner, heartbeat_at_ms FROM runs WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| self.unknown_run(run_id))?;
        let state: String = row.try_get("state")?;
        let owner: Option<String> = row.try_get("owner")?;
        let heartbeat_at_ms: i64 = row.try_get("heartbeat_at_ms")?;
        let age = now_ms.saturating_sub(heartbeat_at_ms);
        let mine = owner.as_deref() == Some(self.owner());
        if state == RunState::Finished.as_str() {
            return Err(StoreError::RunFinished {
                run: run_id.to_owned(),
                path: self.path.to_path_buf(),
            });
        }
        if state == RunState::Running.as_str() && !mine && age < stale_after_ms && !force {
            return Err(StoreError::RunBusy {
                run: run_id.to_owned(),
                heartbeat_age_ms: age,
                path: self.path.to_path_buf(),
            });
        }
        sqlx::query("UPDATE runs SET owner = ?, state = ?, heartbeat_at_ms = ? WHERE run_id = ?")
            .bind(self.owner())
            .bind(RunState::Running.as_str())
            .bind(now_ms)
            .bind(run_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Sets the state of a run this store owns, and its heartbeat to `now_ms`; `interrupted`
    /// and `finished` release the claim. [`StoreError::ClaimLost`] (and no change) when the
    /// store does not own the run.
    pub async fn set_state(
        &self,
        run_id: &str,
        state: RunState,
        now_ms: i64,
    ) -> Result<(), StoreError> {
        let owner = (state == RunState::Running).then(|| self.owner());
        // One statement: the owner check and the write are one transaction.
        let update = sqlx::query(
            "UPDATE runs SET state = ?, heartbeat_at_ms = ?, owner = ? \
             WHERE run_id = ? AND owner = ?",
        )
        .bind(state.as_str())
        .bind(now_ms)
        .bind(owner);
        self.owner_checked(run_id, update).await
    }

    /// Records that the run's coordinator, this store's process, is alive at `now_ms`.
    /// [`StoreError::ClaimLost`] (and no change) when the store does not own the run.
    pub async fn heartbeat(&self, run_id: &str, now_ms: i64) -> Result<(), StoreError> {
        let update =
            sqlx::query("UPDATE runs SET heartbeat_at_ms = ? WHERE run_id = ? AND owner = ?")
                .bind(now_ms);
        self.owner_checked(run_id, update).await
    }

    /// Runs `update`, a statement ending in `WHERE run_id = ? AND owner = ?` with all its
    /// parameters but those two bound, for `run_id` and this store's owner token.
    /// [`StoreError::ClaimLost`] (or unknown run) when it changes no row.
    async fn owner_checked<'q>(
        &'q self,
        run_id: &'q str,
        update: Query<'q, Sqlite, SqliteArguments<'q>>,
    ) -> Result<(), StoreError> {
        let done = update
            .bind(run_id)
            .bind(self.owner())
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(self.missed_write(run_id).await);
        }
        Ok(())
    }

    /// Why an owner-checked write changed no row: no such run, or another owner.
    async fn missed_write(&self, run_id: &str) -> StoreError {
        let exists = sqlx::query("SELECT 1 FROM runs WHERE run_id = ?")
            .bind(run_id)
            .fetch_optional(&self.pool)
            .await;
        match exists {
            Ok(Some(_)) => self.claim_lost(run_id),
            Ok(None) => self.unknown_run(run_id),
            Err(e) => e.into(),
        }
    }
}
