//! The lease table: which worker holds which task of the generations in progress.
//!
//! A pure state machine driven by its caller, with time passed in as milliseconds
//! on any monotonic clock (the caller's). Each run in progress has a [`Lane`] with at
//! most one generation at a time; the workers are shared by all lanes. It follows the
//! pull protocol:
//!
//! - a worker's poll is its heartbeat and takes up to its free slots of pending tasks,
//!   the lanes in the order their generations began, each lane's tasks in task order;
//! - a lease is a (task, attempt) pair with a deadline; only the current attempt's
//!   result is accepted, late or duplicate results are reported as stale;
//! - an expired lease, or every lease of a worker that stopped polling or said
//!   goodbye, goes back to pending with a new attempt number and does not count
//!   as a failure;
//! - a failure reported by a worker counts toward `max_failures`; past it, the
//!   task is exhausted and the caller decides what to do (stop the run).
//!
//! Nothing here reaches the results of a run: results are told in task order once
//! every task is done, whoever computed them.

use crate::ids::{TaskId, WorkerId};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Timing and retry parameters of the lease table.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaseConfig {
    /// How long a worker may hold a lease before it goes back to pending.
    pub lease_timeout_ms: u64,
    /// A worker not heard from for this long is considered lost.
    pub worker_timeout_ms: u64,
    /// Failures reported by workers before a task is exhausted.
    pub max_failures: u32,
    /// Most leases one worker holds at once: a poll never takes more than the room left.
    pub max_leases_per_worker: u32,
    /// Most workers known at once: [`LeaseTable::register`] refuses more.
    pub max_workers: u32,
}

impl Default for LeaseConfig {
    fn default() -> Self {
        Self {
            lease_timeout_ms: 60_000,
            worker_timeout_ms: 15_000,
            max_failures: 3,
            max_leases_per_worker: 64,
            max_workers: 4096,
        }
    }
}

/// [`LeaseTable::register`] refused a worker: the table knows `max_workers` already.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the coordinator already serves its maximum of {max_workers} workers")]
pub struct TooManyWorkers {
    /// The limit.
    pub max_workers: u32,
}

/// The lane of one run in progress (the caller numbers them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Lane(pub u32);

/// A task handed to a worker: the task and the attempt whose result will be accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lease {
    /// The lane of the task's run.
    pub lane: Lane,
    /// The leased task.
    pub task: TaskId,
    /// Attempt number (1 for the first lease of the task).
    pub attempt: u32,
    /// Deadline of the lease on the caller's clock.
    pub deadline_ms: u64,
}

/// What became of a reported result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    /// The result of the current attempt: accept it.
    Accepted,
    /// An older attempt, a duplicate, or a task of another generation or lane: drop it.
    Stale,
}

/// What became of a reported failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureOutcome {
    /// The task went back to pending.
    Retried {
        /// Failures counted so far.
        failures: u32,
    },
    /// The task failed `max_failures` times.
    Exhausted,
    /// Not the current attempt: ignored.
    Stale,
}

/// Leases returned to pending by a [`LeaseTable::tick`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TickReport {
    /// Tasks whose lease passed its deadline.
    pub expired: Vec<(Lane, TaskId)>,
    /// Workers considered lost (not heard from within the worker timeout).
    pub lost_workers: Vec<WorkerId>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Pending,
    Leased { worker: WorkerId, deadline_ms: u64 },
    Done,
}

#[derive(Debug, Clone, Copy)]
struct TaskState {
    slot: Slot,
    attempt: u32,
    failures: u32,
}

#[derive(Debug, Clone)]
struct WorkerState {
    last_seen_ms: u64,
    leases: BTreeSet<(Lane, u32)>,
    /// Whether the worker polled at least once since it registered.
    polled: bool,
}

/// The generation in progress in one lane.
#[derive(Debug, Clone)]
struct Batch {
    generation: u64,
    tasks: Vec<TaskState>,
    pending: VecDeque<u32>,
    done: usize,
    /// When the generation began, in begin order: polls serve older batches first.
    order: u64,
}

