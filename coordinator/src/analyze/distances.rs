//! `elites analyze distances`: the matrix of one behavioural metric between the samples
//! of a population, the policy-level matrix with matched seeds (Theorem 9) and the
//! average distances of Tables 4.2–4.4.

use super::io::{output_dir, write_csv_rows, write_json, write_npy, write_text};
use super::population::{Population, PopulationRequest, play};
use super::{occupancy_space, plots};
use crate::report::csv::Csv;
use anyhow::{Context, bail};
use elites_common::analysis::behaviour::{BehaviourMetric, Sample, sample};
use elites_common::analysis::matrix::DistanceMatrix;
use elites_common::analysis::pairwise::{
    AverageDistances, SampleOrigin, average_distances, matched, pairwise,
};
use elites_common::rollout::Episode;
use serde::Serialize;
use std::path::PathBuf;

/// One `elites analyze distances` invocation.
#[derive(Debug, Clone)]
pub struct DistancesRequest {
    /// The population.
    pub population: PopulationRequest,
    /// The metric.
    pub metric: BehaviourMetric,
    /// Episodes per sample, `a`.
    pub aggregate: usize,
    /// Episodes per policy (a multiple of `aggregate`).
    pub episodes: usize,
    /// Seed of the reset seeds `ω_j`.
    pub seed: u64,
    /// Output directory.
    pub out: PathBuf,
}

/// The computed matrices, for callers that go on (FPS, separation).
#[derive(Debug, Clone)]
pub struct Distances {
    /// The population.
    pub population: Population,
    /// Where each sample comes from.
    pub origins: Vec<SampleOrigin>,
    /// Sample-level matrix.
    pub samples: DistanceMatrix,
    /// Policy-level matrix with matched seeds.
    pub policies: DistanceMatrix,
    /// Tables 4.2–4.4.
    pub averages: AverageDistances,
}

#[derive(Serialize)]
struct Summary<'a> {
    metric: String,
    aggregate: usize,
    episodes_per_policy: usize,
    samples_per_policy: usize,
    seed: u64,
    policies: usize,
    samples: usize,
    averages: &'a AverageDistances,
}

/// Plays the population and computes the sample-level matrix of `metric`, samples of
/// `aggregate` consecutive episodes out of `episodes` per policy.
pub async fn compute(
    population: Population,
    metric: BehaviourMetric,
    aggregate: usize,
    episodes: usize,
    seed: u64,
) -> anyhow::Result<Distances> {
    if aggregate == 0 || episodes == 0 || !episodes.is_multiple_of(aggregate) {
        bail!("--episodes ({episodes}) must be a positive multiple of --aggregate ({aggregate})");
    }
    let occupancy = occupancy_space(metric, &population)?;
    tokio::task::spawn_blocking(move || {
        let played = play(&population, episodes, seed)?;
        let per_policy = episodes / aggregate;
        let mut origins = Vec::new();
        let mut samples: Vec<Sample> = Vec::new();
        for (policy, eps) in played.iter().enumerate() {
            for index in 0..per_policy {
                let chunk: Vec<&Episode> = eps[index * aggregate..(index + 1) * aggregate]
                    .iter()
                    .collect();
                let s = sample(metric, &chunk, occupancy.as_ref()).with_context(|| {
                    format!("sample {index} of {}", population.members[policy].name)
                })?;
                samples.push(s);
                origins.push(SampleOrigin { policy, index });
            }
        }
        let matrix = pairwise(metric, &samples, occupancy.as_ref())?;
        let policies = matched(&matrix, &origins, population.members.len())?;
        let averages = average_distances(&matrix, &origins)?;
        Ok(Distances {
            population,
            origins,
            samples: matrix,
            policies,
            averages,
        })
    })
    .await
    .context("the distance computation panicked")?
}

/// Runs the command: writes `distances.csv`, `distances.npy`, `samples.csv`,
/// `policy_distances.csv`, `policy_distances.npy`, `distances.json` and `distances.svg`
/// into the output directory, and returns the one-line summary.
pub async fn run(request: DistancesRequest) -> anyhow::Result<String> {
    let population = Population::load(&request.population).await?;
    let d = compute(
        population,
        request.metric,
        request.aggregate,
        request.episodes,
        request.seed,
    )
    .await?;
    let file = output_dir(&request.out)?;
    write_matrix(&file("distances.csv"), &file("distances.npy"), &d.samples)?;
    write_matrix(
        &file("policy_distances.csv"),
        &file("policy_distances.npy"),
        &d.policies,
    )?;
    let mut table = Csv::new(&["sample", "label", "policy", "name", "episodes"]);
    for (s, o) in d.origins.iter().enumerate() {
        let m = &d.population.members[o.policy];
        let first = o.index * request.aggregate;
        table.row(&[
            s.to_string(),
            m.label.clone(),
            o.policy.to_string(),
            m.name.clone(),
            format!("{first}-{}", first + request.aggregate - 1),
        ]);
    }
    write_text(&file("samples.csv"), &table.finish())?;
    let summary = Summary {
        metric: request.metric.to_string(),
        aggregate: request.aggregate,
        episodes_per_policy: request.episodes,
        samples_per_policy: request.episodes / request.aggregate,
        seed: request.seed,
        policies: d.population.members.len(),
        samples: d.samples.len(),
        averages: &d.averages,
    };
    write_json(&file("distances.json"), &summary)?;
    let n = d.samples.len();
    let ticks: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let svg = plots::heat_map(
        &format!(
            "{} distances ({} episode(s) per sample)",
            request.metric, request.aggregate
        ),
        d.samples.as_slice(),
        (n, n),
        (&ticks, &ticks),
        ("sample", "sample", "distance"),
    )?;
    write_text(&file("distances.svg"), &svg)?;
    let fmt = |m: Option<elites_common::analysis::pairwise::MeanStd>| {
        m.map_or("-".to_owned(), |m| format!("{:.4} ± {:.4}", m.mean, m.std))
    };
    Ok(format!(
        "{} samples of {} policies under {}: same policy {}, same seeds {}, neither {}; wrote {}",
        n,
        summary.policies,
        request.metric,
        fmt(d.averages.same_policy_different_seeds),
        fmt(d.averages.different_policies_same_seeds),
        fmt(d.averages.different_policies_different_seeds),
        request.out.display()
    ))
}

/// Writes a matrix as CSV and NPY.
pub fn write_matrix(
    csv: &std::path::Path,
    npy: &std::path::Path,
    m: &DistanceMatrix,
) -> anyhow::Result<()> {
    let n = m.len();
    let rows: Vec<Vec<f64>> = (0..n).map(|i| m.row(i).to_vec()).collect();
    write_csv_rows(csv, &rows)?;
    write_npy(npy, n, n, m.as_slice())
}
