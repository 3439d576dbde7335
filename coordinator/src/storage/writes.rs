//! Writes: creating a run and committing a generation in one transaction (elites,
//! generation row, learner state and replay chunk).

use super::*;

impl Store {
    /// Records a new run in state `running`, owned by this store (see [`Self::claim_run`]),
    /// with no generation and its heartbeat at `created_at_ms`. Fails with
    /// [`StoreError::DuplicateRun`] if the id is taken.
    pub async fn create_run(&self, run: &NewRun) -> Result<(), StoreError> {
        if run.run_id.is_empty() {
            return Err(StoreError::Invalid {
                what: "run id is empty".to_owned(),
            });
        }
        // No rows: a dominated-novelty population, which has no tessellation.
        let cells = codec::check_blob2d(&run.archive_centroids, "archive centroids")?;
        if (cells == 0) != run.population.is_some() || run.population == Some(0) {
            return Err(StoreError::Invalid {
                what: format!(
                    "archive centroids have {cells} rows and the population {:?} places: \
                     a run has cells or a population of at least one place",
                    run.population
                ),
            });
        }
        let population = run
            .population
            .map(|p| codec::u64_to_i64(p, "population"))
            .transpose()?;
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
        let projected = match &run.projected_centroids {
            Some(blob) => {
                if codec::check_blob2d(blob, "projected reference centroids")? == 0 {
                    return Err(StoreError::Invalid {
                        what: "projected reference centroids have no rows".to_owned(),
                    });
                }
                let dim = codec::u64_to_i64(blob.dim as u64, "projected dim")?;
                Some((dim, codec::f32s_to_bytes(&blob.data)))
            }
            None => None,
        };
        let generations_total = codec::u64_to_i64(run.generations_total, "generations total")?;

        let inserted = sqlx::query(
            "INSERT INTO runs (run_id, state, config_toml, seed, generations_total, spec_hash, \
             created_at_ms, heartbeat_at_ms, last_generation, evaluations, archive_cells, \
             archive_dim, archive_centroids, occupancy_dim, occupancy_centroids, owner, \
             projected_dim, projected_centroids, population) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, NULL, 0, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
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
        .bind(projected.as_ref().map(|(dim, _)| *dim))
        .bind(projected.map(|(_, bytes)| bytes))
        .bind(population)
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
        let row = sqlx::query(
            "SELECT last_generation, COALESCE(population, archive_cells) AS places, owner \
                 FROM runs WHERE run_id = ?",
        )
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
        let cells: i64 = row.try_get("places")?;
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
                 generation, projected) VALUES (?, ?, ?, ?, ?, ?, ?, ?) \
                 ON CONFLICT (run_id, cell) DO UPDATE SET fitness = excluded.fitness, \
                 descriptor = excluded.descriptor, genome = excluded.genome, \
                 reached_goal = excluded.reached_goal, generation = excluded.generation, \
                 projected = excluded.projected",
            )
            .bind(run_id)
            .bind(elite.cell)
            .bind(elite.fitness)
            .bind(&elite.descriptor)
            .bind(&elite.genome)
            .bind(elite.reached_goal)
            .bind(elite.generation)
            .bind(&elite.projected)
            .execute(&mut *tx)
            .await?;
        }

        sqlx::query(&format!(
            "INSERT INTO generations (run_id, {GENERATION_COLUMNS}) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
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
        .bind(record.projected.as_ref().map(|p| p.coverage))
        .bind(record.projected.as_ref().map(|p| p.qd_score))
        .bind(record.projected.as_ref().map(|p| p.accumulated_coverage))
        .bind(record.projected.as_ref().map(|p| p.accumulated_qd_score))
        .execute(&mut *tx)
        .await?;

        // After the generation row, which the accumulated cells reference.
        for raised in record.projected.iter().flat_map(|p| &p.raised) {
            sqlx::query(
                "INSERT INTO accumulated_projected (run_id, cell, fitness, generation) \
                 VALUES (?, ?, ?, ?) ON CONFLICT (run_id, cell) DO UPDATE SET \
                 fitness = excluded.fitness, generation = excluded.generation",
            )
            .bind(run_id)
            .bind(i64::from(raised.cell))
            .bind(f64::from(raised.fitness))
            .bind(generation.generation)
            .execute(&mut *tx)
            .await?;
        }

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

    /// Whether the run has committed learner state.
    pub(super) async fn has_learner_state(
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
    pub(super) async fn check_replay_chunk(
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
}

/// Integer fields of a generation record, range-checked before the transaction starts.
pub(super) struct EncodedGeneration {
    generation: i64,
    filled: i64,
    evaluations: i64,
    policy_failures: i64,
    learner: Option<EncodedLearnerRecord>,
}

/// Integer fields of a learner record.
pub(super) struct EncodedLearnerRecord {
    replay_size: i64,
    critic_steps: i64,
}

impl EncodedGeneration {
    fn new(record: &GenerationRecord) -> Result<Self, StoreError> {
        if let Some(v) = record.coverage {
            codec::check_not_nan(v, "coverage")?;
        }
        codec::check_not_nan(record.qd_score, "QD score")?;
        if let Some(v) = record.max_fitness {
            codec::check_not_nan(v, "max fitness")?;
        }
        if let Some(v) = record.mean_fitness {
            codec::check_not_nan(v, "mean fitness")?;
        }
        if let Some(p) = &record.projected {
            codec::check_not_nan(p.coverage, "projected coverage")?;
            codec::check_not_nan(p.qd_score, "projected QD score")?;
            codec::check_not_nan(p.accumulated_coverage, "accumulated projected coverage")?;
            codec::check_not_nan(p.accumulated_qd_score, "accumulated projected QD score")?;
            let mut seen = HashSet::with_capacity(p.raised.len());
            for r in &p.raised {
                codec::check_not_nan(
                    f64::from(r.fitness),
                    &format!("accumulated projected fitness of reference cell {}", r.cell),
                )?;
                if !seen.insert(r.cell) {
                    return Err(StoreError::Invalid {
                        what: format!(
                            "reference cell {} is raised twice in one generation",
                            r.cell
                        ),
                    });
                }
            }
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
pub(super) struct EncodedLearnerCommit<'a> {
    state: &'a [u8],
    chunk: Option<EncodedChunk<'a>>,
    keep_from_row: i64,
}

/// A replay chunk as bound to SQL parameters.
pub(super) struct EncodedChunk<'a> {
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
pub(super) struct EncodedElite {
    cell: i64,
    fitness: f64,
    descriptor: Vec<u8>,
    genome: Vec<u8>,
    reached_goal: Option<i64>,
    generation: i64,
    projected: Option<Vec<u8>>,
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
            projected: elite.projected.as_deref().map(codec::f32s_to_bytes),
        })
    }
}
