//! End-to-end tests of studies: a grid of runs on one coordinator with embedded and
//! remote workers, killed and resumed, each run matching the same config run alone.

use crate::harness::{Proc, Sandbox, elites, small_pga_config};
use anyhow::{Context, bail, ensure};
use std::path::Path;
use std::time::{Duration, Instant};

/// A plan of 2 descriptors × 2 seeds over the sandbox's `config.toml`.
const PLAN: &str = r#"
name = "ci-sized"
base = "config.toml"
seeds = [3, 4]
set = { generations = 10 }

[[axis.descriptor]]
label = "Occupancy L1"
set = { "descriptor.kind" = "occupancy_l1" }

[[axis.descriptor]]
label = "Final xy"
set = { "descriptor.kind" = "final_xy" }
"#;

/// `elites runs --db DB --json`.
fn runs(db: &str, cwd: &Path) -> anyhow::Result<Vec<serde_json::Value>> {
    let out = elites(&["runs", "--db", db, "--json"], cwd)?;
    ensure!(out.code == Some(0), "runs failed: {}", out.stderr);
    Ok(serde_json::from_str(out.stdout.trim())?)
}

/// `elites studies --db DB --json`.
fn studies(db: &str, cwd: &Path) -> anyhow::Result<Vec<serde_json::Value>> {
    let out = elites(&["studies", "--db", db, "--json"], cwd)?;
    ensure!(out.code == Some(0), "studies failed: {}", out.stderr);
    Ok(serde_json::from_str(out.stdout.trim())?)
}

/// The digest of `run`'s stored configuration run alone with `elites run`.
fn solo_digest(sb: &Sandbox, db: &str, run: &str) -> anyhow::Result<String> {
    let out = elites(
        &["status", "--db", db, "--run", run, "--config"],
        &sb.path(""),
    )?;
    ensure!(
        out.code == Some(0),
        "status --config failed: {}",
        out.stderr
    );
    let config = out
        .stdout
        .split("[derived]")
        .next()
        .context("no config")?
        .to_owned();
    let file = sb.path(&format!("{run}.toml"));
    std::fs::write(&file, config)?;
    let solo = sb.path(&format!("{run}-solo.sqlite")).display().to_string();
    let file = file.display().to_string();
    let out = elites(
        &[
            "run",
            "--config",
            &file,
            "--db",
            &solo,
            "--workers",
            "2",
            "--quiet",
        ],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "solo run failed: {}", out.stderr);
    let line = out
        .stdout
        .lines()
        .find(|l| l.starts_with("digest"))
        .context("no digest")?;
    Ok(line
        .split_whitespace()
        .nth(1)
        .context("no digest")?
        .to_owned())
}

/// A CI-sized study with two runs in flight, an embedded and a remote worker, killed
/// with SIGKILL mid-way and resumed: every run finishes with the digest of its config
/// run alone.
pub fn study_runs_match_their_solo_runs_after_a_kill_and_resume() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_pga_config(10))?;
    std::fs::write(sb.path("plan.toml"), PLAN)?;
    let db = sb.path("study.sqlite").display().to_string();
    let mut coordinator = Proc::elites(
        &[
            "study",
            "--plan",
            "plan.toml",
            "--db",
            &db,
            "--workers",
            "1",
            "--listen",
            "127.0.0.1:0",
            "--concurrent",
            "2",
        ],
        &sb.path(""),
    )?;
    let addr = coordinator.grpc_addr()?;
    let _remote = Proc::worker(&addr, 1)?;
    // Kill it once a run has committed a few generations.
    let start = Instant::now();
    loop {
        let listed = runs(&db, &sb.path("")).unwrap_or_default();
        if listed
            .iter()
            .any(|r| r["generation"].as_u64().is_some_and(|g| g >= 3))
        {
            break;
        }
        if let Some(code) = coordinator.exited()? {
            bail!(
                "the study ended ({code:?}) before it was killed:\n{}",
                coordinator.stderr()
            );
        }
        ensure!(start.elapsed() < Duration::from_secs(180), "no progress");
        std::thread::sleep(Duration::from_millis(50));
    }
    // While its process lives, the study is not resumed elsewhere.
    let running = studies(&db, &sb.path(""))?;
    ensure!(
        running.len() == 1 && running[0]["state"] == "running",
        "{running:?}"
    );
    let id = running[0]["study_id"].as_str().context("no id")?;
    let out = elites(
        &[
            "study",
            "--resume",
            "--study",
            id,
            "--db",
            &db,
            "--workers",
            "1",
        ],
        &sb.path(""),
    )?;
    if coordinator.exited()?.is_none() {
        ensure!(
            out.code == Some(1) && out.stderr.contains("looks alive"),
            "a second process resumed a live study: {out:?}"
        );
    }
    coordinator.signal("KILL")?;
    coordinator.wait(Duration::from_secs(10))?;
    let listed = studies(&db, &sb.path(""))?;
    ensure!(listed.len() == 1, "{listed:?}");
    let study = listed[0]["study_id"].as_str().context("no id")?.to_owned();
    ensure!(listed[0]["runs"] == 4, "{listed:?}");
    ensure!(listed[0]["state"] != "finished", "{listed:?}");
    // The killed process's heartbeats are fresh: the resume takes its runs over.
    let out = elites(
        &[
            "study",
            "--resume",
            "--study",
            &study,
            "--db",
            &db,
            "--workers",
            "2",
            "--force",
        ],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "resume failed: {}", out.stderr);
    ensure!(
        out.stdout.lines().next() == Some(&format!("study {study}")),
        "{}",
        out.stdout
    );
    let listed = studies(&db, &sb.path(""))?;
    ensure!(
        listed[0]["state"] == "finished" && listed[0]["finished"] == 4,
        "{listed:?}"
    );
    let all = runs(&db, &sb.path(""))?;
    ensure!(all.len() == 4, "{all:?}");
    let mut seen = Vec::new();
    for r in &all {
        ensure!(r["study_id"] == study.as_str(), "{r}");
        ensure!(r["state"] == "finished", "{r}");
        let label = r["labels"]["descriptor"].as_str().context("no label")?;
        seen.push((label.to_owned(), r["seed"].as_u64().context("no seed")?));
        let run = r["run_id"].as_str().context("no run id")?;
        let digest = r["archive_digest"].as_str().context("no digest")?;
        let solo = solo_digest(&sb, &db, run)?;
        ensure!(digest == solo, "run {run}: study {digest}, alone {solo}");
    }
    seen.sort();
    let want = [
        ("Final xy".to_owned(), 3),
        ("Final xy".to_owned(), 4),
        ("Occupancy L1".to_owned(), 3),
        ("Occupancy L1".to_owned(), 4),
    ];
    ensure!(seen == want, "{seen:?}");
    Ok(())
}

