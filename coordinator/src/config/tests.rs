//! Tests of loading, overriding and validating configurations.

#[test]
fn oversized_descriptors_and_bad_sinkhorn_parameters_are_refused_by_key() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ant_trap.toml");
    let set = |kv: &[&str]| kv.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
    let err = super::RunConfig::load(
        &path,
        &set(&["descriptor.kind=signature", "descriptor.signature_depth=3"]),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("archive.cvt_samples") && err.contains("dimension 1103439"),
        "{err}"
    );
    // Depth 2, the thesis's on the ant tasks and the config's, fits.
    super::RunConfig::load(&path, &set(&["descriptor.kind=signature"])).unwrap();
    let err = super::RunConfig::load(
        &path,
        &set(&[
            "descriptor.kind=occupancy_sinkhorn",
            "descriptor.sinkhorn_reg=-1",
        ]),
    )
    .unwrap_err();
    let err = report(err);
    assert!(err.contains("occupancy_sinkhorn"), "{err}");
}

#[test]
fn every_shipped_config_loads_and_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut names = Vec::new();
    let entries = std::fs::read_dir(&dir)
        .unwrap()
        .chain(std::fs::read_dir(dir.join("qdax")).unwrap());
    for entry in entries {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            if let Err(e) = super::RunConfig::load(&path, &[]) {
                panic!("{}: {e}", path.display());
            }
            names.push(path.file_stem().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    for expected in [
        "ant_maze",
        "ant_trap",
        "cart_pole",
        "square_maze",
        "walker2d",
        "point_maze_pga",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "configs/{expected}.toml"
        );
    }
}

use super::*;
use elites_common::policy::Init;
use elites_common::td3::Td3Config;

/// An error as the command line reports it: its message, then its sources'.
fn report(err: ConfigError) -> String {
    format!("{:#}", anyhow::Error::from(err))
}

const SMALL: &str = r#"
seed = 3
generations = 5
[env]
name = "point_maze"
[archive]
cells = 10
cvt_samples = 100
"#;

#[test]
fn defaults_follow_the_thesis() {
    let c = RunConfig::parse("", "empty", &[]).unwrap();
    assert_eq!(c.archive.cells, 1000);
    assert_eq!(c.archive.cvt_samples, 50_000);
    assert_eq!(c.descriptor.occupancy_centroids, 500);
    assert_eq!(c.emitter.batch_size, 128);
    assert_eq!(c.emitter.iso_sigma, 0.05);
    assert_eq!(c.emitter.line_sigma, 0.1);
    assert_eq!(c.policy.hidden, vec![16, 16]);
}

#[test]
fn unknown_key_is_named() {
    let err = RunConfig::parse("[emitter]\nisosigma = 0.1\n", "t", &[]).unwrap_err();
    assert!(err.to_string().contains("emitter.isosigma"), "{err}");
    let err = RunConfig::parse("colour = 1\n", "t", &[]).unwrap_err();
    assert!(err.to_string().contains("`colour`"), "{err}");
}

#[test]
fn wrong_type_is_named() {
    let err = RunConfig::parse("[archive]\ncells = \"many\"\n", "t", &[]).unwrap_err();
    assert!(err.to_string().contains("archive.cells"), "{err}");
}

#[test]
fn bad_value_is_named() {
    let err = RunConfig::parse("[emitter]\nbatch_size = 0\n", "t", &[]).unwrap_err();
    assert!(err.to_string().contains("emitter.batch_size"), "{err}");
    let err = RunConfig::parse("[env]\nname = \"moon\"\n", "t", &[]).unwrap_err();
    assert!(
        err.to_string().contains("env.name") && err.to_string().contains("moon"),
        "{err}"
    );
    let err = RunConfig::parse("[emitter]\niso_sigma = -1.0\n", "t", &[]).unwrap_err();
    assert!(err.to_string().contains("emitter.iso_sigma"), "{err}");
}

