//! Unit tests of metric MDS, against scikit-learn 1.9.1 (`tests/fixtures/mds.json`).

use super::*;
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    about: String,
    versions: Versions,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Versions {
    sklearn: String,
}

#[derive(Deserialize)]
struct Case {
    kind: String,
    n: usize,
    #[serde(rename = "D")]
    d: Vec<Vec<f64>>,
    n_init_4: Reference,
    n_init_32: Reference,
}

#[derive(Deserialize)]
struct Reference {
    embedding: Vec<Vec<f64>>,
    normalised_stress: f64,
    sklearn_stress_: f64,
}

fn fixture() -> Fixture {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mds.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {path}: {e}"));
    let fixture: Fixture =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {path}: {e}"));
    assert!(
        fixture.about.contains("metric_mds=True"),
        "{}",
        fixture.about
    );
    assert!(fixture.about.contains("init='random'"), "{}", fixture.about);
    assert_eq!(fixture.versions.sklearn, "1.9.1");
    fixture
}

fn matrix(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Euclidean distances of the rows of `x` (`n × k`, row-major).
fn euclidean(points: &[Vec<f64>]) -> DMatrix<f64> {
    let n = points.len();
    DMatrix::from_fn(n, n, |i, j| {
        points[i]
            .iter()
            .zip(&points[j])
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    })
}

/// Points of a fixed pseudo-random cloud in `k` dimensions.
fn cloud(n: usize, k: usize, salt: u64) -> Vec<Vec<f64>> {
    let mut rng = crate::seed::rng(salt);
    (0..n)
        .map(|_| (0..k).map(|_| 4.0 * rng.random::<f64>() - 2.0).collect())
        .collect()
}

/// Direct Σ_{i<j} (‖z_i − z_j‖ − d_ij)², written independently of the module.
fn direct_raw(d: &DMatrix<f64>, z: &DMatrix<f64>) -> f64 {
    let n = d.nrows();
    let mut s = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            let dist = (z.row(i) - z.row(j)).norm();
            s += (dist - d[(i, j)]).powi(2);
        }
    }
    s
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn stress_of_the_reference_embeddings_matches_the_fixture() {
    for case in fixture().cases {
        assert_eq!(case.d.len(), case.n);
        let d = matrix(&case.d);
        for (name, reference) in [("n_init_4", &case.n_init_4), ("n_init_32", &case.n_init_32)] {
            let z = matrix(&reference.embedding);
            let s = stress(&d, &z).unwrap();
            let (kind, raw) = (&case.kind, s.raw);
            assert!(
                relative(raw, reference.sklearn_stress_) < 1e-12,
                "{kind} {name}: {raw}"
            );
            assert!(relative(raw, direct_raw(&d, &z)) < 1e-12, "{kind} {name}");
            let normalized = s.normalized;
            assert!(
                relative(normalized, reference.normalised_stress) < 1e-12,
                "{kind} {name}: {normalized} vs {}",
                reference.normalised_stress
            );
            assert_eq!(s.stress1, normalized.sqrt());
        }
    }
}

#[test]
fn smacof_is_as_good_as_scikit_learn_with_four_starts() {
    for case in fixture().cases {
        let d = matrix(&case.d);
        for seed in [0, 1, 2] {
            let options = MdsOptions {
                seed,
                ..MdsOptions::default()
            };
            let m = mds(&d, &options).unwrap();
            let (kind, ours) = (&case.kind, m.normalized_stress);
            let reference = case.n_init_4.normalised_stress;
            assert!(
                ours <= reference + 1e-3,
                "{kind} seed {seed}: {ours} > {reference} + 1e-3"
            );
            assert!(ours >= 0.0 && m.iterations >= 2 && m.iterations <= 300);
            assert!(m.best_init < 4);
            assert_eq!(m.embedding.shape(), (case.n, 2));
        }
    }
}

