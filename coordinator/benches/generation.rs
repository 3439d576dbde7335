//! Time split of one generation at the PointMaze thesis setup (Table A.2: 128 offspring,
//! 1000 cells, 500 occupancy centroids, [16, 16] policy and critics, 200 steps), phase by
//! phase on one core, through the driver's own ask/tell step
//! ([`elites_coordinator::generation::GenerationStep`]), for CVT-MAP-Elites and for PGA-MAP-Elites (300 critic steps, 63
//! policy-gradient offspring of 100 steps, the greedy actor, 64 Iso+LineDD offspring),
//! then the wall time of whole generations through the engine with embedded workers,
//! the learner thread and SQLite persistence.
//!
//! Run: `cargo bench -p elites-coordinator --bench generation`
//!
//! The tessellations use as many k-means samples as centroids here (their quality does
//! not change the cost of a generation, only their sizes do).

use elites_common::descriptor::DescriptorAccumulator;
use elites_common::env;
use elites_common::evaluation::Evaluation;
use elites_common::ids::RunId;
use elites_common::policy::Policy;
use elites_common::rollout::{Episode, rollout};
use elites_common::seed;
use elites_common::transition::TransitionLayout;
use elites_coordinator::config::RunConfig;
use elites_coordinator::driver::{Driver, unix_ms};
use elites_coordinator::embedded::EmbeddedWorkers;
use elites_coordinator::engine::{Engine, EngineOptions, TaskOutput};
use elites_coordinator::generation::GenerationStep;
use elites_coordinator::learner::{Emitted, Learner, LearnerCore};
use elites_coordinator::setup;
use elites_coordinator::storage::{NewRun, Store};
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;

fn config(pga: bool, learner_threads: usize) -> RunConfig {
    let mut text = String::from(
        "[archive]\ncells = 1000\ncvt_samples = 1000\n[descriptor]\noccupancy_cvt_samples = 500\n\
         [metrics]\nprojected_cvt_samples = 1000\n",
    );
    if pga {
        text.push_str(&format!(
            "[pga]\nenabled = true\ncritic_hidden = [16, 16]\nthreads = {learner_threads}\n"
        ));
    }
    RunConfig::parse(&text, "bench", &[]).expect("bench config")
}

#[derive(Default)]
struct Split {
    critic: Duration,
    pg: Duration,
    ask: Duration,
    rollout: Duration,
    descriptor: Duration,
    transitions: Duration,
    tell: Duration,
    replay: Duration,
    persist: Duration,
}

fn main() {
    split(false, 30, 30);
    split(true, 20, 10);
    for workers in [1usize, 2] {
        whole(false, workers, 60);
    }
    for workers in [1usize, 2] {
        whole(true, workers, 20);
    }
}

