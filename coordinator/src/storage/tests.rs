use std::path::{Path, PathBuf};

use sqlx::Connection;
use sqlx::sqlite::{SqliteConnectOptions, SqliteConnection};
use tempfile::TempDir;

use super::*;

mod claims;
mod migrations;
mod projected;

/// The stale time the claim tests use.
const STALE: i64 = 30_000;

/// The owner token stored with a run.
async fn owner_of(store: &Store, run: &str) -> Option<String> {
    sqlx::query_scalar("SELECT owner FROM runs WHERE run_id = ?")
        .bind(run)
        .fetch_one(&store.pool)
        .await
        .unwrap()
}

fn db_path(dir: &TempDir) -> PathBuf {
    dir.path().join("runs.sqlite")
}

fn new_run(run_id: &str, seed: u64) -> NewRun {
    NewRun {
        run_id: run_id.to_owned(),
        config_toml: format!("[run]\nid = \"{run_id}\"\n"),
        seed,
        generations_total: 10,
        spec_hash: format!("hash-{run_id}"),
        created_at_ms: 1_000,
        archive_centroids: Blob2d {
            dim: 2,
            data: vec![0.0, 0.0, 0.5, -0.0, 1.0, 1.0, f32::MIN_POSITIVE / 2.0, 0.25],
        },
        occupancy_centroids: Some(Blob2d {
            dim: 3,
            data: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        }),
        projected_centroids: None,
        population: None,
    }
}

fn elite(cell: u32, fitness: f32, generation: u64) -> EliteRecord {
    EliteRecord {
        cell,
        fitness,
        descriptor: vec![0.1 * cell as f32, -0.0],
        genome: vec![1.0, -2.5, f32::NAN, f32::from_bits(1), fitness],
        reached_goal: match cell % 3 {
            0 => None,
            1 => Some(true),
            _ => Some(false),
        },
        generation,
        projected: cell
            .is_multiple_of(2)
            .then(|| vec![-0.0, 0.5 * cell as f32]),
    }
}

fn generation(generation: u64) -> GenerationRecord {
    GenerationRecord {
        generation,
        filled: generation + 1,
        coverage: Some(0.25 * (generation + 1) as f64),
        qd_score: -0.0,
        max_fitness: if generation == 0 { None } else { Some(3.5) },
        mean_fitness: Some(0.1 + generation as f64),
        solved: if generation == 1 {
            None
        } else {
            Some(generation > 1)
        },
        evaluations: 100 * (generation + 1),
        archive_digest: format!("digest-{generation}"),
        rng_state: vec![generation as u8, 0, 255, 7],
        committed_at_ms: 2_000 + generation as i64,
        duration_ms: 40 + generation as i64,
        policy_failures: 3 * generation,
        learner: None,
        projected: None,
    }
}

/// Bit patterns, so that NaN, -0.0 and subnormals compare exactly.
fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

fn assert_same_elites(got: &[EliteRecord], want: &[EliteRecord]) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.cell, w.cell);
        assert_eq!(
            g.fitness.to_bits(),
            w.fitness.to_bits(),
            "fitness of cell {}",
            w.cell
        );
        assert_eq!(bits(&g.descriptor), bits(&w.descriptor));
        assert_eq!(bits(&g.genome), bits(&w.genome));
        assert_eq!(g.reached_goal, w.reached_goal);
        assert_eq!(g.generation, w.generation);
    }
}

fn assert_same_generation(got: &GenerationRecord, want: &GenerationRecord) {
    assert_eq!(got.qd_score.to_bits(), want.qd_score.to_bits());
    assert_eq!(got, want);
}

/// Commits generations 0..3 of `run`; returns the expected current archive, in cell order.
async fn commit_three(store: &Store, run: &str) -> Vec<EliteRecord> {
    store
        .commit_generation(
            run,
            &generation(0),
            &[elite(2, 1.0, 0), elite(0, -0.0, 0)],
            None,
        )
        .await
        .unwrap();
    store
        .commit_generation(run, &generation(1), &[elite(1, 2.0, 1)], None)
        .await
        .unwrap();
    // Cell 2 improves; cell 3 is new.
    store
        .commit_generation(
            run,
            &generation(2),
            &[elite(2, 3.5, 2), elite(3, f32::INFINITY, 2)],
            None,
        )
        .await
        .unwrap();
    vec![
        elite(0, -0.0, 0),
        elite(1, 2.0, 1),
        elite(2, 3.5, 2),
        elite(3, f32::INFINITY, 2),
    ]
}

/// Creates at `path` a database that is not ours, with `statements` run on it; returns
/// the file's contents.
async fn foreign_database(path: &Path, statements: &[&str]) -> Vec<u8> {
    let mut conn = SqliteConnection::connect_with(
        &SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true),
    )
    .await
    .unwrap();
    for statement in statements {
        sqlx::query(statement).execute(&mut conn).await.unwrap();
    }
    conn.close().await.unwrap();
    std::fs::read(path).unwrap()
}

/// A connection to a new database at `path` in WAL mode with our application id and no
/// tables yet.
async fn ours_in_wal_mode(path: &Path) -> SqliteConnection {
    let mut conn = SqliteConnection::connect_with(
        &SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(sqlx::sqlite::SqliteJournalMode::Wal),
    )
    .await
    .unwrap();
    sqlx::query(&format!("PRAGMA application_id = {APPLICATION_ID}"))
        .execute(&mut conn)
        .await
        .unwrap();
    conn
}

async fn raw_connection(path: &Path) -> SqliteConnection {
    SqliteConnection::connect_with(&SqliteConnectOptions::new().filename(path))
        .await
        .unwrap()
}

