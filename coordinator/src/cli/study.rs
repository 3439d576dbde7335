//! `elites study` and `elites studies`: a study's runs with progress lines, and the list of
//! a database's studies.

use super::run::cancel_on_signal;
use crate::driver::{RunOutcome, unix_ms};
use crate::status::STALE_AFTER_MS;
use crate::storage::{RunState, Store, StudyRecord};
use crate::study::plan::StudyPlan;
use crate::study::runner::{StudyEvent, StudyOptions, StudyStart, run_study};
use anyhow::{Context, bail};
use serde::Serialize;
use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use tokio_util::sync::CancellationToken;

/// What `elites study` was asked for.
pub(super) struct StudyRequest {
    pub plan: Option<PathBuf>,
    pub resume: Option<String>,
    pub force: bool,
    pub set: Vec<String>,
    pub db: PathBuf,
    pub workers: usize,
    pub listen: Option<SocketAddr>,
    pub concurrent: Option<usize>,
    pub runs: Option<String>,
}

/// Runs (or resumes) a study to its end; exit code 130 when interrupted.
pub(super) async fn execute(r: StudyRequest) -> anyhow::Result<ExitCode> {
    if r.workers == 0 && r.listen.is_none() {
        bail!("no workers: give --workers N (at least 1), or --listen ADDR for remote workers");
    }
    if r.concurrent == Some(0) {
        bail!("--concurrent must be at least 1");
    }
    let start = match (&r.plan, &r.resume) {
        (Some(path), None) => {
            let mut plan = StudyPlan::load(path, &r.set)?;
            if let Some(spec) = &r.runs {
                plan.select_runs(spec)?;
            }
            StudyStart::New {
                plan: Box::new(plan),
                plan_path: path.display().to_string(),
                cli_sets: r.set.clone(),
            }
        }
        (None, Some(study)) => {
            if !r.set.is_empty() {
                bail!(
                    "--set applies to new studies only: a resumed study keeps its runs' configurations"
                );
            }
            StudyStart::Resume {
                study: study.clone(),
                force: r.force,
            }
        }
        _ => bail!("give --plan PLAN.toml for a new study, or --resume STUDY_ID"),
    };
    let listener = match r.listen {
        Some(addr) => Some(
            tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("cannot listen on {addr}"))?,
        ),
        None => None,
    };
    let shutdown = CancellationToken::new();
    cancel_on_signal(shutdown.clone());
    let db = r.db.display().to_string();
    let started = Instant::now();
    let mut totals: HashMap<usize, u64> = HashMap::new();
    let mut tell = |event: StudyEvent<'_>| match event {
        StudyEvent::Study { id, created, runs } => {
            // The first line of stdout names the study.
            println!("study {id}");
            if created {
                eprintln!("study {id} created in {db} with {runs} runs");
            } else {
                eprintln!("resuming study {id} from {db} ({runs} runs)");
            }
        }
        StudyEvent::Serving(addr) => eprintln!("serving gRPC on {addr}"),
        StudyEvent::Tessellating(..) => {}
        StudyEvent::RunStarted {
            position,
            run,
            what,
        } => eprintln!("run {position} ({what}): {run} started"),
        StudyEvent::Generation { position, report } => {
            let total = report.generations_total;
            totals.insert(position, total);
            let done = report.generation + 1;
            if done == total || done.is_multiple_of((total / 10).max(1)) {
                eprintln!(
                    "run {position}: generation {done}/{total}, coverage {}, max fitness {}",
                    super::percent(report.metrics.coverage, 1),
                    report
                        .metrics
                        .max_fitness
                        .map_or_else(|| "-".into(), |m| format!("{m:.4}"))
                );
            }
        }
        StudyEvent::RunEnded {
            position,
            run,
            outcome,
        } => eprintln!(
            "run {position}: {run} {}",
            match outcome {
                RunOutcome::Finished => "finished",
                RunOutcome::Interrupted => "interrupted",
            }
        ),
        StudyEvent::Progress {
            finished,
            in_flight,
            waiting,
        } => eprintln!(
            "study: {finished} finished, {in_flight} in flight, {waiting} waiting ({:.0} s)",
            started.elapsed().as_secs_f64()
        ),
    };
    let ended = run_study(
        start,
        StudyOptions {
            db: r.db.clone(),
            workers: r.workers,
            listener,
            concurrent: r.concurrent,
        },
        &shutdown,
        &mut tell,
    )
    .await?;
    eprintln!(
        "study {}: {} of {} runs finished",
        ended.study_id, ended.finished, ended.runs
    );
    match ended.outcome {
        RunOutcome::Finished => Ok(ExitCode::SUCCESS),
        RunOutcome::Interrupted => {
            eprintln!(
                "interrupted; continue with: elites study --resume {} --db {db}",
                ended.study_id
            );
            Ok(ExitCode::from(130))
        }
    }
}

/// One study as `elites studies --json` prints it.
#[derive(Debug, Serialize)]
struct StudyListing {
    study_id: String,
    name: String,
    runs: usize,
    finished: usize,
    state: &'static str,
    created_at_ms: i64,
}

/// The state of a study from its runs': `finished` when every run is, `running` while a
/// run's process is alive, `interrupted` otherwise.
async fn listing(store: &Store, study: &StudyRecord) -> anyhow::Result<StudyListing> {
    let (mut finished, mut alive) = (0, false);
    let now = unix_ms();
    for run in study.runs.iter().filter_map(|r| r.run_id.as_deref()) {
        let s = store.run_summary(run).await?;
        match s.state {
            RunState::Finished => finished += 1,
            RunState::Running if now - s.heartbeat_at_ms < STALE_AFTER_MS => alive = true,
            _ => {}
        }
    }
    let state = if finished == study.runs.len() {
        "finished"
    } else if alive {
        "running"
    } else {
        "interrupted"
    };
    Ok(StudyListing {
        study_id: study.study_id.clone(),
        name: study.name.clone(),
        runs: study.runs.len(),
        finished,
        state,
        created_at_ms: study.created_at_ms,
    })
}

/// `elites studies --db F [--json]`.
pub(super) async fn studies(db: &std::path::Path, json: bool) -> anyhow::Result<ExitCode> {
    let store = Store::open_existing(db).await?;
    let mut out = Vec::new();
    for study in store.list_studies().await? {
        out.push(listing(&store, &study).await?);
    }
    store.close().await;
    if json {
        println!("{}", serde_json::to_string(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    if out.is_empty() {
        println!("no studies in {}", db.display());
        return Ok(ExitCode::SUCCESS);
    }
    println!("{:<14} {:<12} {:>9}  name", "study", "state", "finished");
    for s in out {
        println!(
            "{:<14} {:<12} {:>9}  {}",
            s.study_id,
            s.state,
            format!("{}/{}", s.finished, s.runs),
            s.name
        );
    }
    Ok(ExitCode::SUCCESS)
}
