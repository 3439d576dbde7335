//! The data of a critical-difference diagram (thesis Figure 6.6, Table A.3): group
//! means, pairwise Mann–Whitney p-values, and the bars joining groups that are not
//! significantly different.

use super::{MannWhitneyOptions, StatsError, mann_whitney_u};

/// Parameters of [`critical_difference`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalDifferenceParams {
    /// Significance level: a pair is significantly different when `p < alpha`.
    pub alpha: f64,
    /// Options of the pairwise test.
    pub mann_whitney: MannWhitneyOptions,
}

impl Default for CriticalDifferenceParams {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            mann_whitney: MannWhitneyOptions::default(),
        }
    }
}

/// What a critical-difference diagram draws. Groups are numbered by their input index.
#[derive(Debug, Clone, PartialEq)]
pub struct CriticalDifference {
    /// Labels, in input order.
    pub labels: Vec<String>,
    /// Mean of each group, in input order.
    pub means: Vec<f64>,
    /// Two-sided Mann–Whitney p-values, `k x k` row-major in input order; the diagonal is 1.
    pub p_values: Vec<f64>,
    /// Group indices by mean, descending (see [`order_by_mean`]).
    pub order: Vec<usize>,
    /// The bars (see [`contiguous_cliques`]): group indices in `order`, bars by position.
    pub cliques: Vec<Vec<usize>>,
}

/// Means, pairwise tests and bars of the `groups` (label, sample).
///
/// # Errors
/// [`StatsError::TooFewGroups`] for fewer than two groups, [`StatsError::DuplicateLabel`],
/// [`StatsError::InvalidAlpha`], and per group (`sample` = group index)
/// [`StatsError::EmptySample`], [`StatsError::NotANumber`] or [`StatsError::Infinite`].
pub fn critical_difference<L: AsRef<str>, S: AsRef<[f64]>>(
    groups: &[(L, S)],
    params: &CriticalDifferenceParams,
) -> Result<CriticalDifference, StatsError> {
    let k = groups.len();
    if k < 2 {
        return Err(StatsError::TooFewGroups { groups: k });
    }
    check_alpha(params.alpha)?;
    let labels: Vec<String> = groups.iter().map(|g| g.0.as_ref().to_owned()).collect();
    for (second, label) in labels.iter().enumerate() {
        if let Some(first) = labels[..second].iter().position(|l| l == label) {
            return Err(StatsError::DuplicateLabel {
                label: label.clone(),
                first,
                second,
            });
        }
    }
    let mut means = Vec::with_capacity(k);
    for (sample, (_, values)) in groups.iter().enumerate() {
        let values = values.as_ref();
        if values.is_empty() {
            return Err(StatsError::EmptySample { sample });
        }
        if let Some(position) = values.iter().position(|v| v.is_nan()) {
            return Err(StatsError::NotANumber { sample, position });
        }
        if let Some(position) = values.iter().position(|v| v.is_infinite()) {
            return Err(StatsError::Infinite { sample, position });
        }
        means.push(values.iter().sum::<f64>() / values.len() as f64);
    }
    let mut p_values = vec![1.0; k * k];
    for i in 0..k {
        for j in i + 1..k {
            let p = mann_whitney_u(
                groups[i].1.as_ref(),
                groups[j].1.as_ref(),
                params.mann_whitney,
            )?
            .p;
            p_values[i * k + j] = p;
            p_values[j * k + i] = p;
        }
    }
    let order = order_by_mean(&labels, &means);
    let cliques = contiguous_cliques(&order, &p_values, params.alpha)?;
    Ok(CriticalDifference {
        labels,
        means,
        p_values,
        order,
        cliques,
    })
}

/// Group indices sorted by mean, descending; equal means by label (byte-wise
/// ascending), then by index. The order does not depend on the input order of groups
/// with distinct labels. NaN means sort first (`f64::total_cmp`).
///
/// # Panics
/// If `labels` and `means` differ in length.
pub fn order_by_mean<L: AsRef<str>>(labels: &[L], means: &[f64]) -> Vec<usize> {
    assert_eq!(labels.len(), means.len(), "one label per mean");
    let mut order: Vec<usize> = (0..means.len()).collect();
    order.sort_by(|&a, &b| {
        means[b]
            .total_cmp(&means[a])
            .then_with(|| labels[a].as_ref().cmp(labels[b].as_ref()))
            .then(a.cmp(&b))
    });
    order
}

