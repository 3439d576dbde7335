//! What a configuration implies: the sizes a run of it has, and the configuration with
//! every key resolved, as `elites config` and `elites status --config` show them.

use super::{ConfigError, RunConfig};
use serde::Serialize;

/// The sizes a run of a configuration has.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct DerivedSizes {
    /// Observation dimension of the environment (the policy's input).
    pub observation_dim: usize,
    /// Action dimension (the policy's output).
    pub action_dim: usize,
    /// Policy parameters (the genome's length).
    pub genome_length: usize,
    /// Descriptor dimension.
    pub descriptor_dim: usize,
    /// Bytes of the archive's CVT samples while the tessellation is computed.
    pub descriptor_cvt_sample_bytes: u64,
    /// Bytes of the archive's centroids.
    pub descriptor_centroid_bytes: u64,
    /// Bytes of one offspring batch's descriptors.
    pub descriptor_batch_bytes: u64,
}

/// A configuration with every key and its derived sizes.
#[derive(Debug, Clone, Serialize)]
pub struct Resolved<'a> {
    /// The configuration, defaults filled in.
    #[serde(flatten)]
    pub config: &'a RunConfig,
    /// The sizes it implies.
    pub derived: DerivedSizes,
}

impl RunConfig {
    /// The sizes a run of this (validated) configuration has.
    pub fn derived_sizes(&self) -> Result<DerivedSizes, ConfigError> {
        let layout = self
            .evaluation_spec()
            .layout()
            .map_err(|e| ConfigError::invalid("evaluation", e))?;
        let memory = self.descriptor_memory()?;
        let bytes = |b: u128| u64::try_from(b).unwrap_or(u64::MAX);
        Ok(DerivedSizes {
            observation_dim: layout.input(),
            action_dim: layout.output(),
            genome_length: layout.num_params(),
            descriptor_dim: memory.dim,
            descriptor_cvt_sample_bytes: bytes(memory.cvt_samples),
            descriptor_centroid_bytes: bytes(memory.cells),
            descriptor_batch_bytes: bytes(memory.batch),
        })
    }

    /// This configuration with its derived sizes (a `derived` table after the others).
    pub fn resolved(&self) -> Result<Resolved<'_>, ConfigError> {
        Ok(Resolved {
            config: self,
            derived: self.derived_sizes()?,
        })
    }
}

impl Resolved<'_> {
    /// As TOML: every table of the configuration, then `[derived]`.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::invalid("derived", e))
    }

    /// As one JSON object mirroring the TOML.
    pub fn to_json(&self) -> Result<String, ConfigError> {
        serde_json::to_string_pretty(self).map_err(|e| ConfigError::invalid("derived", e))
    }
}