#[test]
fn env_parameters_are_checked_against_the_environment() {
    let c = RunConfig::parse(
        "[env]\nname = \"cart_pole\"\ngravity = 17.5\npole_half_length = 1.25\n",
        "t",
        &[],
    )
    .unwrap();
    assert_eq!(c.env.gravity, Some(17.5));
    assert_eq!(c.env.pole_half_length, Some(1.25));
    let c = RunConfig::parse("[env]\nname = \"cart_pole\"\ngravity = 10\n", "t", &[]).unwrap();
    assert_eq!(c.env.gravity, Some(10.0));
    for (text, key, what) in [
        (
            "[env]\ngravity = 9.8\n",
            "env.gravity",
            "not a parameter of point_maze",
        ),
        (
            "[env]\nname = \"cart_pole\"\ngravity = -9.8\n",
            "env.gravity",
            "greater than 0",
        ),
        (
            "[env]\nname = \"cart_pole\"\npole_half_length = 0.0\n",
            "env.pole_half_length",
            "greater than 0",
        ),
        (
            "[env]\nname = \"cart_pole\"\npole_half_length = nan\n",
            "env.pole_half_length",
            "greater than 0",
        ),
    ] {
        let err = RunConfig::parse(text, "t", &[]).unwrap_err();
        let msg = report(err);
        assert!(
            msg.contains(&format!("`{key}`")) && msg.contains(what),
            "{msg}"
        );
    }
}

