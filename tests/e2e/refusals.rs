//! End-to-end tests of what a coordinator refuses: bad configs, foreign databases,
//! unknown runs, concurrent starts and resumes of one run, refused starts, and a forced
//! resume that stops the live coordinator.

use super::*;

pub fn bad_config_changes_nothing() -> anyhow::Result<()> {
    reference_digest()?;
    let sb = Sandbox::new(&small_config(3))?;
    let db = sb.path("keep.sqlite");
    let dbs = db.display().to_string();
    let config = sb.config().display().to_string();
    let out = elites(
        &["run", "--config", &config, "--db", &dbs, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "{}", out.stderr);
    let snapshot = || -> anyhow::Result<(Vec<u8>, Option<Vec<u8>>)> {
        let wal = sb.path("keep.sqlite-wal");
        Ok((
            std::fs::read(&db)?,
            wal.exists().then(|| std::fs::read(&wal)).transpose()?,
        ))
    };
    let before = snapshot()?;
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--set".into(), "emitter.iso_sigmaa=0.1".into()],
            "emitter.iso_sigmaa",
        ),
        (
            vec!["--set".into(), "archive.cells=0".into()],
            "archive.cells",
        ),
        (vec!["--set".into(), "env.name=moon".into()], "env.name"),
        (
            vec!["--set".into(), "policy.hidden=oops".into()],
            "policy.hidden",
        ),
    ];
    for (extra, key) in cases {
        let mut args = vec!["run", "--config", &config, "--db", &dbs, "--workers", "1"];
        args.extend(extra.iter().map(String::as_str));
        let out = elites(&args, &sb.path(""))?;
        ensure!(
            out.code == Some(1),
            "{extra:?} should fail, got {:?}",
            out.code
        );
        ensure!(
            out.stderr.contains(key),
            "error for {extra:?} does not name `{key}`: {}",
            out.stderr
        );
    }
    std::fs::write(
        sb.path("bad.toml"),
        "[emitter]\nbatch_size = 128\nunknown_key = 1\n",
    )?;
    let bad = sb.path("bad.toml").display().to_string();
    let out = elites(&["run", "--config", &bad, "--db", &dbs], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("emitter.unknown_key"),
        "{}",
        out.stderr
    );
    std::fs::write(sb.path("broken.toml"), "[emitter\n")?;
    let broken = sb.path("broken.toml").display().to_string();
    let out = elites(&["run", "--config", &broken, "--db", &dbs], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("not valid TOML"),
        "{}",
        out.stderr
    );
    ensure!(snapshot()? == before, "the database changed");
    let runs = elites(&["runs", "--db", &dbs, "--json"], &sb.path(""))?;
    let list: serde_json::Value = serde_json::from_str(runs.stdout.trim())?;
    ensure!(list.as_array().map(Vec::len) == Some(1), "{list}");
    Ok(())
}

pub fn foreign_database_is_refused() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_config(2))?;
    let path = sb.path("notes.sqlite");
    std::fs::write(&path, "these are my notes, not a database\n")?;
    let before = std::fs::read(&path)?;
    let p = path.display().to_string();
    let config = sb.config().display().to_string();
    for args in [
        vec!["run", "--config", &config, "--db", &p, "--workers", "1"],
        vec!["status", "--db", &p],
        vec!["runs", "--db", &p],
        vec!["resume", "--db", &p, "--run", "x"],
    ] {
        let out = elites(&args, &sb.path(""))?;
        ensure!(out.code == Some(1), "{args:?}: {:?}", out.code);
        ensure!(
            out.stderr.contains("not an elites database"),
            "{args:?}: {}",
            out.stderr
        );
    }
    ensure!(std::fs::read(&path)? == before, "the foreign file changed");
    let missing = sb.path("missing.sqlite");
    let out = elites(
        &["status", "--db", &missing.display().to_string()],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(1) && !missing.exists(), "{}", out.stderr);
    Ok(())
}

