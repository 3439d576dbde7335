//! `elites analyze fps`: greedy farthest point sampling (Algorithm 7) of points, of a
//! distance matrix or of a population's policies; for a CartPole population also the
//! joint-robustness comparison of Table 6.4 and Figure 6.17.

use super::distances;
use super::io::{output_dir, read_rows, write_json, write_text};
use super::plots;
use super::population::{Population, PopulationRequest};
use super::robustness::profiles;
use crate::report::csv::Csv;
use anyhow::{Context, bail};
use elites_common::analysis::behaviour::BehaviourMetric;
use elites_common::analysis::fps::{
    Fps, farthest_point_sampling, farthest_point_sampling_of_points,
};
use elites_common::analysis::matrix::DistanceMatrix;
use elites_common::analysis::robustness::{Profile, RobustnessOptions, joint_robustness};
use elites_common::analysis::subsets::{percentile_of, random_subsets};
use elites_common::seed::{self, Stream};
use serde::Serialize;
use std::path::PathBuf;

/// What is sampled.
#[derive(Debug, Clone)]
pub enum FpsInput {
    /// Points (rows of a CSV or NPY file), Euclidean distances.
    Points(PathBuf),
    /// A distance matrix file.
    Matrix(PathBuf),
    /// A population's policies under a metric, each policy one sample of all its episodes.
    Population {
        /// The population.
        request: PopulationRequest,
        /// The metric.
        metric: BehaviourMetric,
        /// Episodes per policy, all aggregated into its sample.
        episodes: usize,
    },
}

/// One `elites analyze fps` invocation.
#[derive(Debug, Clone)]
pub struct FpsRequest {
    /// What is sampled.
    pub input: FpsInput,
    /// Size of the sample.
    pub size: usize,
    /// The start; `None` draws it from `seed`.
    pub start: Option<usize>,
    /// Seed of the start, the episodes and the random subsets.
    pub seed: u64,
    /// Random subsets of the comparison (population input only).
    pub random: usize,
    /// Output directory.
    pub out: PathBuf,
}

#[derive(Serialize)]
struct FpsFile<'a> {
    order: &'a [usize],
    radii: &'a [Option<f64>],
    start: usize,
    size: usize,
    points: usize,
    metric: Option<String>,
    names: Option<Vec<String>>,
}

/// The start drawn from `seed` among `n` points.
pub fn seeded_start(n: usize, seed: u64) -> usize {
    (seed::derive(seed, Stream::Analysis, &[u64::MAX]) % n.max(1) as u64) as usize
}

/// Runs the command: writes `fps.json`; with a population also `fps.csv` (the joint
/// robustness of each selection) and `fps.svg` (Figure 6.17).
pub async fn run(request: FpsRequest) -> anyhow::Result<String> {
    let file = output_dir(&request.out)?;
    let (matrix, population, metric) = match &request.input {
        FpsInput::Points(path) => {
            let rows = read_rows(path)?;
            let start = request
                .start
                .unwrap_or_else(|| seeded_start(rows.len(), request.seed));
            let fps = farthest_point_sampling_of_points(&rows, request.size, start)
                .with_context(|| format!("`{}`", path.display()))?;
            write_fps(&file("fps.json"), &fps, rows.len(), None, None)?;
            return Ok(summary(&fps, rows.len(), &request.out));
        }
        FpsInput::Matrix(path) => {
            let rows = read_rows(path)?;
            let m = DistanceMatrix::from_rows(&rows)
                .with_context(|| format!("`{}`", path.display()))?;
            (m, None, None)
        }
        FpsInput::Population {
            request: pop,
            metric,
            episodes,
        } => {
            let population = Population::load(pop).await?;
            let d =
                distances::compute(population, *metric, *episodes, *episodes, request.seed).await?;
            (d.policies, Some(d.population), Some(*metric))
        }
    };
    let n = matrix.len();
    let start = request
        .start
        .unwrap_or_else(|| seeded_start(n, request.seed));
    let fps = farthest_point_sampling(n, request.size, start, |i, j| matrix.get(i, j))?;
    let names = population
        .as_ref()
        .map(|p| p.members.iter().map(|m| m.name.clone()).collect());
    write_fps(&file("fps.json"), &fps, n, metric, names)?;
    let Some(population) = population else {
        return Ok(summary(&fps, n, &request.out));
    };
    let options = RobustnessOptions {
        seed: request.seed,
        ..RobustnessOptions::default()
    };
    let profiles = profiles(&population, &options).await?;
    let comparison = compare(
        &population,
        &profiles,
        &fps.order,
        request.random,
        request.seed,
    )?;
    let mut csv = Csv::new(&[
        "selection",
        "policies",
        "joint_robustness",
        "percentile_among_random",
    ]);
    for row in &comparison.rows {
        csv.row(&[
            row.0.clone(),
            row.1.to_string(),
            row.2.to_string(),
            row.3.map_or_else(String::new, |p| p.to_string()),
        ]);
    }
    write_text(&file("fps.csv"), &csv.finish())?;
    let metric = metric.map_or_else(String::new, |m| m.to_string());
    let marks: Vec<(String, f64)> = comparison
        .rows
        .iter()
        .filter(|r| !r.0.starts_with("random"))
        .map(|r| (r.0.clone(), r.2))
        .collect();
    let svg = plots::distribution_with_marks(
        &format!("joint robustness of {} policies", request.size),
        &comparison.random,
        &marks,
        "joint robustness score",
    )?;
    write_text(&file("fps.svg"), &svg)?;
    let fps_row = &comparison.rows[0];
    Ok(format!(
        "FPS of {} of {n} policies under {metric}: joint robustness {:.0} (percentile {:.1} \
         among {} random subsets, mean {:.0}); wrote {}",
        fps.order.len(),
        fps_row.2,
        fps_row.3.unwrap_or(f64::NAN),
        comparison.random.len(),
        comparison.random.iter().sum::<f64>() / comparison.random.len().max(1) as f64,
        request.out.display()
    ))
}