#[test]
fn bad_pga_values_are_named() {
    for (text, key) in [
        ("[pga]\ntau = 1.5\n", "pga.tau"),
        ("[pga]\nbatch_size = 0\n", "pga.batch_size"),
        ("[pga]\npg_ratio = 2.0\n", "pga.pg_ratio"),
        ("[pga]\nreplay_capacity = 0\n", "pga.replay_capacity"),
        ("[pga]\ncritic_hidden = [16, 0]\n", "pga.critic_hidden"),
        ("[pga]\ncritic_lr = -1e-3\n", "pga.critic_lr"),
        ("[pga]\nenable = true\n", "pga.enable"),
    ] {
        let err = RunConfig::parse(text, "t", &[]).unwrap_err();
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
    let c = RunConfig::parse("[pga]\nenabled = true\n", "t", &[]).unwrap();
    assert!(c.evaluation_spec().transitions);
    assert_eq!(c.pga.pg_offspring(128), 64);
    let off = RunConfig::parse("", "t", &[]).unwrap();
    assert!(!off.evaluation_spec().transitions);
    assert_eq!(off.pga.pg_offspring(128), 0);
}

#[test]
fn syntax_error_is_reported() {
    let err = RunConfig::parse("[emitter\n", "bad.toml", &[]).unwrap_err();
    assert!(matches!(err, ConfigError::Syntax { .. }), "{err}");
    assert!(err.to_string().contains("bad.toml"));
}

#[test]
fn overrides_apply_and_validate() {
    let c = RunConfig::parse(
        SMALL,
        "t",
        &[
            "emitter.iso_sigma=0.01".into(),
            "descriptor.kind=final_xy".into(),
            "seed=9".into(),
        ],
    )
    .unwrap();
    assert_eq!(c.emitter.iso_sigma, 0.01);
    assert_eq!(c.descriptor.kind, DescriptorKind::FinalXy);
    assert_eq!(c.seed, 9);
    // `feet_contact` is a known kind, refused for an environment without feet.
    let err = RunConfig::parse(SMALL, "t", &["descriptor.kind=feet_contact".into()]).unwrap_err();
    let err = report(err);
    assert!(
        err.contains("descriptor feet_contact needs an environment that reports foot contacts"),
        "{err}"
    );
    let c = RunConfig::parse(SMALL, "t", &["policy.hidden=[8, 4]".into()]).unwrap();
    assert_eq!(c.policy.hidden, vec![8, 4]);
    let err = RunConfig::parse(SMALL, "t", &["emitter.nope=1".into()]).unwrap_err();
    assert!(err.to_string().contains("emitter.nope"), "{err}");
    let err = RunConfig::parse(SMALL, "t", &["archive.cells=0".into()]).unwrap_err();
    assert!(err.to_string().contains("archive.cells"), "{err}");
    let err = RunConfig::parse(SMALL, "t", &["seed".into()]).unwrap_err();
    assert!(matches!(err, ConfigError::BadOverride(_)));
    let err = RunConfig::parse(SMALL, "t", &["seed.x=1".into()]).unwrap_err();
    assert!(err.to_string().contains("seed"), "{err}");
}

#[test]
fn overrides_beyond_i64_name_the_key_and_the_range() {
    for (arg, key) in [
        ("seed=18446744073709551615", "seed"),
        ("generations=9223372036854775808", "generations"),
        (
            "emitter.batch_size=-99999999999999999999",
            "emitter.batch_size",
        ),
        ("seed=1_000_000_000_000_000_000_000", "seed"),
    ] {
        let err = RunConfig::parse(SMALL, "t", &[arg.into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!("`{key}`")) && err.contains("out of range"),
            "{arg}: {err}"
        );
        assert!(!err.contains("invalid type"), "{arg}: {err}");
    }
    // The largest seed still fits; words stay strings.
    let c = RunConfig::parse(SMALL, "t", &["seed=9223372036854775807".into()]).unwrap();
    assert_eq!(c.seed, i64::MAX as u64);
    let c = RunConfig::parse(SMALL, "t", &["descriptor.kind=final_xy".into()]).unwrap();
    assert_eq!(c.descriptor.kind, DescriptorKind::FinalXy);
}

#[test]
fn round_trips_through_toml() {
    let c = RunConfig::parse(SMALL, "t", &[]).unwrap();
    let again = RunConfig::parse(&c.to_toml().unwrap(), "t", &[]).unwrap();
    assert_eq!(c, again);
}

/// Every `[pga]` key, PGA's own and the learner's, written flat as in run configs stored
/// before the learner's hyperparameters became one `Td3Config`; none is a default.
const FLAT_PGA: &str = r#"
[pga]
enabled = true
pg_ratio = 0.25
replay_capacity = 5000
critic_hidden = [32, 8]
critic_steps = 7
pg_steps = 3
batch_size = 64
discount = 0.9
critic_lr = 1e-3
greedy_lr = 2e-3
policy_lr = 5e-4
policy_noise = 0.1
noise_clip = 0.3
tau = 0.01
policy_delay = 3
critic_init = "normal"
critic_init_std = 0.5
threads = 2
"#;

#[test]
fn flat_pga_keys_read_into_the_learner_config_and_round_trip() {
    let c = RunConfig::parse(FLAT_PGA, "t", &[]).unwrap();
    let expected = PgaConfig {
        enabled: true,
        pg_ratio: 0.25,
        replay_capacity: 5000,
        td3: Td3Config {
            critic_hidden: vec![32, 8],
            critic_steps: 7,
            pg_steps: 3,
            batch_size: 64,
            discount: 0.9,
            critic_lr: 1e-3,
            greedy_lr: 2e-3,
            policy_lr: 5e-4,
            policy_noise: 0.1,
            noise_clip: 0.3,
            tau: 0.01,
            policy_delay: 3,
            critic_init: Init::Normal,
            critic_init_std: 0.5,
        },
        threads: 2,
    };
    assert_eq!(c.pga, expected);
    let defaults = Td3Config::default();
    let differs = [
        c.pga.td3.critic_hidden != defaults.critic_hidden,
        c.pga.td3.critic_steps != defaults.critic_steps,
        c.pga.td3.pg_steps != defaults.pg_steps,
        c.pga.td3.batch_size != defaults.batch_size,
        c.pga.td3.discount != defaults.discount,
        c.pga.td3.critic_lr != defaults.critic_lr,
        c.pga.td3.greedy_lr != defaults.greedy_lr,
        c.pga.td3.policy_lr != defaults.policy_lr,
        c.pga.td3.policy_noise != defaults.policy_noise,
        c.pga.td3.noise_clip != defaults.noise_clip,
        c.pga.td3.tau != defaults.tau,
        c.pga.td3.policy_delay != defaults.policy_delay,
        c.pga.td3.critic_init != defaults.critic_init,
        c.pga.td3.critic_init_std != defaults.critic_init_std,
    ];
    assert!(differs.iter().all(|d| *d), "{differs:?}");
    // Written back flat, every key in its old place, and read back identically.
    let text = c.to_toml().unwrap();
    let section = text.split("[pga]\n").nth(1).unwrap();
    let keys: Vec<&str> = section
        .lines()
        .take_while(|l| !l.starts_with('['))
        .filter_map(|l| l.split_once(" = ").map(|(k, _)| k))
        .collect();
    let written: Vec<&str> = FLAT_PGA
        .lines()
        .filter_map(|l| l.split_once(" = ").map(|(k, _)| k))
        .collect();
    assert_eq!(keys, written, "{text}");
    assert_eq!(RunConfig::parse(&text, "t", &[]).unwrap(), c);
    // The defaults are the learner's own.
    assert_eq!(RunConfig::parse("", "t", &[]).unwrap().pga.td3, defaults);
}

#[test]
fn flat_pga_keys_are_overridden_and_checked_by_key() {
    let c = RunConfig::parse(
        FLAT_PGA,
        "t",
        &[
            "pga.critic_lr=0.5".into(),
            "pga.critic_hidden=[4]".into(),
            "pga.critic_init=lecun_uniform".into(),
            "pga.threads=0".into(),
        ],
    )
    .unwrap();
    assert_eq!(c.pga.td3.critic_lr, 0.5);
    assert_eq!(c.pga.td3.critic_hidden, vec![4]);
    assert_eq!(c.pga.td3.critic_init, Init::LecunUniform);
    assert_eq!(c.pga.threads, 0);
    for (set, key, what) in [
        ("pga.critic_lr=fast", "pga.critic_lr", "invalid type"),
        (
            "pga.critic_hidden=[16, -1]",
            "pga.critic_hidden",
            "invalid value",
        ),
        (
            "pga.critic_init=uniform",
            "pga.critic_init",
            "unknown variant",
        ),
        ("pga.enabled=1", "pga.enabled", "invalid type"),
        (
            "pga.critic_lrr=1",
            "pga.critic_lrr",
            "expected one of `enabled`",
        ),
        ("pga.td3.critic_lr=1", "pga.td3", "unknown field `td3`"),
        ("pga=1", "pga", "invalid type"),
    ] {
        let err = RunConfig::parse(SMALL, "t", &[set.into()])
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(&format!("config key `{key}`: ")) && err.contains(what),
            "{set}: {err}"
        );
    }
    let err = RunConfig::parse("[pga]\ncritic_lrr = 1\n", "t", &[])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("critic_init_std") && err.contains("threads"),
        "{err}"
    );
}

