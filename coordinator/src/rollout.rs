//! `elites rollout`: one episode of a stored elite, a genome file or an action sequence,
//! recorded with [`elites_common::trace`] and written as one JSON file.
//!
//! With a stored elite, the default reset seed is the one its evaluation used: the task is
//! recovered by re-evaluating the genome, under the run's stored config, on every task seed
//! of the elite's generation and keeping the one that reproduces its stored fitness and
//! descriptor bit for bit (an evaluation is a pure function of genome and task seed).

use crate::config::RunConfig;
use crate::setup;
use crate::storage::{EliteRecord, Store, StoredRun};
use anyhow::{Context, bail};
use elites_common::cvt::Centroids;
use elites_common::descriptor::{DescriptorConfig, DescriptorKind};
use elites_common::env::{self, EnvConfig};
use elites_common::evaluation::{EvalError, Evaluator};
use elites_common::seed::{self, Stream};
use elites_common::trace::{self, Controls, Trace};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What plays the episode.
#[derive(Debug, Clone)]
pub enum Source {
    /// The elite of `cell` in `run` (default: the newest run) of the database `db`.
    Elite {
        /// The run database.
        db: PathBuf,
        /// The run; `None` for the newest run of the database.
        run: Option<String>,
        /// The archive cell.
        cell: u32,
    },
    /// A genome file (see [`read_genome`]).
    Genome(PathBuf),
    /// An action sequence file (see [`read_actions`]).
    Actions(PathBuf),
}

/// One `elites rollout` invocation.
#[derive(Debug, Clone)]
pub struct Request {
    /// What plays the episode.
    pub source: Source,
    /// The configuration; optional with a stored elite, whose run's config is the default.
    pub config: Option<PathBuf>,
    /// `KEY=VALUE` overrides applied to the configuration.
    pub overrides: Vec<String>,
    /// The reset seed; `None` for the default (see the module documentation).
    pub seed: Option<u64>,
    /// Where the JSON goes.
    pub out: PathBuf,
}

/// The task a stored elite was evaluated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RecoveredTask {
    /// Index of the task in the elite's generation.
    pub index: u32,
    /// The task seed.
    pub seed: u64,
    /// The reset seed of the task's first episode.
    pub episode_seed: u64,
}

/// Where the episode came from, as written to the JSON file.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SourceRecord {
    /// A stored elite, with what the database holds about it.
    Elite {
        /// The run database.
        db: String,
        /// The run.
        run: String,
        /// The archive cell.
        cell: u32,
        /// Generation in which the elite entered the cell.
        generation: u64,
        /// Stored fitness.
        fitness: f32,
        /// Stored descriptor.
        descriptor: Vec<f32>,
        /// Stored goal flag.
        reached_goal: Option<bool>,
        /// The task of the elite's evaluation, `None` if no task reproduces it.
        task: Option<RecoveredTask>,
        /// The archive cell this episode's descriptor falls in (nearest centroid under the
        /// run's metric); `None` when the descriptor is not of the run's kind and size.
        episode_cell: Option<u32>,
    },
    /// A genome file.
    Genome {
        /// The file.
        file: String,
    },
    /// An action sequence file.
    Actions {
        /// The file.
        file: String,
    },
}

/// The JSON document `elites rollout` writes (schema in the README): the configuration
/// and source of the episode, then the recorded episode's fields.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeFile {
    /// The environment configuration the episode ran with.
    pub env: EnvConfig,
    /// The descriptor kind of the episode's descriptor.
    pub descriptor_kind: DescriptorKind,
    /// Where the episode came from.
    pub source: SourceRecord,
    /// The episode: environment name, seed, steps, return, goal, final position,
    /// descriptor, observations, actions, rewards and done flags.
    #[serde(flatten)]
    pub episode: Trace,
}

impl EpisodeFile {
    fn new(config: &RunConfig, source: SourceRecord, episode: Trace) -> Self {
        Self {
            env: config.env.clone(),
            descriptor_kind: config.descriptor.kind,
            source,
            episode,
        }
    }
}

/// Errors of the files `elites rollout` reads and writes.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// A file could not be read.
    #[error("cannot read `{}`", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write `{}`", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A file's content is not in the expected format.
    #[error("`{}` {problem}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, as a predicate ("is not ...").
        problem: String,
    },
}

