//! Run configuration: a TOML file, validated on load, with dotted-path overrides.
//!
//! Every key is known: an unknown key, a value of the wrong type or a value out of
//! range is an error that names the key by its dotted path (`emitter.iso_sigma`).

use elites_common::descriptor::{DescriptorConfig, DescriptorKind};
use elites_common::emitter::IsoLineConfig;
use elites_common::env::cart_pole::{self, PoleMassLength};
use elites_common::env::{self, EnvConfig};
use elites_common::evaluation::EvaluationSpec;
use elites_common::lease::LeaseConfig;
use elites_common::policy::PolicyConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod derived;
mod memory;
mod overrides;
mod pga;

pub use derived::{DerivedSizes, Resolved};
pub use memory::{DescriptorMemory, MAX_DESCRIPTOR_BYTES};
use overrides::apply_override;
pub use pga::PgaConfig;

/// Errors of loading or validating a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file `{path}`")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("config `{origin}` is not valid TOML: {message}")]
    Syntax { origin: String, message: String },
    /// A key is unknown or has a value of the wrong type.
    #[error("config key `{key}`: {message}")]
    Key { key: String, message: String },
    /// A key's value is refused by the part it configures, whose error is the source;
    /// a report of the chain, as the command line prints, names the key and then says why.
    #[error("config key `{key}`")]
    Invalid {
        key: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A `--set` argument is not of the form KEY=VALUE.
    #[error(
        "`--set {0}` is not of the form KEY=VALUE (for example `--set emitter.iso_sigma=0.01`)"
    )]
    BadOverride(String),
}

impl ConfigError {
    /// The configuration key the error is about, if it names one.
    pub fn config_key(&self) -> Option<&str> {
        match self {
            Self::Key { key, .. } | Self::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }

    fn key(key: &str, message: impl Into<String>) -> Self {
        Self::Key {
            key: key.to_string(),
            message: message.into(),
        }
    }

    fn invalid(key: &str, source: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Invalid {
            key: key.to_string(),
            source: Box::new(source),
        }
    }
}

/// The whole configuration of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run seed: every random stream of the run derives from it.
    #[serde(default)]
    pub seed: u64,
    /// Number of generations, the initial population being generation 0.
    #[serde(default = "default_generations")]
    pub generations: u64,
    /// Environment.
    #[serde(default)]
    pub env: EnvConfig,
    /// Policy network.
    #[serde(default)]
    pub policy: PolicyConfig,
    /// Behavioural descriptor.
    #[serde(default)]
    pub descriptor: DescriptorConfig,
    /// Archive tessellation.
    #[serde(default)]
    pub archive: ArchiveConfig,
    /// k-means parameters of both tessellations (archive and occupancy).
    #[serde(default)]
    pub cvt: CvtConfig,
    /// Offspring generation.
    #[serde(default)]
    pub emitter: EmitterConfig,
    /// Evaluation of one genome.
    #[serde(default)]
    pub evaluation: EvaluationConfig,
    /// Lease timing (never affects results).
    #[serde(default)]
    pub lease: LeaseSettings,
    /// Policy-gradient assistance (PGA-MAP-Elites); off by default.
    #[serde(default)]
    pub pga: PgaConfig,
    /// The projected metrics' reference tessellation.
    #[serde(default)]
    pub metrics: MetricsConfig,
    /// The dominated-novelty population (`archive.kind = "dns"`).
    #[serde(default)]
    pub dns: DnsConfig,
}

fn default_generations() -> u64 {
    2000
}

/// The archive: MAP-Elites over a CVT (thesis Table A.2: 1000 cells from 50,000 samples;
/// 10,000 for the occupancy Sinkhorn descriptor), or a dominated-novelty population.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArchiveConfig {
    /// How the archive keeps elites.
    pub kind: ArchiveKind,
    /// Number of cells (centroids) M.
    pub cells: usize,
    /// Samples drawn in the descriptor space for k-means; when the config does not say,
    /// [`SINKHORN_CVT_SAMPLES`] for `occupancy_sinkhorn` (Table A.2), 50,000 otherwise.
    pub cvt_samples: usize,
}

/// The archive's k-means samples for `occupancy_sinkhorn` when the config does not set
/// `archive.cvt_samples` (thesis Table A.2).
pub const SINKHORN_CVT_SAMPLES: usize = 10_000;

/// How the archive keeps elites.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArchiveKind {
    /// One elite per cell of a CVT of the descriptor space (`archive.cells`).
    #[default]
    Cvt,
    /// Dominated novelty search (thesis Section 6.4.1): a population of `dns.population`.
    Dns,
}

