//! Cost of [`EvaluationBounds::check`] on large results: 18,000 transition rows of 68
//! values (`ant_trap`'s width, one episode of 18,000 steps), and a 500-bin occupancy
//! histogram of a PointMaze evaluation.
//!
//! Run with `cargo bench -p elites-common --bench evaluation_bounds`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use elites_common::cvt::Centroids;
use elites_common::descriptor::{DescriptorConfig, DescriptorKind};
use elites_common::env::EnvConfig;
use elites_common::evaluation::{Evaluation, EvaluationSpec, Evaluator};
use elites_common::evaluation_bounds::EvaluationBounds;
use elites_common::policy::init_genome;
use elites_common::seed;
use rand::Rng;

const ROWS: usize = 18_000;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("evaluation_bounds");
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));

    let spec = EvaluationSpec {
        env: EnvConfig {
            name: "ant_trap".into(),
            episode_length: Some(ROWS as u32),
            ..Default::default()
        },
        descriptor: DescriptorConfig {
            kind: DescriptorKind::FeetContact,
            ..Default::default()
        },
        transitions: true,
        ..Default::default()
    };
    let bounds = EvaluationBounds::new(&spec).unwrap();
    let width = spec.transition_layout().unwrap().width();
    // One non-terminal episode whose observations all agree: a result that passes.
    let e = Evaluation {
        fitness: 0.0,
        descriptor: vec![0.5; 4],
        projected: Vec::new(),
        reached_goal: None,
        steps: ROWS as u32,
        transitions: vec![0.0; ROWS * width],
    };
    bounds.check(&e).unwrap();
    group.throughput(Throughput::Elements((ROWS * width) as u64));
    group.bench_function("transitions_18000x68", |b| {
        b.iter(|| bounds.check(black_box(&e)))
    });

    let spec = EvaluationSpec::default();
    let mut rng = seed::rng(17);
    let centroids = Centroids::new(
        4,
        (0..500 * 4)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    )
    .unwrap();
    let mut evaluator = Evaluator::new(&spec, Some(centroids)).unwrap();
    let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(3));
    let e = evaluator.evaluate(&genome, 5).unwrap();
    let bounds = EvaluationBounds::new(&spec).unwrap();
    bounds.check(&e).unwrap();
    group.throughput(Throughput::Elements(500));
    group.bench_function("occupancy_500", |b| b.iter(|| bounds.check(black_box(&e))));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
