//! Tests of the ant: settling, ranges under random torques, reproducibility, reset pose,
//! walls, the speed cap, task observations and rewards, and the contact block.

use super::*;
use crate::seed;
use rand::Rng;

fn ant(task: Task) -> Ant {
    Ant::new(task, "ant", task.default_episode_length(), physics(), false)
}

/// Plays up to `steps` steps from reset `seed`, `act` choosing each action; returns the
/// observations after each step, the per-step feet contacts and the number of steps.
fn play(
    env: &mut Ant,
    seed: u64,
    steps: usize,
    mut act: impl FnMut(&mut [f32]),
) -> (Vec<Vec<f32>>, Vec<[f32; 4]>, Vec<Step>) {
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    let (mut trace, mut feet, mut out) = (vec![obs.clone()], Vec::new(), Vec::new());
    let mut a = [0.0; ACTIONS];
    for _ in 0..steps {
        act(&mut a);
        let step = env.step(&a, &mut obs);
        let mut f = [0.0; 4];
        env.feet_contact(&mut f);
        trace.push(obs.clone());
        feet.push(f);
        out.push(step);
        if step.done {
            break;
        }
    }
    (trace, feet, out)
}

#[test]
fn zero_action_ant_settles_and_stays_healthy_for_a_full_episode() {
    let mut env = ant(Task::Uni);
    for seed in [0, 1, 2] {
        let (trace, feet, steps) = play(&mut env, seed, 1000, |a| a.fill(0.0));
        assert_eq!(steps.len(), 1000, "seed {seed}: the ant fell");
        assert!(steps.iter().all(|s| !s.done));
        for obs in &trace {
            assert!((0.2..=1.0).contains(&obs[0]), "torso height {}", obs[0]);
        }
        // Settled: the torso is (nearly) at rest, all four feet on the ground.
        let last = trace.last().unwrap();
        let speed = last[13..16].iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!(
            speed < 0.05,
            "seed {seed}: torso still moves at {speed} m/s"
        );
        for f in &feet[900..] {
            assert_eq!(
                *f, [1.0; 4],
                "seed {seed}: a resting foot is not in contact"
            );
        }
        // Standing still earns the healthy reward, minus almost nothing.
        let r = steps.last().unwrap().reward;
        assert!((r - 1.0).abs() < 0.05, "reward {r}");
    }
}

#[test]
fn random_actions_keep_height_rotation_and_joints_in_range() {
    let mut env = ant(Task::Uni);
    for seed in 0..4u64 {
        let mut rng = seed::rng(100 + seed);
        let (trace, feet, steps) = play(&mut env, seed, 400, |a| {
            a.iter_mut().for_each(|x| *x = rng.random_range(-1.0..=1.0));
        });
        for (t, obs) in trace.iter().enumerate() {
            assert!(obs.iter().all(|v| v.is_finite()), "step {t}: {obs:?}");
            let norm = obs[1..5].iter().map(|q| q * q).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-4, "quaternion norm {norm}");
            let done = t > 0 && steps[t - 1].done;
            if !done {
                assert!((0.2..=1.0).contains(&obs[0]), "torso height {}", obs[0]);
            }
            for j in 0..ACTIONS {
                let [low, high] = hinge_limits(j);
                // Rapier's limits are hard constraints solved with a finite number of
                // iterations; under full random torques they give way by a few degrees.
                let slack = 0.15;
                let angle = obs[5 + j];
                assert!(
                    (low - slack..=high + slack).contains(&angle),
                    "seed {seed} step {t}: joint {j} at {angle} outside [{low}, {high}]"
                );
            }
        }
        assert!(feet.iter().flatten().all(|&f| f == 0.0 || f == 1.0));
        // A random gait lifts feet now and then.
        assert!(feet.iter().flatten().any(|&f| f == 0.0));
    }
}

