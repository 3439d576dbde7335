//! `elites rollout`: plays one episode of a stored elite, a genome or an action sequence
//! and writes it as JSON.

use crate::rollout::{self, Request, Source};
use anyhow::bail;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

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
pub(super) struct RolloutArgs {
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

pub(super) async fn rollout(a: RolloutArgs) -> anyhow::Result<ExitCode> {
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
