//! `elites rollout` end to end: a short run into a temporary database, then episodes of its
//! elites, of action sequences and of genome files, through the real binary.

mod support;

use elites_coordinator::storage::{EliteRecord, Store};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A small PointMaze run.
fn maze_config() -> String {
    support::small_point_maze(5, 3, 60, 12)
}

fn elites(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_elites"))
        .args(args)
        .env("RUST_LOG", "error")
        .output()
        .expect("the elites binary runs")
}

fn ok(args: &[&str]) -> String {
    let out = elites(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "elites {args:?} failed: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `args`, expects exit code 1, and returns stderr.
fn fails(args: &[&str]) -> String {
    let out = elites(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "elites {args:?}: {stderr}");
    stderr
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("output written")).expect("valid JSON")
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number") as f32)
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Checks the lengths of the per-step arrays and returns the number of steps.
fn check_shape(episode: &Value, obs_dim: usize, action_dim: usize) -> usize {
    let steps = episode["steps"].as_u64().expect("steps") as usize;
    assert!(steps >= 1);
    let rows = |key: &str, n: usize, dim: usize| {
        let a = episode[key].as_array().expect(key);
        assert_eq!(a.len(), n, "{key}");
        assert!(
            a.iter().all(|r| r.as_array().map(Vec::len) == Some(dim)),
            "{key}"
        );
    };
    rows("observations", steps + 1, obs_dim);
    rows("actions", steps, action_dim);
    assert_eq!(floats(&episode["rewards"]).len(), steps);
    let dones = episode["dones"].as_array().expect("dones");
    assert_eq!(dones.len(), steps);
    assert!(dones[..steps - 1].iter().all(|d| d == false));
    let total: f64 = floats(&episode["rewards"])
        .iter()
        .map(|&r| f64::from(r))
        .sum();
    assert_eq!(episode["total_return"].as_f64(), Some(total));
    steps
}

struct Fixture {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    config: PathBuf,
    db: PathBuf,
    /// A run of generation 0 only, and its elites.
    first: (String, Vec<EliteRecord>),
    /// The newest run, of three generations, and its elites.
    newest: (String, Vec<EliteRecord>),
}

fn fixture() -> Fixture {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().to_owned();
    let config = dir.join("maze.toml");
    std::fs::write(&config, maze_config()).expect("config written");
    let db = dir.join("runs.sqlite");
    let (c, d) = (config.to_str().unwrap(), db.to_str().unwrap());
    let run = ["run", "--config", c, "--db", d, "--workers", "1", "--quiet"];
    ok(&[&run[..], &["--generations", "1"]].concat());
    ok(&run);
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    let runs = runtime.block_on(async {
        let store = Store::open_existing(&db).await.expect("database");
        let mut runs = Vec::new();
        for summary in store.list_runs().await.expect("runs") {
            let elites = store.elites(&summary.run_id).await.expect("elites");
            runs.push((summary.run_id, elites));
        }
        store.close().await;
        runs
    });
    let [first, newest]: [_; 2] = runs.try_into().expect("two runs");
    assert!(first.1.iter().all(|e| e.generation == 0));
    assert!(newest.1.iter().any(|e| e.generation > 0));
    Fixture {
        _dir: tmp,
        dir,
        config,
        db,
        first,
        newest,
    }
}

#[test]
fn elites_replay_their_stored_evaluation_and_errors_are_clear() {
    let f = fixture();
    let d = f.db.to_str().unwrap();
    let out = f.dir.join("episode.json");
    let o = out.to_str().unwrap();

    // The newest elite of the newest run (the default run), and an elite of generation 0 of
    // the first run.
    let newest = f.newest.1.iter().max_by_key(|e| e.generation).unwrap();
    let oldest = &f.first.1[0];
    let mut newest_seed = String::new();
    for (elite, run_id, run) in [
        (newest, &f.newest.0, None),
        (oldest, &f.first.0, Some(f.first.0.as_str())),
    ] {
        let cell = elite.cell.to_string();
        let mut args = vec!["rollout", "--db", d, "--cell", &cell, "--out", o];
        if let Some(r) = run {
            args.extend(["--run", r]);
        }
        let stdout = ok(&args);
        assert!(
            stdout.contains("written to") && stdout.contains(o),
            "{stdout}"
        );
        assert_eq!(stdout.lines().count(), 1, "{stdout}");
        let episode = read_json(&out);
        check_shape(&episode, 2, 2);
        assert_eq!(episode["environment"], "point_maze");
        assert_eq!(episode["descriptor_kind"], "occupancy_l1");
        let source = &episode["source"];
        assert_eq!(source["kind"], "elite");
        assert_eq!(source["run"], run_id.as_str());
        assert_eq!(source["cell"], elite.cell);
        assert_eq!(source["generation"], elite.generation);
        let task = &source["task"];
        assert_eq!(episode["seed"], task["episode_seed"]);
        if elite.cell == newest.cell {
            newest_seed = episode["seed"].to_string();
        }
        // One episode per evaluation: the replay is the evaluation, bit for bit.
        let total = episode["total_return"].as_f64().unwrap() as f32;
        assert_eq!(total.to_bits(), elite.fitness.to_bits());
        assert_eq!(
            bits(&floats(&episode["descriptor"])),
            bits(&elite.descriptor)
        );
        assert_eq!(
            bits(&floats(&source["descriptor"])),
            bits(&elite.descriptor)
        );
        assert_eq!(episode["reached_goal"].as_bool(), elite.reached_goal);
        assert_eq!(source["episode_cell"], elite.cell);
        let last = episode["observations"].as_array().unwrap().last().unwrap();
        assert_eq!(&episode["final_position"], last);
    }

    // Overrides apply to the stored config; an explicit seed replaces the default.
    let cell = newest.cell.to_string();
    ok(&[
        "rollout",
        "--db",
        d,
        "--cell",
        &cell,
        "--set",
        "env.episode_length=7",
        "--seed",
        "3",
        "--out",
        o,
    ]);
    let episode = read_json(&out);
    assert!(check_shape(&episode, 2, 2) <= 7);
    assert_eq!(episode["seed"], 3);
    assert_eq!(episode["env"]["episode_length"], 7);

    // Errors name what is missing or wrong, and leave no output behind.
    std::fs::remove_file(&out).unwrap();
    let empty = (0..24u32)
        .find(|c| f.newest.1.iter().all(|e| e.cell != *c))
        .expect("an empty cell");
    let empty_cell = empty.to_string();
    let msg = fails(&["rollout", "--db", d, "--cell", &empty_cell, "--out", o]);
    assert!(
        msg.contains(&format!(
            "cell {empty} of run {} holds no elite",
            f.newest.0
        )),
        "{msg}"
    );
    let msg = fails(&["rollout", "--db", d, "--cell", "24", "--out", o]);
    assert!(
        msg.contains("has 24 cells") && msg.contains("no cell 24"),
        "{msg}"
    );
    let msg = fails(&[
        "rollout", "--db", d, "--run", "rnope", "--cell", "0", "--out", o,
    ]);
    assert!(msg.contains("no run `rnope`"), "{msg}");
    let missing_db = f.dir.join("missing.sqlite");
    let msg = fails(&[
        "rollout",
        "--db",
        missing_db.to_str().unwrap(),
        "--cell",
        "0",
        "--out",
        o,
    ]);
    assert!(msg.contains("missing.sqlite"), "{msg}");
    let msg = fails(&[
        "rollout",
        "--db",
        d,
        "--cell",
        &cell,
        "--set",
        "policy.hidden=[4]",
        "--out",
        o,
    ]);
    assert!(msg.contains("the policy layout needs"), "{msg}");
    assert!(!out.exists());

    // A stored genome as a file, in both formats, plays the same episode from the same seed.
    let seed = newest_seed;
    let c = f.config.to_str().unwrap();
    let json_genome = f.dir.join("genome.json");
    std::fs::write(&json_genome, serde_json::to_string(&newest.genome).unwrap()).unwrap();
    let raw_genome = f.dir.join("genome.f32");
    let raw: Vec<u8> = newest.genome.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&raw_genome, &raw).unwrap();
    for genome in [&json_genome, &raw_genome] {
        ok(&[
            "rollout",
            "--config",
            c,
            "--genome",
            genome.to_str().unwrap(),
            "--seed",
            &seed,
            "--out",
            o,
        ]);
        let episode = read_json(&out);
        assert_eq!(episode["source"]["kind"], "genome");
        let total = episode["total_return"].as_f64().unwrap() as f32;
        assert_eq!(total.to_bits(), newest.fitness.to_bits());
    }
    let short = f.dir.join("short.json");
    std::fs::write(&short, serde_json::to_string(&newest.genome[1..]).unwrap()).unwrap();
    let n = newest.genome.len();
    let msg = fails(&[
        "rollout",
        "--config",
        c,
        "--genome",
        short.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert!(
        msg.contains(&format!(
            "genome has {} values, the policy layout needs {n}",
            n - 1
        )),
        "{msg}"
    );
    let msg = fails(&[
        "rollout",
        "--config",
        c,
        "--genome",
        "no-such-genome.json",
        "--out",
        o,
    ]);
    assert!(msg.contains("cannot read `no-such-genome.json`"), "{msg}");
}

#[test]
fn action_sequences_replay_open_loop() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("maze.toml");
    std::fs::write(&config, maze_config()).unwrap();
    let c = config.to_str().unwrap();
    let actions = tmp.path().join("actions.json");
    let a = actions.to_str().unwrap();
    let out = tmp.path().join("episode.json");
    let o = out.to_str().unwrap();

    // Standing still keeps the point at its reset position.
    std::fs::write(
        &actions,
        serde_json::to_string(&vec![[0.0f32; 2]; 10]).unwrap(),
    )
    .unwrap();
    let stdout = ok(&[
        "rollout",
        "--config",
        c,
        "--actions",
        a,
        "--seed",
        "4",
        "--out",
        o,
    ]);
    assert!(stdout.starts_with("10 steps, return "), "{stdout}");
    let still = read_json(&out);
    assert_eq!(check_shape(&still, 2, 2), 10);
    assert_eq!(still["seed"], 4);
    assert_eq!(still["source"]["kind"], "actions");
    assert_eq!(still["source"]["file"], a);
    let observations = still["observations"].as_array().unwrap();
    let start = floats(&observations[0]);
    assert!(observations.iter().all(|o| floats(o) == start));
    assert!((-0.1..=0.1).contains(&start[0]) && (-1.0..=-0.7).contains(&start[1]));
    assert_eq!(still["reached_goal"], false);
    let descriptor = floats(&still["descriptor"]);
    assert_eq!(descriptor.len(), 16);
    assert!(descriptor.contains(&1.0), "one bin holds every pair");

    // Moving right by a tenth per step until the wall of the arena; the sequence is longer
    // than the episode (60 steps) and is cut there.
    std::fs::write(
        &actions,
        serde_json::to_string(&vec![[1.0f32, 0.0]; 80]).unwrap(),
    )
    .unwrap();
    ok(&[
        "rollout",
        "--config",
        c,
        "--actions",
        a,
        "--seed",
        "4",
        "--set",
        "descriptor.kind=final_xy",
        "--out",
        o,
    ]);
    let right = read_json(&out);
    assert_eq!(check_shape(&right, 2, 2), 60);
    assert_eq!(right["descriptor_kind"], "final_xy");
    let mut x = start[0];
    for o in right["observations"].as_array().unwrap() {
        assert_eq!(floats(o), [x, start[1]]);
        x = (x + 0.1f32).min(1.0);
    }
    assert_eq!(floats(&right["final_position"]), [1.0, start[1]]);
    assert_eq!(floats(&right["descriptor"]), [1.0, start[1]]);
    assert!(
        right["actions"]
            .as_array()
            .unwrap()
            .iter()
            .all(|a| floats(a) == [1.0, 0.0])
    );
    // The default seed is 0, and the same input gives the same file.
    ok(&["rollout", "--config", c, "--actions", a, "--out", o]);
    let first = std::fs::read(&out).unwrap();
    assert_eq!(read_json(&out)["seed"], 0);
    ok(&["rollout", "--config", c, "--actions", a, "--out", o]);
    assert_eq!(std::fs::read(&out).unwrap(), first);

    // Malformed sequences.
    for (sequence, error) in [
        (
            "[[0, 0], [1]]",
            "action 1 has 1 values, but point_maze takes 2",
        ),
        ("[]", "the action sequence is empty"),
        ("{\"steps\": 3}", "is not a JSON array of arrays of numbers"),
    ] {
        std::fs::write(&actions, sequence).unwrap();
        let msg = fails(&["rollout", "--config", c, "--actions", a, "--out", o]);
        assert!(msg.contains(error), "{msg}");
    }
    // An unwritable output is an error naming it.
    std::fs::write(&actions, "[[0, 0]]").unwrap();
    let bad_out = tmp.path().join("no-such-dir").join("e.json");
    let msg = fails(&[
        "rollout",
        "--config",
        c,
        "--actions",
        a,
        "--out",
        bad_out.to_str().unwrap(),
    ]);
    assert!(
        msg.contains("cannot write") && msg.contains("no-such-dir"),
        "{msg}"
    );
    // Without a database the config is required (a command-line error).
    let out = elites(&["rollout", "--actions", a, "--out", o]);
    assert_eq!(out.status.code(), Some(2));
}
