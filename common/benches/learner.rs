//! Learner benchmarks (peer: `bench/learner/td3_torch.py`; side by side:
//! `bench/learner/run.sh`).
//!
//! `cargo bench -p elites-common --bench learner` times, at batch 256 on one thread:
//! - `critic_step/<case>`: one TD3 critic update of both critics on a pre-sampled
//!   minibatch: target actor on `s'`, clipped target noise, both target critics, both
//!   critics forward and backward, one Adam step each (targets are soft-updated in the
//!   delayed actor step, timed separately);
//! - `pg_step/<case>`: one policy-gradient step of an offspring: actor forward, critic 1 (first
//!   layer over the actions from the minibatch's shared state pre-activation)
//!   forward and backward to its action input, actor backward, one Adam step;
//! - `train_300/<case>`: a generation's critic training (300 critic steps with sampling
//!   and the 150 delayed greedy actor steps and soft updates);
//! - `pg_offspring/<case>`: one offspring's 100 policy-gradient steps on the
//!   generation's pre-sampled state minibatches.
//!
//! Cases (thesis Table A.2 sizes): `point_maze` (obs 2, action 2, hidden 16, 16) and
//! `ant` (obs 29, action 8, hidden 64, 64); critics `obs + action -> hidden -> 1`.

use criterion::{Criterion, criterion_group, criterion_main};
use elites_common::nn::Adam;
use elites_common::policy::{MlpLayout, PolicyConfig, init_genome};
use elites_common::replay::{Batch, ReplayBuffer};
use elites_common::seed;
use elites_common::td3::{PgBatches, PgScratch, Td3, Td3Config};
use elites_common::transition::TransitionLayout;
use rand::Rng;
use std::hint::black_box;

const BATCH: usize = 256;

struct Case {
    name: &'static str,
    obs: usize,
    action: usize,
    hidden: [usize; 2],
}

const CASES: [Case; 2] = [
    Case {
        name: "point_maze",
        obs: 2,
        action: 2,
        hidden: [16, 16],
    },
    Case {
        name: "ant",
        obs: 29,
        action: 8,
        hidden: [64, 64],
    },
];

/// A buffer of random transitions (10% terminal).
fn buffer(case: &Case, rows: usize) -> ReplayBuffer {
    let layout = TransitionLayout::new(case.obs, case.action);
    let low = vec![-1.0; case.action];
    let high = vec![1.0; case.action];
    let mut b = ReplayBuffer::new(layout, rows, &low, &high).expect("buffer");
    let mut rng = seed::rng(1);
    let mut data = Vec::with_capacity(rows * layout.width());
    for _ in 0..rows {
        data.extend(
            (0..case.obs + case.action + 1 + case.obs).map(|_| rng.random_range(-1.0f32..1.0)),
        );
        data.push(if rng.random_range(0..10) == 0 {
            1.0
        } else {
            0.0
        });
    }
    b.push(&data).expect("rows");
    b
}

fn learner(case: &Case) -> (Td3, MlpLayout) {
    let layout = MlpLayout::new(case.obs, &case.hidden, case.action).expect("layout");
    let td3 = Td3::new(
        &layout,
        Td3Config::default(),
        &PolicyConfig::default(),
        &mut seed::rng(2),
    )
    .expect("learner");
    (td3, layout)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("learner");
    for case in &CASES {
        let replay = buffer(case, 100_000);
        let (mut td3, layout) = learner(case);
        let mut rng = seed::rng(3);
        let mut batch = Batch::default();
        replay.sample(BATCH, &mut rng, &mut batch);
        group.bench_function(format!("critic_step/{}", case.name), |b| {
            b.iter(|| black_box(td3.critic_update(&batch, &mut rng)))
        });
        let mut theta = init_genome(&layout, &PolicyConfig::default(), &mut rng);
        let mut adam = Adam::new(theta.len(), 1e-3);
        let mut scratch = PgScratch::default();
        let one = td3.pg_batches(batch.obs.clone()).expect("one minibatch");
        group.bench_function(format!("pg_step/{}", case.name), |b| {
            b.iter(|| black_box(td3.pg_step(&mut theta, &mut adam, &one, 0, &mut scratch)))
        });
        group.sample_size(10);
        group.bench_function(format!("train_300/{}", case.name), |b| {
            b.iter(|| black_box(td3.train(&replay, &mut rng)))
        });
        let parent = td3.greedy().to_vec();
        let mut batches = PgBatches::default();
        td3.sample_pg_batches(&replay, &mut rng, &mut batches);
        group.bench_function(format!("pg_offspring/{}", case.name), |b| {
            b.iter(|| black_box(td3.improve(&parent, &batches, &mut scratch)))
        });
        group.sample_size(100);
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