#[tokio::test]
async fn create_and_reopen_round_trip() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    let run = new_run("r1", 42);
    store.create_run(&run).await.unwrap();
    store.close().await;

    let store = Store::open_existing(&path).await.unwrap();
    assert_eq!(store.path(), path);
    let loaded = store.load_run("r1").await.unwrap();
    assert_eq!(loaded.config_toml, run.config_toml);
    assert_eq!(loaded.archive_centroids.dim, 2);
    assert_eq!(
        bits(&loaded.archive_centroids.data),
        bits(&run.archive_centroids.data)
    );
    assert_eq!(loaded.occupancy_centroids, run.occupancy_centroids);
    assert!(loaded.elites.is_empty());
    let summary = loaded.summary;
    assert_eq!(
        summary,
        RunSummary {
            run_id: "r1".to_owned(),
            state: RunState::Running,
            seed: 42,
            generations_total: 10,
            last_generation: None,
            latest: None,
            created_at_ms: 1_000,
            heartbeat_at_ms: 1_000,
            spec_hash: "hash-r1".to_owned(),
            archive_cells: run.archive_centroids.rows() as u64,
            population: None,
            config_toml: run.config_toml.clone(),
            learner: None,
        }
    );
    assert_eq!(store.run_summary("r1").await.unwrap(), summary);
    assert_eq!(store.list_runs().await.unwrap(), vec![summary]);

    // Opening again with `open` keeps the data (migrations are idempotent).
    store.close().await;
    let store = Store::open(&path).await.unwrap();
    assert_eq!(store.list_runs().await.unwrap().len(), 1);
}

#[tokio::test]
async fn run_without_occupancy_centroids() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    let run = NewRun {
        occupancy_centroids: None,
        ..new_run("plain", 1)
    };
    store.create_run(&run).await.unwrap();
    assert_eq!(
        store.load_run("plain").await.unwrap().occupancy_centroids,
        None
    );
}

#[tokio::test]
async fn committed_generations_load_back_bit_for_bit() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 7)).await.unwrap();
    let want = commit_three(&store, "r1").await;
    store.close().await;

    let store = Store::open_existing(&path).await.unwrap();
    let loaded = store.load_run("r1").await.unwrap();
    assert_same_elites(&loaded.elites, &want);
    assert_same_elites(&store.elites("r1").await.unwrap(), &want);
    assert_same_elites(&[store.elite("r1", 2).await.unwrap().unwrap()], &want[2..3]);
    assert_eq!(
        store.elite("r1", 3).await.unwrap().unwrap().fitness,
        f32::INFINITY
    );

    let summary = &loaded.summary;
    assert_eq!(summary.last_generation, Some(2));
    assert_eq!(summary.state, RunState::Running);
    assert_eq!(summary.heartbeat_at_ms, generation(2).committed_at_ms);
    assert_same_generation(summary.latest.as_ref().unwrap(), &generation(2));
    assert_eq!(&store.run_summary("r1").await.unwrap(), summary);

    let history = store.generations("r1").await.unwrap();
    assert_eq!(history.len(), 3);
    for (i, record) in history.iter().enumerate() {
        assert_same_generation(record, &generation(i as u64));
    }
}

#[tokio::test]
async fn out_of_order_commit_is_refused_and_changes_nothing() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 7)).await.unwrap();

    let err = store
        .commit_generation("r1", &generation(1), &[elite(0, 1.0, 1)], None)
        .await
        .unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::OutOfOrder {
                last: None,
                expected: 0,
                got: 1,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("r1"), "{err}");
    assert!(store.elites("r1").await.unwrap().is_empty());
    assert!(store.generations("r1").await.unwrap().is_empty());

    let want = commit_three(&store, "r1").await;
    let before = store.load_run("r1").await.unwrap();
    for bad in [0, 1, 2, 4, 9] {
        let err = store
            .commit_generation("r1", &generation(bad), &[elite(0, 9.0, bad)], None)
            .await
            .unwrap_err();
        assert!(
            matches!(err, StoreError::OutOfOrder { last: Some(2), expected: 3, got, .. } if got == bad),
            "{err:?}"
        );
    }
    let after = store.load_run("r1").await.unwrap();
    assert_same_elites(&after.elites, &want);
    assert_eq!(after.summary, before.summary);
    assert_eq!(store.generations("r1").await.unwrap().len(), 3);
}

#[tokio::test]
async fn failed_transaction_leaves_previous_state() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 7)).await.unwrap();
    let want = commit_three(&store, "r1").await;
    let before = store.load_run("r1").await.unwrap();

    // A stray row for generation 3 makes the generation insert fail after the elite upserts
    // have already run inside the transaction.
    let mut stray = generation(3);
    stray.archive_digest = "stray".to_owned();
    sqlx::query(&format!(
        "INSERT INTO generations (run_id, {GENERATION_COLUMNS}) \
         VALUES ('r1', 3, 1, 0.5, 0.5, NULL, NULL, NULL, 1, 'stray', x'', 0, 0, \
         NULL, NULL, NULL, NULL, NULL, 0, NULL, NULL, NULL, NULL)"
    ))
    .execute(&store.pool)
    .await
    .unwrap();

    let err = store
        .commit_generation(
            "r1",
            &generation(3),
            &[elite(0, 100.0, 3), elite(1, 100.0, 3)],
            None,
        )
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Sqlx(_)), "{err:?}");

    let after = store.load_run("r1").await.unwrap();
    assert_same_elites(&after.elites, &want);
    assert_eq!(after.summary, before.summary);
    let history = store.generations("r1").await.unwrap();
    assert_eq!(history.len(), 4);
    assert_eq!(history[3].archive_digest, "stray");
}

