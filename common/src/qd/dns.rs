//! Dominated novelty search (thesis Section 6.4.1): the competition that decides which
//! of a population's parents and offspring survive.
//!
//! For a candidate `x` of fitness `f(x)`, its dominating set is `D_x = {y ≠ x : f(y) >
//! f(x)}` and its score the mean of the `k` smallest distances from `x` to members of
//! `D_x`, or `+∞` when `|D_x| < k` (so the `k` fittest always survive). QDax's variant
//! (`DominatedNoveltyRepertoire`) counts `f(y) ≥ f(x)` as dominating and averages over
//! the available neighbours when there are fewer than `k` (`+∞` when there is none). The
//! `n` highest scores survive; equal scores are ordered by a random key per candidate
//! drawn from the caller's seeded stream, so the outcome depends on the candidates and
//! the stream alone.

use rand::Rng;

/// Which definition of the dominating set and score.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DnsVariant {
    /// The thesis's: strictly fitter neighbours, `+∞` with fewer than `k`.
    Thesis,
    /// QDax's: fitter or equal neighbours, the mean over at most `k` of them, `+∞` with none.
    Qdax,
}

/// The dominated-novelty score of every candidate.
///
/// `fitness[i]` is candidate `i`'s fitness, `distance(i, j)` the descriptor distance
/// between candidates `i` and `j` (called for `i ≠ j` only), `k ≥ 1`. `scratch` is reused
/// between calls (the distances from one candidate to its dominating set).
pub fn scores(
    fitness: &[f32],
    mut distance: impl FnMut(usize, usize) -> f64,
    k: usize,
    variant: DnsVariant,
    scratch: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    let k = k.max(1);
    out.clear();
    for (i, &fi) in fitness.iter().enumerate() {
        scratch.clear();
        for (j, &fj) in fitness.iter().enumerate() {
            let dominates = match variant {
                DnsVariant::Thesis => fj > fi,
                DnsVariant::Qdax => fj >= fi,
            };
            if j != i && dominates {
                scratch.push(distance(i, j));
            }
        }
        let enough = match variant {
            DnsVariant::Thesis => scratch.len() >= k,
            DnsVariant::Qdax => !scratch.is_empty(),
        };
        if !enough {
            out.push(f64::INFINITY);
            continue;
        }
        let take = k.min(scratch.len());
        if take < scratch.len() {
            scratch.select_nth_unstable_by(take - 1, f64::total_cmp);
        }
        let nearest = &mut scratch[..take];
        // A fixed order of summation: ascending distances.
        nearest.sort_unstable_by(f64::total_cmp);
        out.push(nearest.iter().sum::<f64>() / take as f64);
    }
}

/// The indices of the `n` candidates with the highest `scores` (all of them if there are
/// no more than `n`), best first; equal scores are ordered by a random key per candidate
/// drawn from `rng`, one key per candidate in index order.
pub fn survivors(scores: &[f64], n: usize, rng: &mut impl Rng) -> Vec<usize> {
    let keys: Vec<u64> = scores.iter().map(|_| rng.random()).collect();
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_unstable_by(|&a, &b| {
        scores[b]
            .total_cmp(&scores[a])
            .then(keys[a].cmp(&keys[b]))
            .then(a.cmp(&b))
    });
    order.truncate(n);
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed;

    /// Scores of 1-D descriptors at `at` with L1 distance.
    fn score(fitness: &[f32], at: &[f64], k: usize, variant: DnsVariant) -> Vec<f64> {
        let (mut scratch, mut out) = (Vec::new(), Vec::new());
        scores(
            fitness,
            |i, j| (at[i] - at[j]).abs(),
            k,
            variant,
            &mut scratch,
            &mut out,
        );
        out
    }

    #[test]
    fn the_thesis_score_is_the_mean_distance_to_the_k_nearest_fitter() {
        //            0    1    2    3    4
        let f = [5.0, 4.0, 4.0, 1.0, 3.0];
        let x = [0.0, 1.0, 3.0, 10.0, 6.0];
        let s = score(&f, &x, 2, DnsVariant::Thesis);
        // 0: nobody fitter; 1 and 2: only 0 is strictly fitter (the tie does not
        // dominate): fewer than k = 2.
        assert_eq!(&s[..3], &[f64::INFINITY; 3]);
        // 3: fitter are 0, 1, 2, 4 at 10, 9, 7, 4: the two nearest 4 and 7.
        assert_eq!(s[3], 5.5);
        // 4: fitter are 0, 1, 2 at 6, 5, 3: nearest 3 and 5.
        assert_eq!(s[4], 4.0);
        let s1 = score(&f, &x, 1, DnsVariant::Thesis);
        assert_eq!(s1, vec![f64::INFINITY, 1.0, 3.0, 4.0, 3.0]);
    }

    #[test]
    fn qdax_counts_ties_as_dominating_and_averages_what_there_is() {
        let f = [5.0, 4.0, 4.0, 1.0, 3.0];
        let x = [0.0, 1.0, 3.0, 10.0, 6.0];
        let s = score(&f, &x, 2, DnsVariant::Qdax);
        assert_eq!(s[0], f64::INFINITY);
        // 1: fitter or equal are 0 (at 1) and 2 (at 2).
        assert_eq!(s[1], 1.5);
        // 2: 0 at 3 and 1 at 2.
        assert_eq!(s[2], 2.5);
        assert_eq!(s[3], 5.5);
        assert_eq!(s[4], 4.0);
        // k beyond the available: the mean of all of them.
        let s = score(&f, &x, 15, DnsVariant::Qdax);
        assert_eq!(s[1], 1.5);
        assert_eq!(s[3], (10.0 + 9.0 + 7.0 + 4.0) / 4.0);
    }

    #[test]
    fn survivors_are_the_highest_scores_with_seeded_tie_breaks() {
        let s = [1.0, f64::INFINITY, 3.0, 3.0, f64::INFINITY, 0.5];
        let pick = |seed_value| survivors(&s, 4, &mut seed::rng(seed_value));
        let a = pick(1);
        assert_eq!(a.len(), 4);
        // The two infinite scores first, then the two 3.0s, in some seeded order.
        let mut top: Vec<_> = a[..2].to_vec();
        top.sort();
        assert_eq!(top, vec![1, 4]);
        let mut next: Vec<_> = a[2..].to_vec();
        next.sort();
        assert_eq!(next, vec![2, 3]);
        // The same stream gives the same order; some stream orders the ties otherwise.
        assert_eq!(pick(1), a);
        assert!((2..50).any(|seed| pick(seed) != a));
        // Fewer candidates than places: all of them, best first.
        assert_eq!(survivors(&[2.0, 5.0], 4, &mut seed::rng(0)), vec![1, 0]);
    }

    #[test]
    fn the_k_fittest_always_survive_under_the_thesis_rule() {
        let mut rng = seed::rng(9);
        for _ in 0..50 {
            let n = rng.random_range(3..30usize);
            let f: Vec<f32> = (0..n).map(|_| rng.random_range(0..1000) as f32).collect();
            let x: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            let k = rng.random_range(1..4usize);
            let s = score(&f, &x, k, DnsVariant::Thesis);
            let kept = survivors(&s, k, &mut rng);
            // Every candidate with fewer than k strictly fitter ones scores +inf.
            for (i, &fi) in f.iter().enumerate() {
                let fitter = f.iter().filter(|&&fj| fj > fi).count();
                assert_eq!(s[i].is_infinite(), fitter < k);
            }
            let best = f.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            assert!(kept.iter().any(|&i| f[i] == best));
        }
    }
}
