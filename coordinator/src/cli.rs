//! The `elites` command line: run, serve, resume, status, runs, rollout.

use crate::config::RunConfig;
use crate::driver::{Driver, GenerationReport, RunOutcome, unix_ms};
use crate::engine::{Engine, EngineOptions};
use crate::learner::{Learner, LearnerCore};
use crate::local::LocalSource;
use crate::rollout::{self, Request, Source};
use crate::service;
use crate::setup::{self, PreparedRun, Tessellation};
use crate::status::{STALE_AFTER_MS, StatusReport, descriptor_name};
use crate::storage::{NewRun, ReplayChunk, RunState, Store, StoreError};
use crate::wire_limits::WireLimits;
use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand};
use elites_common::cvt::KMeansProgress;
use elites_common::ids::RunId;
use elites_proto::v1 as pb;
use elites_proto::v1::status_service_client::StatusServiceClient;
use elites_worker::{WorkerOptions, run_worker};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::ffi::OsString;
use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// Quality-diversity reinforcement learning: distributed CVT-MAP-Elites.
#[derive(Debug, Parser)]
#[command(name = "elites", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs a config to completion with embedded workers (coordinator and workers in one process).
    Run(RunArgs),
    /// Runs a config as a coordinator serving remote workers over gRPC.
    Serve(ServeArgs),
    /// Continues a run from its last committed generation.
    Resume(ResumeArgs),
    /// Shows one run's status, live over gRPC or from the database.
    Status(StatusArgs),
    /// Lists the runs in a database.
    Runs(RunsArgs),
    /// Plays one episode of a stored elite, a genome or an action sequence and writes it as JSON.
    Rollout(RolloutArgs),
}

#[derive(Debug, Args)]
struct ConfigArgs {
    /// Run configuration (TOML).
    #[arg(long)]
    config: PathBuf,
    /// Overrides the config's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Overrides the config's number of generations.
    #[arg(long)]
    generations: Option<u64>,
    /// Overrides any config key by its dotted path, e.g. `--set emitter.iso_sigma=0.01`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl ConfigArgs {
    fn load(&self) -> anyhow::Result<RunConfig> {
        let mut overrides = self.set.clone();
        if let Some(s) = self.seed {
            overrides.push(format!("seed={s}"));
        }
        if let Some(g) = self.generations {
            overrides.push(format!("generations={g}"));
        }
        Ok(RunConfig::load(&self.config, &overrides)?)
    }
}

#[derive(Debug, Args)]
struct RunArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// SQLite database holding the run (created if missing).
    #[arg(long, default_value = "elites.sqlite")]
    db: PathBuf,
    /// Embedded workers (default: the number of cores).
    #[arg(long)]
    workers: Option<usize>,
    /// Also serve gRPC (status queries, extra remote workers) on this address.
    #[arg(long)]
    listen: Option<SocketAddr>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Args)]
struct ServeArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// SQLite database holding the run (created if missing).
    #[arg(long, default_value = "elites.sqlite")]
    db: PathBuf,
    /// Address to serve gRPC on.
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// Embedded workers besides the remote ones.
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Args)]
struct ResumeArgs {
    /// SQLite database holding the run.
    #[arg(long, default_value = "elites.sqlite")]
    db: PathBuf,
    /// Run to continue (see `elites runs`).
    #[arg(long)]
    run: String,
    /// Embedded workers (default: the number of cores; 0 with --listen for remote workers only).
    #[arg(long)]
    workers: Option<usize>,
    /// Serve gRPC on this address (status queries, remote workers).
    #[arg(long)]
    listen: Option<SocketAddr>,
    /// Take the run over even if its process looks alive (its heartbeat is recent); that
    /// process stops at its next write.
    #[arg(long)]
    force: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Args)]
