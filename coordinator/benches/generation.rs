//! Time split of one generation at the PointMaze thesis setup (Table A.2: 128 offspring,
//! 1000 cells, 500 occupancy centroids, [16, 16] policy, 200 steps), phase by phase on
//! one core, then the wall time of whole generations through the engine with embedded
//! workers and SQLite persistence.
//!
//! Run: `cargo bench -p elites-coordinator --bench generation`
//!
//! The tessellations use as many k-means samples as centroids here (their quality does
//! not change the cost of a generation, only their sizes do).

use elites_common::archive::{Archive, Elite};
use elites_common::descriptor::DescriptorAccumulator;
use elites_common::emitter::IsoLineEmitter;
use elites_common::env;
use elites_common::evaluation::Evaluation;
use elites_common::policy::Policy;
use elites_common::rollout::{Episode, rollout};
use elites_common::seed;
use elites_coordinator::config::RunConfig;
use elites_coordinator::driver::{Driver, changed_elites, generation_record, unix_ms};
use elites_coordinator::engine::{Engine, EngineOptions};
use elites_coordinator::local::LocalSource;
use elites_coordinator::setup;
use elites_coordinator::storage::{NewRun, Store};
use elites_worker::{WorkerOptions, run_worker};
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;

const WARM_GENERATIONS: u64 = 30;
const MEASURED: u64 = 30;

fn config() -> RunConfig {
    RunConfig::parse(
        "[archive]\ncells = 1000\ncvt_samples = 1000\n[descriptor]\noccupancy_cvt_samples = 500\n",
        "bench",
        &[],
    )
    .expect("bench config")
}

#[derive(Default)]
struct Split {
    ask: Duration,
    rollout: Duration,
    descriptor: Duration,
    insert: Duration,
    digest: Duration,
    persist: Duration,
}