/// Dominated novelty search (thesis Section 6.4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DnsConfig {
    /// Population size N.
    pub population: usize,
    /// Neighbours k of the score; when the config does not say, 5 for the thesis's
    /// variant and 15 for QDax's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k: Option<usize>,
    /// Whose score: the thesis's (strictly fitter neighbours, +inf below k of them) or
    /// QDax's `DominatedNoveltyRepertoire` (fitter or equal, the mean over those there are).
    pub variant: DnsVariantConfig,
}

/// Whose dominated-novelty score.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DnsVariantConfig {
    /// Thesis Section 6.4.1.
    #[default]
    Thesis,
    /// QDax's `DominatedNoveltyRepertoire`.
    Qdax,
}

impl Default for DnsConfig {
    fn default() -> Self {
        Self {
            population: 200,
            k: None,
            variant: DnsVariantConfig::Thesis,
        }
    }
}

impl DnsConfig {
    /// The population's parameters, with `k`'s default for the variant.
    pub fn params(&self) -> elites_common::dns::DnsParams {
        use elites_common::dns::{DnsParams, DnsVariant};
        let (variant, default_k) = match self.variant {
            DnsVariantConfig::Thesis => (DnsVariant::Thesis, 5),
            DnsVariantConfig::Qdax => (DnsVariant::Qdax, 15),
        };
        DnsParams {
            population: self.population,
            k: self.k.unwrap_or(default_k),
            variant,
        }
    }
}

impl Default for ArchiveConfig {
    fn default() -> Self {
        Self {
            kind: ArchiveKind::Cvt,
            cells: 1000,
            cvt_samples: 50_000,
        }
    }
}

/// The reference tessellation of the projected metrics (thesis Definition 27): a CVT of
/// the environment's reference space `Φ′` (see `elites_common::projected`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Reference cells `n′`.
    pub projected_cells: usize,
    /// Samples drawn uniformly in `Φ′`'s box for the reference k-means.
    pub projected_cvt_samples: usize,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            projected_cells: 1000,
            projected_cvt_samples: 50_000,
        }
    }
}

/// k-means stopping rule, shared by the archive and occupancy tessellations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CvtConfig {
    /// Lloyd iteration cap.
    pub max_iter: usize,
    /// Relative tolerance on the centre shift (as scikit-learn's `tol`).
    pub tol: f64,
}

impl Default for CvtConfig {
    fn default() -> Self {
        Self {
            max_iter: 300,
            tol: 1e-4,
        }
    }
}

/// Offspring generation (thesis Table A.2: 128 per generation, sigmas 0.05 and 0.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmitterConfig {
    /// Offspring per generation.
    pub batch_size: usize,
    /// Size of the random initial population (generation 0).
    pub initial_batch: usize,
    /// Iso+LineDD isotropic sigma.
    pub iso_sigma: f32,
    /// Iso+LineDD line sigma.
    pub line_sigma: f32,
}

impl Default for EmitterConfig {
    fn default() -> Self {
        Self {
            batch_size: 128,
            initial_batch: 128,
            iso_sigma: 0.05,
            line_sigma: 0.1,
        }
    }
}

impl EmitterConfig {
    /// The Iso+LineDD parameters.
    pub fn iso_line(&self) -> IsoLineConfig {
        IsoLineConfig {
            iso_sigma: self.iso_sigma,
            line_sigma: self.line_sigma,
        }
    }
}

/// How one genome is evaluated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// Episodes per evaluation; fitness is their mean return.
    pub episodes: u32,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self { episodes: 1 }
    }
}

/// Lease timing; changes how fast lost work is redone, never what is computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeaseSettings {
    /// A task not reported within this time is handed out again.
    pub timeout_ms: u64,
    /// A worker silent for this long is considered lost and its tasks handed out again.
    pub worker_timeout_ms: u64,
    /// How often a busy worker must still poll (its heartbeat).
    pub heartbeat_ms: u64,
    /// Failures of one task reported by workers before the run stops with an error.
    pub max_failures: u32,
    /// Most leases one worker holds at once; its free slots beyond are ignored.
    pub max_leases_per_worker: u32,
    /// Most workers registered at once; further registrations are refused until some
    /// leave or are lost.
    pub max_workers: u32,
}

impl Default for LeaseSettings {
    fn default() -> Self {
        let defaults = LeaseConfig::default();
        Self {
            timeout_ms: defaults.lease_timeout_ms,
            worker_timeout_ms: defaults.worker_timeout_ms,
            heartbeat_ms: 2_000,
            max_failures: defaults.max_failures,
            max_leases_per_worker: defaults.max_leases_per_worker,
            max_workers: defaults.max_workers,
        }
    }
}