#[tokio::test]
async fn invalid_records_are_refused_before_writing() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 7)).await.unwrap();

    let cases: Vec<(GenerationRecord, Vec<EliteRecord>)> = vec![
        (generation(0), vec![elite(0, f32::NAN, 0)]),
        (generation(0), vec![elite(4, 1.0, 0)]), // the archive has 4 cells
        (generation(0), vec![elite(1, 1.0, 0), elite(1, 2.0, 0)]),
        (
            GenerationRecord {
                coverage: Some(f64::NAN),
                ..generation(0)
            },
            vec![],
        ),
        (
            GenerationRecord {
                max_fitness: Some(f64::NAN),
                ..generation(0)
            },
            vec![],
        ),
        (
            GenerationRecord {
                evaluations: u64::MAX,
                ..generation(0)
            },
            vec![],
        ),
    ];
    for (record, elites) in cases {
        let err = store
            .commit_generation("r1", &record, &elites, None)
            .await
            .unwrap_err();
        assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
    }
    let summary = store.run_summary("r1").await.unwrap();
    assert_eq!(summary.last_generation, None);
    assert!(store.elites("r1").await.unwrap().is_empty());
    assert!(store.generations("r1").await.unwrap().is_empty());

    let bad_runs = [
        new_run("", 1),
        NewRun {
            archive_centroids: Blob2d {
                dim: 0,
                data: vec![],
            },
            ..new_run("a", 1)
        },
        NewRun {
            archive_centroids: Blob2d {
                dim: 3,
                data: vec![1.0; 4],
            },
            ..new_run("b", 1)
        },
        NewRun {
            generations_total: u64::MAX,
            ..new_run("d", 1)
        },
    ];
    for run in &bad_runs {
        let err = store.create_run(run).await.unwrap_err();
        assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
    }
    assert_eq!(store.list_runs().await.unwrap().len(), 1);
}

#[tokio::test]
async fn full_range_seed_round_trips() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    for (i, seed) in [u64::MAX, i64::MAX as u64 + 1, 0].into_iter().enumerate() {
        store
            .create_run(&new_run(&format!("s{i}"), seed))
            .await
            .unwrap();
    }
    store.close().await;
    let store = Store::open_existing(&path).await.unwrap();
    let seeds: Vec<u64> = store
        .list_runs()
        .await
        .unwrap()
        .iter()
        .map(|s| s.seed)
        .collect();
    assert_eq!(seeds, vec![u64::MAX, i64::MAX as u64 + 1, 0]);
    assert_eq!(store.run_summary("s0").await.unwrap().seed, u64::MAX);
}

#[tokio::test]
async fn unknown_run_errors_name_the_run_and_the_file() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("known", 1)).await.unwrap();

    let errors = vec![
        store.run_summary("abc").await.unwrap_err(),
        store.load_run("abc").await.unwrap_err(),
        store.elites("abc").await.unwrap_err(),
        store.elite("abc", 0).await.unwrap_err(),
        store.generations("abc").await.unwrap_err(),
        store.learner_state("abc").await.unwrap_err(),
        store.replay_chunks("abc").await.unwrap_err(),
        store.heartbeat("abc", 5).await.unwrap_err(),
        store
            .set_state("abc", RunState::Finished, 5)
            .await
            .unwrap_err(),
        store
            .commit_generation("abc", &generation(0), &[], None)
            .await
            .unwrap_err(),
    ];
    for err in errors {
        assert!(
            matches!(&err, StoreError::UnknownRun { run, .. } if run == "abc"),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            format!("no run `abc` in {}", path.display())
        );
    }
    // An existing run with an empty cell is not an error.
    assert!(store.elite("known", 0).await.unwrap().is_none());
}

#[tokio::test]
async fn duplicate_run_is_refused() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    let err = store.create_run(&new_run("r1", 2)).await.unwrap_err();
    assert!(
        matches!(&err, StoreError::DuplicateRun { run, .. } if run == "r1"),
        "{err:?}"
    );
    assert!(err.to_string().contains("`r1`"), "{err}");
    assert_eq!(store.run_summary("r1").await.unwrap().seed, 1);
}

#[tokio::test]
async fn state_and_heartbeat_updates() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();

    store.heartbeat("r1", 1_500).await.unwrap();
    let summary = store.run_summary("r1").await.unwrap();
    assert_eq!(
        (summary.state, summary.heartbeat_at_ms),
        (RunState::Running, 1_500)
    );

    store
        .set_state("r1", RunState::Interrupted, 1_600)
        .await
        .unwrap();
    let summary = store.run_summary("r1").await.unwrap();
    assert_eq!(
        (summary.state, summary.heartbeat_at_ms),
        (RunState::Interrupted, 1_600)
    );

    // Stopping released the claim: committing needs a new one. Resuming and committing makes
    // the run running again.
    let err = store
        .commit_generation("r1", &generation(0), &[], None)
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::ClaimLost { .. }), "{err:?}");
    store.claim_run("r1", 1_700, STALE, false).await.unwrap();
    store
        .commit_generation("r1", &generation(0), &[], None)
        .await
        .unwrap();
    let summary = store.run_summary("r1").await.unwrap();
    assert_eq!(summary.state, RunState::Running);
    assert_eq!(summary.heartbeat_at_ms, generation(0).committed_at_ms);

    store
        .set_state("r1", RunState::Finished, 3_000)
        .await
        .unwrap();
    assert_eq!(
        store.run_summary("r1").await.unwrap().state,
        RunState::Finished
    );
    assert_eq!(owner_of(&store, "r1").await, None);
}

#[test]
fn run_state_strings_round_trip() {
    for state in [RunState::Running, RunState::Interrupted, RunState::Finished] {
        assert_eq!(state.as_str().parse::<RunState>().unwrap(), state);
        assert_eq!(state.to_string(), state.as_str());
    }
    let err = "paused".parse::<RunState>().unwrap_err();
    assert!(err.to_string().contains("`paused`"));
}