/// Over many seeds, four starts land within the tolerance most of the time (the rest
/// are local minima that scikit-learn's own four starts can meet as well), and 32
/// starts match scikit-learn's 32.
#[test]
fn four_starts_are_usually_and_thirty_two_always_as_good() {
    for case in fixture().cases {
        let d = matrix(&case.d);
        let bound = case.n_init_4.normalised_stress + 1e-3;
        let worse = (100..140)
            .filter(|&seed| {
                let options = MdsOptions {
                    seed,
                    ..MdsOptions::default()
                };
                mds(&d, &options).unwrap().normalized_stress > bound
            })
            .count();
        assert!(
            worse <= 10,
            "{}: {worse} of 40 seeds above {bound}",
            case.kind
        );
        let options = MdsOptions {
            n_init: 32,
            ..MdsOptions::default()
        };
        let ours = mds(&d, &options).unwrap().normalized_stress;
        let reference = case.n_init_32.normalised_stress;
        assert!(
            ours <= reference + 1e-5,
            "{}: {ours} vs {reference}",
            case.kind
        );
    }
}

/// With the classical start beside the four random ones, every seed lands within the
/// tolerance of scikit-learn's four starts (what `elites analyze mds` runs).
#[test]
fn four_random_starts_and_the_classical_one_are_as_good_for_every_seed() {
    for case in fixture().cases {
        let d = matrix(&case.d);
        let bound = case.n_init_4.normalised_stress + 1e-3;
        let worse: Vec<u64> = (0..60)
            .filter(|&seed| {
                let options = MdsOptions {
                    seed,
                    init: MdsInit::RandomAndClassical,
                    ..MdsOptions::default()
                };
                let m = mds(&d, &options).unwrap();
                let random = mds(
                    &d,
                    &MdsOptions {
                        init: MdsInit::Random,
                        ..options
                    },
                )
                .unwrap();
                assert!(m.normalized_stress <= random.normalized_stress);
                m.normalized_stress > bound
            })
            .collect();
        assert!(
            worse.is_empty(),
            "{}: seeds {worse:?} above {bound}",
            case.kind
        );
    }
}

/// One run from a fixed start gives what a line-by-line pure-Python transcription of
/// scikit-learn 1.9's `_smacof_single` (metric, `eps=1e-6`) gives from the same start.
#[test]
fn one_run_follows_the_scikit_learn_loop() {
    let case = &fixture().cases[2];
    assert_eq!(case.kind, "random_sym");
    let d = DistanceMatrix::from_dmatrix(&matrix(&case.d)).unwrap();
    let start = random_start(0, 0, case.n * 2);
    assert_eq!(start[0], 0.4596698574348945);
    let run = smacof_single(&d, start, 2, &MdsOptions::default());
    assert_eq!(run.iterations, 31);
    assert!(
        relative(run.stress, 1.2933348628238934) < 1e-12,
        "{}",
        run.stress
    );
    assert!((run.x[0] - -0.3312566714856574).abs() < 1e-12);
    assert!((run.x[3] - -0.39101597628708074).abs() < 1e-12);
}

#[test]
fn result_fields_agree_with_a_direct_computation() {
    let case = &fixture().cases[2];
    let d = matrix(&case.d);
    let m = mds(&d, &MdsOptions::default()).unwrap();
    let raw = direct_raw(&d, &m.embedding);
    assert!(relative(m.stress, raw) < 1e-12);
    let mut denominator = 0.0;
    for i in 0..case.n {
        for j in i + 1..case.n {
            denominator += case.d[i][j] * case.d[i][j];
        }
    }
    assert!(relative(m.normalized_stress, raw / denominator) < 1e-12);
    assert_eq!(m.stress1, m.normalized_stress.sqrt());
    assert_eq!(m.band(), StressBand::of(m.normalized_stress));
    assert_eq!(m.stress1_band(), StressBand::of(m.stress1));
    let points = m.points_2d().unwrap();
    assert_eq!(points.len(), case.n);
    assert_eq!(points[3], [m.embedding[(3, 0)], m.embedding[(3, 1)]]);
}