#[test]
fn refused_values_keep_their_source() {
    let err = RunConfig::parse("[pga]\ntau = 1.5\n", "t", &[]).unwrap_err();
    assert!(std::error::Error::source(&err).is_some(), "{err:?}");
    assert_eq!(
        report(err),
        "config key `pga.tau`: tau must be in [0, 1], got 1.5"
    );
    let err = RunConfig::parse(SMALL, "t", &["descriptor.kind=feet_contact".into()]).unwrap_err();
    assert!(std::error::Error::source(&err).is_some(), "{err:?}");
    assert!(report(err).starts_with("config key `evaluation`: descriptor"));
}

#[test]
fn resolved_configs_state_their_sizes_and_every_key() {
    let config = RunConfig::parse(
        "[env]\nname = \"point_maze\"\n[policy]\nhidden = [16, 16]\n[descriptor]\nkind = \"final_xy\"\n",
        "test",
        &[],
    )
    .unwrap();
    let derived = config.derived_sizes().unwrap();
    assert_eq!((derived.observation_dim, derived.action_dim), (2, 2));
    // (2·16 + 16) + (16·16 + 16) + (16·2 + 2) weights and biases.
    assert_eq!(derived.genome_length, 354);
    assert_eq!(derived.descriptor_dim, 2);
    assert_eq!(
        derived.descriptor_centroid_bytes,
        config.archive.cells as u64 * 2 * 4
    );
    let json: serde_json::Value =
        serde_json::from_str(&config.resolved().unwrap().to_json().unwrap()).unwrap();
    assert_eq!(json["derived"]["observation_dim"], 2);
    assert_eq!(json["emitter"]["batch_size"], config.emitter.batch_size);
    assert_eq!(json["seed"], config.seed);
    let toml_text = config.resolved().unwrap().to_toml().unwrap();
    let table: toml::Table = toml_text.parse().unwrap();
    assert_eq!(table["derived"]["genome_length"].as_integer(), Some(354));
    // Without its `derived` table the output is the configuration itself.
    let mut table = table;
    table.remove("derived");
    let back = RunConfig::parse(&toml::to_string(&table).unwrap(), "printed", &[]).unwrap();
    assert_eq!(back.to_toml().unwrap(), config.to_toml().unwrap());
}

