//! Tests of the environment registry: building, unknown names, parameters and the keys
//! each environment takes.

use super::*;

#[test]
fn registry_builds_known_and_rejects_unknown() {
    let env = make(&EnvConfig::default()).unwrap();
    assert_eq!(env.name(), "point_maze");
    assert_eq!(env.episode_length(), 200);
    let env = make(&EnvConfig {
        episode_length: Some(50),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(env.episode_length(), 50);
    let err = make(&EnvConfig {
        name: "humanoid".into(),
        ..Default::default()
    })
    .err()
    .unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("\"humanoid\"") && msg.contains("point_maze") && msg.contains("ant_maze"),
        "{msg}"
    );
    assert!(
        make(&EnvConfig {
            episode_length: Some(0),
            ..Default::default()
        })
        .is_err()
    );
    for name in names() {
        let env = make(&EnvConfig {
            name: name.to_owned(),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(env.name(), name);
    }
}

#[test]
fn registry_builds_cart_pole_with_physics() {
    let cart = |gravity, pole_half_length| EnvConfig {
        name: "cart_pole".into(),
        gravity,
        pole_half_length,
        ..Default::default()
    };
    let env = make(&cart(None, None)).unwrap();
    assert_eq!((env.obs_dim(), env.action_dim()), (4, 1));
    assert_eq!(env.episode_length(), 500);
    assert_eq!(env.position_bounds(), None);
    make(&cart(Some(17.5), Some(1.25))).unwrap();
    for (config, key) in [
        (cart(Some(-1.0), None), "env.gravity"),
        (cart(Some(f64::NAN), None), "env.gravity"),
        (cart(None, Some(0.0)), "env.pole_half_length"),
        (cart(None, Some(f64::INFINITY)), "env.pole_half_length"),
    ] {
        let err = make(&config).err().unwrap();
        assert_eq!(err.parameter_key(), Some(key));
        let msg = err.to_string();
        assert!(
            msg.starts_with(key) && msg.contains("greater than 0"),
            "{msg}"
        );
    }
}

#[test]
fn cart_pole_pole_mass_length_reading() {
    use cart_pole::PoleMassLength::{Fixed, FollowsLength};
    // The same episode under each reading, through the registry and directly.
    let play = |pole_mass_length| {
        let mut env = make(&EnvConfig {
            name: "cart_pole".into(),
            pole_half_length: Some(1.25),
            pole_mass_length,
            ..Default::default()
        })
        .unwrap();
        let mut obs = [0.0f32; 4];
        env.reset(7, &mut obs);
        for _ in 0..5 {
            env.step(&[1.0], &mut obs);
        }
        obs
    };
    let direct = |reading| {
        let physics = cart_pole::Physics {
            pole_half_length: 1.25,
            pole_mass_length: reading,
            ..Default::default()
        };
        let mut env = CartPole::new(500, physics).unwrap();
        let mut obs = [0.0f32; 4];
        env.reset(7, &mut obs);
        for _ in 0..5 {
            env.step(&[1.0], &mut obs);
        }
        obs
    };
    assert_eq!(play(Some(Fixed)), direct(Fixed));
    assert_eq!(play(Some(FollowsLength)), direct(FollowsLength));
    assert_ne!(play(Some(Fixed)), play(Some(FollowsLength)));
    // Unset is the reading of the builds before the key.
    assert_eq!(play(None), direct(FollowsLength));
    // The key round-trips through JSON; a spec leaves follows_length out, so that it
    // serialises (and hashes) as before the key, and keeps fixed.
    let c = EnvConfig {
        name: "cart_pole".into(),
        pole_mass_length: Some(Fixed),
        ..Default::default()
    };
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(
        json,
        r#"{"name":"cart_pole","episode_length":null,"pole_mass_length":"fixed"}"#
    );
    assert_eq!(serde_json::from_str::<EnvConfig>(&json).unwrap(), c);
    assert_eq!(c.for_spec(), c);
    let follows = EnvConfig {
        pole_mass_length: Some(FollowsLength),
        ..c.clone()
    };
    let json = serde_json::to_string(&follows).unwrap();
    assert!(
        json.contains(r#""pole_mass_length":"follows_length""#),
        "{json}"
    );
    assert_eq!(serde_json::from_str::<EnvConfig>(&json).unwrap(), follows);
    assert_eq!(
        serde_json::to_string(&follows.for_spec()).unwrap(),
        r#"{"name":"cart_pole","episode_length":null}"#
    );
    let err = serde_json::from_str::<EnvConfig>(
        r#"{"name":"cart_pole","pole_mass_length":"recomputed"}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("recomputed") && err.contains("`fixed`") && err.contains("`follows_length`"),
        "{err}"
    );
}

#[test]
fn unsupported_parameters_are_named() {
    for (config, key) in [
        (
            EnvConfig {
                gravity: Some(9.8),
                ..Default::default()
            },
            "env.gravity",
        ),
        (
            EnvConfig {
                pole_half_length: Some(0.5),
                ..Default::default()
            },
            "env.pole_half_length",
        ),
        (
            EnvConfig {
                pole_mass_length: Some(cart_pole::PoleMassLength::Fixed),
                ..Default::default()
            },
            "env.pole_mass_length",
        ),
    ] {
        let err = make(&config).err().unwrap();
        assert_eq!(
            err.to_string(),
            format!("{key} is not a parameter of point_maze")
        );
    }
}

#[test]
fn rapier_environments_take_solver_parameters() {
    let rapier = |name: &str, substeps, solver_iterations| EnvConfig {
        name: name.into(),
        substeps,
        solver_iterations,
        ..Default::default()
    };
    for (name, obs, actions, length) in [
        ("ant", 27, 8, 1000),
        ("ant_uni", 27, 8, 1000),
        ("ant_omni", 27, 8, 1000),
        ("ant_trap", 29, 8, 1000),
        ("ant_maze", 29, 8, 3000),
        ("walker2d_uni", 17, 6, 1000),
    ] {
        let env = make(&rapier(name, Some(3), Some(5))).unwrap();
        assert_eq!(env.name(), name);
        assert_eq!((env.obs_dim(), env.action_dim()), (obs, actions));
        assert_eq!(env.episode_length(), length);
        for (config, key, value) in [
            (rapier(name, Some(0), None), "env.substeps", 0),
            (rapier(name, None, Some(101)), "env.solver_iterations", 101),
        ] {
            let err = make(&config).err().unwrap();
            assert_eq!(
                err.to_string(),
                format!("{key} must be an integer from 1 to 100, got {value}")
            );
        }
        make(&EnvConfig {
            gravity: Some(3.7),
            ..rapier(name, None, None)
        })
        .unwrap();
        let err = make(&EnvConfig {
            gravity: Some(-9.8),
            ..rapier(name, None, None)
        })
        .err()
        .unwrap();
        assert_eq!(err.parameter_key(), Some("env.gravity"));
        let err = make(&EnvConfig {
            maze_size: Some(6),
            ..rapier(name, None, None)
        })
        .err()
        .unwrap();
        assert_eq!(
            err.to_string(),
            format!("env.maze_size is not a parameter of {name}")
        );
    }
    let err = make(&EnvConfig {
        pole_mass_length: Some(cart_pole::PoleMassLength::Fixed),
        ..rapier("walker2d_uni", None, None)
    })
    .err()
    .unwrap();
    assert_eq!(
        err.to_string(),
        "env.pole_mass_length is not a parameter of walker2d_uni"
    );
    let err = make(&rapier("cart_pole", Some(2), None)).err().unwrap();
    assert_eq!(
        err.to_string(),
        "env.substeps is not a parameter of cart_pole"
    );
}

#[test]
fn maze_parameters_are_square_maze_only() {
    let maze = |maze_size, maze_seed| EnvConfig {
        name: "square_maze".into(),
        maze_size,
        maze_seed,
        ..Default::default()
    };
    let env = make(&maze(None, None)).unwrap();
    assert_eq!((env.obs_dim(), env.action_dim()), (2, 2));
    assert_eq!(env.episode_length(), 144);
    assert_eq!(env.position_bounds(), Some(([0.0, 0.0], [6.0, 6.0])));
    let env = make(&maze(Some(10), Some(u64::MAX))).unwrap();
    assert_eq!(env.episode_length(), 400);
    for n in [0, 1, 101] {
        let err = make(&maze(Some(n), None)).err().unwrap();
        assert_eq!(err.parameter_key(), Some("env.maze_size"));
        assert_eq!(
            err.to_string(),
            format!("env.maze_size must be an integer from 2 to 100, got {n}")
        );
    }
    for (config, key) in [
        (
            EnvConfig {
                gravity: Some(9.8),
                ..maze(None, None)
            },
            "env.gravity",
        ),
        (
            EnvConfig {
                pole_half_length: Some(0.5),
                ..maze(Some(8), None)
            },
            "env.pole_half_length",
        ),
        (
            EnvConfig {
                pole_mass_length: Some(cart_pole::PoleMassLength::FollowsLength),
                ..maze(None, None)
            },
            "env.pole_mass_length",
        ),
    ] {
        let err = make(&config).err().unwrap();
        assert_eq!(
            err.to_string(),
            format!("{key} is not a parameter of square_maze")
        );
    }
    for name in ["point_maze", "cart_pole"] {
        for (config, key) in [
            (
                EnvConfig {
                    name: name.into(),
                    maze_size: Some(6),
                    ..Default::default()
                },
                "env.maze_size",
            ),
            (
                EnvConfig {
                    name: name.into(),
                    maze_seed: Some(3),
                    ..Default::default()
                },
                "env.maze_seed",
            ),
        ] {
            let err = make(&config).err().unwrap();
            assert_eq!(err.parameter_key(), Some(key));
            assert_eq!(
                err.to_string(),
                format!("{key} is not a parameter of {name}")
            );
        }
    }
    // Set maze keys round-trip through JSON; unset ones are left out.
    let c = maze(Some(8), Some(u64::MAX));
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(
        json,
        r#"{"name":"square_maze","episode_length":null,"maze_size":8,"maze_seed":18446744073709551615}"#
    );
    assert_eq!(serde_json::from_str::<EnvConfig>(&json).unwrap(), c);
}

#[test]
fn config_serde_defaults_and_rejects_unknown_fields() {
    let c: EnvConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, EnvConfig::default());
    assert!(serde_json::from_str::<EnvConfig>(r#"{"nme":"x"}"#).is_err());
    // Unset parameters are left out of the JSON (spec hashes stay as they were).
    assert_eq!(
        serde_json::to_string(&EnvConfig::default()).unwrap(),
        r#"{"name":"point_maze","episode_length":null}"#
    );
    // Set ones round-trip bit for bit (remote workers parse the spec from JSON), also
    // values that serde_json's default float parser would get wrong in the last bit.
    for (g, l) in [
        (9.80665, 0.5),
        (11.685753963565737, 1.7357283559324599),
        (12.737746216784691, 14.662406338693497),
    ] {
        let c = EnvConfig {
            name: "cart_pole".into(),
            gravity: Some(g),
            pole_half_length: Some(l),
            ..Default::default()
        };
        let json = serde_json::to_string(&c).unwrap();
        let back: EnvConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back.gravity.map(f64::to_bits), Some(g.to_bits()), "{json}");
        assert_eq!(
            back.pole_half_length.map(f64::to_bits),
            Some(l.to_bits()),
            "{json}"
        );
    }
}