/// The bars of a critical-difference diagram over groups placed in `order`.
///
/// Two groups `a`, `b` are *not significantly different* when both `p[a][b]` and
/// `p[b][a]` are at least `alpha` (`p_values` is `k x k` row-major, `k = order.len()`;
/// a symmetric matrix is the usual case). A bar is a run `order[s..e]` of consecutive
/// positions, `e - s >= 2`, in which every pair is not significantly different, and
/// which is maximal: no longer run of that kind contains it. Each bar is returned as its
/// group indices in `order`; bars are sorted by their first position (and so also by
/// their last). Groups in no bar are significantly different from both neighbours.
///
/// # Errors
/// [`StatsError::NotAPermutation`] if `order` is not a permutation of `0..k`,
/// [`StatsError::PValueShape`], [`StatsError::InvalidPValue`] for a NaN or a value
/// outside [0, 1], [`StatsError::InvalidAlpha`] unless `0 < alpha < 1`.
pub fn contiguous_cliques(
    order: &[usize],
    p_values: &[f64],
    alpha: f64,
) -> Result<Vec<Vec<usize>>, StatsError> {
    let k = order.len();
    check_alpha(alpha)?;
    let mut seen = vec![false; k];
    for &g in order {
        match seen.get_mut(g) {
            Some(s) if !*s => *s = true,
            _ => return Err(StatsError::NotAPermutation { k }),
        }
    }
    if p_values.len() != k * k {
        return Err(StatsError::PValueShape {
            k,
            len: p_values.len(),
        });
    }
    if let Some(at) = p_values.iter().position(|p| !(0.0..=1.0).contains(p)) {
        return Err(StatsError::InvalidPValue {
            row: at / k,
            col: at % k,
            value: p_values[at],
        });
    }
    let together =
        |a: usize, b: usize| p_values[a * k + b] >= alpha && p_values[b * k + a] >= alpha;

    // end(s): the largest e such that order[s..e] is pairwise not different. It never
    // decreases with s (a sub-run of a valid run is valid), so the run from s is
    // contained in another exactly when end(s) == end(s - 1).
    let mut cliques = Vec::new();
    let mut end = 0;
    let mut previous_end = 0;
    for s in 0..k {
        end = end.max(s + 1);
        while end < k && (s..end).all(|i| together(order[i], order[end])) {
            end += 1;
        }
        if end - s >= 2 && end > previous_end {
            cliques.push(order[s..end].to_vec());
        }
        previous_end = end;
    }
    Ok(cliques)
}

