//! The tables of a report: runs grouped by environment and descriptor, the per-generation
//! and final-generation CSVs, the final-generation summary of the metric (mean ± std per
//! environment and descriptor) and the runtime table (Table 6.3's layout).

use crate::storage::GenerationRecord;

use super::ReportError;
use super::csv::{Csv, number};
use super::data::{RunData, StudyData};
use super::metric::Metric;

/// The runs of one descriptor in one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorGroup {
    /// The descriptor label (see [`RunData::descriptor`]).
    pub label: String,
    /// Indices into [`StudyData::runs`], in run order.
    pub runs: Vec<usize>,
}

/// The runs of one environment, by descriptor.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvGroup {
    /// The environment (see [`RunData::env`]).
    pub env: String,
    /// Its descriptors, in order of first appearance in the study.
    pub descriptors: Vec<DescriptorGroup>,
}

/// Groups the runs by environment, then descriptor, both in order of first appearance.
pub fn group_runs(data: &StudyData) -> Vec<EnvGroup> {
    let mut envs: Vec<EnvGroup> = Vec::new();
    for (i, run) in data.runs.iter().enumerate() {
        let env = run.env();
        let at = match envs.iter().position(|e| e.env == env) {
            Some(at) => at,
            None => {
                envs.push(EnvGroup {
                    env: env.to_owned(),
                    descriptors: Vec::new(),
                });
                envs.len() - 1
            }
        };
        let descriptors = &mut envs[at].descriptors;
        let label = run.descriptor();
        match descriptors.iter_mut().find(|d| d.label == label) {
            Some(d) => d.runs.push(i),
            None => descriptors.push(DescriptorGroup {
                label,
                runs: vec![i],
            }),
        }
    }
    envs
}

/// The generation each run is reported at: `generation` for every run, or each run's
/// last committed one.
///
/// # Errors
/// [`ReportError::GenerationBeyond`] when a run has not committed `generation`.
pub fn final_generations(
    data: &StudyData,
    generation: Option<u64>,
) -> Result<Vec<u64>, ReportError> {
    data.runs
        .iter()
        .map(|run| {
            let last = run.last().map_or(0, |g| g.generation);
            match generation {
                None => Ok(last),
                Some(g) if run.at(g).is_some() => Ok(g),
                Some(g) => Err(ReportError::GenerationBeyond {
                    requested: g,
                    run: run.run_id.clone(),
                    last,
                }),
            }
        })
        .collect()
}

/// The last columns of `generations.csv` and `final.csv`: what `--merge` needs to report
/// a run again from them.
pub const MERGE_COLUMNS: [&str; 3] = ["position", "environment", "finished"];

/// The columns of `generations.csv` and `final.csv` after the axis columns.
pub fn record_columns() -> Vec<&'static str> {
    let mut columns = vec!["seed", "run_id", "generation"];
    columns.extend(Metric::ALL.map(Metric::name));
    columns.extend(["evaluations", "seconds"]);
    columns.extend(MERGE_COLUMNS);
    columns
}

fn header(axes: &[String]) -> Vec<String> {
    axes.iter()
        .cloned()
        .chain(record_columns().into_iter().map(str::to_owned))
        .collect()
}

fn record_row(axes: &[String], run: &RunData, record: &GenerationRecord) -> Vec<String> {
    let mut row: Vec<String> = axes
        .iter()
        .map(|axis| run.label(axis).unwrap_or_default().to_owned())
        .collect();
    row.push(run.seed.to_string());
    row.push(run.run_id.clone());
    row.push(record.generation.to_string());
    row.extend(Metric::ALL.map(|m| number(m.value(record))));
    row.push(record.evaluations.to_string());
    row.push(number(Some(seconds(record))));
    row.push(run.position.to_string());
    row.push(run.env_name.clone());
    row.push(run.finished.to_string());
    row
}

/// The generation's wall time in seconds.
pub fn seconds(record: &GenerationRecord) -> f64 {
    record.duration_ms as f64 / 1000.0
}

/// `generations.csv`: a row per run and committed generation up to the run's reported
/// generation `finals[i]`.
pub fn generations_csv(data: &StudyData, finals: &[u64]) -> String {
    let axes = data.axes();
    let mut csv = Csv::new(&header(&axes));
    for (run, &last) in data.runs.iter().zip(finals) {
        for record in run.generations.iter().filter(|g| g.generation <= last) {
            csv.row(&record_row(&axes, run, record));
        }
    }
    csv.finish()
}

