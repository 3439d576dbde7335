//! The values each descriptor kind can take in an environment, and their check.

use super::{InvalidEvaluation, mean_range};
use crate::env::Environment;
use crate::qd::descriptor::{DescriptorConfig, DescriptorKind};

/// Added to (subtracted from) `libm::tanhf` of a bound: `tanhf` is within a few ulp of
/// `tanh` (at most `6e-8` each in `[-1, 1]`) but not proven monotone, so an input inside
/// a bound may map a few ulp outside `tanhf` of the bound, never `1e-6`.
const TANH_SLACK: f32 = 1e-6;

/// Steps below which a fraction `c / n` of steps, rounded to f32, identifies `c`:
/// `|v n − c| <= 2^-24 c < 1/2`.
const EXACT_COUNTS: u32 = 1 << 23;

/// Tolerance of the occupancy mass when the steps are too many to recover the counts:
/// each bin rounds by at most `2^-24` of itself, so the sum by `2^-24` in all.
const MASS_TOLERANCE: f64 = 1.0 / (1u64 << 22) as f64;

/// Resolution of the `random` descriptor: `rand` draws f32 values as `(u32 >> 8) · 2^-24`.
const RANDOM_RESOLUTION: f32 = 1.0 / (1u32 << 24) as f32;

/// The range of one descriptor kind in one environment.
#[derive(Debug, Clone)]
pub(super) enum DescriptorBounds {
    /// Counts of the steps per occupancy centroid, divided by the steps.
    Occupancy {
        /// The kind.
        kind: DescriptorKind,
        /// Number of centroids.
        dim: usize,
    },
    /// A box, per value.
    Box {
        /// The kind.
        kind: DescriptorKind,
        /// Lower bound per value.
        low: Vec<f32>,
        /// Upper bound per value.
        high: Vec<f32>,
        /// Every value is a number of steps divided by the steps (feet contact of a single
        /// episode).
        step_fractions: bool,
        /// Every value is a multiple of [`RANDOM_RESOLUTION`] (`random`).
        random: bool,
    },
    /// Signature levels.
    Signature {
        /// Length of the descriptor.
        dim: usize,
        /// Bounds per level.
        levels: Vec<Level>,
    },
}

/// Bounds of the entries of one signature level.
#[derive(Debug, Clone)]
pub(super) struct Level {
    /// Offset of the level in the descriptor.
    start: usize,
    /// Its entries, `d^j`.
    len: usize,
    /// Distance between consecutive diagonal entries (the words `i i … i`),
    /// `(d^j − 1) / (d − 1)`.
    stride: usize,
    /// Bound of `|entry|` for every entry of the level.
    magnitude: f32,
    /// Per path coordinate `i`, the bounds of the diagonal entry `i i … i`.
    diagonal_low: Vec<f32>,
    diagonal_high: Vec<f32>,
}

/// `[tanhf(low), tanhf(high)]`, widened by [`TANH_SLACK`] and clipped to `[-1, 1]`.
fn squashed(low: f32, high: f32) -> (f32, f32) {
    (
        (libm::tanhf(low) - TANH_SLACK).max(-1.0),
        (libm::tanhf(high) + TANH_SLACK).min(1.0),
    )
}

