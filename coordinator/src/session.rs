//! One run served by this process, from start to shutdown: create the run or claim it
//! for a resume (with the checks that the stored state is whole), prepare it
//! (tessellations, learner), serve gRPC on a listener the caller bound, start embedded
//! workers, drive the generations, then stop workers and server in order.
//!
//! Nothing here prints: what happens is told through [`Event`]s, which the CLI shows.

use crate::blocking::cpu_bound;
use crate::config::{ConfigError, RunConfig};
use crate::driver::{Driver, GenerationReport, RunError, RunOutcome, unix_ms};
use crate::embedded::EmbeddedWorkers;
use crate::engine::{Engine, EngineOptions};
use crate::learner::{Learner, LearnerCore, LearnerError};
use crate::service::{self, ServeError};
use crate::setup::{self, SetupError, Tessellation};
use crate::status::{STALE_AFTER_MS, StatusReport, descriptor_name, report_from_summary};
use crate::storage::{ReplayChunk, RunState, Store, StoreError};
use crate::wire_limits::WireLimits;
use elites_common::cvt::KMeansProgress;
use elites_common::evaluation::EvalError;
use elites_common::ids::RunId;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

/// How long a stopping gRPC server may wait for its clients to close their connections.
const SERVER_GRACE: Duration = Duration::from_secs(3);

/// Which run a session serves.
#[derive(Debug)]
pub enum Start {
    /// A new run of this configuration.
    New(Box<RunConfig>),
    /// A stored run, from its last committed generation.
    Resume {
        /// The run's id.
        run: String,
        /// Take the run over even if its process looks alive.
        force: bool,
    },
}

/// What a session needs.
#[derive(Debug)]
pub struct Plan {
    /// The SQLite database of the run.
    pub db: PathBuf,
    /// The run.
    pub start: Start,
    /// Embedded workers.
    pub workers: usize,
    /// A listener to serve gRPC on (status queries, remote workers), bound by the caller.
    pub listener: Option<TcpListener>,
}

