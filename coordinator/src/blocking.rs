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

#[cfg(test)]
mod tests {
    use super::cpu_bound;

    #[test]
    fn runs_on_every_kind_of_runtime_and_outside_one() {
        assert_eq!(cpu_bound(|| 1), 1);
        let current = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        assert_eq!(current.block_on(async { cpu_bound(|| 2) }), 2);
        let multi = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .build()
            .unwrap();
        let on_worker = multi.block_on(async { tokio::spawn(async { cpu_bound(|| 3) }).await });
        assert_eq!(on_worker.unwrap(), 3);
    }
}