#[test]
fn archive_samples_follow_the_descriptor_unless_given() {
    let parse = |text: &str, overrides: &[&str]| {
        let overrides: Vec<String> = overrides.iter().map(|o| o.to_string()).collect();
        RunConfig::parse(text, "test", &overrides).unwrap()
    };
    let sinkhorn = "[descriptor]\nkind = \"occupancy_sinkhorn\"\n";
    assert_eq!(parse(sinkhorn, &[]).archive.cvt_samples, 10_000);
    assert_eq!(
        parse("", &["descriptor.kind=\"occupancy_sinkhorn\""])
            .archive
            .cvt_samples,
        10_000
    );
    assert_eq!(
        parse(sinkhorn, &["archive.cvt_samples=20000"])
            .archive
            .cvt_samples,
        20_000
    );
    let given = format!("{sinkhorn}[archive]\ncvt_samples = 50000\n");
    assert_eq!(parse(&given, &[]).archive.cvt_samples, 50_000);
    assert_eq!(parse("", &[]).archive.cvt_samples, 50_000);
    // A resolved configuration reads back to itself.
    let resolved = parse(sinkhorn, &[]);
    assert_eq!(parse(&resolved.to_toml().unwrap(), &[]), resolved);
}

#[test]
fn the_random_descriptor_is_one_dimensional_by_default() {
    let config = RunConfig::parse("[descriptor]\nkind = \"random\"\n", "test", &[]).unwrap();
    assert_eq!(config.descriptor.random_dim, 1);
    assert_eq!(config.derived_sizes().unwrap().descriptor_dim, 1);
}

