use super::*;
use crate::rl::transition::TransitionLayout;
use crate::seed;

fn random(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

/// Relative error with a small absolute floor for gradients that are nearly zero.
fn close(analytic: f32, numeric: f64) -> bool {
    let a = f64::from(analytic);
    (a - numeric).abs() <= 1e-3 * a.abs().max(numeric.abs()) + 2e-5
}

/// Central finite difference of `f` in coordinate `i` of `x`.
fn central(x: &[f32], i: usize, h: f32, f: &dyn Fn(&[f32]) -> f64) -> f64 {
    let (mut p, mut m) = (x.to_vec(), x.to_vec());
    p[i] += h;
    m[i] -= h;
    (f(&p) - f(&m)) / (f64::from(p[i]) - f64::from(m[i]))
}

fn setup(seed: u64) -> (Mlp, Mlp, Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut rng = seed::rng(seed);
    let layout = MlpLayout::new(3, &[6, 5], 2).unwrap();
    let config = Td3Config::default();
    let (actor, critic) = networks(&layout, &config).unwrap();
    let jitter = |v: Vec<f32>, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f32> {
        v.into_iter()
            .map(|x| x + rng.random_range(-0.3..0.3))
            .collect()
    };
    let init = PolicyConfig::default();
    let theta = init_genome(actor.layout(), &init, &mut rng);
    let theta = jitter(theta, &mut rng);
    let psi = init_genome(critic.layout(), &init, &mut rng);
    let psi = jitter(psi, &mut rng);
    let obs = random(9 * 3, &mut rng);
    (actor, critic, theta, psi, obs)
}

#[test]
fn critic_loss_gradient_matches_finite_differences() {
    let (_, critic, _, psi, _) = setup(1);
    let mut rng = seed::rng(2);
    let b = 9;
    let sa = random(b * 5, &mut rng);
    let y = random(b, &mut rng);
    let mut cache = critic.cache(b);
    let mut d_q = Vec::new();
    let mut grad = vec![0.0; psi.len()];
    let loss = critic_loss_grad(&critic, &psi, &sa, &y, &mut cache, &mut d_q, &mut grad);
    let f = |p: &[f32]| {
        let mut c = critic.cache(b);
        let q = critic.forward(p, &sa, b, &mut c);
        q.iter()
            .zip(&y)
            .map(|(&q, &y)| (f64::from(q) - f64::from(y)).powi(2))
            .sum::<f64>()
            / b as f64
    };
    assert!((loss - f(&psi)).abs() < 1e-9);
    for (i, &g) in grad.iter().enumerate() {
        let n = central(&psi, i, 1e-3, &f);
        assert!(close(g, n), "critic param {i}: {g} vs {n}");
    }
}

#[test]
fn actor_loss_gradient_matches_finite_differences() {
    let (actor, critic, theta, psi, obs) = setup(3);
    let mut scratch = PgScratch::default();
    let loss = actor_loss_grad(&actor, &critic, &theta, &psi, &obs, None, &mut scratch);
    let f = |t: &[f32]| {
        let mut s = PgScratch::default();
        actor_loss_grad(&actor, &critic, t, &psi, &obs, None, &mut s)
    };
    assert!((loss - f(&theta)).abs() < 1e-9);
    for (i, &g) in scratch.grad.iter().enumerate() {
        let n = central(&theta, i, 1e-3, &f);
        assert!(close(g, n), "actor param {i}: {g} vs {n}");
    }
}

/// The critic's first layer split into the states' shared pre-activation and the
/// actions gives the loss and gradient of the whole forward pass, bit for bit.
#[test]
fn precomputed_state_pre_activation_changes_no_bit() {
    let (actor, critic, theta, psi, obs) = setup(3);
    let b = obs.len() / actor.input_dim();
    let (mut whole, mut split) = (PgScratch::default(), PgScratch::default());
    let mut pre = Vec::new();
    critic.head(
        &psi,
        &obs,
        actor.input_dim(),
        b,
        &mut Cache::default(),
        &mut pre,
    );
    let l1 = actor_loss_grad(&actor, &critic, &theta, &psi, &obs, None, &mut whole);
    let l2 = actor_loss_grad(&actor, &critic, &theta, &psi, &obs, Some(&pre), &mut split);
    assert_eq!(l1.to_bits(), l2.to_bits());
    assert_eq!(whole.grad, split.grad);
    // And against the critic on the concatenated input (the definition).
    let (od, ad) = (actor.input_dim(), actor.output_dim());
    let a = actor.forward(&theta, &obs, b, &mut actor.cache(b)).to_vec();
    let sa: Vec<f32> = (0..b)
        .flat_map(|r| {
            obs[r * od..(r + 1) * od]
                .iter()
                .chain(&a[r * ad..(r + 1) * ad])
        })
        .copied()
        .collect();
    let mut cache = critic.cache(b);
    let q = critic.forward(&psi, &sa, b, &mut cache).to_vec();
    let loss = -q.iter().map(|&v| f64::from(v)).sum::<f64>() / b as f64;
    assert_eq!(loss.to_bits(), l1.to_bits());
    let mut d_sa = vec![0.0f32; sa.len()];
    critic.backward(
        &psi,
        &mut cache,
        &vec![-1.0 / b as f32; b],
        None,
        Some(&mut d_sa),
    );
    let d_a: Vec<f32> = (0..b)
        .flat_map(|r| d_sa[r * (od + ad) + od..(r + 1) * (od + ad)].to_vec())
        .collect();
    assert_eq!(d_a, split.d_a);
}

#[test]
fn targets_take_the_smaller_twin_and_stop_at_terminals() {
    let (_, critic, _, psi1, _) = setup(4);
    let (_, _, _, psi2, _) = setup(5);
    let mut rng = seed::rng(6);
    let b = 6;
    let next_sa = random(b * 5, &mut rng);
    let rewards = random(b, &mut rng);
    let not_terminal = vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
    let mut cache = critic.cache(b);
    let mut y = Vec::new();
    let inputs = TargetInputs {
        next_sa: &next_sa,
        rewards: &rewards,
        not_terminal: &not_terminal,
    };
    targets(&critic, [&psi1, &psi2], &inputs, 0.9, &mut cache, &mut y);
    let q1 = critic.forward(&psi1, &next_sa, b, &mut cache).to_vec();
    let q2 = critic.forward(&psi2, &next_sa, b, &mut cache).to_vec();
    for r in 0..b {
        let want = rewards[r] + 0.9 * not_terminal[r] * q1[r].min(q2[r]);
        assert_eq!(y[r], want);
    }
    assert_eq!(y[1], rewards[1]);
}

/// A one-step bandit: state `s` uniform in [-1, 1], reward `-(a - a*(s))^2` with
/// `a*(s) = 0.5 s + 0.2`, every step terminal. TD3 must find `a*`.
fn bandit_buffer(rows: usize, seed: u64) -> ReplayBuffer {
    let layout = TransitionLayout::new(1, 1);
    let mut buffer = ReplayBuffer::new(layout, rows, &[-1.0], &[1.0]).unwrap();
    let mut rng = seed::rng(seed);
    let mut data = Vec::with_capacity(rows * layout.width());
    for _ in 0..rows {
        let s: f32 = rng.random_range(-1.0..1.0);
        let a: f32 = rng.random_range(-1.0..1.0);
        let r = -(a - optimal(s)).powi(2);
        data.extend_from_slice(&[s, a, r, 0.0, 1.0]);
    }
    buffer.push(&data).unwrap();
    buffer
}

fn optimal(s: f32) -> f32 {
    0.5 * s + 0.2
}

fn worst_error(actor: &Mlp, theta: &[f32]) -> f32 {
    let grid: Vec<f32> = (0..21).map(|i| -1.0 + 0.1 * i as f32).collect();
    let mut cache = actor.cache(grid.len());
    let a = actor.forward(theta, &grid, grid.len(), &mut cache);
    grid.iter()
        .zip(a)
        .map(|(&s, &a)| (a - optimal(s)).abs())
        .fold(0.0, f32::max)
}

#[test]
fn greedy_actor_and_offspring_converge_on_a_bandit() {
    let buffer = bandit_buffer(4096, 7);
    let layout = MlpLayout::new(1, &[32, 32], 1).unwrap();
    let config = Td3Config {
        critic_steps: 500,
        pg_steps: 400,
        batch_size: 128,
        critic_lr: 1e-3,
        greedy_lr: 1e-3,
        policy_lr: 1e-3,
        ..Td3Config::default()
    };
    let mut rng = seed::rng(8);
    let mut td3 = Td3::new(&layout, config, &PolicyConfig::default(), &mut rng).unwrap();
    let before = worst_error(td3.actor_network(), td3.greedy());
    let mut stats = TrainStats::default();
    for _ in 0..12 {
        stats = td3.train(&buffer, &mut rng);
    }
    let after = worst_error(td3.actor_network(), td3.greedy());
    // The worst error over the grid settles between 0.05 and 0.1 (the critic's own
    // approximation error), from above 0.2.
    assert!(
        after < 0.1 && after < before / 2.0,
        "greedy actor error {before} -> {after}"
    );
    assert_eq!(stats.critic_steps, 500);
    assert_eq!(stats.actor_steps, 250);
    assert_eq!(td3.state().critic_steps, 6000);
    // Best achievable mean Q is about 0 (reward 0 at the optimum, terminal).
    assert!(stats.mean_q > -0.02 && stats.mean_q < 0.02, "{stats:?}");
    // A random parent improved by policy gradient against the trained critic.
    let parent = init_genome(
        td3.actor_network().layout(),
        &PolicyConfig::default(),
        &mut rng,
    );
    let mut batches = PgBatches::default();
    td3.sample_pg_batches(&buffer, &mut rng, &mut batches);
    assert_eq!((batches.steps(), batches.obs().len()), (400, 400 * 128));
    let child = td3
        .improve(&parent, &batches, &mut PgScratch::default())
        .unwrap();
    let (p, c) = (
        worst_error(td3.actor_network(), &parent),
        worst_error(td3.actor_network(), &child),
    );
    assert!(c < 0.1 && c < p, "offspring error {p} -> {c}");
}

#[test]
fn checkpoints_resume_bit_identically() {
    let buffer = bandit_buffer(512, 9);
    let layout = MlpLayout::new(1, &[8, 8], 1).unwrap();
    let config = Td3Config {
        critic_steps: 7,
        pg_steps: 5,
        batch_size: 16,
        ..Td3Config::default()
    };
    let mut a = Td3::new(
        &layout,
        config.clone(),
        &PolicyConfig::default(),
        &mut seed::rng(1),
    )
    .unwrap();
    a.train(&buffer, &mut seed::rng(2));
    let bytes = a.to_bytes();
    let state = Td3::state_from_bytes(&bytes).unwrap();
    assert_eq!(&state, a.state());
    let mut b = Td3::from_state(&layout, config.clone(), state).unwrap();
    let sa = a.train(&buffer, &mut seed::rng(3));
    let sb = b.train(&buffer, &mut seed::rng(3));
    assert_eq!(sa, sb);
    assert_eq!(a.to_bytes(), b.to_bytes());
    let parent = a.greedy().to_vec();
    let (mut xa, mut xb) = (PgBatches::default(), PgBatches::default());
    a.sample_pg_batches(&buffer, &mut seed::rng(4), &mut xa);
    b.sample_pg_batches(&buffer, &mut seed::rng(4), &mut xb);
    assert_eq!(xa, xb);
    // Several parents minibatch by minibatch: the same offspring as one by one.
    let other = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(5));
    let many = a
        .improve_many(&[&parent, &other], &xa, &mut PgScratch::default())
        .unwrap();
    let one_by_one =
        [&parent, &other].map(|p| a.improve(p, &xa, &mut PgScratch::default()).unwrap());
    assert_eq!(many, one_by_one);
    let ca = a.improve(&parent, &xa, &mut PgScratch::default()).unwrap();
    let cb = b.improve(&parent, &xb, &mut PgScratch::default()).unwrap();
    assert_eq!(ca, cb);
    assert!(a.pg_batches(xa.obs()[1..].to_vec()).is_err());
    assert_eq!(a.pg_batches(xa.obs().to_vec()).unwrap(), xa);
    // Bad checkpoints are refused with a reason.
    assert!(Td3::state_from_bytes(&bytes[..bytes.len() - 1]).is_err());
    assert!(Td3::state_from_bytes(b"garbage!").is_err());
    let other = MlpLayout::new(1, &[4], 1).unwrap();
    let state = Td3::state_from_bytes(&bytes).unwrap();
    assert!(matches!(
        Td3::from_state(&other, config, state),
        Err(Td3Error::Checkpoint(_))
    ));
}

