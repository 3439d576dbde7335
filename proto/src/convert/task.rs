//! `Task` <-> [`WorkTask`].

use super::error::{MessageError, floats};
use crate::v1 as pb;
use elites_common::codec::f32s_to_bytes;
use elites_common::ids::{RunId, TaskId};
use elites_common::task::WorkTask;

/// The wire form of a leased task, with the lease's duration.
pub fn task_to_proto(task: WorkTask, lease_ms: u32) -> pb::Task {
    pb::Task {
        run_id: task.run_id.0,
        generation: task.task.generation,
        index: task.task.index,
        attempt: task.attempt,
        spec_hash: task.spec_hash,
        genome: f32s_to_bytes(&task.genome),
        seed: task.seed,
        lease_ms,
    }
}

impl TryFrom<pb::Task> for WorkTask {
    type Error = MessageError;

    fn try_from(t: pb::Task) -> Result<Self, MessageError> {
        let task = TaskId {
            generation: t.generation,
            index: t.index,
        };
        let genome = floats("genome", &t.genome).map_err(|fault| fault.about("task", task))?;
        Ok(WorkTask {
            run_id: RunId(t.run_id),
            task,
            attempt: t.attempt,
            spec_hash: t.spec_hash,
            genome: genome.into(),
            seed: t.seed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tasks_round_trip_and_partial_genomes_are_refused() {
        let task = WorkTask {
            run_id: RunId("r1".into()),
            task: TaskId {
                generation: 4,
                index: 9,
            },
            attempt: 2,
            spec_hash: "abc".into(),
            genome: vec![1.5f32, -0.0, 3e-9].into(),
            seed: 77,
        };
        let wire = task_to_proto(task.clone(), 1500);
        assert_eq!(wire.lease_ms, 1500);
        let back = WorkTask::try_from(wire.clone()).unwrap();
        assert_eq!(back.run_id, task.run_id);
        assert_eq!(back.task, task.task);
        assert_eq!((back.attempt, back.seed), (2, 77));
        assert_eq!(back.spec_hash, "abc");
        let bits = |g: &[f32]| g.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.genome), bits(&task.genome));
        let mut broken = wire;
        broken.genome.pop();
        let e = WorkTask::try_from(broken).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid task of task g4/t9: genome has 11 bytes, not a whole number of f32"
        );
    }
}
