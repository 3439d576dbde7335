//! Reports of a plan run in pieces: the runs of an earlier report's `generations.csv` that
//! the study being reported does not have, read back to be reported beside its own. So one
//! directory can gather a plan whose runs were made in several databases (machines, or
//! studies made with `elites study --runs`).

use std::collections::BTreeMap;
use std::path::Path;

use crate::storage::{GenerationRecord, ProjectedRecord};

use super::ReportError;
use super::csv;
use super::data::{RunData, StudyData};
use super::metric::Metric;
use super::tables::{MERGE_COLUMNS, record_columns};

/// Adds to `data` every run of the report CSV `text` (read from `source`) whose axis
/// labels and seed no run of `data` has; returns how many were added. The CSV must have
/// `data`'s axis columns, in order, and the columns this build writes.
///
/// # Errors
/// [`ReportError::Merge`] naming `source` and the line for a malformed file, other axes,
/// or a run whose rows disagree on its labels.
pub fn merge_previous(
    data: &mut StudyData,
    text: &str,
    source: &Path,
) -> Result<usize, ReportError> {
    let error = |line: usize, reason: String| ReportError::Merge {
        path: source.to_path_buf(),
        line,
        reason,
    };
    let rows = csv::parse(text).map_err(|reason| error(0, reason))?;
    let Some((header, body)) = rows.split_first() else {
        return Err(error(1, "the file is empty".to_owned()));
    };
    let axes = data.axes();
    let mut expected: Vec<String> = axes.clone();
    expected.extend(record_columns().into_iter().map(str::to_owned));
    if header != &expected {
        return Err(error(
            1,
            format!(
                "the columns are {header:?}; this study's report has {expected:?} (another \
                 plan's axes, or a report of a build without the columns {MERGE_COLUMNS:?})"
            ),
        ));
    }
    let column = |name: &str| header.iter().position(|h| h == name).unwrap_or(0);
    let have: Vec<(Vec<(String, String)>, u64)> = data
        .runs
        .iter()
        .map(|r| (r.labels.clone(), r.seed))
        .collect();
    let mut merged: BTreeMap<String, RunData> = BTreeMap::new();
    for (i, row) in body.iter().enumerate() {
        let line = i + 2;
        if row.len() != header.len() {
            return Err(error(
                line,
                format!("{} fields, the header has {}", row.len(), header.len()),
            ));
        }
        let field = |name: &str| row[column(name)].as_str();
        let int = |name: &str| -> Result<u64, ReportError> {
            field(name)
                .parse::<u64>()
                .map_err(|_| error(line, format!("{name} {:?} is not a count", field(name))))
        };
        let real = |name: &str| -> Result<Option<f64>, ReportError> {
            let text = field(name);
            if text.is_empty() {
                return Ok(None);
            }
            text.parse::<f64>()
                .map(Some)
                .map_err(|_| error(line, format!("{name} {text:?} is not a number")))
        };
        let labels: Vec<(String, String)> = axes
            .iter()
            .enumerate()
            .map(|(a, axis)| (axis.clone(), row[a].clone()))
            .collect();
        let seed = int("seed")?;
        if have.iter().any(|(l, s)| *l == labels && *s == seed) {
            continue;
        }
        let run_id = field("run_id").to_owned();
        let finished = match field("finished") {
            "true" => true,
            "false" => false,
            other => {
                return Err(error(
                    line,
                    format!("finished {other:?} is not true or false"),
                ));
            }
        };
        let value = |m: Metric| real(m.name());
        let projected = match (
            value(Metric::ProjectedCoverage)?,
            value(Metric::ProjectedQdScore)?,
            value(Metric::AccumulatedProjectedCoverage)?,
            value(Metric::AccumulatedProjectedQdScore)?,
        ) {
            (Some(coverage), Some(qd_score), Some(accumulated_coverage), Some(accumulated)) => {
                Some(ProjectedRecord {
                    coverage,
                    qd_score,
                    accumulated_coverage,
                    accumulated_qd_score: accumulated,
                    raised: Vec::new(),
                })
            }
            _ => None,
        };
        let seconds = real("seconds")?.unwrap_or(0.0);
        let record = GenerationRecord {
            generation: int("generation")?,
            filled: 0,
            coverage: value(Metric::Coverage)?,
            qd_score: value(Metric::QdScore)?.unwrap_or(0.0),
            max_fitness: value(Metric::MaxFitness)?,
            mean_fitness: value(Metric::MeanFitness)?,
            solved: value(Metric::Solved)?.map(|v| v != 0.0),
            evaluations: int("evaluations")?,
            archive_digest: String::new(),
            rng_state: Vec::new(),
            committed_at_ms: 0,
            duration_ms: (seconds * 1000.0).round() as i64,
            policy_failures: 0,
            learner: None,
            projected,
        };
        let run = merged.entry(run_id.clone()).or_insert_with(|| RunData {
            position: 0,
            labels: labels.clone(),
            seed,
            run_id,
            env_name: field("environment").to_owned(),
            finished,
            generations: Vec::new(),
        });
        if run.labels != labels || run.seed != seed {
            return Err(error(
                line,
                format!(
                    "run {} has other labels or seed than on its first row",
                    run.run_id
                ),
            ));
        }
        run.position = int("position")?;
        run.generations.push(record);
    }
    let added = merged.len();
    for (_, mut run) in merged {
        run.generations.sort_by_key(|g| g.generation);
        data.runs.push(run);
    }
    data.runs.sort_by_key(|r| r.position);
    data.info.planned_runs += added;
    Ok(added)
}
