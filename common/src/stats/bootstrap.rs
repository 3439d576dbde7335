//! Percentile bootstrap confidence bands of a mean over seeds.

use rand::Rng;

use super::{StatsError, percentile_sorted};
use crate::seed;

/// Parameters of [`bootstrap_band`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BootstrapParams {
    /// Number of resamples of the seeds.
    pub resamples: usize,
    /// Confidence level in percent: the band runs from the `(100 - c) / 2` to the
    /// `100 - (100 - c) / 2` percentile (2.5 and 97.5 for 95).
    pub confidence_percent: f64,
    /// Seed of the resampling stream ([`seed::rng`]); derive it with [`seed::derive`].
    pub seed: u64,
}

impl Default for BootstrapParams {
    fn default() -> Self {
        Self {
            resamples: 1000,
            confidence_percent: 95.0,
            seed: 0,
        }
    }
}

/// Mean and bootstrap interval of each column.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Mean over the seeds, per column.
    pub mean: Vec<f64>,
    /// Lower percentile of the resampled means, per column.
    pub lower: Vec<f64>,
    /// Upper percentile of the resampled means, per column.
    pub upper: Vec<f64>,
}

/// Mean and bootstrap interval of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Mean of the sample.
    pub mean: f64,
    /// Lower percentile of the resampled means.
    pub lower: f64,
    /// Upper percentile of the resampled means.
    pub upper: f64,
}

/// Percentile bootstrap band of the column means of `values`, a `seeds x columns`
/// row-major matrix (one row per seed, e.g. one column per generation).
///
/// Each resample draws `seeds` rows uniformly with replacement (`u32` indices from
/// `seed::rng(params.seed)`, resample after resample, row after row) and the same rows
/// serve every column, so a band is the image of whole resampled runs. Per column the
/// resampled means are sorted and cut at the two percentiles with numpy's default
/// linear rule ([`percentile_sorted`]). The result is a pure function of the inputs;
/// memory is `resamples x seeds` indices and one buffer of `resamples` means.
///
/// # Errors
/// [`StatsError::MatrixShape`] unless `values` is `seeds x c` with `seeds, c >= 1`,
/// [`StatsError::NotANumber`] or [`StatsError::Infinite`] (`sample` = row, `position`
/// = column), [`StatsError::NoResamples`], [`StatsError::InvalidConfidence`] unless
/// the level is in (0, 100), [`StatsError::TooManyRows`] beyond `u32::MAX` seeds.
pub fn bootstrap_band(
    values: &[f64],
    seeds: usize,
    params: &BootstrapParams,
) -> Result<Band, StatsError> {
    if seeds == 0 || values.is_empty() || !values.len().is_multiple_of(seeds) {
        return Err(StatsError::MatrixShape {
            rows: seeds,
            len: values.len(),
        });
    }
    let columns = values.len() / seeds;
    if let Some(at) = values.iter().position(|v| !v.is_finite()) {
        let (sample, position) = (at / columns, at % columns);
        return Err(if values[at].is_nan() {
            StatsError::NotANumber { sample, position }
        } else {
            StatsError::Infinite { sample, position }
        });
    }
    if params.resamples == 0 {
        return Err(StatsError::NoResamples);
    }
    let percent = params.confidence_percent;
    if !(percent > 0.0 && percent < 100.0) {
        return Err(StatsError::InvalidConfidence { percent });
    }
    let rows = u32::try_from(seeds).map_err(|_| StatsError::TooManyRows { rows: seeds })?;
    let (q_lower, q_upper) = {
        let tail = (100.0 - percent) / 2.0;
        (tail, 100.0 - tail)
    };

    let mut rng = seed::rng(params.seed);
    let picks: Vec<u32> = (0..params.resamples * seeds)
        .map(|_| rng.random_range(0..rows))
        .collect();
    let n = seeds as f64;
    let mut resampled = vec![0.0; params.resamples];
    let mut band = Band {
        mean: Vec::with_capacity(columns),
        lower: Vec::with_capacity(columns),
        upper: Vec::with_capacity(columns),
    };
    for c in 0..columns {
        let at = |row: usize| values[row * columns + c];
        band.mean.push((0..seeds).map(at).sum::<f64>() / n);
        for (mean, rows) in resampled.iter_mut().zip(picks.chunks_exact(seeds)) {
            *mean = rows.iter().map(|&r| at(r as usize)).sum::<f64>() / n;
        }
        resampled.sort_unstable_by(f64::total_cmp);
        band.lower.push(percentile_sorted(&resampled, q_lower));
        band.upper.push(percentile_sorted(&resampled, q_upper));
    }
    Ok(band)
}

