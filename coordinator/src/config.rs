//! Run configuration: a TOML file, validated on load, with dotted-path overrides.
//!
//! Every key is known: an unknown key, a value of the wrong type or a value out of
//! range is an error that names the key by its dotted path (`emitter.iso_sigma`).

use elites_common::descriptor::{DescriptorConfig, DescriptorKind};
use elites_common::emitter::IsoLineConfig;
use elites_common::env::{self, EnvConfig};
use elites_common::evaluation::EvaluationSpec;
use elites_common::lease::LeaseConfig;
use elites_common::policy::{Init, PolicyConfig};
use elites_common::td3::{Td3Config, Td3Error};
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    /// A `--set` argument is not of the form KEY=VALUE.
    #[error(
        "`--set {0}` is not of the form KEY=VALUE (for example `--set emitter.iso_sigma=0.01`)"
    )]
    BadOverride(String),
}

impl ConfigError {
    fn key(key: &str, message: impl Into<String>) -> Self {
        Self::Key {
            key: key.to_string(),
            message: message.into(),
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
}

fn default_generations() -> u64 {
    2000
}

/// The archive's CVT (thesis Table A.2: 1000 cells from 50,000 samples).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArchiveConfig {
    /// Number of cells (centroids) M.
    pub cells: usize,
    /// Samples drawn in the descriptor space for k-means.
    pub cvt_samples: usize,
}

impl Default for ArchiveConfig {
    fn default() -> Self {
        Self {
            cells: 1000,
            cvt_samples: 50_000,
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

/// Policy-gradient assistance: replay buffer, TD3 twin critics and greedy actor at the
/// coordinator, policy-gradient offspring (thesis Algorithm 6, Table A.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PgaConfig {
    /// Turns PGA-MAP-Elites on; off, the run is CVT-MAP-Elites with Iso+LineDD only.
    pub enabled: bool,
    /// Share of each generation's offspring made by the policy-gradient emitter (the
    /// greedy actor included): `round(pg_ratio * batch_size)`, the rest Iso+LineDD.
    pub pg_ratio: f64,
    /// Replay buffer capacity in transitions (`N_buff`).
    pub replay_capacity: usize,
    /// Hidden widths of both critics (empty: the policy's, as in the thesis).
    pub critic_hidden: Vec<usize>,
    /// Critic steps per generation (`N_critic`).
    pub critic_steps: u32,
    /// Policy-gradient steps per offspring (`N_policy`).
    pub pg_steps: u32,
    /// Transitions per minibatch (`N_batch`).
    pub batch_size: u32,
    /// Discount factor.
    pub discount: f32,
    /// Critic learning rate.
    pub critic_lr: f32,
    /// Greedy actor learning rate.
    pub greedy_lr: f32,
    /// Learning rate of the offspring's policy-gradient steps.
    pub policy_lr: f32,
    /// Target policy noise standard deviation.
    pub policy_noise: f32,
    /// Target policy noise clip.
    pub noise_clip: f32,
    /// Soft target update rate.
    pub tau: f32,
    /// Critic steps per greedy actor step.
    pub policy_delay: u32,
    /// Initialisation of both critics.
    pub critic_init: Init,
    /// Standard deviation of a normal critic initialisation.
    pub critic_init_std: f32,
    /// Learner threads for the policy-gradient offspring (0: one per core). Results do
    /// not depend on it.
    pub threads: usize,
}

impl Default for PgaConfig {
    fn default() -> Self {
        let t = Td3Config::default();
        Self {
            enabled: false,
            pg_ratio: 0.5,
            replay_capacity: 1_000_000,
            critic_hidden: t.critic_hidden,
            critic_steps: t.critic_steps,
            pg_steps: t.pg_steps,
            batch_size: t.batch_size,
            discount: t.discount,
            critic_lr: t.critic_lr,
            greedy_lr: t.greedy_lr,
            policy_lr: t.policy_lr,
            policy_noise: t.policy_noise,
            noise_clip: t.noise_clip,
            tau: t.tau,
            policy_delay: t.policy_delay,
            critic_init: t.critic_init,
            critic_init_std: t.critic_init_std,
            threads: 0,
        }
    }
}

impl PgaConfig {
    /// The learner's hyperparameters.
    pub fn td3(&self) -> Td3Config {
        Td3Config {
            critic_hidden: self.critic_hidden.clone(),
            critic_steps: self.critic_steps,
            pg_steps: self.pg_steps,
            batch_size: self.batch_size,
            discount: self.discount,
            critic_lr: self.critic_lr,
            greedy_lr: self.greedy_lr,
            policy_lr: self.policy_lr,
            policy_noise: self.policy_noise,
            noise_clip: self.noise_clip,
            tau: self.tau,
            policy_delay: self.policy_delay,
            critic_init: self.critic_init,
            critic_init_std: self.critic_init_std,
        }
    }

    /// Offspring of a generation of `batch_size` made by the policy-gradient emitter,
    /// the greedy actor included.
    pub fn pg_offspring(&self, batch_size: usize) -> usize {
        if !self.enabled {
            return 0;
        }
        ((self.pg_ratio * batch_size as f64).round() as usize).min(batch_size)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if !(self.pg_ratio.is_finite() && (0.0..=1.0).contains(&self.pg_ratio)) {
            return Err(ConfigError::key("pga.pg_ratio", "must be in [0, 1]"));
        }
        if self.replay_capacity == 0 {
            return Err(ConfigError::key(
                "pga.replay_capacity",
                "must be at least 1",
            ));
        }
        self.td3().validate().map_err(|e| match e {
            Td3Error::Invalid { name, .. } => {
                ConfigError::key(&format!("pga.{name}"), e.to_string())
            }
            other => ConfigError::key("pga", other.to_string()),
        })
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
    pub fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| ConfigError::Syntax {
                    origin: origin.to_string(),
                    message: e.message().to_string(),
                })?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let config: RunConfig = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| {
                let path = e.path().to_string();
                let inner = e.into_inner();
                let message = inner.message().to_string();
                let key = unknown_field_key(&path, &message).unwrap_or(path);
                ConfigError::Key { key, message }
            })?;
        config.validate()?;
        Ok(config)
    }

