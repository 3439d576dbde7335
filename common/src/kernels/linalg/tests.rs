use super::column_sums::column_sums_kernel;
use super::copy::copy_rows_kernel;
use super::*;
use crate::kernels::dispatch::Isa;
use crate::kernels::dispatch::with_isa_cap;
use crate::kernels::elementwise::{TANH_TINY, exp_in_place, tanh, tanh_kernel};
use crate::kernels::gemm::Op;
use crate::kernels::gemm::gemm;
use rand::Rng;

#[test]
fn exp_is_within_two_ulp_of_libm_and_handles_the_edges() {
    let mut rng = rand::rng();
    let mut xs: Vec<f64> = (0..20_000)
        .map(|_| rng.random_range(-708.0..708.0))
        .collect();
    xs.extend((0..20_000).map(|_| rng.random_range(-1.0..1.0)));
    xs.extend([
        0.0,
        -0.0,
        1e-300,
        -1e-300,
        708.0,
        -708.0,
        0.5 * std::f64::consts::LN_2,
    ]);
    let mut ys = xs.clone();
    exp_in_place(&mut ys);
    for (&x, &y) in xs.iter().zip(&ys) {
        let want = x.exp();
        assert!(
            (y - want).abs() <= 4.5e-16 * want,
            "exp({x}) = {y}, libm {want}"
        );
    }
    // Outside the range (and NaN): libm's values, and the inside ones unchanged.
    let mut edge = vec![
        -1.0,
        -745.0,
        -800.0,
        709.5,
        1000.0,
        f64::NEG_INFINITY,
        f64::NAN,
    ];
    exp_in_place(&mut edge);
    let mut one = [-1.0];
    exp_in_place(&mut one);
    assert_eq!(edge[0], one[0]);
    assert_eq!(edge[1], (-745.0f64).exp());
    assert_eq!(edge[2], 0.0);
    assert_eq!(edge[3], 709.5f64.exp());
    assert_eq!(edge[4], f64::INFINITY);
    assert_eq!(edge[5], 0.0);
    assert!(edge[6].is_nan());
}

fn naive(m: usize, k: usize, n: usize, a: &[f32], op_a: Op, b: &[f32], op_b: Op) -> Vec<f64> {
    let at = |i: usize, p: usize| match op_a {
        Op::N => a[i * k + p],
        Op::T => a[p * m + i],
    };
    let bt = |p: usize, j: usize| match op_b {
        Op::N => b[p * n + j],
        Op::T => b[j * k + p],
    };
    let mut c = vec![0.0f64; m * n];
    for i in 0..m {
        for j in 0..n {
            c[i * n + j] = (0..k)
                .map(|p| f64::from(at(i, p)) * f64::from(bt(p, j)))
                .sum();
        }
    }
    c
}

#[test]
fn all_transpositions_match_the_definition() {
    let mut rng = crate::seed::rng(3);
    for &(m, k, n) in &[
        (1, 1, 1),
        (3, 5, 2),
        (17, 9, 33),
        (64, 37, 64),
        (256, 2, 16),
    ] {
        let a: Vec<f32> = (0..m * k).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..k * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        for op_a in [Op::N, Op::T] {
            for op_b in [Op::N, Op::T] {
                let want = naive(m, k, n, &a, op_a, &b, op_b);
                let mut c = vec![1.0f32; m * n];
                gemm(m, k, n, 2.0, &a, op_a, &b, op_b, 0.5, &mut c);
                for (got, w) in c.iter().zip(&want) {
                    let w = 2.0 * w + 0.5;
                    assert!((f64::from(*got) - w).abs() < 1e-4 * (1.0 + w.abs()));
                }
            }
        }
    }
}

#[test]
fn empty_inner_dimension_scales_c() {
    let mut c = vec![2.0f32; 4];
    gemm(2, 0, 2, 1.0, &[], Op::N, &[], Op::N, 0.5, &mut c);
    assert_eq!(c, vec![1.0; 4]);
    gemm(2, 0, 2, 1.0, &[], Op::N, &[], Op::N, 0.0, &mut c);
    assert_eq!(c, vec![0.0; 4]);
}

