//! Replays episodes recorded from Gymnasium 1.4.0's `CartPole-v1` (float64) and checks that
//! our CartPole reproduces every state, reward, termination and truncation flag.
//!
//! Every episode starts from Gymnasium's recorded reset state (its reset generator is not
//! reproduced) and replays the recorded discrete actions: random actions, 500-step
//! episodes of a linear controller, and both kinds with modified gravity and pole length.
//! States must agree within an absolute `1e-12` in every coordinate after every step.
//!
//! Two fixtures, one per reading of a modified pole length ([`PoleMassLength`]):
//! `cartpole.json` sets Gymnasium's `polemass_length = masspole * l` with the length
//! (`follows_length`), `cartpole_fixed.json` (`scripts/cartpole_fixed_fixture.py`) only
//! assigns `env.unwrapped.length = l`, leaving `polemass_length` at 0.05 (`fixed`).

mod support;

use elites_common::env::cart_pole::{
    self, CartPole, Physics, PoleMassLength, Push, THETA_THRESHOLD_RADIANS, X_THRESHOLD,
};
use elites_common::env::{self, EnvConfig, Environment};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: Versions,
    random_actions: Vec<Episode>,
    long_controller: Vec<Episode>,
    modified: Vec<ModifiedEpisode>,
}

#[derive(Deserialize)]
struct Versions {
    gymnasium: String,
}

#[derive(Deserialize)]
struct Episode {
    seed: u64,
    reset_state: [f64; 4],
    reset_obs_float32: [f64; 4],
    actions: Vec<u8>,
    states: Vec<[f64; 4]>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    steps: usize,
    params: Params,
}

#[derive(Deserialize)]
struct ModifiedEpisode {
    g: f64,
    l: f64,
    kind: String,
    #[serde(flatten)]
    episode: Episode,
}

#[derive(Deserialize)]
struct Params {
    gravity: f64,
    masscart: f64,
    masspole: f64,
    total_mass: f64,
    length: f64,
    polemass_length: f64,
    force_mag: f64,
    tau: f64,
    kinematics_integrator: String,
    theta_threshold_radians: f64,
    x_threshold: f64,
}

/// Absolute tolerance on every state coordinate.
const TOLERANCE: f64 = 1e-12;

#[derive(Default)]
struct Summary {
    episodes: usize,
    states: usize,
    bit_exact_states: usize,
    max_deviation: f64,
}

