//! Unit tests of the engine: leases, reports and their verdicts, policy failures,
//! caps, and the checks of results against the spec's bounds.

use super::*;
use elites_common::descriptor::DescriptorConfig;
use elites_common::env::EnvConfig;
use elites_common::evaluation::EvaluationSpec;
use elites_common::policy::PolicyConfig;

/// An engine with 10 s leases and worker timeouts, two failures allowed per task.
pub(crate) fn engine() -> Engine {
    Engine::new(EngineOptions {
        lease: LeaseConfig {
            lease_timeout_ms: 10_000,
            worker_timeout_ms: 10_000,
            max_failures: 2,
            ..LeaseConfig::default()
        },
        heartbeat: Duration::from_millis(100),
        long_poll: Duration::from_millis(200),
        wire: WireLimits::default(),
    })
}

fn spec() -> Arc<SpecBundle> {
    spec_with(false)
}

/// PointMaze (2-d observations and actions), final-position descriptor, one episode.
fn spec_with(transitions: bool) -> Arc<SpecBundle> {
    let spec = EvaluationSpec {
        env: EnvConfig::default(),
        policy: PolicyConfig::default(),
        descriptor: DescriptorConfig {
            kind: elites_common::descriptor::DescriptorKind::FinalXy,
            ..DescriptorConfig::default()
        },
        episodes: 1,
        transitions,
    };
    Arc::new(SpecBundle::new(spec, None).unwrap())
}

fn start(e: &Engine, n: usize) -> RunId {
    start_with(e, n, spec())
}

fn start_with(e: &Engine, n: usize, s: Arc<SpecBundle>) -> RunId {
    let run = RunId("r".into());
    e.serve_run(run.clone(), Arc::clone(&s));
    let genomes = (0..n).map(|i| Arc::from(vec![i as f32; 3])).collect();
    e.begin_generation(GenerationTasks {
        run_id: run.clone(),
        generation: 0,
        spec_hash: s.hash.clone(),
        descriptor_dim: 2,
        genomes,
        seeds: (0..n as u64).collect(),
    });
    run
}

fn ok(run: &RunId, t: &WorkTask, descriptor: Vec<f32>) -> WorkResult {
    WorkResult {
        run_id: run.clone(),
        task: t.task,
        attempt: t.attempt,
        // One PointMaze step whose reward is minus half the task index.
        outcome: Outcome::Evaluated(Evaluation {
            fitness: -0.5 * t.task.index as f32,
            descriptor,
            // PointMaze's φ′: a final position in [-1, 1]².
            projected: vec![0.0, -0.85],
            reached_goal: Some(false),
            steps: 1,
            transitions: Vec::new(),
        }),
    }
}

/// A result of `steps` steps with the PointMaze transition rows `data`, its fitness
/// the sum of their rewards (one episode).
fn with_transitions(run: &RunId, t: &WorkTask, steps: u32, data: Vec<f32>) -> WorkResult {
    let mut r = ok(run, t, vec![0.0, 0.0]);
    if let Outcome::Evaluated(e) = &mut r.outcome {
        e.steps = steps;
        e.fitness = data.chunks(8).map(|row| row[4]).sum();
        e.transitions = data;
    }
    r
}

/// Two valid PointMaze transition rows of one episode, the second terminal.
fn two_rows() -> Vec<f32> {
    let data = [
        [0.1, 0.2, 0.5, -0.5, -1.0, 0.15, 0.25, 0.0],
        [0.15, 0.25, 0.5, -0.5, -1.0, 0.2, 0.3, 1.0],
    ]
    .concat();
    elites_common::transition::TransitionLayout::new(2, 2)
        .validate(&data, 2)
        .unwrap();
    data
}

fn rejection(e: &Engine, w: WorkerId, r: WorkResult) -> String {
    match e.report(w, vec![r]) {
        Err(EngineError::InvalidResult { reason, .. }) => reason,
        other => panic!("expected an invalid result, got {other:?}"),
    }
}