/// `final.csv`: a row per run, at its reported generation.
pub fn final_csv(data: &StudyData, finals: &[u64]) -> String {
    let axes = data.axes();
    let mut csv = Csv::new(&header(&axes));
    for (run, &g) in data.runs.iter().zip(finals) {
        if let Some(record) = run.at(g) {
            csv.row(&record_row(&axes, run, record));
        }
    }
    csv.finish()
}

/// The metric of each run of `group` at its reported generation, skipping runs without a
/// value there.
pub fn final_values(
    data: &StudyData,
    finals: &[u64],
    group: &DescriptorGroup,
    metric: Metric,
) -> Vec<f64> {
    group
        .runs
        .iter()
        .filter_map(|&i| data.runs[i].at(finals[i]).and_then(|g| metric.value(g)))
        .collect()
}

/// Mean and sample standard deviation (`n - 1`; `None` below two values).
pub fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    if values.is_empty() {
        return (None, None);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (Some(mean), None);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    (Some(mean), Some(var.sqrt()))
}

/// One row of the final-generation summary.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalRow {
    /// The environment.
    pub env: String,
    /// The descriptor.
    pub descriptor: String,
    /// Runs of the group.
    pub runs: usize,
    /// Runs with a value of the metric.
    pub n: usize,
    /// Mean of the metric over them.
    pub mean: Option<f64>,
    /// Its sample standard deviation.
    pub std: Option<f64>,
    /// Runs solved at their reported generation, and runs whose environment defines it.
    pub solved: (usize, usize),
}

/// The final-generation summary of `metric`, per environment and descriptor.
pub fn final_table(
    data: &StudyData,
    groups: &[EnvGroup],
    finals: &[u64],
    metric: Metric,
) -> Vec<FinalRow> {
    let mut rows = Vec::new();
    for env in groups {
        for d in &env.descriptors {
            let values = final_values(data, finals, d, metric);
            let (mean, std) = mean_std(&values);
            let solved: Vec<bool> = d
                .runs
                .iter()
                .filter_map(|&i| data.runs[i].at(finals[i]).and_then(|g| g.solved))
                .collect();
            rows.push(FinalRow {
                env: env.env.clone(),
                descriptor: d.label.clone(),
                runs: d.runs.len(),
                n: values.len(),
                mean,
                std,
                solved: (solved.iter().filter(|s| **s).count(), solved.len()),
            });
        }
    }
    rows
}

/// Mean seconds per generation by descriptor (rows) and environment (columns).
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeTable {
    /// Column heads.
    pub envs: Vec<String>,
    /// Row heads, in order of first appearance.
    pub descriptors: Vec<String>,
    /// `seconds[row][column]`, `None` where no run has that pair.
    pub seconds: Vec<Vec<Option<f64>>>,
}

/// The runtime table: the mean wall time of every committed generation up to the
/// reported one, over every run of a descriptor in an environment.
pub fn runtime_table(data: &StudyData, groups: &[EnvGroup], finals: &[u64]) -> RuntimeTable {
    let envs: Vec<String> = groups.iter().map(|e| e.env.clone()).collect();
    let mut descriptors: Vec<String> = Vec::new();
    for d in groups.iter().flat_map(|e| &e.descriptors) {
        if !descriptors.contains(&d.label) {
            descriptors.push(d.label.clone());
        }
    }
    let seconds = descriptors
        .iter()
        .map(|label| {
            groups
                .iter()
                .map(|env| {
                    let d = env.descriptors.iter().find(|d| &d.label == label)?;
                    let times: Vec<f64> = d
                        .runs
                        .iter()
                        .flat_map(|&i| {
                            data.runs[i]
                                .generations
                                .iter()
                                .filter(move |g| g.generation <= finals[i])
                                .map(seconds)
                        })
                        .collect();
                    mean_std(&times).0
                })
                .collect()
        })
        .collect();
    RuntimeTable {
        envs,
        descriptors,
        seconds,
    }
}

/// `runtime.csv`: a `descriptor` column, then one column per environment.
pub fn runtime_csv(table: &RuntimeTable) -> String {
    let mut head = vec!["descriptor".to_owned()];
    head.extend(table.envs.iter().cloned());
    let mut csv = Csv::new(&head);
    for (label, row) in table.descriptors.iter().zip(&table.seconds) {
        let mut fields = vec![label.clone()];
        fields.extend(row.iter().map(|s| number(*s)));
        csv.row(&fields);
    }
    csv.finish()
}