/// Replays `episode` with `physics`, through both [`CartPole::push`] and the
/// [`Environment`] interface (policy output `+1` for action 1, `-1` for action 0).
fn replay(label: &str, episode: &Episode, physics: Physics, summary: &mut Summary) {
    let n = episode.steps;
    assert!(n > 0 && n <= 500, "{label}");
    assert_eq!(episode.actions.len(), n, "{label}");
    assert_eq!(episode.states.len(), n, "{label}");
    assert_eq!(episode.rewards.len(), n, "{label}");
    assert_eq!(episode.terminated.len(), n, "{label}");
    assert_eq!(episode.truncated.len(), n, "{label}");
    let p = &episode.params;
    assert_eq!(p.gravity, physics.gravity, "{label}");
    assert_eq!(p.length, physics.pole_half_length, "{label}");
    let polemass_length = match physics.pole_mass_length {
        PoleMassLength::FollowsLength => p.masspole * p.length,
        PoleMassLength::Fixed => 0.05,
    };
    assert_eq!(p.polemass_length, polemass_length, "{label}");
    assert_eq!(
        physics.pole_mass_length.polemass_length(p.length),
        p.polemass_length,
        "{label}"
    );
    assert_eq!(
        (p.masscart, p.masspole, p.total_mass, p.force_mag, p.tau),
        (1.0, 0.1, 1.1, 10.0, 0.02),
        "{label}"
    );
    assert_eq!(p.kinematics_integrator, "euler", "{label}");
    assert_eq!(
        p.theta_threshold_radians, THETA_THRESHOLD_RADIANS,
        "{label}"
    );
    assert_eq!(p.x_threshold, X_THRESHOLD, "{label}");

    let mut direct = CartPole::new(cart_pole::DEFAULT_EPISODE_LENGTH, physics).unwrap();
    let mut through_trait = direct.clone();
    direct.set_state(episode.reset_state);
    through_trait.set_state(episode.reset_state);
    let mut obs = [0.0f32; 4];
    direct.observe(&mut obs);
    assert_eq!(obs.map(f64::from), episode.reset_obs_float32, "{label}");

    for t in 0..n {
        let push = match episode.actions[t] {
            0 => Push::Left,
            1 => Push::Right,
            other => panic!("{label} step {t}: action {other}"),
        };
        assert_eq!(push.index(), episode.actions[t]);
        let step = direct.push(push);
        let output = if push == Push::Right { 1.0 } else { -1.0 };
        let trait_step = through_trait.step(&[output], &mut obs);

        let ours = direct.state();
        let want = episode.states[t];
        for k in 0..4 {
            let deviation = (ours[k] - want[k]).abs();
            assert!(
                deviation <= TOLERANCE,
                "{label} step {t} coordinate {k}: ours {ours:?}, Gymnasium {want:?}"
            );
            summary.max_deviation = summary.max_deviation.max(deviation);
        }
        summary.states += 1;
        if ours.map(f64::to_bits) == want.map(f64::to_bits) {
            summary.bit_exact_states += 1;
        }
        assert_eq!(step.reward, episode.rewards[t], "{label} step {t}");
        assert_eq!(step.terminated, episode.terminated[t], "{label} step {t}");
        assert_eq!(step.truncated, episode.truncated[t], "{label} step {t}");

        assert_eq!(through_trait.state(), ours, "{label} step {t}");
        assert_eq!(obs, ours.map(|v| v as f32), "{label} step {t}");
        assert_eq!(
            f64::from(trait_step.reward),
            step.reward,
            "{label} step {t}"
        );
        assert_eq!(trait_step.done, step.terminated, "{label} step {t}");
    }
    // The episode ends exactly where Gymnasium's does.
    assert!(
        episode.terminated[n - 1] || episode.truncated[n - 1],
        "{label}"
    );
    summary.episodes += 1;
}

/// The linear rule that produced the controller episodes' actions.
fn controller(state: [f64; 4]) -> u8 {
    let [x, x_dot, theta, theta_dot] = state;
    u8::from(theta + 0.3 * theta_dot + 0.01 * x + 0.05 * x_dot > 0.0)
}

fn assert_controller_actions(label: &str, episode: &Episode) {
    let mut state = episode.reset_state;
    for (t, &action) in episode.actions.iter().enumerate() {
        assert_eq!(controller(state), action, "{label} step {t}");
        state = episode.states[t];
    }
}