#[tokio::test]
async fn transitions_are_required_and_checked_when_the_spec_asks_for_them() {
    let e = engine();
    let run = start_with(&e, 6, spec_with(true));
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 6).await.unwrap();
    let good = two_rows();
    let mut nan = good.clone();
    nan[8 + 5] = f32::NAN;
    let mut half = good.clone();
    half[7] = 0.5;
    let cases = [
        (Vec::new(), 2, "0 values, expected 2 rows of 8"),
        (good[..8].to_vec(), 2, "8 values, expected 2 rows of 8"),
        (good.clone(), 3, "16 values, expected 3 rows of 8"),
        (nan, 2, "row 1, column 5 (next_obs[0]) is not finite"),
        (half, 2, "row 0, column 7 (terminal) is 0.5"),
    ];
    for (i, (data, steps, needle)) in cases.into_iter().enumerate() {
        let reason = rejection(&e, w, with_transitions(&run, &tasks[i + 1], steps, data));
        assert!(reason.contains(needle), "case {i}: {reason}");
    }
    assert_eq!(
        e.report(w, vec![with_transitions(&run, &tasks[0], 2, good.clone())])
            .unwrap(),
        vec![Verdict::Accepted]
    );
    // Like any malformed result, each rejection failed its attempt: the task is
    // handed out again, and a valid result of the new attempt is accepted.
    let retried = e.poll(w, 6).await.unwrap();
    assert_eq!(retried.len(), 5);
    for t in &retried {
        assert_eq!(t.attempt, tasks[t.task.index as usize].attempt + 1);
    }
    let results = retried
        .iter()
        .map(|t| with_transitions(&run, t, 2, good.clone()))
        .collect();
    assert_eq!(e.report(w, results).unwrap(), vec![Verdict::Accepted; 5]);
    let GenerationState::Complete(results) = e.check_generation(&RunId("r".into())) else {
        panic!("generation should be complete");
    };
    assert!(
        results
            .iter()
            .all(|r| matches!(r, TaskOutput::Evaluated(e) if e.transitions == good))
    );
}

#[tokio::test]
async fn transitions_are_refused_when_the_spec_does_not_ask_for_them() {
    let e = engine();
    let run = start(&e, 2);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 2).await.unwrap();
    let reason = rejection(&e, w, with_transitions(&run, &tasks[0], 2, two_rows()));
    assert!(reason.contains("asks for none"), "{reason}");
    assert_eq!(
        e.report(w, vec![ok(&run, &tasks[1], vec![0.0, 0.0])])
            .unwrap(),
        vec![Verdict::Accepted]
    );
}

#[tokio::test]
async fn real_evaluations_with_transitions_are_accepted_unchanged() {
    use elites_common::evaluation::Evaluator;
    use elites_common::policy::init_genome;
    let e = engine();
    let bundle = spec_with(true);
    let run = start_with(&e, 2, Arc::clone(&bundle));
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 2).await.unwrap();
    let mut evaluator = Evaluator::new(&bundle.spec, None).unwrap();
    let layout = bundle.spec.transition_layout().unwrap();
    let evaluations: Vec<Evaluation> = tasks
        .iter()
        .map(|t| {
            let mut rng = elites_common::seed::rng(t.seed);
            let genome = init_genome(
                &bundle.spec.layout().unwrap(),
                &bundle.spec.policy,
                &mut rng,
            );
            evaluator.evaluate(&genome, t.seed).unwrap()
        })
        .collect();
    for ev in &evaluations {
        assert_eq!(layout.rows(&ev.transitions), ev.steps as usize);
    }
    let results = tasks
        .iter()
        .zip(&evaluations)
        .map(|(t, ev)| WorkResult {
            run_id: run.clone(),
            task: t.task,
            attempt: t.attempt,
            outcome: Outcome::Evaluated(ev.clone()),
        })
        .collect();
    assert_eq!(e.report(w, results).unwrap(), vec![Verdict::Accepted; 2]);
    let GenerationState::Complete(results) = e.check_generation(&RunId("r".into())) else {
        panic!("generation should be complete");
    };
    assert_eq!(
        results,
        evaluations
            .into_iter()
            .map(TaskOutput::Evaluated)
            .collect::<Vec<_>>()
    );
}