#[test]
fn episodes_are_reproducible_and_reset_restores_the_world() {
    let mut env = ant(Task::Trap);
    let mut rng = seed::rng(7);
    let actions: Vec<f32> = (0..200 * ACTIONS)
        .map(|_| rng.random_range(-1.0..=1.0))
        .collect();
    let run = |env: &mut Ant, seed| {
        let mut i = 0;
        play(env, seed, 200, |a| {
            a.copy_from_slice(&actions[i..i + ACTIONS]);
            i += ACTIONS;
        })
    };
    let first = run(&mut env, 5);
    let other = run(&mut env, 6);
    assert_ne!(first.0, other.0);
    let again = run(&mut env, 5);
    assert_eq!(first.0, again.0);
    assert_eq!(first.1, again.1);
    let mut fresh = ant(Task::Trap);
    let fresh = run(&mut fresh, 5);
    let bits =
        |t: &Vec<Vec<f32>>| -> Vec<u32> { t.iter().flatten().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&first.0), bits(&fresh.0));
}

#[test]
fn reset_pose_is_the_middle_of_the_limits_with_noise() {
    let mut env = ant(Task::Uni);
    let mut obs = vec![0.0; OBS];
    env.reset(3, &mut obs);
    assert_eq!(&obs[1..5], &[1.0, 0.0, 0.0, 0.0]);
    let defaults = default_angles();
    for j in 0..ACTIONS {
        let noise = obs[5 + j] - defaults[j];
        assert!(noise.abs() <= RESET_NOISE + 1e-5, "joint {j}: {noise}");
        assert!(obs[19 + j].abs() <= RESET_NOISE + 1e-5);
    }
    assert_eq!(defaults[1], 50f32.to_radians());
    assert_eq!(defaults[3], -50f32.to_radians());
    // Standing on its feet: the lowest point (a foot) touches the ground.
    let foot_lowest = [2, 4, 6, 8]
        .iter()
        .map(|&f| env.body.body(f).position().transform_point(Vector::ZERO).z)
        .fold(f32::INFINITY, f32::min);
    // The feet are the far ends of the lower links, 0.2√2 from their centres.
    assert!(obs[0] > 0.4 && obs[0] < 0.7, "torso height {}", obs[0]);
    assert!(foot_lowest > 0.0);
}

/// Pushes the ant with a constant force on the torso, from `start`, and returns the
/// largest torso `x` reached.
fn push(task: Task, start: [f32; 2], force: Vector, steps: usize) -> f32 {
    push_and_watch(ant(task), start, force, steps, |_, _| {})
}

/// [`push`] of `env`, calling `watch` with the environment and the observation after
/// every step.
fn push_and_watch(
    mut env: Ant,
    start: [f32; 2],
    force: Vector,
    steps: usize,
    mut watch: impl FnMut(&Ant, &[f32]),
) -> f32 {
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(0, &mut obs);
    env.body.reset(
        Pose::translation(start[0], start[1], 0.0),
        &default_angles(),
        &[0.0; ACTIONS],
        Some(0.0),
    );
    env.body.add_force(TORSO, force);
    let mut max_x = f32::NEG_INFINITY;
    for _ in 0..steps {
        env.step(&[0.0; ACTIONS], &mut obs);
        watch(&env, &obs);
        max_x = max_x.max(env.torso_position().x);
    }
    max_x
}

fn with_contacts(task: Task) -> Ant {
    Ant::new(task, "ant", task.default_episode_length(), physics(), true)
}

#[test]
fn contact_block_gives_the_thesis_dimensions() {
    for (task, plain, with) in [
        (Task::Uni, 27, 87),
        (Task::Omni, 27, 87),
        (Task::Trap, 29, 95),
        (Task::Maze, 29, 101),
    ] {
        assert_eq!(ant(task).obs_dim(), plain, "{task:?}");
        assert_eq!(with_contacts(task).obs_dim(), with, "{task:?}");
    }
}

/// The linear (`false`) or angular (`true`) change of brax body `i` in an observation
/// of `env` with contacts.
fn block(env: &Ant, obs: &[f32], angular: bool, i: usize) -> [f32; 3] {
    let start = env.obs_dim() - ant(env.task()).obs_dim();
    let n = start / 6;
    let at = obs.len() - 6 * n + if angular { 3 * n } else { 0 } + 3 * i;
    [obs[at], obs[at + 1], obs[at + 2]]
}

