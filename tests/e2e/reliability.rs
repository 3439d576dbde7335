//! Defects a hostile peer or a careless operator would find: results the policy made
//! invalid, tasks that exhaust their attempts, mixed reports, messages above gRPC's
//! default 4 MiB, text from the network in the log, lease caps and out-of-range
//! integers. Each test reproduces its defect end to end.

use crate::harness::{Proc, Sandbox, elites, small_config, status_db};
use crate::prober::Prober;
use crate::{GENERATIONS, LONG, Served, digest_of, embedded_status, reference_digest};
use anyhow::{Context, ensure};
use elites_proto::v1::{self as pb, status_service_client::StatusServiceClient};
use std::time::Duration;

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

/// The final status of a served run once its coordinator exited 0.
fn served_status(served: &mut Served) -> anyhow::Result<serde_json::Value> {
    let code = served.coordinator.wait(LONG)?;
    ensure!(
        code == Some(0),
        "coordinator exited with {code:?}:\n{}",
        served.coordinator.stderr()
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "finished", "state {}", s["state"]);
    Ok(s)
}

/// Runs `config` with `extra` arguments embedded (2 workers) and served to one remote
/// worker of `threads` threads; checks that both end with the same archive and returns
/// the served run (still holding its database) and the worker's log.
fn remote_matches_embedded(
    config: &str,
    extra: &[&str],
    threads: usize,
) -> anyhow::Result<(Served, String)> {
    let embedded = embedded_status(config, 2, extra)?;
    let mut served = Served::start_config(config, extra)?;
    let worker = Proc::worker(&served.addr, threads)?;
    let remote = served_status(&mut served)?;
    ensure!(
        digest_of(&remote)? == digest_of(&embedded)?,
        "remote {remote}\nembedded {embedded}\nworker:\n{}",
        worker.stderr()
    );
    Ok((served, worker.stderr()))
}

/// Offspring whose policy overflows (Iso+LineDD with σ_iso = 1e20 gives NaN returns) are
/// reported as policy failures: the run goes on, counts them, and ends with the same
/// archive with embedded or remote workers. Before, their results were rejected three
/// times and the run hung.
pub fn policy_failures_keep_the_run_going_identically() -> anyhow::Result<()> {
    let config = small_config(GENERATIONS);
    let set = ["--set", "emitter.iso_sigma=1e20"];
    let embedded = embedded_status(&config, 2, &set)?;
    let failures = embedded["policy_failures"]
        .as_u64()
        .context("no policy_failures")?;
    ensure!(failures > 0, "expected policy failures: {embedded}");
    ensure!(
        embedded["filled"].as_u64().is_some_and(|f| f > 0),
        "{embedded}"
    );
    let mut served = Served::start_config(&config, &set)?;
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 2)?;
    let remote = served_status(&mut served)?;
    ensure!(
        digest_of(&remote)? == digest_of(&embedded)?,
        "remote {remote}\nembedded {embedded}"
    );
    ensure!(remote["policy_failures"] == embedded["policy_failures"]);
    Ok(())
}

/// A task whose attempts all end in rejected results stops the run with an error naming
/// the task and the last reason, and leaves it `interrupted`. Before, it hung.
pub fn exhausted_task_stops_the_run_with_an_error() -> anyhow::Result<()> {
    let mut served = Served::start(&[])?;
    runtime()?.block_on(async {
        let mut prober = Prober::register(&served.addr, "prober").await?;
        for attempt in 1..=3 {
            let task = prober.lease(1).await?.remove(0);
            ensure!(task.index == 0 && task.attempt == attempt, "{task:?}");
            let dim = 32;
            let bad = Prober::forged(&task, f32::NAN, &vec![1.0 / dim as f32; dim]);
            match prober.report(vec![bad]).await {
                Err(s) if s.code() == tonic::Code::InvalidArgument => {}
                other => anyhow::bail!("expected INVALID_ARGUMENT, got {other:?}"),
            }
        }
        Ok(())
    })?;
    let code = served.coordinator.wait(Duration::from_secs(60))?;
    let stderr = served.coordinator.stderr();
    ensure!(code == Some(1), "exit code {code:?}:\n{stderr}");
    ensure!(
        stderr.contains("task g0/t0 failed 3 times") && stderr.contains("fitness NaN"),
        "{stderr}"
    );
    let s = status_db(&served.db(), &served.sb.path(""))?;
    ensure!(s["state"] == "interrupted", "state {}", s["state"]);
    Ok(())
}

