//! Running a study: its runs, up to K at once, on one engine shared by embedded and remote
//! workers.
//!
//! Each run is an ordinary run with its own driver, claim, heartbeat and commits; it is
//! created when its turn comes (creating one computes its tessellations). Runs only share
//! workers: a run's archive depends on its configuration and seed alone, so every run ends
//! with the digest it would have run alone, whatever K, the workers or a restart. While
//! one run trains its critics or inserts its offspring, the workers roll out another's.

use crate::config::RunConfig;
use crate::driver::{Driver, GenerationReport, RunOutcome, unix_ms};
use crate::embedded::EmbeddedWorkers;
use crate::engine::{Engine, EngineOptions};
use crate::service;
use crate::session::{self, Event, SessionError};
use crate::setup::Tessellation;
use crate::status::STALE_AFTER_MS;
use crate::storage::{PlannedRunRecord, RunState, Store, StoreError, StudyRecord};
use crate::study::plan::{StudyPlan, describe};
use crate::wire_limits::{MessageSizes, WireLimits};
use elites_common::cvt::{Centroids, KMeansProgress};
use elites_common::ids::RunId;
use elites_common::task::SpecBundle;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;

/// Which study to run.
#[derive(Debug)]
pub enum StudyStart {
    /// A new study of this plan.
    New {
        /// The plan, validated.
        plan: Box<StudyPlan>,
        /// Where it was read from.
        plan_path: String,
        /// The command line's `--set` arguments (already applied to the plan's runs).
        cli_sets: Vec<String>,
    },
    /// A stored study: its unfinished runs.
    Resume {
        /// The study's id.
        study: String,
        /// Take runs over even if their process looks alive.
        force: bool,
    },
}

/// What a study needs besides its start.
#[derive(Debug)]
pub struct StudyOptions {
    /// The SQLite database of the study and its runs.
    pub db: PathBuf,
    /// Embedded workers.
    pub workers: usize,
    /// A listener to serve gRPC on (status queries, remote workers), bound by the caller.
    pub listener: Option<TcpListener>,
    /// Most runs in flight at once; `None`: [`DEFAULT_CONCURRENT`].
    pub concurrent: Option<usize>,
}

/// Runs in flight when the command line does not say: two, so that the workers roll out
/// one run's offspring while the other trains its critics or inserts.
pub const DEFAULT_CONCURRENT: usize = 2;

/// What a study tells while it goes.
#[derive(Debug)]
pub enum StudyEvent<'a> {
    /// The study was created, or is resumed.
    Study {
        /// Its id.
        id: &'a str,
        /// Whether it was just created.
        created: bool,
        /// Its runs.
        runs: usize,
    },
    /// gRPC is served on this address.
    Serving(SocketAddr),
    /// A tessellation of the run being created progresses.
    Tessellating(usize, Tessellation, KMeansProgress),
    /// A run started (created or resumed).
    RunStarted {
        /// Its position in the study.
        position: usize,
        /// Its id.
        run: &'a RunId,
        /// Its labels and seed, as text.
        what: &'a str,
    },
    /// A run committed a generation.
    Generation {
        /// Its position.
        position: usize,
        /// The report.
        report: &'a GenerationReport,
    },
    /// A run ended.
    RunEnded {
        /// Its position.
        position: usize,
        /// Its id.
        run: &'a RunId,
        /// How.
        outcome: RunOutcome,
    },
    /// Runs finished, in flight and waiting.
    Progress {
        /// Finished runs.
        finished: usize,
        /// Runs in flight.
        in_flight: usize,
        /// Runs not started yet in this process.
        waiting: usize,
    },
}