/// Replays an episode of modified gravity and pole length with the `reading` its fixture
/// was made with, after checking that a run config reaches the same physics.
fn replay_modified(m: &ModifiedEpisode, reading: PoleMassLength, summary: &mut Summary) {
    let label = format!(
        "modified ({}) g {} l {} {} seed {}",
        reading.as_str(),
        m.g,
        m.l,
        m.kind,
        m.episode.seed
    );
    // The thesis grid (Definition 24): g_i = 5i - 2.5, l_j = 0.5j - 0.25, with l_j
    // taken as Gymnasium's `length`, the half length of the pole.
    let i = (m.g + 2.5) / 5.0;
    let j = (m.l + 0.25) / 0.5;
    assert!(i.fract() == 0.0 && (1.0..=20.0).contains(&i), "{label}");
    assert!(j.fract() == 0.0 && (1.0..=20.0).contains(&j), "{label}");
    let physics = Physics {
        gravity: m.g,
        pole_half_length: m.l,
        pole_mass_length: reading,
    };
    // The run config reaches the same physics.
    let built = env::make(&EnvConfig {
        name: cart_pole::NAME.into(),
        gravity: Some(m.g),
        pole_half_length: Some(m.l),
        pole_mass_length: Some(reading),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(built.name(), cart_pole::NAME);
    match m.kind.as_str() {
        "random_actions" => {}
        "controller_actions" => {
            assert_eq!(m.episode.steps, 500, "{label}");
            assert_controller_actions(&label, &m.episode);
        }
        other => panic!("{label}: unknown kind {other}"),
    }
    replay(&label, &m.episode, physics, summary);
}

/// The largest deviation from the recorded states of `episode` replayed with `physics`,
/// over its steps or until the termination flags disagree (`f64::INFINITY` then).
fn deviation(episode: &Episode, physics: Physics) -> f64 {
    let mut env = CartPole::new(cart_pole::DEFAULT_EPISODE_LENGTH, physics).unwrap();
    env.set_state(episode.reset_state);
    let mut max = 0.0f64;
    for (t, &action) in episode.actions.iter().enumerate() {
        let push = if action == 1 { Push::Right } else { Push::Left };
        let step = env.push(push);
        if step.terminated != episode.terminated[t] {
            return f64::INFINITY;
        }
        for (a, b) in env.state().iter().zip(&episode.states[t]) {
            max = max.max((a - b).abs());
        }
    }
    max
}

#[test]
fn replays_every_gymnasium_episode() {
    let fixture: Fixture = support::fixture("cartpole.json");
    assert_eq!(fixture.versions.gymnasium, "1.4.0", "{}", fixture.about);
    assert!(!fixture.random_actions.is_empty());
    assert!(!fixture.long_controller.is_empty());
    assert!(!fixture.modified.is_empty());
    let mut summary = Summary::default();

    for e in &fixture.random_actions {
        replay(
            &format!("random seed {}", e.seed),
            e,
            Physics::default(),
            &mut summary,
        );
    }
    for e in &fixture.long_controller {
        let label = format!("controller seed {}", e.seed);
        assert_eq!(e.steps, 500, "{label}");
        assert_controller_actions(&label, e);
        replay(&label, e, Physics::default(), &mut summary);
    }
    for m in &fixture.modified {
        replay_modified(m, PoleMassLength::FollowsLength, &mut summary);
    }

    assert_eq!(
        summary.episodes,
        fixture.random_actions.len() + fixture.long_controller.len() + fixture.modified.len()
    );
    println!(
        "{} episodes, {} states: max absolute deviation {:e}, {} states bit-exact",
        summary.episodes, summary.states, summary.max_deviation, summary.bit_exact_states
    );
}

/// The episodes of `env.unwrapped.length = l` alone (`polemass_length` left at 0.05), the
/// `fixed` reading; the `follows_length` reading does not reproduce them, nor the `fixed`
/// reading those of `cartpole.json`.
#[derive(Deserialize)]
struct FixedFixture {
    about: String,
    reading: String,
    versions: Versions,
    modified: Vec<ModifiedEpisode>,
}

#[test]
fn replays_gymnasium_episodes_of_a_fixed_polemass_length() {
    let fixture: FixedFixture = support::fixture("cartpole_fixed.json");
    assert_eq!(fixture.versions.gymnasium, "1.4.0", "{}", fixture.about);
    assert_eq!(fixture.reading, PoleMassLength::Fixed.as_str());
    support::assert_about(
        &fixture.about,
        &[
            "env.unwrapped.length = l",
            "polemass_length stays masspole*0.5 = 0.05",
        ],
    );
    assert!(fixture.modified.len() >= 12);
    let mut summary = Summary::default();
    let mut lengths = std::collections::BTreeSet::new();
    for m in &fixture.modified {
        assert_ne!(m.l, cart_pole::DEFAULT_POLE_HALF_LENGTH);
        lengths.insert(m.l.to_bits());
        replay_modified(m, PoleMassLength::Fixed, &mut summary);
    }
    assert!(lengths.len() >= 3);
    assert_eq!(summary.episodes, fixture.modified.len());
    println!(
        "fixed: {} episodes, {} states: max absolute deviation {:e}, {} states bit-exact",
        summary.episodes, summary.states, summary.max_deviation, summary.bit_exact_states
    );

    // The readings are told apart: each fixture's controller episodes (500 steps) are far
    // from the other reading.
    let follows: Fixture = support::fixture("cartpole.json");
    for (episodes, wrong) in [
        (&fixture.modified, PoleMassLength::FollowsLength),
        (&follows.modified, PoleMassLength::Fixed),
    ] {
        for m in episodes.iter().filter(|m| m.kind == "controller_actions") {
            let physics = Physics {
                gravity: m.g,
                pole_half_length: m.l,
                pole_mass_length: wrong,
            };
            let d = deviation(&m.episode, physics);
            assert!(
                d > 1e-6,
                "g {} l {} under {}: {d:e}",
                m.g,
                m.l,
                wrong.as_str()
            );
        }
    }
}
