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

use crate::qd::cell_rule::CellRule;
use crate::qd::elite::{ArchiveError, Elite};
use crate::seed;
use rand::Rng;
use rayon::prelude::*;

/// Parameters of a dominated-novelty population.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DnsParams {
    /// Places `N`: the population never holds more.
    pub population: usize,
    /// Neighbours `k` of the score.
    pub k: usize,
    /// The thesis's or QDax's score.
    pub variant: DnsVariant,
}

/// Where a batch row went in [`compete`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// It did not survive.
    NotKept,
    /// It took `place`, empty before (`replaced == false`) or held by a member that did
    /// not survive.
    Placed {
        /// The place.
        place: usize,
        /// Whether a member lost the place to it.
        replaced: bool,
    },
}

/// One generation of dominated novelty search over `places` (the population: `None` for
/// an empty place) and `batch` (validated offspring).
///
/// The candidates are the members in place order, then the batch rows in batch order.
/// When they fit in the places, all survive; otherwise every pairwise descriptor distance
/// under `rule`'s metric is computed (in parallel, each pair once, so the matrix is
/// symmetric and the same on any number of threads), the candidates are scored by
/// [`scores`] and the `params.population` highest survive ([`survivors`], ties ordered by
/// the stream seeded with `tie_seed`). Surviving members keep their places; surviving
/// rows take, in batch order, the free places in ascending order (those of members that
/// did not survive, and empty ones). So a full population stays full, and a place is
/// never emptied.
pub fn compete(
    places: &mut [Option<Elite>],
    batch: Vec<Elite>,
    params: &DnsParams,
    rule: &CellRule,
    tie_seed: u64,
) -> Result<Vec<Placement>, ArchiveError> {
    let members: Vec<usize> = (0..places.len()).filter(|&p| places[p].is_some()).collect();
    let (m, n) = (members.len(), members.len() + batch.len());
    let mut kept = vec![true; n];
    if n > params.population {
        let pool: Vec<&Elite> = members
            .iter()
            .filter_map(|&p| places[p].as_ref())
            .chain(&batch)
            .collect();
        let rows: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map_init(
                || None,
                |workspace, i| {
                    let a = &pool[i].descriptor;
                    pool[i + 1..]
                        .iter()
                        .map(|b| rule.distance(a, &b.descriptor, workspace))
                        .collect::<Result<Vec<f64>, ArchiveError>>()
                },
            )
            .collect::<Result<_, _>>()?;
        // rows[i][j - i - 1] is the distance between candidates i < j.
        let distance = |i: usize, j: usize| {
            let (lo, hi) = if i < j { (i, j) } else { (j, i) };
            rows[lo][hi - lo - 1]
        };
        let fitness: Vec<f32> = pool.iter().map(|e| e.fitness).collect();
        let (mut scratch, mut score) = (Vec::new(), Vec::new());
        scores(
            &fitness,
            distance,
            params.k,
            params.variant,
            &mut scratch,
            &mut score,
        );
        kept.fill(false);
        for i in survivors(&score, params.population, &mut seed::rng(tie_seed)) {
            kept[i] = true;
        }
    }
    let mut free: Vec<(usize, bool)> = (0..places.len())
        .filter(|&p| places[p].is_none())
        .map(|p| (p, false))
        .collect();
    for (i, &p) in members.iter().enumerate() {
        if !kept[i] {
            free.push((p, true));
        }
    }
    free.sort_unstable();
    let mut free = free.into_iter();
    let mut out = Vec::with_capacity(batch.len());
    for (r, row) in batch.into_iter().enumerate() {
        if !kept[m + r] {
            out.push(Placement::NotKept);
            continue;
        }
        // As many places are free as rows survive: survivors never exceed the places.
        let Some((place, replaced)) = free.next() else {
            out.push(Placement::NotKept);
            continue;
        };
        places[place] = Some(row);
        out.push(Placement::Placed { place, replaced });
    }
    // With more candidates than places exactly as many places are free as rows survive,
    // so this only ever empties a place if that count did not hold.
    for (place, replaced) in free {
        if replaced {
            places[place] = None;
        }
    }
    Ok(out)
}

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

    fn member(fitness: f32, at: f32) -> Elite {
        Elite {
            genome: vec![at, fitness],
            fitness,
            descriptor: vec![at],
            projected: Vec::new(),
            reached_goal: None,
            generation: 0,
        }
    }

    fn params(population: usize, k: usize) -> DnsParams {
        DnsParams {
            population,
            k,
            variant: DnsVariant::Thesis,
        }
    }

    #[test]
    fn candidates_that_fit_all_survive_into_the_empty_places_in_order() {
        let rule = CellRule::Metric(crate::qd::cvt::Metric::L1);
        let mut places = vec![None, Some(member(1.0, 0.0)), None, None];
        let batch = vec![member(0.5, 1.0), member(2.0, 2.0)];
        let out = compete(&mut places, batch, &params(4, 1), &rule, 7).unwrap();
        assert_eq!(
            out,
            vec![
                Placement::Placed {
                    place: 0,
                    replaced: false
                },
                Placement::Placed {
                    place: 2,
                    replaced: false
                }
            ]
        );
        assert_eq!(places[0].as_ref().unwrap().fitness, 0.5);
        assert_eq!(places[1].as_ref().unwrap().fitness, 1.0);
        assert_eq!(places[2].as_ref().unwrap().fitness, 2.0);
        assert!(places[3].is_none());
    }

    /// Members at places 0 and 2 (place 1 empty) and two offspring compete for 3 places
    /// with k = 1: the fittest member scores +inf, the offspring at 9 scores 8, and the
    /// member at 10 and the offspring at 1 tie at 1 for the last place.
    #[test]
    fn a_hand_made_competition_with_a_seeded_tie() {
        let rule = CellRule::Metric(crate::qd::cvt::Metric::L1);
        let start = vec![Some(member(5.0, 0.0)), None, Some(member(1.0, 10.0))];
        let batch = vec![member(3.0, 9.0), member(4.0, 1.0)];
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..40 {
            let mut places = start.clone();
            let out = compete(&mut places, batch.clone(), &params(3, 1), &rule, seed).unwrap();
            let mut again = start.clone();
            assert_eq!(
                compete(&mut again, batch.clone(), &params(3, 1), &rule, seed).unwrap(),
                out
            );
            assert_eq!(again, places);
            // The fittest member stays; the offspring at 9 takes the empty place.
            assert_eq!(places[0].as_ref().unwrap().fitness, 5.0);
            assert_eq!(
                out[0],
                Placement::Placed {
                    place: 1,
                    replaced: false
                }
            );
            assert_eq!(places[1].as_ref().unwrap().fitness, 3.0);
            match out[1] {
                // The offspring at 1 won the tie: it takes the place of the member at 10.
                Placement::Placed { place, replaced } => {
                    assert_eq!((place, replaced), (2, true));
                    assert_eq!(places[2].as_ref().unwrap().fitness, 4.0);
                }
                Placement::NotKept => assert_eq!(places[2].as_ref().unwrap().fitness, 1.0),
            }
            seen.insert(out[1] == Placement::NotKept);
        }
        assert_eq!(seen.len(), 2, "the tie goes both ways over seeds");
    }

    /// With fewer than k strictly fitter candidates a candidate scores +inf and survives
    /// ahead of any finite score, however crowded its neighbourhood.
    #[test]
    fn candidates_with_fewer_than_k_fitter_ones_survive() {
        let rule = CellRule::Metric(crate::qd::cvt::Metric::L2);
        // Two very fit candidates at the same spot and three spread-out weaker ones.
        let mut places = vec![Some(member(9.0, 0.0)), Some(member(8.0, 0.0)), None];
        let batch = vec![member(1.0, 100.0), member(2.0, -100.0), member(3.0, 50.0)];
        let out = compete(&mut places, batch, &params(3, 2), &rule, 1).unwrap();
        // k = 2: the members have 0 and 1 fitter candidates (+inf). The offspring's
        // two nearest fitter candidates: fitness 3 at 50: 50 and 50 (score 50);
        // fitness 2 at -100: 100 and 100 (score 100); fitness 1 at 100: 50 and 100 (75).
        assert_eq!(places[0].as_ref().unwrap().fitness, 9.0);
        assert_eq!(places[1].as_ref().unwrap().fitness, 8.0);
        assert_eq!(places[2].as_ref().unwrap().fitness, 2.0);
        assert_eq!(
            out,
            vec![
                Placement::NotKept,
                Placement::Placed {
                    place: 2,
                    replaced: false
                },
                Placement::NotKept
            ]
        );
    }

    #[test]
    fn a_full_population_stays_full_and_keeps_its_fittest() {
        let rule = CellRule::Metric(crate::qd::cvt::Metric::L1);
        let mut rng = seed::rng(3);
        let mut places: Vec<Option<Elite>> = vec![None; 12];
        for g in 0..20u64 {
            let batch: Vec<Elite> = (0..7)
                .map(|_| member(rng.random_range(0..50) as f32, rng.random::<f32>()))
                .collect();
            let best_before = places
                .iter()
                .flatten()
                .chain(&batch)
                .map(|e| e.fitness)
                .fold(f32::NEG_INFINITY, f32::max);
            let filled_before = places.iter().flatten().count();
            let out = compete(&mut places, batch, &params(12, 3), &rule, g).unwrap();
            let filled = places.iter().flatten().count();
            assert_eq!(filled, (filled_before + out.len()).min(12));
            let best = places
                .iter()
                .flatten()
                .map(|e| e.fitness)
                .fold(f32::NEG_INFINITY, f32::max);
            assert_eq!(best, best_before);
        }
    }
}
