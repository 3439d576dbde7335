use std::path::{Path, PathBuf};

use sqlx::Connection;
use sqlx::sqlite::{SqliteConnectOptions, SqliteConnection};
use tempfile::TempDir;

use super::*;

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
    }
}

fn generation(generation: u64) -> GenerationRecord {
    GenerationRecord {
        generation,
        filled: generation + 1,
        coverage: 0.25 * (generation + 1) as f64,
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
        .commit_generation(run, &generation(0), &[elite(2, 1.0, 0), elite(0, -0.0, 0)])
        .await
        .unwrap();
    store
        .commit_generation(run, &generation(1), &[elite(1, 2.0, 1)])
        .await
        .unwrap();
    // Cell 2 improves; cell 3 is new.
    store
        .commit_generation(
            run,
            &generation(2),
            &[elite(2, 3.5, 2), elite(3, f32::INFINITY, 2)],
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
            config_toml: run.config_toml.clone(),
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
        .commit_generation("r1", &generation(1), &[elite(0, 1.0, 1)])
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
            .commit_generation("r1", &generation(bad), &[elite(0, 9.0, bad)])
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
         VALUES ('r1', 3, 1, 0.5, 0.5, NULL, NULL, NULL, 1, 'stray', x'', 0, 0)"
    ))
    .execute(&store.pool)
    .await
    .unwrap();

    let err = store
        .commit_generation(
            "r1",
            &generation(3),
            &[elite(0, 100.0, 3), elite(1, 100.0, 3)],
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
                coverage: f64::NAN,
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
            .commit_generation("r1", &record, &elites)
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
            archive_centroids: Blob2d {
                dim: 3,
                data: vec![],
            },
            ..new_run("c", 1)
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
        store.heartbeat("abc", 5).await.unwrap_err(),
        store
            .set_state("abc", RunState::Finished, 5)
            .await
            .unwrap_err(),
        store
            .commit_generation("abc", &generation(0), &[])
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

    // Resuming and committing makes the run running again.
    store
        .commit_generation("r1", &generation(0), &[])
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
    let mut conn = SqliteConnection::connect_with(
        &SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true),
    )
    .await
    .unwrap();
    sqlx::query("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
        .execute(&mut conn)
        .await
        .unwrap();
    sqlx::query("INSERT INTO customers (name) VALUES ('ada')")
        .execute(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    let contents = std::fs::read(&path).unwrap();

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
    let mut conn = SqliteConnection::connect_with(
        &SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true),
    )
    .await
    .unwrap();
    sqlx::query("PRAGMA application_id = 1234")
        .execute(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    let contents = std::fs::read(&path).unwrap();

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
        .commit_generation("b", &generation(0), &[elite(0, 50.0, 0)])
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
