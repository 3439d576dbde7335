//! Convex hull of a planar point set (Andrew's monotone chain, exact orientations).

use std::cmp::Ordering;

use crate::analysis::AnalysisError;

/// The convex hull of `points`: its vertices counter-clockwise from the lowest-leftmost
/// (smallest `x`, then smallest `y`), without duplicates or collinear points.
///
/// A hull of one point is that point and a hull of collinear points is the two
/// endpoints of their segment. Turns are decided by exact orientation predicates
/// ([`orientation`]), so the hull is exact for the given coordinates; `-0.0` is taken as
/// `0.0`. Fails on an empty set or a NaN or infinite coordinate.
pub fn convex_hull(points: &[[f64; 2]]) -> Result<Vec<[f64; 2]>, AnalysisError> {
    hull_of(points, "points", "the point set")
}

/// [`convex_hull`], with the names `set` and `what` for the errors.
pub(super) fn hull_of(
    points: &[[f64; 2]],
    set: &'static str,
    what: &'static str,
) -> Result<Vec<[f64; 2]>, AnalysisError> {
    if points.is_empty() {
        return Err(AnalysisError::TooFewPoints {
            what,
            got: 0,
            min: 1,
        });
    }
    let mut sorted = Vec::with_capacity(points.len());
    for (index, &[x, y]) in points.iter().enumerate() {
        if !(x.is_finite() && y.is_finite()) {
            return Err(AnalysisError::NonFinitePoint { set, index, x, y });
        }
        // `+ 0.0` turns -0.0 into 0.0, so `total_cmp` agrees with `==`.
        sorted.push([x + 0.0, y + 0.0]);
    }
    sorted.sort_by(|p, q| p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])));
    sorted.dedup();
    if sorted.len() <= 2 {
        return Ok(sorted);
    }
    let mut lower: Vec<[f64; 2]> = Vec::new();
    for &p in &sorted {
        while lower.len() >= 2
            && orientation(lower[lower.len() - 2], lower[lower.len() - 1], p) != Ordering::Greater
        {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<[f64; 2]> = Vec::new();
    for &p in sorted.iter().rev() {
        while upper.len() >= 2
            && orientation(upper[upper.len() - 2], upper[upper.len() - 1], p) != Ordering::Greater
        {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.append(&mut upper);
    Ok(lower)
}

/// The exact sign of the turn `a → b → c`: `Greater` counter-clockwise, `Less`
/// clockwise, `Equal` collinear (Shewchuk's adaptive `orient2d`, from `robust`).
///
/// Exact for every finite input whose intermediate products neither overflow nor
/// underflow, which holds for coordinates of magnitude between about `1e-100` and
/// `1e100`, or zero.
pub fn orientation(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Ordering {
    let coord = |p: [f64; 2]| robust::Coord { x: p[0], y: p[1] };
    let det = robust::orient2d(coord(a), coord(b), coord(c));
    det.partial_cmp(&0.0).unwrap_or(Ordering::Equal)
}
