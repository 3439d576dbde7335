//! Unit tests of the hull separation test.

use super::*;
use proptest::collection::vec;
use proptest::prelude::*;

fn disjoint(a: &[[f64; 2]], b: &[[f64; 2]]) -> bool {
    let forward = hulls_disjoint(a, b).unwrap();
    assert_eq!(
        forward,
        hulls_disjoint(b, a).unwrap(),
        "asymmetric: {a:?} {b:?}"
    );
    forward
}

fn square(x: f64, y: f64, side: f64) -> Vec<[f64; 2]> {
    vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]]
}

#[test]
fn hull_of_a_square_with_inner_and_edge_points() {
    let mut points = square(0.0, 0.0, 2.0);
    points.extend([[1.0, 1.0], [1.0, 0.0], [2.0, 1.0], [0.5, 1.5], [0.0, 0.0]]);
    points.reverse();
    let hull = convex_hull(&points).unwrap();
    assert_eq!(hull, vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]);
}

#[test]
fn hulls_of_degenerate_sets() {
    assert_eq!(convex_hull(&[[1.0, 2.0]]).unwrap(), vec![[1.0, 2.0]]);
    assert_eq!(
        convex_hull(&[[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]]).unwrap(),
        vec![[1.0, 2.0]]
    );
    assert_eq!(
        convex_hull(&[[0.0, 0.0], [-0.0, -0.0]]).unwrap(),
        vec![[0.0, 0.0]]
    );
    let line = [[2.0, 2.0], [0.0, 0.0], [1.0, 1.0], [3.0, 3.0], [1.0, 1.0]];
    assert_eq!(convex_hull(&line).unwrap(), vec![[0.0, 0.0], [3.0, 3.0]]);
    let vertical = [[0.0, 5.0], [0.0, -1.0], [0.0, 2.0]];
    assert_eq!(
        convex_hull(&vertical).unwrap(),
        vec![[0.0, -1.0], [0.0, 5.0]]
    );
    assert_eq!(
        convex_hull(&[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]).unwrap(),
        vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    );
}

#[test]
fn orientation_is_exact() {
    use std::cmp::Ordering::*;
    assert_eq!(orientation([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]), Greater);
    assert_eq!(orientation([0.0, 0.0], [0.0, 1.0], [1.0, 0.0]), Less);
    // 0.1 + 0.2 != 0.3, yet these three points lie exactly on y = x.
    assert_eq!(orientation([0.1, 0.1], [0.3, 0.3], [0.7, 0.7]), Equal);
    // Kettner et al.'s near-collinear triple: a plain f64 cross product rounds to 0.
    let (q, r) = ([12.0, 12.0], [24.0, 24.0]);
    let above = [0.5, f64::from_bits(0.5f64.to_bits() + 1)];
    let naive = (q[0] - above[0]) * (r[1] - above[1]) - (q[1] - above[1]) * (r[0] - above[0]);
    assert_eq!(naive, 0.0);
    assert_eq!(orientation(above, q, r), Greater);
    let right = [f64::from_bits(0.5f64.to_bits() + 1), 0.5];
    assert_eq!(orientation(right, q, r), Less);
    assert_eq!(orientation([0.5, 0.5], q, r), Equal);
}

#[test]
fn clearly_disjoint_sets_are_separated() {
    assert!(disjoint(&square(0.0, 0.0, 1.0), &square(3.0, 0.5, 1.0)));
    assert!(disjoint(&square(0.0, 0.0, 1.0), &square(1.5, 1.5, 1.0)));
    let triangle = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]];
    assert!(disjoint(&triangle, &[[2.1, 2.1], [5.0, 5.0], [6.0, 2.5]]));
}

