//! A solution stored in an archive cell, and why an elite or a batch cannot enter the
//! archive.

use crate::ids::CellIndex;
use std::fmt;

/// A solution stored in a cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Elite {
    /// Policy parameters.
    pub genome: Vec<f32>,
    /// Episode return.
    pub fitness: f32,
    /// Behaviour descriptor; its length is the archive's dimension.
    pub descriptor: Vec<f32>,
    /// Reference descriptor `φ′` of the projected metrics ([`crate::qd::projected`]);
    /// empty for environments without a reference space. Not hashed by the archive digest.
    pub projected: Vec<f32>,
    /// Whether the episode reached the goal; `None` for environments without a goal.
    pub reached_goal: Option<bool>,
    /// Generation that produced the elite (0 is the initial population).
    pub generation: u64,
}

/// The part of an elite that failed validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EliteField {
    /// The fitness.
    Fitness,
    /// A descriptor value.
    Descriptor,
    /// A genome value.
    Genome,
}

impl fmt::Display for EliteField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Fitness => "fitness",
            Self::Descriptor => "descriptor",
            Self::Genome => "genome",
        })
    }
}

/// Why an elite cannot enter the archive.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InvalidElite {
    /// The descriptor does not have the archive's dimension.
    #[error("descriptor has {actual} values, the archive's dimension is {expected}")]
    DescriptorLength { expected: usize, actual: usize },
    /// A value is NaN or infinite.
    #[error("{field} value {index} is not finite")]
    NotFinite { field: EliteField, index: usize },
}

/// Errors of the archive; on error nothing was changed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArchiveError {
    /// A row of a batch is invalid.
    #[error("batch row {row}: {reason}")]
    InvalidRow { row: usize, reason: InvalidElite },
    /// An elite to restore is invalid.
    #[error("elite restored into cell {cell}: {reason}")]
    InvalidRestore {
        cell: CellIndex,
        reason: InvalidElite,
    },
    /// The cell does not exist.
    #[error("cell {cell} is out of range: the archive has {cells} cells")]
    CellOutOfRange { cell: CellIndex, cells: usize },
    /// The cell search failed (a Sinkhorn input it could not use).
    #[error("cannot find the cells of the batch: {reason}")]
    CellSearch { reason: String },
}
