//! `elites analyze`: clap definitions of the population analyses; the work is
//! [`crate::analyze`]'s.

use crate::analyze::compare::{self, CompareRequest};
use crate::analyze::distances::{self, DistancesRequest};
use crate::analyze::fps::{self, FpsInput, FpsRequest};
use crate::analyze::mds::{self, MdsRequest};
use crate::analyze::population::{PopulationRequest, Selection};
use crate::analyze::robustness::{self, RobustnessRequest};
use crate::analyze::separation::{self, SeparationRequest};
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use elites_common::analysis::behaviour::BehaviourMetric;
use elites_common::analysis::mds::{MdsInit, MdsOptions};
use elites_common::analysis::robustness::RobustnessOptions;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub(super) struct AnalyzeArgs {
    /// Threads of the parallel computations (default: one per core); results do not
    /// depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: AnalyzeCommand,
}

#[derive(Debug, Subcommand)]
enum AnalyzeCommand {
    /// The matrix of a behavioural metric between the samples of a population (CSV, NPY),
    /// the policy-level matrix with matched seeds, and the average distances of Tables
    /// 4.2–4.4.
    Distances(DistancesArgs),
    /// Metric MDS (SMACOF) of a distance matrix into two dimensions, with its stresses.
    Mds(MdsArgs),
    /// Greedy farthest point sampling of points, a distance matrix or a population (with the
    /// joint-robustness comparison of Table 6.4 for CartPole policies).
    Fps(FpsArgs),
    /// Robustness profiles and scores of CartPole policies on the 20 x 20 grid of gravities
    /// and pole lengths, and their joint robustness.
    Robustness(RobustnessArgs),
    /// The separation test of Tables 4.5 and 4.6: per pair of policies, MDS of their
    /// samples alone and whether the two convex hulls are disjoint.
    Separation(SeparationArgs),
    /// Mann–Whitney U tests of every pair of groups of a CSV table and their
    /// critical-difference diagram.
    Compare(CompareArgs),
}

#[derive(Debug, Args)]
struct SeparationArgs {
    #[command(flatten)]
    population: PopulationArgs,
    /// Metrics, comma-separated (as for `analyze distances`).
    #[arg(
        long = "metrics",
        value_delimiter = ',',
        default_value = "snapshots,last,signature,ot,dtw"
    )]
    metrics: Vec<String>,
    /// Episodes per sample, comma-separated (Table 4.5's columns).
    #[arg(long = "aggregates", value_delimiter = ',', default_value = "1,5,10")]
    aggregates: Vec<usize>,
    /// Samples per policy, s (each policy plays s times the largest aggregate episodes).
    #[arg(long, default_value_t = 10)]
    samples: usize,
    /// Seed of the reset seeds and of the MDS starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// SMACOF runs per pair.
    #[arg(long, default_value_t = 4)]
    n_init: usize,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// A CSV table with a header row.
    #[arg(long)]
    csv: PathBuf,
    /// The column naming each row's group.
    #[arg(long)]
    group: String,
    /// The numeric column to compare.
    #[arg(long)]
    value: String,
    /// Significance level of the diagram's bars.
    #[arg(long, default_value_t = 0.05)]
    alpha: f64,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

/// Where the policies of a population come from (any mix).
#[derive(Debug, Args)]
struct PopulationArgs {
    /// Run database of the stored runs (elites selected by --run and --cells/--top/--all).
    #[arg(long)]
    db: Option<PathBuf>,
    /// A run of --db, `RUN` or `RUN=LABEL` (the label of its elites; default the run id);
    /// repeat for several runs. Default: the newest run.
    #[arg(long = "run", value_name = "RUN[=LABEL]")]
    runs: Vec<String>,
    /// These cells of each run, comma-separated.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["top", "all"])]
    cells: Vec<u32>,
    /// The N fittest elites of each run.
    #[arg(long, value_name = "N", conflicts_with = "all")]
    top: Option<usize>,
    /// Every elite of each run (the default).
    #[arg(long)]
    all: bool,
    /// A genome file (JSON array or raw little-endian f32; needs --config); repeatable.
    #[arg(long = "genome", value_name = "FILE")]
    genomes: Vec<PathBuf>,
    /// Recorded episodes of one policy (JSON or NPZ; formats in the README); repeatable.
    #[arg(long = "recorded", value_name = "FILE")]
    recorded: Vec<PathBuf>,
    /// Run configuration of the genome files (environment and policy network).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Overrides a key of --config, e.g. `--set env.episode_length=500`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl PopulationArgs {
    fn request(self) -> PopulationRequest {
        let selection = if !self.cells.is_empty() {
            Some(Selection::Cells(self.cells))
        } else if let Some(n) = self.top {
            Some(Selection::Top(n))
        } else if self.all {
            Some(Selection::All)
        } else {
            None
        };
        PopulationRequest {
            db: self.db,
            runs: self.runs,
            selection,
            genomes: self.genomes,
            recorded: self.recorded,
            config: self.config,
            overrides: self.set,
        }
    }
}