#[test]
fn touching_hulls_are_not_separated() {
    // A shared vertex.
    assert!(!disjoint(&square(0.0, 0.0, 1.0), &square(1.0, 1.0, 1.0)));
    // A vertex on an edge.
    let triangle = [[2.0, 0.5], [3.0, 0.0], [3.0, 1.0]];
    assert!(!disjoint(&square(0.0, 0.0, 2.0), &triangle));
    // Collinear edges that overlap.
    assert!(!disjoint(&square(0.0, 0.0, 2.0), &square(2.0, 1.0, 2.0)));
    // A vertex on the hypotenuse, away from any grid point.
    let hypotenuse = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    assert!(!disjoint(
        &hypotenuse,
        &[[0.25, 0.75], [1.0, 1.0], [2.0, 0.5]]
    ));
    let just_past = [[0.25, f64::from_bits(0.75f64.to_bits() + 1)], [1.0, 1.0]];
    assert!(disjoint(&hypotenuse, &just_past));
}

#[test]
fn nested_hulls_are_not_separated() {
    assert!(!disjoint(&square(0.0, 0.0, 10.0), &square(2.0, 2.0, 1.0)));
    assert!(!disjoint(&square(0.0, 0.0, 10.0), &[[5.0, 5.0]]));
    assert!(!disjoint(
        &square(0.0, 0.0, 10.0),
        &[[1.0, 1.0], [9.0, 2.0]]
    ));
    assert!(!disjoint(&square(0.0, 0.0, 1.0), &square(0.0, 0.0, 1.0)));
}

#[test]
fn interleaved_crosses_are_not_separated() {
    // Two thin rectangles crossing like a plus sign: no vertex in the other hull.
    let horizontal = [[-3.0, -0.5], [3.0, -0.5], [3.0, 0.5], [-3.0, 0.5]];
    let vertical = [[-0.5, -3.0], [0.5, -3.0], [0.5, 3.0], [-0.5, 3.0]];
    assert!(!disjoint(&horizontal, &vertical));
    // Two crossing segments, and interleaved points of two diagonals.
    assert!(!disjoint(
        &[[-1.0, 0.0], [1.0, 0.0]],
        &[[0.0, -1.0], [0.0, 1.0]]
    ));
    let a = [[0.0, 0.0], [2.0, 2.0], [4.0, 4.0]];
    let b = [[0.0, 4.0], [1.0, 3.0], [4.0, 0.0]];
    assert!(!disjoint(&a, &b));
    // A segment through a triangle with both ends outside.
    let triangle = [[0.0, 0.0], [2.0, 0.0], [1.0, 2.0]];
    assert!(!disjoint(&triangle, &[[-1.0, 1.0], [3.0, 1.0]]));
    assert!(disjoint(&triangle, &[[-1.0, 2.5], [3.0, 2.5]]));
}

#[test]
fn collinear_sets_on_one_line() {
    let on_x = |xs: &[f64]| xs.iter().map(|&x| [x, 2.0 * x + 1.0]).collect::<Vec<_>>();
    // Overlapping, disjoint, touching end to end, nested.
    assert!(!disjoint(&on_x(&[0.0, 2.0]), &on_x(&[1.0, 3.0])));
    assert!(disjoint(&on_x(&[0.0, 1.0]), &on_x(&[2.0, 3.0])));
    assert!(!disjoint(&on_x(&[0.0, 1.0]), &on_x(&[1.0, 2.0])));
    assert!(!disjoint(&on_x(&[0.0, 5.0, 2.0]), &on_x(&[1.0, 2.0])));
    // A single point on the segment, past its end, and off its line.
    assert!(!disjoint(&on_x(&[0.0, 4.0]), &on_x(&[3.0])));
    assert!(disjoint(&on_x(&[0.0, 4.0]), &on_x(&[4.5])));
    assert!(disjoint(&on_x(&[0.0, 4.0]), &[[1.0, 0.0]]));
}