fn check_alpha(alpha: f64) -> Result<(), StatsError> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(StatsError::InvalidAlpha { alpha })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A symmetric `k x k` matrix with 1 on the diagonal and `off(i, j)` elsewhere.
    fn matrix(k: usize, off: impl Fn(usize, usize) -> f64) -> Vec<f64> {
        let mut p = vec![1.0; k * k];
        for i in 0..k {
            for j in 0..k {
                if i != j {
                    p[i * k + j] = off(i.min(j), i.max(j));
                }
            }
        }
        p
    }

    #[test]
    fn all_different_gives_no_bar() {
        let p = matrix(4, |_, _| 0.01);
        assert!(
            contiguous_cliques(&[2, 0, 3, 1], &p, 0.05)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn all_equal_gives_one_bar() {
        let p = matrix(4, |_, _| 0.5);
        assert_eq!(
            contiguous_cliques(&[2, 0, 3, 1], &p, 0.05).unwrap(),
            vec![vec![2, 0, 3, 1]]
        );
        // alpha itself counts as not significant.
        let p = matrix(3, |_, _| 0.05);
        assert_eq!(contiguous_cliques(&[0, 1, 2], &p, 0.05).unwrap().len(), 1);
    }

    #[test]
    fn thesis_table_a3() {
        // OL1, OSi, Sg3, Cus, LSA, 20S, Ran (thesis Table A.3).
        #[rustfmt::skip]
        let p = [
            1.0,   0.031, 0.85,  0.162, 0.473, 0.006, 0.0,
            0.031, 1.0,   0.045, 0.045, 0.031, 0.14,  0.571,
            0.85,  0.045, 1.0,   0.385, 0.678, 0.054, 0.002,
            0.162, 0.045, 0.385, 1.0,   0.571, 0.076, 0.001,
            0.473, 0.031, 0.678, 0.571, 1.0,   0.031, 0.0,
            0.006, 0.14,  0.054, 0.076, 0.031, 1.0,   0.006,
            0.0,   0.571, 0.002, 0.001, 0.0,   0.006, 1.0,
        ];
        let (ol1, osi, sg3, cus, lsa, s20, ran) = (0, 1, 2, 3, 4, 5, 6);
        // An order of the means consistent with Figure 6.6(a).
        let order = [ol1, lsa, sg3, cus, s20, osi, ran];
        // The four groups the thesis names below Table A.3.
        assert_eq!(
            contiguous_cliques(&order, &p, 0.05).unwrap(),
            vec![
                vec![ol1, lsa, sg3, cus],
                vec![sg3, cus, s20],
                vec![s20, osi],
                vec![osi, ran],
            ]
        );
    }

    #[test]
    fn overlapping_and_non_contiguous_runs() {
        // Order 0..5; pairs (0,1), (1,2), (0,2) together, (2,3), (3,4) together.
        let close = [(0, 1), (1, 2), (0, 2), (2, 3), (3, 4), (1, 4)];
        let p = matrix(5, |i, j| if close.contains(&(i, j)) { 0.3 } else { 0.001 });
        // (1, 4) is not significantly different but not contiguous: no bar.
        assert_eq!(
            contiguous_cliques(&[0, 1, 2, 3, 4], &p, 0.05).unwrap(),
            vec![vec![0, 1, 2], vec![2, 3], vec![3, 4]]
        );
        // A run contained in a later start is never reported twice.
        let p = matrix(3, |i, j| if (i, j) == (0, 2) { 0.001 } else { 0.3 });
        assert_eq!(
            contiguous_cliques(&[0, 1, 2], &p, 0.05).unwrap(),
            vec![vec![0, 1], vec![1, 2]]
        );
    }

    #[test]
    fn ties_in_means_are_ordered_by_label() {
        let labels = ["b", "a", "c", "d"];
        let means = [1.0, 1.0, 2.0, 1.0];
        assert_eq!(order_by_mean(&labels, &means), vec![2, 1, 0, 3]);
        // The same groups in another input order give the same labelled order.
        let labels2 = ["d", "c", "b", "a"];
        let means2 = [1.0, 2.0, 1.0, 1.0];
        let named =
            |l: &[&str], o: Vec<usize>| o.iter().map(|&i| l[i].to_owned()).collect::<Vec<String>>();
        assert_eq!(
            named(&labels, order_by_mean(&labels, &means)),
            named(&labels2, order_by_mean(&labels2, &means2))
        );
    }

    #[test]
    fn from_samples() {
        let groups = [
            ("low", vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]),
            ("solved", vec![10.0; 8]),
            ("also solved", vec![10.0; 8]),
            ("mid", vec![7.5, 8.0, 8.5, 9.0, 9.5, 10.0, 10.5, 11.0]),
        ];
        let cd = critical_difference(&groups, &CriticalDifferenceParams::default()).unwrap();
        assert_eq!(cd.means, vec![3.5, 10.0, 10.0, 9.25]);
        assert_eq!(cd.order, vec![2, 1, 3, 0]);
        let k = 4;
        assert_eq!(cd.p_values[k + 2], 1.0);
        for i in 0..k {
            assert_eq!(cd.p_values[i * k + i], 1.0);
            for j in 0..k {
                assert_eq!(cd.p_values[i * k + j], cd.p_values[j * k + i]);
            }
        }
        let p_mid = mann_whitney_u(&groups[1].1, &groups[3].1, MannWhitneyOptions::default())
            .unwrap()
            .p;
        assert_eq!(cd.p_values[k + 3], p_mid);
        assert!(cd.p_values[3] < 0.05);
        assert_eq!(cd.cliques, vec![vec![2, 1, 3]]);
    }

    #[test]
    fn rejects_bad_inputs() {
        let params = CriticalDifferenceParams::default();
        let one = [("a", vec![1.0])];
        assert_eq!(
            critical_difference(&one, &params),
            Err(StatsError::TooFewGroups { groups: 1 })
        );
        let dup = [("a", vec![1.0]), ("b", vec![2.0]), ("a", vec![3.0])];
        assert!(matches!(
            critical_difference(&dup, &params),
            Err(StatsError::DuplicateLabel {
                first: 0,
                second: 2,
                ..
            })
        ));
        let empty = [("a", vec![1.0]), ("b", vec![])];
        assert_eq!(
            critical_difference(&empty, &params),
            Err(StatsError::EmptySample { sample: 1 })
        );
        let nan = [("a", vec![1.0]), ("b", vec![2.0, f64::NAN])];
        assert_eq!(
            critical_difference(&nan, &params),
            Err(StatsError::NotANumber {
                sample: 1,
                position: 1
            })
        );
        let inf = [("a", vec![f64::INFINITY]), ("b", vec![2.0])];
        assert_eq!(
            critical_difference(&inf, &params),
            Err(StatsError::Infinite {
                sample: 0,
                position: 0
            })
        );
        let bad_alpha = CriticalDifferenceParams {
            alpha: 0.0,
            ..params
        };
        assert!(matches!(
            critical_difference(&dup[..2], &bad_alpha),
            Err(StatsError::InvalidAlpha { .. })
        ));
        let p = matrix(2, |_, _| 0.5);
        assert_eq!(
            contiguous_cliques(&[0, 0], &p, 0.05),
            Err(StatsError::NotAPermutation { k: 2 })
        );
        assert_eq!(
            contiguous_cliques(&[0, 2], &p, 0.05),
            Err(StatsError::NotAPermutation { k: 2 })
        );
        assert_eq!(
            contiguous_cliques(&[0, 1, 2], &p, 0.05),
            Err(StatsError::PValueShape { k: 3, len: 4 })
        );
        assert!(matches!(
            contiguous_cliques(&[0, 1], &[1.0, f64::NAN, 0.5, 1.0], 0.05),
            Err(StatsError::InvalidPValue { row: 0, col: 1, .. })
        ));
    }

    /// All maximal contiguous runs, by brute force over every (start, end).
    fn brute_force(order: &[usize], p: &[f64], alpha: f64) -> Vec<Vec<usize>> {
        let k = order.len();
        let ok = |s: usize, e: usize| {
            (s..e).all(|i| {
                (s..e).all(|j| {
                    let (a, b) = (order[i], order[j]);
                    p[a * k + b] >= alpha && p[b * k + a] >= alpha
                })
            })
        };
        let runs: Vec<(usize, usize)> = (0..k)
            .flat_map(|s| (s + 2..=k).map(move |e| (s, e)))
            .filter(|&(s, e)| ok(s, e))
            .collect();
        runs.iter()
            .filter(|&&(s, e)| {
                !runs
                    .iter()
                    .any(|&(s2, e2)| (s2, e2) != (s, e) && s2 <= s && e <= e2)
            })
            .map(|&(s, e)| order[s..e].to_vec())
            .collect()
    }

    proptest! {
        #[test]
        fn cliques_match_brute_force(
            k in 1usize..8,
            cells in prop::collection::vec(prop::bool::weighted(0.6), 64),
            shuffle in prop::collection::vec(0usize..64, 8),
        ) {
            let p = matrix(k, |i, j| if cells[i * 8 + j] { 0.5 } else { 0.01 });
            let mut order: Vec<usize> = (0..k).collect();
            for (i, &r) in shuffle.iter().take(k).enumerate() {
                order.swap(i, r % k);
            }
            let got = contiguous_cliques(&order, &p, 0.05).unwrap();
            prop_assert_eq!(&got, &brute_force(&order, &p, 0.05));
            for w in got.windows(2) {
                let pos = |g: usize| order.iter().position(|&o| o == g);
                prop_assert!(pos(w[0][0]) < pos(w[1][0]));
            }
        }
    }
}
