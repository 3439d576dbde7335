//! A population to analyse: labelled policies from stored runs, genome files and
//! recorded episodes, and their episodes played from matched reset seeds.

use super::recorded;
use crate::config::RunConfig;
use crate::rollout::read_genome;
use crate::storage::{EliteRecord, Store};
use anyhow::{Context, bail};
use elites_common::cvt::Centroids;
use elites_common::env::{self, EnvConfig};
use elites_common::policy::{MlpLayout, Policy, PolicyConfig};
use elites_common::rollout::{Episode, rollout};
use elites_common::seed::{self, Stream};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Which elites of a stored run join the population.
#[derive(Debug, Clone, PartialEq)]
pub enum Selection {
    /// These cells.
    Cells(Vec<u32>),
    /// The `n` fittest elites (ties to the lower cell).
    Top(usize),
    /// Every elite.
    All,
}

/// Where the policies of a population come from.
#[derive(Debug, Clone, Default)]
pub struct PopulationRequest {
    /// Run database of the stored runs.
    pub db: Option<PathBuf>,
    /// Runs of `db`, each `RUN` or `RUN=LABEL` (the label of its elites; default the
    /// run id). Empty with `db`: the newest run.
    pub runs: Vec<String>,
    /// Which elites of each run (default: all).
    pub selection: Option<Selection>,
    /// Genome files (see [`read_genome`]), labelled by their file stem; they need `config`.
    pub genomes: Vec<PathBuf>,
    /// Recorded episode files (see [`recorded`]), each one policy labelled by its file stem
    /// (or the file's own `label`).
    pub recorded: Vec<PathBuf>,
    /// Run configuration of the genome files (environment and policy network).
    pub config: Option<PathBuf>,
    /// `KEY=VALUE` overrides of `config`.
    pub overrides: Vec<String>,
}

/// How a member acts.
#[derive(Debug, Clone)]
pub enum Behaviour {
    /// A policy network of `policy`'s layout in `env`.
    Policy {
        /// The environment it acts in.
        env: EnvConfig,
        /// Its architecture.
        policy: PolicyConfig,
        /// Its weights.
        genome: Vec<f32>,
    },
    /// Episodes recorded elsewhere, episode `j` standing for reset seed `ω_j`.
    Recorded(Vec<Episode>),
}

/// One policy of a population.
#[derive(Debug, Clone)]
pub struct Member {
    /// Its group (a run, a file): the colour of plots, the groups of comparisons.
    pub label: String,
    /// Its own name (e.g. `r1a2b…/cell 17`).
    pub name: String,
    /// Its fitness as stored, when it comes from a run.
    pub fitness: Option<f32>,
    /// How it acts.
    pub behaviour: Behaviour,
}

/// A loaded population.
#[derive(Debug, Clone)]
pub struct Population {
    /// The members, in the order of the request (runs, genomes, recordings).
    pub members: Vec<Member>,
    /// The configuration of the first run or of `--config`: the occupancy metrics' bins.
    pub config: Option<RunConfig>,
    /// Occupancy centroids stored with the first run, if it has them.
    pub stored_occupancy: Option<Centroids>,
}

impl Population {
    /// Loads the population `request` describes.
    pub async fn load(request: &PopulationRequest) -> anyhow::Result<Self> {
        let mut members = Vec::new();
        let mut config = None;
        let mut stored_occupancy = None;
        if let Some(db) = &request.db {
            let runs = load_runs(db, request).await?;
            for (label, run_config, occupancy, elites) in runs {
                for e in elites {
                    members.push(Member {
                        label: label.clone(),
                        name: format!("{label}/cell {}", e.cell),
                        fitness: Some(e.fitness),
                        behaviour: Behaviour::Policy {
                            env: run_config.env.clone(),
                            policy: run_config.policy.clone(),
                            genome: e.genome,
                        },
                    });
                }
                if config.is_none() {
                    stored_occupancy = occupancy;
                    config = Some(run_config);
                }
            }
        } else if !request.runs.is_empty() || request.selection.is_some() {
            bail!(
                "--run, --cells, --top and --all select elites of a run database: give --db FILE"
            );
        }
        if !request.genomes.is_empty() {
            let Some(path) = &request.config else {
                bail!("--genome needs --config FILE (the environment and policy network)");
            };
            let file_config = RunConfig::load(path, &request.overrides)?;
            for g in &request.genomes {
                let genome = read_genome(g)?;
                let label = stem(g);
                members.push(Member {
                    name: label.clone(),
                    label,
                    fitness: None,
                    behaviour: Behaviour::Policy {
                        env: file_config.env.clone(),
                        policy: file_config.policy.clone(),
                        genome,
                    },
                });
            }
            config.get_or_insert(file_config);
        } else if let Some(path) = &request.config {
            config.get_or_insert(RunConfig::load(path, &request.overrides)?);
        }
        for r in &request.recorded {
            let file = recorded::read(r)?;
            let label = file.label.unwrap_or_else(|| stem(r));
            members.push(Member {
                name: label.clone(),
                label,
                fitness: None,
                behaviour: Behaviour::Recorded(file.episodes),
            });
        }
        if members.is_empty() {
            bail!(
                "the population is empty: give --db FILE (with --run, --cells, --top or --all), \
                 --genome FILE or --recorded FILE"
            );
        }
        Ok(Self {
            members,
            config,
            stored_occupancy,
        })
    }

