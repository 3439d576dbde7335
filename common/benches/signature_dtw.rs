//! Signature and DTW kernels (peer: `bench/signature_dtw/signature_dtw_py.py`, side by side
//! in `bench/signature_dtw/run.sh`).
//!
//! `cargo bench -p elites-common --bench signature_dtw` prints one line per kernel,
//! `RESULT <kernel> case=<case> seconds_per_call=<median> calls=<n> ...`:
//! - `signature`: depth-3 signature of a 200 x 4 path (PointMaze state-action) and of a
//!   1000 x 23 path (Walker2D state-action), paths `cumsum` of N(0, 0.5^2) steps;
//! - `dtw_l2`, `dtw_l1`: exact DTW (the band kernel of `dtw.rs`) between two 500 x 4
//!   random walks (`cumsum` of N(0, 1));
//! - `fastdtw_l2_r1`: FastDTW radius 1 on the same pair (the thesis names no radius;
//!   radius 1 is `fastdtw`'s default, which the thesis's FastDTW runs presumably used).
//!
//! Each kernel is timed in `ROUNDS` rounds of enough calls for about 0.2 s, and the median
//! round is reported. Without `--bench` (as under `cargo test --benches`) every kernel
//! runs a couple of calls as a smoke test.

use elites_common::dtw::{DtwWorkspace, PointMetric, Series};
use elites_common::normal::Gaussian;
use elites_common::seed;
use elites_common::signature::SignatureWorkspace;
use std::hint::black_box;
use std::time::Instant;

const ROUNDS: usize = 7;

fn random_walk(points: usize, dim: usize, step: f64, seed: u64) -> Vec<f64> {
    let mut rng = seed::rng(seed);
    let mut g = Gaussian::new();
    let mut out = Vec::with_capacity(points * dim);
    let mut at = vec![0.0; dim];
    for _ in 0..points {
        for a in &mut at {
            *a += step * g.sample(&mut rng);
        }
        out.extend_from_slice(&at);
    }
    out
}

/// Median seconds per call over `ROUNDS` rounds (one round of two calls when `smoke`).
fn time(smoke: bool, mut f: impl FnMut() -> f64) -> (f64, usize) {
    let mut sink = 0.0;
    let start = Instant::now();
    sink += f();
    let once = start.elapsed().as_secs_f64().max(1e-9);
    if smoke {
        sink += f();
        black_box(sink);
        return (once, 2);
    }
    let calls = ((0.2 / once) as usize).clamp(1, 1_000_000);
    let mut rounds = Vec::with_capacity(ROUNDS);
    for _ in 0..ROUNDS {
        let start = Instant::now();
        for _ in 0..calls {
            sink += f();
        }
        rounds.push(start.elapsed().as_secs_f64() / calls as f64);
    }
    black_box(sink);
    rounds.sort_by(f64::total_cmp);
    (rounds[ROUNDS / 2], calls * ROUNDS)
}

fn report(kernel: &str, case: &str, (seconds, calls): (f64, usize), extra: &str) {
    println!("RESULT {kernel} case={case} seconds_per_call={seconds:.6e} calls={calls}{extra}");
}

fn main() {
    let smoke = !std::env::args().any(|a| a == "--bench");
    for (points, dim) in [(200, 4), (1000, 23)] {
        let path = random_walk(points, dim, 0.5, 1 + dim as u64);
        let mut ws = SignatureWorkspace::new(dim, 3).unwrap();
        let result = time(smoke, || ws.compute(black_box(&path)).unwrap()[0]);
        report(
            "signature",
            &format!("{points}x{dim}_depth3"),
            result,
            &format!(" len={}", ws.len()),
        );
    }
    let (n, dim) = (500, 4);
    let x = random_walk(n, dim, 1.0, 100);
    let y = random_walk(n, dim, 1.0, 101);
    let (sx, sy) = (Series::new(&x, dim).unwrap(), Series::new(&y, dim).unwrap());
    let mut ws = DtwWorkspace::new();
    let case = format!("{n}x{dim}");
    for (kernel, metric) in [("dtw_l2", PointMetric::L2), ("dtw_l1", PointMetric::L1)] {
        let result = time(smoke, || ws.dtw(black_box(sx), sy, metric).unwrap());
        let value = ws.dtw(sx, sy, metric).unwrap();
        report(kernel, &case, result, &format!(" value={value:.6}"));
    }
    for radius in [1usize, 10] {
        let result = time(smoke, || {
            ws.fastdtw(black_box(sx), sy, PointMetric::L2, radius)
                .unwrap()
        });
        let value = ws.fastdtw(sx, sy, PointMetric::L2, radius).unwrap();
        report(
            &format!("fastdtw_l2_r{radius}"),
            &case,
            result,
            &format!(" value={value:.6}"),
        );
    }
}