/// [`bootstrap_band`] of one sample (one value per seed).
///
/// # Errors
/// As [`bootstrap_band`]; an empty sample is [`StatsError::MatrixShape`].
pub fn bootstrap_interval(
    sample: &[f64],
    params: &BootstrapParams,
) -> Result<Interval, StatsError> {
    let band = bootstrap_band(sample, sample.len(), params)?;
    Ok(Interval {
        mean: band.mean[0],
        lower: band.lower[0],
        upper: band.upper[0],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::Rng;

    fn params(seed: u64) -> BootstrapParams {
        BootstrapParams {
            seed,
            ..BootstrapParams::default()
        }
    }

    /// A deterministic spread-out sample: `scale * ((7 i) mod 11 - 5)` plus `offset`.
    fn sample(len: usize, scale: f64, offset: f64) -> Vec<f64> {
        (0..len)
            .map(|i| offset + scale * (((7 * i) % 11) as f64 - 5.0))
            .collect()
    }

    #[test]
    fn constant_sample_has_zero_width() {
        let band = bootstrap_band(&[0.3; 10 * 4], 10, &params(1)).unwrap();
        for c in 0..4 {
            assert_eq!(band.lower[c], band.upper[c]);
            assert_eq!(band.lower[c], band.mean[c]);
        }
    }

    #[test]
    fn band_contains_the_mean() {
        let values: Vec<f64> = (0..3)
            .flat_map(|c| sample(10, 1.0 + c as f64, 2.0))
            .collect();
        // Rows are seeds: transpose the three columns of ten seeds into 10 x 3.
        let matrix: Vec<f64> = (0..10)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| values[c * 10 + r])
            .collect();
        let band = bootstrap_band(&matrix, 10, &params(2)).unwrap();
        for c in 0..3 {
            assert!(band.lower[c] < band.mean[c] && band.mean[c] < band.upper[c]);
            let direct = (0..10).map(|r| matrix[r * 3 + c]).sum::<f64>() / 10.0;
            assert_eq!(band.mean[c], direct);
        }
    }

    #[test]
    fn deterministic_for_a_seed() {
        let x = sample(12, 1.0, 0.0);
        let a = bootstrap_interval(&x, &params(7)).unwrap();
        assert_eq!(a, bootstrap_interval(&x, &params(7)).unwrap());
        assert_ne!(a, bootstrap_interval(&x, &params(8)).unwrap());
    }

    #[test]
    fn wider_for_noisier_data() {
        let quiet = bootstrap_interval(&sample(10, 1.0, 5.0), &params(3)).unwrap();
        let noisy = bootstrap_interval(&sample(10, 4.0, 5.0), &params(3)).unwrap();
        assert!(noisy.upper - noisy.lower > 3.0 * (quiet.upper - quiet.lower));
    }

    #[test]
    fn columns_share_resamples() {
        // Column 1 is column 0 scaled by 2 (exact in binary): the band scales too.
        let x = sample(9, 1.0, 0.0);
        let matrix: Vec<f64> = x.iter().flat_map(|&v| [v, 2.0 * v]).collect();
        let band = bootstrap_band(&matrix, 9, &params(4)).unwrap();
        assert_eq!(band.lower[1], 2.0 * band.lower[0]);
        assert_eq!(band.upper[1], 2.0 * band.upper[0]);
    }

    #[test]
    fn percentiles_of_few_resamples_by_hand() {
        // One seed's worth of draws is replayed here: with 2 seeds and 5 resamples,
        // each resample mean is one of 0, 0.5, 1 and the band is numpy's
        // percentile of those 5 sorted means at 2.5 and 97.5 (h = 0.1 and 3.9).
        let p = BootstrapParams {
            resamples: 5,
            ..params(5)
        };
        let band = bootstrap_band(&[0.0, 1.0], 2, &p).unwrap();
        let mut rng = seed::rng(5);
        let mut means: Vec<f64> = (0..5)
            .map(|_| {
                let a: u32 = rng.random_range(0..2);
                let b: u32 = rng.random_range(0..2);
                f64::from(a + b) / 2.0
            })
            .collect();
        means.sort_unstable_by(f64::total_cmp);
        let lerp = |i: usize, t: f64| means[i] + t * (means[i + 1] - means[i]);
        assert_eq!(band.mean, vec![0.5]);
        assert!((band.lower[0] - lerp(0, 0.1)).abs() < 1e-15);
        assert!((band.upper[0] - lerp(3, 0.9)).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_inputs() {
        let p = params(0);
        for (values, seeds) in [(&[][..], 1), (&[1.0, 2.0, 3.0][..], 2), (&[1.0][..], 0)] {
            assert!(matches!(
                bootstrap_band(values, seeds, &p),
                Err(StatsError::MatrixShape { .. })
            ));
        }
        assert_eq!(
            bootstrap_band(&[1.0, 2.0, 3.0, f64::NAN], 2, &p),
            Err(StatsError::NotANumber {
                sample: 1,
                position: 1
            })
        );
        assert_eq!(
            bootstrap_interval(&[1.0, f64::NEG_INFINITY], &p),
            Err(StatsError::Infinite {
                sample: 1,
                position: 0
            })
        );
        let none = BootstrapParams { resamples: 0, ..p };
        assert_eq!(
            bootstrap_interval(&[1.0], &none),
            Err(StatsError::NoResamples)
        );
        for percent in [0.0, 100.0, f64::NAN] {
            let bad = BootstrapParams {
                confidence_percent: percent,
                ..p
            };
            assert!(matches!(
                bootstrap_interval(&[1.0], &bad),
                Err(StatsError::InvalidConfidence { .. })
            ));
        }
    }

    proptest! {
        #[test]
        fn band_is_ordered_and_within_range(
            x in prop::collection::vec(-100.0f64..100.0, 1..20),
            seed: u64,
        ) {
            let p = BootstrapParams { resamples: 200, seed, ..BootstrapParams::default() };
            let i = bootstrap_interval(&x, &p).unwrap();
            let (min, max) = x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            prop_assert!(i.lower <= i.upper);
            prop_assert!(min - 1e-9 <= i.lower && i.upper <= max + 1e-9);
        }
    }
}