#[tokio::test]
async fn text_file_is_not_ours_and_left_unchanged() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let contents = b"this is a text file, not a database\n".repeat(20);
    std::fs::write(&path, &contents).unwrap();

    for err in [
        Store::open(&path).await.unwrap_err(),
        Store::open_existing(&path).await.unwrap_err(),
    ] {
        assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
        let message = err.to_string();
        assert!(
            message.starts_with(&format!("`{}` is not an elites database: ", path.display())),
            "{message}"
        );
    }
    assert_eq!(std::fs::read(&path).unwrap(), contents);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "no -wal or -shm file left behind");
}

#[tokio::test]
async fn short_file_with_sqlite_magic_is_not_ours() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let mut contents = b"SQLite format 3\0".to_vec();
    contents.extend_from_slice(&[0xAB; 40]);
    std::fs::write(&path, &contents).unwrap();
    let err = Store::open(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
    assert_eq!(std::fs::read(&path).unwrap(), contents);
}

#[tokio::test]
async fn foreign_sqlite_database_is_not_ours_and_left_unchanged() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let contents = foreign_database(
        &path,
        &[
            "CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)",
            "INSERT INTO customers (name) VALUES ('ada')",
        ],
    )
    .await;

    for err in [
        Store::open(&path).await.unwrap_err(),
        Store::open_existing(&path).await.unwrap_err(),
    ] {
        assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
        assert!(err.to_string().contains("`customers`"), "{err}");
    }
    assert_eq!(std::fs::read(&path).unwrap(), contents);
}

#[tokio::test]
async fn database_with_another_application_id_is_not_ours() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let contents = foreign_database(&path, &["PRAGMA application_id = 1234"]).await;

    let err = Store::open(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
    assert!(err.to_string().contains("0x000004d2"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), contents);
}

#[tokio::test]
async fn open_existing_never_creates_a_file() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let err = Store::open_existing(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::NotFound { .. }), "{err:?}");
    assert_eq!(
        err.to_string(),
        format!(
            "no elites database at `{}`: the file does not exist",
            path.display()
        )
    );
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

    // An empty file is not an elites database for `open_existing` (and stays empty) ...
    std::fs::write(&path, b"").unwrap();
    let err = Store::open_existing(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 0);
    // ... while `open` initialises it.
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
}

#[tokio::test]
async fn open_in_missing_directory_names_the_path() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("no-such-dir").join("runs.sqlite");
    let err = Store::open(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::Open { .. }), "{err:?}");
    assert!(
        err.to_string().contains(&path.display().to_string()),
        "{err}"
    );
}

#[tokio::test]
async fn two_runs_in_one_file_are_independent() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("a", 1)).await.unwrap();
    store.create_run(&new_run("b", 2)).await.unwrap();

    let want_a = commit_three(&store, "a").await;
    // Run b starts at generation 0 on its own and its cells do not collide with a's.
    store
        .commit_generation("b", &generation(0), &[elite(0, 50.0, 0)], None)
        .await
        .unwrap();
    store
        .set_state("b", RunState::Finished, 9_000)
        .await
        .unwrap();

    let a = store.load_run("a").await.unwrap();
    let b = store.load_run("b").await.unwrap();
    assert_same_elites(&a.elites, &want_a);
    assert_same_elites(&b.elites, &[elite(0, 50.0, 0)]);
    assert_eq!(a.summary.last_generation, Some(2));
    assert_eq!(b.summary.last_generation, Some(0));
    assert_eq!(a.summary.state, RunState::Running);
    assert_eq!(b.summary.state, RunState::Finished);
    assert_eq!(store.generations("b").await.unwrap().len(), 1);

    let listed: Vec<String> = store
        .list_runs()
        .await
        .unwrap()
        .into_iter()
        .map(|s| s.run_id)
        .collect();
    assert_eq!(listed, vec!["a", "b"]);
}

#[tokio::test]
async fn wal_mode_and_application_id_are_set() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    assert_eq!(mode, "wal");
    let sync: i64 = sqlx::query_scalar("PRAGMA synchronous")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    assert_eq!(sync, 1, "synchronous=NORMAL");
    let fk: i64 = sqlx::query_scalar("PRAGMA foreign_keys")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    assert_eq!(fk, 1);
    store.close().await;

    // The mode and the id are persistent: a plain connection sees them.
    let mut conn = raw_connection(&path).await;
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    assert_eq!(mode, "wal");
    let id: i64 = sqlx::query_scalar("PRAGMA application_id")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    assert_eq!(id, i64::from(APPLICATION_ID));
    conn.close().await.unwrap();
}

#[tokio::test]
async fn commits_are_visible_to_another_store_without_closing() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let writer = Store::open(&path).await.unwrap();
    writer.create_run(&new_run("r1", 1)).await.unwrap();
    let want = commit_three(&writer, "r1").await;

    // Without closing the writer (as after a crash, the WAL is not checkpointed).
    let reader = Store::open_existing(&path).await.unwrap();
    assert_same_elites(&reader.elites("r1").await.unwrap(), &want);
    assert_eq!(
        reader.run_summary("r1").await.unwrap().last_generation,
        Some(2)
    );
}