    /// The distinct labels in order of first appearance, and each member's label index.
    pub fn groups(&self) -> (Vec<String>, Vec<usize>) {
        super::mds::group(self.members.iter().map(|m| m.label.clone()).collect())
    }
}

/// A run's label, config, stored occupancy centroids and selected elites.
type LoadedRun = (String, RunConfig, Option<Centroids>, Vec<EliteRecord>);

async fn load_runs(db: &Path, request: &PopulationRequest) -> anyhow::Result<Vec<LoadedRun>> {
    let store = Store::open_existing(db).await?;
    let loaded = async {
        let mut wanted: Vec<(String, Option<String>)> = request
            .runs
            .iter()
            .map(|r| match r.split_once('=') {
                Some((id, label)) => (id.to_owned(), Some(label.to_owned())),
                None => (r.clone(), None),
            })
            .collect();
        if wanted.is_empty() {
            match store.list_runs().await?.pop() {
                Some(s) => wanted.push((s.run_id, None)),
                None => bail!("{} holds no run", db.display()),
            }
        }
        let mut out = Vec::new();
        for (run_id, label) in wanted {
            let stored = store
                .load_run(&run_id)
                .await
                .with_context(|| format!("run {run_id} of {}", db.display()))?;
            let origin = format!("config stored with run {run_id}");
            let config = RunConfig::parse_stored(&stored.config_toml, &origin, &[])?;
            let occupancy = stored
                .occupancy_centroids
                .map(|b| Centroids::new(b.dim, b.data))
                .transpose()
                .with_context(|| format!("run {run_id}: stored occupancy centroids"))?;
            let elites = select(&run_id, stored.elites, request.selection.as_ref())?;
            out.push((label.unwrap_or(run_id), config, occupancy, elites));
        }
        Ok(out)
    }
    .await;
    store.close().await;
    loaded
}

/// The elites `selection` picks, in cell order (`Top`: fittest first).
fn select(
    run_id: &str,
    mut elites: Vec<EliteRecord>,
    selection: Option<&Selection>,
) -> anyhow::Result<Vec<EliteRecord>> {
    match selection.unwrap_or(&Selection::All) {
        Selection::All => Ok(elites),
        Selection::Top(n) => {
            elites.sort_by(|a, b| b.fitness.total_cmp(&a.fitness).then(a.cell.cmp(&b.cell)));
            if elites.len() < *n {
                bail!(
                    "run {run_id} has {} elites, fewer than --top {n}",
                    elites.len()
                );
            }
            elites.truncate(*n);
            Ok(elites)
        }
        Selection::Cells(cells) => cells
            .iter()
            .map(|&c| {
                elites
                    .iter()
                    .find(|e| e.cell == c)
                    .cloned()
                    .with_context(|| format!("cell {c} of run {run_id} holds no elite"))
            })
            .collect(),
    }
}

fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// Reset seed `ω_j` of episode `j` of every policy: what an evaluation with task seed
/// `seed` uses for its episode `j`.
pub fn reset_seed(seed: u64, j: usize) -> u64 {
    seed::derive(seed, Stream::Episode, &[j as u64])
}

/// Episodes `0 .. episodes` of every member, from the reset seeds [`reset_seed`] (policies
/// in parallel; the same episodes whatever the thread count). Recorded members give their
/// first `episodes` recorded episodes and must have that many.
pub fn play(
    population: &Population,
    episodes: usize,
    seed: u64,
) -> anyhow::Result<Vec<Vec<Episode>>> {
    population
        .members
        .par_iter()
        .map(|m| match &m.behaviour {
            Behaviour::Recorded(recorded) => {
                if recorded.len() < episodes {
                    bail!(
                        "{} has {} recorded episodes; the analysis uses {episodes}",
                        m.name,
                        recorded.len()
                    );
                }
                Ok(recorded[..episodes].to_vec())
            }
            Behaviour::Policy {
                env,
                policy,
                genome,
            } => play_policy(env, policy, genome, episodes, seed)
                .with_context(|| format!("cannot play {}", m.name)),
        })
        .collect()
}

/// Episodes of one policy network.
pub fn play_policy(
    env_config: &EnvConfig,
    policy: &PolicyConfig,
    genome: &[f32],
    episodes: usize,
    seed: u64,
) -> anyhow::Result<Vec<Episode>> {
    let mut environment = env::make(env_config)?;
    let layout = MlpLayout::new(
        environment.obs_dim(),
        &policy.hidden,
        environment.action_dim(),
    )?;
    let mut net = Policy::new(layout, environment.action_low(), environment.action_high())?;
    (0..episodes)
        .map(|j| {
            let mut e = Episode::default();
            rollout(
                environment.as_mut(),
                &mut net,
                genome,
                reset_seed(seed, j),
                &mut e,
            )?;
            Ok(e)
        })
        .collect()
}
