//! What can be wrong with a message's wire form.

use elites_common::ids::TaskId;

/// A message field that does not decode.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// A float array whose byte length is not a multiple of 4.
    #[error("{field} has {bytes} bytes, not a whole number of f32")]
    PartialFloats {
        /// The field.
        field: &'static str,
        /// Its length in bytes.
        bytes: usize,
    },
    /// A result with neither an evaluation nor a failure.
    #[error("neither an evaluation nor an error")]
    NoOutcome,
    /// Occupancy centroids of an impossible shape.
    #[error("occupancy centroids are malformed: {0}")]
    Centroids(#[from] elites_common::cvt::CvtError),
    /// An evaluation spec that does not decode or does not match its hash.
    #[error(transparent)]
    Spec(#[from] elites_common::task::SpecError),
}

/// A message about one task that does not decode.
#[derive(Debug, thiserror::Error)]
#[error("invalid {message} of task {task}: {fault}")]
pub struct MessageError {
    /// Which message: `task` or `result`.
    pub message: &'static str,
    /// The task it is about.
    pub task: TaskId,
    /// What is wrong.
    pub fault: WireError,
}

impl WireError {
    /// This fault as the fault of `message` (`task` or `result`) about `task`.
    pub(crate) fn about(self, message: &'static str, task: TaskId) -> MessageError {
        MessageError {
            message,
            task,
            fault: self,
        }
    }
}

/// `bytes` as floats, or the field's [`WireError::PartialFloats`].
pub(crate) fn floats(field: &'static str, bytes: &[u8]) -> Result<Vec<f32>, WireError> {
    elites_common::codec::bytes_to_f32s(bytes).ok_or(WireError::PartialFloats {
        field,
        bytes: bytes.len(),
    })
}
