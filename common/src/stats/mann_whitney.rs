//! The two-sided Mann–Whitney U test with the tie-corrected normal approximation.

use super::StatsError;

/// Options of [`mann_whitney_u`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MannWhitneyOptions {
    /// Subtract 0.5 from `U - μ` (scipy's `use_continuity`, on by default).
    pub continuity: bool,
}

impl Default for MannWhitneyOptions {
    fn default() -> Self {
        Self { continuity: true }
    }
}

/// The quantities of a two-sided Mann–Whitney U test (the columns of thesis Table A.4).
///
/// Ranks are ascending (the smallest pooled value has rank 1) and tied values share
/// the mean of their ranks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitneyU {
    /// Size of `x`.
    pub n1: usize,
    /// Size of `y`.
    pub n2: usize,
    /// Sum of the ranks of `x` in the pooled sample (R1).
    pub rank_sum1: f64,
    /// Sum of the ranks of `y` in the pooled sample (R2).
    pub rank_sum2: f64,
    /// `U1 = R1 - n1 (n1 + 1) / 2`: pairs with `x > y`, plus half the ties (scipy's statistic).
    pub u1: f64,
    /// `U2 = n1 n2 - U1`.
    pub u2: f64,
    /// `U = max(U1, U2)`, the statistic of the two-sided test.
    pub u: f64,
    /// `μ = n1 n2 / 2`.
    pub mu: f64,
    /// Tie-corrected `σ = sqrt(n1 n2 / 12 ((n + 1) - Σ_t (t³ - t) / (n (n - 1))))`.
    pub sigma: f64,
    /// `z = (U - μ - 0.5) / σ`, without the 0.5 when continuity is off; 0 when `σ = 0`.
    pub z: f64,
    /// `p = min(1, 2 Φ(-z))`; 1 when `σ = 0`.
    pub p: f64,
}

/// Two-sided Mann–Whitney U test of `x` against `y`, computed as scipy 1.17
/// `mannwhitneyu(x, y, alternative='two-sided', method='asymptotic',
/// use_continuity=options.continuity)` does.
///
/// Infinite values are allowed (only ranks matter). When every pooled value is equal,
/// `σ = 0`: the result then has `z = 0` and `p = 1` (no evidence of a difference, so
/// such groups share a bar of a critical-difference diagram). scipy returns the same
/// `p = 1` with continuity (its `z` is `-inf`) and NaN without.
///
/// # Errors
/// [`StatsError::EmptySample`] if a sample is empty, [`StatsError::NotANumber`] at the
/// first NaN (`sample` 0 for `x`, 1 for `y`).
pub fn mann_whitney_u(
    x: &[f64],
    y: &[f64],
    options: MannWhitneyOptions,
) -> Result<MannWhitneyU, StatsError> {
    for (sample, values) in [x, y].into_iter().enumerate() {
        if values.is_empty() {
            return Err(StatsError::EmptySample { sample });
        }
        if let Some(position) = values.iter().position(|v| v.is_nan()) {
            return Err(StatsError::NotANumber { sample, position });
        }
    }
    let (n1, n2) = (x.len(), y.len());
    let n = n1 + n2;
    let mut pooled: Vec<(f64, bool)> = x
        .iter()
        .map(|&v| (v, true))
        .chain(y.iter().map(|&v| (v, false)))
        .collect();
    // No NaN is left; `total_cmp` only separates -0.0 from 0.0, which stay adjacent
    // and are grouped as ties by `==` below.
    pooled.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));

    let mut rank_sum1 = 0.0;
    let mut tie_term = 0.0;
    let mut start = 0;
    while start < n {
        let value = pooled[start].0;
        let end = start + pooled[start..].iter().take_while(|p| p.0 == value).count();
        let t = (end - start) as f64;
        // Ranks start + 1 ..= end share their mean.
        let rank = (start + 1 + end) as f64 / 2.0;
        let in_x = pooled[start..end].iter().filter(|p| p.1).count();
        rank_sum1 += rank * in_x as f64;
        tie_term += t * t * t - t;
        start = end;
    }
    let (n1f, n2f, nf) = (n1 as f64, n2 as f64, n as f64);
    let rank_sum2 = nf * (nf + 1.0) / 2.0 - rank_sum1;
    let u1 = rank_sum1 - n1f * (n1f + 1.0) / 2.0;
    let u2 = n1f * n2f - u1;
    let u = u1.max(u2);
    let mu = n1f * n2f / 2.0;
    let sigma = (n1f * n2f / 12.0 * ((nf + 1.0) - tie_term / (nf * (nf - 1.0)))).sqrt();

    let (z, p) = if sigma > 0.0 {
        let mut numerator = u - mu;
        if options.continuity {
            numerator -= 0.5;
        }
        let z = numerator / sigma;
        (z, (2.0 * normal_cdf(-z)).clamp(0.0, 1.0))
    } else {
        (0.0, 1.0)
    };
    Ok(MannWhitneyU {
        n1,
        n2,
        rank_sum1,
        rank_sum2,
        u1,
        u2,
        u,
        mu,
        sigma,
        z,
        p,
    })
}