#[group(required = true, multiple = false, id = "source")]
struct StatusSource {
    /// Coordinator address for a live status, e.g. http://127.0.0.1:50051.
    #[arg(long, group = "source")]
    addr: Option<String>,
    /// SQLite database to read the status from (no server needed).
    #[arg(long, group = "source")]
    db: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct StatusArgs {
    #[command(flatten)]
    source: StatusSource,
    /// Run to show (default: the served run with --addr, the newest run with --db).
    #[arg(long)]
    run: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct RunsArgs {
    /// SQLite database.
    #[arg(long, default_value = "elites.sqlite")]
    db: PathBuf,
    /// Print a JSON array of statuses.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
#[group(required = true, multiple = false, id = "policy_source")]
struct RolloutSource {
    /// SQLite database holding the elite (with --cell, and optionally --run).
    #[arg(long, group = "policy_source")]
    db: Option<PathBuf>,
    /// Genome file: a JSON array of numbers, or raw little-endian f32.
    #[arg(long, group = "policy_source")]
    genome: Option<PathBuf>,
    /// Action sequence file: a JSON array with one array of action values per step.
    #[arg(long, group = "policy_source")]
    actions: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct RolloutArgs {
    #[command(flatten)]
    source: RolloutSource,
    /// Run of the elite (default: the newest run of --db).
    #[arg(long, requires = "db")]
    run: Option<String>,
    /// Archive cell of the elite.
    #[arg(long, requires = "db", required_unless_present_any = ["genome", "actions"])]
    cell: Option<u32>,
    /// Run configuration (TOML); with --db it replaces the run's stored config.
    #[arg(long, required_unless_present = "db")]
    config: Option<PathBuf>,
    /// Overrides a config key by its dotted path, e.g. `--set env.gravity=12`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Reset seed of the episode (default: the elite's evaluation seed with --db, else 0).
    #[arg(long)]
    seed: Option<u64>,
    /// Output JSON file.
    #[arg(long)]
    out: PathBuf,
}

/// Runs the CLI with `args` (including the program name) and returns the exit code.
pub fn main_with_args(args: impl IntoIterator<Item = OsString>) -> ExitCode {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    init_logging(&cli.command);
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(dispatch(cli.command)) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_logging(command: &Command) {
    let default = match command {
        Command::Run(_) | Command::Status(_) | Command::Runs(_) | Command::Rollout(_) => "warn",
        _ => "info",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

async fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Run(a) => {
            let config = a.config.load()?;
            let workers = a.workers.unwrap_or_else(default_workers);
            execute(Plan {
                db: a.db,
                start: Start::New(Box::new(config)),
                workers,
                listen: a.listen,
                quiet: a.quiet,
            })
            .await
        }
        Command::Serve(a) => {
            let config = a.config.load()?;
            execute(Plan {
                db: a.db,
                start: Start::New(Box::new(config)),
                workers: a.workers,
                listen: Some(a.listen),
                quiet: a.quiet,
            })
            .await
        }
        Command::Resume(a) => {
            let workers = a.workers.unwrap_or_else(|| {
                if a.listen.is_some() {
                    0
                } else {
                    default_workers()
                }
            });
            execute(Plan {
                db: a.db,
                start: Start::Resume {
                    run: a.run,
                    force: a.force,
                },
                workers,
                listen: a.listen,
                quiet: a.quiet,
            })
            .await
        }
        Command::Status(a) => status(a).await,
        Command::Runs(a) => runs(a).await,
        Command::Rollout(a) => rollout(a).await,
    }
}

fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

enum Start {
    New(Box<RunConfig>),
    Resume { run: String, force: bool },
}

struct Plan {
    db: PathBuf,
    start: Start,
    workers: usize,
    listen: Option<SocketAddr>,
    quiet: bool,
}

fn new_run_id() -> RunId {
    let mut bytes = [0u8; 6];
    let _ = getrandom::fill(&mut bytes);
    RunId(format!("r{}", hex::encode(bytes)))
}

fn spinner(quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
}

async fn prepare(config: RunConfig, quiet: bool) -> anyhow::Result<PreparedRun> {
    let bar = spinner(quiet);
    let shown = bar.clone();
    let prepared = tokio::task::spawn_blocking(move || {
        setup::prepare_new(config, &mut |which, p| {
            let what = match which {
                Tessellation::Occupancy => "occupancy centroids",
                Tessellation::Archive => "archive cells",
            };
            let msg = match p {
                KMeansProgress::Seeding { done, total } => format!("k-means for {what}: seeding {done}/{total}"),
                KMeansProgress::Iteration { iteration, shift, threshold } => {
                    format!("k-means for {what}: iteration {iteration} (shift {shift:.3e}, tolerance {threshold:.3e})")
                }
            };
            shown.set_message(msg);
        })
    })
    .await
    .context("tessellation task panicked")??;
    bar.finish_and_clear();
    Ok(prepared)
}

/// A learner's checkpoint and live replay chunks, as committed.
struct StoredLearner {
    state: Vec<u8>,
    chunks: Vec<ReplayChunk>,
}

/// Reads the learner committed with generation `last` of `run`.
async fn load_learner(store: &Store, run: &str, last: u64) -> anyhow::Result<StoredLearner> {
    let (generation, state) = store.learner_state(run).await?.with_context(|| {
        format!("run {run} has policy-gradient assistance on, but no learner state is stored")
    })?;
    if generation != last {
        bail!(
            "run {run}: the stored learner belongs to generation {generation}, but the last \
             committed generation is {last}; the database is inconsistent"
        );
    }
    let chunks = store.replay_chunks(run).await?;
    Ok(StoredLearner { state, chunks })
}

/// The run's learner on its thread, fresh or from `stored` (None without PGA).
fn start_learner(
    config: &RunConfig,
    stored: Option<StoredLearner>,
) -> anyhow::Result<Option<Learner>> {
    if !config.pga.enabled {
        return Ok(None);
    }
    let core = match stored {
        Some(s) => LearnerCore::resume(config, &s.state, &s.chunks)?,
        None => LearnerCore::new(config)?,
    };
    Ok(Some(Learner::start(core)?))
}

/// Prints what the run's descriptors take in memory (validated configs only).
fn report_memory(config: &RunConfig) {
    if let Ok(memory) = config.descriptor_memory() {
        eprintln!("descriptor {}: {memory}", descriptor_name(config));
    }
}

/// The driver of claimed run `run`, from its last committed generation.
async fn resume_driver(store: &Store, run: &str, db_name: &str) -> anyhow::Result<Driver> {
    let stored = store.load_run(run).await?;
    let summary = stored.summary.clone();
    let config = RunConfig::parse(
        &stored.config_toml,
        &format!("config stored with run {run}"),
        &[],
    )?;
    let evaluations = summary.latest.as_ref().map_or(0, |g| g.evaluations);
    let prepared = setup::prepare_resume(config, stored)?;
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
        bail!(
            "run {run}: the stored archive hashes to {digest}, but generation {} recorded {}; \
             the database is inconsistent",
            latest.generation,
            latest.archive_digest
        );
    }
    report_memory(&prepared.config);
    eprintln!(
        "resuming run {run} from {db_name} after generation {}",
        summary
            .last_generation
            .map_or_else(|| "none (from the start)".into(), |g| g.to_string())
    );
    let policy_failures = summary.latest.as_ref().map_or(0, |g| g.policy_failures);
    Ok(Driver::new(
        RunId(run.to_owned()),
        prepared,
        summary.last_generation,
        evaluations,
        learner,
        summary.learner.clone(),
    )
    .with_policy_failures(policy_failures))
}

/// Passes `result` on; when it is an error, first releases the claim of `run`, created or
/// claimed by this process, leaving it `interrupted` (a start that fails leaves no phantom
/// `running` run).
async fn released<T>(store: &Store, run: &str, result: anyhow::Result<T>) -> anyhow::Result<T> {
    if result.is_err()
        && let Err(e) = store.set_state(run, RunState::Interrupted, unix_ms()).await
    {
        tracing::warn!("run {run}: the failed start could not release the run: {e}");
    }
    result
}

async fn execute(plan: Plan) -> anyhow::Result<ExitCode> {
    let db_name = plan.db.display().to_string();
    // Everything that can refuse the start is checked before a run is created or claimed.
    if plan.workers == 0 && plan.listen.is_none() {
        bail!("no workers: give --workers N (at least 1), or --listen ADDR for remote workers");
    }
    let listener = match plan.listen {
        Some(addr) => {
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("cannot listen on {addr}"))?;
            let bound = listener.local_addr().unwrap_or(addr);
            Some((listener, bound))
        }
        None => None,
    };
    let (store, driver) = match plan.start {
        Start::New(config) => {
            let store = Store::open(&plan.db).await?;
            let config = *config;
            let config_toml = config.to_toml()?;
            let prepared = prepare(config, plan.quiet).await?;
            let learner = start_learner(&prepared.config, None)?;
            let run_id = new_run_id();
            let now = unix_ms();
            store
                .create_run(&NewRun {
                    run_id: run_id.0.clone(),
                    config_toml,
                    seed: prepared.config.seed,
                    generations_total: prepared.config.generations,
                    spec_hash: prepared.spec.hash.clone(),
                    created_at_ms: now,
                    archive_centroids: prepared.archive_blob(),
                    occupancy_centroids: prepared.occupancy_blob(),
                })
                .await?;
            eprintln!("run {run_id} created in {db_name}");
            report_memory(&prepared.config);
            (store, Driver::new(run_id, prepared, None, 0, learner, None))
        }
        Start::Resume { run, force } => {
            let store = Store::open_existing(&plan.db).await?;
            match store
                .claim_run(&run, unix_ms(), STALE_AFTER_MS, force)
                .await
            {
                Ok(()) => {}
                Err(StoreError::RunFinished { .. }) => {
                    let summary = store.run_summary(&run).await?;
                    println!(
                        "run {run} already finished at generation {} of {}; nothing to do",
                        summary
                            .last_generation
                            .map_or_else(|| "none".into(), |g| g.to_string()),
                        summary.generations_total
                    );
                    return Ok(ExitCode::SUCCESS);
                }
                Err(StoreError::RunBusy {
                    heartbeat_age_ms, ..
                }) => bail!(
                    "run {run} looks alive: its last heartbeat is {:.1} s old; stop its process \
                     first, or pass --force if it is really gone",
                    heartbeat_age_ms as f64 / 1e3
                ),
                Err(e) => return Err(e.into()),
            }
            let driver =
                released(&store, &run, resume_driver(&store, &run, &db_name).await).await?;
            (store, driver)
        }
    };
    let run_id = driver.run_id().clone();
    let config = driver.config().clone();
    let wire = WireLimits::for_spec(driver.spec(), run_id.0.len())
        .with_context(|| format!("cannot size the messages of run {run_id}"))?;
    let engine = Engine::new(EngineOptions {
        lease: config.lease.lease_config(),
        heartbeat: Duration::from_millis(config.lease.heartbeat_ms),
        long_poll: Duration::from_millis(500),
        wire,
    });

    let server_stop = CancellationToken::new();
    let server = match listener {
        Some((listener, bound)) => {
            let stop = server_stop.clone();
            let fut = service::serve(listener, engine.clone(), store.clone(), async move {
                stop.cancelled().await
            });
            let fut = released(&store, &run_id.0, fut.map_err(anyhow::Error::from)).await?;
            eprintln!("serving gRPC on {bound} (run {run_id})");
            Some(tokio::spawn(fut))
        }
        None => None,
    };

    let workers_stop = CancellationToken::new();
    let mut workers = Vec::new();
    for _ in 0..plan.workers {
        let source = LocalSource::new(engine.clone());
        let options = WorkerOptions {
            threads: 1,
            tasks_per_thread: 8,
            ..WorkerOptions::default()
        };
        workers.push(tokio::spawn(run_worker(
            source,
            options,
            workers_stop.clone(),
        )));
    }

    let shutdown = CancellationToken::new();
    elites_worker::cli::spawn_signal_handler(shutdown.clone());
    let bar = progress_bar(&config, plan.quiet);
    let shown = bar.clone();
    let mut on_generation = move |r: &GenerationReport| {
        shown.set_position(r.generation + 1);
        shown.set_message(format!(
            "cov {:.1}%  qd {:.1}  max {}  {:.0} ev/s",
            r.metrics.coverage,
            r.metrics.qd_score,
            r.metrics
                .max_fitness
                .map_or_else(|| "-".into(), |m| format!("{m:.3}")),
            r.evaluations_per_second
        ));
        if shown.is_hidden() && (r.generation + 1).is_multiple_of((r.generations_total / 10).max(1))
        {
            eprintln!(
                "generation {}/{}: coverage {:.1}%, qd score {:.1}, max fitness {}",
                r.generation + 1,
                r.generations_total,
                r.metrics.coverage,
                r.metrics.qd_score,
                r.metrics
                    .max_fitness
                    .map_or_else(|| "-".into(), |m| format!("{m:.4}"))
            );
        }
    };
    let result = driver
        .run(&engine, &store, &shutdown, &mut on_generation)
        .await;
    bar.finish_and_clear();
    workers_stop.cancel();
    for w in workers {
        let _ = w.await;
    }
    server_stop.cancel();
    if let Some(mut s) = server {
        // Graceful shutdown waits for clients to close their connections; a client
        // that never reads its socket must not keep the process alive.
        if tokio::time::timeout(Duration::from_secs(3), &mut s)
            .await
            .is_err()
        {
            s.abort();
        }
    }
    let final_status = StatusReport::from_summary(&store.run_summary(&run_id.0).await?, unix_ms());
    store.close().await;
    let (outcome, _) = result.with_context(|| format!("run {run_id} stopped"))?;
    match outcome {
        RunOutcome::Finished => {
            println!("{}", final_status.render());
            Ok(ExitCode::SUCCESS)
        }
        RunOutcome::Interrupted => {
            println!("{}", final_status.render());
            eprintln!("interrupted; continue with: elites resume --db {db_name} --run {run_id}");
            Ok(ExitCode::from(130))
        }
    }
}

fn progress_bar(config: &RunConfig, quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new(config.generations);
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    if let Ok(style) = ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] gen {pos}/{len}  {msg}  (eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

async fn status(a: StatusArgs) -> anyhow::Result<ExitCode> {
    let report = if let Some(addr) = a.source.addr {
        let mut client = StatusServiceClient::connect(addr.clone())
            .await
            .with_context(|| format!("cannot reach the coordinator at {addr}"))?;
        let reply = client
            .get_run_status(pb::GetRunStatusRequest {
                run_id: a.run.clone().unwrap_or_default(),
            })
            .await
            .map_err(|s| anyhow::anyhow!("{}", s.message()))?;
        StatusReport::from(reply.into_inner())
    } else if let Some(db) = a.source.db {
        let store = Store::open_existing(&db).await?;
        let summary = match a.run {
            Some(run) => store.run_summary(&run).await?,
            None => match store.list_runs().await?.pop() {
                Some(s) => s,
                None => bail!("{} holds no run yet", db.display()),
            },
        };
        store.close().await;
        StatusReport::from_summary(&summary, unix_ms())
    } else {
        bail!("give --addr URL or --db FILE");
    };
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", report.render());
    }
    Ok(ExitCode::SUCCESS)
}

async fn runs(a: RunsArgs) -> anyhow::Result<ExitCode> {
    let store = Store::open_existing(&a.db).await?;
    let summaries = store.list_runs().await?;
    store.close().await;
    let now = unix_ms();
    let reports: Vec<StatusReport> = summaries
        .iter()
        .map(|s| StatusReport::from_summary(s, now))
        .collect();
    if a.json {
        println!("{}", serde_json::to_string(&reports)?);
        return Ok(ExitCode::SUCCESS);
    }
    if reports.is_empty() {
        println!("no runs in {}", a.db.display());
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<14} {:<12} {:<14} {:>12} {:>9} {:>12} {:>12}  environment/descriptor",
        "run", "state", "generation", "evaluations", "coverage", "qd score", "max fitness"
    );
    for r in reports {
        let generation = format!(
            "{}/{}",
            r.generation
                .map_or_else(|| "-".into(), |g| (g + 1).to_string()),
            r.generations_total
        );
        println!(
            "{:<14} {:<12} {:<14} {:>12} {:>8.2}% {:>12.2} {:>12}  {}/{}",
            r.run_id,
            r.state,
            generation,
            r.evaluations,
            r.coverage,
            r.qd_score,
            r.max_fitness
                .map_or_else(|| "-".into(), |m| format!("{m:.4}")),
            r.environment,
            r.descriptor
        );
    }
    Ok(ExitCode::SUCCESS)
}

async fn rollout(a: RolloutArgs) -> anyhow::Result<ExitCode> {
    let source = match (a.source.db, a.source.genome, a.source.actions, a.cell) {
        (Some(db), _, _, Some(cell)) => Source::Elite {
            db,
            run: a.run,
            cell,
        },
        (Some(_), _, _, None) => bail!("--db needs --cell C"),
        (None, Some(genome), _, _) => Source::Genome(genome),
        (None, None, Some(actions), _) => Source::Actions(actions),
        (None, None, None, _) => bail!("give --db FILE --cell C, --genome FILE or --actions FILE"),
    };
    let out = a.out.clone();
    let file = rollout::execute(Request {
        source,
        config: a.config,
        overrides: a.set,
        seed: a.seed,
        out: a.out,
    })
    .await?;
    let file = file.episode;
    let goal = match file.reached_goal {
        Some(true) => ", goal reached",
        Some(false) => ", goal not reached",
        None => "",
    };
    println!(
        "{} steps, return {:.4} (seed {}{goal}), written to {}",
        file.steps,
        file.total_return,
        file.seed,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
