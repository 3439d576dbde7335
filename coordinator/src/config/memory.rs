//! What a run's descriptors take in memory, and the limit a run must stay under.

use super::{ConfigError, RunConfig};

impl RunConfig {
    /// The memory this run's descriptors take ([`DescriptorMemory`]).
    pub fn descriptor_memory(&self) -> Result<DescriptorMemory, ConfigError> {
        let dim = self
            .evaluation_spec()
            .descriptor_dim()
            .map_err(|e| ConfigError::invalid("evaluation", e))?;
        let of = |rows: usize| rows as u128 * dim as u128 * 4;
        Ok(DescriptorMemory {
            dim,
            cvt_samples: of(self.archive.cvt_samples),
            cells: of(self.archive.cells),
            batch: of(self.emitter.batch_size),
        })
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