/// The PGA-MAP-Elites configs of the thesis's experiments follow Appendix A.2 and
/// Table A.2: policies and critics of two hidden layers (16 on PointMaze, 64 on the
/// robots), every parameter of the initial population, the greedy actor and both critics
/// from N(0, 1) (eqs. 6.30, 6.20, 6.19), and the table's values. The QDax variants differ
/// only in their critics' width and in the initialisations.
/// Thesis Table 6.2's state dimensions: the ant tasks observe brax v1's contact block.
#[test]
fn thesis_configs_have_table_6_2_observation_dimensions() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let dim = |name: &str, set: &[&str]| {
        let sets: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let c = RunConfig::load(&dir.join(name), &sets).unwrap();
        c.derived_sizes().unwrap().observation_dim
    };
    for file in ["ant_trap.toml", "qdax/ant_trap.toml"] {
        assert_eq!(dim(file, &[]), 95, "{file}");
    }
    for file in ["ant_maze.toml", "qdax/ant_maze.toml"] {
        assert_eq!(dim(file, &[]), 101, "{file}");
    }
    assert_eq!(dim("walker2d.toml", &[]), 17);
    assert_eq!(dim("point_maze.toml", &[]), 2);
    let uni = ["env.name=ant_uni", "env.contact_forces=true"];
    assert_eq!(dim("ant_trap.toml", &uni), 87);
    assert_eq!(dim("ant_trap.toml", &["env.contact_forces=false"]), 29);
    assert_eq!(
        dim(
            "ant_trap.toml",
            &["env.name=ant_uni", "env.contact_forces=false"]
        ),
        27
    );
    let err = RunConfig::load(
        &dir.join("walker2d.toml"),
        &["env.contact_forces=true".to_string()],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("env.contact_forces"), "{err}");
}

/// SquareMaze (Section 6.3.5) takes Appendix A.2's width 16 and eq. 6.30's N(0, 1)
/// initial population; the quick start and CartPole say in their comments why they keep
/// QDax's initialisation.
#[test]
fn square_maze_config_follows_the_thesis_initialisation() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let c = RunConfig::load(&dir.join("square_maze.toml"), &[]).unwrap();
    assert_eq!(c.policy.hidden, vec![16, 16]);
    assert_eq!((c.policy.init, c.policy.init_std), (Init::Normal, 1.0));
    for file in ["point_maze.toml", "cart_pole.toml"] {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        assert!(text.contains("LeCun-uniform"), "{file} does not say why");
    }
}

#[test]
fn thesis_configs_follow_appendix_a2() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let load = |name: &str| RunConfig::load(&dir.join(name), &[]).unwrap();
    for (file, width) in [
        ("point_maze_pga.toml", 16),
        ("ant_trap.toml", 64),
        ("ant_maze.toml", 64),
        ("walker2d.toml", 64),
    ] {
        let c = load(file);
        let t = &c.pga.td3;
        assert!(c.pga.enabled, "{file}");
        assert_eq!(c.policy.hidden, vec![width; 2], "{file}");
        assert_eq!(t.critic_hidden, vec![width; 2], "{file}");
        assert_eq!(
            (c.policy.init, c.policy.init_std),
            (Init::Normal, 1.0),
            "{file}"
        );
        assert_eq!(
            (t.critic_init, t.critic_init_std),
            (Init::Normal, 1.0),
            "{file}"
        );
        assert_eq!(
            (c.archive.cells, c.archive.cvt_samples),
            (1000, 50_000),
            "{file}"
        );
        assert_eq!(c.descriptor.occupancy_centroids, 500, "{file}");
        assert_eq!((c.emitter.batch_size, c.generations), (128, 2000), "{file}");
        assert_eq!(
            (c.emitter.iso_sigma, c.emitter.line_sigma),
            (0.05, 0.1),
            "{file}"
        );
        assert_eq!(
            (c.pga.pg_ratio, c.pga.replay_capacity),
            (0.5, 1_000_000),
            "{file}"
        );
        assert_eq!(
            (t.critic_steps, t.pg_steps, t.batch_size),
            (300, 100, 256),
            "{file}"
        );
        assert_eq!(
            (t.greedy_lr, t.critic_lr, t.policy_lr),
            (3e-4, 3e-4, 1e-3),
            "{file}"
        );
        assert_eq!(
            (
                t.discount,
                t.policy_noise,
                t.noise_clip,
                t.tau,
                t.policy_delay
            ),
            (0.99, 0.2, 0.5, 0.005, 2),
            "{file}"
        );
        if width == 64 {
            let mut q = load(&format!("qdax/{file}"));
            assert_eq!(q.pga.td3.critic_hidden, vec![256, 256], "qdax/{file}");
            assert_eq!(q.policy.init, Init::LecunUniform, "qdax/{file}");
            q.pga.td3.critic_hidden = t.critic_hidden.clone();
            q.pga.td3.critic_init = t.critic_init;
            q.pga.td3.critic_init_std = t.critic_init_std;
            q.policy.init = c.policy.init;
            q.policy.init_std = c.policy.init_std;
            assert_eq!(
                q, c,
                "qdax/{file} differs in more than critics and initialisation"
            );
        }
    }
}

