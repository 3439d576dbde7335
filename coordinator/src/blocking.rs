//! Synchronous CPU-heavy work inside async code, without starving the runtime's other tasks
//! (the heartbeat timer, the gRPC service).

use tokio::runtime::{Handle, RuntimeFlavor};

/// Runs `work` in place. On a multi-threaded runtime the worker thread first hands its other
/// tasks to the rest of the runtime ([`tokio::task::block_in_place`]); on a current-thread
/// runtime, or outside any runtime, `work` simply runs.
pub fn cpu_bound<R>(work: impl FnOnce() -> R) -> R {
    match Handle::try_current().map(|h| h.runtime_flavor()) {
        Ok(RuntimeFlavor::MultiThread) => tokio::task::block_in_place(work),
        _ => work(),
    }
}
