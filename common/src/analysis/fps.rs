//! Greedy farthest point sampling (thesis Section 6.4.2, Algorithm 7): from a start,
//! repeatedly add the point farthest from the points chosen so far.

use super::AnalysisError;

/// The result of [`farthest_point_sampling`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fps {
    /// Chosen indices in the order they were chosen, the start first.
    pub order: Vec<usize>,
    /// `radii[t]`: the distance from `order[t]` to the nearest of `order[..t]` when it
    /// was chosen (the covering radius of the first `t` points); `None` for the start.
    pub radii: Vec<Option<f64>>,
}

/// Greedy farthest point sampling of `size` of the `n` points whose distances `dist(i,
/// j)` gives, from `start`: each step adds the point whose distance to the nearest chosen
/// point is largest, ties going to the lowest index (so the order is a function of the
/// distances alone). `size` is clamped to `n`.
///
/// `dist` must be symmetric, non-negative and finite; it is called `O(n · size)` times.
pub fn farthest_point_sampling(
    n: usize,
    size: usize,
    start: usize,
    mut dist: impl FnMut(usize, usize) -> f64,
) -> Result<Fps, AnalysisError> {
    if n == 0 {
        return Err(AnalysisError::Empty { what: "point set" });
    }
    if start >= n {
        return Err(AnalysisError::IndexOutOfRange {
            what: "start",
            index: start,
            len: n,
        });
    }
    let size = size.min(n);
    let mut chosen = vec![false; n];
    // Distance of every point to its nearest chosen point.
    let mut nearest = vec![f64::INFINITY; n];
    let mut order = Vec::with_capacity(size);
    let mut radii = Vec::with_capacity(size);
    let mut next = start;
    let mut radius = None;
    while order.len() < size {
        chosen[next] = true;
        order.push(next);
        radii.push(radius);
        for (j, near) in nearest.iter_mut().enumerate() {
            if chosen[j] {
                continue;
            }
            let d = dist(next, j);
            if !d.is_finite() {
                return Err(AnalysisError::NonFiniteEntry {
                    i: next,
                    j,
                    value: d,
                });
            }
            if d < 0.0 {
                return Err(AnalysisError::NegativeEntry {
                    i: next,
                    j,
                    value: d,
                });
            }
            *near = near.min(d);
        }
        // The farthest unchosen point; strict `>` keeps the lowest index on ties.
        let mut best: Option<(usize, f64)> = None;
        for (j, &near) in nearest.iter().enumerate() {
            if !chosen[j] && best.is_none_or(|(_, b)| near > b) {
                best = Some((j, near));
            }
        }
        match best {
            Some((j, near)) => {
                next = j;
                radius = Some(near);
            }
            None => break,
        }
    }
    Ok(Fps { order, radii })
}

/// [`farthest_point_sampling`] of points (rows of equal length) under the Euclidean
/// distance.
pub fn farthest_point_sampling_of_points(
    points: &[Vec<f64>],
    size: usize,
    start: usize,
) -> Result<Fps, AnalysisError> {
    let dim = points.first().map_or(0, Vec::len);
    for (row, p) in points.iter().enumerate() {
        if p.len() != dim {
            return Err(AnalysisError::RaggedRows {
                row,
                len: p.len(),
                expected: dim,
            });
        }
        if let Some(col) = p.iter().position(|v| !v.is_finite()) {
            return Err(AnalysisError::NonFinite {
                what: "point coordinate",
                row,
                col,
                value: p[col],
            });
        }
    }
    farthest_point_sampling(points.len(), size, start, |i, j| {
        euclidean(&points[i], &points[j])
    })
}

/// The Euclidean distance of two points of equal dimension.
pub fn euclidean(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Case {
        kind: String,
        points: Vec<Vec<f64>>,
        order: Vec<usize>,
        radii: Vec<Option<f64>>,
    }

    #[derive(Deserialize)]
    struct Fixture {
        cases: Vec<Case>,
    }

    #[test]
    fn matches_the_reference_order_and_radii() {
        let text = include_str!("../../tests/fixtures/fps.json");
        let fixture: Fixture = serde_json::from_str(text).unwrap();
        assert!(!fixture.cases.is_empty());
        for case in &fixture.cases {
            let n = case.points.len();
            let fps = farthest_point_sampling_of_points(&case.points, n, 0).unwrap();
            assert_eq!(fps.order, case.order, "{}", case.kind);
            assert_eq!(fps.radii.len(), case.radii.len());
            for (t, (got, want)) in fps.radii.iter().zip(&case.radii).enumerate() {
                match (got, want) {
                    (None, None) => {}
                    (Some(g), Some(w)) => {
                        assert!((g - w).abs() <= 1e-12 * w.max(1.0), "{} {t}", case.kind)
                    }
                    _ => panic!("{} radius {t}: {got:?} vs {want:?}", case.kind),
                }
            }
            // A prefix is the sample of that size.
            let k = n / 2;
            let short = farthest_point_sampling_of_points(&case.points, k, 0).unwrap();
            assert_eq!(short.order, case.order[..k]);
        }
    }

    #[test]
    fn radii_never_increase_and_the_order_is_a_permutation() {
        let points: Vec<Vec<f64>> = (0..40)
            .map(|i| {
                let t = f64::from(i);
                vec![(t * 0.37).sin() * 3.0, (t * 1.3).cos(), t % 7.0]
            })
            .collect();
        for start in [0, 5, 39] {
            let fps = farthest_point_sampling_of_points(&points, 100, start).unwrap();
            assert_eq!(fps.order[0], start);
            let mut sorted = fps.order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..40).collect::<Vec<_>>());
            let radii: Vec<f64> = fps.radii.iter().skip(1).map(|r| r.unwrap()).collect();
            assert!(radii.windows(2).all(|w| w[1] <= w[0]), "{radii:?}");
        }
    }

    #[test]
    fn bad_input_is_refused_with_what_is_wrong() {
        let e = farthest_point_sampling(0, 3, 0, |_, _| 0.0).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let e = farthest_point_sampling(3, 3, 3, |_, _| 0.0).unwrap_err();
        assert!(e.to_string().contains("start"), "{e}");
        let e = farthest_point_sampling(3, 3, 0, |_, _| f64::NAN).unwrap_err();
        assert!(e.to_string().contains("NaN"), "{e}");
        let e = farthest_point_sampling_of_points(&[vec![0.0, 1.0], vec![2.0]], 2, 0).unwrap_err();
        assert!(e.to_string().contains("row 1"), "{e}");
    }
}