fn main() {
    let config = config();
    let prepared = setup::prepare_new(config.clone(), &mut |_, _| {}).expect("prepare");
    let spec = prepared.spec.spec.clone();
    let occupancy = prepared.spec.occupancy.clone();
    let mut archive: Archive = prepared.archive;
    let mut environment = env::make(&spec.env).expect("env");
    let layout = spec.layout().expect("layout");
    let mut policy = Policy::new(
        layout.clone(),
        environment.action_low(),
        environment.action_high(),
    )
    .expect("policy");
    let mut acc =
        DescriptorAccumulator::new(&spec.descriptor, environment.as_ref(), occupancy.as_ref())
            .expect("acc");
    let emitter = IsoLineEmitter::new(config.emitter.iso_line());
    let mut episode = Episode::default();
    let mut descriptor = Vec::new();

    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let dir = tempfile::tempdir().expect("tempdir");
    let store = rt
        .block_on(Store::open(&dir.path().join("bench.sqlite")))
        .expect("store");
    rt.block_on(
        store.create_run(&NewRun {
            run_id: "bench".into(),
            config_toml: config.to_toml().expect("toml"),
            seed: 0,
            generations_total: WARM_GENERATIONS + MEASURED,
            spec_hash: prepared.spec.hash.clone(),
            created_at_ms: unix_ms(),
            archive_centroids: elites_coordinator::storage::Blob2d {
                dim: archive.centroids().dim(),
                data: archive.centroids().as_slice().to_vec(),
            },
            occupancy_centroids: occupancy
                .as_ref()
                .map(|c| elites_coordinator::storage::Blob2d {
                    dim: c.dim(),
                    data: c.as_slice().to_vec(),
                }),
        }),
    )
    .expect("create run");

    let mut split = Split::default();
    let mut steps = 0u64;
    for g in 0..WARM_GENERATIONS + MEASURED {
        let measure = g >= WARM_GENERATIONS;
        let t = Instant::now();
        let genomes: Vec<Vec<f32>> = if g == 0 {
            (0..config.emitter.initial_batch as u64)
                .map(|i| {
                    let mut rng = seed::rng(i);
                    elites_common::policy::init_genome(&layout, &config.policy, &mut rng)
                })
                .collect()
        } else {
            let mut rng = seed::rng(g);
            emitter
                .ask(&archive, config.emitter.batch_size, &mut rng)
                .expect("ask")
        };
        let ask = t.elapsed();
        let mut batch = Vec::with_capacity(genomes.len());
        let (mut rollout_time, mut descriptor_time) = (Duration::ZERO, Duration::ZERO);
        for (i, genome) in genomes.into_iter().enumerate() {
            let task_seed = seed::task_seed(0, g, i as u32);
            let t = Instant::now();
            rollout(
                environment.as_mut(),
                &mut policy,
                &genome,
                seed::derive(task_seed, seed::Stream::Episode, &[0]),
                &mut episode,
            )
            .expect("rollout");
            rollout_time += t.elapsed();
            steps += episode.len() as u64;
            let t = Instant::now();
            acc.reset();
            acc.add_episode(&episode).expect("descriptor");
            acc.finish(task_seed, &mut descriptor).expect("descriptor");
            descriptor_time += t.elapsed();
            let e = Evaluation {
                fitness: episode.total_reward() as f32,
                descriptor: descriptor.clone(),
                reached_goal: None,
                steps: episode.len() as u32,
            };
            batch.push(Elite {
                genome,
                fitness: e.fitness,
                descriptor: e.descriptor,
                reached_goal: e.reached_goal,
                generation: g,
            });
        }
        let t = Instant::now();
        let insertions = archive.insert_batch(batch).expect("insert");
        let insert = t.elapsed();
        let t = Instant::now();
        std::hint::black_box(archive.digest());
        let digest_time = t.elapsed();
        let metrics = archive.metrics(2.3431 * 200.0);
        let changed = changed_elites(&archive, &insertions);
        let record = generation_record(&archive, &metrics, g, 0, Vec::new(), 0);
        let t = Instant::now();
        rt.block_on(store.commit_generation("bench", &record, &changed))
            .expect("commit");
        let persist = t.elapsed();
        if measure {
            split.ask += ask;
            split.rollout += rollout_time;
            split.descriptor += descriptor_time;
            split.insert += insert;
            split.digest += digest_time;
            split.persist += persist;
        }
    }
    let n = MEASURED as f64;
    let rows = [
        ("ask (Iso+LineDD, 128 offspring)", split.ask),
        ("rollouts (128 x policy + PointMaze)", split.rollout),
        ("occupancy descriptors (128)", split.descriptor),
        ("archive insertion (128 into 1000 cells)", split.insert),
        ("archive digest", split.digest),
        ("persistence (one SQLite transaction)", split.persist),
    ];
    let total: f64 = rows.iter().map(|(_, d)| d.as_secs_f64()).sum::<f64>() / n;
    println!(
        "time split of one generation, mean of {MEASURED} generations after {WARM_GENERATIONS} warm-up, one core"
    );
    println!(
        "(average episode length {:.0} steps)",
        steps as f64 / ((WARM_GENERATIONS + MEASURED) as f64 * 128.0)
    );
    for (name, d) in rows {
        let ms = d.as_secs_f64() / n * 1e3;
        println!(
            "  {name:<42} {ms:>9.3} ms  {:>5.1}%",
            100.0 * ms / 1e3 / total
        );
    }
    println!("  {:<42} {:>9.3} ms", "sum", total * 1e3);

    // Whole generations through the engine: lease table, embedded workers, SQLite.
    for workers in [1usize, 2] {
        let mut c = config.clone();
        c.generations = 60;
        let prepared = setup::prepare_new(c.clone(), &mut |_, _| {}).expect("prepare");
        let store = rt
            .block_on(Store::open(
                &dir.path().join(format!("engine{workers}.sqlite")),
            ))
            .expect("store");
        rt.block_on(store.create_run(&NewRun {
            run_id: "engine".into(),
            config_toml: c.to_toml().expect("toml"),
            seed: 0,
            generations_total: c.generations,
            spec_hash: prepared.spec.hash.clone(),
            created_at_ms: unix_ms(),
            archive_centroids: prepared.archive_blob(),
            occupancy_centroids: prepared.occupancy_blob(),
        }))
        .expect("create");
        let engine = Engine::new(EngineOptions {
            lease: c.lease.lease_config(),
            heartbeat: Duration::from_millis(c.lease.heartbeat_ms),
            long_poll: Duration::from_millis(500),
        });
        let stop = CancellationToken::new();
        let elapsed = rt.block_on(async {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    tokio::spawn(run_worker(
                        LocalSource::new(engine.clone()),
                        WorkerOptions {
                            threads: 1,
                            tasks_per_thread: 8,
                            ..WorkerOptions::default()
                        },
                        stop.clone(),
                    ))
                })
                .collect();
            let driver = Driver::new(
                elites_common::ids::RunId("engine".into()),
                prepared,
                None,
                0,
            );
            let t = Instant::now();
            let never = CancellationToken::new();
            driver
                .run(&engine, &store, &never, &mut |_| {})
                .await
                .expect("run");
            let elapsed = t.elapsed();
            stop.cancel();
            for h in handles {
                let _ = h.await;
            }
            elapsed
        });
        println!(
            "whole generation through the engine, {workers} embedded worker(s): {:.2} ms per generation ({:.0} evaluations/s)",
            elapsed.as_secs_f64() * 1e3 / c.generations as f64,
            (c.generations as f64 * 128.0) / elapsed.as_secs_f64()
        );
    }
}