#[test]
fn pole_mass_length_resolution_rule() {
    use elites_common::env::cart_pole::PoleMassLength::{Fixed, FollowsLength};
    let cart = |pole_mass_length| EnvConfig {
        name: "cart_pole".into(),
        pole_mass_length,
        ..Default::default()
    };
    for (given, source, want) in [
        (None, ConfigSource::New, Some(Fixed)),
        (None, ConfigSource::Stored, Some(FollowsLength)),
        (Some(Fixed), ConfigSource::New, Some(Fixed)),
        (Some(Fixed), ConfigSource::Stored, Some(Fixed)),
        (Some(FollowsLength), ConfigSource::New, Some(FollowsLength)),
        (
            Some(FollowsLength),
            ConfigSource::Stored,
            Some(FollowsLength),
        ),
    ] {
        let mut env = cart(given);
        resolve_pole_mass_length(&mut env, source);
        assert_eq!(env.pole_mass_length, want, "{given:?} {source:?}");
    }
    // Other environments do not have the key.
    for source in [ConfigSource::New, ConfigSource::Stored] {
        let mut env = EnvConfig::default();
        resolve_pole_mass_length(&mut env, source);
        assert_eq!(env.pole_mass_length, None);
    }
}

#[test]
fn pole_mass_length_is_fixed_for_new_runs_and_follows_length_for_old_stored_ones() {
    use elites_common::env::cart_pole::PoleMassLength::{Fixed, FollowsLength};
    let text = "[env]\nname = \"cart_pole\"\npole_half_length = 1.25\n";
    let fresh = RunConfig::parse(text, "t", &[]).unwrap();
    assert_eq!(fresh.env.pole_mass_length, Some(Fixed));
    // A new run stores the resolved key, which reads back as it was.
    let stored = fresh.to_toml().unwrap();
    assert!(stored.contains("pole_mass_length = \"fixed\""), "{stored}");
    assert_eq!(RunConfig::parse_stored(&stored, "s", &[]).unwrap(), fresh);
    // A stored config without the key is an earlier build's, which recomputed it.
    let old = RunConfig::parse_stored(text, "s", &[]).unwrap();
    assert_eq!(old.env.pole_mass_length, Some(FollowsLength));
    // ... and its spec is the one the earlier build hashed, without the key.
    let spec = serde_json::to_string(&old.evaluation_spec()).unwrap();
    assert!(!spec.contains("pole_mass_length"), "{spec}");
    assert_eq!(old.evaluation_spec().env.pole_mass_length, None);
    let spec = serde_json::to_string(&fresh.evaluation_spec()).unwrap();
    assert!(spec.contains(r#""pole_mass_length":"fixed""#), "{spec}");
    // Given values are kept, in a file or by `--set` (also on a stored config).
    for (text, overrides, want) in [
        (
            "[env]\nname = \"cart_pole\"\npole_mass_length = \"follows_length\"\n",
            vec![],
            FollowsLength,
        ),
        (
            "[env]\nname = \"cart_pole\"\n",
            vec!["env.pole_mass_length=follows_length".to_owned()],
            FollowsLength,
        ),
        (
            "[env]\nname = \"cart_pole\"\n",
            vec!["env.pole_mass_length=\"fixed\"".to_owned()],
            Fixed,
        ),
    ] {
        for parse in [RunConfig::parse, RunConfig::parse_stored] {
            let c = parse(text, "t", &overrides).unwrap();
            assert_eq!(c.env.pole_mass_length, Some(want), "{text} {overrides:?}");
        }
    }
    // Other environments have no such key, neither resolved nor stored.
    for parse in [RunConfig::parse, RunConfig::parse_stored] {
        let c = parse(SMALL, "t", &[]).unwrap();
        assert_eq!(c.env.pole_mass_length, None);
        assert!(!c.to_toml().unwrap().contains("pole_mass_length"));
    }
}

#[test]
fn bad_pole_mass_length_is_refused_by_key() {
    let err = RunConfig::parse(
        "[env]\nname = \"cart_pole\"\npole_mass_length = \"recomputed\"\n",
        "t",
        &[],
    )
    .unwrap_err();
    assert_eq!(
        report(err),
        "config key `env.pole_mass_length`: unknown variant `recomputed`, expected `fixed` or \
         `follows_length`"
    );
    let err = RunConfig::parse(
        "[env]\nname = \"cart_pole\"\n",
        "t",
        &["env.pole_mass_length=0.05".into()],
    )
    .unwrap_err();
    assert!(
        report(err).starts_with("config key `env.pole_mass_length`: "),
        "bad type"
    );
    for (text, env) in [
        ("[env]\npole_mass_length = \"fixed\"\n", "point_maze"),
        (
            "[env]\nname = \"square_maze\"\npole_mass_length = \"follows_length\"\n",
            "square_maze",
        ),
        (
            "[env]\nname = \"ant\"\npole_mass_length = \"fixed\"\n",
            "ant",
        ),
    ] {
        for parse in [RunConfig::parse, RunConfig::parse_stored] {
            let msg = report(parse(text, "t", &[]).unwrap_err());
            assert_eq!(
                msg,
                format!("config key `env.pole_mass_length`: is not a parameter of {env}"),
                "{text}"
            );
        }
    }
}

#[test]
fn dominated_novelty_settings_default_by_variant_and_are_checked_by_key() {
    use crate::config::ArchiveKind;
    use elites_common::dns::DnsVariant;
    let c = RunConfig::parse(SMALL, "t", &[]).unwrap();
    assert_eq!(c.archive.kind, ArchiveKind::Cvt);
    let p = c.dns.params();
    assert_eq!((p.population, p.k, p.variant), (200, 5, DnsVariant::Thesis));
    let dns = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
        RunConfig::parse(SMALL, "t", &sets)
    };
    let c = dns(&["archive.kind=\"dns\"", "dns.variant=\"qdax\""]).unwrap();
    assert_eq!(c.archive.kind, ArchiveKind::Dns);
    let p = c.dns.params();
    assert_eq!((p.population, p.k, p.variant), (200, 15, DnsVariant::Qdax));
    let p = dns(&["dns.variant=\"qdax\"", "dns.k=3", "dns.population=7"])
        .unwrap()
        .dns
        .params();
    assert_eq!((p.population, p.k), (7, 3));
    // The stored form reads back the same (k left out when not given).
    let c = dns(&["archive.kind=\"dns\""]).unwrap();
    let text = c.to_toml().unwrap();
    let table: toml::Table = text.parse().unwrap();
    assert_eq!(table["archive"]["kind"].as_str(), Some("dns"), "{text}");
    assert!(
        !table["dns"].as_table().unwrap().contains_key("k"),
        "{text}"
    );
    assert_eq!(RunConfig::parse(&text, "stored", &[]).unwrap(), c);
    for (sets, key) in [
        (&["archive.kind=\"grid\""][..], "archive.kind"),
        (&["dns.population=0"][..], "dns.population"),
        (&["dns.k=0"][..], "dns.k"),
        (&["dns.variant=\"novelty\""][..], "dns.variant"),
    ] {
        let err = report(dns(sets).unwrap_err());
        assert!(err.contains(key), "{sets:?}: {err}");
    }
}
