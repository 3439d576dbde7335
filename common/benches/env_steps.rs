//! Environment steps per second on one thread, the elites side of `bench/env_steps/run.sh`
//! (its peer is `bench/env_steps/gymnasium_steps.py`, Gymnasium with MuJoCo).
//!
//! For each environment named in `ELITES_BENCH_ENVS` (comma-separated; default
//! `ant,walker2d_uni`; a name the registry does not know is skipped with a `SKIP` line),
//! steps the environment with uniform random actions in `[action_low, action_high]` for
//! `ELITES_BENCH_SECONDS` of wall time (default 10), resetting with a new seed whenever
//! a step is `done` or the episode length is reached. The resets are inside the timed
//! loop and the reported time; `steps` counts `step` calls only. Prints
//!
//! ```text
//! RESULT env_steps env=<name> steps=<n> seconds=<s> steps_per_second=<x> resets=<r>
//! ```
//!
//! The actions are drawn before timing from a seeded ChaCha8 stream into a block of
//! [`ACTION_BLOCK`] actions that the timed loop cycles through, so the loop's only cost
//! besides the environment is a slice index; the peer's `pregenerated` variant does the
//! same with numpy. The clock is read once every [`CLOCK_STRIDE`] steps (and the last
//! reading is exact), so even a step of a few nanoseconds is not dominated by it.
//! [`WARMUP_STEPS`] steps before timing are not counted.
//!
//! `ELITES_BENCH_SUBSTEPS` and `ELITES_BENCH_SOLVER_ITERATIONS` set `env.substeps` and
//! `env.solver_iterations` of every measured environment (Rapier environments only), to
//! measure the cost of more physics per step. `ELITES_BENCH_CONTACT_FORCES=1` sets
//! `env.contact_forces = true` for the ant tasks (the thesis configs' observation).
//!
//! After each environment it also times the forward pass of an MLP policy with hidden
//! layers `ELITES_BENCH_POLICY` (default `64,64`, the thesis setups' size) on that
//! environment's observations, the third part of a rollout step besides physics and
//! observation:
//!
//! ```text
//! RESULT policy_act env=<name> hidden=<h> calls=<n> seconds_per_call=<s>
//! ```
//!
//! Run with `cargo bench -p elites-common --bench env_steps`. Without cargo bench's
//! `--bench` argument (as under `cargo test --benches`) it runs a short smoke test of
//! 0.05 s per environment instead.

use std::hint::black_box;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use elites_common::env::{self, EnvConfig, EnvError, Environment};
use elites_common::policy::{MlpLayout, Policy, PolicyConfig, init_genome};
use elites_common::seed;
use rand::Rng;

/// Actions drawn before timing, cycled through by the timed loop.
const ACTION_BLOCK: usize = 8192;
/// Seed of the ChaCha8 stream of the action block.
const ACTION_SEED: u64 = 7;
/// Steps between two readings of the clock.
const CLOCK_STRIDE: u64 = 64;
/// Untimed steps before the measurement.
const WARMUP_STEPS: u64 = 1000;
/// Environments measured when `ELITES_BENCH_ENVS` is not set.
const DEFAULT_ENVS: &str = "ant,walker2d_uni";
/// Wall-time budget per environment when `ELITES_BENCH_SECONDS` is not set.
const DEFAULT_SECONDS: f64 = 10.0;

/// The outcome of one timed measurement.
struct Measurement {
    steps: u64,
    resets: u64,
    seconds: f64,
}

/// `ACTION_BLOCK` uniform actions in `[low, high]`, row after row.
fn action_block(low: &[f32], high: &[f32], seed: u64) -> Vec<f32> {
    let mut rng = seed::rng(seed);
    let mut actions = Vec::with_capacity(ACTION_BLOCK * low.len());
    for _ in 0..ACTION_BLOCK {
        for (&lo, &hi) in low.iter().zip(high) {
            actions.push(if lo < hi {
                rng.random_range(lo..=hi)
            } else {
                lo
            });
        }
    }
    actions
}

/// Steps `env` until `budget` has passed (checked every `CLOCK_STRIDE` steps).
fn measure(env: &mut dyn Environment, budget: Duration) -> Measurement {
    let dim = env.action_dim();
    let actions = action_block(env.action_low(), env.action_high(), ACTION_SEED);
    let length = u64::from(env.episode_length());
    let mut obs = vec![0.0f32; env.obs_dim()];
    let mut reset_seed = 1u64;
    env.reset(reset_seed, &mut obs);
    let mut t = 0u64; // steps into the current episode
    let mut next = 0usize; // index into the action block
    let mut reward_sum = 0.0f32;
    let mut resets = 0u64;

    let mut run = |steps: u64, resets: &mut u64| {
        for _ in 0..steps {
            let action = &actions[next * dim..(next + 1) * dim];
            next = if next + 1 == ACTION_BLOCK {
                0
            } else {
                next + 1
            };
            let step = env.step(action, &mut obs);
            reward_sum += step.reward;
            t += 1;
            if step.done || t >= length {
                reset_seed += 1;
                env.reset(reset_seed, &mut obs);
                t = 0;
                *resets += 1;
            }
        }
        black_box(&obs);
    };

    let mut warmup_resets = 0;
    run(WARMUP_STEPS, &mut warmup_resets);
    let start = Instant::now();
    let mut steps = 0u64;
    let seconds = loop {
        run(CLOCK_STRIDE, &mut resets);
        steps += CLOCK_STRIDE;
        let elapsed = start.elapsed();
        if elapsed >= budget {
            break elapsed.as_secs_f64();
        }
    };
    black_box(reward_sum);
    Measurement {
        steps,
        resets,
        seconds,
    }
}

