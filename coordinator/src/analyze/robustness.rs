//! `elites analyze robustness`: each CartPole policy's return on the thesis's 20 × 20
//! grid of gravities and pole lengths (Definitions 24, 25), its robustness score, and the
//! joint robustness of the population and of each label (eq. 6.37).

use super::io::{output_dir, write_json, write_text};
use super::plots;
use super::population::{Behaviour, Population, PopulationRequest};
use crate::report::csv::Csv;
use anyhow::{Context, bail};
use elites_common::analysis::robustness::{
    Grid, Profile, RobustnessOptions, joint_robustness, profile,
};
use serde::Serialize;
use std::path::PathBuf;

/// One `elites analyze robustness` invocation.
#[derive(Debug, Clone)]
pub struct RobustnessRequest {
    /// The population (CartPole policy networks).
    pub population: PopulationRequest,
    /// Episodes per grid cell and their seed.
    pub options: RobustnessOptions,
    /// Output directory.
    pub out: PathBuf,
}

/// The profile of every member, in population order.
pub async fn profiles(
    population: &Population,
    options: &RobustnessOptions,
) -> anyhow::Result<Vec<Profile>> {
    let mut out = Vec::with_capacity(population.members.len());
    for m in &population.members {
        let Behaviour::Policy {
            env,
            policy,
            genome,
        } = &m.behaviour
        else {
            bail!(
                "{} is a recording: robustness needs a policy to play in the modified \
                 CartPoles (give it as --db elites or --genome)",
                m.name
            );
        };
        let (env, policy, genome, options) =
            (env.clone(), policy.clone(), genome.clone(), options.clone());
        let p = tokio::task::spawn_blocking(move || {
            profile(&env, &policy, &genome, &Grid::thesis(), &options)
        })
        .await
        .context("the robustness grid panicked")?
        .with_context(|| format!("robustness of {}", m.name))?;
        out.push(p);
    }
    Ok(out)
}

#[derive(Serialize)]
struct PolicyScore {
    policy: usize,
    label: String,
    name: String,
    score: f64,
}

#[derive(Serialize)]
struct LabelScore {
    label: String,
    policies: usize,
    joint_robustness: f64,
}

#[derive(Serialize)]
struct Summary {
    episodes: u32,
    seed: u64,
    episode_length: u32,
    gravity: Vec<f64>,
    pole_half_length: Vec<f64>,
    maximum_score: f64,
    policies: Vec<PolicyScore>,
    labels: Vec<LabelScore>,
    joint_robustness: f64,
}

/// Runs the command: writes `robustness.csv` (one row per policy and cell),
/// `robustness.json` (scores and joint scores), `robustness.svg` (the population's joint
/// profile) and `robustness_<k>.svg` (policy `k`'s profile).
pub async fn run(request: RobustnessRequest) -> anyhow::Result<String> {
    let population = Population::load(&request.population).await?;
    let profiles = profiles(&population, &request.options).await?;
    let file = output_dir(&request.out)?;
    let grid = Grid::thesis();
    let mut csv = Csv::new(&[
        "policy",
        "label",
        "name",
        "gravity",
        "pole_half_length",
        "return",
    ]);
    for (k, (m, p)) in population.members.iter().zip(&profiles).enumerate() {
        for (i, g) in grid.gravity.iter().enumerate() {
            for (j, l) in grid.pole_half_length.iter().enumerate() {
                csv.row(&[
                    k.to_string(),
                    m.label.clone(),
                    m.name.clone(),
                    g.to_string(),
                    l.to_string(),
                    p.returns[i * grid.pole_half_length.len() + j].to_string(),
                ]);
            }
        }
    }
    write_text(&file("robustness.csv"), &csv.finish())?;
    let (labels, groups) = population.groups();
    let all: Vec<&Profile> = profiles.iter().collect();
    let joint = joint_robustness(&all)?;
    let label_scores = labels
        .iter()
        .enumerate()
        .map(|(g, label)| {
            let mine: Vec<&Profile> = profiles
                .iter()
                .zip(&groups)
                .filter(|&(_, &k)| k == g)
                .map(|(p, _)| p)
                .collect();
            Ok(LabelScore {
                label: label.clone(),
                policies: mine.len(),
                joint_robustness: joint_robustness(&mine)?,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let summary = Summary {
        episodes: request.options.episodes,
        seed: request.options.seed,
        episode_length: request.options.episode_length,
        maximum_score: grid.len() as f64 * f64::from(request.options.episode_length),
        gravity: grid.gravity.clone(),
        pole_half_length: grid.pole_half_length.clone(),
        policies: population
            .members
            .iter()
            .zip(&profiles)
            .enumerate()
            .map(|(policy, (m, p))| PolicyScore {
                policy,
                label: m.label.clone(),
                name: m.name.clone(),
                score: p.score(),
            })
            .collect(),
        labels: label_scores,
        joint_robustness: joint,
    };
    write_json(&file("robustness.json"), &summary)?;
    let shape = (grid.gravity.len(), grid.pole_half_length.len());
    let axes = (&grid.pole_half_length[..], &grid.gravity[..]);
    let descs = ("pole half length (m)", "gravity (m/s²)", "return");
    for (k, (m, p)) in population.members.iter().zip(&profiles).enumerate() {
        let title = format!("robustness of {} (score {:.0})", m.name, p.score());
        let svg = plots::heat_map(&title, &p.returns, shape, axes, descs)?;
        write_text(&file(&format!("robustness_{k}.svg")), &svg)?;
    }
    let best: Vec<f64> = (0..grid.len())
        .map(|c| {
            profiles
                .iter()
                .map(|p| p.returns[c])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let title = format!(
        "joint robustness of {} policies ({joint:.0})",
        profiles.len()
    );
    write_text(
        &file("robustness.svg"),
        &plots::heat_map(&title, &best, shape, axes, descs)?,
    )?;
    let best_policy = summary
        .policies
        .iter()
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .map_or(String::new(), |p| {
            format!(", best {} ({:.0})", p.name, p.score)
        });
    Ok(format!(
        "robustness of {} policies on {} cells: joint {joint:.0} of {:.0}{best_policy}; wrote {}",
        profiles.len(),
        grid.len(),
        summary.maximum_score,
        request.out.display()
    ))
}
