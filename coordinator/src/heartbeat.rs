//! The heartbeat of a run's coordinator: a timer task that writes the run's heartbeat at a
//! fixed interval, whatever the generation loop is doing (setting up a generation, waiting for
//! results, inserting them, training the learner), and stops the run when its claim is lost.

use crate::driver::unix_ms;
use crate::storage::{Store, StoreError};
use std::time::Duration;
use tokio::task::JoinHandle;
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;

/// A running heartbeat timer; [`Heartbeat::stop`] ends it.
pub struct Heartbeat {
    stop: CancellationToken,
    task: JoinHandle<Option<StoreError>>,
}

impl Heartbeat {
    /// Starts writing the heartbeat of `run_id` into `store` every `every`, the first one
    /// `every` from now.
    ///
    /// When the store reports that this process no longer owns the run (or that the run is
    /// gone), the timer cancels `lost` and ends; [`Heartbeat::stop`] then returns that error.
    /// Other failures (a database busy beyond its timeout) are logged and tried again at the
    /// next tick.
    pub fn start(
        store: Store,
        run_id: String,
        every: Duration,
        lost: CancellationToken,
    ) -> Heartbeat {
        let stop = CancellationToken::new();
        let stopped = stop.clone();
        let task = tokio::spawn(async move {
            let mut ticks = tokio::time::interval_at(tokio::time::Instant::now() + every, every);
            ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
            loop {
                tokio::select! {
                    () = stopped.cancelled() => return None,
                    _ = ticks.tick() => {}
                }
                match store.heartbeat(&run_id, unix_ms()).await {
                    Ok(()) => {}
                    Err(e @ (StoreError::ClaimLost { .. } | StoreError::UnknownRun { .. })) => {
                        lost.cancel();
                        return Some(e);
                    }
                    Err(e) => tracing::warn!("run {run_id}: heartbeat not written: {e}"),
                }
            }
        });
        Heartbeat { stop, task }
    }

    /// Stops the timer (after the write in progress, if any). Returns the error that ended
    /// it early: the run's claim was lost.
    pub async fn stop(self) -> Option<StoreError> {
        self.stop.cancel();
        match self.task.await {
            Ok(lost) => lost,
            Err(e) => {
                tracing::warn!("heartbeat task failed: {e}");
                None
            }
        }
    }
}