impl Batch {
    /// Puts a task back to pending, keeping task order among pending tasks.
    fn requeue(&mut self, index: u32) {
        let at = self.pending.partition_point(|&i| i < index);
        self.pending.insert(at, index);
    }
}

/// The lease table of the runs a coordinator serves.
#[derive(Debug, Clone)]
pub struct LeaseTable {
    config: LeaseConfig,
    batches: BTreeMap<Lane, Batch>,
    next_order: u64,
    workers: BTreeMap<WorkerId, WorkerState>,
}

impl LeaseTable {
    /// An empty table with no generation in progress.
    pub fn new(config: LeaseConfig) -> Self {
        Self {
            config,
            batches: BTreeMap::new(),
            next_order: 0,
            workers: BTreeMap::new(),
        }
    }

    /// The table's configuration.
    pub fn config(&self) -> &LeaseConfig {
        &self.config
    }

    /// Starts `generation` in `lane` with `n_tasks` pending tasks; any lease of the
    /// lane's previous generation becomes stale.
    pub fn begin_generation(&mut self, lane: Lane, generation: u64, n_tasks: u32) {
        self.drop_leases_of(lane);
        let order = self.next_order;
        self.next_order += 1;
        self.batches.insert(
            lane,
            Batch {
                generation,
                tasks: vec![
                    TaskState {
                        slot: Slot::Pending,
                        attempt: 0,
                        failures: 0,
                    };
                    n_tasks as usize
                ],
                pending: (0..n_tasks).collect(),
                done: 0,
                order,
            },
        );
    }

    /// Ends the lane's generation: every later result of it is stale.
    pub fn end_generation(&mut self, lane: Lane) {
        self.batches.remove(&lane);
        self.drop_leases_of(lane);
    }

    fn drop_leases_of(&mut self, lane: Lane) {
        for w in self.workers.values_mut() {
            w.leases.retain(|&(l, _)| l != lane);
        }
    }

    /// The generation in progress in `lane`, if any.
    pub fn generation(&self, lane: Lane) -> Option<u64> {
        self.batches.get(&lane).map(|b| b.generation)
    }

