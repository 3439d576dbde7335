//! `elites analyze separation`: the separation test of Section 4.3.2 (Tables 4.5, 4.6).
//! For every pair of policies, their `2 s` samples are embedded by MDS of that pair's
//! distances alone; the pair is separated iff the two convex hulls are disjoint
//! (touching is not separated).

use super::distances;
use super::io::{output_dir, write_json, write_text};
use super::mds::embed;
use super::plots;
use super::population::{Population, PopulationRequest};
use crate::report::csv::Csv;
use anyhow::{Context, bail};
use elites_common::analysis::behaviour::BehaviourMetric;
use elites_common::analysis::mds::MdsOptions;
use elites_common::analysis::separation::hulls_disjoint;
use serde::Serialize;
use std::path::PathBuf;

/// One `elites analyze separation` invocation.
#[derive(Debug, Clone)]
pub struct SeparationRequest {
    /// The population.
    pub population: PopulationRequest,
    /// The metrics (rows of Table 4.5).
    pub metrics: Vec<BehaviourMetric>,
    /// Episodes per sample (columns of Table 4.5).
    pub aggregates: Vec<usize>,
    /// Samples per policy, `s`.
    pub samples: usize,
    /// Seed of the reset seeds and of the MDS starts.
    pub seed: u64,
    /// SMACOF settings of the pair embeddings.
    pub mds: MdsOptions,
    /// Output directory.
    pub out: PathBuf,
}

/// One pair's result.
#[derive(Debug, Clone, Serialize)]
struct PairResult {
    metric: String,
    aggregate: usize,
    policy_a: usize,
    policy_b: usize,
    separated: bool,
    normalized_stress: f64,
}

#[derive(Serialize)]
struct Cell {
    metric: String,
    aggregate: usize,
    pairs: usize,
    separated: usize,
    percent: f64,
}

#[derive(Serialize)]
struct Summary {
    samples_per_policy: usize,
    policies: Vec<String>,
    seed: u64,
    table: Vec<Cell>,
}

/// Runs the command: writes `separation.csv` (every pair), `separation.json` (Table
/// 4.5's percentages) and `separation.svg`.
pub async fn run(request: SeparationRequest) -> anyhow::Result<String> {
    if request.samples < 2 {
        bail!("--samples must be at least 2 (each policy's hull needs points)");
    }
    if request.metrics.is_empty() || request.aggregates.is_empty() {
        bail!("give at least one --metric and one --aggregate");
    }
    let population = Population::load(&request.population).await?;
    let n = population.members.len();
    if n < 2 {
        bail!("the separation test needs at least two policies; the population has {n}");
    }
    let mut pairs = Vec::new();
    let mut table = Vec::new();
    for &metric in &request.metrics {
        for &a in &request.aggregates {
            let d = distances::compute(
                population.clone(),
                metric,
                a,
                a * request.samples,
                request.seed,
            )
            .await?;
            let options = request.mds;
            let s = request.samples;
            let results =
                tokio::task::spawn_blocking(move || -> anyhow::Result<Vec<PairResult>> {
                    let mut out = Vec::new();
                    for p in 0..n {
                        for q in p + 1..n {
                            // Policy p's samples are rows p·s … p·s + s − 1.
                            let rows: Vec<usize> =
                                (p * s..(p + 1) * s).chain(q * s..(q + 1) * s).collect();
                            let sub = d.samples.select(&rows)?;
                            let e = embed(&sub, &options)
                                .with_context(|| format!("MDS of policies {p} and {q}"))?;
                            let pts = e.points_2d().context("the embedding is not planar")?;
                            let separated = hulls_disjoint(&pts[..s], &pts[s..])?;
                            out.push(PairResult {
                                metric: metric.to_string(),
                                aggregate: a,
                                policy_a: p,
                                policy_b: q,
                                separated,
                                normalized_stress: e.normalized_stress,
                            });
                        }
                    }
                    Ok(out)
                })
                .await
                .context("the separation test panicked")??;
            let separated = results.iter().filter(|r| r.separated).count();
            table.push(Cell {
                metric: metric.to_string(),
                aggregate: a,
                pairs: results.len(),
                separated,
                percent: 100.0 * separated as f64 / results.len() as f64,
            });
            pairs.extend(results);
        }
    }
    let file = output_dir(&request.out)?;
    let mut csv = Csv::new(&[
        "metric",
        "aggregate",
        "policy_a",
        "policy_b",
        "name_a",
        "name_b",
        "separated",
        "normalized_stress",
    ]);
    for r in &pairs {
        csv.row(&[
            r.metric.clone(),
            r.aggregate.to_string(),
            r.policy_a.to_string(),
            r.policy_b.to_string(),
            population.members[r.policy_a].name.clone(),
            population.members[r.policy_b].name.clone(),
            u8::from(r.separated).to_string(),
            r.normalized_stress.to_string(),
        ]);
    }
    write_text(&file("separation.csv"), &csv.finish())?;
    let x: Vec<f64> = request.aggregates.iter().map(|&a| a as f64).collect();
    let series: Vec<(String, Vec<f64>)> = request
        .metrics
        .iter()
        .map(|m| {
            let name = m.to_string();
            let ys = table
                .iter()
                .filter(|c| c.metric == name)
                .map(|c| c.percent)
                .collect();
            (name, ys)
        })
        .collect();
    let svg = plots::lines(
        &format!(
            "separated pairs of {n} policies ({} samples each)",
            request.samples
        ),
        &x,
        &series,
        ("episodes per sample", "separated pairs (%)"),
    )?;
    write_text(&file("separation.svg"), &svg)?;
    let line = table
        .iter()
        .map(|c| format!("{} a={}: {:.1}%", c.metric, c.aggregate, c.percent))
        .collect::<Vec<_>>()
        .join(", ");
    write_json(
        &file("separation.json"),
        &Summary {
            samples_per_policy: request.samples,
            policies: population.members.iter().map(|m| m.name.clone()).collect(),
            seed: request.seed,
            table,
        },
    )?;
    Ok(format!(
        "separated pairs of {n} policies: {line}; wrote {}",
        request.out.display()
    ))
}
