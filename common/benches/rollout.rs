//! Throughput of the evaluation hot path: PointMaze steps, 200-step rollouts with the
//! default [16, 16] policy, the occupancy descriptor (500 centroids) and full evaluations.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use elites_common::cvt::{Centroids, Metric};
use elites_common::descriptor::{DescriptorAccumulator, DescriptorConfig, Occupancy};
use elites_common::env::{self, EnvConfig, Environment, PointMaze};
use elites_common::evaluation::{EvaluationSpec, Evaluator};
use elites_common::policy::{MlpLayout, Policy, PolicyConfig, init_genome};
use elites_common::rollout::{Episode, rollout};
use elites_common::seed;
use rand::Rng;

fn centroids(k: usize, dim: usize) -> Centroids {
    let mut rng = seed::rng(17);
    Centroids::new(
        dim,
        (0..k * dim)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect(),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("rollout");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));

    // Raw environment steps.
    let mut maze = PointMaze::new(200);
    let mut obs = [0.0f32; 2];
    maze.reset(1, &mut obs);
    let actions: Vec<[f32; 2]> = {
        let mut rng = seed::rng(2);
        (0..1024)
            .map(|_| {
                [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ]
            })
            .collect()
    };
    group.throughput(Throughput::Elements(actions.len() as u64));
    group.bench_function("point_maze_step", |b| {
        b.iter(|| {
            for a in &actions {
                black_box(maze.step(black_box(a), &mut obs));
            }
        })
    });

    // Full 200-step rollouts with the default policy.
    let mut env = env::make(&EnvConfig::default()).unwrap();
    let layout = MlpLayout::new(2, &[16, 16], 2).unwrap();
    let genome = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(3));
    let mut policy = Policy::new(layout, env.action_low(), env.action_high()).unwrap();
    let mut episode = Episode::default();
    let mut s = 0u64;
    group.throughput(Throughput::Elements(1));
    group.bench_function("rollout_200_steps_mlp16x16", |b| {
        b.iter(|| {
            s += 1;
            rollout(env.as_mut(), &mut policy, &genome, s, &mut episode).unwrap();
            black_box(episode.len())
        })
    });

    // Occupancy: nearest of 500 centroids in [-1, 1]^4, per state-action pair.
    let occ_centroids = centroids(500, 4);
    let occupancy = Occupancy::new(&occ_centroids);
    let points: Vec<[f32; 4]> = {
        let mut rng = seed::rng(4);
        (0..200)
            .map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)))
            .collect()
    };
    group.throughput(Throughput::Elements(points.len() as u64));
    group.bench_function("occupancy_nearest_500x4", |b| {
        b.iter(|| {
            for p in &points {
                black_box(occupancy.nearest(black_box(p)));
            }
        })
    });
    group.bench_function("occupancy_nearest_500x4_linear_scan", |b| {
        b.iter(|| {
            for p in &points {
                black_box(occ_centroids.nearest(black_box(p), Metric::L2));
            }
        })
    });
    let mut acc = DescriptorAccumulator::new(
        &DescriptorConfig::default(),
        env.as_ref(),
        Some(&occ_centroids),
    )
    .unwrap();
    rollout(env.as_mut(), &mut policy, &genome, 5, &mut episode).unwrap();
    let mut out = Vec::new();
    group.throughput(Throughput::Elements(episode.len() as u64));
    group.bench_function("occupancy_descriptor_per_episode_step", |b| {
        b.iter(|| {
            acc.reset();
            acc.add_episode(&episode).unwrap();
            acc.finish(0, &mut out).unwrap();
            black_box(out[0])
        })
    });

    // Full evaluation: rollout, fitness and occupancy descriptor.
    let spec = EvaluationSpec::default();
    let mut evaluator = Evaluator::new(&spec, Some(occ_centroids.clone())).unwrap();
    let mut t = 0u64;
    group.throughput(Throughput::Elements(1));
    group.bench_function("evaluate_occupancy_l1", |b| {
        b.iter(|| {
            t += 1;
            black_box(evaluator.evaluate(&genome, t).unwrap())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
