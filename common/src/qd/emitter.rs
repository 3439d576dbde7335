//! Emitters: how offspring genomes are made from the archive.

use crate::ids::CellIndex;
use crate::qd::archive::{Archive, Elite};
use crate::rl::normal::Gaussian;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Parameters of the IsoLine variation (eq. 6.35; Table A.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IsoLineConfig {
    /// Standard deviation of the isotropic noise added to every gene (`sigma_iso`).
    pub iso_sigma: f32,
    /// Standard deviation of the step along the line to the second parent (`sigma_line`).
    pub line_sigma: f32,
}

impl Default for IsoLineConfig {
    fn default() -> Self {
        Self {
            iso_sigma: 0.05,
            line_sigma: 0.1,
        }
    }
}

impl IsoLineConfig {
    /// Both standard deviations must be finite and non-negative.
    pub fn validate(&self) -> Result<(), EmitterError> {
        for (name, value) in [
            ("iso_sigma", self.iso_sigma),
            ("line_sigma", self.line_sigma),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(EmitterError::InvalidSigma { name, value });
            }
        }
        Ok(())
    }
}

/// Errors of the emitters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EmitterError {
    /// There is no parent to vary.
    #[error("cannot emit offspring from an empty archive")]
    EmptyArchive,
    /// Two parents have genomes of different lengths.
    #[error(
        "parents in cells {first} and {second} have genomes of {first_len} and {second_len} values"
    )]
    GenomeLengthMismatch {
        first: CellIndex,
        first_len: usize,
        second: CellIndex,
        second_len: usize,
    },
    /// A standard deviation is negative or not finite.
    #[error("{name} must be finite and non-negative, got {value}")]
    InvalidSigma { name: &'static str, value: f32 },
}

/// The IsoLine emitter of QDax (`isoline_variation`), eq. 6.35.
///
/// Each offspring is `x1 + iso_sigma * z + line_sigma * l * (x2 - x1)` where `x1` and `x2`
/// are elites drawn uniformly with replacement from the filled cells, `z` is a standard
/// normal vector (one value per gene) and `l` one standard normal scalar per offspring.
#[derive(Debug, Clone, PartialEq)]
pub struct IsoLineEmitter {
    config: IsoLineConfig,
}

impl IsoLineEmitter {
    /// An emitter with `config` (validated by [`IsoLineEmitter::ask`]).
    pub fn new(config: IsoLineConfig) -> Self {
        Self { config }
    }

    /// The configuration.
    pub fn config(&self) -> &IsoLineConfig {
        &self.config
    }

