//! Exact optimal transport, the elites side of `bench/ot/run.sh` (peer: `bench/ot/ot_pot.py`,
//! POT's `ot.emd2`).
//!
//! Cases (inputs drawn from the same distributions as the peer's, not identical arrays):
//! - `hist500`: histograms of 500 bins, weights `Exp(1)` (normalised: Dirichlet(1)) with
//!   each bin zeroed with probability 0.1, cost = Euclidean distances between 500
//!   uniform points in `[0, 1]^3` (one point per bin, the same points for both sides);
//! - `pc200_d{4,23}_{euclidean,sqeuclidean}`: 200 points `x ~ N(0, I_d)` against 200
//!   points `y ~ N(0.5·1, I_d)`, uniform weights; the time includes the cost matrix
//!   (the peer times `ot.dist` plus `ot.emd2`).
//!
//! Each case solves `INSTANCES` random instances `REPS` times each with one workspace and
//! prints `RESULT ot case=<name> seconds_per_call=<mean> value=<mean optimal cost>
//! iterations=<mean pivots>`. `ELITES_BENCH_CASES` (comma-separated substrings) selects
//! cases. Run with `cargo bench -p elites-common --bench ot`; without cargo bench's
//! `--bench` argument (as under `cargo test --benches`) it runs a tiny smoke version.

use std::hint::black_box;
use std::time::Instant;

use elites_common::normal::Gaussian;
use elites_common::ot::{EmdWorkspace, Ground, OtError, emd, emd_point_clouds};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INSTANCES: usize = 10;
const REPS: usize = 5;

struct Sizes {
    bins: usize,
    points: usize,
    instances: usize,
    reps: usize,
}

fn histogram(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let mut w: Vec<f64> = (0..n)
        .map(|_| {
            let zero = rng.random::<f64>() < 0.1;
            if zero {
                0.0
            } else {
                -(1.0 - rng.random::<f64>()).ln()
            }
        })
        .collect();
    let sum: f64 = w.iter().sum();
    for v in &mut w {
        *v /= sum;
    }
    w
}

/// Times `sizes.reps` solves of each of `sizes.instances` instances drawn by `draw` (not
/// timed) and prints the case's `RESULT` line.
fn run_case<I>(
    name: &str,
    sizes: &Sizes,
    seed: u64,
    mut draw: impl FnMut(&mut ChaCha8Rng) -> I,
    mut solve: impl FnMut(&I, &mut EmdWorkspace) -> Result<f64, OtError>,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut ws = EmdWorkspace::new();
    let (mut seconds, mut value, mut iterations) = (0.0, 0.0, 0);
    for _ in 0..sizes.instances {
        let instance = draw(&mut rng);
        let start = Instant::now();
        let mut v = 0.0;
        for _ in 0..sizes.reps {
            v = match solve(black_box(&instance), &mut ws) {
                Ok(v) => v,
                Err(e) => panic!("{name}: {e}"),
            };
        }
        seconds += start.elapsed().as_secs_f64();
        value += v;
        iterations += ws.last_iterations();
    }
    let calls = sizes.instances * sizes.reps;
    println!(
        "RESULT ot case={name} seconds_per_call={:.6e} value={:.6} iterations={}",
        seconds / calls as f64,
        value / sizes.instances as f64,
        iterations / sizes.instances
    );
}

fn hist_case(name: &str, sizes: &Sizes, seed: u64) {
    let n = sizes.bins;
    let draw = |rng: &mut ChaCha8Rng| {
        let p: Vec<[f64; 3]> = (0..n)
            .map(|_| [rng.random(), rng.random(), rng.random()])
            .collect();
        let cost: Vec<f64> = p
            .iter()
            .flat_map(|s| {
                p.iter().map(move |t| {
                    s.iter()
                        .zip(t)
                        .map(|(u, v)| (u - v) * (u - v))
                        .sum::<f64>()
                        .sqrt()
                })
            })
            .collect();
        let a = histogram(rng, n);
        let b = histogram(rng, n);
        (a, b, cost)
    };
    run_case(name, sizes, seed, draw, |(a, b, cost), ws| {
        emd(a, b, cost, ws)
    });
}

fn cloud_case(name: &str, sizes: &Sizes, dim: usize, ground: Ground, seed: u64) {
    let n = sizes.points;
    let mut gauss = Gaussian::new();
    let draw = |rng: &mut ChaCha8Rng| {
        let x: Vec<f64> = (0..n * dim).map(|_| gauss.sample(rng)).collect();
        let y: Vec<f64> = (0..n * dim).map(|_| 0.5 + gauss.sample(rng)).collect();
        (x, y)
    };
    run_case(name, sizes, seed, draw, |(x, y), ws| {
        emd_point_clouds(x, y, dim, ground, ws)
    });
}

fn main() {
    // cargo bench passes `--bench`; cargo test --benches does not.
    let benching = std::env::args().any(|a| a == "--bench");
    let sizes = if benching {
        Sizes {
            bins: 500,
            points: 200,
            instances: INSTANCES,
            reps: REPS,
        }
    } else {
        Sizes {
            bins: 40,
            points: 20,
            instances: 2,
            reps: 1,
        }
    };
    let selected: Vec<String> = std::env::var("ELITES_BENCH_CASES")
        .map(|s| s.split(',').map(str::to_owned).collect())
        .unwrap_or_default();
    let wanted =
        |name: &str| selected.is_empty() || selected.iter().any(|s| name.contains(s.as_str()));
    let hist = format!("hist{}", sizes.bins);
    if wanted(&hist) {
        hist_case(&hist, &sizes, 1);
    }
    for (dim, seed) in [(4, 2), (23, 3)] {
        for (ground, label) in [
            (Ground::Euclidean, "euclidean"),
            (Ground::SquaredEuclidean, "sqeuclidean"),
        ] {
            let name = format!("pc{}_d{dim}_{label}", sizes.points);
            if wanted(&name) {
                cloud_case(&name, &sizes, dim, ground, seed);
            }
        }
    }
}