/// Standard normal CDF, structured as cephes `ndtr` (scipy's `special.ndtr`): `erf` near
/// 0, `erfc` in the tails so that small probabilities keep their relative precision.
fn normal_cdf(a: f64) -> f64 {
    let x = a * std::f64::consts::FRAC_1_SQRT_2;
    let z = x.abs();
    if z < std::f64::consts::FRAC_1_SQRT_2 {
        0.5 + 0.5 * libm::erf(x)
    } else {
        let y = 0.5 * libm::erfc(z);
        if x > 0.0 { 1.0 - y } else { y }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const CC: MannWhitneyOptions = MannWhitneyOptions { continuity: true };
    const NOCC: MannWhitneyOptions = MannWhitneyOptions { continuity: false };

    #[test]
    fn thesis_table_a4() {
        // Random BD against Occupancy Sinkhorn (thesis Table A.4). The thesis ranks
        // descending (R1 = 113, R2 = 97); ascending ranks give R1 = 210 - 113.
        let x = [
            -125.6, -23.59, -29.2, -125.61, -125.59, -23.82, -125.58, -125.65, -125.51, -96.39,
        ];
        let y = [
            -59.67, -22.66, -25.85, -125.79, -58.56, -22.59, -125.68, -65.98, -23.77, -125.789,
        ];
        let r = mann_whitney_u(&x, &y, CC).unwrap();
        assert_eq!((r.n1, r.n2), (10, 10));
        assert_eq!((r.rank_sum1, r.rank_sum2), (97.0, 113.0));
        assert_eq!((r.u1, r.u2, r.u, r.mu), (42.0, 58.0, 58.0, 50.0));
        assert!((r.sigma - 175.0_f64.sqrt()).abs() < 1e-12, "{}", r.sigma);
        assert!((r.p - 0.5707503880581739).abs() < 1e-12, "{}", r.p);
    }

    #[test]
    fn ties_share_mean_ranks() {
        // The thesis's example: x = [0.2, 0.2], y = [0.1, 0.3] -> ranks 2.5, 2.5 and 1, 4.
        let r = mann_whitney_u(&[0.2, 0.2], &[0.1, 0.3], CC).unwrap();
        assert_eq!((r.rank_sum1, r.rank_sum2), (5.0, 5.0));
        assert_eq!((r.u1, r.u2), (2.0, 2.0));
        // One tie group of 2: sigma² = 4/12 (5 - 6/12).
        assert!((r.sigma - (4.0 / 12.0 * 4.5_f64).sqrt()).abs() < 1e-15);
        // -0.0 and 0.0 are a tie.
        let r = mann_whitney_u(&[-0.0], &[0.0, 1.0], CC).unwrap();
        assert_eq!(r.rank_sum1, 1.5);
    }

    #[test]
    fn all_equal_gives_p_one() {
        for options in [CC, NOCC] {
            let r = mann_whitney_u(&[3.0, 3.0, 3.0], &[3.0, 3.0], options).unwrap();
            assert_eq!((r.sigma, r.z, r.p), (0.0, 0.0, 1.0));
            assert_eq!((r.u1, r.u), (3.0, 3.0));
        }
        // A single value each, equal.
        let r = mann_whitney_u(&[1.0], &[1.0], CC).unwrap();
        assert_eq!(r.p, 1.0);
    }

    #[test]
    fn complete_separation_is_significant() {
        let x: Vec<f64> = (0..20).map(f64::from).collect();
        let y: Vec<f64> = (100..120).map(f64::from).collect();
        let r = mann_whitney_u(&x, &y, CC).unwrap();
        assert_eq!((r.u1, r.u), (0.0, 400.0));
        assert!(r.p < 1e-6 && r.p > 0.0, "{}", r.p);
        assert!(r.z > 4.0);
    }

    #[test]
    fn infinities_are_ranked() {
        let r = mann_whitney_u(&[f64::NEG_INFINITY, 0.0], &[f64::INFINITY, 1.0], CC).unwrap();
        assert_eq!(r.u1, 0.0);
        assert!(r.p.is_finite());
    }

    #[test]
    fn rejects_empty_and_nan() {
        assert_eq!(
            mann_whitney_u(&[], &[1.0], CC),
            Err(StatsError::EmptySample { sample: 0 })
        );
        assert_eq!(
            mann_whitney_u(&[1.0], &[], CC),
            Err(StatsError::EmptySample { sample: 1 })
        );
        assert_eq!(
            mann_whitney_u(&[1.0, 2.0], &[0.0, 1.0, f64::NAN], CC),
            Err(StatsError::NotANumber {
                sample: 1,
                position: 2
            })
        );
        assert_eq!(
            mann_whitney_u(&[f64::NAN], &[f64::NAN], CC),
            Err(StatsError::NotANumber {
                sample: 0,
                position: 0
            })
        );
    }

    #[test]
    fn normal_cdf_reference_values() {
        // Φ(0) = 1/2, Φ(-1.959963984540054) = 0.025, Φ(-8) = 6.22096057427178e-16.
        assert_eq!(normal_cdf(0.0), 0.5);
        assert!((normal_cdf(-1.959963984540054) - 0.025).abs() < 1e-15);
        assert!((normal_cdf(-8.0) / 6.22096057427178e-16 - 1.0).abs() < 1e-12);
        assert!((normal_cdf(1.0) - 0.8413447460685429).abs() < 1e-15);
    }

    fn sample() -> impl Strategy<Value = Vec<f64>> {
        // Small integers: many ties, and shifts stay exact.
        prop::collection::vec((-6i32..6).prop_map(f64::from), 1..25)
    }

    proptest! {
        #[test]
        fn p_is_a_probability(x in sample(), y in sample(), continuity: bool) {
            let r = mann_whitney_u(&x, &y, MannWhitneyOptions { continuity }).unwrap();
            prop_assert!((0.0..=1.0).contains(&r.p), "{}", r.p);
            prop_assert!(r.u >= r.mu);
            prop_assert_eq!(r.u1 + r.u2, (x.len() * y.len()) as f64);
        }

        #[test]
        fn swapping_samples_swaps_u(x in sample(), y in sample(), continuity: bool) {
            let options = MannWhitneyOptions { continuity };
            let a = mann_whitney_u(&x, &y, options).unwrap();
            let b = mann_whitney_u(&y, &x, options).unwrap();
            prop_assert_eq!((a.u1, a.u2), (b.u2, b.u1));
            prop_assert_eq!((a.rank_sum1, a.rank_sum2), (b.rank_sum2, b.rank_sum1));
            prop_assert_eq!(a.p, b.p);
            prop_assert_eq!(a.z, b.z);
        }

        #[test]
        fn shifting_both_samples_changes_nothing(
            x in sample(),
            y in sample(),
            shift in -1000i32..1000,
            continuity: bool,
        ) {
            let options = MannWhitneyOptions { continuity };
            let c = f64::from(shift);
            let xs: Vec<f64> = x.iter().map(|v| v + c).collect();
            let ys: Vec<f64> = y.iter().map(|v| v + c).collect();
            prop_assert_eq!(
                mann_whitney_u(&x, &y, options).unwrap(),
                mann_whitney_u(&xs, &ys, options).unwrap()
            );
        }
    }
}
