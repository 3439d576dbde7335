//! The `elites` command line: run, serve, resume, status, runs, rollout, study, studies,
//! report. Clap definitions and printing only; the work is the library's (a
//! [`crate::session::Session`] for run, serve and resume).

mod analyze;
mod query;
mod report;
mod rollout;
mod run;
mod study;

use crate::config::RunConfig;
use crate::session::Start;
use clap::{Args, Parser, Subcommand};
use rollout::RolloutArgs;
use std::ffi::OsString;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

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
    /// Prints a configuration with every key resolved (defaults filled in) and the sizes it
    /// implies: observation and action dimensions, genome length, descriptor dimension and
    /// memory.
    Config(ConfigShowArgs),
    /// Plays one episode of a stored elite, a genome or an action sequence and writes it as JSON.
    Rollout(RolloutArgs),
    /// Runs a study (a plan's grid of runs, several at once on one set of workers), or
    /// resumes one.
    Study(StudyArgs),
    /// Lists the studies in a database.
    Studies(StudiesArgs),
    /// Writes a study's report into a directory: CSV tables, Mann–Whitney U tests,
    /// critical-difference diagrams and curves (SVG), report.md and index.html.
    Report(ReportArgs),
    /// Analyses a population of policies: behavioural distances, MDS, farthest point
    /// sampling, robustness, the separation test, and statistics of any table.
    Analyze(analyze::AnalyzeArgs),
}

#[derive(Debug, Args)]
struct ReportArgs {
    /// SQLite database of the study.
    #[arg(long, default_value = "study.sqlite")]
    db: PathBuf,
    /// The study to report (see `elites studies`).
    #[arg(long, value_name = "STUDY_ID")]
    study: String,
    /// Directory to write the report into (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Metric of the final table, the tests and the diagrams: coverage, qd_score,
    /// max_fitness, mean_fitness or solved (0/1).
    #[arg(long, default_value = "max_fitness")]
    metric: String,
    /// Compare every run at this generation (default: each run's last committed one).
    #[arg(long, value_name = "G")]
    generation: Option<u64>,
    /// Keep the runs of the report already in DIR (its generations.csv) that this study
    /// does not have (same axis labels and seed), and report them together: for a plan
    /// run in pieces, e.g. with `elites study --runs`, on several machines or databases.
    #[arg(long)]
    merge: bool,
    /// Leave out the runs that have not finished (by default they are reported at their
    /// last committed generation).
    #[arg(long)]
    finished_only: bool,
}

#[derive(Debug, Args)]
struct StudyArgs {
    /// The study plan (TOML) of a new study.
    #[arg(long, conflicts_with = "resume", required_unless_present = "resume")]
    plan: Option<PathBuf>,
    /// Continue the unfinished runs of the study given by --study (see `elites studies`).
    #[arg(long, requires = "study")]
    resume: bool,
    /// The study to resume.
    #[arg(long, value_name = "STUDY_ID", requires = "resume")]
    study: Option<String>,
    /// Overrides a config key of every run, after the plan's own overrides.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// SQLite database of the study and its runs (created if missing).
    #[arg(long, default_value = "study.sqlite")]
    db: PathBuf,
    /// Embedded workers (default: the number of cores; 0 with --listen for remote workers only).
    #[arg(long)]
    workers: Option<usize>,
    /// Serve gRPC on this address (status queries, remote workers).
    #[arg(long)]
    listen: Option<SocketAddr>,
    /// Most runs in flight at once (default 2: the workers roll out one run's offspring
    /// while another trains its critics).
    #[arg(long)]
    concurrent: Option<usize>,
    /// With --resume: take runs over even if their process looks alive.
    #[arg(long)]
    force: bool,
    /// Only these runs of the plan, by position in run order (0-based): positions and
    /// half-open ranges, comma-separated, e.g. `0..10,60`. For a plan split over several
    /// machines or databases (`elites report --merge` gathers their reports).
    #[arg(long, value_name = "LIST", conflicts_with = "resume")]
    runs: Option<String>,
}

#[derive(Debug, Args)]
struct StudiesArgs {
    /// SQLite database.
    #[arg(long, default_value = "study.sqlite")]
    db: PathBuf,
    /// Print a JSON array.
    #[arg(long)]
    json: bool,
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
    /// Print the run's stored configuration, resolved as `elites config` prints it
    /// (with --db).
    #[arg(long, requires = "db")]
    config: bool,
}

#[derive(Debug, Args)]
struct ConfigShowArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Print one JSON object mirroring the TOML.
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
        Command::Run(_)
        | Command::Status(_)
        | Command::Runs(_)
        | Command::Config(_)
        | Command::Rollout(_)
        | Command::Study(_)
        | Command::Studies(_)
        | Command::Report(_)
        | Command::Analyze(_) => "warn",
        _ => "info",
    };
    // sqlx warns of every statement slower than a second with its whole text (a schema
    // migration of a large database, a big commit): noise, not a problem of the user's.
    let default = format!("{default},sqlx::query=error");
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&default));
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
            run::execute(run::Plan {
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
            run::execute(run::Plan {
                db: a.db,
                start: Start::New(Box::new(config)),
                workers: a.workers,
                listen: Some(a.listen),
                quiet: a.quiet,
            })
            .await
        }
        Command::Resume(a) => {
            let workers = workers_beside(a.workers, a.listen.is_some());
            run::execute(run::Plan {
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
        Command::Status(a) => query::status(a).await,
        Command::Runs(a) => query::runs(a).await,
        Command::Config(a) => query::config(&a.config.load()?, a.json),
        Command::Rollout(a) => rollout::rollout(a).await,
        Command::Study(a) => {
            let workers = workers_beside(a.workers, a.listen.is_some());
            study::execute(study::StudyRequest {
                plan: a.plan,
                resume: if a.resume { a.study } else { None },
                force: a.force,
                set: a.set,
                db: a.db,
                workers,
                listen: a.listen,
                concurrent: a.concurrent,
                runs: a.runs,
            })
            .await
        }
        Command::Studies(a) => study::studies(&a.db, a.json).await,
        Command::Report(a) => {
            report::execute(report::ReportRequest {
                db: a.db,
                study: a.study,
                out: a.out,
                metric: a.metric,
                generation: a.generation,
                merge: a.merge,
                finished_only: a.finished_only,
            })
            .await
        }
        Command::Analyze(a) => analyze::analyze(a).await,
    }
}

/// The embedded workers asked for, else none beside a listener for remote workers, else
/// one per core.
fn workers_beside(workers: Option<usize>, listening: bool) -> usize {
    workers.unwrap_or_else(|| if listening { 0 } else { default_workers() })
}

fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A coverage for people: `12.5%` with `decimals` decimals, `n/a` when it is not defined
/// (a dominated-novelty population).
fn percent(coverage: Option<f64>, decimals: usize) -> String {
    coverage.map_or_else(|| "n/a".to_owned(), |c| format!("{c:.decimals$}%"))
}
