//! Schema tests: databases of earlier schemas migrate on open with every row kept, and the
//! migration bookkeeping is sqlx's.

use std::path::Path;

use sqlx::Connection;
use tempfile::TempDir;

use super::*;

/// Creates at `path` the database an elites build with only schema 1 made: application id,
/// WAL, the 0001 migration applied by sqlx, one run with two generations and an elite.
async fn create_schema1_database(path: &Path) {
    let migrations = TempDir::new().unwrap();
    std::fs::write(
        migrations.path().join("0001_initial.sql"),
        include_str!("../../../migrations/0001_initial.sql"),
    )
    .unwrap();
    let schema1 = sqlx::migrate::Migrator::new(migrations.path())
        .await
        .unwrap();
    assert_eq!(schema1.iter().count(), 1);

    let mut conn = ours_in_wal_mode(path).await;
    schema1.run(&mut conn).await.unwrap();
    let statements = [
        "INSERT INTO runs (run_id, state, config_toml, seed, generations_total, spec_hash, \
         created_at_ms, heartbeat_at_ms, last_generation, evaluations, archive_cells, \
         archive_dim, archive_centroids, occupancy_dim, occupancy_centroids) \
         VALUES ('old', 'interrupted', '[run]', -1, 10, 'hash-old', 1000, 2001, 1, 200, 2, 1, \
         x'0000803f00000040', NULL, NULL)",
        "INSERT INTO generations (run_id, generation, filled, coverage, qd_score, max_fitness, \
         mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, \
         duration_ms) VALUES ('old', 0, 1, 0.5, 1.5, 1.5, 1.5, NULL, 100, 'd0', x'00', 2000, 5)",
        "INSERT INTO generations (run_id, generation, filled, coverage, qd_score, max_fitness, \
         mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, \
         duration_ms) VALUES ('old', 1, 1, 0.5, 2.5, 2.5, 2.5, NULL, 200, 'd1', x'01', 2001, 5)",
        "INSERT INTO elites (run_id, cell, fitness, descriptor, genome, reached_goal, \
         generation) VALUES ('old', 1, 2.5, x'0000003f', x'0000803f', NULL, 1)",
    ];
    for statement in statements {
        sqlx::query(statement).execute(&mut conn).await.unwrap();
    }
    conn.close().await.unwrap();
}

#[tokio::test]
async fn schema1_database_migrates_on_open() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    create_schema1_database(&path).await;

    let store = Store::open_existing(&path).await.unwrap();
    let versions: Vec<i64> =
        sqlx::query_scalar("SELECT version FROM _sqlx_migrations ORDER BY version")
            .fetch_all(&store.pool)
            .await
            .unwrap();
    assert_eq!(versions, vec![1, 2, 3, 4, 5, 6]);
    let id: i64 = sqlx::query_scalar("PRAGMA application_id")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    assert_eq!(id, i64::from(APPLICATION_ID));

    // The old rows read back with no learner.
    let summary = store.run_summary("old").await.unwrap();
    assert_eq!(summary.seed, u64::MAX);
    assert_eq!(summary.last_generation, Some(1));
    assert_eq!(summary.learner, None);
    let latest = summary.latest.unwrap();
    assert_eq!((latest.qd_score, latest.learner), (2.5, None));
    assert_eq!(latest.policy_failures, 0);
    let history = store.generations("old").await.unwrap();
    assert_eq!(history.len(), 2);
    assert!(history.iter().all(|g| g.learner.is_none()));
    assert_eq!(store.elites("old").await.unwrap()[0].fitness, 2.5);
    assert_eq!(store.learner_state("old").await.unwrap(), None);
    assert!(store.replay_chunks("old").await.unwrap().is_empty());

    // The migrated run, interrupted by an older build, has no owner; once claimed it goes on
    // without a learner, and a new run in the same file has one.
    assert_eq!(owner_of(&store, "old").await, None);
    store.claim_run("old", 3_000, STALE, false).await.unwrap();
    store
        .commit_generation(
            "old",
            &GenerationRecord {
                evaluations: 300,
                ..generation(2)
            },
            &[],
            None,
        )
        .await
        .unwrap();
    store.create_run(&new_run("new", 5)).await.unwrap();
    commit_learner(&store, "new", 0, 0, 4, 10).await.unwrap();
    store.close().await;

    // Reopening runs no migration twice and keeps everything.
    let store = Store::open(&path).await.unwrap();
    assert_eq!(store.generations("old").await.unwrap().len(), 3);
    assert_eq!(
        store.run_summary("new").await.unwrap().learner,
        Some(learner_record(0))
    );
    assert_eq!(chunk_spans(&store, "new").await, vec![(0, 0, 4)]);
}