#[tokio::test]
async fn results_no_honest_evaluation_gives_are_rejected() {
    let e = engine();
    let spec = EvaluationSpec {
        descriptor: DescriptorConfig {
            kind: elites_common::descriptor::DescriptorKind::OccupancySinkhorn,
            occupancy_centroids: 8,
            ..DescriptorConfig::default()
        },
        transitions: true,
        ..EvaluationSpec::default()
    };
    let dim = spec.descriptor_dim().unwrap();
    let bundle = Arc::new(SpecBundle::new(spec, None).unwrap());
    let run = RunId("r".into());
    e.serve_run(run.clone(), Arc::clone(&bundle));
    e.begin_generation(GenerationTasks {
        run_id: run.clone(),
        generation: 0,
        spec_hash: bundle.hash.clone(),
        descriptor_dim: dim,
        genomes: (0..3).map(|_| Arc::from(vec![0.0f32; 3])).collect(),
        seeds: vec![0, 1, 2],
    });
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 3).await.unwrap();
    let result = |t: &WorkTask, occupancy: Vec<f32>, rows: Vec<f32>| {
        let mut r = with_transitions(&run, t, 2, rows);
        if let Outcome::Evaluated(ev) = &mut r.outcome {
            ev.descriptor = occupancy;
        }
        r
    };
    let mut one_bin = vec![0.0; dim];
    one_bin[3] = 1.0;
    // An all-zero histogram would stop the Sinkhorn insertion ("no mass").
    let zero = result(&tasks[0], vec![0.0; dim], two_rows());
    let reason = rejection(&e, w, zero);
    assert!(reason.contains("occupancy"), "{reason}");
    // A reward of 3e38 would blow up the critics.
    let mut huge = two_rows();
    huge[4] = 3e38;
    let reason = rejection(&e, w, result(&tasks[1], one_bin.clone(), huge));
    assert!(reason.contains("3"), "{reason}");
    let good = result(&tasks[2], one_bin, two_rows());
    assert_eq!(e.report(w, vec![good]).unwrap(), vec![Verdict::Accepted]);
}

#[tokio::test]
async fn unknown_worker_must_register() {
    let e = engine();
    assert!(matches!(
        e.poll(WorkerId(99), 1).await,
        Err(EngineError::UnknownWorker(WorkerId(99)))
    ));
}

#[tokio::test]
async fn results_come_back_in_task_order() {
    let e = engine();
    let run = start(&e, 3);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 3).await.unwrap();
    assert_eq!(tasks.len(), 3);
    assert_eq!(&*tasks[1].genome, &[1.0; 3]);
    let reversed: Vec<WorkResult> = tasks
        .iter()
        .rev()
        .map(|t| ok(&run, t, vec![0.0, 0.0]))
        .collect();
    assert_eq!(e.report(w, reversed).unwrap(), vec![Verdict::Accepted; 3]);
    let GenerationState::Complete(results) = e.check_generation(&RunId("r".into())) else {
        panic!("generation should be complete");
    };
    let fitness = |r: &TaskOutput| match r {
        TaskOutput::Evaluated(e) => e.fitness,
        TaskOutput::PolicyFailed(_) => f32::NAN,
    };
    assert_eq!(
        results.iter().map(fitness).collect::<Vec<_>>(),
        vec![0.0, -0.5, -1.0]
    );
}

#[tokio::test]
async fn a_malformed_result_does_not_discard_the_valid_ones_of_its_report() {
    let e = engine();
    let run = start(&e, 2);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 2).await.unwrap();
    let good = ok(&run, &tasks[0], vec![0.0, 0.0]);
    let bad = ok(&run, &tasks[1], vec![0.0; 3]);
    let verdicts = e.report(w, vec![bad, good.clone()]).unwrap();
    assert!(
        matches!(&verdicts[0], Verdict::Rejected(why) if why.contains("descriptor has 3 values")),
        "{verdicts:?}"
    );
    assert_eq!(verdicts[1], Verdict::Accepted);
    // The good result was applied; sending it again is a duplicate.
    assert_eq!(e.report(w, vec![good]).unwrap(), vec![Verdict::Stale]);
    // The rejection failed the bad task's attempt: it is handed out again.
    let again = e.poll(w, 2).await.unwrap();
    assert_eq!(again.len(), 1);
    assert_eq!(again[0].task, tasks[1].task);
    assert_eq!(again[0].attempt, tasks[1].attempt + 1);
    // A report whose every result is rejected fails as a whole.
    let mut nan = ok(&run, &again[0], vec![0.0, 0.0]);
    if let Outcome::Evaluated(ev) = &mut nan.outcome {
        ev.fitness = f32::NAN;
    }
    assert!(matches!(
        e.report(w, vec![nan]),
        Err(EngineError::InvalidResult { .. })
    ));
    let mut foreign = ok(&run, &again[0], vec![0.0, 0.0]);
    foreign.run_id = RunId("other".into());
    assert!(matches!(
        e.report(w, vec![foreign]),
        Err(EngineError::UnknownRun(_))
    ));
}

