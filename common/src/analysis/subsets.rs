//! Seeded random subsets, the baseline of farthest point sampling (thesis Section
//! 6.4.2, Figure 6.17): subsets of a fixed size drawn uniformly without replacement.

use super::AnalysisError;
use crate::seed::{self, Stream};
use rand::seq::index;

/// `count` subsets of `size` of the indices `0 .. n`, each sorted, subset `k` drawn from
/// the stream `seed::derive(seed, Stream::Analysis, [k])` (so a subset does not depend on
/// how many others are drawn).
pub fn random_subsets(
    n: usize,
    size: usize,
    count: usize,
    seed: u64,
) -> Result<Vec<Vec<usize>>, AnalysisError> {
    if size > n {
        return Err(AnalysisError::Parameter {
            name: "size",
            problem: format!("subsets of {size} out of {n} policies"),
        });
    }
    Ok((0..count)
        .map(|k| {
            let mut rng = seed::rng(seed::derive(seed, Stream::Analysis, &[k as u64]));
            let mut subset = index::sample(&mut rng, n, size).into_vec();
            subset.sort_unstable();
            subset
        })
        .collect())
}

/// The percentage of `values` strictly below `x` plus half of those equal to it (the
/// mid-rank percentile of `x` among them); `None` for no values.
pub fn percentile_of(values: &[f64], x: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let below = values.iter().filter(|&&v| v < x).count() as f64;
    let equal = values.iter().filter(|&&v| v == x).count() as f64;
    Some(100.0 * (below + 0.5 * equal) / values.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_are_distinct_sorted_seeded_and_prefix_stable() {
        let a = random_subsets(48, 12, 50, 3).unwrap();
        let b = random_subsets(48, 12, 10, 3).unwrap();
        assert_eq!(a[..10], b[..]);
        for s in &a {
            assert_eq!(s.len(), 12);
            assert!(s.windows(2).all(|w| w[0] < w[1]));
            assert!(s.iter().all(|&i| i < 48));
        }
        assert_ne!(a, random_subsets(48, 12, 50, 4).unwrap());
        assert!(random_subsets(5, 6, 1, 0).is_err());
        assert_eq!(
            random_subsets(5, 5, 1, 0).unwrap(),
            vec![vec![0, 1, 2, 3, 4]]
        );
    }

    #[test]
    fn percentiles_count_ties_half() {
        let v = [1.0, 2.0, 2.0, 3.0];
        assert_eq!(percentile_of(&v, 2.0), Some(50.0));
        assert_eq!(percentile_of(&v, 0.0), Some(0.0));
        assert_eq!(percentile_of(&v, 9.0), Some(100.0));
        assert_eq!(percentile_of(&[], 1.0), None);
    }
}
