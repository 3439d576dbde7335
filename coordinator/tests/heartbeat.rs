//! The heartbeat of a run's coordinator: it stays fresh through every phase of a generation,
//! including a set-up far longer than the heartbeat interval (here the policy-gradient
//! learner's critic training, which the driver awaits before it hands out any task), and it
//! stops a run that another process took over.

mod support;

use elites_common::ids::RunId;
use elites_coordinator::config::RunConfig;
use elites_coordinator::driver::{Driver, RunError, unix_ms};
use elites_coordinator::embedded::EmbeddedWorkers;
use elites_coordinator::engine::{Engine, EngineOptions};
use elites_coordinator::learner::{Learner, LearnerCore};
use elites_coordinator::setup;
use elites_coordinator::setup::PreparedRun;
use elites_coordinator::status::STALE_AFTER_MS;
use elites_coordinator::storage::{NewRun, RunState, Store, StoreError};
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// A small PointMaze run.
fn maze_config() -> String {
    support::small_point_maze(3, 2, 50, 16)
}

/// With [`maze_config`]: generation 1 trains the critics for many steps before it emits its
/// offspring.
const LONG_SET_UP: &str = r#"
[pga]
enabled = true
replay_capacity = 2000
critic_hidden = [8, 8]
critic_steps = 120000
pg_steps = 10
batch_size = 32
threads = 1
"#;

/// The heartbeat interval of the test: short, so that the set-up spans many of them.
const HEARTBEAT: Duration = Duration::from_millis(100);

/// The oldest heartbeat the test accepts while the run goes on: ten intervals.
const MAX_AGE_MS: i64 = 1_000;

const RUN: &str = "beat";

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// Records `prepared` as run [`RUN`] of `store`, owned by it.
async fn create(store: &Store, prepared: &PreparedRun) {
    let config = &prepared.config;
    store
        .create_run(&NewRun {
            run_id: RUN.into(),
            config_toml: config.to_toml().unwrap(),
            seed: config.seed,
            generations_total: config.generations,
            spec_hash: prepared.spec.hash.clone(),
            created_at_ms: unix_ms(),
            archive_centroids: prepared.archive_blob(),
            occupancy_centroids: prepared.occupancy_blob(),
            projected_centroids: prepared.projected_blob(),
            population: None,
        })
        .await
        .unwrap();
}

fn engine(config: &RunConfig) -> Engine {
    Engine::new(EngineOptions {
        lease: config.lease.lease_config(),
        heartbeat: Duration::from_millis(config.lease.heartbeat_ms),
        long_poll: Duration::from_millis(500),
        wire: elites_coordinator::wire_limits::WireLimits::default(),
    })
}

#[test]
fn heartbeat_stays_fresh_through_a_long_generation_set_up() {
    let rt = runtime();
    let dir = tempfile::tempdir().unwrap();
    let config = RunConfig::parse(
        &format!("{}{LONG_SET_UP}", maze_config()),
        "test config",
        &[],
    )
    .unwrap();
    let prepared = setup::prepare_new(config.clone(), &mut |_, _| {}).unwrap();
    let learner = Learner::start(LearnerCore::new(&config).unwrap()).unwrap();
    rt.block_on(async {
        let store = Store::open(&dir.path().join("beat.sqlite")).await.unwrap();
        create(&store, &prepared).await;
        let engine = engine(&config);
        let workers = EmbeddedWorkers::start(&engine, 1).unwrap();

        // Watch the stored heartbeat while the run goes on; keep the oldest age seen.
        let watching = CancellationToken::new();
        let watcher = tokio::spawn({
            let store = store.clone();
            let watching = watching.clone();
            async move {
                let mut oldest = 0;
                loop {
                    tokio::select! {
                        () = watching.cancelled() => return oldest,
                        () = tokio::time::sleep(Duration::from_millis(25)) => {}
                    }
                    let summary = store.run_summary(RUN).await.unwrap();
                    oldest = oldest.max(unix_ms() - summary.heartbeat_at_ms);
                }
            }
        });

        let driver = Driver::new(RunId(RUN.into()), prepared, None, 0, Some(learner), None)
            .unwrap()
            .with_heartbeat_every(HEARTBEAT);
        driver
            .run(&engine, &store, &CancellationToken::new(), &mut |_| {})
            .await
            .unwrap();
        watching.cancel();
        let oldest = watcher.await.unwrap();
        workers.stop().await;

        let history = store.generations(RUN).await.unwrap();
        let set_up = history[1].duration_ms;
        eprintln!("generation 1 took {set_up} ms; the oldest heartbeat seen was {oldest} ms old");
        assert!(
            set_up >= 2 * MAX_AGE_MS,
            "generation 1 took {set_up} ms; the test needs a set-up well over {MAX_AGE_MS} ms"
        );
        assert!(
            oldest < MAX_AGE_MS,
            "the heartbeat was {oldest} ms old during a generation of {set_up} ms \
             (interval {HEARTBEAT:?})"
        );
    });
}

#[test]
fn a_run_taken_over_stops_and_writes_nothing_more() {
    let rt = runtime();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("taken.sqlite");
    let config = RunConfig::parse(&maze_config(), "test config", &[]).unwrap();
    let prepared = setup::prepare_new(config.clone(), &mut |_, _| {}).unwrap();
    rt.block_on(async {
        let first = Store::open(&path).await.unwrap();
        create(&first, &prepared).await;
        let engine = engine(&config);
        // No worker: generation 0 waits for results until the run is taken over.
        let driver = Driver::new(RunId(RUN.into()), prepared, None, 0, None, None)
            .unwrap()
            .with_heartbeat_every(HEARTBEAT);
        let second = Store::open_existing(&path).await.unwrap();
        let take_over = async {
            tokio::time::sleep(Duration::from_millis(500)).await;
            let now = unix_ms();
            second
                .claim_run(RUN, now, STALE_AFTER_MS, true)
                .await
                .unwrap();
            now
        };
        let never = CancellationToken::new();
        let mut progress = |_: &_| {};
        let run = driver.run(&engine, &first, &never, &mut progress);
        let (result, claimed_at) = tokio::time::timeout(Duration::from_secs(60), async {
            tokio::join!(run, take_over)
        })
        .await
        .expect("the run did not stop after it was taken over");
        match result {
            Err(RunError::Store(StoreError::ClaimLost { run, .. })) => assert_eq!(run, RUN),
            Err(e) => panic!("expected ClaimLost, got {e}"),
            Ok(_) => panic!("the run went on after it was taken over"),
        }

        // The run is as the new owner's claim left it: not marked interrupted, heartbeat
        // untouched since.
        tokio::time::sleep(HEARTBEAT * 3).await;
        let summary = second.run_summary(RUN).await.unwrap();
        assert_eq!(summary.state, RunState::Running);
        assert_eq!(summary.heartbeat_at_ms, claimed_at);
        assert_eq!(summary.last_generation, None);
        second.heartbeat(RUN, claimed_at + 1).await.unwrap();
    });
}