pub fn unknown_run_is_an_error() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_config(2))?;
    let db = sb.path("r.sqlite").display().to_string();
    let config = sb.config().display().to_string();
    let run = |extra: &[&str]| -> anyhow::Result<serde_json::Value> {
        let mut args = vec!["run", "--config", &config, "--db", &db, "--workers", "1"];
        args.extend_from_slice(extra);
        let out = elites(&args, &sb.path(""))?;
        ensure!(out.code == Some(0), "{}", out.stderr);
        status_db(&sb.path("r.sqlite"), &sb.path(""))
    };
    let a = run(&[])?;
    // --seed and --generations override the file; another seed gives another archive.
    let b = run(&["--seed", "5", "--generations", "3"])?;
    ensure!(
        b["seed"] == 5 && b["generations_total"] == 3 && b["generation"] == 2,
        "{b}"
    );
    ensure!(
        a["archive_digest"] != b["archive_digest"],
        "different seeds gave the same archive"
    );
    let out = elites(&["status", "--db", &db, "--run", "r-nope"], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("r-nope"),
        "{}",
        out.stderr
    );
    let out = elites(&["resume", "--db", &db, "--run", "r-nope"], &sb.path(""))?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("r-nope"),
        "{}",
        out.stderr
    );
    Ok(())
}

/// The runs of `db` as `(run_id, state)`, from `elites runs --db DB --json`.
fn listed_runs(
    db: &std::path::Path,
    cwd: &std::path::Path,
) -> anyhow::Result<Vec<(String, String)>> {
    let out = elites(&["runs", "--db", &db.display().to_string(), "--json"], cwd)?;
    ensure!(out.code == Some(0), "runs failed: {}", out.stderr);
    let list: serde_json::Value = serde_json::from_str(out.stdout.trim())?;
    list.as_array()
        .context("runs --json is not an array")?
        .iter()
        .map(|r| {
            Ok((
                r["run_id"].as_str().context("run_id")?.to_string(),
                r["state"].as_str().context("state")?.to_string(),
            ))
        })
        .collect()
}

/// Sets the archive digest recorded with the last committed generation of `run`, as a
/// damaged database would have it; returns the digest it replaced.
fn set_latest_digest(db: &std::path::Path, run: &str, digest: &str) -> anyhow::Result<String> {
    use sqlx::Connection;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let options = sqlx::sqlite::SqliteConnectOptions::new().filename(db);
        let mut conn = sqlx::SqliteConnection::connect_with(&options).await?;
        let latest = "run_id = ?1 AND generation = \
                      (SELECT last_generation FROM runs WHERE run_id = ?1)";
        let old: String = sqlx::query_scalar(&format!(
            "SELECT archive_digest FROM generations WHERE {latest}"
        ))
        .bind(run)
        .fetch_one(&mut conn)
        .await?;
        sqlx::query(&format!(
            "UPDATE generations SET archive_digest = ?2 WHERE {latest}"
        ))
        .bind(run)
        .bind(digest)
        .execute(&mut conn)
        .await?;
        conn.close().await?;
        Ok(old)
    })
}

/// Several `elites run` started at the same moment on one new database file all succeed:
/// one creates the schema, the others wait for it and use it.
pub fn concurrent_runs_create_one_database() -> anyhow::Result<()> {
    const PROCESSES: usize = 4;
    const TRIES: usize = 3;
    for attempt in 0..TRIES {
        let sb = Sandbox::new(&small_config(3))?;
        let db = sb.path("shared.sqlite");
        let dbs = db.display().to_string();
        let config = sb.config().display().to_string();
        let args = [
            "run",
            "--config",
            &config,
            "--db",
            &dbs,
            "--workers",
            "1",
            "--quiet",
        ];
        let mut runs = (0..PROCESSES)
            .map(|_| Proc::elites(&args, &sb.path("")))
            .collect::<anyhow::Result<Vec<_>>>()?;
        for run in &mut runs {
            let code = run.wait(LONG)?;
            ensure!(
                code == Some(0),
                "try {attempt}: a concurrent run exited with {code:?}:\n{}",
                run.stderr()
            );
        }
        let listed = listed_runs(&db, &sb.path(""))?;
        ensure!(
            listed.len() == PROCESSES && listed.iter().all(|(_, state)| state == "finished"),
            "try {attempt}: {listed:?}"
        );
    }
    Ok(())
}