impl LeaseSettings {
    /// The lease table's configuration.
    pub fn lease_config(&self) -> LeaseConfig {
        LeaseConfig {
            lease_timeout_ms: self.timeout_ms,
            worker_timeout_ms: self.worker_timeout_ms,
            max_failures: self.max_failures,
            max_leases_per_worker: self.max_leases_per_worker,
            max_workers: self.max_workers,
        }
    }
}

impl RunConfig {
    /// Reads, overrides and validates a config file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), overrides)
    }

    /// Parses, overrides and validates config text; `origin` names it in errors.
    ///
    /// For a new run: keys left out take their defaults (`env.pole_mass_length` of a
    /// `cart_pole` config `fixed`). A run's stored config is read with
    /// [`RunConfig::parse_stored`].
    pub fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        Self::parse_as(text, origin, overrides, ConfigSource::New)
    }

    /// [`RunConfig::parse`] for the resolved configuration stored with a run, which
    /// builds before `env.pole_mass_length` stored without it: a stored `cart_pole`
    /// config without the key resolves to `follows_length`, what those builds computed
    /// (see [`resolve_pole_mass_length`]).
    pub fn parse_stored(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Self, ConfigError> {
        Self::parse_as(text, origin, overrides, ConfigSource::Stored)
    }

    fn parse_as(
        text: &str,
        origin: &str,
        overrides: &[String],
        source: ConfigSource,
    ) -> Result<Self, ConfigError> {
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| ConfigError::Syntax {
                    origin: origin.to_string(),
                    message: e.message().to_string(),
                })?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let samples_given = table
            .get("archive")
            .and_then(toml::Value::as_table)
            .is_some_and(|a| a.contains_key("cvt_samples"));
        let mut config: RunConfig = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| {
                let path = e.path().to_string();
                let inner = e.into_inner();
                let message = inner.message().to_string();
                let key = unknown_field_key(&path, &message).unwrap_or(path);
                ConfigError::Key { key, message }
            })?;
        if !samples_given && config.descriptor.kind == DescriptorKind::OccupancySinkhorn {
            config.archive.cvt_samples = SINKHORN_CVT_SAMPLES;
        }
        resolve_pole_mass_length(&mut config.env, source);
        config.validate()?;
        Ok(config)
    }

    /// The resolved configuration as TOML, as stored with the run.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::invalid("seed", e))
    }

    /// Checks every value's range; errors name the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: u64| {
            if v == 0 {
                Err(ConfigError::key(key, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        // `samples` (at key `key`) must be at least `clusters` (at key `of`).
        let enough_samples = |key: &str, samples: usize, of: &str, clusters: usize| {
            if samples < clusters {
                Err(ConfigError::key(
                    key,
                    format!("must be at least {of} ({clusters}), got {samples}"),
                ))
            } else {
                Ok(())
            }
        };
        positive("generations", self.generations)?;
        if i64::try_from(self.seed).is_err() {
            return Err(ConfigError::key(
                "seed",
                format!("must be at most {}", i64::MAX),
            ));
        }
        let envs = env::names();
        if !envs.contains(&self.env.name.as_str()) {
            return Err(ConfigError::key(
                "env.name",
                format!(
                    "unknown environment `{}` (known: {})",
                    self.env.name,
                    envs.join(", ")
                ),
            ));
        }
        if let Some(len) = self.env.episode_length {
            positive("env.episode_length", u64::from(len))?;
        }
        if let Err(e) = env::make(&self.env) {
            return Err(match e {
                env::EnvError::Parameter { key, problem } => ConfigError::invalid(key, problem),
                other => ConfigError::invalid("env", other),
            });
        }
        if self.policy.hidden.contains(&0) {
            return Err(ConfigError::key(
                "policy.hidden",
                "hidden layer sizes must be at least 1",
            ));
        }
        if !(self.policy.init_std.is_finite() && self.policy.init_std > 0.0) {
            return Err(ConfigError::key(
                "policy.init_std",
                "must be a positive number",
            ));
        }
        positive("archive.cells", self.archive.cells as u64)?;
        positive("dns.population", self.dns.population as u64)?;
        if let Some(k) = self.dns.k {
            positive("dns.k", k as u64)?;
        }
        enough_samples(
            "archive.cvt_samples",
            self.archive.cvt_samples,
            "archive.cells",
            self.archive.cells,
        )?;
        if self.descriptor.needs_occupancy_centroids() {
            positive(
                "descriptor.occupancy_centroids",
                self.descriptor.occupancy_centroids as u64,
            )?;
            enough_samples(
                "descriptor.occupancy_cvt_samples",
                self.descriptor.occupancy_cvt_samples,
                "descriptor.occupancy_centroids",
                self.descriptor.occupancy_centroids,
            )?;
        }
        if self.descriptor.kind == DescriptorKind::Random {
            positive("descriptor.random_dim", self.descriptor.random_dim as u64)?;
        }
        positive(
            "metrics.projected_cells",
            self.metrics.projected_cells as u64,
        )?;
        enough_samples(
            "metrics.projected_cvt_samples",
            self.metrics.projected_cvt_samples,
            "metrics.projected_cells",
            self.metrics.projected_cells,
        )?;
        positive("cvt.max_iter", self.cvt.max_iter as u64)?;
        if !(self.cvt.tol.is_finite() && self.cvt.tol >= 0.0) {
            return Err(ConfigError::key("cvt.tol", "must be a non-negative number"));
        }
        positive("emitter.batch_size", self.emitter.batch_size as u64)?;
        positive("emitter.initial_batch", self.emitter.initial_batch as u64)?;
        for (key, v) in [
            ("emitter.iso_sigma", self.emitter.iso_sigma),
            ("emitter.line_sigma", self.emitter.line_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::key(key, "must be a non-negative number"));
            }
        }
        positive("evaluation.episodes", u64::from(self.evaluation.episodes))?;
        positive("lease.timeout_ms", self.lease.timeout_ms)?;
        positive("lease.worker_timeout_ms", self.lease.worker_timeout_ms)?;
        positive("lease.heartbeat_ms", self.lease.heartbeat_ms)?;
        if self.lease.heartbeat_ms >= self.lease.worker_timeout_ms {
            return Err(ConfigError::key(
                "lease.heartbeat_ms",
                "must be shorter than lease.worker_timeout_ms",
            ));
        }
        positive("lease.max_failures", u64::from(self.lease.max_failures))?;
        positive(
            "lease.max_leases_per_worker",
            u64::from(self.lease.max_leases_per_worker),
        )?;
        positive("lease.max_workers", u64::from(self.lease.max_workers))?;
        self.pga.validate()?;
        let spec = self.evaluation_spec();
        spec.validate()
            .map_err(|e| ConfigError::invalid("evaluation", e))?;
        let memory = self.descriptor_memory()?;
        if memory.total() > MAX_DESCRIPTOR_BYTES {
            return Err(ConfigError::key(
                "archive.cvt_samples",
                format!(
                    "descriptors of dimension {} for {} CVT samples, cells and offspring \
                     need {:.1} GiB, more than the {} GiB allowed; lower archive.cvt_samples \
                     or the descriptor's dimension (e.g. descriptor.signature_depth)",
                    memory.dim,
                    self.archive.cvt_samples + self.archive.cells + self.emitter.batch_size,
                    memory.total() as f64 / (1u64 << 30) as f64,
                    MAX_DESCRIPTOR_BYTES >> 30
                ),
            ));
        }
        Ok(())
    }

    /// What a worker needs to evaluate genomes of this run.
    pub fn evaluation_spec(&self) -> EvaluationSpec {
        EvaluationSpec {
            env: self.env.for_spec(),
            policy: self.policy.clone(),
            descriptor: self.descriptor.clone(),
            episodes: self.evaluation.episodes,
            transitions: self.pga.enabled,
        }
    }
}