    /// `batch` offspring genomes.
    ///
    /// Draw order (fixed; the output is a pure function of the archive and `rng`): for
    /// each offspring in turn, the index of `x1` then of `x2` in the list of filled cells
    /// in index order (`rng.random_range(0..filled as u64)` each), then the normal `l`, then
    /// one normal per gene in gene order. Normals come from the Marsaglia polar method
    /// (two `f64` uniforms per attempt, `libm` logarithm) and are produced in pairs; the
    /// second of a pair is used by the next normal, across offspring. Genes are computed
    /// in `f32` as `(x1 + iso_sigma * z) + (line_sigma * l) * (x2 - x1)`.
    pub fn ask(
        &self,
        archive: &Archive,
        batch: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<Vec<f32>>, EmitterError> {
        self.config.validate()?;
        let parents: Vec<(CellIndex, &Elite)> = archive.iter().collect();
        if parents.is_empty() {
            return Err(EmitterError::EmptyArchive);
        }
        let n = parents.len() as u64;
        let mut normal = Gaussian::default();
        let mut out = Vec::with_capacity(batch);
        for _ in 0..batch {
            let (c1, p1) = parents[rng.random_range(0..n) as usize];
            let (c2, p2) = parents[rng.random_range(0..n) as usize];
            let (x1, x2) = (&p1.genome, &p2.genome);
            if x1.len() != x2.len() {
                return Err(EmitterError::GenomeLengthMismatch {
                    first: c1,
                    first_len: x1.len(),
                    second: c2,
                    second_len: x2.len(),
                });
            }
            let line = self.config.line_sigma * normal.sample(rng) as f32;
            let iso = self.config.iso_sigma;
            let child = x1
                .iter()
                .zip(x2)
                .map(|(&a, &b)| a + iso * normal.sample(rng) as f32 + line * (b - a))
                .collect();
            out.push(child);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qd::cvt::{Centroids, Metric};
    use crate::seed;

    fn archive(genomes: &[Vec<f32>]) -> Archive {
        let k = genomes.len();
        let mut a = Archive::new(
            Centroids::new(1, (0..k).map(|i| i as f32).collect()).unwrap(),
            Metric::L1,
        );
        let batch = genomes
            .iter()
            .enumerate()
            .map(|(i, g)| Elite {
                genome: g.clone(),
                fitness: 0.0,
                descriptor: vec![i as f32],
                projected: Vec::new(),
                reached_goal: None,
                generation: 0,
            })
            .collect();
        a.insert_batch(batch).unwrap();
        a
    }

    fn emitter(iso_sigma: f32, line_sigma: f32) -> IsoLineEmitter {
        IsoLineEmitter::new(IsoLineConfig {
            iso_sigma,
            line_sigma,
        })
    }

    fn parents() -> Archive {
        archive(&[
            vec![0.0, 1.0, 2.0],
            vec![10.0, -10.0, 5.0],
            vec![-3.0, 3.0, 0.5],
        ])
    }

    /// The genomes of [`parents`], and `n` offspring of them from the emitter with these
    /// sigmas and the seed `seed`.
    fn offspring_of_parents(
        iso_sigma: f32,
        line_sigma: f32,
        n: usize,
        seed: u64,
    ) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
        let a = parents();
        let genomes = a.iter().map(|(_, e)| e.genome.clone()).collect();
        let children = emitter(iso_sigma, line_sigma)
            .ask(&a, n, &mut seed::rng(seed))
            .unwrap();
        (genomes, children)
    }

    #[test]
    fn empty_archive_is_an_error() {
        let a = Archive::new(Centroids::new(1, vec![0.0]).unwrap(), Metric::L1);
        let e = IsoLineEmitter::new(IsoLineConfig::default());
        assert_eq!(
            e.ask(&a, 4, &mut seed::rng(1)),
            Err(EmitterError::EmptyArchive)
        );
    }

    #[test]
    fn deterministic_for_a_seed() {
        let a = parents();
        let e = IsoLineEmitter::new(IsoLineConfig::default());
        let x = e.ask(&a, 16, &mut seed::rng(7)).unwrap();
        assert_eq!(x, e.ask(&a, 16, &mut seed::rng(7)).unwrap());
        assert_ne!(x, e.ask(&a, 16, &mut seed::rng(8)).unwrap());
        assert_eq!(x.len(), 16);
        assert!(x.iter().all(|g| g.len() == 3));
    }

    /// Replays the documented draw order.
    fn replay(a: &Archive, config: &IsoLineConfig, batch: usize, seed: u64) -> Vec<Vec<f32>> {
        let parents: Vec<&Elite> = a.iter().map(|(_, e)| e).collect();
        let n = parents.len() as u64;
        let mut rng = seed::rng(seed);
        let mut g = Gaussian::default();
        (0..batch)
            .map(|_| {
                let x1 = &parents[rng.random_range(0..n) as usize].genome;
                let x2 = &parents[rng.random_range(0..n) as usize].genome;
                let l = g.sample(&mut rng) as f32;
                let z: Vec<f32> = (0..x1.len()).map(|_| g.sample(&mut rng) as f32).collect();
                (0..x1.len())
                    .map(|j| {
                        x1[j] + config.iso_sigma * z[j] + (config.line_sigma * l) * (x2[j] - x1[j])
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn follows_the_formula() {
        let a = parents();
        for config in [
            IsoLineConfig::default(),
            IsoLineConfig {
                iso_sigma: 0.0,
                line_sigma: 0.3,
            },
            IsoLineConfig {
                iso_sigma: 0.2,
                line_sigma: 0.0,
            },
        ] {
            let got = IsoLineEmitter::new(config.clone())
                .ask(&a, 32, &mut seed::rng(3))
                .unwrap();
            assert_eq!(got, replay(&a, &config, 32, 3));
        }
    }

    #[test]
    fn line_only_offspring_lie_on_the_parent_line() {
        let (genomes, children) = offspring_of_parents(0.0, 0.5, 64, 11);
        for child in children {
            // child = x1 + s (x2 - x1) for some parents x1, x2 and a scalar s.
            let on_a_line = genomes.iter().any(|x1| {
                genomes.iter().any(|x2| {
                    let d: Vec<f32> = x2.iter().zip(x1.iter()).map(|(b, a)| b - a).collect();
                    if d.iter().all(|v| *v == 0.0) {
                        return child == *x1;
                    }
                    let j = d.iter().position(|v| v.abs() > 1.0).unwrap_or(0);
                    let s = (child[j] - x1[j]) / d[j];
                    (0..child.len()).all(|t| (x1[t] + s * d[t] - child[t]).abs() < 1e-4)
                })
            });
            assert!(on_a_line, "{child:?}");
        }
    }

    #[test]
    fn iso_only_noise_has_the_configured_scale() {
        let a = archive(&[vec![1.0; 500]]);
        let e = emitter(0.05, 0.0);
        let kids = e.ask(&a, 40, &mut seed::rng(5)).unwrap();
        let diffs: Vec<f64> = kids.iter().flatten().map(|&v| f64::from(v) - 1.0).collect();
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let sd = (diffs.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / diffs.len() as f64)
            .sqrt();
        assert!(mean.abs() < 0.002, "{mean}");
        assert!((sd - 0.05).abs() < 0.002, "{sd}");
    }

    #[test]
    fn zero_sigmas_copy_a_parent() {
        let (genomes, children) = offspring_of_parents(0.0, 0.0, 20, 2);
        for child in children {
            assert!(genomes.contains(&child));
        }
    }

    #[test]
    fn rejects_bad_config_and_mismatched_parents() {
        let a = parents();
        let e = emitter(-1.0, 0.1);
        assert_eq!(
            e.ask(&a, 1, &mut seed::rng(0)),
            Err(EmitterError::InvalidSigma {
                name: "iso_sigma",
                value: -1.0
            })
        );
        let mixed = archive(&[vec![0.0], vec![0.0, 1.0]]);
        let e = IsoLineEmitter::new(IsoLineConfig::default());
        let err = (0..20).find_map(|s| e.ask(&mixed, 8, &mut seed::rng(s)).err());
        assert!(
            matches!(err, Some(EmitterError::GenomeLengthMismatch { .. })),
            "{err:?}"
        );
    }

    #[test]
    fn config_serde_defaults_and_rejects_unknown_fields() {
        let c: IsoLineConfig = serde_json::from_str(r#"{"iso_sigma": 0.01}"#).unwrap();
        assert_eq!(
            c,
            IsoLineConfig {
                iso_sigma: 0.01,
                line_sigma: 0.1
            }
        );
        assert!(serde_json::from_str::<IsoLineConfig>(r#"{"isosigma": 0.01}"#).is_err());
    }

    #[test]
    fn normals_are_standard() {
        let mut rng = seed::rng(9);
        let mut g = Gaussian::default();
        let z: Vec<f64> = (0..100_000).map(|_| g.sample(&mut rng)).collect();
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / z.len() as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }
}