/// A strided operand filled with `fill` outside its `rows x cols` values.
fn strided(rows: usize, cols: usize, ld: usize, fill: f32, rng: &mut impl Rng) -> Vec<f32> {
    let mut v = vec![fill; rows.max(1) * ld];
    for r in 0..rows {
        for c in 0..cols {
            v[r * ld + c] = rng.random_range(-1.0..1.0);
        }
    }
    v
}

/// The documented order of operations, one element at a time, in `f32`.
fn sequential(p: &Product<'_>) -> Vec<f32> {
    let mut c = vec![0.0f32; p.m * p.n];
    for i in 0..p.m {
        for j in 0..p.n {
            assert!(p.init.is_none(), "sequential: no init");
            let mut acc = p.bias.map_or(0.0, |b| b[j]);
            for q in 0..p.k {
                let a = match p.op_a {
                    Op::N => p.a[i * p.lda + q],
                    Op::T => p.a[q * p.lda + i],
                };
                acc = a.mul_add(p.b[q * p.ldb + j], acc);
            }
            let acc = if p.relu { relu(acc) } else { acc };
            c[i * p.n + j] = match p.mask {
                Some(mask) if mask[i * MASK_LD + j] > 0.0 => acc,
                Some(_) => 0.0,
                None => acc,
            };
        }
    }
    c
}

/// A product over `k1 + k2` rows of `b` equals, bit for bit, the product over the
/// first `k1` continued by one over the last `k2` with the first's output as `init`
/// (the split the learner uses for the critic's input), on every level.
#[test]
fn init_continues_a_product_bit_for_bit() {
    let mut rng = crate::seed::rng(12);
    for (m, k1, k2, n) in [
        (256, 2, 2, 16),
        (37, 29, 8, 64),
        (17, 3, 5, 1),
        (33, 16, 1, 8),
    ] {
        for op_a in [Op::N, Op::T] {
            let k = k1 + k2;
            let ldb = padded(n);
            let b = strided(k, n, ldb, f32::NAN, &mut rng);
            let bias = strided(1, n, ldb, f32::NAN, &mut rng);
            // `a` as the whole `m x k` operand and as its two column ranges.
            let full: Vec<f32> = strided(m, k, k, 0.0, &mut rng);
            let col = |i: usize, q: usize| full[i * k + q];
            let layout = |q0: usize, kk: usize| -> (Vec<f32>, usize) {
                match op_a {
                    Op::N => ((0..m * kk).map(|x| col(x / kk, q0 + x % kk)).collect(), kk),
                    Op::T => ((0..kk * m).map(|x| col(x % m, q0 + x / m)).collect(), m),
                }
            };
            let (a_all, lda_all) = layout(0, k);
            let (a1, lda1) = layout(0, k1);
            let (a2, lda2) = layout(k1, k2);
            #[allow(clippy::too_many_arguments)]
            fn run(
                (m, n, op_a, ldb): (usize, usize, Op, usize),
                a: &[f32],
                lda: usize,
                k: usize,
                b: &[f32],
                init: Option<&[f32]>,
                bias: Option<&[f32]>,
                relu: bool,
            ) -> Vec<f32> {
                let mut c = vec![0.0f32; m * n];
                let p = Product {
                    m,
                    k,
                    n,
                    a,
                    lda,
                    op_a,
                    b,
                    ldb,
                    bias,
                    init,
                    relu,
                    mask: None,
                    sums: false,
                };
                product(&p, &mut c, n);
                c
            }
            let shape = (m, n, op_a, ldb);
            for isa in Isa::available() {
                with_isa_cap(isa, || {
                    let want = run(shape, &a_all, lda_all, k, &b, None, Some(&bias), true);
                    let first = run(shape, &a1, lda1, k1, &b, None, Some(&bias), false);
                    let rest = &b[k1 * ldb..];
                    let got = run(shape, &a2, lda2, k2, rest, Some(&first), None, true);
                    assert!(
                        got.iter()
                            .zip(&want)
                            .all(|(x, y)| x.to_bits() == y.to_bits()),
                        "{isa:?} m={m} k1={k1} k2={k2} n={n} {op_a:?}"
                    );
                });
            }
        }
    }
}

