//! Curves over generations (Figures 6.7–6.12): per environment, metric and descriptor,
//! the mean over seeds at each generation with a 95% percentile bootstrap band.

use elites_common::seed;
use elites_common::stats::{Band, BootstrapParams, bootstrap_band};

use super::ReportError;
use super::data::StudyData;
use super::metric::Metric;
use super::tables::EnvGroup;

/// Resamples of every band.
pub const RESAMPLES: usize = 1000;
/// Confidence level of every band, in percent.
pub const CONFIDENCE_PERCENT: f64 = 95.0;
/// Base of the bands' resampling seeds.
const BAND_SEED: u64 = 0x5245_504F_5254; // "REPORT"

/// One descriptor's curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The descriptor.
    pub label: String,
    /// Number of runs (seeds) averaged.
    pub seeds: usize,
    /// The generations drawn.
    pub generations: Vec<u64>,
    /// Mean and band at each of them.
    pub band: Band,
}

/// The curves of one environment and metric.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSet {
    /// The environment.
    pub env: String,
    /// The metric.
    pub metric: Metric,
    /// One curve per descriptor with data.
    pub series: Vec<Series>,
}

/// The resampling seed of one band: a pure function of the study, environment,
/// descriptor and metric (not of their order in the study).
pub fn band_seed(study_id: &str, env: &str, descriptor: &str, metric: Metric) -> u64 {
    let mut h = seed::mix64(BAND_SEED);
    for part in [study_id, env, descriptor, metric.name()] {
        // FNV-1a of the part, folded in with the 64-bit mixer.
        let mut fnv: u64 = 0xcbf2_9ce4_8422_2325;
        for b in part.bytes() {
            fnv = (fnv ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
        h = seed::mix64(h ^ seed::mix64(fnv ^ part.len() as u64));
    }
    h
}

/// The curves of every environment for each metric of [`Metric::CURVES`].
///
/// A descriptor's curve runs over the generations every one of its runs has committed up
/// to its reported generation (`finals`), skipping generations where a run has no value
/// (e.g. no filled cell yet).
///
/// # Errors
/// [`ReportError::Stats`] if a band cannot be computed (an infinite value).
pub fn curves(
    data: &StudyData,
    groups: &[EnvGroup],
    finals: &[u64],
) -> Result<Vec<CurveSet>, ReportError> {
    let mut out = Vec::new();
    for env in groups {
        for metric in Metric::CURVES {
            let mut series = Vec::new();
            for d in &env.descriptors {
                let Some(last) = d.runs.iter().map(|&i| finals[i]).min() else {
                    continue;
                };
                let mut generations = Vec::new();
                let mut columns: Vec<Vec<f64>> = Vec::new();
                for g in 0..=last {
                    let column: Option<Vec<f64>> = d
                        .runs
                        .iter()
                        .map(|&i| data.runs[i].at(g).and_then(|r| metric.value(r)))
                        .collect();
                    if let Some(column) = column {
                        generations.push(g);
                        columns.push(column);
                    }
                }
                if generations.is_empty() {
                    continue;
                }
                let seeds = d.runs.len();
                // Row-major seeds x generations.
                let matrix: Vec<f64> = (0..seeds)
                    .flat_map(|s| columns.iter().map(move |c| c[s]))
                    .collect();
                let params = BootstrapParams {
                    resamples: RESAMPLES,
                    confidence_percent: CONFIDENCE_PERCENT,
                    seed: band_seed(&data.info.study_id, &env.env, &d.label, metric),
                };
                let band =
                    bootstrap_band(&matrix, seeds, &params).map_err(|e| ReportError::Stats {
                        what: format!("bootstrap band of {metric} of {} in {}", d.label, env.env),
                        source: e,
                    })?;
                series.push(Series {
                    label: d.label.clone(),
                    seeds,
                    generations,
                    band,
                });
            }
            out.push(CurveSet {
                env: env.env.clone(),
                metric,
                series,
            });
        }
    }
    Ok(out)
}