/// Seconds per `Policy::act` call of an MLP with `hidden` layers on `env`, over `calls`
/// observations recorded from a random-action episode.
fn time_policy(env: &mut dyn Environment, hidden: &[usize], calls: usize) -> Option<f64> {
    let layout = MlpLayout::new(env.obs_dim(), hidden, env.action_dim()).ok()?;
    let genome = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(3));
    let mut policy = Policy::new(layout, env.action_low(), env.action_high()).ok()?;
    policy.set_genome(&genome).ok()?;
    let actions = action_block(env.action_low(), env.action_high(), ACTION_SEED);
    let dim = env.action_dim();
    let mut obs = vec![0.0f32; env.obs_dim()];
    let mut observations = Vec::new();
    env.reset(1, &mut obs);
    for t in 0..256 {
        observations.extend_from_slice(&obs);
        if env.step(&actions[t * dim..(t + 1) * dim], &mut obs).done {
            env.reset(t as u64 + 2, &mut obs);
        }
    }
    let rows = observations.len() / obs.len();
    let mut action = vec![0.0f32; dim];
    let start = Instant::now();
    for i in 0..calls {
        let row = &observations[(i % rows) * obs.len()..(i % rows + 1) * obs.len()];
        policy.act(row, &mut action).ok()?;
        black_box(&action);
    }
    Some(start.elapsed().as_secs_f64() / calls as f64)
}

fn main() -> ExitCode {
    // cargo bench passes `--bench`; cargo test --benches does not.
    let benching = std::env::args().any(|a| a == "--bench");
    let names = std::env::var("ELITES_BENCH_ENVS").unwrap_or_else(|_| DEFAULT_ENVS.to_owned());
    let seconds = match std::env::var("ELITES_BENCH_SECONDS") {
        Ok(s) => match s.trim().parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => x,
            _ => {
                eprintln!("ELITES_BENCH_SECONDS must be a number of seconds > 0, got {s:?}");
                return ExitCode::FAILURE;
            }
        },
        Err(_) => DEFAULT_SECONDS,
    };
    let seconds = if benching { seconds } else { 0.05 };
    let budget = Duration::from_secs_f64(seconds);
    let hidden_text = std::env::var("ELITES_BENCH_POLICY").unwrap_or_else(|_| "64,64".to_owned());
    let hidden: Vec<usize> = match hidden_text
        .split(',')
        .map(|h| h.trim().parse::<usize>())
        .collect()
    {
        Ok(h) => h,
        Err(_) => {
            eprintln!(
                "ELITES_BENCH_POLICY must be comma-separated layer sizes, got {hidden_text:?}"
            );
            return ExitCode::FAILURE;
        }
    };
    let mut failed = false;
    for name in names.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let solver = |key: &str| {
            std::env::var(key)
                .ok()
                .and_then(|v| v.trim().parse::<u32>().ok())
        };
        let contacts = std::env::var("ELITES_BENCH_CONTACT_FORCES").is_ok_and(|v| v.trim() == "1")
            && env::ant::NAMES.contains(&name);
        let config = EnvConfig {
            name: name.to_owned(),
            substeps: solver("ELITES_BENCH_SUBSTEPS"),
            solver_iterations: solver("ELITES_BENCH_SOLVER_ITERATIONS"),
            contact_forces: contacts.then_some(true),
            ..Default::default()
        };
        let mut env = match env::make(&config) {
            Ok(env) => env,
            Err(EnvError::Unknown { known, .. }) => {
                println!(
                    "SKIP env_steps env={name} reason=unknown_environment (registered: {})",
                    known.join(", ")
                );
                continue;
            }
            Err(e) => {
                eprintln!("env_steps: cannot build {name}: {e}");
                failed = true;
                continue;
            }
        };
        let m = measure(env.as_mut(), budget);
        println!(
            "RESULT env_steps env={name} contact_forces={contacts} steps={} seconds={:.4} steps_per_second={:.1} resets={}",
            m.steps,
            m.seconds,
            m.steps as f64 / m.seconds,
            m.resets
        );
        let calls = if benching { 200_000 } else { 1000 };
        match time_policy(env.as_mut(), &hidden, calls) {
            Some(t) => println!(
                "RESULT policy_act env={name} hidden={hidden_text} calls={calls} seconds_per_call={t:.3e}"
            ),
            None => eprintln!("env_steps: cannot build an MLP of hidden {hidden_text} for {name}"),
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