/// Row stride of the masks of the tests (and of their outputs).
const MASK_LD: usize = 66;

/// Against an f64 reference and, bit for bit, against the sequential `f32` order, on
/// every SIMD level of this CPU, for ragged shapes, both layouts of `a`, padding full
/// of NaN (which must not leak) and output strides wider than `n` (whose extra
/// columns must stay untouched).
#[test]
fn products_match_the_definition_bit_for_bit_on_every_level() {
    let mut rng = crate::seed::rng(11);
    let ms = [1, 2, 3, 5, 7, 8, 9, 16, 17, 33];
    let ks = [0, 1, 2, 3, 5, 16, 37, 64];
    let ns = [1, 2, 4, 8, 15, 16, 17, 37, 64];
    let mut cases = 0;
    for &m in &ms {
        for &k in &ks {
            for &n in &ns {
                for op_a in [Op::N, Op::T] {
                    let variant = cases % 5;
                    cases += 1;
                    let pad = if variant % 2 == 0 { 0 } else { 3 };
                    let a = match op_a {
                        Op::N => strided(m, k, k + pad, f32::NAN, &mut rng),
                        Op::T => strided(k, m, padded(m) + pad, f32::NAN, &mut rng),
                    };
                    let lda = match op_a {
                        Op::N => k + pad,
                        Op::T => padded(m) + pad,
                    };
                    // Trim the storage to exactly what the shape needs.
                    let a_len = match op_a {
                        Op::N => (m - 1) * lda + k,
                        Op::T => k * lda,
                    };
                    let a = &a[..a_len.max(if k == 0 { 0 } else { 1 })];
                    let ldb = padded(n) + if variant < 2 { 0 } else { NR };
                    let b = strided(k, n, ldb, f32::NAN, &mut rng);
                    let b = &b[..k * ldb];
                    let mut bias = strided(1, n, padded(n), f32::NAN, &mut rng);
                    bias.truncate(padded(n));
                    // Both signs, zeros and NaN; laid out with the output's stride.
                    let mask: Vec<f32> = (0..m * MASK_LD)
                        .map(|i| [1.0, -1.0, 0.0, f32::NAN, 0.5][i % 5])
                        .collect();
                    let p = Product {
                        m,
                        k,
                        n,
                        a,
                        lda,
                        op_a,
                        b,
                        ldb,
                        bias: (variant != 1).then_some(&bias[..]),
                        init: None,
                        relu: variant == 2 || variant == 4,
                        mask: (variant >= 3).then_some(&mask[..]),
                        sums: op_a == Op::T && (variant == 1 || variant == 3),
                    };
                    let want = sequential(&p);
                    // Output stride wider than n (the extra columns must stay
                    // untouched); masked products use the masks' stride.
                    let ldc = if p.mask.is_some() { MASK_LD } else { n + 2 };
                    // The column sums of `b`, in order.
                    let sums: Vec<f32> = (0..n)
                        .map(|j| (0..k).fold(0.0f32, |s, q| s + b[q * ldb + j]))
                        .collect();
                    for isa in Isa::available() {
                        let mut c = vec![7.0f32; (m + 1) * ldc];
                        product_on(isa, &p, &mut c, ldc);
                        let row_m = &c[m * ldc..m * ldc + n];
                        if p.sums {
                            assert!(
                                row_m
                                    .iter()
                                    .zip(&sums)
                                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                                "{isa:?} sums m={m} k={k} n={n} {op_a:?}"
                            );
                        } else {
                            assert!(row_m.iter().all(|&v| v == 7.0), "row m written");
                        }
                        for i in 0..m {
                            for j in 0..n {
                                let (got, w) = (c[i * ldc + j], want[i * n + j]);
                                assert_eq!(
                                    got.to_bits(),
                                    w.to_bits(),
                                    "{isa:?} m={m} k={k} n={n} {op_a:?} variant {variant} at ({i},{j})"
                                );
                            }
                            assert!(c[i * ldc + n..i * ldc + ldc].iter().all(|&v| v == 7.0));
                        }
                    }
                    // And the f64 definition (bias and ReLU included).
                    for i in 0..m {
                        for j in 0..n {
                            let (mut dot, mut mag) = (0.0f64, 0.0f64);
                            for q in 0..k {
                                let av = match op_a {
                                    Op::N => a[i * lda + q],
                                    Op::T => a[q * lda + i],
                                };
                                let t = f64::from(av) * f64::from(b[q * ldb + j]);
                                dot += t;
                                mag += t.abs();
                            }
                            if let Some(bias) = p.bias {
                                dot += f64::from(bias[j]);
                                mag += f64::from(bias[j]).abs();
                            }
                            if p.relu {
                                dot = dot.max(0.0);
                            }
                            // Masked out where the mask is not positive (or NaN).
                            if p.mask.is_some_and(|mask| {
                                mask[i * MASK_LD + j].partial_cmp(&0.0)
                                    != Some(std::cmp::Ordering::Greater)
                            }) {
                                dot = 0.0;
                            }
                            let got = f64::from(want[i * n + j]);
                            let tol = (k as f64 + 2.0) * f64::from(f32::EPSILON) * mag + 1e-30;
                            assert!(
                                (got - dot).abs() <= tol,
                                "m={m} k={k} n={n}: {got} vs {dot}"
                            );
                        }
                    }
                }
            }
        }
    }
}

