//! Deterministic element-wise kernels: `exp` of `f64` and `tanh` of `f32` in separately
//! rounded operations, the same bits on every machine and SIMD width.

use crate::kernels::dispatch::{Isa, multiversion};

/// `tanh` of every element, in place (see [`tanh`]).
pub fn tanh_in_place(xs: &mut [f32]) {
    tanh_kernel(Isa::detect(), xs);
}

multiversion! {
    pub(crate) fn tanh_kernel(xs: &mut [f32]) {
        all => {
            for x in xs.iter_mut() {
                *x = tanh(*x);
            }
        }
    }
}

/// `exp` of every element, in place, deterministically (the same bits on every
/// machine and SIMD width): for `|x| <= 708`, Cody-Waite reduction to
/// `|r| <= ln 2 / 2` and a degree-13 Taylor polynomial in separately rounded
/// operations, within 2 ulp of the true value; other inputs (subnormal or infinite
/// results, NaN) go through `f64::exp`. Vectorised unless some input is outside.
pub fn exp_in_place(xs: &mut [f64]) {
    exp_kernel(Isa::detect(), xs);
}

/// The inputs [`exp_in_place`] computes itself: `|x| <= EXP_RANGE`.
const EXP_RANGE: f64 = 708.0;

multiversion! {
    fn exp_kernel(xs: &mut [f64]) {
        all => {
            let inside = |v: f64| (-EXP_RANGE..=EXP_RANGE).contains(&v);
            if xs.iter().all(|&v| inside(v)) {
                for x in xs.iter_mut() {
                    *x = exp_core(*x);
                }
            } else {
                for x in xs.iter_mut() {
                    *x = if inside(*x) { exp_core(*x) } else { x.exp() };
                }
            }
        }
    }
}

/// `exp(y)` for `|y| <= EXP_RANGE` (see [`exp_in_place`]).
#[inline(always)]
fn exp_core(y: f64) -> f64 {
    let (kf, r) = reduce_ln2(y);
    // Taylor to r^13 for |r| <= 0.347: truncation below 1e-17 relative.
    let e = exp_taylor::<13>(r);
    // |n| <= 1022 here.
    e * pow2_of_reduced(kf)
}

/// `1 / j!` for `j = 0..=13`.
const INV_FACTORIALS: [f64; 14] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// The Taylor polynomial of `exp` of degree `D` (at most 13) at `r`, by Horner's scheme.
#[inline(always)]
fn exp_taylor<const D: usize>(r: f64) -> f64 {
    let mut e = INV_FACTORIALS[D];
    for &c in INV_FACTORIALS[..D].iter().rev() {
        e = e * r + c;
    }
    e
}

/// Cody-Waite reduction `y = n ln 2 + r`, `|r| <= ln 2 / 2` (up to rounding): returns
/// `kf`, which holds `n` in its low mantissa bits, and `r`.
#[inline(always)]
fn reduce_ln2(y: f64) -> (f64, f64) {
    let kf = y * std::f64::consts::LOG2_E + ROUND_MAGIC;
    let n = kf - ROUND_MAGIC;
    (kf, (y - n * LN2_HI) - n * LN2_LO)
}

/// `2^n` from the bits of the `kf` of [`reduce_ln2`], for `|n| <= 1022`.
#[inline(always)]
fn pow2_of_reduced(kf: f64) -> f64 {
    let n_bits = kf.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    f64::from_bits(n_bits.wrapping_add(1023) << 52)
}

/// `ln 2` split for Cody-Waite reduction: `LN2_HI` has 21 trailing zero bits, so
/// `n * LN2_HI` is exact for the `|n| <= 64` used here (fdlibm's constants).
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// `1.5 * 2^52`: adding it rounds an `f64` of magnitude below `2^51` to an integer,
/// which then sits in the low mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// Below this `tanh(x)` rounds to `x` in `f32` (`x^3 / 3 < ulp(x) / 2`).
pub(crate) const TANH_TINY: f32 = 1.0 / 4096.0;

/// A deterministic `tanh` for `f32`, evaluated in `f64` with separately rounded basic
/// operations only (so it gives the same bits on every machine and SIMD width, and
/// vectorises): `sign(x) * (1 - 2 / (exp(2|x|) + 1))`, with `exp` by Cody-Waite range
/// reduction and a degree-11 Taylor polynomial; `x` itself for `|x| < 2^-12`.
///
/// The `f64` result has a relative error below `1e-12` before its final rounding, so
/// the value is the correctly rounded `tanh` or one ulp from it. `tanh(±0) = ±0`,
/// `tanh(±inf) = ±1`, NaN stays NaN.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let ax = x.abs();
    let y = 2.0 * f64::from(ax);
    // tanh(20) is 1 in f32 already; the clamp keeps NaN (the comparison is false).
    let y = if y > 40.0 { 40.0 } else { y };
    let (kf, r) = reduce_ln2(y);
    // exp(r) for |r| <= 0.35: Taylor to r^11 (truncation below 1e-14 relative).
    let e = exp_taylor::<11>(r);
    // n in 0..=58 here.
    let e = e * pow2_of_reduced(kf);
    let t = (1.0 - 2.0 / (e + 1.0)) as f32;
    let t = f32::copysign(t, x);
    if ax < TANH_TINY { x } else { t }
}