#[test]
fn parallel_and_skew_segments() {
    assert!(disjoint(
        &[[0.0, 0.0], [5.0, 0.0]],
        &[[0.0, 1.0], [5.0, 1.0]]
    ));
    assert!(disjoint(
        &[[0.0, 0.0], [0.0, 5.0]],
        &[[1.0, 0.0], [1.0, 5.0]]
    ));
    // Skew segments whose lines cross outside both.
    assert!(disjoint(
        &[[0.0, 0.0], [1.0, 0.0]],
        &[[2.0, -1.0], [3.0, 1.0]]
    ));
    // A T junction: one end on the other segment.
    assert!(!disjoint(
        &[[0.0, 0.0], [2.0, 0.0]],
        &[[1.0, 0.0], [1.0, 3.0]]
    ));
}

#[test]
fn single_points_and_duplicates() {
    assert!(!disjoint(&[[1.0, 2.0]], &[[1.0, 2.0]]));
    assert!(!disjoint(&[[0.0, 0.0]], &[[-0.0, -0.0]]));
    assert!(disjoint(&[[1.0, 2.0]], &[[1.0, 2.000_000_000_000_001]]));
    let a = [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]];
    assert!(!disjoint(&a, &[[1.0, 1.0], [1.0, 1.0]]));
    assert!(disjoint(&a, &[[2.0, 1.0], [2.0, 1.0]]));
    let square_twice: Vec<[f64; 2]> = square(0.0, 0.0, 1.0).repeat(3);
    assert!(!disjoint(&square_twice, &[[1.0, 0.5]]));
    assert!(disjoint(&square_twice, &[[1.0, 1.5], [1.0, 1.5]]));
}

#[test]
fn bad_inputs_are_named() {
    let good = [[0.0, 0.0]];
    assert_eq!(
        hulls_disjoint(&[], &good).unwrap_err(),
        AnalysisError::TooFewPoints {
            what: "point set a",
            got: 0,
            min: 1
        }
    );
    assert_eq!(
        hulls_disjoint(&good, &[]).unwrap_err(),
        AnalysisError::TooFewPoints {
            what: "point set b",
            got: 0,
            min: 1
        }
    );
    let e = hulls_disjoint(&good, &[[0.0, 1.0], [f64::NAN, 0.0]]).unwrap_err();
    assert!(
        matches!(e, AnalysisError::NonFinitePoint { set: "b", index: 1, x, y: 0.0 } if x.is_nan()),
        "{e}"
    );
    assert_eq!(
        hulls_disjoint(&[[0.0, f64::INFINITY]], &good).unwrap_err(),
        AnalysisError::NonFinitePoint {
            set: "a",
            index: 0,
            x: 0.0,
            y: f64::INFINITY
        }
    );
    assert!(
        hulls_disjoint(&[[0.0, 0.0], [1.0, f64::NEG_INFINITY]], &good)
            .unwrap_err()
            .to_string()
            .contains("point 1 of set a")
    );
    assert!(matches!(
        convex_hull(&[]),
        Err(AnalysisError::TooFewPoints {
            what: "the point set",
            ..
        })
    ));
}

/// Whether the origin lies in the closed convex hull of the integer points `s`, by
/// Carathéodory: in some triangle, segment or point of `s` (exact in `i64`).
fn origin_in_hull(s: &[[i64; 2]]) -> bool {
    let cross = |o: [i64; 2], p: [i64; 2], q: [i64; 2]| {
        (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])
    };
    let zero = [0, 0];
    let on = |p: [i64; 2], q: [i64; 2]| {
        cross(p, q, zero) == 0
            && p[0].min(q[0]) <= 0
            && 0 <= p[0].max(q[0])
            && p[1].min(q[1]) <= 0
            && 0 <= p[1].max(q[1])
    };
    let m = s.len();
    for i in 0..m {
        if s[i] == zero {
            return true;
        }
        for j in i + 1..m {
            if on(s[i], s[j]) {
                return true;
            }
            for k in j + 1..m {
                let (p, q, r) = (s[i], s[j], s[k]);
                if cross(p, q, r) == 0 {
                    continue;
                }
                let sides = [cross(p, q, zero), cross(q, r, zero), cross(r, p, zero)];
                if sides.iter().all(|&v| v >= 0) || sides.iter().all(|&v| v <= 0) {
                    return true;
                }
            }
        }
    }
    false
}