#[test]
fn the_best_run_has_the_lowest_stress() {
    let case = &fixture().cases[0];
    let d = matrix(&case.d);
    let options = MdsOptions {
        n_init: 6,
        seed: 9,
        ..MdsOptions::default()
    };
    let best = mds(&d, &options).unwrap();
    for r in 0..options.n_init {
        let x = random_start(options.seed, r, case.n * 2);
        let checked = DistanceMatrix::from_dmatrix(&d).unwrap();
        let run = smacof_single(&checked, x, 2, &options);
        assert!(best.stress <= run.stress, "run {r}");
        if r == best.best_init {
            assert_eq!(best.stress, run.stress);
            assert_eq!(best.iterations, run.iterations);
        }
    }
}

#[test]
fn exactly_embeddable_dissimilarities_reach_zero_stress() {
    let points = cloud(12, 2, 3);
    let d = euclidean(&points);
    // From random starts SMACOF creeps towards zero and `eps` stops it a little short.
    let m = mds(&d, &MdsOptions::default()).unwrap();
    assert!(m.normalized_stress < 1e-5, "{}", m.normalized_stress);
    let classical = classical_mds(&d, 2).unwrap();
    let s = stress(&d, &classical).unwrap();
    assert!(s.normalized < 1e-24, "{}", s.normalized);
    let from_classical = mds(
        &d,
        &MdsOptions {
            init: MdsInit::Classical,
            ..MdsOptions::default()
        },
    )
    .unwrap();
    assert!(from_classical.normalized_stress < 1e-24);
    assert_eq!(from_classical.best_init, 0);
}

#[test]
fn classical_mds_recovers_every_dimension() {
    let points = cloud(9, 3, 4);
    let d = euclidean(&points);
    let z = classical_mds(&d, 3).unwrap();
    assert_eq!(z.shape(), (9, 3));
    assert!(stress(&d, &z).unwrap().normalized < 1e-24);
    // In two dimensions some stress is left, and SMACOF from there does not add any.
    let two = stress(&d, &classical_mds(&d, 2).unwrap())
        .unwrap()
        .normalized;
    let refined = mds(
        &d,
        &MdsOptions {
            init: MdsInit::Classical,
            ..MdsOptions::default()
        },
    )
    .unwrap();
    assert!(two > 1e-6 && refined.normalized_stress <= two);
    assert!(matches!(
        classical_mds(&d, 10),
        Err(AnalysisError::BadParameter {
            name: "n_components",
            ..
        })
    ));
}

#[test]
fn stress_is_invariant_under_permutation() {
    let case = &fixture().cases[1];
    let n = case.n;
    let d = matrix(&case.d);
    let z = matrix(&case.n_init_4.embedding);
    let perm: Vec<usize> = (0..n).map(|i| (7 * i + 3) % n).collect();
    let pd = DMatrix::from_fn(n, n, |i, j| d[(perm[i], perm[j])]);
    let pz = DMatrix::from_fn(n, 2, |i, c| z[(perm[i], c)]);
    let (s, ps) = (stress(&d, &z).unwrap(), stress(&pd, &pz).unwrap());
    assert!(relative(ps.raw, s.raw) < 1e-12 && relative(ps.normalized, s.normalized) < 1e-12);
    // Classical MDS is equivariant, so its stress is too.
    let c = stress(&d, &classical_mds(&d, 2).unwrap()).unwrap();
    let pc = stress(&pd, &classical_mds(&pd, 2).unwrap()).unwrap();
    assert!(relative(pc.raw, c.raw) < 1e-9);
    // Random starts are not permuted with the points, but an embeddable matrix reaches
    // zero either way.
    let points = cloud(10, 2, 5);
    let e = euclidean(&points);
    let pe = DMatrix::from_fn(10, 10, |i, j| e[((3 * i + 1) % 10, (3 * j + 1) % 10)]);
    for m in [&e, &pe] {
        assert!(mds(m, &MdsOptions::default()).unwrap().normalized_stress < 1e-5);
    }
}