/// A plan with a key no configuration has is refused before anything is stored.
pub fn bad_plans_store_nothing() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_pga_config(10))?;
    let bad = PLAN.replace(
        "\"descriptor.kind\" = \"final_xy\"",
        "\"descriptor.kindd\" = \"final_xy\"",
    );
    std::fs::write(sb.path("plan.toml"), bad)?;
    let db = sb.path("study.sqlite");
    let shown = db.display().to_string();
    let out = elites(
        &[
            "study",
            "--plan",
            "plan.toml",
            "--db",
            &shown,
            "--workers",
            "1",
        ],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(1), "{out:?}");
    ensure!(
        out.stderr.contains("axis.descriptor[1] (\"Final xy\")")
            && out.stderr.contains("descriptor.kindd"),
        "{}",
        out.stderr
    );
    ensure!(!db.exists(), "a database was created");
    Ok(())
}

/// Overrides that keep a shipped plan's runs small enough for a smoke test: two
/// generations of short episodes and small batches, few learner steps, and small
/// tessellations (their k-means and, for `occupancy_sinkhorn`, the archive insertion are
/// what makes the full-size runs slow to start). Every other setting is the plan's.
const SMOKE_SETS: [&str; 14] = [
    "generations=3",
    "env.episode_length=60",
    "emitter.batch_size=8",
    "emitter.initial_batch=8",
    "pga.critic_steps=10",
    "pga.pg_steps=5",
    "cvt.max_iter=3",
    "archive.cells=40",
    "archive.cvt_samples=400",
    "descriptor.occupancy_centroids=40",
    "descriptor.occupancy_cvt_samples=400",
    "metrics.projected_cells=40",
    "metrics.projected_cvt_samples=400",
    "dns.population=40",
];

/// A plan shipped in `studies/` (`file`, with `runs` runs) starts its first and last
/// runs one at a time, is interrupted (SIGINT) once the first has committed a generation,
/// and resumes to the end.
pub fn shipped_plan_starts_and_resumes(file: &str, runs_in_plan: usize) -> anyhow::Result<()> {
    let plan = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../studies")
        .join(file);
    let plan = plan.display().to_string();
    let sb = Sandbox::new(&crate::harness::small_config(1))?;
    let db = sb.path("study.sqlite").display().to_string();
    let selection = format!("0,{}", runs_in_plan - 1);
    let mut args = vec![
        "study",
        "--plan",
        &plan,
        "--db",
        &db,
        "--workers",
        "2",
        "--concurrent",
        "1",
        "--runs",
        &selection,
    ];
    for set in SMOKE_SETS {
        args.extend(["--set", set]);
    }
    let mut coordinator = Proc::elites(&args, &sb.path(""))?;
    let start = Instant::now();
    loop {
        let listed = runs(&db, &sb.path("")).unwrap_or_default();
        if listed.iter().any(|r| r["generation"].as_u64().is_some()) {
            break;
        }
        if let Some(code) = coordinator.exited()? {
            bail!(
                "{file}: the study ended ({code:?}) before it was interrupted:\n{}",
                coordinator.stderr()
            );
        }
        ensure!(
            start.elapsed() < Duration::from_secs(300),
            "{file}: no generation committed:\n{}",
            coordinator.stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    coordinator.signal("INT")?;
    let code = coordinator.wait(Duration::from_secs(300))?;
    ensure!(
        code == Some(130),
        "{file}: interrupted study exited {code:?}:\n{}",
        coordinator.stderr()
    );
    let listed = studies(&db, &sb.path(""))?;
    ensure!(listed.len() == 1 && listed[0]["runs"] == 2, "{listed:?}");
    ensure!(
        listed[0]["finished"].as_u64().is_some_and(|f| f < 2),
        "{file}: the study finished before the interrupt: {listed:?}"
    );
    let id = listed[0]["study_id"].as_str().context("no id")?.to_owned();
    let out = elites(
        &[
            "study",
            "--resume",
            "--study",
            &id,
            "--db",
            &db,
            "--workers",
            "2",
        ],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "{file}: resume failed: {}", out.stderr);
    let listed = studies(&db, &sb.path(""))?;
    ensure!(
        listed[0]["state"] == "finished" && listed[0]["finished"] == 2,
        "{file}: {listed:?}"
    );
    for r in runs(&db, &sb.path(""))? {
        ensure!(r["generation"] == 2, "{file}: {r}");
    }
    Ok(())
}