#[tokio::test]
async fn corrupt_blobs_and_states_are_reported() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    commit_three(&store, "r1").await;

    sqlx::query("UPDATE elites SET genome = x'000000' WHERE run_id = 'r1' AND cell = 1")
        .execute(&store.pool)
        .await
        .unwrap();
    for err in [
        store.elites("r1").await.unwrap_err(),
        store.load_run("r1").await.unwrap_err(),
        store.elite("r1", 1).await.unwrap_err(),
    ] {
        assert!(matches!(err, StoreError::Corrupt { .. }), "{err:?}");
        assert!(err.to_string().contains("genome of cell 1"), "{err}");
    }
    assert!(store.elite("r1", 0).await.unwrap().is_some());

    // A CHECK constraint keeps bad states out; bypass it to test the reader.
    let mut conn = store.pool.acquire().await.unwrap();
    sqlx::query("PRAGMA ignore_check_constraints = ON")
        .execute(&mut *conn)
        .await
        .unwrap();
    sqlx::query("UPDATE runs SET state = 'paused' WHERE run_id = 'r1'")
        .execute(&mut *conn)
        .await
        .unwrap();
    drop(conn);
    let err = store.run_summary("r1").await.unwrap_err();
    assert!(matches!(err, StoreError::Corrupt { .. }), "{err:?}");
    assert!(err.to_string().contains("paused"), "{err}");
}

/// Bytes per replay row in the learner tests (three f32).
const ROW_BYTES: usize = 12;

/// The rows a generation appends: `rows` rows of distinct little-endian f32 (NaN and -0.0
/// included, to check the bytes come back untouched).
fn chunk(generation: u64, first_row: u64, rows: u64) -> ReplayChunk {
    let mut data = Vec::with_capacity(rows as usize * ROW_BYTES);
    for row in first_row..first_row + rows {
        for value in [row as f32, -0.0, f32::from_bits(0x7fc0_0000 | row as u32)] {
            data.extend_from_slice(&value.to_le_bytes());
        }
    }
    ReplayChunk {
        generation,
        first_row,
        rows,
        data,
    }
}

fn learner_record(generation: u64) -> LearnerRecord {
    LearnerRecord {
        critic_loss: if generation == 0 {
            -0.0
        } else {
            0.5 / (generation as f64)
        },
        mean_q: -1.25 * generation as f64,
        greedy_fitness: if generation.is_multiple_of(2) {
            None
        } else {
            Some(f64::NEG_INFINITY)
        },
        replay_size: 4 * (generation + 1),
        critic_steps: 100 * generation,
    }
}

fn learner_generation(generation: u64) -> GenerationRecord {
    GenerationRecord {
        learner: Some(learner_record(generation)),
        projected: None,
        ..self::generation(generation)
    }
}

fn learner_state_bytes(generation: u64) -> Vec<u8> {
    let mut state = b"td3-v1".to_vec();
    state.extend((0..1000u32).map(|i| (i as u64 * 31 + generation) as u8));
    state
}

/// Commits generation `g` of a learner run with a FIFO of `capacity` rows that gained `rows`
/// rows (starting at `first_row`) in this generation.
async fn commit_learner(
    store: &Store,
    run: &str,
    g: u64,
    first_row: u64,
    rows: u64,
    capacity: u64,
) -> Result<(), StoreError> {
    let end = first_row + rows;
    store
        .commit_generation(
            run,
            &learner_generation(g),
            &[elite((g % 4) as u32, g as f32, g)],
            Some(&LearnerCommit {
                state: learner_state_bytes(g),
                chunk: (rows > 0).then(|| chunk(g, first_row, rows)),
                keep_from_row: end.saturating_sub(capacity),
            }),
        )
        .await
}

/// `(generation, first_row, rows)` of the stored chunks.
async fn chunk_spans(store: &Store, run: &str) -> Vec<(u64, u64, u64)> {
    store
        .replay_chunks(run)
        .await
        .unwrap()
        .iter()
        .map(|c| (c.generation, c.first_row, c.rows))
        .collect()
}

#[tokio::test]
async fn learner_state_and_replay_chunks_round_trip_across_reopen() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("pga", 3)).await.unwrap();
    store.create_run(&new_run("plain", 4)).await.unwrap();
    assert_eq!(store.learner_state("pga").await.unwrap(), None);
    assert!(store.replay_chunks("pga").await.unwrap().is_empty());

    // A large capacity: nothing is overwritten. Generation 2 adds no rows.
    commit_learner(&store, "pga", 0, 0, 5, 1_000).await.unwrap();
    commit_learner(&store, "pga", 1, 5, 3, 1_000).await.unwrap();
    commit_learner(&store, "pga", 2, 8, 0, 1_000).await.unwrap();
    commit_learner(&store, "pga", 3, 8, 7, 1_000).await.unwrap();
    commit_three(&store, "plain").await;
    store.close().await;

    let store = Store::open_existing(&path).await.unwrap();
    assert_eq!(
        store.learner_state("pga").await.unwrap(),
        Some((3, learner_state_bytes(3)))
    );
    assert_eq!(
        store.replay_chunks("pga").await.unwrap(),
        vec![chunk(0, 0, 5), chunk(1, 5, 3), chunk(3, 8, 7)]
    );
    let history = store.generations("pga").await.unwrap();
    assert_eq!(history.len(), 4);
    for (g, record) in history.iter().enumerate() {
        assert_same_generation(record, &learner_generation(g as u64));
        let learner = record.learner.as_ref().unwrap();
        let want = learner_record(g as u64);
        assert_eq!(learner.critic_loss.to_bits(), want.critic_loss.to_bits());
    }

    // The summary carries the last generation's figures; runs without a learner have none.
    let summary = store.run_summary("pga").await.unwrap();
    assert_eq!(summary.learner, Some(learner_record(3)));
    assert_eq!(summary.latest.unwrap().learner, Some(learner_record(3)));
    let listed = store.list_runs().await.unwrap();
    assert_eq!(listed[0].learner, Some(learner_record(3)));
    assert_eq!(listed[1].learner, None);
    assert_eq!(
        store.load_run("pga").await.unwrap().summary.learner,
        Some(learner_record(3))
    );
    assert_eq!(store.learner_state("plain").await.unwrap(), None);
    assert!(store.replay_chunks("plain").await.unwrap().is_empty());
    assert!(
        store
            .generations("plain")
            .await
            .unwrap()
            .iter()
            .all(|g| g.learner.is_none())
    );

    // A generation's figures may come without an evaluated greedy actor, and -0.0 survives.
    let first = &store.generations("pga").await.unwrap()[0];
    let figures = first.learner.as_ref().unwrap();
    assert_eq!(figures.greedy_fitness, None);
    assert_eq!(figures.critic_loss.to_bits(), (-0.0f64).to_bits());
}