#[test]
fn results_are_deterministic_whatever_the_thread_count() {
    let case = &fixture().cases[0];
    let d = matrix(&case.d);
    let options = MdsOptions {
        n_init: 5,
        seed: 77,
        ..MdsOptions::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| mds(&d, &options).unwrap())
    };
    let (one, two) = (run(1), run(2));
    let again = mds(&d, &options).unwrap();
    for other in [&two, &again] {
        assert_eq!(one.best_init, other.best_init);
        assert_eq!(one.iterations, other.iterations);
        assert_eq!(one.stress.to_bits(), other.stress.to_bits());
        let bits = |m: &Mds| m.embedding.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&one), bits(other));
    }
    let other_seed = mds(
        &d,
        &MdsOptions {
            seed: 78,
            ..options
        },
    )
    .unwrap();
    assert_ne!(one.embedding, other_seed.embedding);
}

#[test]
fn random_starts_are_uniform_and_independent_per_run() {
    let a = random_start(5, 0, 1000);
    let b = random_start(5, 1, 1000);
    assert!(a.iter().all(|v| (0.0..1.0).contains(v)));
    assert_ne!(a, b);
    assert_eq!(a, random_start(5, 0, 1000));
    assert_eq!(&random_start(5, 0, 10)[..], &a[..10]);
    let mean = a.iter().sum::<f64>() / 1000.0;
    assert!((mean - 0.5).abs() < 0.05, "{mean}");
}

#[test]
fn small_and_degenerate_inputs() {
    // One point: at the origin, zero stress.
    let one = mds(&DMatrix::zeros(1, 1), &MdsOptions::default()).unwrap();
    assert_eq!(one.embedding, DMatrix::zeros(1, 2));
    assert_eq!(
        (one.stress, one.normalized_stress, one.stress1),
        (0.0, 0.0, 0.0)
    );
    assert_eq!(one.band(), StressBand::Perfect);
    // Two points: one Guttman transform places them at the right distance.
    let two = mds(
        &DMatrix::from_row_slice(2, 2, &[0.0, 3.0, 3.0, 0.0]),
        &MdsOptions::default(),
    )
    .unwrap();
    assert!(two.normalized_stress < 1e-24);
    let gap = (two.embedding.row(0) - two.embedding.row(1)).norm();
    assert!((gap - 3.0).abs() < 1e-12);
    assert_eq!(two.iterations, 2);
    // All dissimilarities zero: every point at the origin, stopped at once.
    let zero = mds(&DMatrix::zeros(5, 5), &MdsOptions::default()).unwrap();
    assert!(zero.embedding.iter().all(|&v| v == 0.0));
    assert_eq!((zero.stress, zero.normalized_stress), (0.0, 0.0));
    assert_eq!(zero.iterations, 2);
    // Three collinear points in one dimension: exactly embeddable.
    let line = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 2.0, 1.0, 0.0, 1.0, 2.0, 1.0, 0.0]);
    let options = MdsOptions {
        n_components: 1,
        n_init: 8,
        ..MdsOptions::default()
    };
    let m = mds(&line, &options).unwrap();
    assert_eq!(m.embedding.shape(), (3, 1));
    assert!(m.normalized_stress < 1e-12, "{}", m.normalized_stress);
    assert!(m.points_2d().is_none());
    // More components than points: a flat triangle is approached slowly.
    let wide = mds(
        &line,
        &MdsOptions {
            n_components: 4,
            ..options
        },
    )
    .unwrap();
    assert_eq!(wide.embedding.shape(), (3, 4));
    assert!(wide.normalized_stress < 1e-4, "{}", wide.normalized_stress);
}

#[test]
fn max_iter_bounds_the_iterations() {
    let d = matrix(&fixture().cases[1].d);
    let m = mds(
        &d,
        &MdsOptions {
            max_iter: 3,
            ..MdsOptions::default()
        },
    )
    .unwrap();
    assert!(m.iterations <= 3);
    let strict = mds(
        &d,
        &MdsOptions {
            eps: 0.0,
            max_iter: 50,
            n_init: 1,
            ..MdsOptions::default()
        },
    )
    .unwrap();
    assert!(strict.iterations <= 50);
}