/// Reads a genome: a JSON array of numbers when the file's first and last non-whitespace
/// bytes are `[` and `]`, otherwise raw little-endian `f32` (as the `elites.genome` column
/// of the database holds it).
pub fn read_genome(path: &Path) -> Result<Vec<f32>, FileError> {
    let bytes = read(path)?;
    let text = bytes.trim_ascii();
    if text.first() == Some(&b'[') && text.last() == Some(&b']') {
        return serde_json::from_slice(text).map_err(|e| FileError::Format {
            path: path.to_owned(),
            problem: format!("is not a JSON array of numbers: {e}"),
        });
    }
    elites_common::codec::bytes_to_f32s(&bytes).ok_or_else(|| FileError::Format {
        path: path.to_owned(),
        problem: format!(
            "is neither a JSON array nor raw little-endian f32: its {} bytes are not a \
             multiple of 4",
            bytes.len()
        ),
    })
}

/// Reads an action sequence: a JSON array of arrays of numbers, one per step.
pub fn read_actions(path: &Path) -> Result<Vec<Vec<f32>>, FileError> {
    serde_json::from_slice(&read(path)?).map_err(|e| FileError::Format {
        path: path.to_owned(),
        problem: format!("is not a JSON array of arrays of numbers: {e}"),
    })
}

fn read(path: &Path) -> Result<Vec<u8>, FileError> {
    std::fs::read(path).map_err(|source| FileError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Writes `bytes` to `path` atomically: into a temporary file beside it, synced, then
/// renamed over `path`, so that `path` is either untouched or complete.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let failed = |source| FileError::Write {
        path: path.to_owned(),
        source,
    };
    let name = path.file_name().ok_or_else(|| {
        failed(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path does not name a file",
        ))
    })?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    let result = written.and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(failed(e));
    }
    Ok(())
}

/// What a genome or action file holds, owned for the blocking task.
enum FileControls {
    Genome(Vec<f32>),
    Actions(Vec<Vec<f32>>),
}

/// One episode of a genome or action file under the request's config, from the
/// request's seed (default 0).
async fn play_file(
    request: &Request,
    source: SourceRecord,
    controls: FileControls,
) -> anyhow::Result<EpisodeFile> {
    let config = load_config(request)?;
    let seed = request.seed.unwrap_or(0);
    let played = tokio::task::spawn_blocking(move || {
        let controls = match &controls {
            FileControls::Genome(genome) => Controls::Policy(genome),
            FileControls::Actions(actions) => Controls::Actions(actions),
        };
        play(&config, None, controls, seed, seed)
            .map(|trace| EpisodeFile::new(&config, source, trace))
    });
    played.await.context("rollout task panicked")?
}

/// Runs `request`: plays and records the episode, writes the JSON file, and returns it.
pub async fn execute(request: Request) -> anyhow::Result<EpisodeFile> {
    let file = match &request.source {
        Source::Elite { db, run, cell } => {
            let stored = load_elite(db, run.as_deref(), *cell).await?;
            let request = request.clone();
            tokio::task::spawn_blocking(move || replay_elite(&request, stored))
                .await
                .context("rollout task panicked")??
        }
        Source::Genome(path) => {
            let genome = read_genome(path)?;
            let source = SourceRecord::Genome {
                file: path.display().to_string(),
            };
            play_file(&request, source, FileControls::Genome(genome)).await?
        }
        Source::Actions(path) => {
            let actions = read_actions(path)?;
            let source = SourceRecord::Actions {
                file: path.display().to_string(),
            };
            play_file(&request, source, FileControls::Actions(actions)).await?
        }
    };
    let json = serde_json::to_vec(&file).context("cannot encode the episode as JSON")?;
    write_atomically(&request.out, &json)?;
    Ok(file)
}

/// The `--config` file with the overrides; required without a stored elite.
fn load_config(request: &Request) -> anyhow::Result<RunConfig> {
    let Some(path) = &request.config else {
        bail!("--config FILE is required with --genome and --actions");
    };
    Ok(RunConfig::load(path, &request.overrides)?)
}

/// A stored run and the elite of one of its cells.
struct StoredElite {
    db: PathBuf,
    run: StoredRun,
    elite: EliteRecord,
}

