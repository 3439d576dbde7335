//! Unit tests of DTW and FastDTW.

use super::*;
use proptest::prelude::*;

fn series(data: &[f64], dim: usize) -> Series<'_> {
    Series::new(data, dim).unwrap()
}

/// Strategy: (dim, x, y) random walks of 1..=max points.
fn pair(max: usize) -> impl Strategy<Value = (usize, Vec<f64>, Vec<f64>)> {
    (1usize..4, 1..=max, 1..=max).prop_flat_map(|(dim, n, m)| {
        (
            Just(dim),
            proptest::collection::vec(-3.0f64..3.0, n * dim),
            proptest::collection::vec(-3.0f64..3.0, m * dim),
        )
    })
}

fn metrics() -> impl Strategy<Value = PointMetric> {
    prop_oneof![Just(PointMetric::L1), Just(PointMetric::L2)]
}

/// Lengths at and around the band kernel's edges (1, 8, 16 bands; 64 and 128 points,
/// where it switches to 16 bands) and anything up to 150.
fn edge_len() -> impl Strategy<Value = usize> {
    prop_oneof![
        proptest::sample::select(vec![
            1usize, 2, 7, 8, 9, 15, 16, 17, 31, 33, 63, 64, 65, 127, 128, 129, 145
        ]),
        1usize..150,
    ]
}

/// Strategy: (dim, x, y) with edge lengths, dimensions 1 to 6 (fixed 1 to 4 and
/// generic in the kernel), values often repeated (ties, zero costs).
fn edge_pair() -> impl Strategy<Value = (usize, Vec<f64>, Vec<f64>)> {
    let value = || {
        prop_oneof![
            -3.0f64..3.0,
            proptest::sample::select(vec![-1.0, 0.0, 0.5, 1.0])
        ]
    };
    (1usize..7, edge_len(), edge_len()).prop_flat_map(move |(dim, n, m)| {
        (
            Just(dim),
            proptest::collection::vec(value(), n * dim),
            proptest::collection::vec(value(), m * dim),
        )
    })
}

/// Textbook DTW (eq. 4.3) on the full matrix, cell by cell.
fn naive_dtw(x: Series<'_>, y: Series<'_>, metric: PointMetric) -> f64 {
    let (n, m) = (x.len(), y.len());
    let mut d = vec![vec![f64::INFINITY; m + 1]; n + 1];
    d[0][0] = 0.0;
    for i in 1..=n {
        for j in 1..=m {
            let c = metric.cost(x.point(i - 1), y.point(j - 1));
            d[i][j] = c + d[i - 1][j - 1].min(d[i - 1][j]).min(d[i][j - 1]);
        }
    }
    d[n][m]
}

/// Cost of a warping path, summed in path order.
fn path_cost(x: Series<'_>, y: Series<'_>, metric: PointMetric, path: &[(usize, usize)]) -> f64 {
    path.iter()
        .fold(0.0, |s, &(i, j)| s + metric.cost(x.point(i), y.point(j)))
}

fn valid_path(path: &[(usize, usize)], n: usize, m: usize) -> bool {
    path.first() == Some(&(0, 0))
        && path.last() == Some(&(n - 1, m - 1))
        && path.windows(2).all(|w| {
            let (di, dj) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            di <= 1 && dj <= 1 && di + dj >= 1
        })
}

#[test]
fn small_example() {
    // fastdtw's docstring: x = 1..5, y = 2..4 gives 2 with path
    // (0,0),(1,0),(2,1),(3,2),(4,2).
    let x = [1.0, 2.0, 3.0, 4.0, 5.0];
    let y = [2.0, 3.0, 4.0];
    let (x, y) = (series(&x, 1), series(&y, 1));
    let mut ws = DtwWorkspace::new();
    let mut path = Vec::new();
    assert_eq!(ws.dtw(x, y, PointMetric::L1), Ok(2.0));
    assert_eq!(ws.dtw_with_path(x, y, PointMetric::L1, &mut path), Ok(2.0));
    assert_eq!(path, [(0, 0), (1, 0), (2, 1), (3, 2), (4, 2)]);
    assert_eq!(
        ws.fastdtw_with_path(x, y, PointMetric::L1, 1, &mut path),
        Ok(2.0)
    );
    assert_eq!(path, [(0, 0), (1, 0), (2, 1), (3, 2), (4, 2)]);
    assert_eq!(
        fastdtw(x, y, PointMetric::L2, 0),
        Err(DtwError::WindowMissesEnd { radius: 0 })
    );
}