#[tokio::test]
async fn rolling_window_deletes_only_wholly_overwritten_chunks() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    store.create_run(&new_run("other", 2)).await.unwrap();
    // A FIFO of 10 rows, 4 new rows per generation.
    commit_learner(&store, "other", 0, 0, 4, 10).await.unwrap();
    commit_learner(&store, "r1", 0, 0, 4, 10).await.unwrap();
    commit_learner(&store, "r1", 1, 4, 4, 10).await.unwrap();
    // Rows 0..2 are overwritten: chunk 0 is only partly behind and stays.
    commit_learner(&store, "r1", 2, 8, 4, 10).await.unwrap();
    assert_eq!(
        chunk_spans(&store, "r1").await,
        vec![(0, 0, 4), (1, 4, 4), (2, 8, 4)]
    );
    // keep_from_row 6: chunk 0 (rows 0..4) goes, chunk 1 (4..8) is partly live and stays.
    commit_learner(&store, "r1", 3, 12, 4, 10).await.unwrap();
    assert_eq!(
        chunk_spans(&store, "r1").await,
        vec![(1, 4, 4), (2, 8, 4), (3, 12, 4)]
    );
    // No new rows; keep_from_row exactly at the end of chunk 1 deletes it.
    store
        .commit_generation(
            "r1",
            &learner_generation(4),
            &[],
            Some(&LearnerCommit {
                state: learner_state_bytes(4),
                chunk: None,
                keep_from_row: 8,
            }),
        )
        .await
        .unwrap();
    assert_eq!(chunk_spans(&store, "r1").await, vec![(2, 8, 4), (3, 12, 4)]);
    // A chunk larger than the FIFO: every older chunk goes, the new one stays whole.
    commit_learner(&store, "r1", 5, 16, 12, 10).await.unwrap();
    assert_eq!(chunk_spans(&store, "r1").await, vec![(5, 16, 12)]);
    let chunks = store.replay_chunks("r1").await.unwrap();
    assert_eq!(chunks, vec![chunk(5, 16, 12)]);
    assert_eq!(
        store.learner_state("r1").await.unwrap(),
        Some((5, learner_state_bytes(5)))
    );
    // The other run's chunks are not touched by r1's deletes.
    assert_eq!(chunk_spans(&store, "other").await, vec![(0, 0, 4)]);
    store.close().await;

    let store = Store::open_existing(&path).await.unwrap();
    assert_eq!(store.replay_chunks("r1").await.unwrap(), chunks);
    let stored: i64 = sqlx::query_scalar("SELECT count(*) FROM replay_chunks")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    assert_eq!(stored, 2);
}

/// Everything a learner commit can change, to compare before and after a failed one (elites
/// as bit patterns: their genomes hold NaN).
async fn learner_snapshot(
    store: &Store,
    run: &str,
) -> (
    RunSummary,
    Vec<(u32, u32, Vec<u32>, u64)>,
    Vec<GenerationRecord>,
    Option<(u64, Vec<u8>)>,
    Vec<ReplayChunk>,
) {
    (
        store.run_summary(run).await.unwrap(),
        store
            .elites(run)
            .await
            .unwrap()
            .iter()
            .map(|e| (e.cell, e.fitness.to_bits(), bits(&e.genome), e.generation))
            .collect(),
        store.generations(run).await.unwrap(),
        store.learner_state(run).await.unwrap(),
        store.replay_chunks(run).await.unwrap(),
    )
}