async fn load_elite(db: &Path, run: Option<&str>, cell: u32) -> anyhow::Result<StoredElite> {
    let store = Store::open_existing(db).await?;
    let loaded = async {
        let run_id = match run {
            Some(r) => r.to_owned(),
            None => match store.list_runs().await?.pop() {
                Some(s) => s.run_id,
                None => bail!("{} holds no run yet", db.display()),
            },
        };
        store.load_run(&run_id).await.map_err(anyhow::Error::from)
    }
    .await;
    store.close().await;
    let mut stored = loaded?;
    let run_id = &stored.summary.run_id;
    let cells = stored
        .summary
        .population
        .unwrap_or(stored.summary.archive_cells);
    if u64::from(cell) >= cells {
        bail!(
            "run {run_id} has {cells} cells (0 to {}); there is no cell {cell}",
            cells.saturating_sub(1)
        );
    }
    let Some(position) = stored.elites.iter().position(|e| e.cell == cell) else {
        let filled: Vec<String> = stored
            .elites
            .iter()
            .take(10)
            .map(|e| e.cell.to_string())
            .collect();
        let more = if stored.elites.len() > filled.len() {
            ", ..."
        } else {
            ""
        };
        bail!(
            "cell {cell} of run {run_id} holds no elite; {} of {cells} cells are filled{}",
            stored.elites.len(),
            if filled.is_empty() {
                String::new()
            } else {
                format!(": {}{more}", filled.join(", "))
            }
        );
    };
    let elite = stored.elites.swap_remove(position);
    Ok(StoredElite {
        db: db.to_owned(),
        run: stored,
        elite,
    })
}

/// Recovers the elite's task, then plays it with the rollout config (the `--config` file,
/// or the run's stored config, with the overrides).
fn replay_elite(request: &Request, stored: StoredElite) -> anyhow::Result<EpisodeFile> {
    let StoredElite { db, run, elite } = stored;
    let run_id = run.summary.run_id.clone();
    let origin = format!("config stored with run {run_id}");
    let run_config = RunConfig::parse_stored(&run.config_toml, &origin, &[])?;
    let run_occupancy = run
        .occupancy_centroids
        .map(|b| Centroids::new(b.dim, b.data))
        .transpose()
        .with_context(|| format!("run {run_id}: stored occupancy centroids"))?;
    let task = recover_task(&run_config, run_occupancy.as_ref(), &elite).with_context(|| {
        format!(
            "cannot re-evaluate the elite of cell {} of run {run_id}",
            elite.cell
        )
    })?;
    if task.is_none() && request.seed.is_none() {
        eprintln!(
            "warning: no task of generation {} reproduces the stored fitness and descriptor of \
             cell {} of run {run_id}; playing reset seed 0",
            elite.generation, elite.cell
        );
    }
    let config = match &request.config {
        Some(path) => RunConfig::load(path, &request.overrides)?,
        None => RunConfig::parse_stored(&run.config_toml, &origin, &request.overrides)?,
    };
    // The run's centroids define its occupancy descriptor; other shapes are computed.
    let fits = |c: &Centroids| {
        env::make(&config.env).is_ok_and(|e| {
            c.dim() == DescriptorConfig::occupancy_dim(e.as_ref())
                && c.len() == config.descriptor.occupancy_centroids
        })
    };
    let run_occupancy_for_cells = run_occupancy.clone();
    let occupancy = run_occupancy.filter(fits);
    let seed = request.seed.or(task.map(|t| t.episode_seed)).unwrap_or(0);
    let task_seed = task.map_or(seed, |t| t.seed);
    let archive = Centroids::new(run.archive_centroids.dim, run.archive_centroids.data)
        .with_context(|| format!("run {run_id}: stored archive centroids"))?;
    let same_descriptor = config.descriptor.kind == run_config.descriptor.kind;
    let trace = play(
        &config,
        occupancy,
        Controls::Policy(&elite.genome),
        seed,
        task_seed,
    )
    .with_context(|| {
        format!(
            "cannot replay the elite of cell {} of run {run_id}",
            elite.cell
        )
    })?;
    let episode_cell = if same_descriptor && trace.descriptor.len() == archive.dim() {
        let rule = run_config
            .descriptor
            .cell_rule(run_occupancy_for_cells.as_ref())
            .with_context(|| format!("run {run_id}: the archive's cell rule"))?;
        rule.nearest(&archive, &trace.descriptor)
            .ok()
            .and_then(|c| u32::try_from(c).ok())
    } else {
        None
    };
    let source = SourceRecord::Elite {
        db: db.display().to_string(),
        run: run_id,
        cell: elite.cell,
        generation: elite.generation,
        fitness: elite.fitness,
        descriptor: elite.descriptor,
        reached_goal: elite.reached_goal,
        task,
        episode_cell,
    };
    Ok(EpisodeFile::new(&config, source, trace))
}

