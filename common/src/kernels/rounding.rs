//! Rounding `f64` bounds outward to `f32`: the nearest `f32` on the safe side.
//!
//! An `f32` value `v` computed as `x as f32` from an `f64` value `x <= b` satisfies
//! `v <= at_least(b)`, and for `x >= b`, `v >= at_most(b)`, since rounding is monotone;
//! and means of values in such bounds stay in them (see
//! [`crate::evaluation_bounds`]).

/// The smallest `f32` that is at least `x` (`+inf` above `f32::MAX`, NaN for NaN).
pub fn at_least(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) < x { y.next_up() } else { y }
}

/// The largest `f32` that is at most `x` (`-inf` below `f32::MIN`, NaN for NaN).
pub fn at_most(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) > x { y.next_down() } else { y }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_outward() {
        for x in [0.1f64, -0.1, 1.0 / 3.0, 2.4 + 1e-12, -7.2, 1e-40, 0.0, -0.0] {
            let (lo, hi) = (at_most(x), at_least(x));
            assert!(f64::from(lo) <= x && x <= f64::from(hi), "{x}");
            assert!(hi == lo || hi == lo.next_up(), "{x}: {lo} {hi}");
        }
        assert_eq!(at_least(1.0), 1.0);
        assert_eq!(at_most(1.0), 1.0);
        assert_eq!(at_least(1e300), f32::INFINITY);
        assert_eq!(at_most(1e300), f32::MAX);
        assert_eq!(at_most(-1e300), f32::NEG_INFINITY);
        assert_eq!(at_least(f64::NEG_INFINITY), f32::NEG_INFINITY);
        assert!(at_least(f64::NAN).is_nan());
    }
}
