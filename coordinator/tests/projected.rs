//! Projected metrics of a whole run (thesis Definition 27, Section 6.3.2): a `random`
//! descriptor fills the archive whatever the policies do, its projection onto the final
//! positions does not; and a run stopped and resumed from its database continues with the
//! same projected metrics, bit for bit, as one that ran straight through.

use elites_common::evaluation::Evaluation;
use elites_common::ids::{RunId, TaskId};
use elites_common::task::{Outcome, TaskEvaluator, WorkTask};
use elites_coordinator::config::RunConfig;
use elites_coordinator::engine::TaskOutput;
use elites_coordinator::generation::GenerationStep;
use elites_coordinator::setup;
use elites_coordinator::storage::{GenerationRecord, NewRun, Store};
use serde_json::Value;
use std::process::Command;
use std::time::Instant;

const GENERATIONS: u64 = 6;

/// A small PointMaze run whose archive uses the `random` descriptor.
fn config() -> RunConfig {
    let text = format!(
        r#"
seed = 9
generations = {GENERATIONS}
[env]
name = "point_maze"
episode_length = 60
[policy]
hidden = [8, 8]
[descriptor]
kind = "random"
[archive]
cells = 24
cvt_samples = 500
[cvt]
max_iter = 30
[emitter]
batch_size = 16
initial_batch = 16
[metrics]
projected_cells = 100
projected_cvt_samples = 2000
"#
    );
    RunConfig::parse(&text, "projected test", &[]).unwrap()
}

/// Evaluates and tells generations `from..to` of `step`, committing each to `store`.
async fn advance(step: &mut GenerationStep, store: &Store, run: &str, from: u64, to: u64) {
    let mut evaluator = TaskEvaluator::new();
    let run_id = RunId(run.into());
    for g in from..to {
        let asked = step.ask(g, None).unwrap();
        let tasks = step.tasks(&run_id, g, &asked);
        let spec = step.prepared().spec.clone();
        let results: Vec<TaskOutput> = (0..tasks.genomes.len())
            .map(|i| {
                let task = WorkTask {
                    run_id: run_id.clone(),
                    task: TaskId {
                        generation: g,
                        index: i as u32,
                    },
                    attempt: 0,
                    spec_hash: spec.hash.clone(),
                    genome: tasks.genomes[i].clone(),
                    seed: tasks.seeds[i],
                };
                match evaluator.evaluate(&task, &spec).outcome {
                    Outcome::Evaluated(e) => TaskOutput::Evaluated(e),
                    Outcome::PolicyFailed(why) => TaskOutput::PolicyFailed(why),
                    Outcome::Failed(why) => panic!("task failed: {why}"),
                }
            })
            .collect();
        let told = step.tell(g, asked, results, false, Instant::now()).unwrap();
        store
            .commit_generation(run, &told.record, &told.changed, None)
            .await
            .unwrap();
    }
}

/// Creates run `run` of `config` in `store` and gives its step.
async fn create(store: &Store, run: &str, config: &RunConfig) -> GenerationStep {
    let prepared = setup::prepare_new(config.clone(), &mut |_, _| {}).unwrap();
    assert!(prepared.accumulated.is_some());
    store
        .create_run(&NewRun {
            run_id: run.into(),
            config_toml: config.to_toml().unwrap(),
            seed: config.seed,
            generations_total: config.generations,
            spec_hash: prepared.spec.hash.clone(),
            created_at_ms: 0,
            archive_centroids: prepared.archive_blob(),
            occupancy_centroids: prepared.occupancy_blob(),
            projected_centroids: prepared.projected_blob(),
            population: None,
        })
        .await
        .unwrap();
    GenerationStep::new(prepared, 0, 0).unwrap()
}

/// The step of stored run `run`, as `elites resume` rebuilds it.
async fn resume(store: &Store, run: &str) -> GenerationStep {
    let stored = store.load_run(run).await.unwrap();
    let evaluations = stored.summary.latest.as_ref().unwrap().evaluations;
    let config = RunConfig::parse_stored(&stored.config_toml, "stored", &[]).unwrap();
    let prepared = setup::prepare_resume(config, stored).unwrap();
    GenerationStep::new(prepared, evaluations, 0).unwrap()
}

/// What must agree bit for bit between two runs: digest and the four projected figures.
fn fingerprint(g: &GenerationRecord) -> (String, [u64; 4]) {
    let p = g.projected.as_ref().expect("projected metrics");
    (
        g.archive_digest.clone(),
        [
            p.coverage.to_bits(),
            p.qd_score.to_bits(),
            p.accumulated_coverage.to_bits(),
            p.accumulated_qd_score.to_bits(),
        ],
    )
}