/// One malformed result does not discard the valid results reported with it.
pub fn a_bad_result_does_not_discard_the_good_ones() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let served = Served::start(&[])?;
    runtime()?.block_on(async {
        let mut prober = Prober::register(&served.addr, "prober").await?;
        let tasks = prober.lease(2).await?;
        ensure!(tasks.len() == 2, "{tasks:?}");
        let mut evaluator = prober.evaluator(&tasks[0]).await?;
        let bad = Prober::forged(&tasks[0], -1.0, &[0.5; 3]);
        let good = Prober::honest(&mut evaluator, &tasks[1])?;
        let reply = prober.report(vec![bad, good]).await?;
        ensure!(
            reply.verdicts
                == vec![
                    pb::ResultVerdict::Rejected as i32,
                    pb::ResultVerdict::Accepted as i32
                ],
            "{reply:?}"
        );
        ensure!(
            reply.rejections.len() == 1 && reply.rejections[0].contains("descriptor has 3 values"),
            "{reply:?}"
        );
        Ok(())
    })?;
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 1)?;
    let digest = served.finish()?;
    ensure!(digest == reference, "{digest}, reference {reference}");
    Ok(())
}

/// Genomes of a [512, 512] policy (about 1 MB each) reach a remote worker holding 16
/// tasks: poll replies above 4 MiB. Before, the worker retried forever.
pub fn large_genomes_reach_remote_workers() -> anyhow::Result<()> {
    let config = small_config(3);
    let set = ["--set", "policy.hidden=[512, 512]"];
    let (_, log) = remote_matches_embedded(&config, &set, 4)?;
    ensure!(
        !log.contains("too large") && !log.contains("exceeded"),
        "worker log:\n{log}"
    );
    Ok(())
}

/// PGA on AntMaze with 6 episodes per evaluation: results of up to 4.9 MB each, eight at
/// a time from a worker with 8 threads. Reports are split below the coordinator's limit
/// and the archive equals the embedded run's. Before, the reports were dropped.
pub fn ant_maze_reports_beyond_4_mib_arrive_whole() -> anyhow::Result<()> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/ant_maze.toml");
    let config = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let set = [
        "--set",
        "evaluation.episodes=6",
        "--set",
        "generations=2",
        "--set",
        "emitter.batch_size=8",
        "--set",
        "emitter.initial_batch=8",
        "--set",
        "archive.cells=16",
        "--set",
        "archive.cvt_samples=500",
        "--set",
        "pga.replay_capacity=200000",
        "--set",
        "pga.critic_hidden=[32, 32]",
        "--set",
        "pga.critic_steps=5",
        "--set",
        "pga.pg_steps=2",
        "--set",
        "pga.batch_size=32",
    ];
    let (served, log) = remote_matches_embedded(&config, &set, 8)?;
    ensure!(
        !log.contains("rejected") && !log.contains("report failed"),
        "worker log:\n{log}"
    );
    // Generation 0's transitions prove that the results were above 4 MiB: rows of
    // 2 * 29 + 8 + 2 floats.
    let rows = generation_rows(&served.db(), 0)?;
    let bytes_per_result = rows * 68 * 4 / 8;
    ensure!(
        bytes_per_result > 4 << 20,
        "results of {bytes_per_result} bytes on average do not test the limit"
    );
    Ok(())
}

/// Transitions generation `g` appended to the replay buffer of the database's run.
fn generation_rows(db: &std::path::Path, g: i64) -> anyhow::Result<u64> {
    runtime()?.block_on(async {
        use sqlx::Connection;
        let mut conn =
            sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display())).await?;
        let rows: i64 = sqlx::query_scalar("SELECT rows FROM replay_chunks WHERE generation = ?")
            .bind(g)
            .fetch_one(&mut conn)
            .await?;
        Ok(u64::try_from(rows)?)
    })
}