impl DescriptorBounds {
    /// The range of `config`'s descriptor in `env`, for evaluations of `episodes`
    /// episodes whose actions lie in `actions` (per coordinate `(low, high)`).
    pub(super) fn new(
        config: &DescriptorConfig,
        env: &dyn Environment,
        episodes: u32,
        actions: &[(f32, f32)],
    ) -> Self {
        let od = env.obs_dim();
        let mut obs_low = vec![0.0; od];
        let mut obs_high = vec![0.0; od];
        env.observation_bounds(&mut obs_low, &mut obs_high);
        // Ranges of the tanh-squashed state-action coordinates.
        let squashed_pairs: Vec<(f32, f32)> = obs_low
            .iter()
            .zip(&obs_high)
            .map(|(&l, &h)| (l, h))
            .chain(actions.iter().copied())
            .map(|(l, h)| squashed(l, h))
            .collect();
        let kind = config.kind;
        let boxed = |pairs: Vec<(f32, f32)>, step_fractions: bool, random: bool| {
            let (low, high) = pairs
                .into_iter()
                .map(|(l, h)| mean_range(f64::from(l), f64::from(h), episodes))
                .unzip();
            Self::Box {
                kind,
                low,
                high,
                step_fractions,
                random,
            }
        };
        match kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => Self::Occupancy {
                kind,
                dim: config.occupancy_centroids,
            },
            DescriptorKind::FinalXy => {
                let unbounded = ([f32::NEG_INFINITY; 2], [f32::INFINITY; 2]);
                let (low, high) = env.position_bounds().unwrap_or(unbounded);
                let (r_low, r_high) = env.position_range().unwrap_or(unbounded);
                // The descriptor clips a position of the range to the bounds: where the
                // two overlap, the clipped value lies in both.
                let pairs = (0..2)
                    .map(|k| {
                        let (l, h) = (low[k].max(r_low[k]), high[k].min(r_high[k]));
                        if l <= h { (l, h) } else { (low[k], high[k]) }
                    })
                    .collect();
                boxed(pairs, false, false)
            }
            DescriptorKind::LastStateAction => boxed(squashed_pairs, false, false),
            DescriptorKind::Snapshots => {
                let states = &squashed_pairs[..od];
                let pairs = (0..config.snapshot_count())
                    .flat_map(|_| states.iter().copied())
                    .collect();
                boxed(pairs, false, false)
            }
            DescriptorKind::FeetContact => {
                boxed(vec![(0.0, 1.0); env.feet()], episodes == 1, false)
            }
            DescriptorKind::Random => boxed(
                vec![(0.0, 1.0 - RANDOM_RESOLUTION); config.random_dim],
                false,
                true,
            ),
            DescriptorKind::Signature => Self::signature(
                &squashed_pairs,
                config.signature_depth(),
                env.episode_length(),
                episodes,
            ),
        }
    }

    /// Bounds of the depth-`depth` signature of paths of at most `points` points whose
    /// coordinate `k` stays in `coords[k]`, averaged over `episodes`.
    ///
    /// With `w_k` the width of coordinate `k` and `D_k` the path's total increment
    /// (`|D_k| <= w_k`): the diagonal entry `k k … k` of level `j` is `D_k^j / j!`
    /// (level 1 is the increment itself), and every entry of level `j` is at most
    /// `V^j / j!` in magnitude, `V` the path's variation, at most `(points − 1) max_k w_k`.
    /// Both are widened for the f64 rounding of the signature's updates, generously:
    /// `(points + 1)^j (j + 2) 2^-48 (2 max_k w_k)^j / j!`.
    fn signature(coords: &[(f32, f32)], depth: usize, points: u32, episodes: u32) -> Self {
        let d = coords.len();
        let widths: Vec<f64> = coords
            .iter()
            .map(|&(l, h)| f64::from(h) - f64::from(l))
            .collect();
        let w_max = widths.iter().fold(0.0f64, |m, &w| m.max(w));
        let points = f64::from(points);
        let variation = (points - 1.0) * w_max;
        let mut levels = Vec::with_capacity(depth);
        let (mut start, mut len, mut factorial) = (0usize, 1usize, 1.0f64);
        for j in 1..=depth {
            // The spec's validation bounds d^depth.
            len *= d;
            factorial *= j as f64;
            let power = |x: f64| x.powi(j as i32) / factorial;
            let slack = (points + 1.0).powi(j as i32)
                * (j as f64 + 2.0)
                * 2f64.powi(-48)
                * power(2.0 * w_max);
            let magnitude = power(variation + w_max) * (1.0 + 2f64.powi(-40)) + slack;
            let magnitude = mean_range(-magnitude, magnitude, episodes).1;
            let (diagonal_low, diagonal_high) = widths
                .iter()
                .map(|&w| {
                    let high = power(w) + slack;
                    let low = if j % 2 == 0 { -slack } else { -high };
                    mean_range(low, high, episodes)
                })
                .unzip();
            levels.push(Level {
                start,
                len,
                stride: (len - 1) / (d - 1),
                magnitude,
                diagonal_low,
                diagonal_high,
            });
            start += len;
        }
        Self::Signature { dim: start, levels }
    }

    /// The kind.
    fn kind(&self) -> DescriptorKind {
        match self {
            Self::Occupancy { kind, .. } | Self::Box { kind, .. } => *kind,
            Self::Signature { .. } => DescriptorKind::Signature,
        }
    }

    /// Length of the descriptor.
    fn dim(&self) -> usize {
        match self {
            Self::Occupancy { dim, .. } | Self::Signature { dim, .. } => *dim,
            Self::Box { low, .. } => low.len(),
        }
    }

    /// Checks `descriptor` of an evaluation that took `steps` steps.
    pub(super) fn check(&self, descriptor: &[f32], steps: u32) -> Result<(), InvalidEvaluation> {
        let kind = self.kind().name();
        if descriptor.len() != self.dim() {
            return Err(InvalidEvaluation::DescriptorLength {
                kind,
                expected: self.dim(),
                got: descriptor.len(),
            });
        }
        if let Some(index) = descriptor.iter().position(|v| !v.is_finite()) {
            return Err(InvalidEvaluation::DescriptorNotFinite {
                kind,
                index,
                value: descriptor[index],
            });
        }
        let range = |index: usize, low: f32, high: f32| InvalidEvaluation::DescriptorRange {
            kind,
            index,
            value: descriptor[index],
            low,
            high,
        };
        match self {
            Self::Occupancy { .. } => check_occupancy(kind, descriptor, steps),
            Self::Box {
                low,
                high,
                step_fractions,
                random,
                ..
            } => {
                let outside = |(&v, (&l, &h)): (&f32, (&f32, &f32))| !(l <= v && v <= h);
                if let Some(index) = descriptor
                    .iter()
                    .zip(low.iter().zip(high))
                    .position(outside)
                {
                    return Err(range(index, low[index], high[index]));
                }
                if *step_fractions && steps < EXACT_COUNTS {
                    for (index, &value) in descriptor.iter().enumerate() {
                        if count_of(value, steps).is_none() {
                            return Err(InvalidEvaluation::NotAStepFraction {
                                kind,
                                index,
                                value,
                                steps,
                            });
                        }
                    }
                }
                if *random {
                    let off_grid = |v: &f32| (v / RANDOM_RESOLUTION).fract() != 0.0;
                    if let Some(index) = descriptor.iter().position(off_grid) {
                        return Err(InvalidEvaluation::RandomResolution {
                            index,
                            value: descriptor[index],
                        });
                    }
                }
                Ok(())
            }
            Self::Signature { levels, .. } => {
                for level in levels {
                    let entries = &descriptor[level.start..level.start + level.len];
                    let m = level.magnitude;
                    // The values are finite here.
                    if let Some(i) = entries.iter().position(|v| v.abs() > m) {
                        return Err(range(level.start + i, -m, m));
                    }
                    let diagonal = level.diagonal_low.iter().zip(&level.diagonal_high);
                    for (k, (&l, &h)) in diagonal.enumerate() {
                        let index = level.start + k * level.stride;
                        let v = descriptor[index];
                        if !(l <= v && v <= h) {
                            return Err(range(index, l, h));
                        }
                    }
                }
                Ok(())
            }
        }
    }
}