/// Where configuration text comes from, which decides what a key it leaves out means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigSource {
    /// A configuration for a new run (a file, `--set` overrides).
    New,
    /// The resolved configuration stored with a run, possibly by an earlier build.
    Stored,
}

/// Fills in `env.pole_mass_length` of a `cart_pole` config that leaves it out: `fixed`
/// (Gymnasium after `env.unwrapped.length = l`) for a new run, `follows_length` for a
/// stored config. Runs store their resolved config, which holds the key since it exists,
/// so a stored `cart_pole` config without it was stored by an earlier build, which
/// computed `polemass_length = masspole * pole_half_length`. A value given is kept; other
/// environments are left alone (the key is refused for them).
pub fn resolve_pole_mass_length(env: &mut EnvConfig, source: ConfigSource) {
    if env.name == cart_pole::NAME && env.pole_mass_length.is_none() {
        env.pole_mass_length = Some(match source {
            ConfigSource::New => PoleMassLength::Fixed,
            ConfigSource::Stored => PoleMassLength::FollowsLength,
        });
    }
}

/// serde reports an unknown field at its parent's path; name the field itself.
fn unknown_field_key(path: &str, message: &str) -> Option<String> {
    let rest = message.strip_prefix("unknown field `")?;
    let field = &rest[..rest.find('`')?];
    Some(if path.is_empty() || path == "." {
        field.to_string()
    } else if path.ends_with(field) {
        path.to_string()
    } else {
        format!("{path}.{field}")
    })
}

#[cfg(test)]
mod tests;