#[test]
fn resting_feet_report_bounded_contacts_and_the_air_reports_none() {
    let mut env = with_contacts(Task::Uni);
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(4, &mut obs);
    assert!(obs[OBS..].iter().all(|&v| v == 0.0), "{:?}", &obs[OBS..]);
    for _ in 0..100 {
        env.step(&[0.0; ACTIONS], &mut obs);
    }
    assert!(obs[OBS..].iter().all(|v| (-1.0..=1.0).contains(v)));
    for foot in [2, 4, 6, 8] {
        let [x, y, z] = block(&env, &obs, false, foot);
        // The ground holds the foot up: an upward change, with little sideways.
        assert!(z > 0.05, "foot body {foot}: {x} {y} {z}");
        assert!(x.abs() < z && y.abs() < z, "foot body {foot}: {x} {y} {z}");
        assert!(block(&env, &obs, true, foot).iter().any(|&w| w != 0.0));
    }
    // The torso and the upper links touch nothing; brax's ground is a one-way plane.
    for i in [0, 1, 3, 5, 7, 9] {
        assert_eq!(block(&env, &obs, false, i), [0.0; 3], "body {i}");
        assert_eq!(block(&env, &obs, true, i), [0.0; 3], "body {i}");
    }
    // The first 27 values are the observation without contacts.
    let mut plain = ant(Task::Uni);
    let mut plain_obs = vec![0.0; OBS];
    plain.reset(4, &mut plain_obs);
    for _ in 0..100 {
        plain.step(&[0.0; ACTIONS], &mut plain_obs);
    }
    assert_eq!(plain_obs[..], obs[..OBS]);

    // Thrown upwards, the ant is in the air: no contact at all.
    env.reset(4, &mut obs);
    env.body.add_force(TORSO, Vector::new(0.0, 0.0, 8000.0));
    env.step(&[0.0; ACTIONS], &mut obs);
    env.step(&[0.0; ACTIONS], &mut obs);
    assert!(env.torso_position().z > 1.0);
    assert!(obs[OBS..].iter().all(|&v| v == 0.0), "{:?}", &obs[OBS..]);
}

#[test]
fn the_trap_records_the_push_of_the_torso_against_it() {
    let env = with_contacts(Task::Trap);
    let (mut trap_seen, mut torso_seen) = (false, false);
    push_and_watch(
        env,
        [9.0, 0.0],
        Vector::new(300.0, 0.0, 0.0),
        200,
        |env, obs| {
            assert!(obs[2 + OBS..].iter().all(|v| (-1.0..=1.0).contains(v)));
            // brax's trap (body 10) records minus the change it made to the ant,
            // divided by the ant body's mass.
            let trap = env.contact_change(10).linear;
            let torso = env.contact_change(TORSO).linear;
            if trap.x > 0.0 {
                trap_seen = true;
                torso_seen |= torso.x < 0.0;
            }
            assert_eq!(block(env, obs, false, 10)[0], trap.x.clamp(-1.0, 1.0));
            // brax's trap inertia 10⁴ makes its angular change small.
            let w = env.contact_change(10).angular;
            assert!(w.length() <= 20.0 * 12.0 * trap.length() / 1e4 + 1e-6);
        },
    );
    assert!(trap_seen && torso_seen);
}

#[test]
fn trap_front_wall_stops_the_torso() {
    // Free ground: the same push carries the ant far beyond the wall's place.
    assert!(push(Task::Uni, [9.0, 0.0], Vector::new(300.0, 0.0, 0.0), 200) > 14.0);
    let max_x = push(Task::Trap, [9.0, 0.0], Vector::new(300.0, 0.0, 0.0), 200);
    assert!(max_x < 11.5, "the torso reached x = {max_x}");
    assert!(max_x > 10.5, "the push did not reach the wall: {max_x}");
}