    /// Registers `worker` (or records that a known one is alive), unless the table
    /// already knows `max_workers` others.
    pub fn register(&mut self, worker: WorkerId, now_ms: u64) -> Result<(), TooManyWorkers> {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.last_seen_ms = now_ms;
            return Ok(());
        }
        if self.workers.len() >= self.config.max_workers as usize {
            return Err(TooManyWorkers {
                max_workers: self.config.max_workers,
            });
        }
        self.workers.insert(
            worker,
            WorkerState {
                last_seen_ms: now_ms,
                leases: BTreeSet::new(),
                polled: false,
            },
        );
        Ok(())
    }

    /// Records a sign of life of a known worker; an unknown one stays unknown.
    fn seen(&mut self, worker: WorkerId, now_ms: u64) {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.last_seen_ms = now_ms;
        }
    }

    /// Whether `worker` is known (registered and not lost or gone).
    pub fn knows(&self, worker: WorkerId) -> bool {
        self.workers.contains_key(&worker)
    }

    /// Number of workers that polled at least once and were heard from within the
    /// worker timeout (registrations that never polled are not counted).
    pub fn connected_workers(&self) -> usize {
        self.workers.values().filter(|w| w.polled).count()
    }

    /// Number of leases `worker` holds.
    pub fn held_by(&self, worker: WorkerId) -> usize {
        self.workers.get(&worker).map_or(0, |w| w.leases.len())
    }

    /// A poll from a known `worker` with `free_slots`: the heartbeat, and up to that many
    /// leases of pending tasks (the lanes in the order their generations began, tasks in
    /// task order), never more than the worker's room under `max_leases_per_worker`. An
    /// unknown worker gets nothing and stays unknown.
    pub fn poll(&mut self, worker: WorkerId, free_slots: u32, now_ms: u64) -> Vec<Lease> {
        let cap = self.config.max_leases_per_worker as usize;
        let Some(w) = self.workers.get_mut(&worker) else {
            return Vec::new();
        };
        w.last_seen_ms = now_ms;
        w.polled = true;
        let room = cap.saturating_sub(w.leases.len()).min(free_slots as usize);
        let deadline_ms = now_ms.saturating_add(self.config.lease_timeout_ms);
        let mut leases = Vec::new();
        if room == 0 {
            return leases;
        }
        let mut lanes: Vec<(u64, Lane)> = self
            .batches
            .iter()
            .filter(|(_, b)| !b.pending.is_empty())
            .map(|(&lane, b)| (b.order, lane))
            .collect();
        lanes.sort_unstable();
        for (_, lane) in lanes {
            let Some(batch) = self.batches.get_mut(&lane) else {
                continue;
            };
            while leases.len() < room {
                let Some(index) = batch.pending.pop_front() else {
                    break;
                };
                let task = &mut batch.tasks[index as usize];
                task.attempt += 1;
                task.slot = Slot::Leased {
                    worker,
                    deadline_ms,
                };
                if let Some(w) = self.workers.get_mut(&worker) {
                    w.leases.insert((lane, index));
                }
                leases.push(Lease {
                    lane,
                    task: TaskId {
                        generation: batch.generation,
                        index,
                    },
                    attempt: task.attempt,
                    deadline_ms,
                });
            }
            if leases.len() == room {
                break;
            }
        }
        leases
    }

    /// The task's index and holder if (`lane`, `task`, `attempt`) is the lease currently
    /// out.
    fn current(&self, lane: Lane, task: TaskId, attempt: u32) -> Option<(usize, WorkerId)> {
        let batch = self
            .batches
            .get(&lane)
            .filter(|b| b.generation == task.generation)?;
        let state = batch.tasks.get(task.index as usize)?;
        match state.slot {
            Slot::Leased { worker, .. } if state.attempt == attempt => {
                Some((task.index as usize, worker))
            }
            _ => None,
        }
    }

    /// Whether (`lane`, `task`, `attempt`) is the lease currently out (its result would be
    /// accepted).
    pub fn is_current(&self, lane: Lane, task: TaskId, attempt: u32) -> bool {
        self.current(lane, task, attempt).is_some()
    }

    /// A result of (`lane`, `task`, `attempt`) reported by `worker`; accepted only from
    /// the worker holding that lease.
    pub fn complete(
        &mut self,
        worker: WorkerId,
        (lane, task): (Lane, TaskId),
        attempt: u32,
        now_ms: u64,
    ) -> Completion {
        self.seen(worker, now_ms);
        let Some((index, holder)) = self
            .current(lane, task, attempt)
            .filter(|&(_, h)| h == worker)
        else {
            return Completion::Stale;
        };
        if let Some(batch) = self.batches.get_mut(&lane) {
            batch.tasks[index].slot = Slot::Done;
            batch.done += 1;
        }
        if let Some(w) = self.workers.get_mut(&holder) {
            w.leases.remove(&(lane, task.index));
        }
        Completion::Accepted
    }

    /// A failure of (`lane`, `task`, `attempt`) reported by `worker`; counted only from
    /// the worker holding that lease.
    pub fn fail(
        &mut self,
        worker: WorkerId,
        (lane, task): (Lane, TaskId),
        attempt: u32,
        now_ms: u64,
    ) -> FailureOutcome {
        self.seen(worker, now_ms);
        let Some((index, holder)) = self
            .current(lane, task, attempt)
            .filter(|&(_, h)| h == worker)
        else {
            return FailureOutcome::Stale;
        };
        if let Some(w) = self.workers.get_mut(&holder) {
            w.leases.remove(&(lane, task.index));
        }
        let max_failures = self.config.max_failures;
        let Some(batch) = self.batches.get_mut(&lane) else {
            return FailureOutcome::Stale;
        };
        let state = &mut batch.tasks[index];
        state.failures += 1;
        if state.failures >= max_failures {
            state.slot = Slot::Done;
            return FailureOutcome::Exhausted;
        }
        state.slot = Slot::Pending;
        let failures = state.failures;
        batch.requeue(index as u32);
        FailureOutcome::Retried { failures }
    }

    /// Returns every lease of `worker` to pending and forgets it (goodbye or loss).
    pub fn remove_worker(&mut self, worker: WorkerId) -> Vec<(Lane, TaskId)> {
        let Some(state) = self.workers.remove(&worker) else {
            return Vec::new();
        };
        let mut returned = Vec::new();
        for (lane, index) in state.leases {
            let Some(batch) = self.batches.get_mut(&lane) else {
                continue;
            };
            if let Some(task) = batch.tasks.get_mut(index as usize)
                && matches!(task.slot, Slot::Leased { worker: w, .. } if w == worker)
            {
                task.slot = Slot::Pending;
                batch.requeue(index);
                returned.push((
                    lane,
                    TaskId {
                        generation: batch.generation,
                        index,
                    },
                ));
            }
        }
        returned
    }

    /// Expires leases past their deadline and workers not heard from within the worker
    /// timeout; their tasks go back to pending.
    pub fn tick(&mut self, now_ms: u64) -> TickReport {
        let mut report = TickReport::default();
        let lost: Vec<WorkerId> = self
            .workers
            .iter()
            .filter(|(_, w)| now_ms.saturating_sub(w.last_seen_ms) > self.config.worker_timeout_ms)
            .map(|(&id, _)| id)
            .collect();
        for worker in lost {
            report.expired.extend(self.remove_worker(worker));
            report.lost_workers.push(worker);
        }
        for (&lane, batch) in &mut self.batches {
            for index in 0..batch.tasks.len() {
                if let Slot::Leased {
                    worker,
                    deadline_ms,
                } = batch.tasks[index].slot
                    && now_ms >= deadline_ms
                {
                    batch.tasks[index].slot = Slot::Pending;
                    if let Some(w) = self.workers.get_mut(&worker) {
                        w.leases.remove(&(lane, index as u32));
                    }
                    batch.requeue(index as u32);
                    report.expired.push((
                        lane,
                        TaskId {
                            generation: batch.generation,
                            index: index as u32,
                        },
                    ));
                }
            }
        }
        report
    }

    /// Tasks of the lane's generation not yet done.
    pub fn remaining(&self, lane: Lane) -> usize {
        self.batches
            .get(&lane)
            .map_or(0, |b| b.tasks.len() - b.done)
    }

    /// Number of tasks of every lane waiting for a worker.
    pub fn pending(&self) -> usize {
        self.batches.values().map(|b| b.pending.len()).sum()
    }

    /// Whether every task of the lane's generation is done.
    pub fn is_complete(&self, lane: Lane) -> bool {
        self.batches
            .get(&lane)
            .is_some_and(|b| b.done == b.tasks.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table with short timeouts that knows W1 and W2.
    fn table() -> LeaseTable {
        let mut t = LeaseTable::new(LeaseConfig {
            lease_timeout_ms: 100,
            worker_timeout_ms: 1_000,
            max_failures: 2,
            ..LeaseConfig::default()
        });
        t.register(W1, 0).unwrap();
        t.register(W2, 0).unwrap();
        t
    }

    const L: Lane = Lane(0);
    const W1: WorkerId = WorkerId(1);
    const W2: WorkerId = WorkerId(2);

    #[test]
    fn poll_hands_out_tasks_in_order_up_to_free_slots() {
        let mut t = table();
        t.begin_generation(L, 3, 5);
        let a = t.poll(W1, 2, 0);
        assert_eq!(
            a.iter().map(|l| l.task.index).collect::<Vec<_>>(),
            vec![0, 1]
        );
        assert!(a.iter().all(|l| l.attempt == 1 && l.task.generation == 3));
        let b = t.poll(W2, 10, 0);
        assert_eq!(
            b.iter().map(|l| l.task.index).collect::<Vec<_>>(),
            vec![2, 3, 4]
        );
        assert!(t.poll(W1, 1, 0).is_empty());
    }

    #[test]
    fn only_the_current_attempt_is_accepted_once() {
        let mut t = table();
        t.begin_generation(L, 0, 1);
        let l = t.poll(W1, 1, 0)[0];
        assert_eq!(
            t.complete(W1, (L, l.task), l.attempt + 1, 1),
            Completion::Stale
        );
        assert_eq!(
            t.complete(W1, (L, l.task), l.attempt, 1),
            Completion::Accepted
        );
        assert_eq!(t.complete(W1, (L, l.task), l.attempt, 2), Completion::Stale);
        assert!(t.is_complete(L));
    }

    #[test]
    fn only_the_holder_completes_a_lease() {
        let mut t = table();
        t.begin_generation(L, 0, 1);
        let l = t.poll(W1, 1, 0)[0];
        assert_eq!(t.complete(W2, (L, l.task), l.attempt, 1), Completion::Stale);
        assert_eq!(t.fail(W2, (L, l.task), l.attempt, 1), FailureOutcome::Stale);
        // An unknown worker does not become known by reporting.
        assert!(!t.knows(WorkerId(9)));
        assert_eq!(
            t.complete(WorkerId(9), (L, l.task), l.attempt, 1),
            Completion::Stale
        );
        assert!(!t.knows(WorkerId(9)));
        assert_eq!(
            t.complete(W1, (L, l.task), l.attempt, 1),
            Completion::Accepted
        );
    }

    #[test]
    fn expired_lease_is_reissued_and_old_attempt_dropped() {
        let mut t = table();
        t.begin_generation(L, 0, 2);
        let first = t.poll(W1, 1, 0)[0];
        let report = t.tick(100);
        assert_eq!(report.expired, vec![(L, first.task)]);
        let again = t.poll(W2, 1, 100)[0];
        assert_eq!(again.task, first.task);
        assert_eq!(again.attempt, 2);
        assert_eq!(
            t.complete(W1, (L, first.task), first.attempt, 101),
            Completion::Stale
        );
        assert_eq!(
            t.complete(W2, (L, again.task), again.attempt, 101),
            Completion::Accepted
        );
    }

    #[test]
    fn lost_worker_returns_leases_without_failure() {
        let mut t = table();
        t.begin_generation(L, 0, 3);
        let l = t.poll(W1, 3, 0);
        assert_eq!(l.len(), 3);
        t.poll(W2, 0, 900);
        let report = t.tick(1_001);
        assert_eq!(report.lost_workers, vec![W1]);
        assert_eq!(report.expired.len(), 3);
        assert_eq!(t.pending(), 3);
        assert_eq!(t.connected_workers(), 1);
        // requeued in task order
        let again = t.poll(W2, 3, 1_002);
        assert_eq!(
            again.iter().map(|l| l.task.index).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
    }

    #[test]
    fn goodbye_returns_leases_in_task_order() {
        let mut t = table();
        t.begin_generation(L, 0, 4);
        let _ = t.poll(W1, 1, 0);
        let _ = t.poll(W2, 2, 0);
        let _ = t.poll(W1, 1, 0);
        assert_eq!(t.remove_worker(W1).len(), 2);
        let again = t.poll(W2, 4, 1);
        assert_eq!(
            again.iter().map(|l| l.task.index).collect::<Vec<_>>(),
            vec![0, 3]
        );
    }

    #[test]
    fn failures_count_toward_the_limit() {
        let mut t = table();
        t.begin_generation(L, 0, 1);
        let l = t.poll(W1, 1, 0)[0];
        assert_eq!(
            t.fail(W1, (L, l.task), l.attempt, 1),
            FailureOutcome::Retried { failures: 1 }
        );
        let l = t.poll(W1, 1, 2)[0];
        assert_eq!(
            t.fail(W1, (L, l.task), l.attempt, 3),
            FailureOutcome::Exhausted
        );
        assert_eq!(t.fail(W1, (L, l.task), l.attempt, 3), FailureOutcome::Stale);
    }

    #[test]
    fn results_of_another_generation_are_stale() {
        let mut t = table();
        t.begin_generation(L, 0, 1);
        let l = t.poll(W1, 1, 0)[0];
        t.begin_generation(L, 1, 1);
        assert_eq!(t.complete(W1, (L, l.task), l.attempt, 1), Completion::Stale);
        assert!(!t.is_complete(L));
        t.end_generation(L);
        assert!(t.poll(W1, 1, 2).is_empty());
    }

    #[test]
    fn lanes_are_served_in_the_order_their_generations_began() {
        let mut t = table();
        let (a, b) = (Lane(7), Lane(2));
        t.begin_generation(a, 4, 2);
        t.begin_generation(b, 0, 3);
        let first = t.poll(W1, 3, 0);
        let got: Vec<_> = first.iter().map(|l| (l.lane, l.task.index)).collect();
        assert_eq!(got, vec![(a, 0), (a, 1), (b, 0)]);
        assert_eq!(first[2].task.generation, 0);
        // A result of one lane's task does not complete the other lane's.
        assert_eq!(
            t.complete(W1, (b, first[0].task), first[0].attempt, 1),
            Completion::Stale
        );
        for l in &first[..2] {
            assert_eq!(
                t.complete(W1, (a, l.task), l.attempt, 1),
                Completion::Accepted
            );
        }
        assert!(t.is_complete(a) && !t.is_complete(b));
        assert_eq!((t.remaining(a), t.remaining(b)), (0, 3));
        // Ending one lane leaves the other's leases alone.
        t.end_generation(a);
        assert_eq!(t.held_by(W1), 1);
        assert_eq!(t.generation(a), None);
        assert_eq!(t.generation(b), Some(0));
        let lost = t.remove_worker(W1);
        assert_eq!(lost, vec![(b, first[2].task)]);
        assert_eq!(t.pending(), 3);
    }

    #[test]
    fn a_worker_never_holds_more_than_its_cap() {
        let mut t = LeaseTable::new(LeaseConfig {
            max_leases_per_worker: 3,
            ..LeaseConfig::default()
        });
        t.register(W1, 0).unwrap();
        t.register(W2, 0).unwrap();
        t.begin_generation(L, 0, 10);
        assert_eq!(t.poll(W1, u32::MAX, 0).len(), 3);
        assert!(t.poll(W1, u32::MAX, 1).is_empty());
        assert_eq!(t.held_by(W1), 3);
        // Another worker gets the rest of its room.
        assert_eq!(t.poll(W2, 2, 1).len(), 2);
        // Completing a lease makes room for one more.
        let l = t.poll(W2, 5, 2);
        assert_eq!(l.len(), 1);
        assert_eq!(
            t.complete(W2, (L, l[0].task), l[0].attempt, 3),
            Completion::Accepted
        );
        assert_eq!(t.poll(W2, 5, 4).len(), 1);
    }

    #[test]
    fn registrations_are_bounded_and_only_polling_workers_count_as_connected() {
        let mut t = LeaseTable::new(LeaseConfig {
            max_workers: 2,
            ..LeaseConfig::default()
        });
        t.register(W1, 0).unwrap();
        t.register(W2, 0).unwrap();
        assert_eq!(
            t.register(WorkerId(3), 0),
            Err(TooManyWorkers { max_workers: 2 })
        );
        // A known worker may register again (it is only touched).
        t.register(W1, 1).unwrap();
        assert_eq!(t.connected_workers(), 0);
        t.poll(W1, 0, 2);
        assert_eq!(t.connected_workers(), 1);
        // Registrations that never poll expire like lost workers and free their place.
        let report = t.tick(2 + LeaseConfig::default().worker_timeout_ms + 1);
        assert_eq!(report.lost_workers, vec![W1, W2]);
        t.register(WorkerId(3), 20_000).unwrap();
        // An unknown worker's poll leases nothing and does not register it.
        t.begin_generation(L, 0, 1);
        assert!(t.poll(WorkerId(4), 1, 20_001).is_empty());
        assert!(!t.knows(WorkerId(4)));
    }
}
