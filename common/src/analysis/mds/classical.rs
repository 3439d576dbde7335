//! Classical (Torgerson) multidimensional scaling.

use nalgebra::{DMatrix, SymmetricEigen};

use crate::analysis::AnalysisError;
use crate::analysis::matrix::DistanceMatrix;

/// Classical MDS of `d` in `n_components` dimensions (`n × n_components`, one row per
/// point).
///
/// The coordinates are the top eigenvectors of the double-centred matrix
/// `B = −½ J D⁽²⁾ J` (`J = I − 11ᵀ/n`, `D⁽²⁾` the squared dissimilarities), each scaled
/// by the square root of its eigenvalue; negative eigenvalues (a non-Euclidean `d`)
/// give zero coordinates. Eigenvalues are taken in decreasing order (ties by index) and
/// each eigenvector's sign is chosen so its largest-magnitude entry (the first of equal
/// magnitude) is positive. A Euclidean `d` of points in `n_components` dimensions is
/// reproduced exactly, up to rounding and a rigid motion.
pub fn classical_mds(d: &DMatrix<f64>, n_components: usize) -> Result<DMatrix<f64>, AnalysisError> {
    let d = DistanceMatrix::from_dmatrix(d)?;
    classical(&d, n_components)
}

/// [`classical_mds`] of a checked matrix.
pub(super) fn classical(
    d: &DistanceMatrix,
    n_components: usize,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = d.len();
    if n_components == 0 || n_components > n {
        return Err(AnalysisError::BadParameter {
            name: "n_components",
            value: n_components.to_string(),
            reason: "classical MDS needs between 1 and the number of points components",
        });
    }
    let nf = n as f64;
    let sq = DMatrix::from_fn(n, n, |i, j| d.get(i, j) * d.get(i, j));
    let row_means: Vec<f64> = (0..n).map(|i| sq.row(i).sum() / nf).collect();
    let grand_mean = row_means.iter().sum::<f64>() / nf;
    let b = DMatrix::from_fn(n, n, |i, j| {
        -0.5 * (sq[(i, j)] - row_means[i] - row_means[j] + grand_mean)
    });
    // B is symmetric up to rounding of the means; make it exactly so.
    let b = (&b + b.transpose()) * 0.5;
    let eigen = SymmetricEigen::new(b);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&p, &q| {
        eigen.eigenvalues[q]
            .total_cmp(&eigen.eigenvalues[p])
            .then(p.cmp(&q))
    });
    let mut out = DMatrix::zeros(n, n_components);
    for (c, &e) in order.iter().take(n_components).enumerate() {
        let scale = eigen.eigenvalues[e].max(0.0).sqrt();
        let v = eigen.eigenvectors.column(e);
        let mut pivot = 0;
        for i in 1..n {
            if v[i].abs() > v[pivot].abs() {
                pivot = i;
            }
        }
        let sign = if v[pivot] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..n {
            out[(i, c)] = sign * scale * v[i];
        }
    }
    Ok(out)
}