/// Table 6.4's rows: (selection, policies, joint robustness, percentile among the random
/// subsets), and the random subsets' scores.
struct Comparison {
    rows: Vec<(String, usize, f64, Option<f64>)>,
    random: Vec<f64>,
}

fn compare(
    population: &Population,
    profiles: &[Profile],
    order: &[usize],
    random: usize,
    seed: u64,
) -> anyhow::Result<Comparison> {
    let jrs = |set: &[usize]| -> anyhow::Result<f64> {
        let chosen: Vec<&Profile> = set.iter().map(|&i| &profiles[i]).collect();
        Ok(joint_robustness(&chosen)?)
    };
    let size = order.len();
    if size == 0 {
        bail!("the FPS sample is empty");
    }
    let random_scores = random_subsets(profiles.len(), size, random, seed)?
        .iter()
        .map(|s| jrs(s))
        .collect::<anyhow::Result<Vec<f64>>>()?;
    let fps = jrs(order)?;
    let mut rows = vec![(
        "FPS".to_owned(),
        size,
        fps,
        percentile_of(&random_scores, fps),
    )];
    let (labels, groups) = population.groups();
    for (g, label) in labels.iter().enumerate() {
        let mine: Vec<usize> = (0..groups.len()).filter(|&i| groups[i] == g).collect();
        let v = jrs(&mine)?;
        rows.push((
            format!("{label} only"),
            mine.len(),
            v,
            percentile_of(&random_scores, v),
        ));
    }
    if !random_scores.is_empty() {
        let mean = random_scores.iter().sum::<f64>() / random_scores.len() as f64;
        rows.push((
            "random mean".to_owned(),
            size,
            mean,
            percentile_of(&random_scores, mean),
        ));
    }
    let all: Vec<usize> = (0..profiles.len()).collect();
    let full = jrs(&all)?;
    rows.push((
        "full population".to_owned(),
        all.len(),
        full,
        percentile_of(&random_scores, full),
    ));
    Ok(Comparison {
        rows,
        random: random_scores,
    })
}

fn write_fps(
    path: &std::path::Path,
    fps: &Fps,
    points: usize,
    metric: Option<BehaviourMetric>,
    names: Option<Vec<String>>,
) -> anyhow::Result<()> {
    write_json(
        path,
        &FpsFile {
            order: &fps.order,
            radii: &fps.radii,
            start: fps.order[0],
            size: fps.order.len(),
            points,
            metric: metric.map(|m| m.to_string()),
            names,
        },
    )
}

fn summary(fps: &Fps, n: usize, out: &std::path::Path) -> String {
    let last = fps.radii.last().copied().flatten();
    format!(
        "FPS of {} of {n} points from {}: last radius {}; wrote {}",
        fps.order.len(),
        fps.order[0],
        last.map_or("-".to_owned(), |r| format!("{r:.6}")),
        out.display()
    )
}