    /// The resolved configuration as TOML, as stored with the run.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::key("seed", e.to_string()))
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
                env::EnvError::Parameter { key, problem } => {
                    ConfigError::key(key, problem.to_string())
                }
                other => ConfigError::key("env", other.to_string()),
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
        if self.archive.cvt_samples < self.archive.cells {
            return Err(ConfigError::key(
                "archive.cvt_samples",
                format!(
                    "must be at least archive.cells ({}), got {}",
                    self.archive.cells, self.archive.cvt_samples
                ),
            ));
        }
        if self.descriptor.needs_occupancy_centroids() {
            positive(
                "descriptor.occupancy_centroids",
                self.descriptor.occupancy_centroids as u64,
            )?;
            if self.descriptor.occupancy_cvt_samples < self.descriptor.occupancy_centroids {
                return Err(ConfigError::key(
                    "descriptor.occupancy_cvt_samples",
                    format!(
                        "must be at least descriptor.occupancy_centroids ({}), got {}",
                        self.descriptor.occupancy_centroids, self.descriptor.occupancy_cvt_samples
                    ),
                ));
            }
        }
        if self.descriptor.kind == DescriptorKind::Random {
            positive("descriptor.random_dim", self.descriptor.random_dim as u64)?;
        }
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
            .map_err(|e| ConfigError::key("evaluation", e.to_string()))?;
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

    /// The memory this run's descriptors take ([`DescriptorMemory`]).
    pub fn descriptor_memory(&self) -> Result<DescriptorMemory, ConfigError> {
        let dim = self
            .evaluation_spec()
            .descriptor_dim()
            .map_err(|e| ConfigError::key("evaluation", e.to_string()))?;
        let of = |rows: usize| rows as u128 * dim as u128 * 4;
        Ok(DescriptorMemory {
            dim,
            cvt_samples: of(self.archive.cvt_samples),
            cells: of(self.archive.cells),
            batch: of(self.emitter.batch_size),
        })
    }