#[test]
fn random_descriptor_run_has_low_projected_coverage_and_resumes_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("runs.sqlite");
    let config = config();
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let (straight, resumed) = runtime.block_on(async {
        let store = Store::open(&db).await.unwrap();
        let mut step = create(&store, "straight", &config).await;
        advance(&mut step, &store, "straight", 0, GENERATIONS).await;

        let mut step = create(&store, "resumed", &config).await;
        advance(&mut step, &store, "resumed", 0, 3).await;
        let before = step.projected_metrics().unwrap();
        drop(step);
        let mut step = resume(&store, "resumed").await;
        // The resumed state gives the committed figures exactly.
        let after = step.projected_metrics().unwrap();
        assert_eq!(format!("{before:?}"), format!("{after:?}"));
        assert_eq!(
            after.accumulated.qd_score.to_bits(),
            before.accumulated.qd_score.to_bits()
        );
        advance(&mut step, &store, "resumed", 3, GENERATIONS).await;
        let straight = store.generations("straight").await.unwrap();
        let resumed = store.generations("resumed").await.unwrap();
        store.close().await;
        (straight, resumed)
    });
    assert_eq!(straight.len(), GENERATIONS as usize);
    let a: Vec<_> = straight.iter().map(fingerprint).collect();
    let b: Vec<_> = resumed.iter().map(fingerprint).collect();
    assert_eq!(a, b);

    // The accumulated figures only rise and dominate the current ones.
    for pair in straight.windows(2) {
        let (p, q) = (
            pair[0].projected.as_ref().unwrap(),
            pair[1].projected.as_ref().unwrap(),
        );
        assert!(q.accumulated_coverage >= p.accumulated_coverage);
        assert!(q.accumulated_qd_score >= p.accumulated_qd_score);
    }
    for g in &straight {
        let p = g.projected.as_ref().unwrap();
        assert!(p.accumulated_coverage >= p.coverage, "{p:?}");
        assert!(p.accumulated_qd_score >= p.qd_score, "{p:?}");
    }

    // The random descriptor fills its archive; the final positions cover little of the maze.
    let last = straight.last().unwrap();
    let p = last.projected.as_ref().unwrap();
    let coverage = last.coverage.unwrap();
    eprintln!(
        "coverage {coverage:.1}%, projected {:.1}% (accumulated {:.1}%)",
        p.coverage, p.accumulated_coverage
    );
    assert!(coverage >= 75.0, "coverage {coverage}");
    assert!(p.coverage > 0.0);
    assert!(
        p.coverage <= coverage / 2.0,
        "projected coverage {} against coverage {coverage}",
        p.coverage,
    );

    // `elites status --json` shows the committed figures under their names; the text
    // status has them on its `projected` line.
    let out = Command::new(env!("CARGO_BIN_EXE_elites"))
        .args([
            "status",
            "--db",
            db.to_str().unwrap(),
            "--run",
            "resumed",
            "--json",
        ])
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value = serde_json::from_slice(&out.stdout).unwrap();
    let last = resumed.last().unwrap().projected.as_ref().unwrap();
    for (key, value) in [
        ("projected_coverage", last.coverage),
        ("projected_qd_score", last.qd_score),
        ("accumulated_projected_coverage", last.accumulated_coverage),
        ("accumulated_projected_qd_score", last.accumulated_qd_score),
    ] {
        assert_eq!(json[key].as_f64(), Some(value), "{key}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_elites"))
        .args(["status", "--db", db.to_str().unwrap(), "--run", "resumed"])
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("\nprojected    "), "{text}");
    assert!(!text.contains("projected    n/a"), "{text}");
}

/// CartPole has no reference space: its evaluations carry no φ′ and its status shows the
/// projected figures as null.
#[test]
fn cart_pole_has_no_projected_metrics() {
    let text = "seed = 1\ngenerations = 1\n[env]\nname = \"cart_pole\"\nepisode_length = 20\n\
        [descriptor]\nkind = \"random\"\n[archive]\ncells = 8\ncvt_samples = 100\n\
        [emitter]\nbatch_size = 4\ninitial_batch = 4\n";
    let config = RunConfig::parse(text, "t", &[]).unwrap();
    let prepared = setup::prepare_new(config, &mut |_, _| {}).unwrap();
    assert!(prepared.accumulated.is_none());
    assert_eq!(prepared.projected_blob(), None);
    let mut step = GenerationStep::new(prepared, 0, 0).unwrap();
    assert_eq!(step.projected_metrics(), None);
    let asked = step.ask(0, None).unwrap();
    let tasks = step.tasks(&RunId("c".into()), 0, &asked);
    let spec = step.prepared().spec.clone();
    let mut evaluator = TaskEvaluator::new();
    let results = (0..tasks.genomes.len())
        .map(|i| {
            let task = WorkTask {
                run_id: RunId("c".into()),
                task: TaskId {
                    generation: 0,
                    index: i as u32,
                },
                attempt: 0,
                spec_hash: spec.hash.clone(),
                genome: tasks.genomes[i].clone(),
                seed: tasks.seeds[i],
            };
            match evaluator.evaluate(&task, &spec).outcome {
                Outcome::Evaluated(e @ Evaluation { .. }) => {
                    assert!(e.projected.is_empty());
                    TaskOutput::Evaluated(e)
                }
                other => panic!("{other:?}"),
            }
        })
        .collect();
    let told = step.tell(0, asked, results, false, Instant::now()).unwrap();
    assert_eq!(told.record.projected, None);
    assert!(told.changed.iter().all(|e| e.projected.is_none()));
}
