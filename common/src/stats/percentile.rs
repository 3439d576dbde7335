//! Percentiles of a sorted sample, by numpy's default rule.

/// The `q`-th percentile (`q` in [0, 100]) of `sorted` (ascending), as numpy's
/// `np.percentile(a, q)` with its default `method='linear'`: with `h = (n - 1) q / 100`,
/// the value `a[⌊h⌋] + (h - ⌊h⌋) (a[⌊h⌋ + 1] - a[⌊h⌋])`, interpolated from the upper
/// end when the fraction is at least 1/2, as numpy's `_lerp` does.
///
/// Returns NaN for an empty slice; `q` outside [0, 100] is clamped.
pub fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let quantile = (q / 100.0).clamp(0.0, 1.0);
    let h = (n - 1) as f64 * quantile;
    let below = h.floor();
    let gamma = h - below;
    // `below` is in [0, n - 1]: the cast is exact.
    let i = (below as usize).min(n - 1);
    let (a, b) = (sorted[i], sorted[(i + 1).min(n - 1)]);
    let diff = b - a;
    if gamma >= 0.5 {
        b - diff * (1.0 - gamma)
    } else {
        a + diff * gamma
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_numpy_linear() {
        // np.percentile([1, 2, 4, 8, 16], [0, 2.5, 25, 50, 97.5, 100])
        //   = [1, 1.1, 2, 4, 15.2, 16]: h = 4 q / 100.
        let a = [1.0, 2.0, 4.0, 8.0, 16.0];
        assert_eq!(percentile_sorted(&a, 0.0), 1.0);
        assert!((percentile_sorted(&a, 2.5) - 1.1).abs() < 1e-15);
        assert_eq!(percentile_sorted(&a, 25.0), 2.0);
        assert_eq!(percentile_sorted(&a, 50.0), 4.0);
        assert!((percentile_sorted(&a, 97.5) - 15.2).abs() < 1e-14);
        assert_eq!(percentile_sorted(&a, 100.0), 16.0);
        assert_eq!(percentile_sorted(&[7.0], 2.5), 7.0);
        assert!(percentile_sorted(&[], 50.0).is_nan());
    }
}
