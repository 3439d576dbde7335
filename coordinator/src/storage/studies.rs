//! Studies: creating one with its planned runs, linking a planned run to the run created
//! for it, and reading them back.

use super::*;
use sqlx::Row;

/// A planned run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRunRecord {
    /// Position in the study (0-based, run order).
    pub position: u64,
    /// Axis name and label of each axis, in axis order.
    pub labels: Vec<(String, String)>,
    /// The run seed.
    pub seed: u64,
    /// The run's resolved configuration.
    pub config_toml: String,
    /// The run created for it, once created.
    pub run_id: Option<String>,
}

/// A study with its planned runs, as created and as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRecord {
    /// Its id, unique and not empty.
    pub study_id: String,
    /// Its name (from the plan).
    pub name: String,
    /// The plan as given.
    pub plan_toml: String,
    /// Where the plan was read from.
    pub plan_path: String,
    /// The command line's `--set` arguments.
    pub cli_sets: Vec<String>,
    /// Creation time, milliseconds since the Unix epoch.
    pub created_at_ms: i64,
    /// Its planned runs, in run order.
    pub runs: Vec<PlannedRunRecord>,
}

/// The study a run belongs to, and its labels there.
#[derive(Debug, Clone, PartialEq)]
pub struct RunStudy {
    /// The study.
    pub study_id: String,
    /// Axis name and label of each axis, in axis order.
    pub labels: Vec<(String, String)>,
}

/// A labels column: a JSON array of `[axis, label]` pairs, in axis order.
fn labels_json(labels: &[(String, String)]) -> String {
    serde_json::to_string(labels).unwrap_or_else(|_| "[]".to_owned())
}

impl Store {
    /// Reads a labels column (see [`labels_json`]).
    fn parse_labels(&self, text: &str) -> Result<Vec<(String, String)>, StoreError> {
        serde_json::from_str(text)
            .map_err(|e| self.corrupt(codec::Corruption(format!("study run labels {text:?}: {e}"))))
    }

    /// Records a study and its planned runs in one transaction; fails with
    /// [`StoreError::Invalid`] if the id is taken or empty.
    pub async fn create_study(&self, study: &StudyRecord) -> Result<(), StoreError> {
        if study.study_id.is_empty() {
            return Err(StoreError::Invalid {
                what: "study id is empty".to_owned(),
            });
        }
        let sets = serde_json::to_string(&study.cli_sets).map_err(|e| StoreError::Invalid {
            what: format!("study overrides: {e}"),
        })?;
        let mut tx = self.pool.begin().await?;
        let inserted = sqlx::query(
            "INSERT INTO studies (study_id, name, plan_toml, plan_path, cli_sets, created_at_ms) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(&study.study_id)
        .bind(&study.name)
        .bind(&study.plan_toml)
        .bind(&study.plan_path)
        .bind(sets)
        .bind(study.created_at_ms)
        .execute(&mut *tx)
        .await;
        match inserted {
            Ok(_) => {}
            Err(sqlx::Error::Database(e)) if e.is_unique_violation() => {
                return Err(StoreError::Invalid {
                    what: format!("study {} already exists", study.study_id),
                });
            }
            Err(e) => return Err(e.into()),
        }
        for run in &study.runs {
            sqlx::query(
                "INSERT INTO study_runs (study_id, position, labels, seed, config_toml, run_id) \
                 VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(&study.study_id)
            .bind(codec::u64_to_i64(run.position, "study run position")?)
            .bind(labels_json(&run.labels))
            .bind(codec::seed_to_i64(run.seed))
            .bind(&run.config_toml)
            .bind(run.run_id.as_deref())
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Links planned run `position` of `study_id` to the run created for it.
    pub async fn link_study_run(
        &self,
        study_id: &str,
        position: u64,
        run_id: &str,
    ) -> Result<(), StoreError> {
        let done = sqlx::query(
            "UPDATE study_runs SET run_id = ? WHERE study_id = ? AND position = ? \
             AND run_id IS NULL",
        )
        .bind(run_id)
        .bind(study_id)
        .bind(codec::u64_to_i64(position, "study run position")?)
        .execute(&self.pool)
        .await?;
        if done.rows_affected() != 1 {
            return Err(StoreError::Invalid {
                what: format!("study {study_id} has no planned run {position} waiting for its run"),
            });
        }
        Ok(())
    }

    /// Every study, in creation order.
    pub async fn list_studies(&self) -> Result<Vec<StudyRecord>, StoreError> {
        let ids: Vec<String> = sqlx::query("SELECT study_id FROM studies ORDER BY seq")
            .fetch_all(&self.pool)
            .await?
            .iter()
            .map(|r| r.get::<String, _>(0))
            .collect();
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.push(self.study(&id).await?);
        }
        Ok(out)
    }

    /// The study `study_id` with its planned runs.
    pub async fn study(&self, study_id: &str) -> Result<StudyRecord, StoreError> {
        let mut tx = self.pool.begin().await?;
        let row = sqlx::query(
            "SELECT name, plan_toml, plan_path, cli_sets, created_at_ms FROM studies \
             WHERE study_id = ?",
        )
        .bind(study_id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or_else(|| StoreError::Invalid {
            what: format!("no study {study_id} in {}", self.path.display()),
        })?;
        let sets: String = row.get(3);
        let cli_sets: Vec<String> = serde_json::from_str(&sets).map_err(|e| {
            self.corrupt(codec::Corruption(format!(
                "study {study_id} overrides: {e}"
            )))
        })?;
        let rows = sqlx::query(
            "SELECT position, labels, seed, config_toml, run_id FROM study_runs \
             WHERE study_id = ? ORDER BY position",
        )
        .bind(study_id)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        let mut runs = Vec::with_capacity(rows.len());
        for r in &rows {
            let position: i64 = r.get(0);
            runs.push(PlannedRunRecord {
                position: u64::try_from(position).map_err(|_| {
                    self.corrupt(codec::Corruption(format!("study run position {position}")))
                })?,
                labels: self.parse_labels(&r.get::<String, _>(1))?,
                seed: codec::seed_from_i64(r.get(2)),
                config_toml: r.get(3),
                run_id: r.get(4),
            });
        }
        Ok(StudyRecord {
            study_id: study_id.to_owned(),
            name: row.get(0),
            plan_toml: row.get(1),
            plan_path: row.get(2),
            cli_sets,
            created_at_ms: row.get(4),
            runs,
        })
    }

    /// The study of each run that belongs to one, by run id.
    pub async fn run_studies(
        &self,
    ) -> Result<std::collections::HashMap<String, RunStudy>, StoreError> {
        let rows =
            sqlx::query("SELECT run_id, study_id, labels FROM study_runs WHERE run_id IS NOT NULL")
                .fetch_all(&self.pool)
                .await?;
        let mut out = std::collections::HashMap::new();
        for r in &rows {
            out.insert(
                r.get::<String, _>(0),
                RunStudy {
                    study_id: r.get(1),
                    labels: self.parse_labels(&r.get::<String, _>(2))?,
                },
            );
        }
        Ok(out)
    }
}