#[test]
fn stress_bands_follow_table_a1() {
    let cases = [
        (0.0, StressBand::Perfect, "perfect"),
        (-0.0, StressBand::Perfect, "perfect"),
        (1e-12, StressBand::Excellent, "excellent"),
        (0.025, StressBand::Excellent, "excellent"),
        (0.0250001, StressBand::Good, "good"),
        (0.05, StressBand::Good, "good"),
        (0.07, StressBand::Fair, "fair"),
        (0.10, StressBand::Fair, "fair"),
        (0.15, StressBand::Poor, "poor"),
        (0.2, StressBand::Poor, "poor"),
        (3.0, StressBand::Poor, "poor"),
        (f64::NAN, StressBand::Poor, "poor"),
    ];
    for (value, band, name) in cases {
        assert_eq!(StressBand::of(value), band, "{value}");
        assert_eq!(band.as_str(), name);
        assert_eq!(band.to_string(), name);
    }
}

#[test]
fn bad_inputs_are_named() {
    let options = MdsOptions::default();
    let err = |d: DMatrix<f64>| mds(&d, &options).unwrap_err();
    assert_eq!(
        err(DMatrix::zeros(2, 3)),
        AnalysisError::NotSquare { rows: 2, cols: 3 }
    );
    assert_eq!(
        err(DMatrix::zeros(0, 0)),
        AnalysisError::TooFewPoints {
            what: "the dissimilarity matrix",
            got: 0,
            min: 1
        }
    );
    let mut d = DMatrix::from_element(3, 3, 1.0);
    d.fill_diagonal(0.0);
    d[(0, 2)] = 1.5;
    assert_eq!(
        err(d.clone()),
        AnalysisError::NotSymmetric {
            i: 0,
            j: 2,
            upper: 1.5,
            lower: 1.0
        }
    );
    let message = err(d.clone()).to_string();
    assert!(
        message.contains("d[0][2] = 1.5") && message.contains("d[2][0] = 1"),
        "{message}"
    );
    // Within the tolerance the entries are averaged.
    d[(0, 2)] = 1.0 + 1e-12;
    assert!(mds(&d, &options).is_ok());
    d[(0, 2)] = 1.0;
    let mut nan = d.clone();
    nan[(1, 2)] = f64::NAN;
    assert!(matches!(
        err(nan),
        AnalysisError::NonFiniteEntry { i: 1, j: 2, value } if value.is_nan()
    ));
    let mut inf = d.clone();
    inf[(2, 1)] = f64::INFINITY;
    assert!(matches!(
        err(inf),
        AnalysisError::NonFiniteEntry { i: 2, j: 1, .. }
    ));
    let mut negative = d.clone();
    negative[(1, 0)] = -0.5;
    assert_eq!(
        err(negative),
        AnalysisError::NegativeEntry {
            i: 1,
            j: 0,
            value: -0.5
        }
    );
    let mut diagonal = d.clone();
    diagonal[(1, 1)] = 0.25;
    assert_eq!(
        err(diagonal),
        AnalysisError::NonZeroDiagonal { i: 1, value: 0.25 }
    );
    for (options, name) in [
        (
            MdsOptions {
                n_components: 0,
                ..MdsOptions::default()
            },
            "n_components",
        ),
        (
            MdsOptions {
                n_init: 0,
                ..MdsOptions::default()
            },
            "n_init",
        ),
        (
            MdsOptions {
                max_iter: 0,
                ..MdsOptions::default()
            },
            "max_iter",
        ),
        (
            MdsOptions {
                eps: -1.0,
                ..MdsOptions::default()
            },
            "eps",
        ),
        (
            MdsOptions {
                eps: f64::NAN,
                ..MdsOptions::default()
            },
            "eps",
        ),
    ] {
        let e = mds(&d, &options).unwrap_err();
        assert!(
            matches!(e, AnalysisError::BadParameter { name: got, .. } if got == name),
            "{e}"
        );
    }
    assert_eq!(
        stress(&d, &DMatrix::zeros(2, 2)).unwrap_err(),
        AnalysisError::EmbeddingShape { rows: 2, points: 3 }
    );
    assert!(matches!(
        stress(&d, &DMatrix::from_element(3, 2, f64::NAN)),
        Err(AnalysisError::BadParameter {
            name: "embedding",
            ..
        })
    ));
    assert!(classical_mds(&DMatrix::zeros(2, 3), 1).is_err());
}
