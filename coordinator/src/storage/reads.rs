//! Reads: run summaries, stored runs, elites, the metrics history, learner state and
//! replay chunks, each from one consistent snapshot.

use super::*;

impl Store {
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
             occupancy_centroids, projected_dim, projected_centroids FROM runs WHERE run_id = ?",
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
        let projected_dim: Option<i64> = row.try_get("projected_dim")?;
        let projected_bytes: Option<Vec<u8>> = row.try_get("projected_centroids")?;
        let projected_centroids = match (projected_dim, projected_bytes) {
            (Some(dim), Some(bytes)) => Some(
                codec::decode_blob2d(dim, &bytes, "projected reference centroids")
                    .map_err(|c| self.corrupt(c))?,
            ),
            (None, None) => None,
            _ => {
                return Err(self.corrupt(Corruption(format!(
                    "run `{run_id}`: projected reference centroids and their dimension disagree"
                ))));
            }
        };
        let elites = self.elites_on(&mut tx, run_id).await?;
        let accumulated_projected = self.accumulated_projected_on(&mut tx, run_id).await?;
        tx.commit().await?;
        Ok(StoredRun {
            summary,
            config_toml,
            archive_centroids,
            occupancy_centroids,
            elites,
            projected_centroids,
            accumulated_projected,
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

    pub(super) fn decode_chunk(
        &self,
        run_id: &str,
        row: &SqliteRow,
    ) -> Result<ReplayChunk, StoreError> {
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

    pub(super) async fn summary_on(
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

    pub(super) async fn require_run(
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

    pub(super) async fn elites_on(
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

    /// The accumulated projected repertoire of a run: its filled reference cells in order.
    pub(super) async fn accumulated_projected_on(
        &self,
        conn: &mut SqliteConnection,
        run_id: &str,
    ) -> Result<Vec<ProjectedCell>, StoreError> {
        let rows = sqlx::query(
            "SELECT cell, fitness FROM accumulated_projected WHERE run_id = ? ORDER BY cell",
        )
        .bind(run_id)
        .fetch_all(conn)
        .await?;
        rows.iter()
            .map(|row| {
                let cell: i64 = row.try_get("cell")?;
                let fitness: f64 = row.try_get("fitness")?;
                let decoded = (|| {
                    let cell = u32::try_from(cell).map_err(|_| {
                        Corruption(format!("accumulated projected cell {cell} is not a u32"))
                    })?;
                    let fitness = codec::f64_to_f32(
                        fitness,
                        &format!("accumulated projected fitness of reference cell {cell}"),
                    )?;
                    Ok::<_, Corruption>(ProjectedCell { cell, fitness })
                })();
                decoded.map_err(|c| self.corrupt(c))
            })
            .collect()
    }

    pub(super) fn decode_summary(&self, row: &SqliteRow) -> Result<RunSummary, StoreError> {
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
            population: row
                .try_get::<Option<i64>, _>("population")?
                .map(|p| codec::i64_to_u64(p, "population"))
                .transpose()
                .map_err(|c| self.corrupt(c))?,
            config_toml: row.try_get("config_toml")?,
            run_id,
        })
    }

    pub(super) fn decode_elite(&self, row: &SqliteRow) -> Result<EliteRecord, StoreError> {
        let cell: i64 = row.try_get("cell")?;
        let fitness: f64 = row.try_get("fitness")?;
        let descriptor: Vec<u8> = row.try_get("descriptor")?;
        let genome: Vec<u8> = row.try_get("genome")?;
        let reached_goal: Option<i64> = row.try_get("reached_goal")?;
        let generation: i64 = row.try_get("generation")?;
        let projected: Option<Vec<u8>> = row.try_get("projected")?;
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
                projected: projected
                    .map(|p| codec::bytes_to_f32s(&p, &format!("projected φ′ of cell {cell}")))
                    .transpose()?,
            })
        })();
        decoded.map_err(|c| self.corrupt(c))
    }
}

/// Reads a generation record from columns named `{prefix}generation`, `{prefix}filled`, ...
pub(super) fn decode_generation(
    row: &SqliteRow,
    prefix: &str,
) -> Result<GenerationRecord, Corruption> {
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
        coverage: opt_real("coverage")?,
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
        projected: decode_projected(row, prefix, generation)?,
    })
}

/// Reads the projected columns of a generation row: all NULL or all set.
pub(super) fn decode_projected(
    row: &SqliteRow,
    prefix: &str,
    generation: u64,
) -> Result<Option<ProjectedRecord>, Corruption> {
    let get_err = |e: sqlx::Error| Corruption(format!("generation row {generation}: {e}"));
    let opt_real = |name: &str| {
        row.try_get::<Option<f64>, _>(format!("{prefix}{name}").as_str())
            .map_err(get_err)
    };
    match (
        opt_real("projected_coverage")?,
        opt_real("projected_qd_score")?,
        opt_real("accumulated_projected_coverage")?,
        opt_real("accumulated_projected_qd_score")?,
    ) {
        (None, None, None, None) => Ok(None),
        (
            Some(coverage),
            Some(qd_score),
            Some(accumulated_coverage),
            Some(accumulated_qd_score),
        ) => Ok(Some(ProjectedRecord {
            coverage,
            qd_score,
            accumulated_coverage,
            accumulated_qd_score,
            raised: Vec::new(),
        })),
        _ => Err(Corruption(format!(
            "generation row {generation}: projected figures are partly NULL"
        ))),
    }
}

/// Reads the learner columns of a generation row: all NULL (no learner) or all set, except
/// `greedy_fitness`, which may be NULL on its own.
pub(super) fn decode_learner(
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
pub(super) fn row_width(chunk: &ReplayChunk) -> u64 {
    chunk.data.len() as u64 / chunk.rows
}
