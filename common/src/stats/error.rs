//! The errors of the statistics kernels.

/// Why a statistic could not be computed from its inputs.
///
/// `sample` numbers the input samples from 0: for the Mann–Whitney test 0 is `x` and 1
/// is `y`; for a critical-difference diagram it is the group's index; for a bootstrap
/// it is the row (seed) of the matrix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    /// A sample has no values.
    #[error("sample {sample} is empty")]
    EmptySample { sample: usize },
    /// A value is NaN.
    #[error("value {position} of sample {sample} is NaN")]
    NotANumber { sample: usize, position: usize },
    /// A value is infinite where a mean is taken.
    #[error("value {position} of sample {sample} is infinite")]
    Infinite { sample: usize, position: usize },
    /// Fewer than two groups to compare.
    #[error("{groups} group(s) given; a comparison needs at least 2")]
    TooFewGroups { groups: usize },
    /// Two groups carry the same label.
    #[error("groups {first} and {second} share the label {label:?}")]
    DuplicateLabel {
        label: String,
        first: usize,
        second: usize,
    },
    /// The significance level is not in (0, 1).
    #[error("alpha {alpha} is not in (0, 1)")]
    InvalidAlpha { alpha: f64 },
    /// A matrix of p-values is not `k x k` for `k` groups.
    #[error("p-value matrix has {len} entries, expected {k} x {k}")]
    PValueShape { k: usize, len: usize },
    /// A p-value is NaN or outside [0, 1].
    #[error("p-value at ({row}, {col}) is {value}, not in [0, 1]")]
    InvalidPValue { row: usize, col: usize, value: f64 },
    /// An order of groups is not a permutation of `0..k`.
    #[error("order is not a permutation of 0..{k}")]
    NotAPermutation { k: usize },
    /// A matrix's length is not a multiple of its number of rows (or has no column).
    #[error("{len} values do not form {rows} rows of at least one column")]
    MatrixShape { rows: usize, len: usize },
    /// A bootstrap with no resample.
    #[error("the bootstrap needs at least one resample")]
    NoResamples,
    /// More seeds than a resample index can address (`u32`).
    #[error("{rows} rows exceed the u32 range of resample indices")]
    TooManyRows { rows: usize },
    /// The confidence level is not in (0, 100) percent.
    #[error("confidence {percent}% is not in (0, 100)")]
    InvalidConfidence { percent: f64 },
}