/// The task of the elite's generation whose evaluation reproduces the stored elite.
fn recover_task(
    config: &RunConfig,
    occupancy: Option<&Centroids>,
    elite: &EliteRecord,
) -> anyhow::Result<Option<RecoveredTask>> {
    let spec = config.evaluation_spec();
    let mut evaluator = Evaluator::new(&spec, occupancy.cloned())?;
    // Generation 0 evaluates the initial batch, every later one a full batch (Driver::ask).
    let tasks = if elite.generation == 0 {
        config.emitter.initial_batch
    } else {
        config.emitter.batch_size
    };
    let tasks = u32::try_from(tasks).context("batch size exceeds u32")?;
    let seeds = (0..tasks).map(|i| seed::task_seed(config.seed, elite.generation, i));
    let found = evaluator.find_task(&elite.genome, elite.fitness, &elite.descriptor, seeds)?;
    Ok(found.and_then(|i| u32::try_from(i).ok()).map(|index| {
        let task_seed = seed::task_seed(config.seed, elite.generation, index);
        RecoveredTask {
            index,
            seed: task_seed,
            episode_seed: seed::derive(task_seed, Stream::Episode, &[0]),
        }
    }))
}

/// Plays one episode with `config`, computing the occupancy centroids from the config
/// when its descriptor needs them and `occupancy` is `None`.
fn play(
    config: &RunConfig,
    occupancy: Option<Centroids>,
    controls: Controls<'_>,
    seed: u64,
    task_seed: u64,
) -> anyhow::Result<Trace> {
    let spec = config.evaluation_spec();
    if let Controls::Policy(genome) = controls {
        // Before the occupancy centroids, which may take a while.
        let expected = spec.genome_len()?;
        if genome.len() != expected {
            return Err(EvalError::GenomeLength {
                expected,
                got: genome.len(),
            }
            .into());
        }
    }
    let occupancy = match occupancy {
        Some(c) => Some(c),
        None => {
            if config.descriptor.needs_occupancy_centroids() {
                eprintln!(
                    "computing the {} occupancy centroids of the config",
                    config.descriptor.occupancy_centroids
                );
            }
            setup::occupancy_centroids(config, &mut |_| {})?
        }
    };
    Ok(trace::trace(
        &spec,
        occupancy.as_ref(),
        controls,
        seed,
        task_seed,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn genomes_read_as_json_or_raw_f32() {
        let dir = tempfile::tempdir().unwrap();
        let json = dir.path().join("g.json");
        std::fs::write(&json, " [1.5, -2, 3e-3]\n").unwrap();
        assert_eq!(read_genome(&json).unwrap(), [1.5, -2.0, 3e-3]);
        let raw = dir.path().join("g.f32");
        let values = [0.25f32, -7.0, f32::MIN_POSITIVE];
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&raw, &bytes).unwrap();
        assert_eq!(read_genome(&raw).unwrap(), values);
        std::fs::write(&raw, &bytes[..5]).unwrap();
        let msg = read_genome(&raw).unwrap_err().to_string();
        assert!(msg.contains("not a multiple of 4"), "{msg}");
        std::fs::write(&json, "[1, \"x\"]").unwrap();
        let msg = read_genome(&json).unwrap_err().to_string();
        assert!(msg.contains("is not a JSON array of numbers"), "{msg}");
        let missing = dir.path().join("missing.json");
        let msg = read_genome(&missing).unwrap_err().to_string();
        assert!(
            msg.starts_with("cannot read") && msg.contains("missing.json"),
            "{msg}"
        );
    }

    #[test]
    fn actions_read_as_json_rows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        std::fs::write(&path, "[[0, 1], [0.5, -1]]").unwrap();
        assert_eq!(
            read_actions(&path).unwrap(),
            [vec![0.0, 1.0], vec![0.5, -1.0]]
        );
        std::fs::write(&path, "[0, 1]").unwrap();
        assert!(read_actions(&path).is_err());
    }

    #[test]
    fn writes_are_complete_or_absent() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episode.json");
        write_atomically(&path, b"{}").unwrap();
        write_atomically(&path, b"[1]").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"[1]");
        let entries = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(entries, 1, "no temporary file is left behind");
        let bad = dir.path().join("no-such-dir").join("episode.json");
        let msg = write_atomically(&bad, b"{}").unwrap_err().to_string();
        assert!(
            msg.starts_with("cannot write") && msg.contains("no-such-dir"),
            "{msg}"
        );
    }
}