#[test]
fn invalid_hyperparameters_are_named() {
    let bad = Td3Config {
        tau: 1.5,
        ..Td3Config::default()
    };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("tau"), "{err}");
    let bad = Td3Config {
        batch_size: 0,
        ..Td3Config::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("batch_size")
    );
}

#[test]
fn critics_start_from_the_configured_initialisation() {
    let layout = MlpLayout::new(2, &[16, 16], 2).unwrap();
    let policy = PolicyConfig::default();
    // LeCun-uniform: weights within sqrt(3 / fan_in), biases zero.
    let lecun = Td3::new(&layout, Td3Config::default(), &policy, &mut seed::rng(1)).unwrap();
    let critic = lecun.state().critic1.clone();
    assert_eq!(critic.len(), (4 * 16 + 16) + (16 * 16 + 16) + (16 + 1));
    assert!(
        critic[..64]
            .iter()
            .all(|w| w.abs() <= (3.0f32 / 4.0).sqrt())
    );
    assert!(critic[64..80].iter().all(|&b| b == 0.0));
    // Normal: every parameter N(0, std), biases included.
    let config = Td3Config {
        critic_init: Init::Normal,
        critic_init_std: 2.0,
        ..Td3Config::default()
    };
    let normal = Td3::new(&layout, config, &policy, &mut seed::rng(1)).unwrap();
    for critic in [&normal.state().critic1, &normal.state().critic2] {
        let n = critic.len() as f64;
        let mean = critic.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = critic
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(
            mean.abs() < 0.3 && (var.sqrt() - 2.0).abs() < 0.3,
            "{mean} {var}"
        );
        assert!(critic[64..80].iter().all(|&b| b != 0.0));
    }
    assert_ne!(normal.state().critic1, normal.state().critic2);
    // Targets start as copies.
    assert_eq!(lecun.state().critic1_target, lecun.state().critic1);
    let bad = Td3Config {
        critic_init_std: 0.0,
        ..Td3Config::default()
    };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("critic_init_std"), "{err}");
}