/// What a session tells while it goes.
#[derive(Debug)]
pub enum Event<'a> {
    /// Progress of a tessellation's k-means.
    Tessellating(Tessellation, KMeansProgress),
    /// The run was created.
    Created(&'a RunId),
    /// The run resumes after this committed generation (None: from the start).
    Resuming(&'a RunId, Option<u64>),
    /// What the run's descriptors take in memory.
    DescriptorMemory {
        /// The descriptor's name.
        descriptor: String,
        /// The figures, as a sentence.
        memory: String,
    },
    /// gRPC is served on this address.
    Serving(SocketAddr, &'a RunId),
    /// A generation was committed.
    Generation(&'a GenerationReport),
}

/// Receives a session's events.
pub type Events<'a> = &'a mut (dyn FnMut(Event<'_>) + Send);

/// Errors that keep a session from starting, or that stop its run.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// Neither embedded workers nor a listener for remote ones.
    #[error("no workers: neither embedded workers nor a listener for remote workers")]
    NoWorkers,
    /// The database refused an operation.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The configuration (given, or stored with the run) is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The run could not be prepared.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The learner could not be built or restored.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// The run to resume still has a live process.
    #[error(
        "run {run} looks alive: its last heartbeat is {age_s:.1} s old; stop its process \
         first, or pass --force if it is really gone"
    )]
    RunBusy {
        /// The run.
        run: String,
        /// Age of its last heartbeat, in seconds.
        age_s: f64,
    },
    /// The stored state of the run does not hold together.
    #[error("run {run}: {what}; the database is inconsistent")]
    Inconsistent {
        /// The run.
        run: String,
        /// What does not agree.
        what: String,
    },
    /// The run's messages could not be sized.
    #[error("cannot size the messages of run {run}")]
    WireLimits {
        /// The run.
        run: RunId,
        /// Why.
        #[source]
        source: EvalError,
    },
    /// The gRPC server could not be built.
    #[error(transparent)]
    Serve(#[from] ServeError),
    /// The embedded workers' threads could not be started.
    #[error("cannot start the embedded workers")]
    Workers(#[source] std::io::Error),
    /// The run stopped with an error.
    #[error("run {run} stopped")]
    Run {
        /// The run.
        run: RunId,
        /// Why.
        #[source]
        source: RunError,
    },
}

/// A session ready to run.
pub struct Session {
    store: Store,
    driver: Driver,
    listener: Option<TcpListener>,
    workers: usize,
}

/// What opening a session found.
pub enum Opened {
    /// The run is ready to go on.
    Ready(Box<Session>),
    /// The run to resume had already finished; nothing to do.
    AlreadyFinished {
        /// The run.
        run: String,
        /// Its last committed generation.
        last_generation: Option<u64>,
        /// Its generations.
        generations_total: u64,
    },
}

/// How a session ended.
#[derive(Debug)]
pub struct Ended {
    /// The run.
    pub run_id: RunId,
    /// Whether it finished or was interrupted.
    pub outcome: RunOutcome,
    /// Its committed status.
    pub status: StatusReport,
}

impl Session {
    /// Creates the run or claims it for a resume, and prepares it. Everything that can
    /// refuse the start is checked before a run is created or claimed; a start that fails
    /// after its claim leaves the run `interrupted`.
    pub async fn open(plan: Plan, events: Events<'_>) -> Result<Opened, SessionError> {
        if plan.workers == 0 && plan.listener.is_none() {
            return Err(SessionError::NoWorkers);
        }
        let (store, driver) = match plan.start {
            Start::New(config) => {
                let store = Store::open(&plan.db).await?;
                let driver = create(&store, *config, events).await?;
                (store, driver)
            }
            Start::Resume { run, force } => {
                let store = Store::open_existing(&plan.db).await?;
                if !claim(&store, &run, force).await? {
                    let summary = store.run_summary(&run).await?;
                    return Ok(Opened::AlreadyFinished {
                        run,
                        last_generation: summary.last_generation,
                        generations_total: summary.generations_total,
                    });
                }
                let driver = released(&store, &run, resume(&store, &run, events).await).await?;
                (store, driver)
            }
        };
        Ok(Opened::Ready(Box::new(Session {
            store,
            driver,
            listener: plan.listener,
            workers: plan.workers,
        })))
    }

    /// The run's id.
    pub fn run_id(&self) -> &RunId {
        self.driver.run_id()
    }

    /// The run's configuration.
    pub fn config(&self) -> &RunConfig {
        self.driver.config()
    }

    /// Serves the run until its last generation is committed or `shutdown` is cancelled
    /// (the run is then interrupted at a generation boundary), then stops the embedded
    /// workers (they finish their tasks) and the server, and closes the database.
    pub async fn run(
        self,
        shutdown: &CancellationToken,
        events: Events<'_>,
    ) -> Result<Ended, SessionError> {
        let Session {
            store,
            driver,
            listener,
            workers,
        } = self;
        let run_id = driver.run_id().clone();
        let config = driver.config().clone();
        let wire = WireLimits::for_spec(driver.spec(), run_id.0.len()).map_err(|source| {
            SessionError::WireLimits {
                run: run_id.clone(),
                source,
            }
        });
        let wire = released(&store, &run_id.0, wire).await?;
        let engine = Engine::new(EngineOptions {
            lease: config.lease.lease_config(),
            heartbeat: Duration::from_millis(config.lease.heartbeat_ms),
            long_poll: Duration::from_millis(500),
            wire,
        });
        let server_stop = CancellationToken::new();
        let server = match listener {
            Some(listener) => {
                let bound = listener.local_addr().ok();
                let stop = server_stop.clone();
                let serving = service::serve(listener, engine.clone(), store.clone(), async move {
                    stop.cancelled().await
                })
                .map_err(SessionError::from);
                let serving = released(&store, &run_id.0, serving).await?;
                if let Some(addr) = bound {
                    events(Event::Serving(addr, &run_id));
                }
                Some(tokio::spawn(serving))
            }
            None => None,
        };
        let embedded = EmbeddedWorkers::start(&engine, workers).map_err(SessionError::Workers);
        let embedded = released(&store, &run_id.0, embedded).await?;
        let mut on_generation = |r: &GenerationReport| events(Event::Generation(r));
        let result = driver
            .run(&engine, &store, shutdown, &mut on_generation)
            .await;
        embedded.stop().await;
        stop_server(&server_stop, server).await;
        let status = report_from_summary(&store.run_summary(&run_id.0).await?, unix_ms());
        store.close().await;
        let (outcome, _) = result.map_err(|source| SessionError::Run {
            run: run_id.clone(),
            source,
        })?;
        Ok(Ended {
            run_id,
            outcome,
            status,
        })
    }
}

/// Stops a gRPC server started with `stop` as its shutdown signal. Graceful shutdown
/// waits for clients to close their connections; a client that never reads its socket
/// must not keep the process alive, so the server is aborted after [`SERVER_GRACE`].
pub(crate) async fn stop_server<T>(
    stop: &CancellationToken,
    server: Option<tokio::task::JoinHandle<T>>,
) {
    stop.cancel();
    if let Some(mut server) = server
        && tokio::time::timeout(SERVER_GRACE, &mut server)
            .await
            .is_err()
    {
        server.abort();
    }
}

/// Claims stored run `run` for this process (taking it over with `force`); false when it
/// is finished, nothing to claim it for.
pub(crate) async fn claim(store: &Store, run: &str, force: bool) -> Result<bool, SessionError> {
    match store.claim_run(run, unix_ms(), STALE_AFTER_MS, force).await {
        Ok(()) => Ok(true),
        Err(StoreError::RunFinished { .. }) => Ok(false),
        Err(StoreError::RunBusy {
            heartbeat_age_ms, ..
        }) => Err(SessionError::RunBusy {
            run: run.to_owned(),
            age_s: heartbeat_age_ms as f64 / 1e3,
        }),
        Err(e) => Err(e.into()),
    }
}

/// A fresh run id: `r` and 12 random hex digits.
fn new_run_id() -> RunId {
    let mut bytes = [0u8; 6];
    let _ = getrandom::fill(&mut bytes);
    RunId(format!("r{}", hex::encode(bytes)))
}

/// Prepares `config` and creates its run in `store`.
pub(crate) async fn create(
    store: &Store,
    config: RunConfig,
    events: Events<'_>,
) -> Result<Driver, SessionError> {
    let config_toml = config.to_toml()?;
    let prepared = cpu_bound(|| {
        setup::prepare_new(config, &mut |which, progress| {
            events(Event::Tessellating(which, progress));
        })
    })?;
    let learner = start_learner(&prepared.config, None)?;
    let run_id = new_run_id();
    store
        .create_run(&prepared.new_run(&run_id.0, config_toml, unix_ms()))
        .await?;
    events(Event::Created(&run_id));
    tell_memory(&prepared.config, events);
    let driver = Driver::new(run_id.clone(), prepared, None, 0, learner, None);
    driver.map_err(|source| SessionError::Run {
        run: run_id,
        source,
    })
}

/// A learner's checkpoint and live replay chunks, as committed.
struct StoredLearner {
    state: Vec<u8>,
    chunks: Vec<ReplayChunk>,
}

/// Reads the learner committed with generation `last` of `run`.
async fn load_learner(store: &Store, run: &str, last: u64) -> Result<StoredLearner, SessionError> {
    let inconsistent = |what: String| SessionError::Inconsistent {
        run: run.to_owned(),
        what,
    };
    let Some((generation, state)) = store.learner_state(run).await? else {
        return Err(inconsistent(
            "policy-gradient assistance is on, but no learner state is stored".into(),
        ));
    };
    if generation != last {
        return Err(inconsistent(format!(
            "the stored learner belongs to generation {generation}, but the last committed \
             generation is {last}"
        )));
    }
    let chunks = store.replay_chunks(run).await?;
    Ok(StoredLearner { state, chunks })
}

/// The run's learner on its thread, fresh or from `stored` (None without PGA).
fn start_learner(
    config: &RunConfig,
    stored: Option<StoredLearner>,
) -> Result<Option<Learner>, LearnerError> {
    if !config.pga.enabled {
        return Ok(None);
    }
    let core = match stored {
        Some(s) => LearnerCore::resume(config, &s.state, &s.chunks)?,
        None => LearnerCore::new(config)?,
    };
    Ok(Some(Learner::start(core)?))
}

/// Tells what the run's descriptors take in memory (validated configs only).
fn tell_memory(config: &RunConfig, events: Events<'_>) {
    if let Ok(memory) = config.descriptor_memory() {
        events(Event::DescriptorMemory {
            descriptor: descriptor_name(config),
            memory: memory.to_string(),
        });
    }
}

/// The driver of claimed run `run`, from its last committed generation, after checking
/// that the stored archive and learner are those its last generation committed.
pub(crate) async fn resume(
    store: &Store,
    run: &str,
    events: Events<'_>,
) -> Result<Driver, SessionError> {
    let stored = store.load_run(run).await?;
    let summary = stored.summary.clone();
    let config = RunConfig::parse_stored(
        &stored.config_toml,
        &format!("config stored with run {run}"),
        &[],
    )?;
    let evaluations = summary.latest.as_ref().map_or(0, |g| g.evaluations);
    let prepared = cpu_bound(|| setup::prepare_resume(config, stored))?;
    let learner = match summary.last_generation {
        Some(last) if prepared.config.pga.enabled => {
            let stored = load_learner(store, run, last).await?;
            start_learner(&prepared.config, Some(stored))?
        }
        _ => start_learner(&prepared.config, None)?,
    };
    let digest = prepared.archive.digest();
    if let Some(latest) = &summary.latest
        && latest.archive_digest != digest
    {
        return Err(SessionError::Inconsistent {
            run: run.to_owned(),
            what: format!(
                "the stored archive hashes to {digest}, but generation {} recorded {}",
                latest.generation, latest.archive_digest
            ),
        });
    }
    tell_memory(&prepared.config, events);
    let run_id = RunId(run.to_owned());
    events(Event::Resuming(&run_id, summary.last_generation));
    let policy_failures = summary.latest.as_ref().map_or(0, |g| g.policy_failures);
    let driver = Driver::new(
        run_id.clone(),
        prepared,
        summary.last_generation,
        evaluations,
        learner,
        summary.learner.clone(),
    )
    .map_err(|source| SessionError::Run {
        run: run_id,
        source,
    })?;
    Ok(driver.with_policy_failures(policy_failures))
}

/// Passes `result` on; when it is an error, first releases the claim of `run`, created or
/// claimed by this process, leaving it `interrupted` (a start that fails leaves no phantom
/// `running` run).
pub(crate) async fn released<T>(
    store: &Store,
    run: &str,
    result: Result<T, SessionError>,
) -> Result<T, SessionError> {
    if result.is_err()
        && let Err(e) = store.set_state(run, RunState::Interrupted, unix_ms()).await
    {
        tracing::warn!("run {run}: the failed start could not release the run: {e}");
    }
    result
}
