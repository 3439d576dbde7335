//! k-means benchmarks (peer: `bench/cvt/kmeans_sklearn.py`; side by side:
//! `bench/cvt/run.sh`).
//!
//! `cargo bench -p elites-common --bench cvt` runs the criterion benchmarks:
//! - `kmeans/dirichlet_10000x500_k1000`: 10,000 Dirichlet(1) samples in 500 dimensions
//!   into 1000 centroids, `max_iter` 300, `tol` 1e-4 (sample size 10);
//! - `seeding/...`: the same with `max_iter` 0 (k-means++ and one assignment pass).
//!
//! `ELITES_BENCH_ONCE=1 cargo bench -p elites-common --bench cvt` instead times each case
//! of a run's start once (too slow for criterion's repetitions) and prints
//! `RESULT <case> key=value ...` lines: the 10,000 x 500 case, the default archive CVT
//! (50,000 Dirichlet(1) samples in 500 dimensions into 1000 centroids) with a few
//! `max_iter`/`tol` trade-offs, and the default occupancy CVT (50,000 uniform samples in
//! [-1, 1]^4 into 500 centroids).

use criterion::{Criterion, criterion_group};
use elites_common::cvt::{
    KMeansParams, KMeansProgress, kmeans, sample_dirichlet_ones, sample_uniform_box,
};
use elites_common::seed;
use std::hint::black_box;
use std::time::{Duration, Instant};

fn dirichlet(n: usize, dim: usize) -> Vec<f32> {
    sample_dirichlet_ones(n, dim, &mut seed::rng(0))
}

fn uniform(n: usize, dim: usize) -> Vec<f32> {
    sample_uniform_box(n, &vec![-1.0; dim], &vec![1.0; dim], &mut seed::rng(0))
}

fn bench_kmeans(c: &mut Criterion) {
    let xs = dirichlet(10_000, 500);
    let mut g = c.benchmark_group("kmeans");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("dirichlet_10000x500_k1000", |b| {
        b.iter(|| {
            kmeans(
                black_box(&xs),
                500,
                &KMeansParams::new(1000),
                1,
                &mut |_| {},
            )
            .unwrap()
        })
    });
    g.finish();
    let mut g = c.benchmark_group("seeding");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    let seeding = KMeansParams {
        k: 1000,
        max_iter: 0,
        tol: 1e-4,
    };
    g.bench_function("dirichlet_10000x500_k1000", |b| {
        b.iter(|| kmeans(black_box(&xs), 500, &seeding, 1, &mut |_| {}).unwrap())
    });
    g.finish();
}

fn once(case: &str, xs: &[f32], dim: usize, params: &KMeansParams) {
    let start = Instant::now();
    let mut seeded = None;
    let (_, report) = kmeans(xs, dim, params, 1, &mut |p| {
        if let KMeansProgress::Seeding { done, total } = p
            && done == total
        {
            seeded = Some(start.elapsed());
        }
    })
    .unwrap();
    let total = start.elapsed().as_secs_f64();
    let seeding = seeded.map_or(0.0, |d| d.as_secs_f64());
    println!(
        "RESULT kmeans_elites/{case} seconds={total:.4} seeding_seconds={seeding:.4} iterations={} \
         seconds_per_iteration={:.4} inertia={:.6} converged={} max_iter={} tol={}",
        report.iterations,
        (total - seeding) / report.iterations.max(1) as f64,
        report.inertia,
        report.converged,
        params.max_iter,
        params.tol,
    );
}

fn run_once() {
    let filter = std::env::var("ELITES_BENCH_CASES").unwrap_or_default();
    let wanted = |c: &str| filter.is_empty() || filter.split(',').any(|f| c.contains(f));
    let p = |k, max_iter, tol| KMeansParams { k, max_iter, tol };
    if wanted("dirichlet_10000x500_k1000") {
        let xs = dirichlet(10_000, 500);
        once(
            "dirichlet_10000x500_k1000",
            &xs,
            500,
            &KMeansParams::new(1000),
        );
    }
    if wanted("dirichlet_50000x500_k1000") {
        let xs = dirichlet(50_000, 500);
        for params in [
            p(1000, 300, 1e-4),
            p(1000, 300, 1e-2),
            p(1000, 300, 1.0),
            p(1000, 300, 20.0),
            p(1000, 20, 1e-4),
            p(1000, 10, 1e-4),
            p(1000, 5, 1e-4),
            p(1000, 0, 1e-4),
        ] {
            once("dirichlet_50000x500_k1000", &xs, 500, &params);
        }
    }
    if wanted("uniform_50000x4_k500") {
        let xs = uniform(50_000, 4);
        once("uniform_50000x4_k500", &xs, 4, &KMeansParams::new(500));
    }
}

criterion_group!(benches, bench_kmeans);

fn main() {
    if std::env::var_os("ELITES_BENCH_ONCE").is_some() {
        run_once();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
