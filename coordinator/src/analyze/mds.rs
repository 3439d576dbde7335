//! `elites analyze mds`: metric SMACOF of a distance matrix into two dimensions, its
//! stresses and Table A.1's band, and a scatter plot coloured by label.

use super::io::{output_dir, read_rows, write_csv_rows, write_json, write_text};
use super::plots;
use anyhow::{Context, bail};
use elites_common::analysis::matrix::DistanceMatrix;
use elites_common::analysis::mds::{Mds, MdsInit, MdsOptions, mds};
use nalgebra::DMatrix;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One `elites analyze mds` invocation.
#[derive(Debug, Clone)]
pub struct MdsRequest {
    /// The distance matrix file (CSV or NPY).
    pub matrix: PathBuf,
    /// Labels of the points: a `samples.csv` of `elites analyze distances` (its `label`
    /// column) or a text file of one label per line.
    pub labels: Option<PathBuf>,
    /// SMACOF settings.
    pub options: MdsOptions,
    /// Output directory.
    pub out: PathBuf,
}

#[derive(Serialize)]
struct StressFile {
    stress: f64,
    normalized_stress: f64,
    stress1: f64,
    band: &'static str,
    stress1_band: &'static str,
    points: usize,
    n_init: usize,
    max_iter: usize,
    eps: f64,
    seed: u64,
    init: &'static str,
    best_init: usize,
    iterations: usize,
}

/// SMACOF of `matrix` into two dimensions.
pub fn embed(matrix: &DistanceMatrix, options: &MdsOptions) -> anyhow::Result<Mds> {
    let n = matrix.len();
    let d = DMatrix::from_row_slice(n, n, matrix.as_slice());
    Ok(mds(&d, options)?)
}

/// The embedding's points, `n × 2`.
pub fn points(result: &Mds) -> Vec<[f64; 2]> {
    let e = &result.embedding;
    (0..e.nrows())
        .map(|i| [e[(i, 0)], if e.ncols() > 1 { e[(i, 1)] } else { 0.0 }])
        .collect()
}

/// Runs the command: writes `embedding.csv`, `stress.json` and `mds.svg`.
pub async fn run(request: MdsRequest) -> anyhow::Result<String> {
    let rows = read_rows(&request.matrix)?;
    let matrix = DistanceMatrix::from_rows(&rows)
        .with_context(|| format!("`{}`", request.matrix.display()))?;
    let labels = match &request.labels {
        Some(path) => Some(read_labels(path, matrix.len())?),
        None => None,
    };
    let options = request.options;
    let result = tokio::task::spawn_blocking(move || embed(&matrix, &options))
        .await
        .context("MDS panicked")??;
    let file = output_dir(&request.out)?;
    let pts = points(&result);
    write_csv_rows(
        &file("embedding.csv"),
        &pts.iter().map(|p| p.to_vec()).collect::<Vec<_>>(),
    )?;
    let o = &request.options;
    let stress = StressFile {
        stress: result.stress,
        normalized_stress: result.normalized_stress,
        stress1: result.stress1,
        band: result.band().as_str(),
        stress1_band: result.stress1_band().as_str(),
        points: pts.len(),
        n_init: o.n_init,
        max_iter: o.max_iter,
        eps: o.eps,
        seed: o.seed,
        init: match o.init {
            MdsInit::Random => "random",
            MdsInit::Classical => "classical",
            MdsInit::RandomAndClassical => "both",
        },
        best_init: result.best_init,
        iterations: result.iterations,
    };
    write_json(&file("stress.json"), &stress)?;
    let (names, groups) = group(labels.unwrap_or_else(|| vec!["points".to_owned(); pts.len()]));
    let title = format!(
        "MDS (normalised stress {:.4}, {})",
        result.normalized_stress, stress.band
    );
    let svg = plots::scatter(&title, &pts, &groups, &names, ("MDS 1", "MDS 2"))?;
    write_text(&file("mds.svg"), &svg)?;
    Ok(format!(
        "MDS of {} points: stress {:.6}, normalised stress {:.6} ({}), Stress-1 {:.6}; wrote {}",
        pts.len(),
        result.stress,
        result.normalized_stress,
        stress.band,
        result.stress1,
        request.out.display()
    ))
}

/// The distinct labels in order of first appearance and each point's index into them.
pub fn group(labels: Vec<String>) -> (Vec<String>, Vec<usize>) {
    let mut names: Vec<String> = Vec::new();
    let groups = labels
        .into_iter()
        .map(|l| match names.iter().position(|n| *n == l) {
            Some(i) => i,
            None => {
                names.push(l);
                names.len() - 1
            }
        })
        .collect();
    (names, groups)
}

/// Labels from a `samples.csv` (header with a `label` column) or one label per line.
fn read_labels(path: &Path, n: usize) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read `{}`", path.display()))?;
    let rows = crate::report::csv::parse(&text)
        .map_err(|e| anyhow::anyhow!("`{}` is not CSV: {e}", path.display()))?;
    let labels: Vec<String> = match rows.first() {
        Some(header) if header.iter().any(|h| h == "label") => {
            let col = header.iter().position(|h| h == "label").unwrap_or(0);
            rows[1..]
                .iter()
                .map(|r| r.get(col).cloned().unwrap_or_default())
                .collect()
        }
        _ => rows
            .iter()
            .map(|r| r.first().cloned().unwrap_or_default())
            .collect(),
    };
    if labels.len() != n {
        bail!(
            "`{}` has {} labels for a {n}-point matrix",
            path.display(),
            labels.len()
        );
    }
    Ok(labels)
}
