//! Why an analysis of a population could not be carried out.

use thiserror::Error;

/// Invalid input to [`mds`](super::mds) or [`separation`](super::separation).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AnalysisError {
    /// The dissimilarity matrix is not square.
    #[error("the dissimilarity matrix is {rows} x {cols}, not square")]
    NotSquare {
        /// Number of rows.
        rows: usize,
        /// Number of columns.
        cols: usize,
    },
    /// `d[i][j]` and `d[j][i]` differ by more than the symmetry tolerance.
    #[error(
        "the dissimilarity matrix is not symmetric: d[{i}][{j}] = {upper} but d[{j}][{i}] = {lower}"
    )]
    NotSymmetric {
        /// Row of the upper-triangle entry (`i < j`).
        i: usize,
        /// Column of the upper-triangle entry.
        j: usize,
        /// `d[i][j]`.
        upper: f64,
        /// `d[j][i]`.
        lower: f64,
    },
    /// A dissimilarity is NaN or infinite.
    #[error("dissimilarity d[{i}][{j}] = {value} is not finite")]
    NonFiniteEntry {
        /// Row of the entry.
        i: usize,
        /// Column of the entry.
        j: usize,
        /// The offending value.
        value: f64,
    },
    /// A dissimilarity is negative.
    #[error("dissimilarity d[{i}][{j}] = {value} is negative")]
    NegativeEntry {
        /// Row of the entry.
        i: usize,
        /// Column of the entry.
        j: usize,
        /// The offending value.
        value: f64,
    },
    /// A diagonal entry (the dissimilarity of a point to itself) is not zero.
    #[error("diagonal entry d[{i}][{i}] = {value} is not zero")]
    NonZeroDiagonal {
        /// Index of the point.
        i: usize,
        /// The offending value.
        value: f64,
    },
    /// An input has fewer points than the analysis needs.
    #[error("{what} has {got} points, at least {min} needed")]
    TooFewPoints {
        /// Which input (`"the dissimilarity matrix"`, `"point set a"`, ...).
        what: &'static str,
        /// Number of points given.
        got: usize,
        /// Number of points needed.
        min: usize,
    },
    /// An embedding does not have one row per point of the dissimilarity matrix.
    #[error("the embedding has {rows} rows but the dissimilarity matrix has {points} points")]
    EmbeddingShape {
        /// Rows of the embedding.
        rows: usize,
        /// Points of the dissimilarity matrix.
        points: usize,
    },
    /// A point of a planar set has a NaN or infinite coordinate.
    #[error("point {index} of set {set} is not finite: ({x}, {y})")]
    NonFinitePoint {
        /// `"a"` or `"b"` (`"points"` for a single set).
        set: &'static str,
        /// Position of the point in its set.
        index: usize,
        /// Its first coordinate.
        x: f64,
        /// Its second coordinate.
        y: f64,
    },
    /// An option is out of its range.
    #[error("{name} = {value} is invalid: {reason}")]
    BadParameter {
        /// Name of the option.
        name: &'static str,
        /// Its value, as written by `Display`.
        value: String,
        /// What the option must satisfy.
        reason: &'static str,
    },
    /// A required input is empty.
    #[error("the {what} is empty")]
    Empty {
        /// What is empty.
        what: &'static str,
    },
    /// An index is past the end.
    #[error("{what} {index} is out of range: there are {len}")]
    IndexOutOfRange {
        /// What the index is.
        what: &'static str,
        /// The index.
        index: usize,
        /// How many there are.
        len: usize,
    },
    /// A row of a point set has another length than the first.
    #[error("row {row} has {len} values, row 0 has {expected}")]
    RaggedRows {
        /// The row.
        row: usize,
        /// Its length.
        len: usize,
        /// The first row's length.
        expected: usize,
    },
    /// A value of an input is NaN or infinite.
    #[error("{what} at row {row}, column {col} is not finite: {value}")]
    NonFinite {
        /// What the value is.
        what: &'static str,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
        /// The value.
        value: f64,
    },
    /// A request does not fit what the analysis needs.
    #[error("{name}: {problem}")]
    Parameter {
        /// The setting or input.
        name: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// Episodes that cannot be aggregated or compared.
    #[error("{0}")]
    Episode(String),
    /// A distance kernel refused its inputs.
    #[error("{0}")]
    Distance(String),
    /// A policy could not be evaluated.
    #[error("{0}")]
    Evaluation(String),
}