/// Interrupts a served run of the test configuration after generation 2 with SIGINT;
/// returns its sandbox (database `runs.sqlite`) and run id.
fn interrupted_run() -> anyhow::Result<(Sandbox, String)> {
    let mut served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    wait_generation(&served.db(), &served.sb.path(""), 2, LONG)?;
    served.coordinator.signal("INT")?;
    let code = served.coordinator.wait(LONG)?;
    ensure!(code == Some(130), "interrupted run exited with {code:?}");
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "interrupted", "state {}", s["state"]);
    let run_id = s["run_id"].as_str().context("run_id")?.to_string();
    Ok((served.sb, run_id))
}

/// Two `elites resume` of one interrupted run at the same moment: exactly one claims and
/// continues the run, the other refuses; the run ends as an uninterrupted one would.
pub fn concurrent_resumes_let_one_proceed() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let (sb, run_id) = interrupted_run()?;
    let db = sb.path("runs.sqlite");
    let dbs = db.display().to_string();
    // Remote workers only: the run cannot advance until the test gives it a worker, so the
    // loser's claim certainly meets a live run.
    let args = [
        "resume",
        "--db",
        &dbs,
        "--run",
        &run_id,
        "--listen",
        "127.0.0.1:0",
        "--workers",
        "0",
        "--quiet",
    ];
    let mut a = Proc::elites(&args, &sb.path(""))?;
    let mut b = Proc::elites(&args, &sb.path(""))?;
    let started = Instant::now();
    let (mut winner, mut loser) = loop {
        let serving = |p: &Proc| p.stderr().contains("serving gRPC on ");
        let (a_serving, b_serving) = (serving(&a), serving(&b));
        ensure!(
            !(a_serving && b_serving),
            "both resumes started the run:\n{}\n---\n{}",
            a.stderr(),
            b.stderr()
        );
        match (a.exited()?, b.exited()?) {
            (Some(_), Some(_)) => {
                bail!("both resumes exited:\n{}\n---\n{}", a.stderr(), b.stderr())
            }
            (Some(_), None) if b_serving => break (b, a),
            (None, Some(_)) if a_serving => break (a, b),
            _ => {}
        }
        ensure!(
            started.elapsed() < LONG,
            "no resume won:\n{}\n---\n{}",
            a.stderr(),
            b.stderr()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let code = loser.wait(LONG)?;
    let refusal = loser.stderr();
    ensure!(
        code == Some(1),
        "the refused resume exited with {code:?}:\n{refusal}"
    );
    for needle in [run_id.as_str(), "heartbeat", "--force"] {
        ensure!(
            refusal.contains(needle),
            "the refusal does not say `{needle}`:\n{refusal}"
        );
    }
    let addr = winner.grpc_addr()?;
    let _w = Proc::worker(&addr, 2)?;
    let code = winner.wait(LONG)?;
    ensure!(
        code == Some(0),
        "the resumed run exited with {code:?}:\n{}",
        winner.stderr()
    );
    let s = status_db(&db, &sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    let digest = digest_of(&s)?;
    ensure!(
        digest == reference,
        "after concurrent resumes: {digest}, reference {reference}"
    );
    Ok(())
}

/// Starts that cannot go ahead (no workers at all, a listen address in use) fail before
/// they create or claim a run: no new run appears and an interrupted run stays interrupted.
pub fn refused_starts_leave_no_running_run() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let (sb, run_id) = interrupted_run()?;
    let db = sb.path("runs.sqlite");
    let dbs = db.display().to_string();
    std::fs::write(sb.path("new.toml"), small_config(GENERATIONS))?;
    let config = sb.path("new.toml").display().to_string();
    let before = listed_runs(&db, &sb.path(""))?;
    ensure!(
        before == vec![(run_id.clone(), "interrupted".to_string())],
        "{before:?}"
    );
    let taken = std::net::TcpListener::bind("127.0.0.1:0")?;
    let busy = taken.local_addr()?.to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["run", "--config", &config, "--db", &dbs, "--workers", "0"],
            "no workers",
        ),
        (
            vec![
                "serve", "--config", &config, "--db", &dbs, "--listen", &busy,
            ],
            "cannot listen on",
        ),
        (
            vec![
                "run",
                "--config",
                &config,
                "--db",
                &dbs,
                "--workers",
                "1",
                "--listen",
                &busy,
            ],
            "cannot listen on",
        ),
        (
            vec!["resume", "--db", &dbs, "--run", &run_id, "--workers", "0"],
            "no workers",
        ),
        (
            vec!["resume", "--db", &dbs, "--run", &run_id, "--listen", &busy],
            "cannot listen on",
        ),
    ];
    for (args, needle) in cases {
        let out = elites(&args, &sb.path(""))?;
        ensure!(
            out.code == Some(1),
            "{args:?} exited with {:?}:\n{}",
            out.code,
            out.stderr
        );
        ensure!(
            out.stderr.contains(needle),
            "{args:?} does not say `{needle}`:\n{}",
            out.stderr
        );
        let after = listed_runs(&db, &sb.path(""))?;
        ensure!(after == before, "{args:?} left the runs {after:?}");
    }
    drop(taken);

    // A resume that fails after its claim (here: the stored archive no longer matches its
    // recorded digest) releases the run again.
    let recorded = set_latest_digest(&db, &run_id, "tampered")?;
    let out = elites(
        &["resume", "--db", &dbs, "--run", &run_id, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(
        out.code == Some(1) && out.stderr.contains("inconsistent"),
        "resume of an inconsistent run exited with {:?}:\n{}",
        out.code,
        out.stderr
    );
    let after = listed_runs(&db, &sb.path(""))?;
    ensure!(after == before, "the failed resume left the runs {after:?}");
    set_latest_digest(&db, &run_id, &recorded)?;

    // Nothing is left claimed: a plain resume continues the run.
    let out = elites(
        &["resume", "--db", &dbs, "--run", &run_id, "--workers", "1"],
        &sb.path(""),
    )?;
    ensure!(out.code == Some(0), "resume failed:\n{}", out.stderr);
    let digest = digest_of(&status_db(&db, &sb.path(""))?)?;
    ensure!(
        digest == reference,
        "resumed after refused starts: {digest}, reference {reference}"
    );
    Ok(())
}

/// `resume --force` of a live run takes it over: the coordinator that advanced it notices at
/// its next write, stops with an error and leaves the run alone; the new one finishes it.
pub fn forced_resume_stops_the_live_coordinator() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let mut served = Served::start(&[])?;
    let _w = slow_worker(&served.addr, 3)?;
    let seen = wait_generation(&served.db(), &served.sb.path(""), 2, LONG)?;
    let run_id = seen["run_id"].as_str().context("run_id")?.to_string();
    let db = served.db().display().to_string();
    let mut taker = Proc::elites(
        &[
            "resume",
            "--db",
            &db,
            "--run",
            &run_id,
            "--workers",
            "1",
            "--force",
            "--quiet",
        ],
        &served.sb.path(""),
    )?;
    let code = served.coordinator.wait(LONG)?;
    let stopped = served.coordinator.stderr();
    ensure!(
        code == Some(1),
        "the coordinator that lost the run exited with {code:?}:\n{stopped}"
    );
    ensure!(
        stopped.contains(&run_id) && stopped.contains("no longer owned by this process"),
        "{stopped}"
    );
    let code = taker.wait(LONG)?;
    ensure!(
        code == Some(0),
        "the forced resume exited with {code:?}:\n{}",
        taker.stderr()
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    let digest = digest_of(&s)?;
    ensure!(
        digest == reference,
        "after a forced takeover: {digest}, reference {reference}"
    );
    Ok(())
}