/// Receives a study's events.
pub type StudyEvents<'a> = &'a mut (dyn FnMut(StudyEvent<'_>) + Send);

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// Neither embedded workers nor a listener for remote ones.
    #[error("no workers: neither embedded workers nor a listener for remote workers")]
    NoWorkers,
    /// `--concurrent 0`.
    #[error("--concurrent must be at least 1")]
    NoConcurrency,
    /// The database refused an operation.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A run's configuration, stored with the study, is invalid.
    #[error("study {study}, run {position}: its stored configuration is invalid")]
    Config {
        /// The study.
        study: String,
        /// The run's position.
        position: usize,
        /// Why.
        #[source]
        source: crate::config::ConfigError,
    },
    /// The messages of a run could not be sized.
    #[error("study {study}, run {position}: cannot size its messages: {reason}")]
    WireLimits {
        /// The study.
        study: String,
        /// The run's position.
        position: usize,
        /// Why.
        reason: String,
    },
    /// A run could not start or stopped with an error.
    #[error("study {study}, run {position} ({what})")]
    Run {
        /// The study.
        study: String,
        /// The run's position.
        position: usize,
        /// Its labels and seed.
        what: String,
        /// Why.
        #[source]
        source: Box<SessionError>,
    },
    /// The gRPC server could not be built.
    #[error(transparent)]
    Serve(#[from] service::ServeError),
    /// The embedded workers' threads could not be started.
    #[error("cannot start the embedded workers")]
    Workers(#[source] std::io::Error),
}

/// How a study ended.
#[derive(Debug)]
pub struct StudyEnded {
    /// The study.
    pub study_id: String,
    /// Whether every run finished (`Finished`) or the study was interrupted.
    pub outcome: RunOutcome,
    /// Runs finished, of all.
    pub finished: usize,
    /// Runs of the study.
    pub runs: usize,
}

/// A fresh study id: `s` and 12 random hex digits.
fn new_study_id() -> String {
    let mut bytes = [0u8; 6];
    let _ = getrandom::fill(&mut bytes);
    format!("s{}", hex::encode(bytes))
}

/// A planned run's labels and seed, as text.
fn what(run: &PlannedRunRecord) -> String {
    format!("{}, seed {}", describe(&run.labels), run.seed)
}

/// The engine limits that fit every run's messages: the largest of each size.
fn study_wire_limits(study: &StudyRecord, configs: &[RunConfig]) -> Result<WireLimits, StudyError> {
    let mut largest: Option<MessageSizes> = None;
    for (position, config) in configs.iter().enumerate() {
        let fail = |reason: String| StudyError::WireLimits {
            study: study.study_id.clone(),
            position,
            reason,
        };
        // The occupancy centroids are not computed yet: placeholders of their shape size
        // the spec message exactly.
        let spec = config.evaluation_spec();
        let occupancy = if config.descriptor.needs_occupancy_centroids() {
            let env = elites_common::env::make(&spec.env).map_err(|e| fail(e.to_string()))?;
            let dim = env.obs_dim() + env.action_dim();
            let n = config.descriptor.occupancy_centroids;
            Some(Centroids::new(dim, vec![0.0; n * dim]).map_err(|e| fail(e.to_string()))?)
        } else {
            None
        };
        let bundle = SpecBundle::new(spec, occupancy).map_err(|e| fail(e.to_string()))?;
        // Run ids are 13 characters.
        let sizes = MessageSizes::of(&bundle, 13).map_err(|e| fail(e.to_string()))?;
        largest = Some(match largest {
            Some(l) => l.max(sizes),
            None => sizes,
        });
    }
    Ok(largest.map_or_else(WireLimits::default, WireLimits::for_sizes))
}

/// Creates or reopens the study, then runs its unfinished runs, up to K at once, until
/// every one is finished or `shutdown` is cancelled (the runs in flight are then
/// interrupted at a generation boundary; resume continues them).
pub async fn run_study(
    start: StudyStart,
    options: StudyOptions,
    shutdown: &CancellationToken,
    events: StudyEvents<'_>,
) -> Result<StudyEnded, StudyError> {
    if options.workers == 0 && options.listener.is_none() {
        return Err(StudyError::NoWorkers);
    }
    let k = options.concurrent.unwrap_or(DEFAULT_CONCURRENT);
    if k == 0 {
        return Err(StudyError::NoConcurrency);
    }
    let force = matches!(start, StudyStart::Resume { force: true, .. });
    let (store, study, created) = match start {
        StudyStart::New {
            plan,
            plan_path,
            cli_sets,
        } => {
            let mut runs = Vec::with_capacity(plan.runs.len());
            for r in &plan.runs {
                runs.push(PlannedRunRecord {
                    position: r.position as u64,
                    labels: r.labels.clone(),
                    seed: r.seed,
                    config_toml: r.config.to_toml().map_err(|source| StudyError::Config {
                        study: String::new(),
                        position: r.position,
                        source,
                    })?,
                    run_id: None,
                });
            }
            let store = Store::open(&options.db).await?;
            let new = StudyRecord {
                study_id: new_study_id(),
                name: plan.name.clone(),
                plan_toml: plan.text.clone(),
                plan_path,
                cli_sets,
                created_at_ms: unix_ms(),
                runs,
            };
            store.create_study(&new).await?;
            let study = store.study(&new.study_id).await?;
            (store, study, true)
        }
        StudyStart::Resume { study, force } => {
            let store = Store::open_existing(&options.db).await?;
            let record = store.study(&study).await?;
            // Refuse before touching anything if another process advances one of its runs.
            if !force {
                for planned in &record.runs {
                    let Some(run) = planned.run_id.as_deref() else {
                        continue;
                    };
                    let summary = store.run_summary(run).await?;
                    let age = unix_ms() - summary.heartbeat_at_ms;
                    if summary.state == RunState::Running && age < STALE_AFTER_MS {
                        return Err(StudyError::Run {
                            study: record.study_id.clone(),
                            position: planned.position as usize,
                            what: what(planned),
                            source: Box::new(SessionError::RunBusy {
                                run: run.to_owned(),
                                age_s: age as f64 / 1e3,
                            }),
                        });
                    }
                }
            }
            (store, record, false)
        }
    };
    events(StudyEvent::Study {
        id: &study.study_id,
        created,
        runs: study.runs.len(),
    });
    let mut configs = Vec::with_capacity(study.runs.len());
    for r in &study.runs {
        let config = RunConfig::parse_stored(
            &r.config_toml,
            &format!("study {} run {}", study.study_id, r.position),
            &[],
        )
        .map_err(|source| StudyError::Config {
            study: study.study_id.clone(),
            position: r.position as usize,
            source,
        })?;
        configs.push(config);
    }
    let wire = study_wire_limits(&study, &configs)?;
    let lease = configs
        .first()
        .map(|c| (c.lease.lease_config(), c.lease.heartbeat_ms))
        .unwrap_or_default();
    let engine = Engine::new(EngineOptions {
        lease: lease.0,
        heartbeat: Duration::from_millis(lease.1.max(1)),
        long_poll: Duration::from_millis(500),
        wire,
    });
    let server_stop = CancellationToken::new();
    let server = match options.listener {
        Some(listener) => {
            let bound = listener.local_addr().ok();
            let stop = server_stop.clone();
            let serving = service::serve(listener, engine.clone(), store.clone(), async move {
                stop.cancelled().await
            })?;
            if let Some(addr) = bound {
                events(StudyEvent::Serving(addr));
            }
            Some(tokio::spawn(serving))
        }
        None => None,
    };
    let embedded = EmbeddedWorkers::start(&engine, options.workers).map_err(StudyError::Workers)?;
    let result = drive(&store, &engine, &study, k, force, shutdown, events).await;
    embedded.stop().await;
    session::stop_server(&server_stop, server).await;
    store.close().await;
    result
}

/// What a run's task sends back to the study loop.
enum Message {
    Generation(usize, GenerationReport),
}

/// Runs the study's unfinished runs, up to `k` at once.
async fn drive(
    store: &Store,
    engine: &Engine,
    study: &StudyRecord,
    k: usize,
    force: bool,
    shutdown: &CancellationToken,
    events: StudyEvents<'_>,
) -> Result<StudyEnded, StudyError> {
    let mut finished = 0;
    let mut todo = Vec::new();
    for r in &study.runs {
        let done = match &r.run_id {
            Some(run) => store.run_summary(run).await?.state == RunState::Finished,
            None => false,
        };
        if done {
            finished += 1;
        } else {
            todo.push(r.clone());
        }
    }
    todo.reverse();
    let (tx, mut rx) = mpsc::unbounded_channel::<Message>();
    let mut flight: JoinSet<(usize, RunId, Result<RunOutcome, SessionError>)> = JoinSet::new();
    let stop = shutdown.child_token();
    let mut failure: Option<StudyError> = None;
    let fail_of = |r: &PlannedRunRecord, source: SessionError| StudyError::Run {
        study: study.study_id.clone(),
        position: r.position as usize,
        what: what(r),
        source: Box::new(source),
    };
    loop {
        while flight.len() < k && failure.is_none() && !stop.is_cancelled() {
            let Some(next) = todo.pop() else {
                break;
            };
            let position = next.position as usize;
            let driver = match start_run(store, study, &next, force, events).await {
                Ok(Some(driver)) => driver,
                Ok(None) => {
                    finished += 1;
                    continue;
                }
                Err(e) => {
                    failure = Some(fail_of(&next, e));
                    stop.cancel();
                    break;
                }
            };
            let run_id = driver.run_id().clone();
            events(StudyEvent::RunStarted {
                position,
                run: &run_id,
                what: &what(&next),
            });
            let (engine, store, token, tx) =
                (engine.clone(), store.clone(), stop.clone(), tx.clone());
            flight.spawn(async move {
                let mut progress = |report: &GenerationReport| {
                    let _ = tx.send(Message::Generation(position, report.clone()));
                };
                let result = driver.run(&engine, &store, &token, &mut progress).await;
                engine.retire_run(&run_id);
                let outcome = result.map(|(o, _)| o).map_err(|source| SessionError::Run {
                    run: run_id.clone(),
                    source,
                });
                (position, run_id, outcome)
            });
            events(StudyEvent::Progress {
                finished,
                in_flight: flight.len(),
                waiting: todo.len(),
            });
        }
        if flight.is_empty() {
            break;
        }
        tokio::select! {
            Some(Message::Generation(position, report)) = rx.recv() => {
                events(StudyEvent::Generation { position, report: &report });
            }
            joined = flight.join_next() => {
                let Some(joined) = joined else { continue };
                // Report what the ended run committed before its end.
                while let Ok(Message::Generation(position, report)) = rx.try_recv() {
                    events(StudyEvent::Generation { position, report: &report });
                }
                match joined {
                    Ok((position, run, Ok(outcome))) => {
                        if outcome == RunOutcome::Finished {
                            finished += 1;
                        }
                        events(StudyEvent::RunEnded { position, run: &run, outcome });
                    }
                    Ok((position, _, Err(e))) => {
                        if failure.is_none()
                            && let Some(r) = study.runs.get(position)
                        {
                            failure = Some(fail_of(r, e));
                        }
                        stop.cancel();
                    }
                    Err(join) => {
                        tracing::error!("a run's task ended abnormally: {join}");
                        stop.cancel();
                    }
                }
                events(StudyEvent::Progress {
                    finished,
                    in_flight: flight.len(),
                    waiting: todo.len(),
                });
            }
        }
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let outcome = if finished == study.runs.len() {
        RunOutcome::Finished
    } else {
        RunOutcome::Interrupted
    };
    Ok(StudyEnded {
        study_id: study.study_id.clone(),
        outcome,
        finished,
        runs: study.runs.len(),
    })
}

/// The driver of a planned run: created (and linked to the study) if it has no run yet,
/// claimed and resumed otherwise; `None` if its run turns out finished.
async fn start_run(
    store: &Store,
    study: &StudyRecord,
    planned: &PlannedRunRecord,
    force: bool,
    events: StudyEvents<'_>,
) -> Result<Option<Driver>, SessionError> {
    let position = planned.position as usize;
    let mut forward = |e: Event<'_>| {
        if let Event::Tessellating(which, progress) = e {
            events(StudyEvent::Tessellating(position, which, progress));
        }
    };
    match &planned.run_id {
        None => {
            let config = RunConfig::parse_stored(
                &planned.config_toml,
                &format!("study {} run {}", study.study_id, planned.position),
                &[],
            )?;
            let driver = session::create(store, config, &mut forward).await?;
            let run = driver.run_id().0.clone();
            let linked = store
                .link_study_run(&study.study_id, planned.position, &run)
                .await
                .map_err(SessionError::from);
            session::released(store, &run, linked).await?;
            Ok(Some(driver))
        }
        Some(run) => {
            if !session::claim(store, run, force).await? {
                return Ok(None);
            }
            let driver = session::resume(store, run, &mut forward).await;
            Ok(Some(session::released(store, run, driver).await?))
        }
    }
}
