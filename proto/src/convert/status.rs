//! `RunStatus` <-> [`StatusReport`] and `LearnerStatus` <-> [`LearnerReport`].
//!
//! Every field travels as is; only the connected workers differ: the wire has no "unknown"
//! (a report read from the database sends 0), and a report read from the wire always has
//! a count.

use crate::v1 as pb;
use elites_common::run_status::{LearnerReport, StatusReport};

impl From<LearnerReport> for pb::LearnerStatus {
    fn from(l: LearnerReport) -> Self {
        pb::LearnerStatus {
            critic_loss: l.critic_loss,
            mean_q: l.mean_q,
            greedy_fitness: l.greedy_fitness,
            replay_size: l.replay_size,
            replay_capacity: l.replay_capacity,
            critic_steps: l.critic_steps,
        }
    }
}

impl From<pb::LearnerStatus> for LearnerReport {
    fn from(l: pb::LearnerStatus) -> Self {
        LearnerReport {
            critic_loss: l.critic_loss,
            mean_q: l.mean_q,
            greedy_fitness: l.greedy_fitness,
            replay_size: l.replay_size,
            replay_capacity: l.replay_capacity,
            critic_steps: l.critic_steps,
        }
    }
}

impl From<StatusReport> for pb::RunStatus {
    fn from(s: StatusReport) -> Self {
        pb::RunStatus {
            run_id: s.run_id,
            state: s.state,
            generation: s.generation,
            generations_total: s.generations_total,
            coverage: s.coverage,
            qd_score: s.qd_score,
            max_fitness: s.max_fitness,
            mean_fitness: s.mean_fitness,
            evaluations: s.evaluations,
            policy_failures: s.policy_failures,
            connected_workers: s.connected_workers.unwrap_or(0) as u32,
            archive_digest: s.archive_digest,
            solved: s.solved,
            filled: s.filled,
            cells: s.cells,
            seed: s.seed,
            environment: s.environment,
            descriptor: s.descriptor,
            learner: s.learner.map(Into::into),
            projected_coverage: s.projected_coverage,
            projected_qd_score: s.projected_qd_score,
            accumulated_projected_coverage: s.accumulated_projected_coverage,
            accumulated_projected_qd_score: s.accumulated_projected_qd_score,
        }
    }
}

impl From<pb::RunStatus> for StatusReport {
    fn from(s: pb::RunStatus) -> Self {
        StatusReport {
            run_id: s.run_id,
            state: s.state,
            generation: s.generation,
            generations_total: s.generations_total,
            coverage: s.coverage,
            qd_score: s.qd_score,
            max_fitness: s.max_fitness,
            mean_fitness: s.mean_fitness,
            solved: s.solved,
            archive_digest: s.archive_digest,
            evaluations: s.evaluations,
            policy_failures: s.policy_failures,
            filled: s.filled,
            cells: s.cells,
            connected_workers: Some(u64::from(s.connected_workers)),
            environment: s.environment,
            descriptor: s.descriptor,
            seed: s.seed,
            learner: s.learner.map(Into::into),
            projected_coverage: s.projected_coverage,
            projected_qd_score: s.projected_qd_score,
            accumulated_projected_coverage: s.accumulated_projected_coverage,
            accumulated_projected_qd_score: s.accumulated_projected_qd_score,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(learner: Option<LearnerReport>) -> StatusReport {
        StatusReport {
            run_id: "run-1".into(),
            state: "running".into(),
            generation: Some(4),
            generations_total: 10,
            coverage: Some(12.5),
            qd_score: 100.0,
            max_fitness: Some(-3.0),
            mean_fitness: Some(-7.5),
            solved: Some(false),
            archive_digest: "ab".repeat(32),
            evaluations: 500,
            policy_failures: 6,
            filled: 125,
            cells: 1000,
            connected_workers: Some(2),
            environment: "point_maze".into(),
            descriptor: "final_xy".into(),
            seed: 7,
            learner,
            projected_coverage: Some(3.5),
            projected_qd_score: Some(-0.0),
            accumulated_projected_coverage: Some(4.0),
            accumulated_projected_qd_score: Some(1e300),
        }
    }

    fn learner() -> LearnerReport {
        LearnerReport {
            critic_loss: 0.125,
            mean_q: -4.5,
            greedy_fitness: Some(-12.25),
            replay_size: 4000,
            replay_capacity: 1_000_000,
            critic_steps: 300,
        }
    }

    #[test]
    fn reports_round_trip_with_and_without_a_learner() {
        for l in [None, Some(learner())] {
            let r = report(l);
            let proto = pb::RunStatus::from(r.clone());
            assert_eq!(proto.learner.is_some(), r.learner.is_some());
            assert_eq!(StatusReport::from(proto), r);
        }
    }

    #[test]
    fn an_unknown_worker_count_travels_as_zero() {
        let r = StatusReport {
            connected_workers: None,
            ..report(None)
        };
        let proto = pb::RunStatus::from(r);
        assert_eq!(proto.connected_workers, 0);
        assert_eq!(StatusReport::from(proto).connected_workers, Some(0));
    }
}
