//! Conversions between the `elites.v1` messages and the domain types of
//! `elites_common` (`task`, `run_status`, `archive`), both directions, one file per
//! message family. Float arrays travel as little-endian bytes
//! ([`elites_common::codec`]); free text is cut to
//! [`elites_common::task::MAX_MESSAGE_BYTES`].
//!
//! Only the wire format is checked here (whole f32s, a present outcome, a spec matching
//! its hash); the coordinator's engine checks the content against the run.

mod elite;
mod error;
mod result;
mod spec;
mod status;
mod task;
mod verdict;

pub use elite::{elite_from_proto, elite_to_proto};
pub use error::{MessageError, WireError};
pub use spec::spec_from_proto;
pub use task::task_to_proto;
pub use verdict::{verdicts_from_proto, verdicts_to_proto};
