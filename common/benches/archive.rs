//! Archive benchmarks (peer: `bench/archive/archive_pyribs.py`; side by side:
//! `bench/archive/run.sh`).
//!
//! `cargo bench -p elites-common --bench archive` times, for 1000 cells in 500 dimensions:
//! - `insert_batch/l1_sparse`: 128 offspring with occupancy-like descriptors (200 visits
//!   over a random support of 10..=200 of the 500 bins, divided by 200: non-negative, sum
//!   1, at most 200 non-zero bins) into an archive over Dirichlet(1) centroids, L1;
//! - `insert_batch/l2_dense`: 128 offspring with descriptors uniform in [0, 1]^500 into an
//!   archive over centroids uniform in [0, 1]^500, L2;
//! - `nearest_batch/...`: the nearest-centroid search alone for the same inputs, plus the
//!   exact scalar reference (`Centroids::nearest` row by row).
//!
//! Genomes have 1024 values; the archive is pre-filled with 1000 random elites, as on the
//! Python side. Batches are cloned outside the timed section.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use elites_common::archive::{Archive, CellRule, Elite};
use elites_common::cvt::{Centroids, Metric, sample_dirichlet_ones};
use elites_common::seed;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const CELLS: usize = 1000;
const DIM: usize = 500;
const BATCH: usize = 128;
const GENOME: usize = 1024;
const STEPS: usize = 200;

fn occupancy(rng: &mut ChaCha8Rng) -> Vec<f32> {
    let mut bins: Vec<usize> = (0..DIM).collect();
    let support = rng.random_range(10..=STEPS);
    for i in 0..support {
        let j = rng.random_range(i..DIM);
        bins.swap(i, j);
    }
    let mut row = vec![0.0f32; DIM];
    for _ in 0..STEPS {
        row[bins[rng.random_range(0..support)]] += 1.0;
    }
    row.iter_mut().for_each(|v| *v /= STEPS as f32);
    row
}

#[derive(Clone, Copy)]
enum Kind {
    L1Sparse,
    L2Dense,
}

fn descriptor(kind: Kind, rng: &mut ChaCha8Rng) -> Vec<f32> {
    match kind {
        Kind::L1Sparse => occupancy(rng),
        Kind::L2Dense => (0..DIM).map(|_| rng.random::<f32>()).collect(),
    }
}

fn elites(kind: Kind, n: usize, rng: &mut ChaCha8Rng) -> Vec<Elite> {
    (0..n)
        .map(|_| Elite {
            genome: (0..GENOME)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect(),
            fitness: rng.random_range(-1.0f32..1.0),
            descriptor: descriptor(kind, rng),
            projected: Vec::new(),
            reached_goal: Some(false),
            generation: 1,
        })
        .collect()
}

fn setup(kind: Kind) -> (Archive, Vec<Vec<Elite>>) {
    let mut rng = seed::rng(0);
    let (data, metric) = match kind {
        Kind::L1Sparse => (sample_dirichlet_ones(CELLS, DIM, &mut rng), Metric::L1),
        Kind::L2Dense => (
            (0..CELLS * DIM).map(|_| rng.random::<f32>()).collect(),
            Metric::L2,
        ),
    };
    let mut archive = Archive::new(Centroids::new(DIM, data).unwrap(), metric);
    archive.insert_batch(elites(kind, CELLS, &mut rng)).unwrap();
    let batches = (0..16).map(|_| elites(kind, BATCH, &mut rng)).collect();
    (archive, batches)
}

fn bench_insert(c: &mut Criterion) {
    let mut g = c.benchmark_group("insert_batch");
    for (name, kind) in [("l1_sparse", Kind::L1Sparse), ("l2_dense", Kind::L2Dense)] {
        let (mut archive, batches) = setup(kind);
        let mut next = 0usize;
        g.bench_function(name, |b| {
            b.iter_batched(
                || {
                    next = (next + 1) % batches.len()
                        * usize::from(std::env::var_os("SAME").is_none());
                    batches[next].clone()
                },
                |batch| archive.insert_batch(black_box(batch)).unwrap(),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn bench_nearest(c: &mut Criterion) {
    let mut g = c.benchmark_group("nearest_batch");
    for (name, kind) in [("l1_sparse", Kind::L1Sparse), ("l2_dense", Kind::L2Dense)] {
        let (archive, batches) = setup(kind);
        let flat: Vec<f32> = batches[0]
            .iter()
            .flat_map(|e| e.descriptor.iter().copied())
            .collect();
        let metric = match archive.rule() {
            CellRule::Metric(m) => *m,
            CellRule::Sinkhorn { .. } => unreachable!("the bench archives use metrics"),
        };
        let Some(centroids) = archive.centroids() else {
            unreachable!("the bench archives are CVT archives")
        };
        g.bench_function(name, |b| {
            b.iter(|| centroids.nearest_batch(black_box(&flat), metric))
        });
        g.bench_function(format!("{name}_scalar_reference"), |b| {
            b.iter(|| {
                flat.chunks_exact(DIM)
                    .map(|x| centroids.nearest(black_box(x), metric))
                    .collect::<Vec<_>>()
            })
        });
        // Dense L1 (blocked exact kernel), for comparison with the sparse filter.
        if let Kind::L2Dense = kind {
            g.bench_function("l1_dense", |b| {
                b.iter(|| centroids.nearest_batch(black_box(&flat), Metric::L1))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_insert, bench_nearest);
criterion_main!(benches);