#[test]
fn input_errors() {
    assert_eq!(Series::new(&[1.0], 0), Err(DtwError::ZeroDimension));
    assert_eq!(
        Series::new(&[1.0, 2.0, 3.0], 2),
        Err(DtwError::BadShape { len: 3, dim: 2 })
    );
    assert_eq!(Series::new(&[], 2), Err(DtwError::Empty));
    assert_eq!(
        Series::new(&[1.0, f64::INFINITY], 1),
        Err(DtwError::NotFinite { index: 1 })
    );
    let (a, b) = ([1.0, 2.0], [1.0, 2.0, 3.0]);
    assert_eq!(
        dtw(series(&a, 2), series(&b, 1), PointMetric::L1),
        Err(DtwError::DimensionMismatch { x: 2, y: 1 })
    );
    assert_eq!(mean_episode(&[]), Err(DtwError::NoEpisodes));
    assert_eq!(
        mean_episode(&[series(&a, 1), series(&b, 1)]),
        Err(DtwError::EpisodeShape {
            episode: 1,
            len: 3,
            dim: 1,
            expected_len: 2,
            expected_dim: 1
        })
    );
}

#[test]
fn mean_of_episodes() {
    let (a, b) = ([0.0, 1.0, 2.0, 3.0], [2.0, 3.0, 4.0, 7.0]);
    assert_eq!(
        mean_episode(&[series(&a, 2), series(&b, 2)]),
        Ok(vec![1.0, 2.0, 3.0, 5.0])
    );
}

proptest! {
    #[test]
    fn dtw_equals_naive_reference((dim, x, y) in edge_pair(), metric in metrics()) {
        let (x, y) = (series(&x, dim), series(&y, dim));
        let want = naive_dtw(x, y, metric);
        let mut ws = DtwWorkspace::new();
        for isa in Isa::available() {
            let got = crate::kernels::dispatch::with_isa_cap(isa, || ws.dtw(x, y, metric))?;
            prop_assert_eq!(got.to_bits(), want.to_bits(), "{:?} {} x {}", isa, x.len(), y.len());
        }
        let mut path = Vec::new();
        prop_assert_eq!(ws.dtw_with_path(x, y, metric, &mut path)?.to_bits(), want.to_bits());
    }

    #[test]
    fn symmetric((dim, x, y) in pair(12), metric in metrics()) {
        let (x, y) = (series(&x, dim), series(&y, dim));
        let mut ws = DtwWorkspace::new();
        prop_assert_eq!(ws.dtw(x, y, metric)?, ws.dtw(y, x, metric)?);
    }

    #[test]
    fn zero_on_identical((dim, x, _y) in pair(12), metric in metrics()) {
        let x = series(&x, dim);
        prop_assert_eq!(dtw(x, x, metric)?, 0.0);
    }

    #[test]
    fn path_matches_distance((dim, x, y) in pair(12), metric in metrics()) {
        let (x, y) = (series(&x, dim), series(&y, dim));
        let mut ws = DtwWorkspace::new();
        let mut path = Vec::new();
        let with_path = ws.dtw_with_path(x, y, metric, &mut path)?;
        prop_assert_eq!(with_path, ws.dtw(x, y, metric)?);
        prop_assert!(valid_path(&path, x.len(), y.len()));
        prop_assert!((path_cost(x, y, metric, &path) - with_path).abs() <= 1e-9 * with_path.max(1.0));
    }

    #[test]
    fn fastdtw_is_an_upper_bound((dim, x, y) in pair(40), metric in metrics(), radius in 1usize..4) {
        let (x, y) = (series(&x, dim), series(&y, dim));
        let mut ws = DtwWorkspace::new();
        let mut path = Vec::new();
        let exact = ws.dtw(x, y, metric)?;
        let approx = ws.fastdtw_with_path(x, y, metric, radius, &mut path)?;
        prop_assert!(exact <= approx);
        prop_assert!(valid_path(&path, x.len(), y.len()));
        prop_assert!((path_cost(x, y, metric, &path) - approx).abs() <= 1e-9 * approx.max(1.0));
    }

    #[test]
    fn fastdtw_with_large_radius_is_exact((dim, x, y) in pair(40), metric in metrics()) {
        let (x, y) = (series(&x, dim), series(&y, dim));
        let radius = x.len().max(y.len());
        let mut ws = DtwWorkspace::new();
        prop_assert_eq!(ws.fastdtw(x, y, metric, radius)?, ws.dtw(x, y, metric)?);
    }
}