/// A database of schema 5 (every table filled: a learner run with its state, replay chunk
/// and accumulated projected cells, in a study) goes through schema 6's rebuild of `runs`
/// and `generations` with every row and value type kept, and then takes a population run.
#[tokio::test]
async fn schema5_database_keeps_every_row_through_the_population_rebuild() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let migrations = TempDir::new().unwrap();
    for (name, text) in [
        (
            "0001_initial.sql",
            include_str!("../../../migrations/0001_initial.sql"),
        ),
        (
            "0002_learner.sql",
            include_str!("../../../migrations/0002_learner.sql"),
        ),
        (
            "0003_claims.sql",
            include_str!("../../../migrations/0003_claims.sql"),
        ),
        (
            "0004_projected.sql",
            include_str!("../../../migrations/0004_projected.sql"),
        ),
        (
            "0005_studies.sql",
            include_str!("../../../migrations/0005_studies.sql"),
        ),
    ] {
        std::fs::write(migrations.path().join(name), text).unwrap();
    }
    let schema5 = sqlx::migrate::Migrator::new(migrations.path())
        .await
        .unwrap();
    let mut conn = ours_in_wal_mode(&path).await;
    schema5.run(&mut conn).await.unwrap();
    let statements = [
        "INSERT INTO runs (run_id, state, config_toml, seed, generations_total, spec_hash, \
         created_at_ms, heartbeat_at_ms, last_generation, evaluations, archive_cells, \
         archive_dim, archive_centroids, occupancy_dim, occupancy_centroids, owner, \
         projected_dim, projected_centroids) \
         VALUES ('r5', 'interrupted', '[run]', -7, 10, 'h', 1000, 2001, 0, 100, 2, 1, \
         x'0000803f00000040', 1, x'00000000', NULL, 1, x'0000003f')",
        "INSERT INTO generations (run_id, generation, filled, coverage, qd_score, max_fitness, \
         mean_fitness, solved, evaluations, archive_digest, rng_state, committed_at_ms, \
         duration_ms, critic_loss, mean_q, greedy_fitness, replay_size, critic_steps, \
         policy_failures, projected_coverage, projected_qd_score, \
         accumulated_projected_coverage, accumulated_projected_qd_score) \
         VALUES ('r5', 0, 1, 50.0, 1.0, 1.0, 1.0, 1, 100, 'd0', x'00', 2000, 5, 2.0, 3.0, \
         NULL, 4, 20, 1, 10.0, 2.0, 20.0, 3.0)",
        "INSERT INTO elites (run_id, cell, fitness, descriptor, genome, reached_goal, \
         generation, projected) VALUES ('r5', 1, 1.0, x'0000003f', x'0000803f', 1, 0, \
         x'0000003f')",
        "INSERT INTO learner_state (run_id, generation, state) VALUES ('r5', 0, x'0102')",
        "INSERT INTO replay_chunks (run_id, generation, first_row, rows, data) \
         VALUES ('r5', 0, 0, 1, x'0000803f')",
        "INSERT INTO accumulated_projected (run_id, cell, fitness, generation) \
         VALUES ('r5', 0, 1.0, 0)",
        "INSERT INTO studies (study_id, name, plan_toml, plan_path, cli_sets, created_at_ms) \
         VALUES ('s5', 'n', 'p', 'p.toml', '[]', 1)",
        "INSERT INTO study_runs (study_id, position, labels, seed, config_toml, run_id) \
         VALUES ('s5', 0, '[]', -7, '[run]', 'r5')",
    ];
    for statement in statements {
        sqlx::query(statement).execute(&mut conn).await.unwrap();
    }
    conn.close().await.unwrap();

    let store = Store::open_existing(&path).await.unwrap();
    let violations: Vec<(String,)> = sqlx::query_as("PRAGMA foreign_key_check")
        .fetch_all(&store.pool)
        .await
        .unwrap();
    assert!(violations.is_empty(), "{violations:?}");
    // Reals stay reals (1.0 is not turned into the integer 1).
    let types: (String, String, String) = sqlx::query_as(
        "SELECT typeof(coverage), typeof(qd_score), typeof(accumulated_projected_qd_score) \
         FROM generations",
    )
    .fetch_one(&store.pool)
    .await
    .unwrap();
    assert_eq!(types, ("real".into(), "real".into(), "real".into()));
    let summary = store.run_summary("r5").await.unwrap();
    assert_eq!(summary.seed, (-7i64) as u64);
    assert_eq!((summary.archive_cells, summary.population), (2, None));
    let latest = summary.latest.unwrap();
    assert_eq!(latest.coverage, Some(50.0));
    assert_eq!(latest.qd_score, 1.0);
    assert_eq!(latest.policy_failures, 1);
    assert_eq!(latest.learner.as_ref().unwrap().replay_size, 4);
    assert_eq!(latest.projected.as_ref().unwrap().accumulated_qd_score, 3.0);
    let loaded = store.load_run("r5").await.unwrap();
    assert_eq!(loaded.archive_centroids.data, vec![1.0, 2.0]);
    assert_eq!(loaded.accumulated_projected.len(), 1);
    assert_eq!(
        store.elites("r5").await.unwrap()[0].projected,
        Some(vec![0.5])
    );
    assert_eq!(
        store.learner_state("r5").await.unwrap(),
        Some((0, vec![1, 2]))
    );
    assert_eq!(store.replay_chunks("r5").await.unwrap().len(), 1);
    assert_eq!(store.run_studies().await.unwrap().len(), 1);
    // A population run: no centroids, no coverage.
    let population = NewRun {
        archive_centroids: Blob2d {
            dim: 2,
            data: Vec::new(),
        },
        population: Some(4),
        ..new_run("dns", 3)
    };
    // Cells and a population, or neither, are refused.
    for (rows, places) in [(0, None), (4, Some(4)), (0, Some(0))] {
        let err = store
            .create_run(&NewRun {
                archive_centroids: Blob2d {
                    dim: 2,
                    data: vec![0.0; rows],
                },
                population: places,
                ..new_run("bad", 3)
            })
            .await
            .unwrap_err();
        assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
    }
    store.create_run(&population).await.unwrap();
    store
        .commit_generation(
            "dns",
            &GenerationRecord {
                coverage: None,
                ..generation(0)
            },
            &[],
            None,
        )
        .await
        .unwrap();
    let back = store.run_summary("dns").await.unwrap();
    assert_eq!((back.archive_cells, back.population), (0, Some(4)));
    assert_eq!(back.latest.unwrap().coverage, None);
    store.close().await;
}

