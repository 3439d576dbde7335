//! Replays trajectories recorded from QDax 0.5.0's PointMaze (jax, float32) and checks that
//! our PointMaze reproduces every position, reward and done flag.

mod support;

use elites_common::env::{Environment, PointMaze};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: Versions,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Versions {
    qdax: String,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    start: [f32; 2],
    actions: Vec<[f32; 2]>,
    positions: Vec<[f32; 2]>,
    rewards: Vec<f32>,
    dones: Vec<f32>,
}

const TOLERANCE: f32 = 1e-5;

fn fixture() -> Fixture {
    support::fixture("pointmaze_qdax.json")
}

#[test]
fn replays_every_qdax_case() {
    let fixture = fixture();
    assert_eq!(fixture.versions.qdax, "0.5.0", "{}", fixture.about);
    assert!(!fixture.cases.is_empty());
    let mut env = PointMaze::new(200);
    let mut obs = [0.0f32; 2];
    let mut steps = 0;
    let mut max_position_error = 0.0f32;
    let mut max_reward_error = 0.0f32;
    for case in &fixture.cases {
        let n = case.actions.len();
        assert!(n > 0, "{}", case.name);
        assert_eq!(case.positions.len(), n, "{}", case.name);
        assert_eq!(case.rewards.len(), n, "{}", case.name);
        assert_eq!(case.dones.len(), n, "{}", case.name);
        env.set_position(case.start);
        for t in 0..n {
            let step = env.step(&case.actions[t], &mut obs);
            let want = case.positions[t];
            for k in 0..2 {
                assert!(
                    (obs[k] - want[k]).abs() <= TOLERANCE,
                    "case {} step {t} coordinate {k}: ours {:?}, QDax {:?} (from {:?}, action {:?})",
                    case.name,
                    obs,
                    want,
                    if t == 0 {
                        case.start
                    } else {
                        case.positions[t - 1]
                    },
                    case.actions[t],
                );
            }
            assert_eq!(env.position(), Some(obs));
            for k in 0..2 {
                max_position_error = max_position_error.max((obs[k] - want[k]).abs());
            }
            max_reward_error = max_reward_error.max((step.reward - case.rewards[t]).abs());
            assert!(
                (step.reward - case.rewards[t]).abs() <= TOLERANCE,
                "case {} step {t}: reward {} vs QDax {}",
                case.name,
                step.reward,
                case.rewards[t]
            );
            assert_eq!(
                step.done,
                case.dones[t] == 1.0,
                "case {} step {t}: done flag",
                case.name
            );
            assert_eq!(env.reached_goal(), Some(step.done));
            steps += 1;
            // QDax keeps stepping after done; so do we.
        }
    }
    assert!(steps >= 1000);
    println!(
        "{steps} steps replayed; max position error {max_position_error:e}, max reward error {max_reward_error:e}"
    );
    // Beyond the tolerance: the arithmetic follows XLA's compiled program (see the
    // `point_maze` module documentation), so every value is reproduced exactly.
    assert_eq!(max_position_error, 0.0);
    assert_eq!(max_reward_error, 0.0);
}

#[test]
fn fixture_covers_walls_goal_and_clamp() {
    let fixture = fixture();
    let names: Vec<&str> = fixture.cases.iter().map(|c| c.name.as_str()).collect();
    for wanted in [
        "up_into_lower_wall",
        "down_onto_upper_wall",
        "reach_goal_zone",
        "clamp_corner",
    ] {
        assert!(names.contains(&wanted), "missing case {wanted}");
    }
    assert!(fixture.cases.iter().any(|c| c.dones.contains(&1.0)));
}
