//! `elites run`, `serve` and `resume`: a [`Session`] with progress bars and messages.

use crate::config::RunConfig;
use crate::driver::RunOutcome;
use crate::session::{Event, Opened, Plan as SessionPlan, Session, Start};
use crate::setup::Tessellation;
use anyhow::{Context, bail};
use elites_common::cvt::KMeansProgress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// What the command line asked for.
pub(super) struct Plan {
    pub db: PathBuf,
    pub start: Start,
    pub workers: usize,
    pub listen: Option<SocketAddr>,
    pub quiet: bool,
}

/// Runs a session to its end, showing its progress; exit code 130 when interrupted.
pub(super) async fn execute(plan: Plan) -> anyhow::Result<ExitCode> {
    let db_name = plan.db.display().to_string();
    // Everything that can refuse the start is checked before a run is created or claimed.
    if plan.workers == 0 && plan.listen.is_none() {
        bail!("no workers: give --workers N (at least 1), or --listen ADDR for remote workers");
    }
    let listener = match plan.listen {
        Some(addr) => Some(
            tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("cannot listen on {addr}"))?,
        ),
        None => None,
    };
    let spinner = spinner(plan.quiet);
    let mut tell = |event: Event<'_>| show(event, &db_name, &spinner, None);
    let opened = Session::open(
        SessionPlan {
            db: plan.db.clone(),
            start: plan.start,
            workers: plan.workers,
            listener,
        },
        &mut tell,
    )
    .await;
    spinner.finish_and_clear();
    let session = match opened? {
        Opened::Ready(session) => session,
        Opened::AlreadyFinished {
            run,
            last_generation,
            generations_total,
        } => {
            println!(
                "run {run} already finished at generation {} of {generations_total}; nothing to do",
                last_generation.map_or_else(|| "none".into(), |g| g.to_string()),
            );
            return Ok(ExitCode::SUCCESS);
        }
    };
    let shutdown = CancellationToken::new();
    cancel_on_signal(shutdown.clone());
    let progress = progress_bar(session.config(), plan.quiet);
    let mut tell = |event: Event<'_>| show(event, &db_name, &spinner, Some(&progress));
    let ended = session.run(&shutdown, &mut tell).await;
    progress.finish_and_clear();
    let ended = ended?;
    println!("{}", ended.status.render());
    match ended.outcome {
        RunOutcome::Finished => Ok(ExitCode::SUCCESS),
        RunOutcome::Interrupted => {
            eprintln!(
                "interrupted; continue with: elites resume --db {db_name} --run {}",
                ended.run_id
            );
            Ok(ExitCode::from(130))
        }
    }
}

/// Shows one event of a session: tessellation progress on the spinner, generations on
/// the progress bar (or a line every tenth of the run without a terminal), the rest as
/// lines on stderr.
fn show(event: Event<'_>, db_name: &str, spinner: &ProgressBar, bar: Option<&ProgressBar>) {
    match event {
        Event::Tessellating(which, progress) => {
            let what = match which {
                Tessellation::Occupancy => "occupancy centroids",
                Tessellation::Archive => "archive cells",
                Tessellation::Projected => "projected reference cells",
            };
            spinner.set_message(match progress {
                KMeansProgress::Seeding { done, total } => {
                    format!("k-means for {what}: seeding {done}/{total}")
                }
                KMeansProgress::Iteration {
                    iteration,
                    shift,
                    threshold,
                } => format!(
                    "k-means for {what}: iteration {iteration} (shift {shift:.3e}, tolerance {threshold:.3e})"
                ),
            });
        }
        Event::Created(run) => {
            spinner.finish_and_clear();
            eprintln!("run {run} created in {db_name}");
        }
        Event::DescriptorMemory { descriptor, memory } => {
            eprintln!("descriptor {descriptor}: {memory}");
        }
        Event::Resuming(run, after) => eprintln!(
            "resuming run {run} from {db_name} after generation {}",
            after.map_or_else(|| "none (from the start)".into(), |g| g.to_string())
        ),
        Event::Serving(addr, run) => eprintln!("serving gRPC on {addr} (run {run})"),
        Event::Generation(r) => {
            let Some(shown) = bar else {
                return;
            };
            shown.set_position(r.generation + 1);
            shown.set_message(format!(
                "cov {}  qd {:.1}  max {}  {:.0} ev/s",
                super::percent(r.metrics.coverage, 1),
                r.metrics.qd_score,
                r.metrics
                    .max_fitness
                    .map_or_else(|| "-".into(), |m| format!("{m:.3}")),
                r.evaluations_per_second
            ));
            if shown.is_hidden()
                && (r.generation + 1).is_multiple_of((r.generations_total / 10).max(1))
            {
                eprintln!(
                    "generation {}/{}: coverage {}, qd score {:.1}, max fitness {}",
                    r.generation + 1,
                    r.generations_total,
                    super::percent(r.metrics.coverage, 1),
                    r.metrics.qd_score,
                    r.metrics
                        .max_fitness
                        .map_or_else(|| "-".into(), |m| format!("{m:.4}"))
                );
            }
        }
    }
}

fn spinner(quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    if quiet || !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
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

/// Cancels `token` on SIGINT or SIGTERM: the run stops at the next generation boundary.
pub(super) fn cancel_on_signal(token: CancellationToken) {
    tokio::spawn(async move {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            if let (Ok(mut term), Ok(mut int)) = (
                signal(SignalKind::terminate()),
                signal(SignalKind::interrupt()),
            ) {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = int.recv() => {}
                }
            } else {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        tracing::info!("signal received, stopping at the next generation boundary");
        token.cancel();
    });
}