#[tokio::test]
async fn policy_failures_are_results_and_complete_the_generation() {
    let e = engine();
    let run = start(&e, 2);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 2).await.unwrap();
    let failed = WorkResult {
        run_id: run.clone(),
        task: tasks[1].task,
        attempt: tasks[1].attempt,
        outcome: Outcome::PolicyFailed("fitness inf is not finite".into()),
    };
    let verdicts = e
        .report(w, vec![failed, ok(&run, &tasks[0], vec![0.5, 0.5])])
        .unwrap();
    assert_eq!(verdicts, vec![Verdict::Accepted; 2]);
    let GenerationState::Complete(results) = e.check_generation(&RunId("r".into())) else {
        panic!("generation should be complete");
    };
    assert!(matches!(&results[0], TaskOutput::Evaluated(_)));
    assert_eq!(
        results[1],
        TaskOutput::PolicyFailed("fitness inf is not finite".into())
    );
}

#[tokio::test]
async fn rejections_past_the_retry_limit_fail_the_generation_instead_of_hanging() {
    let e = engine();
    let run = start(&e, 1);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    for _ in 0..2 {
        assert!(matches!(
            e.check_generation(&RunId("r".into())),
            GenerationState::Waiting
        ));
        let t = e.poll(w, 1).await.unwrap().remove(0);
        let mut r = ok(&run, &t, vec![0.0, 0.0]);
        if let Outcome::Evaluated(ev) = &mut r.outcome {
            ev.fitness = f32::INFINITY;
        }
        assert!(e.report(w, vec![r]).is_err());
    }
    match e.check_generation(&RunId("r".into())) {
        GenerationState::Failed(why) => {
            assert!(why.contains("failed 2 times"), "{why}");
            assert!(why.contains("fitness inf is not finite"), "{why}");
        }
        other => panic!("expected a failed generation, got {other:?}"),
    }
}

#[tokio::test]
async fn polls_are_capped_per_worker_and_by_the_reply_size() {
    let e = Engine::new(EngineOptions {
        lease: LeaseConfig {
            max_leases_per_worker: 5,
            ..LeaseConfig::default()
        },
        heartbeat: Duration::from_millis(100),
        long_poll: Duration::from_millis(10),
        wire: WireLimits {
            max_tasks_per_reply: 3,
            ..WireLimits::default()
        },
    });
    start(&e, 20);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    assert_eq!(e.poll(w, u32::MAX).await.unwrap().len(), 3);
    assert_eq!(e.poll(w, u32::MAX).await.unwrap().len(), 2);
    assert!(e.poll(w, u32::MAX).await.unwrap().is_empty());
    let other = e.register(LOCAL_PEER, "test").unwrap();
    assert_eq!(e.poll(other, 2).await.unwrap().len(), 2);
    assert_eq!(e.connected_workers(), 2);
    // A registration that never polls is not a connected worker.
    e.register(LOCAL_PEER, "test").unwrap();
    assert_eq!(e.connected_workers(), 2);
}

#[tokio::test]
async fn leases_belong_to_their_worker() {
    let e = engine();
    let run = start(&e, 1);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let t = e.poll(w, 1).await.unwrap().remove(0);
    // A worker of another coordinator process is refused and must register again.
    assert!(matches!(
        e.report(WorkerId(7), vec![ok(&run, &t, vec![0.0, 0.0])]),
        Err(EngineError::UnknownWorker(WorkerId(7)))
    ));
    // Another registered worker cannot complete a lease it does not hold.
    let other = e.register(LOCAL_PEER, "test").unwrap();
    assert_eq!(
        e.report(other, vec![ok(&run, &t, vec![0.0, 0.0])]).unwrap(),
        vec![Verdict::Stale]
    );
    assert_eq!(
        e.report(w, vec![ok(&run, &t, vec![0.0, 0.0])]).unwrap(),
        vec![Verdict::Accepted]
    );
}