#[derive(Debug, Args)]
struct DistancesArgs {
    #[command(flatten)]
    population: PopulationArgs,
    /// snapshots[:K] (K = 100), last, signature[:k] (k = 3), ot, dtw, fastdtw[:r] (r = 1),
    /// occupancy_l1 or occupancy_sinkhorn.
    #[arg(long)]
    metric: String,
    /// Episodes per sample (consecutive, disjoint: sample i uses episodes a·i … a·i+a−1).
    #[arg(long, default_value_t = 1)]
    aggregate: usize,
    /// Episodes per policy (a multiple of --aggregate), episode j from reset seed ω_j for
    /// every policy.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the reset seeds ω_j.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct MdsArgs {
    /// Distance matrix: CSV (no header) or .npy.
    #[arg(long)]
    matrix: PathBuf,
    /// Labels of the points: a samples.csv of `analyze distances`, or one label per line.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// SMACOF runs from random starts; the lowest stress is kept.
    #[arg(long, default_value_t = 4)]
    n_init: usize,
    /// Iterations per run at most.
    #[arg(long, default_value_t = 300)]
    max_iter: usize,
    /// Relative stress decrease below which a run stops.
    #[arg(long, default_value_t = 1e-6)]
    eps: f64,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Starts: `random` (the --n-init random ones, as scikit-learn), `classical` (one run
    /// from classical MDS) or `both` (the random ones and the classical one).
    #[arg(long, default_value = "both", value_parser = ["random", "classical", "both"])]
    init: String,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

fn mds_init(name: &str) -> MdsInit {
    match name {
        "random" => MdsInit::Random,
        "classical" => MdsInit::Classical,
        _ => MdsInit::RandomAndClassical,
    }
}

#[derive(Debug, Args)]
struct FpsArgs {
    /// Points to sample (CSV without header or .npy; Euclidean distances).
    #[arg(long, conflicts_with = "matrix")]
    points: Option<PathBuf>,
    /// Distance matrix to sample (CSV without header or .npy).
    #[arg(long)]
    matrix: Option<PathBuf>,
    #[command(flatten)]
    population: PopulationArgs,
    /// With a population: the metric between policies (as for `analyze distances`).
    #[arg(long)]
    metric: Option<String>,
    /// With a population: episodes per policy, all aggregated into its sample.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Size of the sample.
    #[arg(long)]
    size: usize,
    /// Index of the first point (default: drawn from --seed).
    #[arg(long)]
    start: Option<usize>,
    /// Seed of the start, the episodes and the random subsets.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// With a CartPole population: random subsets of --size to compare with.
    #[arg(long, default_value_t = 1000)]
    random: usize,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct RobustnessArgs {
    #[command(flatten)]
    population: PopulationArgs,
    /// Episodes per grid cell (their mean return is the cell's performance).
    #[arg(long, default_value_t = 1)]
    episodes: u32,
    /// Seed of the episodes' reset seeds (the same in every cell and for every policy).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Steps per episode.
    #[arg(long, default_value_t = 500)]
    episode_length: u32,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
}

fn metric(text: &str) -> anyhow::Result<BehaviourMetric> {
    Ok(text.parse::<BehaviourMetric>()?)
}

pub(super) async fn analyze(a: AnalyzeArgs) -> anyhow::Result<ExitCode> {
    if let Some(threads) = a.threads {
        if threads == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .context("cannot set up the thread pool")?;
    }
    let line = match a.command {
        AnalyzeCommand::Distances(d) => {
            distances::run(DistancesRequest {
                population: d.population.request(),
                metric: metric(&d.metric)?,
                aggregate: d.aggregate,
                episodes: d.episodes,
                seed: d.seed,
                out: d.out,
            })
            .await?
        }
        AnalyzeCommand::Mds(m) => {
            mds::run(MdsRequest {
                matrix: m.matrix,
                labels: m.labels,
                options: MdsOptions {
                    n_init: m.n_init,
                    max_iter: m.max_iter,
                    eps: m.eps,
                    seed: m.seed,
                    init: mds_init(&m.init),
                    ..MdsOptions::default()
                },
                out: m.out,
            })
            .await?
        }
        AnalyzeCommand::Fps(f) => {
            let input = match (f.points, f.matrix, f.metric) {
                (Some(p), None, None) => FpsInput::Points(p),
                (None, Some(m), None) => FpsInput::Matrix(m),
                (None, None, Some(text)) => FpsInput::Population {
                    request: f.population.request(),
                    metric: metric(&text)?,
                    episodes: f.episodes,
                },
                (None, None, None) => bail!(
                    "give --points FILE, --matrix FILE, or a population (--db/--genome/--recorded) \
                     with --metric M"
                ),
                _ => bail!("--metric goes with a population, not with --points or --matrix"),
            };
            fps::run(FpsRequest {
                input,
                size: f.size,
                start: f.start,
                seed: f.seed,
                random: f.random,
                out: f.out,
            })
            .await?
        }
        AnalyzeCommand::Robustness(r) => {
            robustness::run(RobustnessRequest {
                population: r.population.request(),
                options: RobustnessOptions {
                    episodes: r.episodes,
                    seed: r.seed,
                    episode_length: r.episode_length,
                },
                out: r.out,
            })
            .await?
        }
        AnalyzeCommand::Separation(s) => {
            separation::run(SeparationRequest {
                population: s.population.request(),
                metrics: s
                    .metrics
                    .iter()
                    .map(|m| metric(m))
                    .collect::<anyhow::Result<_>>()?,
                aggregates: s.aggregates,
                samples: s.samples,
                seed: s.seed,
                mds: MdsOptions {
                    n_init: s.n_init,
                    seed: s.seed,
                    init: MdsInit::RandomAndClassical,
                    ..MdsOptions::default()
                },
                out: s.out,
            })
            .await?
        }
        AnalyzeCommand::Compare(c) => {
            compare::run(CompareRequest {
                csv: c.csv,
                group: c.group,
                value: c.value,
                alpha: c.alpha,
                out: c.out,
            })
            .await?
        }
    };
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}