#[tokio::test]
async fn failed_learner_commit_leaves_state_and_chunks_untouched() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    for g in 0..3 {
        commit_learner(&store, "r1", g, 4 * g, 4, 10).await.unwrap();
    }
    let before = learner_snapshot(&store, "r1").await;
    assert_eq!(before.4.len(), 3);

    // A stray generation-3 row makes the generation insert fail inside the transaction; the
    // commit would also have deleted chunk 0 (keep_from_row 6) and replaced the state.
    sqlx::query(&format!(
        "INSERT INTO generations (run_id, {GENERATION_COLUMNS}) \
         VALUES ('r1', 3, 1, 0.5, 0.5, NULL, NULL, NULL, 1, 'stray', x'', 0, 0, \
         NULL, NULL, NULL, NULL, NULL, 0, NULL, NULL, NULL, NULL)"
    ))
    .execute(&store.pool)
    .await
    .unwrap();
    let err = commit_learner(&store, "r1", 3, 12, 4, 10)
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Sqlx(_)), "{err:?}");
    let mut after = learner_snapshot(&store, "r1").await;
    assert_eq!(after.2.pop().unwrap().archive_digest, "stray");
    assert_eq!(after, before);
    sqlx::query("DELETE FROM generations WHERE run_id = 'r1' AND generation = 3")
        .execute(&store.pool)
        .await
        .unwrap();

    // Out of order.
    let err = commit_learner(&store, "r1", 5, 12, 4, 10)
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::OutOfOrder { .. }), "{err:?}");
    assert_eq!(learner_snapshot(&store, "r1").await, before);

    // Invalid learner commits, refused before or inside the transaction.
    let commit = |chunk: Option<ReplayChunk>, keep_from_row: u64| LearnerCommit {
        state: learner_state_bytes(3),
        chunk,
        keep_from_row,
    };
    let mut bad_width = chunk(3, 12, 4);
    bad_width.data.truncate(4 * 8);
    let mut ragged = chunk(3, 12, 4);
    ragged.data.pop();
    let cases = vec![
        (
            learner_generation(3),
            commit(Some(chunk(2, 12, 4)), 6),
            "generation 3",
        ),
        (
            learner_generation(3),
            commit(Some(chunk(3, 13, 4)), 6),
            "row 12",
        ),
        (
            learner_generation(3),
            commit(Some(chunk(3, 8, 4)), 6),
            "row 12",
        ),
        (learner_generation(3), commit(Some(bad_width), 6), "bytes"),
        (learner_generation(3), commit(Some(ragged), 6), "f32"),
        (
            learner_generation(3),
            commit(
                Some(ReplayChunk {
                    rows: 0,
                    data: vec![],
                    ..chunk(3, 12, 0)
                }),
                6,
            ),
            "no rows",
        ),
        (
            learner_generation(3),
            commit(Some(chunk(3, 12, 4)), 17),
            "keep_from_row",
        ),
        (learner_generation(3), commit(None, 13), "keep_from_row"),
        (
            learner_generation(3),
            commit(
                Some(ReplayChunk {
                    generation: 3,
                    first_row: u64::MAX - 1,
                    rows: 4,
                    data: vec![0; 4 * ROW_BYTES],
                }),
                6,
            ),
            "overflows",
        ),
        (
            GenerationRecord {
                learner: Some(LearnerRecord {
                    critic_loss: f64::NAN,
                    ..learner_record(3)
                }),
                ..generation(3)
            },
            commit(Some(chunk(3, 12, 4)), 6),
            "critic loss",
        ),
        (
            GenerationRecord {
                learner: Some(LearnerRecord {
                    critic_steps: u64::MAX,
                    ..learner_record(3)
                }),
                ..generation(3)
            },
            commit(Some(chunk(3, 12, 4)), 6),
            "critic steps",
        ),
    ];
    for (record, learner, needle) in &cases {
        let err = store
            .commit_generation("r1", record, &[elite(0, 50.0, 3)], Some(learner))
            .await
            .unwrap_err();
        assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
        assert!(err.to_string().contains(needle), "{needle}: {err}");
    }
    // A run with a learner cannot commit a generation without its state.
    let err = store
        .commit_generation("r1", &learner_generation(3), &[], None)
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Invalid { .. }), "{err:?}");
    assert!(err.to_string().contains("learner state"), "{err}");
    assert_eq!(learner_snapshot(&store, "r1").await, before);

    // The valid commit still goes through afterwards.
    commit_learner(&store, "r1", 3, 12, 4, 10).await.unwrap();
    assert_eq!(
        chunk_spans(&store, "r1").await,
        vec![(1, 4, 4), (2, 8, 4), (3, 12, 4)]
    );
}