#[tokio::test]
async fn long_poll_wakes_when_tasks_appear() {
    let e = engine();
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let waiter = {
        let e = e.clone();
        tokio::spawn(async move { e.poll(w, 4).await })
    };
    tokio::time::sleep(Duration::from_millis(20)).await;
    start(&e, 2);
    let got = waiter.await.unwrap().unwrap();
    assert_eq!(got.len(), 2);
}

#[tokio::test]
async fn repeated_failures_fail_the_generation() {
    let e = engine();
    let run = start(&e, 1);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    for _ in 0..2 {
        let t = e.poll(w, 1).await.unwrap().remove(0);
        let r = WorkResult {
            run_id: run.clone(),
            task: t.task,
            attempt: t.attempt,
            outcome: Outcome::Failed("boom".into()),
        };
        e.report(w, vec![r]).unwrap();
    }
    assert!(
        matches!(e.check_generation(&RunId("r".into())), GenerationState::Failed(m) if m.contains("boom"))
    );
}

/// Starts generation `generation` of `n` tasks of a second served run `id`.
fn start_run(e: &Engine, id: &str, generation: u64, n: usize) -> RunId {
    let run = RunId(id.into());
    let s = spec();
    e.serve_run(run.clone(), Arc::clone(&s));
    e.begin_generation(GenerationTasks {
        run_id: run.clone(),
        generation,
        spec_hash: s.hash.clone(),
        descriptor_dim: 2,
        genomes: (0..n).map(|i| Arc::from(vec![i as f32; 3])).collect(),
        seeds: (0..n as u64).collect(),
    });
    run
}

#[tokio::test]
async fn several_runs_share_the_workers_and_keep_their_results_apart() {
    let e = engine();
    let a = start_run(&e, "ra", 4, 2);
    let b = start_run(&e, "rb", 0, 3);
    let w = e.register(LOCAL_PEER, "test").unwrap();
    let tasks = e.poll(w, 10).await.unwrap();
    // The run whose generation began first is served first.
    let order: Vec<_> = tasks
        .iter()
        .map(|t| (t.run_id.0.clone(), t.task.generation, t.task.index))
        .collect();
    assert_eq!(
        order,
        vec![
            ("ra".into(), 4, 0),
            ("ra".into(), 4, 1),
            ("rb".into(), 0, 0),
            ("rb".into(), 0, 1),
            ("rb".into(), 0, 2)
        ]
    );
    // Results of run b, reported first, complete b only; the descriptor tells them apart.
    let results: Vec<_> = tasks[2..]
        .iter()
        .map(|t| ok(&b, t, vec![0.5, t.task.index as f32 / 10.0]))
        .collect();
    assert_eq!(e.report(w, results).unwrap(), vec![Verdict::Accepted; 3]);
    assert!(matches!(e.check_generation(&a), GenerationState::Waiting));
    let GenerationState::Complete(done) = e.check_generation(&b) else {
        panic!("run b should be complete");
    };
    assert_eq!(done.len(), 3);
    for (i, r) in done.iter().enumerate() {
        assert!(matches!(r, TaskOutput::Evaluated(ev) if ev.descriptor == [0.5, i as f32 / 10.0]));
    }
    // A run that is retired reports its late results as stale, not as unknown.
    e.end_generation(&b);
    e.retire_run(&b);
    assert_eq!(e.served_runs(), vec![a.clone()]);
    let late = ok(&b, &tasks[2], vec![0.0, 0.0]);
    assert_eq!(e.report(w, vec![late]).unwrap(), vec![Verdict::Stale]);
    assert!(matches!(
        e.check_generation(&b),
        GenerationState::Failed(m) if m.contains("not served")
    ));
    // A failure of run a's task past its limit fails run a only.
    let c = start_run(&e, "rc", 0, 1);
    let fail = |t: &WorkTask| WorkResult {
        run_id: t.run_id.clone(),
        task: t.task,
        attempt: t.attempt,
        outcome: Outcome::Failed("boom".into()),
    };
    e.report(w, vec![fail(&tasks[0])]).unwrap();
    let again = e.poll(w, 1).await.unwrap();
    assert_eq!(
        (again[0].run_id.clone(), again[0].task),
        (a.clone(), tasks[0].task)
    );
    e.report(w, vec![fail(&again[0])]).unwrap();
    assert!(matches!(e.check_generation(&a), GenerationState::Failed(m) if m.contains("boom")));
    assert!(matches!(e.check_generation(&c), GenerationState::Waiting));
}
