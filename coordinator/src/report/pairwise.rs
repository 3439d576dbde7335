//! Pairwise comparisons of descriptors at the reported generation: the two-sided
//! Mann–Whitney U test of every pair (Table A.4's columns) and the critical-difference
//! data (Figure 6.6, Table A.3).

use elites_common::stats::{
    CriticalDifference, CriticalDifferenceParams, MannWhitneyOptions, MannWhitneyU,
    critical_difference, mann_whitney_u,
};

use super::ReportError;
use super::csv::{Csv, number};
use super::data::StudyData;
use super::metric::Metric;
use super::tables::{EnvGroup, final_values};

/// The test of one pair of descriptors in one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct PairTest {
    /// The environment.
    pub env: String,
    /// The first descriptor (the test's `x`).
    pub a: String,
    /// The second descriptor (`y`).
    pub b: String,
    /// The test.
    pub test: MannWhitneyU,
}

/// The options of every test of a report: two-sided, with continuity correction.
pub const TEST_OPTIONS: MannWhitneyOptions = MannWhitneyOptions { continuity: true };

/// Every pair `(a, b)` of descriptors of each environment, `a` before `b` in the
/// environment's descriptor order, tested on `metric` at the reported generations.
/// A pair with a descriptor without any value is left out.
///
/// # Errors
/// [`ReportError::Stats`] if a test fails (a NaN value).
pub fn pair_tests(
    data: &StudyData,
    groups: &[EnvGroup],
    finals: &[u64],
    metric: Metric,
) -> Result<Vec<PairTest>, ReportError> {
    let mut tests = Vec::new();
    for env in groups {
        let values: Vec<Vec<f64>> = env
            .descriptors
            .iter()
            .map(|d| final_values(data, finals, d, metric))
            .collect();
        for i in 0..env.descriptors.len() {
            for j in i + 1..env.descriptors.len() {
                if values[i].is_empty() || values[j].is_empty() {
                    continue;
                }
                let (a, b) = (&env.descriptors[i].label, &env.descriptors[j].label);
                let test = mann_whitney_u(&values[i], &values[j], TEST_OPTIONS).map_err(|e| {
                    ReportError::Stats {
                        what: format!("Mann–Whitney U test of {a} against {b} in {}", env.env),
                        source: e,
                    }
                })?;
                tests.push(PairTest {
                    env: env.env.clone(),
                    a: a.clone(),
                    b: b.clone(),
                    test,
                });
            }
        }
    }
    Ok(tests)
}

/// The columns of `tests.csv`.
pub const TEST_COLUMNS: [&str; 11] = [
    "env",
    "a",
    "b",
    "n_a",
    "n_b",
    "rank_sum_a",
    "rank_sum_b",
    "u",
    "sigma",
    "z",
    "p",
];

/// `tests.csv`.
pub fn tests_csv(tests: &[PairTest]) -> String {
    let mut csv = Csv::new(&TEST_COLUMNS);
    for t in tests {
        csv.row(&[
            t.env.clone(),
            t.a.clone(),
            t.b.clone(),
            t.test.n1.to_string(),
            t.test.n2.to_string(),
            number(Some(t.test.rank_sum1)),
            number(Some(t.test.rank_sum2)),
            number(Some(t.test.u)),
            number(Some(t.test.sigma)),
            number(Some(t.test.z)),
            number(Some(t.test.p)),
        ]);
    }
    csv.finish()
}

/// The critical-difference diagram of one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvDiagram {
    /// The environment.
    pub env: String,
    /// Its means, tests and bars (p ≥ 0.05 joins).
    pub diagram: CriticalDifference,
}

/// The critical-difference data of each environment with at least two descriptors that
/// have values.
///
/// # Errors
/// [`ReportError::Stats`] if the statistics fail (a NaN or infinite value).
pub fn diagrams(
    data: &StudyData,
    groups: &[EnvGroup],
    finals: &[u64],
    metric: Metric,
) -> Result<Vec<EnvDiagram>, ReportError> {
    let mut out = Vec::new();
    for env in groups {
        let samples: Vec<(String, Vec<f64>)> = env
            .descriptors
            .iter()
            .map(|d| (d.label.clone(), final_values(data, finals, d, metric)))
            .filter(|(_, v)| !v.is_empty())
            .collect();
        if samples.len() < 2 {
            continue;
        }
        let diagram =
            critical_difference(&samples, &CriticalDifferenceParams::default()).map_err(|e| {
                ReportError::Stats {
                    what: format!("critical difference of {}", env.env),
                    source: e,
                }
            })?;
        out.push(EnvDiagram {
            env: env.env.clone(),
            diagram,
        });
    }
    Ok(out)
}