/// The schema objects of the database at `path`, as SQLite stores their definitions.
async fn schema_of(path: &Path) -> Vec<(String, Option<String>)> {
    let mut conn = raw_connection(path).await;
    let rows: Vec<(String, Option<String>)> =
        sqlx::query_as("SELECT name, sql FROM sqlite_master ORDER BY name")
            .fetch_all(&mut conn)
            .await
            .unwrap();
    conn.close().await.unwrap();
    rows
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_opens_of_a_new_file_share_one_schema() {
    const OPENERS: usize = 4;
    const TRIES: usize = 25;
    let reference_dir = TempDir::new().unwrap();
    let reference = db_path(&reference_dir);
    Store::open(&reference).await.unwrap().close().await;
    let want_schema = schema_of(&reference).await;
    let want_versions: Vec<i64> = MIGRATOR.iter().map(|m| m.version).collect();

    for attempt in 0..TRIES {
        let dir = TempDir::new().unwrap();
        let path = db_path(&dir);
        // Half the openers are `open` on a missing file, as `elites run` and `serve` are.
        let opens: Vec<_> = (0..OPENERS)
            .map(|_| {
                let path = path.clone();
                tokio::spawn(async move { Store::open(&path).await })
            })
            .collect();
        let mut stores = Vec::new();
        for open in opens {
            match open.await.unwrap() {
                Ok(store) => stores.push(store),
                Err(e) => panic!("try {attempt}: a concurrent open failed: {e:#?}"),
            }
        }
        for (i, store) in stores.iter().enumerate() {
            store
                .create_run(&new_run(&format!("r{i}"), i as u64))
                .await
                .unwrap();
        }
        assert_eq!(stores[0].list_runs().await.unwrap().len(), OPENERS);
        let versions: Vec<i64> =
            sqlx::query_scalar("SELECT version FROM _sqlx_migrations ORDER BY version")
                .fetch_all(&stores[0].pool)
                .await
                .unwrap();
        assert_eq!(versions, want_versions, "try {attempt}");
        for store in &stores {
            store.close().await;
        }
        assert_eq!(schema_of(&path).await, want_schema, "try {attempt}");
    }
}

/// A row of `_sqlx_migrations`: version, description, installed_on, success, checksum,
/// execution_time.
type MigrationRow = (i64, String, String, bool, Vec<u8>, i64);

/// The rows of `_sqlx_migrations`, every column.
async fn migration_rows(path: &Path) -> Vec<MigrationRow> {
    let mut conn = raw_connection(path).await;
    let rows = sqlx::query_as(
        "SELECT version, description, installed_on, success, checksum, execution_time \
         FROM _sqlx_migrations ORDER BY version",
    )
    .fetch_all(&mut conn)
    .await
    .unwrap();
    conn.close().await.unwrap();
    rows
}

/// Creates at `path` a database as builds before the locked runner did: the application id,
/// then sqlx's `Migrator::run` in WAL mode.
async fn create_with_sqlx_migrator(path: &Path) {
    let mut conn = ours_in_wal_mode(path).await;
    MIGRATOR.run(&mut conn).await.unwrap();
    conn.close().await.unwrap();
}

#[tokio::test]
async fn migrations_are_recorded_as_sqlx_records_them() {
    // A database migrated by sqlx opens unchanged ...
    let dir = TempDir::new().unwrap();
    let by_sqlx = dir.path().join("by-sqlx.sqlite");
    create_with_sqlx_migrator(&by_sqlx).await;
    let before = migration_rows(&by_sqlx).await;
    assert_eq!(before.len(), MIGRATOR.iter().count());
    let store = Store::open(&by_sqlx).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    store.close().await;
    assert_eq!(migration_rows(&by_sqlx).await, before);

    // ... and one migrated here has the same schema and bookkeeping, which sqlx accepts as is.
    let ours = dir.path().join("ours.sqlite");
    Store::open(&ours).await.unwrap().close().await;
    assert_eq!(schema_of(&ours).await, schema_of(&by_sqlx).await);
    let rows = migration_rows(&ours).await;
    let key = |r: &MigrationRow| (r.0, r.1.clone(), r.3, r.4.clone());
    assert_eq!(
        rows.iter().map(key).collect::<Vec<_>>(),
        before.iter().map(key).collect::<Vec<_>>()
    );
    assert!(rows.iter().all(|r| r.5 >= 0), "execution times {rows:?}");
    let mut conn = raw_connection(&ours).await;
    MIGRATOR.run(&mut conn).await.unwrap();
    conn.close().await.unwrap();
    assert_eq!(migration_rows(&ours).await, rows);
}

#[tokio::test]
async fn unusable_migration_records_are_refused_unchanged() {
    /// A change to the bookkeeping, the error it must give, and a word of its message.
    type Case = (&'static str, fn(&StoreError) -> bool, &'static str);
    let cases: [Case; 3] = [
        (
            "UPDATE _sqlx_migrations SET success = false WHERE version = 2",
            |e| matches!(e, StoreError::MigrationDirty { version: 2, .. }),
            "recorded as failed",
        ),
        (
            "UPDATE _sqlx_migrations SET checksum = x'00' WHERE version = 1",
            |e| matches!(e, StoreError::MigrationChanged { version: 1, .. }),
            "checksum",
        ),
        (
            "INSERT INTO _sqlx_migrations (version, description, success, checksum, \
             execution_time) VALUES (9999, 'future', TRUE, x'00', 0)",
            |e| matches!(e, StoreError::MigrationUnknown { version: 9999, .. }),
            "newer version",
        ),
    ];
    for (tamper, expected, needle) in cases {
        let dir = TempDir::new().unwrap();
        let path = db_path(&dir);
        Store::open(&path).await.unwrap().close().await;
        let mut conn = raw_connection(&path).await;
        sqlx::query(tamper).execute(&mut conn).await.unwrap();
        conn.close().await.unwrap();
        let contents = std::fs::read(&path).unwrap();
        for err in [
            Store::open(&path).await.unwrap_err(),
            Store::open_existing(&path).await.unwrap_err(),
        ] {
            assert!(expected(&err), "{tamper}: {err:?}");
            let message = err.to_string();
            assert!(message.contains(needle), "{message}");
            assert!(message.contains(&path.display().to_string()), "{message}");
        }
        assert_eq!(std::fs::read(&path).unwrap(), contents, "{tamper}");
    }
}