#[test]
fn rapier_caps_the_torso_speed_that_bounds_the_rewards() {
    for task in [Task::Uni, Task::Maze] {
        let mut env = Ant::new(task, "ant", 30, physics(), false);
        let mut obs = vec![0.0; env.obs_dim()];
        env.reset(0, &mut obs);
        // 10⁹ N on a 10 kg torso: far beyond 400 m/s within one substep.
        env.body.add_force(TORSO, Vector::new(1e9, 0.0, 0.0));
        let (reach, step) = env.motion();
        let (low, high) = env.reward_bounds();
        let mut fastest = 0.0f32;
        for _ in 0..30 {
            let before = env.torso_position();
            let s = env.step(&[1.0; ACTIONS], &mut obs);
            let d = env.torso_position() - before;
            for c in [d.x, d.y, d.z] {
                assert!(f64::from(c.abs()) <= step, "{c} > {step}");
            }
            fastest = fastest.max(d.x.abs());
            assert!(
                low <= s.reward && s.reward <= high,
                "{low} {} {high}",
                s.reward
            );
        }
        let p = env.torso_position();
        assert!(f64::from(p.x.abs()) <= reach, "{} > {reach}", p.x);
        // The cap is what binds: the torso moves at nearly 400 m/s.
        assert!(fastest > 0.9 * 400.0 * DT, "{fastest}");
        let (mut lo, mut hi) = (vec![0.0; env.obs_dim()], vec![0.0; env.obs_dim()]);
        env.observation_bounds(&mut lo, &mut hi);
        let inside = obs.iter().zip(lo.iter().zip(&hi));
        for (i, (v, (l, h))) in inside.enumerate() {
            // The height is bounded for played episodes only, which end when it leaves
            // its range.
            if i != env.obs_dim() - OBS {
                assert!(l <= v && v <= h, "{i}: {v} outside [{l}, {h}]");
            }
        }
    }
}

#[test]
fn maze_walls_stop_the_torso() {
    // The inner wall along y at x = 20 (from y = -4.5 to 19.5) blocks the way east.
    let max_x = push(Task::Maze, [17.0, 0.0], Vector::new(300.0, 0.0, 0.0), 200);
    assert!(max_x < 19.5, "the torso reached x = {max_x}");
    assert!(max_x > 18.5, "the push did not reach the wall: {max_x}");
}

#[test]
fn task_observations_rewards_and_bounds() {
    let mut obs = vec![0.0; 29];
    let mut trap = ant(Task::Trap);
    assert_eq!(trap.obs_dim(), 29);
    trap.reset(0, &mut obs);
    assert_eq!(obs[0], -1.0);
    assert_eq!(obs[1], 0.0);
    assert_eq!(trap.position_bounds(), Some(([0.0, -8.0], [30.0, 8.0])));
    let mut maze = ant(Task::Maze);
    assert_eq!(maze.episode_length(), 3000);
    maze.reset(0, &mut obs);
    assert!((obs[0] + 17.5 / 22.5).abs() < 1e-6 && (obs[1] + 17.5 / 22.5).abs() < 1e-6);
    let step = maze.step(&[0.0; ACTIONS], &mut obs);
    let [x, y] = maze.position().unwrap();
    let distance = ((x - 35.0).powi(2) + y * y).sqrt();
    assert!((step.reward + distance).abs() < 1e-5);
    let mut obs = vec![0.0; OBS];
    let mut omni = ant(Task::Omni);
    omni.reset(0, &mut obs);
    let step = omni.step(&[0.5; ACTIONS], &mut obs);
    // No forward term: healthy reward minus the control cost (and a tiny contact cost).
    assert!(
        (step.reward - (1.0 - 0.5 * 8.0 * 0.25)).abs() < 0.02,
        "{}",
        step.reward
    );
    assert_eq!(omni.position_bounds(), Some(([-30.0, -30.0], [30.0, 30.0])));
    assert_eq!(omni.feet(), 4);
}
