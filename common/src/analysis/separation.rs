//! Are the convex hulls of two planar point sets disjoint? (thesis Section 4.3.2: two
//! groups of policies are separated in an MDS map when their hulls do not meet).
//!
//! [`hulls_disjoint`] treats the hulls as closed sets: hulls that touch (a shared
//! point, a vertex on an edge, overlapping collinear edges) or nest are *not*
//! separated. For compact convex sets this is the same as asking for a line with one
//! set strictly on each side (the separating hyperplane theorem).
//!
//! The test is exact: both hulls are built by [`convex_hull`] and compared with
//! orientation predicates ([`orientation`], Shewchuk's adaptive arithmetic) and
//! coordinate comparisons only, so the answer is the one for the given `f64`
//! coordinates, with no tolerance. The one caveat is overflow or underflow inside the
//! predicates, for coordinates of magnitude above about `1e100` or below `1e-100`
//! (zero is fine).
//!
//! Two closed convex hulls meet iff a vertex of one lies in the other or an edge of one
//! meets an edge of the other (a point hull has no edge, a segment hull one): if they
//! meet and no edges do, one boundary lies inside the other hull, and with it that
//! boundary's vertices. The cost is `O(h_a · h_b)` in the hull sizes, after the
//! `O(n log n)` hull construction.

mod hull;

use std::cmp::Ordering;

pub use hull::{convex_hull, orientation};

use crate::analysis::AnalysisError;

/// Whether the closed convex hulls of `a` and `b` are disjoint (see the module doc).
///
/// Degenerate hulls (single points, duplicates, collinear sets) are handled. Fails on
/// an empty set or a NaN or infinite coordinate.
pub fn hulls_disjoint(a: &[[f64; 2]], b: &[[f64; 2]]) -> Result<bool, AnalysisError> {
    let ha = hull::hull_of(a, "a", "point set a")?;
    let hb = hull::hull_of(b, "b", "point set b")?;
    Ok(!hulls_meet(&ha, &hb))
}

/// Whether two hulls from [`convex_hull`] share a point.
fn hulls_meet(p: &[[f64; 2]], q: &[[f64; 2]]) -> bool {
    p.iter().any(|&v| contains(q, v))
        || q.iter().any(|&v| contains(p, v))
        || edges(p).any(|(a, b)| edges(q).any(|(c, d)| segments_meet(a, b, c, d)))
}

/// The edges of a hull: none for a point, one for a segment, the cycle of a polygon.
fn edges(h: &[[f64; 2]]) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
    let count = match h.len() {
        0 | 1 => 0,
        2 => 1,
        m => m,
    };
    (0..count).map(move |i| (h[i], h[(i + 1) % h.len()]))
}

/// Whether the closed hull `h` (counter-clockwise) holds `p`.
fn contains(h: &[[f64; 2]], p: [f64; 2]) -> bool {
    match h.len() {
        0 => false,
        1 => h[0] == p,
        2 => on_segment(h[0], h[1], p),
        _ => edges(h).all(|(a, b)| orientation(a, b, p) != Ordering::Less),
    }
}

/// Whether `p` lies on the closed segment `[a, b]`.
fn on_segment(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    orientation(a, b, p) == Ordering::Equal && in_box(a, b, p)
}

/// Whether `p` lies in the axis-aligned box spanned by `a` and `b`.
fn in_box(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    (0..2).all(|c| a[c].min(b[c]) <= p[c] && p[c] <= a[c].max(b[c]))
}

/// Whether the closed segments `[a, b]` and `[c, d]` share a point.
fn segments_meet(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let (o1, o2) = (orientation(a, b, c), orientation(a, b, d));
    let (o3, o4) = (orientation(c, d, a), orientation(c, d, b));
    let opposite = |x: Ordering, y: Ordering| x != Ordering::Equal && y == x.reverse();
    if opposite(o1, o2) && opposite(o3, o4) {
        return true;
    }
    (o1 == Ordering::Equal && in_box(a, b, c))
        || (o2 == Ordering::Equal && in_box(a, b, d))
        || (o3 == Ordering::Equal && in_box(c, d, a))
        || (o4 == Ordering::Equal && in_box(c, d, b))
}

#[cfg(test)]
mod tests;
