//! `elites analyze compare`: the statistics of the studies on any table — the two-sided
//! Mann–Whitney U test of every pair of groups and the critical-difference diagram.

use super::io::{output_dir, write_text};
use crate::report::csv::parse;
use crate::report::pairwise::{EnvDiagram, PairTest, TEST_OPTIONS, tests_csv};
use crate::report::svg::cd_svg;
use anyhow::{Context, bail};
use elites_common::stats::{CriticalDifferenceParams, critical_difference, mann_whitney_u};
use serde::Serialize;
use std::path::PathBuf;

/// One `elites analyze compare` invocation.
#[derive(Debug, Clone)]
pub struct CompareRequest {
    /// A CSV table with a header.
    pub csv: PathBuf,
    /// The column naming each row's group.
    pub group: String,
    /// The numeric column compared.
    pub value: String,
    /// Significance level of the diagram's bars.
    pub alpha: f64,
    /// Output directory.
    pub out: PathBuf,
}

#[derive(Serialize)]
struct GroupSummary {
    group: String,
    n: usize,
    mean: f64,
}

#[derive(Serialize)]
struct Summary {
    csv: String,
    group: String,
    value: String,
    alpha: f64,
    groups: Vec<GroupSummary>,
    order: Vec<String>,
    cliques: Vec<Vec<String>>,
}

/// Runs the command: writes `compare.csv` (every pair's test, the columns of a study
/// report's `tests.csv`), `compare.json` (groups, means, the diagram's order and bars)
/// and `compare.svg` (the critical-difference diagram).
pub async fn run(request: CompareRequest) -> anyhow::Result<String> {
    let path = &request.csv;
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read `{}`", path.display()))?;
    let rows = parse(&text).map_err(|e| anyhow::anyhow!("`{}` is not CSV: {e}", path.display()))?;
    let Some((header, body)) = rows.split_first() else {
        bail!("`{}` is empty", path.display());
    };
    let column = |name: &str| {
        header.iter().position(|h| h == name).with_context(|| {
            format!(
                "`{}` has no column `{name}`; its columns are {}",
                path.display(),
                header.join(", ")
            )
        })
    };
    let (g, v) = (column(&request.group)?, column(&request.value)?);
    let mut groups: Vec<(String, Vec<f64>)> = Vec::new();
    for (line, row) in body.iter().enumerate() {
        if row.iter().all(String::is_empty) {
            continue;
        }
        let (Some(label), Some(value)) = (row.get(g), row.get(v)) else {
            bail!("row {} of `{}` is too short", line + 2, path.display());
        };
        let value: f64 = value.trim().parse().with_context(|| {
            format!(
                "row {}, column `{}` of `{}`: `{value}` is not a number",
                line + 2,
                request.value,
                path.display()
            )
        })?;
        match groups.iter_mut().find(|(l, _)| l == label) {
            Some((_, vs)) => vs.push(value),
            None => groups.push((label.clone(), vec![value])),
        }
    }
    if groups.len() < 2 {
        bail!(
            "column `{}` of `{}` names {} group(s); a comparison needs two",
            request.group,
            path.display(),
            groups.len()
        );
    }
    let mut tests = Vec::new();
    for i in 0..groups.len() {
        for j in i + 1..groups.len() {
            let test = mann_whitney_u(&groups[i].1, &groups[j].1, TEST_OPTIONS)
                .with_context(|| format!("{} against {}", groups[i].0, groups[j].0))?;
            tests.push(PairTest {
                env: request.value.clone(),
                a: groups[i].0.clone(),
                b: groups[j].0.clone(),
                test,
            });
        }
    }
    let params = CriticalDifferenceParams {
        alpha: request.alpha,
        ..CriticalDifferenceParams::default()
    };
    let diagram = critical_difference(&groups, &params)?;
    let file = output_dir(&request.out)?;
    write_text(&file("compare.csv"), &tests_csv(&tests))?;
    let env = EnvDiagram {
        env: format!("{} by {}", request.value, request.group),
        diagram,
    };
    write_text(&file("compare.svg"), &cd_svg(&env, &request.value)?)?;
    let cd = &env.diagram;
    let name = |i: &usize| groups[*i].0.clone();
    let summary = Summary {
        csv: path.display().to_string(),
        group: request.group.clone(),
        value: request.value.clone(),
        alpha: request.alpha,
        groups: groups
            .iter()
            .map(|(l, vs)| GroupSummary {
                group: l.clone(),
                n: vs.len(),
                mean: vs.iter().sum::<f64>() / vs.len() as f64,
            })
            .collect(),
        order: cd.order.iter().map(name).collect(),
        cliques: cd
            .cliques
            .iter()
            .map(|c| c.iter().map(name).collect())
            .collect(),
    };
    super::io::write_json(&file("compare.json"), &summary)?;
    let significant = tests.iter().filter(|t| t.test.p < request.alpha).count();
    Ok(format!(
        "{} groups, {} pairs, {significant} significantly different at {}; wrote {}",
        groups.len(),
        tests.len(),
        request.alpha,
        request.out.display()
    ))
}