/// `(c as f64 / n as f64) as f32`: how the descriptors turn a count of `c` of `n` steps
/// into a fraction.
fn fraction(c: u64, n: u32) -> f32 {
    (c as f64 / f64::from(n)) as f32
}

/// The count `c <= n` with `fraction(c, n) == value` bit for bit, if there is one
/// (`n < EXACT_COUNTS`, so the nearest count is the only candidate).
fn count_of(value: f32, n: u32) -> Option<u64> {
    let c = (f64::from(value) * f64::from(n)).round();
    if !(0.0..=f64::from(n)).contains(&c) {
        return None;
    }
    let c = c as u64;
    (fraction(c, n).to_bits() == value.to_bits()).then_some(c)
}

/// An occupancy histogram of an evaluation of `steps` steps: every bin a count of steps
/// divided by `steps`, the counts adding up to `steps` (with more steps than
/// [`EXACT_COUNTS`]: bins in `[0, 1]` summing to 1 within [`MASS_TOLERANCE`]).
fn check_occupancy(kind: &'static str, h: &[f32], steps: u32) -> Result<(), InvalidEvaluation> {
    if let Some(index) = h.iter().position(|v| !(0.0..=1.0).contains(v)) {
        return Err(InvalidEvaluation::DescriptorRange {
            kind,
            index,
            value: h[index],
            low: 0.0,
            high: 1.0,
        });
    }
    let sum: f64 = h.iter().map(|&v| f64::from(v)).sum();
    let mass = InvalidEvaluation::OccupancyMass { sum, steps };
    if steps >= EXACT_COUNTS {
        return if (sum - 1.0).abs() <= MASS_TOLERANCE {
            Ok(())
        } else {
            Err(mass)
        };
    }
    let mut total = 0u64;
    for (index, &value) in h.iter().enumerate() {
        // Empty bins, the common case, count nothing (and -0 is no fraction).
        if value.to_bits() == 0 {
            continue;
        }
        match count_of(value, steps) {
            Some(c) => total += c,
            None => {
                return Err(InvalidEvaluation::NotAStepFraction {
                    kind,
                    index,
                    value,
                    steps,
                });
            }
        }
    }
    if total == u64::from(steps) {
        Ok(())
    } else {
        Err(mass)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_recovered_from_their_fractions() {
        for n in [1u32, 3, 200, 400, 12_345, EXACT_COUNTS - 1] {
            for c in [0u64, 1, u64::from(n) / 3, u64::from(n)] {
                assert_eq!(count_of(fraction(c, n), n), Some(c), "{c} of {n}");
            }
            assert_eq!(count_of(fraction(1, n).next_up(), n), None, "{n}");
            assert_eq!(count_of(1.5, n), None);
            assert_eq!(count_of(-0.0, n), None);
        }
    }

    #[test]
    fn occupancy_of_many_steps_checks_its_mass() {
        // Beyond EXACT_COUNTS steps only the mass is checked: honest bins pass.
        let steps = EXACT_COUNTS + 7;
        let counts = [u64::from(steps) / 3, u64::from(steps) / 3 + 5, 0];
        let rest = u64::from(steps) - counts.iter().sum::<u64>();
        let bins: Vec<f32> = counts
            .iter()
            .chain(&[rest])
            .map(|&c| fraction(c, steps))
            .collect();
        check_occupancy("occupancy_l1", &bins, steps).unwrap();
        let mut light = bins.clone();
        light[3] = 0.0;
        assert!(matches!(
            check_occupancy("occupancy_l1", &light, steps),
            Err(InvalidEvaluation::OccupancyMass { .. })
        ));
        assert!(matches!(
            check_occupancy("occupancy_l1", &[0.0; 4], steps),
            Err(InvalidEvaluation::OccupancyMass { sum: 0.0, .. })
        ));
    }
}