fn grid_points(max: usize) -> impl Strategy<Value = Vec<[i64; 2]>> {
    vec([-6i64..=6, -6i64..=6], 1..=max)
}

fn floats(p: &[[i64; 2]]) -> Vec<[f64; 2]> {
    p.iter().map(|&[x, y]| [x as f64, y as f64]).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// On small integer grids (many touching and collinear cases) the answer is that
    /// of an independent oracle: the hulls meet iff 0 ∈ conv(B − A).
    #[test]
    fn agrees_with_the_minkowski_difference_oracle(a in grid_points(5), b in grid_points(5)) {
        let difference: Vec<[i64; 2]> = b
            .iter()
            .flat_map(|q| a.iter().map(move |p| [q[0] - p[0], q[1] - p[1]]))
            .collect();
        let separated = hulls_disjoint(&floats(&a), &floats(&b)).unwrap();
        prop_assert_eq!(separated, !origin_in_hull(&difference));
    }

    #[test]
    fn symmetric_and_invariant_under_translation_and_swapping_axes(
        a in grid_points(6),
        b in grid_points(6),
        dx in -1000i64..=1000,
        dy in -1000i64..=1000,
    ) {
        let (fa, fb) = (floats(&a), floats(&b));
        let answer = hulls_disjoint(&fa, &fb).unwrap();
        prop_assert_eq!(answer, hulls_disjoint(&fb, &fa).unwrap());
        let shift = |p: &[[f64; 2]]| {
            p.iter().map(|&[x, y]| [x + dx as f64, y + dy as f64]).collect::<Vec<_>>()
        };
        prop_assert_eq!(answer, hulls_disjoint(&shift(&fa), &shift(&fb)).unwrap());
        let swap = |p: &[[f64; 2]]| p.iter().map(|&[x, y]| [y, x]).collect::<Vec<_>>();
        prop_assert_eq!(answer, hulls_disjoint(&swap(&fa), &swap(&fb)).unwrap());
    }

    #[test]
    fn sets_on_either_side_of_the_y_axis_are_separated(
        a in vec([-1e3f64..-1e-3, -1e3f64..1e3], 1..12),
        b in vec([1e-3f64..1e3, -1e3f64..1e3], 1..12),
    ) {
        prop_assert!(hulls_disjoint(&a, &b).unwrap());
        prop_assert!(hulls_disjoint(&b, &a).unwrap());
    }

    #[test]
    fn sets_sharing_a_point_are_not_separated(
        mut a in vec([-1e3f64..1e3, -1e3f64..1e3], 0..10),
        mut b in vec([-1e3f64..1e3, -1e3f64..1e3], 0..10),
        shared in [-1e3f64..1e3, -1e3f64..1e3],
        at in 0usize..10,
    ) {
        a.insert(at.min(a.len()), shared);
        b.insert(at.min(b.len()), shared);
        prop_assert!(!hulls_disjoint(&a, &b).unwrap());
    }

    #[test]
    fn hull_is_convex_and_holds_every_point(points in vec([-1e3f64..1e3, -1e3f64..1e3], 1..30)) {
        let hull = convex_hull(&points).unwrap();
        prop_assert!(hull.iter().all(|v| points.contains(v)));
        if hull.len() >= 3 {
            for i in 0..hull.len() {
                let (p, q, r) = (hull[i], hull[(i + 1) % hull.len()], hull[(i + 2) % hull.len()]);
                prop_assert_eq!(orientation(p, q, r), Ordering::Greater);
            }
        }
        for &p in &points {
            prop_assert!(contains(&hull, p), "{:?} outside {:?}", p, hull);
        }
    }
}