/// Times each phase of `measured` generations after `warm` generations, on one core.
fn split(pga: bool, warm: u64, measured: u64) {
    let config = config(pga, 1);
    let prepared = setup::prepare_new(config.clone(), &mut |_, _| {}).expect("prepare");
    let spec = prepared.spec.spec.clone();
    let occupancy = prepared.spec.occupancy.clone();
    let run_id = RunId("bench".into());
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
    let mut reference = elites_common::projected::reference_config(environment.as_ref())
        .map(|c| DescriptorAccumulator::new(&c, environment.as_ref(), None).expect("reference"));
    let mut projected = Vec::new();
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
    rt.block_on(store.create_run(&NewRun {
        run_id: "bench".into(),
        config_toml: config.to_toml().expect("toml"),
        seed: 0,
        generations_total: warm + measured,
        spec_hash: prepared.spec.hash.clone(),
        created_at_ms: unix_ms(),
        archive_centroids: prepared.archive_blob(),
        occupancy_centroids: prepared.occupancy_blob(),
        projected_centroids: prepared.projected_blob(),
        population: None,
    }))
    .expect("create run");

    let mut learner = pga.then(|| LearnerCore::new(&config).expect("learner"));
    let transition_layout = TransitionLayout::new(environment.obs_dim(), environment.action_dim());
    let mut step = GenerationStep::new(prepared, 0, 0).expect("step");
    let mut split = Split::default();
    let mut steps = 0u64;
    for g in 0..warm + measured {
        let measure = g >= warm;
        let (mut critic, mut pg) = (Duration::ZERO, Duration::ZERO);
        let mut learned = None;
        if let Some(core) = learner.as_mut().filter(|_| g > 0) {
            let t = Instant::now();
            let stats = core.train(g);
            critic = t.elapsed();
            let t = Instant::now();
            let offspring = core.improve(g, &step.pg_parents(g)).expect("improve");
            learned = Some(Emitted {
                offspring,
                greedy: core.td3().greedy().into(),
                stats,
            });
            pg = t.elapsed();
        }
        let t = Instant::now();
        let asked = step.ask(g, learned).expect("ask");
        let ask = t.elapsed();
        let started = Instant::now();
        let tasks = step.tasks(&run_id, g, &asked);
        let mut transitions_time = Duration::ZERO;
        let mut results = Vec::with_capacity(tasks.genomes.len());
        let (mut rollout_time, mut descriptor_time) = (Duration::ZERO, Duration::ZERO);
        for (genome, &task_seed) in tasks.genomes.iter().zip(&tasks.seeds) {
            let t = Instant::now();
            rollout(
                environment.as_mut(),
                &mut policy,
                genome,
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
            projected.clear();
            if let Some(r) = reference.as_mut() {
                r.reset();
                r.add_episode(&episode).expect("reference");
                r.finish(task_seed, &mut projected).expect("reference");
            }
            descriptor_time += t.elapsed();
            let mut rows = Vec::new();
            if pga {
                let t = Instant::now();
                transition_layout.pack_episode(&episode, &mut rows);
                transitions_time += t.elapsed();
            }
            results.push(TaskOutput::Evaluated(Evaluation {
                fitness: episode.total_reward() as f32,
                descriptor: descriptor.clone(),
                projected: projected.clone(),
                reached_goal: None,
                steps: episode.len() as u32,
                transitions: rows,
            }));
        }
        let t = Instant::now();
        let mut told = step.tell(g, asked, results, pga, started).expect("tell");
        let tell = t.elapsed();
        let t = Instant::now();
        let commit = match (learner.as_mut(), told.transitions.take()) {
            (Some(core), Some(rows)) => Some(core.tell(g, rows).expect("tell").commit),
            _ => None,
        };
        let replay = t.elapsed();
        let t = Instant::now();
        rt.block_on(store.commit_generation("bench", &told.record, &told.changed, commit.as_ref()))
            .expect("commit");
        let persist = t.elapsed();
        if measure {
            split.critic += critic;
            split.pg += pg;
            split.ask += ask;
            split.rollout += rollout_time;
            split.descriptor += descriptor_time;
            split.transitions += transitions_time;
            split.tell += tell;
            split.replay += replay;
            split.persist += persist;
        }
    }
    let n = measured as f64;
    let mut rows = vec![];
    if pga {
        rows.push((
            "critic training (300 critic + 150 greedy steps)",
            split.critic,
        ));
        rows.push(("PG offspring (63 x 100 steps) + greedy actor", split.pg));
    }
    rows.push(("ask (Iso+LineDD)", split.ask));
    rows.push(("rollouts (128 x policy + PointMaze)", split.rollout));
    rows.push(("occupancy descriptors (128)", split.descriptor));
    if pga {
        rows.push(("transition packing (worker side)", split.transitions));
    }
    rows.push(("tell (128 into 1000 cells, metrics, digest)", split.tell));
    if pga {
        rows.push(("replay append + learner checkpoint", split.replay));
    }
    rows.push(("persistence (one SQLite transaction)", split.persist));
    let total: f64 = rows.iter().map(|(_, d)| d.as_secs_f64()).sum::<f64>() / n;
    println!(
        "{}: time split of one generation, mean of {measured} generations after {warm} warm-up, one core",
        if pga {
            "PGA-MAP-Elites"
        } else {
            "CVT-MAP-Elites"
        }
    );
    println!(
        "(average episode length {:.0} steps)",
        steps as f64 / ((warm + measured) as f64 * 128.0)
    );
    for (name, d) in rows {
        let ms = d.as_secs_f64() / n * 1e3;
        println!(
            "  {name:<48} {ms:>9.3} ms  {:>5.1}%",
            100.0 * ms / 1e3 / total
        );
    }
    println!("  {:<48} {:>9.3} ms", "sum", total * 1e3);
}

/// Whole generations through the engine: lease table, embedded workers, the learner
/// thread (two learner threads) and SQLite.
fn whole(pga: bool, workers: usize, generations: u64) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let dir = tempfile::tempdir().expect("tempdir");
    {
        let mut c = config(pga, 2);
        c.generations = generations;
        let learner =
            pga.then(|| Learner::start(LearnerCore::new(&c).expect("learner")).expect("start"));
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
            projected_centroids: prepared.projected_blob(),
            population: None,
        }))
        .expect("create");
        let engine = Engine::new(EngineOptions {
            lease: c.lease.lease_config(),
            heartbeat: Duration::from_millis(c.lease.heartbeat_ms),
            long_poll: Duration::from_millis(500),
            wire: elites_coordinator::wire_limits::WireLimits::default(),
        });
        let elapsed = rt.block_on(async {
            let embedded = EmbeddedWorkers::start(&engine, workers).expect("workers");
            let driver = Driver::new(
                elites_common::ids::RunId("engine".into()),
                prepared,
                None,
                0,
                learner,
                None,
            )
            .expect("driver");
            let t = Instant::now();
            let never = CancellationToken::new();
            driver
                .run(&engine, &store, &never, &mut |_| {})
                .await
                .expect("run");
            let elapsed = t.elapsed();
            embedded.stop().await;
            elapsed
        });
        println!(
            "{}: whole generation through the engine, {workers} embedded worker(s): {:.2} ms per generation ({:.0} evaluations/s)",
            if pga {
                "PGA-MAP-Elites"
            } else {
                "CVT-MAP-Elites"
            },
            elapsed.as_secs_f64() * 1e3 / c.generations as f64,
            (c.generations as f64 * 128.0) / elapsed.as_secs_f64()
        );
    }
}
