//! The `elites-worker` command line.

use crate::grpc::GrpcSource;
use crate::runner::{WorkerOptions, run_worker};
use anyhow::Context;
use clap::Parser;
use std::ffi::OsString;
use tokio_util::sync::CancellationToken;

/// Rolls out policies for an elites coordinator.
#[derive(Debug, Parser)]
#[command(name = "elites-worker", version, about)]
pub struct Args {
    /// Coordinator address, e.g. http://127.0.0.1:50051.
    #[arg(long, env = "ELITES_COORDINATOR")]
    pub coordinator: String,
    /// Rollout threads (default: the number of cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Tasks held per thread, queued ahead to hide network round trips.
    #[arg(long, default_value_t = 4)]
    pub tasks_per_thread: usize,
    /// Longest wait between reconnection attempts when the coordinator is unreachable.
    #[arg(long, default_value_t = 5000)]
    pub max_backoff_ms: u64,
    /// Sleeps this long after each task (simulates a slow worker; for fault-injection tests).
    #[arg(long, default_value_t = 0, hide = true)]
    pub delay_ms: u64,
}

/// Runs the worker CLI with `args` (including the program name); returns the exit code.
pub fn main_with_args(args: impl IntoIterator<Item = OsString>) -> std::process::ExitCode {
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                std::process::ExitCode::from(2)
            } else {
                std::process::ExitCode::SUCCESS
            };
        }
    };
    init_logging();
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

fn run(args: Args) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async move {
        let source = GrpcSource::new(&args.coordinator)?;
        let mut options = WorkerOptions {
            tasks_per_thread: args.tasks_per_thread.max(1),
            task_delay: std::time::Duration::from_millis(args.delay_ms),
            max_backoff: std::time::Duration::from_millis(args.max_backoff_ms.max(1)),
            ..WorkerOptions::default()
        };
        if let Some(t) = args.threads {
            anyhow::ensure!(t >= 1, "--threads must be at least 1");
            options.threads = t;
        }
        let shutdown = CancellationToken::new();
        spawn_signal_handler(shutdown.clone());
        tracing::info!(coordinator = %args.coordinator, threads = options.threads, "worker starting");
        let stats = run_worker(source, options, shutdown).await.context("worker stopped")?;
        tracing::info!(
            evaluated = stats.evaluated,
            accepted = stats.accepted,
            stale = stats.stale,
            failed = stats.failed,
            policy_failures = stats.policy_failures,
            rejected = stats.rejected,
            "worker stopped"
        );
        Ok(())
    })
}

/// Cancels `token` on SIGINT or SIGTERM.
pub fn spawn_signal_handler(token: CancellationToken) {
    tokio::spawn(async move {
        wait_for_signal().await;
        tracing::info!("signal received, draining");
        token.cancel();
    });
}

#[cfg(unix)]
async fn wait_for_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) {
        (Ok(mut term), Ok(mut int)) => {
            tokio::select! {
                _ = term.recv() => {}
                _ = int.recv() => {}
            }
        }
        _ => {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

#[cfg(not(unix))]
async fn wait_for_signal() {
    let _ = tokio::signal::ctrl_c().await;
}
