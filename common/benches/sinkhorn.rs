//! Sinkhorn distance benchmarks (peer: `bench/sinkhorn/sinkhorn_pot.py`, POT `ot.sinkhorn2`;
//! both run by `bench/sinkhorn/run.sh`).
//!
//! `cargo bench -p elites-common --bench sinkhorn` times, with reg 0.05, tol 1e-9,
//! max_iter 1000 (POT's defaults but reg) on 500 occupancy bins whose centroids are
//! uniform in `[-1, 1]^6` (Euclidean ground cost):
//!
//! - `dense_dense`: one distance between two Dirichlet(1) histograms;
//! - `sparse_dense`: one distance between a query with 100 nonzero bins (a uniform
//!   random support, Dirichlet(1) weights) and a Dirichlet(1) histogram;
//! - `nearest_batch`: one archive insertion batch, [`nearest_batch`] of 128 queries
//!   (30..=200 nonzero bins each) against 1000 Dirichlet(1) centroids, also
//!   reporting how many Sinkhorn runs the lower-bound pruning saved.
//!
//! and prints `RESULT sinkhorn case=<case> seconds_per_call=<s> ...` lines. Without
//! the `--bench` argument (as under `cargo test --benches`) it runs a tiny smoke
//! version. `ELITES_SINKHORN_QUERIES` overrides the batch's 128 queries.

use std::hint::black_box;
use std::time::Instant;

use elites_common::sinkhorn::{CostMatrix, Sinkhorn, SinkhornConfig, nearest_batch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DIM: usize = 6;

fn dirichlet(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let mut w: Vec<f64> = (0..n).map(|_| -(1.0 - rng.random::<f64>()).ln()).collect();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|x| *x /= s);
    w
}

/// `k` random bins of `n`, Dirichlet(1) weights on them.
fn sparse(rng: &mut ChaCha8Rng, n: usize, k: usize) -> Vec<f64> {
    let mut bins: Vec<usize> = (0..n).collect();
    for i in 0..k {
        let j = rng.random_range(i..n);
        bins.swap(i, j);
    }
    let w = dirichlet(rng, k);
    let mut h = vec![0.0; n];
    for (&b, &x) in bins[..k].iter().zip(&w) {
        h[b] = x;
    }
    h
}

fn to_f32(h: &[f64]) -> Vec<f32> {
    h.iter().map(|&x| x as f32).collect()
}

fn main() {
    let benching = std::env::args().any(|a| a == "--bench");
    let (bins, centroids, queries, pairs) = if benching {
        let q = std::env::var("ELITES_SINKHORN_QUERIES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(128);
        (500, 1000, q, 20)
    } else {
        (60, 40, 4, 2)
    };
    let config = SinkhornConfig {
        reg: 0.05,
        tol: 1e-9,
        max_iter: 1000,
        overrelaxation: std::env::var("ELITES_SINKHORN_PLAIN").is_err(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(20_240_615);
    let points: Vec<f64> = (0..bins * DIM)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let cost = CostMatrix::euclidean(&points, &points, DIM).expect("cost");
    let mut ws = Sinkhorn::new(config).expect("config");

    for case in ["dense_dense", "sparse_dense"] {
        let inputs: Vec<(Vec<f32>, Vec<f32>)> = (0..pairs)
            .map(|_| {
                let a = if case == "dense_dense" {
                    dirichlet(&mut rng, bins)
                } else {
                    sparse(&mut rng, bins, 100.min(bins / 2))
                };
                (to_f32(&a), to_f32(&dirichlet(&mut rng, bins)))
            })
            .collect();
        let (mut iters, mut conv) = (0usize, 0usize);
        let t = Instant::now();
        for (a, b) in &inputs {
            let out = ws.transport_cost(a, b, &cost).expect("sinkhorn");
            iters += out.iterations;
            conv += usize::from(out.converged);
            black_box(out.cost);
        }
        let s = t.elapsed().as_secs_f64() / pairs as f64;
        println!(
            "RESULT sinkhorn case={case} bins={bins} seconds_per_call={s:.4e} \
             mean_iterations={:.1} converged={conv}/{pairs}",
            iters as f64 / pairs as f64
        );
    }

    let archive: Vec<Vec<f32>> = (0..centroids)
        .map(|_| to_f32(&dirichlet(&mut rng, bins)))
        .collect();
    let batch: Vec<Vec<f32>> = (0..queries)
        .map(|_| {
            let k = rng.random_range(30..=200).min(bins / 2);
            to_f32(&sparse(&mut rng, bins, k))
        })
        .collect();
    let t = Instant::now();
    let found = nearest_batch(&batch, &archive, &cost, &config).expect("nearest");
    let s = t.elapsed().as_secs_f64();
    let evaluations: usize = found.iter().map(|o| o.evaluations).sum();
    let brute = queries * centroids;
    println!(
        "RESULT sinkhorn case=nearest_batch queries={queries} centroids={centroids} bins={bins} \
         threads={} seconds_per_call={s:.4e} seconds_per_query={:.4e} evaluations={evaluations} \
         brute_force={brute} saved={:.1}% all_converged={}",
        rayon::current_num_threads(),
        s / queries.max(1) as f64,
        100.0 * (1.0 - evaluations as f64 / brute as f64),
        found.iter().all(|o| o.all_converged)
    );
}
