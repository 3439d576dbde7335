//! Building a run: tessellations at creation, or everything back from the database.

use crate::config::{ArchiveKind, RunConfig};
use crate::storage::{Blob2d, NewRun, StoredRun};
use elites_common::archive::{Archive, Elite};
use elites_common::cvt::{self, Centroids, KMeansParams, KMeansProgress};
use elites_common::descriptor::{DescriptorConfig, DescriptorSpace};
use elites_common::env;
use elites_common::ids::CellIndex;
use elites_common::projected::{self, ReferenceRepertoire};
use elites_common::seed::{self, Stream};
use elites_common::task::SpecBundle;
use std::sync::Arc;

/// Errors of preparing a run.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The environment of the configuration cannot be built.
    #[error("invalid run configuration: {0}")]
    Env(#[from] elites_common::env::EnvError),
    /// The descriptor does not fit the environment.
    #[error("invalid run configuration: {0}")]
    Descriptor(#[from] elites_common::descriptor::DescriptorError),
    /// The evaluation spec does not fit its environment.
    #[error("invalid run configuration: {0}")]
    Spec(#[from] elites_common::evaluation::EvalError),
    /// The evaluation spec cannot be bundled for workers.
    #[error("invalid run configuration: {0}")]
    Bundle(#[from] elites_common::task::SpecError),
    /// A tessellation could not be computed or loaded.
    #[error("tessellation: {0}")]
    Cvt(#[from] cvt::CvtError),
    /// Stored data does not fit the run's configuration.
    #[error("stored run does not match its configuration: {0}")]
    Mismatch(String),
}

/// Which tessellation a progress report is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tessellation {
    /// The state-action centroids of the occupancy descriptor.
    Occupancy,
    /// The archive's cells.
    Archive,
    /// The reference cells of the projected metrics.
    Projected,
}

/// Everything a run needs in memory, whether new or resumed.
pub struct PreparedRun {
    /// The run's configuration.
    pub config: RunConfig,
    /// What workers need, with its content hash.
    pub spec: Arc<SpecBundle>,
    /// The archive (empty for a new run).
    pub archive: Archive,
    /// Added to each fitness for the QD score (minus the lowest possible fitness).
    pub fitness_offset: f64,
    /// Genome length.
    pub genome_len: usize,
    /// Descriptor length.
    pub descriptor_dim: usize,
    /// The accumulated projected repertoire over the run's reference tessellation (every
    /// policy inserted so far); `None` when the environment has no reference space, or the
    /// run was created before projected metrics existed.
    pub accumulated: Option<ReferenceRepertoire>,
}

impl std::fmt::Debug for PreparedRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedRun")
            .field("spec_hash", &self.spec.hash)
            .field("genome_len", &self.genome_len)
            .field("descriptor_dim", &self.descriptor_dim)
            .finish_non_exhaustive()
    }
}

impl PreparedRun {
    /// The archive centroids as stored (no rows for a dominated-novelty population).
    pub fn archive_blob(&self) -> Blob2d {
        Blob2d {
            dim: self.archive.dim(),
            data: self
                .archive
                .centroids()
                .map_or_else(Vec::new, |c| c.as_slice().to_vec()),
        }
    }

    /// The reference tessellation of the projected metrics as stored, if any.
    pub fn projected_blob(&self) -> Option<Blob2d> {
        self.accumulated.as_ref().map(|r| Blob2d {
            dim: r.centroids().dim(),
            data: r.centroids().as_slice().to_vec(),
        })
    }

    /// The record that creates this prepared run as `run_id`, created at `created_at_ms`,
    /// with `config_toml` as its stored configuration.
    pub fn new_run(&self, run_id: &str, config_toml: String, created_at_ms: i64) -> NewRun {
        NewRun {
            run_id: run_id.to_owned(),
            config_toml,
            seed: self.config.seed,
            generations_total: self.config.generations,
            spec_hash: self.spec.hash.clone(),
            created_at_ms,
            archive_centroids: self.archive_blob(),
            occupancy_centroids: self.occupancy_blob(),
            projected_centroids: self.projected_blob(),
            population: self.population(),
        }
    }

    /// The places of a dominated-novelty population; `None` for a CVT archive.
    pub fn population(&self) -> Option<u64> {
        self.archive
            .centroids()
            .is_none()
            .then_some(self.archive.num_cells() as u64)
    }

    /// The occupancy centroids as stored, if any.
    pub fn occupancy_blob(&self) -> Option<Blob2d> {
        self.spec.occupancy.as_ref().map(|c| Blob2d {
            dim: c.dim(),
            data: c.as_slice().to_vec(),
        })
    }
}

struct Dims {
    genome_len: usize,
    descriptor_dim: usize,
    fitness_offset: f64,
    space: DescriptorSpace,
}

fn dims(config: &RunConfig) -> Result<Dims, SetupError> {
    let spec = config.evaluation_spec();
    let environment = env::make(&config.env)?;
    let space = config.descriptor.space(environment.as_ref())?;
    let min_fitness = spec.min_fitness()?;
    Ok(Dims {
        genome_len: spec.genome_len()?,
        descriptor_dim: spec.descriptor_dim()?,
        fitness_offset: -f64::from(min_fitness),
        space,
    })
}

/// Computes the tessellations of a new run (CPU-heavy: run it off the async runtime).
///
/// Both are pure functions of the config and seed: the occupancy centroids from
/// uniform samples in `[-1, 1]^(ds+da)`, the archive's from uniform samples in the
/// descriptor's box or Dirichlet(1) samples in its simplex.
pub fn prepare_new(
    config: RunConfig,
    progress: &mut dyn FnMut(Tessellation, KMeansProgress),
) -> Result<PreparedRun, SetupError> {
    let d = dims(&config)?;
    let occupancy = occupancy_centroids(&config, &mut |p| progress(Tessellation::Occupancy, p))?;
    let centroids = match config.archive.kind {
        ArchiveKind::Cvt => Some(archive_centroids(&config, &d, &mut |p| {
            progress(Tessellation::Archive, p)
        })?),
        ArchiveKind::Dns => None,
    };
    let reference = reference_centroids(&config, &mut |p| progress(Tessellation::Projected, p))?;
    let mut prepared = finish(config, d, centroids, occupancy)?;
    prepared.accumulated = reference.map(ReferenceRepertoire::new);
    Ok(prepared)
}

/// The archive's CVT: k-means of `archive.cvt_samples` uniform samples in the descriptor's
/// box, or Dirichlet(1) samples in its simplex.
fn archive_centroids(
    config: &RunConfig,
    d: &Dims,
    progress: &mut dyn FnMut(KMeansProgress),
) -> Result<Centroids, SetupError> {
    let mut rng = seed::rng(seed::derive(config.seed, Stream::ArchiveCvt, &[0]));
    let samples = match &d.space {
        DescriptorSpace::Box { low, high } => {
            cvt::sample_uniform_box(config.archive.cvt_samples, low, high, &mut rng)
        }
        DescriptorSpace::Simplex { dim } => {
            cvt::sample_dirichlet_ones(config.archive.cvt_samples, *dim, &mut rng)
        }
    };
    let params = KMeansParams {
        k: config.archive.cells,
        max_iter: config.cvt.max_iter,
        tol: config.cvt.tol,
    };
    let (centroids, _) = cvt::kmeans(
        &samples,
        d.descriptor_dim,
        &params,
        seed::derive(config.seed, Stream::ArchiveCvt, &[1]),
        progress,
    )?;
    Ok(centroids)
}

/// The reference tessellation of the projected metrics of `config` (`None` when its
/// environment has no reference space): `metrics.projected_cells` centroids by k-means of
/// `metrics.projected_cvt_samples` uniform samples in the reference space's box, seeded from
/// the run seed as the archive's centroids are (CPU-heavy: run it off the async runtime).
pub fn reference_centroids(
    config: &RunConfig,
    progress: &mut dyn FnMut(KMeansProgress),
) -> Result<Option<Centroids>, SetupError> {
    let environment = env::make(&config.env)?;
    let Some((low, high)) = projected::reference_box(environment.as_ref()) else {
        return Ok(None);
    };
    let mut rng = seed::rng(seed::derive(config.seed, Stream::ProjectedCvt, &[0]));
    let samples =
        cvt::sample_uniform_box(config.metrics.projected_cvt_samples, &low, &high, &mut rng);
    let params = KMeansParams {
        k: config.metrics.projected_cells,
        max_iter: config.cvt.max_iter,
        tol: config.cvt.tol,
    };
    let (centroids, _) = cvt::kmeans(
        &samples,
        low.len(),
        &params,
        seed::derive(config.seed, Stream::ProjectedCvt, &[1]),
        progress,
    )?;
    Ok(Some(centroids))
}

/// The occupancy centroids of `config` (`None` when its descriptor needs none), computed
/// as a new run with this config computes them (CPU-heavy: run it off the async runtime).
pub fn occupancy_centroids(
    config: &RunConfig,
    progress: &mut dyn FnMut(KMeansProgress),
) -> Result<Option<Centroids>, SetupError> {
    if !config.descriptor.needs_occupancy_centroids() {
        return Ok(None);
    }
    let environment = env::make(&config.env)?;
    let dim = DescriptorConfig::occupancy_dim(environment.as_ref());
    let low = vec![-1.0f32; dim];
    let high = vec![1.0f32; dim];
    let mut rng = seed::rng(seed::derive(config.seed, Stream::OccupancyCvt, &[0]));
    let samples = cvt::sample_uniform_box(
        config.descriptor.occupancy_cvt_samples,
        &low,
        &high,
        &mut rng,
    );
    let params = KMeansParams {
        k: config.descriptor.occupancy_centroids,
        max_iter: config.cvt.max_iter,
        tol: config.cvt.tol,
    };
    let (centroids, _) = cvt::kmeans(
        &samples,
        dim,
        &params,
        seed::derive(config.seed, Stream::OccupancyCvt, &[1]),
        progress,
    )?;
    Ok(Some(centroids))
}

/// The prepared run over the archive's `centroids` (`None` for a dominated-novelty
/// population).
fn finish(
    config: RunConfig,
    d: Dims,
    centroids: Option<Centroids>,
    occupancy: Option<Centroids>,
) -> Result<PreparedRun, SetupError> {
    let rule = config.descriptor.cell_rule(occupancy.as_ref())?;
    let spec = SpecBundle::new(config.evaluation_spec(), occupancy)?;
    let archive = match centroids {
        Some(centroids) => Archive::new(centroids, rule),
        None => Archive::dns(config.dns.params(), d.descriptor_dim, rule),
    };
    Ok(PreparedRun {
        config,
        spec: Arc::new(spec),
        archive,
        fitness_offset: d.fitness_offset,
        genome_len: d.genome_len,
        descriptor_dim: d.descriptor_dim,
        accumulated: None,
    })
}

/// Rebuilds a stored run: config, centroids and archive exactly as committed.
pub fn prepare_resume(config: RunConfig, stored: StoredRun) -> Result<PreparedRun, SetupError> {
    let d = dims(&config)?;
    let blob = |b: Blob2d| Centroids::new(b.dim, b.data);
    let stored_archive = stored.archive_centroids;
    let centroids = match config.archive.kind {
        ArchiveKind::Cvt => {
            let centroids = blob(stored_archive)?;
            if centroids.dim() != d.descriptor_dim || centroids.len() != config.archive.cells {
                return Err(SetupError::Mismatch(format!(
                    "archive centroids are {}x{}, the config asks for {}x{}",
                    centroids.len(),
                    centroids.dim(),
                    config.archive.cells,
                    d.descriptor_dim
                )));
            }
            Some(centroids)
        }
        ArchiveKind::Dns => {
            if !stored_archive.data.is_empty() || stored_archive.dim != d.descriptor_dim {
                return Err(SetupError::Mismatch(format!(
                    "the run stored {} archive centroid values of dimension {}, a \
                     dominated-novelty population of {}-value descriptors has none",
                    stored_archive.data.len(),
                    stored_archive.dim,
                    d.descriptor_dim
                )));
            }
            None
        }
    };
    let occupancy = stored.occupancy_centroids.map(blob).transpose()?;
    if config.descriptor.needs_occupancy_centroids() != occupancy.is_some() {
        return Err(SetupError::Mismatch(
            "occupancy centroids missing or unexpected".into(),
        ));
    }
    let mut prepared = finish(config, d, centroids, occupancy)?;
    if prepared.spec.hash != stored.summary.spec_hash {
        return Err(SetupError::Mismatch(format!(
            "the evaluation spec hashes to {}, the run was created with {}; \
             this build would not evaluate policies as the run did",
            prepared.spec.hash, stored.summary.spec_hash
        )));
    }
    let projected_dim = prepared.spec.spec.projected_dim()?;
    if let Some(stored_reference) = stored.projected_centroids {
        let reference = blob(stored_reference)?;
        if projected_dim == 0
            || reference.dim() != projected_dim
            || reference.len() != prepared.config.metrics.projected_cells
        {
            return Err(SetupError::Mismatch(format!(
                "projected reference centroids are {}x{}, the config asks for {}x{}",
                reference.len(),
                reference.dim(),
                prepared.config.metrics.projected_cells,
                projected_dim
            )));
        }
        let mut accumulated = ReferenceRepertoire::new(reference);
        for c in stored.accumulated_projected {
            accumulated.restore(c.cell, c.fitness).map_err(|err| {
                SetupError::Mismatch(format!("accumulated projected repertoire: {err}"))
            })?;
        }
        prepared.accumulated = Some(accumulated);
    }
    let projects = prepared.accumulated.is_some();
    for e in stored.elites {
        let projected = e.projected.unwrap_or_default();
        if projects && projected.len() != projected_dim {
            return Err(SetupError::Mismatch(format!(
                "elite of cell {} has a projected φ′ of {} values, the reference space has {}",
                e.cell,
                projected.len(),
                projected_dim
            )));
        }
        let elite = Elite {
            genome: e.genome,
            fitness: e.fitness,
            descriptor: e.descriptor,
            projected,
            reached_goal: e.reached_goal,
            generation: e.generation,
        };
        prepared
            .archive
            .restore(CellIndex(e.cell), elite)
            .map_err(|err| SetupError::Mismatch(format!("elite of cell {}: {err}", e.cell)))?;
    }
    Ok(prepared)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::{NewRun, Store};
    use elites_common::env::cart_pole::PoleMassLength;

    const CART_POLE: &str = "seed = 3\ngenerations = 5\n[env]\nname = \"cart_pole\"\n\
        pole_half_length = 1.25\n[descriptor]\nkind = \"occupancy_l1\"\n\
        occupancy_centroids = 8\noccupancy_cvt_samples = 64\n[archive]\ncells = 10\n\
        cvt_samples = 100\n";

    /// A `cart_pole` run stored by a build before `env.pole_mass_length` (its config
    /// without the key, its spec hashed without it) resumes with `follows_length`, what
    /// that build computed; a new run stores `fixed` and resumes with it.
    #[tokio::test]
    async fn cart_pole_runs_of_earlier_builds_resume_as_follows_length() {
        let fresh = RunConfig::parse(CART_POLE, "t", &[]).unwrap();
        assert_eq!(fresh.env.pole_mass_length, Some(PoleMassLength::Fixed));
        // What an earlier build created: the same config, no key anywhere.
        let mut legacy = fresh.clone();
        legacy.env.pole_mass_length = None;
        let legacy_toml = legacy.to_toml().unwrap();
        assert!(!legacy_toml.contains("pole_mass_length"), "{legacy_toml}");
        let old = prepare_new(legacy, &mut |_, _| {}).unwrap();
        assert!(!old.spec.spec_json.contains("pole_mass_length"));
        let new = prepare_new(fresh.clone(), &mut |_, _| {}).unwrap();
        assert!(new.spec.spec_json.contains(r#""pole_mass_length":"fixed""#));
        assert_ne!(new.spec.hash, old.spec.hash);

        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("runs.sqlite")).await.unwrap();
        for (run, config_toml, prepared) in [
            ("rold", legacy_toml, &old),
            ("rnew", fresh.to_toml().unwrap(), &new),
        ] {
            store
                .create_run(&prepared.new_run(run, config_toml, 1))
                .await
                .unwrap();
        }

        let stored = store.load_run("rold").await.unwrap();
        let config = RunConfig::parse_stored(&stored.config_toml, "stored", &[]).unwrap();
        assert_eq!(
            config.env.pole_mass_length,
            Some(PoleMassLength::FollowsLength)
        );
        let resumed = prepare_resume(config, stored).unwrap();
        assert_eq!(resumed.spec.hash, old.spec.hash);
        assert_eq!(resumed.spec.spec_json, old.spec.spec_json);
        // Read as a new config, the old run would evaluate differently, which the spec
        // hash refuses.
        let stored = store.load_run("rold").await.unwrap();
        let as_new = RunConfig::parse(&stored.config_toml, "stored", &[]).unwrap();
        let err = prepare_resume(as_new, stored).err().unwrap();
        assert!(matches!(err, SetupError::Mismatch(_)), "{err}");

        let stored = store.load_run("rnew").await.unwrap();
        assert!(
            stored.config_toml.contains("pole_mass_length = \"fixed\""),
            "{}",
            stored.config_toml
        );
        let config = RunConfig::parse_stored(&stored.config_toml, "stored", &[]).unwrap();
        assert_eq!(config, fresh);
        let resumed = prepare_resume(config, stored).unwrap();
        assert_eq!(resumed.spec.hash, new.spec.hash);
        store.close().await;
    }

    /// A run of a spec whose evaluation changed (evaluation revision 1: `final_xy` here),
    /// stored by an earlier build with the hash of its spec JSON alone, is refused; the
    /// same run created by this build resumes.
    #[tokio::test]
    async fn runs_whose_evaluation_changed_since_their_build_are_refused() {
        let config_toml = "seed = 3\ngenerations = 5\n[descriptor]\nkind = \"final_xy\"\n\
            [archive]\ncells = 10\ncvt_samples = 100\n";
        let config = RunConfig::parse(config_toml, "t", &[]).unwrap();
        let prepared = prepare_new(config.clone(), &mut |_, _| {}).unwrap();
        assert_eq!(
            elites_common::task::evaluation_revision(&prepared.spec.spec),
            1
        );
        use sha2::Digest as _;
        let mut h = sha2::Sha256::new();
        h.update(prepared.spec.spec_json.as_bytes());
        h.update([0u8]);
        h.update(0u32.to_le_bytes());
        let earlier_hash = hex::encode(h.finalize());
        assert_ne!(earlier_hash, prepared.spec.hash);

        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("runs.sqlite")).await.unwrap();
        for (run, spec_hash) in [("rold", &earlier_hash), ("rnew", &prepared.spec.hash)] {
            store
                .create_run(&NewRun {
                    spec_hash: spec_hash.clone(),
                    ..prepared.new_run(run, config.to_toml().unwrap(), 1)
                })
                .await
                .unwrap();
        }
        let stored = store.load_run("rold").await.unwrap();
        let err = prepare_resume(config.clone(), stored).err().unwrap();
        let message = err.to_string();
        assert!(
            message.contains("would not evaluate policies as the run did"),
            "{message}"
        );
        let stored = store.load_run("rnew").await.unwrap();
        prepare_resume(config, stored).unwrap();
        store.close().await;
    }
}