/// A 3 MB host name with a newline and ANSI codes, a flood of bad reports and a 100 KB
/// run id: the log stays small, forges no line, and errors do not echo the input.
pub fn hostile_text_stays_out_of_the_log() -> anyhow::Result<()> {
    let served = Served::start(&[])?;
    let forged_line = "2026-01-01T00:00:00.000000Z  INFO elites_coordinator: forged";
    let hostname = format!("evil\n{forged_line}\u{1b}[2J{}", "x".repeat(3_000_000));
    let long_id = "r".repeat(100_000);
    runtime()?.block_on(async {
        let mut prober = Prober::register(&served.addr, &hostname).await?;
        let task = prober.lease(1).await?.remove(0);
        for _ in 0..300 {
            let mut bad = Prober::forged(&task, -1.0, &[0.0; 32]);
            bad.run_id = format!("{long_id}\n{forged_line}");
            let Err(s) = prober.report(vec![bad]).await else {
                anyhow::bail!("a result of an unknown run was accepted");
            };
            ensure!(s.code() == tonic::Code::NotFound, "{s:?}");
            ensure!(
                s.message().len() < 300,
                "echoed {} bytes",
                s.message().len()
            );
        }
        let mut status = StatusServiceClient::connect(served.addr.clone()).await?;
        let err = status
            .get_run_status(pb::GetRunStatusRequest {
                run_id: long_id.clone(),
            })
            .await
            .err()
            .context("an unknown run has a status")?;
        ensure!(
            err.message().len() < 300,
            "echoed {} bytes",
            err.message().len()
        );
        let err = status
            .get_elite(pb::GetEliteRequest {
                run_id: long_id.clone(),
                cell: 0,
            })
            .await
            .err()
            .context("an unknown run has an elite")?;
        ensure!(
            err.message().len() < 300,
            "echoed {} bytes",
            err.message().len()
        );
        Ok(())
    })?;
    std::thread::sleep(Duration::from_millis(300));
    let log = served.coordinator.stderr();
    ensure!(log.len() < 100_000, "the log grew to {} bytes", log.len());
    ensure!(
        !log.lines().any(|l| l.starts_with(forged_line)),
        "a forged line reached the log:\n{log}"
    );
    ensure!(!log.contains("\u{1b}[2J"), "raw ANSI codes reached the log");
    let rejected = log
        .lines()
        .filter(|l| l.contains("rejected result"))
        .count();
    ensure!(
        (1..=25).contains(&rejected),
        "{rejected} rejection lines from one peer"
    );
    Ok(())
}

/// A worker holds at most `lease.max_leases_per_worker` leases whatever free slots it
/// claims, registrations that never poll are not connected workers, and the run still
/// ends with the reference archive.
pub fn leases_are_capped_per_worker() -> anyhow::Result<()> {
    let reference = reference_digest()?;
    let served = Served::start(&["--set", "lease.max_leases_per_worker=5"])?;
    runtime()?.block_on(async {
        let mut greedy = Prober::register(&served.addr, "greedy").await?;
        ensure!(
            greedy.registration.max_leases == 5,
            "{:?}",
            greedy.registration
        );
        ensure!(greedy.registration.max_request_bytes >= 32 << 20);
        ensure!(greedy.registration.max_reply_bytes >= 32 << 20);
        let mut status = StatusServiceClient::connect(served.addr.clone()).await?;
        let connected = |s: pb::RunStatus| s.connected_workers;
        let _silent = Prober::register(&served.addr, "silent").await?;
        let tasks = greedy.lease(u32::MAX).await?;
        ensure!(tasks.len() == 5, "{} tasks leased", tasks.len());
        ensure!(greedy.poll(u32::MAX).await?.is_empty());
        let s = status
            .get_run_status(pb::GetRunStatusRequest::default())
            .await?
            .into_inner();
        ensure!(connected(s) == 1, "only the polling worker is connected");
        Ok(())
    })?;
    // The greedy prober stops polling: it is lost and its leases go back.
    let _w1 = Proc::worker(&served.addr, 1)?;
    let _w2 = Proc::worker(&served.addr, 2)?;
    let digest = served.finish()?;
    ensure!(digest == reference, "{digest}, reference {reference}");
    Ok(())
}

/// Integers beyond what a configuration holds are refused naming the key, and nothing
/// is stored.
pub fn out_of_range_integers_are_refused_by_key() -> anyhow::Result<()> {
    let sb = Sandbox::new(&small_config(2))?;
    let config = sb.config().display().to_string();
    for args in [
        vec!["--seed", "18446744073709551615"],
        vec!["--set", "generations=99999999999999999999"],
    ] {
        let mut all = vec![
            "run",
            "--config",
            &config,
            "--db",
            "x.sqlite",
            "--workers",
            "1",
        ];
        all.extend(args.iter().copied());
        let out = elites(&all, &sb.path(""))?;
        ensure!(
            out.code == Some(1),
            "{args:?}: {:?}\n{}",
            out.code,
            out.stderr
        );
        ensure!(
            out.stderr.contains("out of range") && !out.stderr.contains("invalid type"),
            "{args:?}: {}",
            out.stderr
        );
        ensure!(!sb.path("x.sqlite").exists(), "a database was created");
    }
    Ok(())
}