#[tokio::test]
async fn non_contiguous_replay_chunks_are_reported() {
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    for g in 0..4 {
        commit_learner(&store, "r1", g, 4 * g, 4, 100)
            .await
            .unwrap();
    }
    // Lose a chunk in the middle (the store never does this).
    sqlx::query("DELETE FROM replay_chunks WHERE run_id = 'r1' AND generation = 1")
        .execute(&store.pool)
        .await
        .unwrap();
    let err = store.replay_chunks("r1").await.unwrap_err();
    assert!(
        matches!(
            &err,
            StoreError::ReplayGap { run, expected: 4, found: 8, .. } if run == "r1"
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(message.contains("`r1`"), "{message}");
    assert!(message.contains("row 4"), "{message}");
    assert!(message.contains("row 8"), "{message}");
    assert!(message.contains(&path.display().to_string()), "{message}");

    // Overlapping chunks are a gap too, and so is a change of row width.
    sqlx::query("UPDATE replay_chunks SET first_row = 3 WHERE run_id = 'r1' AND generation = 2")
        .execute(&store.pool)
        .await
        .unwrap();
    let err = store.replay_chunks("r1").await.unwrap_err();
    assert!(
        matches!(
            err,
            StoreError::ReplayGap {
                expected: 4,
                found: 3,
                ..
            }
        ),
        "{err:?}"
    );
    sqlx::query(
        "UPDATE replay_chunks SET first_row = 4, data = zeroblob(4 * 4 * 4) \
         WHERE run_id = 'r1' AND generation = 2",
    )
    .execute(&store.pool)
    .await
    .unwrap();
    let err = store.replay_chunks("r1").await.unwrap_err();
    assert!(matches!(err, StoreError::Corrupt { .. }), "{err:?}");
    assert!(err.to_string().contains("bytes"), "{err}");
}

#[tokio::test]
async fn partly_null_learner_figures_are_corrupt() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    store.create_run(&new_run("r1", 1)).await.unwrap();
    commit_learner(&store, "r1", 0, 0, 4, 10).await.unwrap();

    // The schema refuses partial figures ...
    let err = sqlx::query("UPDATE generations SET mean_q = NULL WHERE run_id = 'r1'")
        .execute(&store.pool)
        .await
        .unwrap_err();
    assert!(err.to_string().contains("CHECK"), "{err}");
    // ... and the reader reports them if they get in anyway.
    let mut conn = store.pool.acquire().await.unwrap();
    sqlx::query("PRAGMA ignore_check_constraints = ON")
        .execute(&mut *conn)
        .await
        .unwrap();
    sqlx::query("UPDATE generations SET mean_q = NULL WHERE run_id = 'r1'")
        .execute(&mut *conn)
        .await
        .unwrap();
    drop(conn);
    for err in [
        store.run_summary("r1").await.unwrap_err(),
        store.generations("r1").await.unwrap_err(),
    ] {
        assert!(matches!(err, StoreError::Corrupt { .. }), "{err:?}");
        assert!(err.to_string().contains("partly NULL"), "{err}");
    }
}

#[tokio::test]
async fn learner_tables_are_not_foreign_objects() {
    // A foreign database that happens to have tables named like ours is still not ours.
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let contents = foreign_database(&path, &["CREATE TABLE replay_chunks (x)"]).await;
    let err = Store::open(&path).await.unwrap_err();
    assert!(matches!(err, StoreError::NotOurs { .. }), "{err:?}");
    assert_eq!(std::fs::read(&path).unwrap(), contents);
}

/// Commits `generations` generations of a learner run with a `state_bytes` state and chunks of
/// `chunk_rows` rows of `row_bytes` bytes into a FIFO of `capacity` rows; returns each commit's
/// wall time and the database's page count after each commit.
async fn rolling_commits(
    store: &Store,
    generations: u64,
    state_bytes: usize,
    chunk_rows: u64,
    row_bytes: usize,
    capacity: u64,
) -> (Vec<std::time::Duration>, Vec<i64>) {
    store.create_run(&new_run("roll", 1)).await.unwrap();
    let mut times = Vec::new();
    let mut pages = Vec::new();
    for g in 0..generations {
        let first_row = g * chunk_rows;
        let fill = (g % 251) as u8;
        let commit = LearnerCommit {
            state: vec![fill; state_bytes],
            chunk: Some(ReplayChunk {
                generation: g,
                first_row,
                rows: chunk_rows,
                data: vec![fill; chunk_rows as usize * row_bytes],
            }),
            keep_from_row: (first_row + chunk_rows).saturating_sub(capacity),
        };
        let started = std::time::Instant::now();
        store
            .commit_generation("roll", &learner_generation(g), &[], Some(&commit))
            .await
            .unwrap();
        times.push(started.elapsed());
        pages.push(
            sqlx::query_scalar("PRAGMA page_count")
                .fetch_one(&store.pool)
                .await
                .unwrap(),
        );
    }
    (times, pages)
}

#[tokio::test]
async fn rolling_window_reuses_freed_pages() {
    let dir = TempDir::new().unwrap();
    let store = Store::open(&db_path(&dir)).await.unwrap();
    // 8 chunks of 32 KB live at a time.
    let (_, pages) = rolling_commits(&store, 40, 4_000, 1_000, 32, 8_000).await;
    assert_eq!(store.replay_chunks("roll").await.unwrap().len(), 8);
    // Once the window is full, the deleted chunks' pages take the new ones: the file stops
    // growing (a page or two of b-tree slack aside).
    let full = pages[10];
    assert!(
        pages[10..].iter().all(|p| *p <= full + 4),
        "page counts after the window filled: {:?}",
        &pages[10..]
    );
}

/// Commit time of a PGA-MAP-Elites PointMaze generation: a 50 KB learner state and an 800 KB
/// replay chunk (25,600 transitions of 8 f32) into a FIFO of 1,000,000 rows, then the resume
/// read of the full buffer. Run with
/// `cargo test -p elites-coordinator --release learner_commit_timing -- --ignored --nocapture`.
#[tokio::test]
#[ignore = "timing; prints with --nocapture"]
async fn learner_commit_timing() {
    const ROWS: u64 = 25_600;
    const CAPACITY: u64 = 1_000_000;
    const GENERATIONS: u64 = 80;
    let dir = TempDir::new().unwrap();
    let path = db_path(&dir);
    let store = Store::open(&path).await.unwrap();
    let (times, pages) = rolling_commits(&store, GENERATIONS, 50 * 1024, ROWS, 32, CAPACITY).await;
    let filled = CAPACITY.div_ceil(ROWS) as usize; // first generation with a delete
    let report = |name: &str, times: &[std::time::Duration]| {
        let mut ms: Vec<f64> = times.iter().map(|t| t.as_secs_f64() * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        println!(
            "{name}: mean {:.2} ms, median {:.2} ms, max {:.2} ms over {} commits",
            ms.iter().sum::<f64>() / ms.len() as f64,
            ms[ms.len() / 2],
            ms[ms.len() - 1],
            ms.len()
        );
    };
    report("filling the FIFO (no deletes)", &times[1..filled]);
    report(
        "steady state (one chunk deleted per commit)",
        &times[filled..],
    );
    let page_size: i64 = sqlx::query_scalar("PRAGMA page_size")
        .fetch_one(&store.pool)
        .await
        .unwrap();
    let mib = |pages: i64| (pages * page_size) as f64 / (1024.0 * 1024.0);
    println!(
        "database size: {:.1} MiB when the FIFO filled, {:.1} MiB after {GENERATIONS} generations",
        mib(pages[filled]),
        mib(pages[pages.len() - 1])
    );
    let started = std::time::Instant::now();
    let chunks = store.replay_chunks("roll").await.unwrap();
    let rows: u64 = chunks.iter().map(|c| c.rows).sum();
    println!(
        "replay_chunks (resume read): {} chunks, {rows} rows, {:.1} ms",
        chunks.len(),
        started.elapsed().as_secs_f64() * 1e3
    );
    let started = std::time::Instant::now();
    store.close().await;
    println!(
        "close (WAL checkpoint): {:.1} ms, file {:.1} MiB",
        started.elapsed().as_secs_f64() * 1e3,
        std::fs::metadata(&path).unwrap().len() as f64 / (1024.0 * 1024.0)
    );
}