    /// What a worker needs to evaluate genomes of this run.
    pub fn evaluation_spec(&self) -> EvaluationSpec {
        EvaluationSpec {
            env: self.env.clone(),
            policy: self.policy.clone(),
            descriptor: self.descriptor.clone(),
            episodes: self.evaluation.episodes,
            transitions: self.pga.enabled,
        }
    }
}

/// What a run's descriptors take in memory, as `f32`: the archive's CVT samples
/// (while the tessellation is computed), its centroids, and one batch of offspring
/// descriptors; the elites' own descriptors take as much again as the centroids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DescriptorMemory {
    /// Dimension of one descriptor.
    pub dim: usize,
    /// Bytes of the CVT samples.
    pub cvt_samples: u128,
    /// Bytes of the centroids (one per cell).
    pub cells: u128,
    /// Bytes of one offspring batch.
    pub batch: u128,
}

impl DescriptorMemory {
    /// Bytes of one descriptor.
    pub fn per_descriptor(&self) -> u128 {
        self.dim as u128 * 4
    }

    /// The CVT samples, centroids and one batch together (what the 4 GiB limit,
    /// [`MAX_DESCRIPTOR_BYTES`], applies to).
    pub fn total(&self) -> u128 {
        self.cvt_samples + self.cells + self.batch
    }
}

impl std::fmt::Display for DescriptorMemory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} dimensions, {} per descriptor; centroids {}, elites' descriptors {}, CVT \
             samples {} (while tessellating), offspring batch {}",
            self.dim,
            bytes(self.per_descriptor()),
            bytes(self.cells),
            bytes(self.cells),
            bytes(self.cvt_samples),
            bytes(self.batch)
        )
    }
}

/// `n` bytes in B, KiB, MiB or GiB.
fn bytes(n: u128) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut x = n as f64;
    let mut unit = 0;
    while x >= 1024.0 && unit + 1 < UNITS.len() {
        x /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} B")
    } else {
        format!("{x:.1} {}", UNITS[unit])
    }
}

/// Largest memory a run's descriptors (CVT samples, centroids, one offspring batch) may
/// take: 4 GiB.
pub const MAX_DESCRIPTOR_BYTES: u128 = 4 << 30;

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

/// Applies `KEY=VALUE`: the value is read as a TOML value (number, boolean, array,
/// quoted string), or taken as a bare string when it is not one.
fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| ConfigError::BadOverride(arg.to_string()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(ConfigError::BadOverride(arg.to_string()));
    }
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) if looks_like_integer(raw.trim()) => {
            return Err(ConfigError::key(
                key,
                format!(
                    "{} is out of range: configuration integers are at most {} (2^63 - 1) \
                     and at least {}",
                    raw.trim(),
                    i64::MAX,
                    i64::MIN
                ),
            ));
        }
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let (last, parents) = parts
        .split_last()
        .ok_or_else(|| ConfigError::BadOverride(arg.to_string()))?;
    let mut cursor = table;
    let mut walked = String::new();
    for part in parents {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = cursor
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cursor = entry.as_table_mut().ok_or_else(|| {
            ConfigError::key(&walked, "is not a table, cannot set a key inside it")
        })?;
    }
    cursor.insert(last.to_string(), value);
    Ok(())
}

/// Whether `s` is written as a decimal integer (optional sign, digits, `_` separators), so
/// that a failed parse means it is out of range rather than a bare string.
fn looks_like_integer(s: &str) -> bool {
    let digits = s.strip_prefix(['+', '-']).unwrap_or(s);
    digits.starts_with(|c: char| c.is_ascii_digit())
        && digits.chars().all(|c| c.is_ascii_digit() || c == '_')
}

#[cfg(test)]
mod tests {
    #[test]
    fn oversized_descriptors_and_bad_sinkhorn_parameters_are_refused_by_key() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ant_trap.toml");
        let set = |kv: &[&str]| kv.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        let err = super::RunConfig::load(&path, &set(&["descriptor.kind=signature"]))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("archive.cvt_samples") && err.contains("dimension 52059"),
            "{err}"
        );
        // Fewer samples at depth 2 fit.
        super::RunConfig::load(
            &path,
            &set(&["descriptor.kind=signature", "descriptor.signature_depth=2"]),
        )
        .unwrap();
        let err = super::RunConfig::load(
            &path,
            &set(&[
                "descriptor.kind=occupancy_sinkhorn",
                "descriptor.sinkhorn_reg=-1",
            ]),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("occupancy_sinkhorn"), "{err}");
    }

    #[test]
    fn every_shipped_config_loads_and_validates() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                if let Err(e) = super::RunConfig::load(&path, &[]) {
                    panic!("{}: {e}", path.display());
                }
                names.push(path.file_stem().unwrap().to_string_lossy().into_owned());
            }
        }
        names.sort();
        for expected in [
            "ant_maze",
            "ant_trap",
            "cart_pole",
            "square_maze",
            "walker2d",
        ] {
            assert!(
                names.iter().any(|n| n == expected),
                "configs/{expected}.toml"
            );
        }
    }

    use super::*;

    const SMALL: &str = r#"