/// The learner's shapes (batch 256 through 29/37 -> 64 -> 64 -> 8/1), on every level.
#[test]
fn learner_shapes_agree_on_every_level() {
    let mut rng = crate::seed::rng(12);
    for &(m, k, n, op_a) in &[
        (256, 37, 64, Op::N),
        (256, 64, 64, Op::N),
        (256, 64, 1, Op::N),
        (64, 256, 64, Op::T),
        (29, 256, 64, Op::T),
        (256, 64, 37, Op::N),
    ] {
        let lda = match op_a {
            Op::N => k,
            Op::T => padded(m),
        };
        let rows = if op_a == Op::N { m } else { k };
        let a = strided(rows, if op_a == Op::N { k } else { m }, lda, 0.0, &mut rng);
        let b = strided(k, n, padded(n), 0.0, &mut rng);
        let bias = strided(1, n, padded(n), 0.0, &mut rng);
        let p = Product {
            m,
            k,
            n,
            a: &a,
            lda,
            op_a,
            b: &b,
            ldb: padded(n),
            bias: Some(&bias),
            init: None,
            relu: true,
            mask: None,
            sums: false,
        };
        let want = sequential(&p);
        for isa in Isa::available() {
            let mut c = vec![0.0f32; m * n];
            product_on(isa, &p, &mut c, n);
            assert!(
                c.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{isa:?} {m}x{k}x{n}"
            );
        }
    }
}

#[test]
fn element_wise_kernels_agree_on_every_level() {
    let mut rng = crate::seed::rng(13);
    let x: Vec<f32> = (0..1003).map(|_| rng.random_range(-3.0..3.0)).collect();
    let tanh_ref: Vec<f32> = x.iter().map(|&v| tanh(v)).collect();
    let (rows, n, ld) = (17, 37, 48);
    let mat = strided(rows, n, ld, f32::NAN, &mut rng);
    let sums_ref: Vec<f32> = (0..n)
        .map(|j| (0..rows).fold(0.0f32, |s, i| s + mat[i * ld + j]))
        .collect();
    for isa in Isa::available() {
        let mut t = x.clone();
        tanh_kernel(isa, &mut t);
        assert!(
            t.iter()
                .zip(&tanh_ref)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{isa:?}"
        );
        let mut s = vec![0.0f32; n];
        column_sums_kernel(isa, &mat, ld, rows, &mut s);
        assert!(
            s.iter()
                .zip(&sums_ref)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{isa:?}"
        );
    }
}

