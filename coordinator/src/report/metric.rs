//! The metrics a report reads from each committed generation: one list of names and
//! accessors, shared by the CSV columns, `--metric` and the curves.
//!
//! A new per-generation metric is one more variant here, with its name and accessor: the
//! CSV columns, `--metric` and the error listing the allowed names follow from
//! [`Metric::ALL`].

use crate::storage::GenerationRecord;

use super::ReportError;

/// A per-generation metric of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    /// Fraction of archive cells filled.
    Coverage,
    /// QD score of the archive.
    QdScore,
    /// Best fitness in the archive.
    MaxFitness,
    /// Mean fitness over the filled cells.
    MeanFitness,
    /// Whether the task counts as solved, as 0 or 1.
    Solved,
    /// Projected coverage of the current elites (Definition 27).
    ProjectedCoverage,
    /// Projected QD score of the current elites.
    ProjectedQdScore,
    /// Projected coverage of every policy inserted so far.
    AccumulatedProjectedCoverage,
    /// Projected QD score of every policy inserted so far.
    AccumulatedProjectedQdScore,
}

impl Metric {
    /// Every metric, in CSV column order.
    pub const ALL: [Metric; 9] = [
        Metric::Coverage,
        Metric::QdScore,
        Metric::MaxFitness,
        Metric::MeanFitness,
        Metric::Solved,
        Metric::ProjectedCoverage,
        Metric::ProjectedQdScore,
        Metric::AccumulatedProjectedCoverage,
        Metric::AccumulatedProjectedQdScore,
    ];

    /// The metrics drawn as curves over generations (Figures 6.7–6.12; the projected ones
    /// compare archives of different descriptors in one space).
    pub const CURVES: [Metric; 7] = [
        Metric::Coverage,
        Metric::QdScore,
        Metric::MaxFitness,
        Metric::ProjectedCoverage,
        Metric::ProjectedQdScore,
        Metric::AccumulatedProjectedCoverage,
        Metric::AccumulatedProjectedQdScore,
    ];

    /// The column name, also the `--metric` value.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Coverage => "coverage",
            Metric::QdScore => "qd_score",
            Metric::MaxFitness => "max_fitness",
            Metric::MeanFitness => "mean_fitness",
            Metric::Solved => "solved",
            Metric::ProjectedCoverage => "projected_coverage",
            Metric::ProjectedQdScore => "projected_qd_score",
            Metric::AccumulatedProjectedCoverage => "accumulated_projected_coverage",
            Metric::AccumulatedProjectedQdScore => "accumulated_projected_qd_score",
        }
    }

    /// The value of this metric in `record`; `None` where the record has none (no filled
    /// cell, or an environment without a notion of solved).
    pub fn value(self, record: &GenerationRecord) -> Option<f64> {
        match self {
            Metric::Coverage => record.coverage,
            Metric::QdScore => Some(record.qd_score),
            Metric::MaxFitness => record.max_fitness,
            Metric::MeanFitness => record.mean_fitness,
            Metric::Solved => record.solved.map(|s| if s { 1.0 } else { 0.0 }),
            Metric::ProjectedCoverage => record.projected.as_ref().map(|p| p.coverage),
            Metric::ProjectedQdScore => record.projected.as_ref().map(|p| p.qd_score),
            Metric::AccumulatedProjectedCoverage => {
                record.projected.as_ref().map(|p| p.accumulated_coverage)
            }
            Metric::AccumulatedProjectedQdScore => {
                record.projected.as_ref().map(|p| p.accumulated_qd_score)
            }
        }
    }

    /// The metric called `name`.
    ///
    /// # Errors
    /// [`ReportError::UnknownMetric`] for any other name.
    pub fn parse(name: &str) -> Result<Metric, ReportError> {
        Metric::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| ReportError::UnknownMetric {
                name: name.to_owned(),
            })
    }

    /// The allowed names, comma-separated (for messages).
    pub fn names() -> String {
        Metric::ALL.map(Metric::name).join(", ")
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