seed = 3
generations = 5
[env]
name = "point_maze"
[archive]
cells = 10
cvt_samples = 100
"#;

    #[test]
    fn defaults_follow_the_thesis() {
        let c = RunConfig::parse("", "empty", &[]).unwrap();
        assert_eq!(c.archive.cells, 1000);
        assert_eq!(c.archive.cvt_samples, 50_000);
        assert_eq!(c.descriptor.occupancy_centroids, 500);
        assert_eq!(c.emitter.batch_size, 128);
        assert_eq!(c.emitter.iso_sigma, 0.05);
        assert_eq!(c.emitter.line_sigma, 0.1);
        assert_eq!(c.policy.hidden, vec![16, 16]);
    }

    #[test]
    fn unknown_key_is_named() {
        let err = RunConfig::parse("[emitter]\nisosigma = 0.1\n", "t", &[]).unwrap_err();
        assert!(err.to_string().contains("emitter.isosigma"), "{err}");
        let err = RunConfig::parse("colour = 1\n", "t", &[]).unwrap_err();
        assert!(err.to_string().contains("`colour`"), "{err}");
    }

    #[test]
    fn wrong_type_is_named() {
        let err = RunConfig::parse("[archive]\ncells = \"many\"\n", "t", &[]).unwrap_err();
        assert!(err.to_string().contains("archive.cells"), "{err}");
    }

    #[test]
    fn bad_value_is_named() {
        let err = RunConfig::parse("[emitter]\nbatch_size = 0\n", "t", &[]).unwrap_err();
        assert!(err.to_string().contains("emitter.batch_size"), "{err}");
        let err = RunConfig::parse("[env]\nname = \"moon\"\n", "t", &[]).unwrap_err();
        assert!(
            err.to_string().contains("env.name") && err.to_string().contains("moon"),
            "{err}"
        );
        let err = RunConfig::parse("[emitter]\niso_sigma = -1.0\n", "t", &[]).unwrap_err();
        assert!(err.to_string().contains("emitter.iso_sigma"), "{err}");
    }

    #[test]
    fn env_parameters_are_checked_against_the_environment() {
        let c = RunConfig::parse(
            "[env]\nname = \"cart_pole\"\ngravity = 17.5\npole_half_length = 1.25\n",
            "t",
            &[],
        )
        .unwrap();
        assert_eq!(c.env.gravity, Some(17.5));
        assert_eq!(c.env.pole_half_length, Some(1.25));
        let c = RunConfig::parse("[env]\nname = \"cart_pole\"\ngravity = 10\n", "t", &[]).unwrap();
        assert_eq!(c.env.gravity, Some(10.0));
        for (text, key, what) in [
            (
                "[env]\ngravity = 9.8\n",
                "env.gravity",
                "not a parameter of point_maze",
            ),
            (
                "[env]\nname = \"cart_pole\"\ngravity = -9.8\n",
                "env.gravity",
                "greater than 0",
            ),
            (
                "[env]\nname = \"cart_pole\"\npole_half_length = 0.0\n",
                "env.pole_half_length",
                "greater than 0",
            ),
            (
                "[env]\nname = \"cart_pole\"\npole_half_length = nan\n",
                "env.pole_half_length",
                "greater than 0",
            ),
        ] {
            let err = RunConfig::parse(text, "t", &[]).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains(&format!("`{key}`")) && msg.contains(what),
                "{msg}"
            );
        }
    }

    #[test]
    fn bad_pga_values_are_named() {
        for (text, key) in [
            ("[pga]\ntau = 1.5\n", "pga.tau"),
            ("[pga]\nbatch_size = 0\n", "pga.batch_size"),
            ("[pga]\npg_ratio = 2.0\n", "pga.pg_ratio"),
            ("[pga]\nreplay_capacity = 0\n", "pga.replay_capacity"),
            ("[pga]\ncritic_hidden = [16, 0]\n", "pga.critic_hidden"),
            ("[pga]\ncritic_lr = -1e-3\n", "pga.critic_lr"),
            ("[pga]\nenable = true\n", "pga.enable"),
        ] {
            let err = RunConfig::parse(text, "t", &[]).unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
        let c = RunConfig::parse("[pga]\nenabled = true\n", "t", &[]).unwrap();
        assert!(c.evaluation_spec().transitions);
        assert_eq!(c.pga.pg_offspring(128), 64);
        let off = RunConfig::parse("", "t", &[]).unwrap();
        assert!(!off.evaluation_spec().transitions);
        assert_eq!(off.pga.pg_offspring(128), 0);
    }

    #[test]
    fn syntax_error_is_reported() {
        let err = RunConfig::parse("[emitter\n", "bad.toml", &[]).unwrap_err();
        assert!(matches!(err, ConfigError::Syntax { .. }), "{err}");
        assert!(err.to_string().contains("bad.toml"));
    }

    #[test]
    fn overrides_apply_and_validate() {
        let c = RunConfig::parse(
            SMALL,
            "t",
            &[
                "emitter.iso_sigma=0.01".into(),
                "descriptor.kind=final_xy".into(),
                "seed=9".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.emitter.iso_sigma, 0.01);
        assert_eq!(c.descriptor.kind, DescriptorKind::FinalXy);
        assert_eq!(c.seed, 9);
        // `feet_contact` is a known kind, refused for an environment without feet.
        let err =
            RunConfig::parse(SMALL, "t", &["descriptor.kind=feet_contact".into()]).unwrap_err();
        assert!(
            err.to_string().contains(
                "descriptor feet_contact needs an environment that reports foot contacts"
            ),
            "{err}"
        );
        let c = RunConfig::parse(SMALL, "t", &["policy.hidden=[8, 4]".into()]).unwrap();
        assert_eq!(c.policy.hidden, vec![8, 4]);
        let err = RunConfig::parse(SMALL, "t", &["emitter.nope=1".into()]).unwrap_err();
        assert!(err.to_string().contains("emitter.nope"), "{err}");
        let err = RunConfig::parse(SMALL, "t", &["archive.cells=0".into()]).unwrap_err();
        assert!(err.to_string().contains("archive.cells"), "{err}");
        let err = RunConfig::parse(SMALL, "t", &["seed".into()]).unwrap_err();
        assert!(matches!(err, ConfigError::BadOverride(_)));
        let err = RunConfig::parse(SMALL, "t", &["seed.x=1".into()]).unwrap_err();
        assert!(err.to_string().contains("seed"), "{err}");
    }

    #[test]
    fn overrides_beyond_i64_name_the_key_and_the_range() {
        for (arg, key) in [
            ("seed=18446744073709551615", "seed"),
            ("generations=9223372036854775808", "generations"),
            (
                "emitter.batch_size=-99999999999999999999",
                "emitter.batch_size",
            ),
            ("seed=1_000_000_000_000_000_000_000", "seed"),
        ] {
            let err = RunConfig::parse(SMALL, "t", &[arg.into()])
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(&format!("`{key}`")) && err.contains("out of range"),
                "{arg}: {err}"
            );
            assert!(!err.contains("invalid type"), "{arg}: {err}");
        }
        // The largest seed still fits; words stay strings.
        let c = RunConfig::parse(SMALL, "t", &["seed=9223372036854775807".into()]).unwrap();
        assert_eq!(c.seed, i64::MAX as u64);
        let c = RunConfig::parse(SMALL, "t", &["descriptor.kind=final_xy".into()]).unwrap();
        assert_eq!(c.descriptor.kind, DescriptorKind::FinalXy);
    }

    #[test]
    fn round_trips_through_toml() {
        let c = RunConfig::parse(SMALL, "t", &[]).unwrap();
        let again = RunConfig::parse(&c.to_toml().unwrap(), "t", &[]).unwrap();
        assert_eq!(c, again);
    }
}