/// Narrow row copies: the `n` values of every row arrive, nothing outside the
/// destination slice or (for a compact destination) outside its rows is touched.
#[test]
fn narrow_row_copies_move_every_row() {
    let mut rng = crate::seed::rng(14);
    for &n in &[1, 2, 3, 8, 15, 16, 17, 29, 37, 64] {
        for &rows in &[1, 2, 7, 33] {
            for (src_ld, dst_ld) in [
                (n, padded(n)),
                (padded(n), n),
                (n, n),
                (padded(n) + 5, n + 1),
            ] {
                let src: Vec<f32> = (0..(rows - 1) * src_ld + n)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let len = (rows - 1) * dst_ld + n;
                for isa in Isa::available() {
                    let mut dst = vec![f32::NAN; len + 3];
                    copy_rows_kernel(isa, &src, src_ld, &mut dst[..len], dst_ld, n, rows);
                    for r in 0..rows {
                        assert_eq!(
                            dst[r * dst_ld..r * dst_ld + n],
                            src[r * src_ld..r * src_ld + n]
                        );
                    }
                    assert!(
                        dst[len..].iter().all(|v| v.is_nan()),
                        "wrote past the slice"
                    );
                }
            }
        }
    }
}

/// Distance in units in the last place between two finite `f32` of the same sign.
fn ulps(a: f32, b: f32) -> u32 {
    let key = |x: f32| {
        let bits = x.to_bits() as i64;
        if bits < 0x8000_0000 {
            bits
        } else {
            0x8000_0000 - bits
        }
    };
    (key(a) - key(b)).unsigned_abs() as u32
}

/// Against `libm::tanhf` (which the rollout policy uses) and against the `f64`
/// `libm::tanh` rounded to `f32`, on a dense sweep of bit patterns of the whole range
/// and the edge cases.
#[test]
fn tanh_is_within_an_ulp_of_the_rounded_truth_and_close_to_libm() {
    let (mut worst_libm, mut worst_truth) = (0u32, 0u32);
    // Every 61st positive bit pattern up to +inf (excluded), and its negation.
    let mut bits = 0u32;
    while bits < 0x7f80_0000 {
        for x in [f32::from_bits(bits), -f32::from_bits(bits)] {
            let got = tanh(x);
            let truth = libm::tanh(f64::from(x)) as f32;
            worst_truth = worst_truth.max(ulps(got, truth));
            worst_libm = worst_libm.max(ulps(got, libm::tanhf(x)));
            assert_eq!(got.is_sign_negative(), x.is_sign_negative(), "{x}");
        }
        bits += 61;
    }
    assert!(
        worst_truth <= 1,
        "{worst_truth} ulp from the rounded f64 tanh"
    );
    assert!(worst_libm <= 3, "{worst_libm} ulp from libm::tanhf");
    // Dense around the branch points of both implementations.
    for centre in [TANH_TINY, 0.2554, 0.5493, 1.0, 9.0, 10.0, 20.0] {
        let c = centre.to_bits();
        for b in c - 2000..c + 2000 {
            let x = f32::from_bits(b);
            assert!(ulps(tanh(x), libm::tanh(f64::from(x)) as f32) <= 1, "{x}");
            assert!(ulps(tanh(x), libm::tanhf(x)) <= 3, "{x}");
        }
    }
    assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
    assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
    let sub = f32::from_bits(1);
    assert_eq!(tanh(sub), sub);
    assert_eq!(tanh(-sub), -sub);
    assert_eq!(tanh(f32::MIN_POSITIVE), f32::MIN_POSITIVE);
    assert_eq!(tanh(f32::INFINITY), 1.0);
    assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
    assert_eq!(tanh(f32::MAX), 1.0);
    assert_eq!(tanh(-1e30), -1.0);
    assert_eq!(tanh(25.0), 1.0);
    assert!(tanh(f32::NAN).is_nan());
    assert!(tanh(-f32::NAN).is_nan());
}
