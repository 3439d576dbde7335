//! The status of a run as users see it, filled in from the coordinator's records: one
//! shape ([`StatusReport`], in `elites_common::run_status`) for `status --addr` (live,
//! over gRPC) and `status --db` (from the database, no server needed).

use crate::config::RunConfig;
use crate::storage::{LearnerRecord, RunState, RunSummary};
pub use elites_common::run_status::{LearnerReport, StatusReport};

/// A run whose recorded state is `running` but that gave no sign of life for this
/// long is reported as `interrupted` (its process died without saying so).
pub const STALE_AFTER_MS: i64 = 30_000;

/// SHA-256 of nothing: the digest of an empty archive.
pub const EMPTY_DIGEST: &str = "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";

/// The report of a stored generation's learner figures, for a buffer of `capacity`.
pub fn learner_report(r: &LearnerRecord, capacity: u64) -> LearnerReport {
    LearnerReport {
        critic_loss: r.critic_loss,
        mean_q: r.mean_q,
        greedy_fitness: r.greedy_fitness,
        replay_size: r.replay_size,
        replay_capacity: capacity,
        critic_steps: r.critic_steps,
    }
}

/// The configured descriptor's name, as in the config (`occupancy_l1`, ...).
pub fn descriptor_name(config: &RunConfig) -> String {
    serde_json::to_value(config.descriptor.kind)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The status recorded in the database; `now_ms` decides whether a `running` run is stale.
pub fn report_from_summary(summary: &RunSummary, now_ms: i64) -> StatusReport {
    let config = RunConfig::parse_stored(&summary.config_toml, "stored config", &[]).ok();
    let state = match summary.state {
        RunState::Running if now_ms - summary.heartbeat_at_ms > STALE_AFTER_MS => {
            RunState::Interrupted
        }
        s => s,
    };
    let latest = summary.latest.as_ref();
    StatusReport {
        run_id: summary.run_id.clone(),
        state: state.as_str().to_string(),
        generation: summary.last_generation,
        generations_total: summary.generations_total,
        // A population has no coverage.
        coverage: match latest {
            Some(g) => g.coverage,
            None => summary.population.is_none().then_some(0.0),
        },
        qd_score: latest.map_or(0.0, |g| g.qd_score),
        max_fitness: latest.and_then(|g| g.max_fitness),
        mean_fitness: latest.and_then(|g| g.mean_fitness),
        solved: latest.and_then(|g| g.solved),
        archive_digest: latest
            .map_or_else(|| EMPTY_DIGEST.to_string(), |g| g.archive_digest.clone()),
        evaluations: latest.map_or(0, |g| g.evaluations),
        policy_failures: latest.map_or(0, |g| g.policy_failures),
        filled: latest.map_or(0, |g| g.filled),
        cells: summary.population.unwrap_or(summary.archive_cells),
        connected_workers: None,
        environment: config
            .as_ref()
            .map(|c| c.env.name.clone())
            .unwrap_or_default(),
        descriptor: config.as_ref().map(descriptor_name).unwrap_or_default(),
        seed: summary.seed,
        learner: summary.learner.as_ref().map(|l| {
            let capacity = config.as_ref().map_or(0, |c| c.pga.replay_capacity as u64);
            learner_report(l, capacity)
        }),
        projected_coverage: latest.and_then(|g| g.projected.as_ref().map(|p| p.coverage)),
        projected_qd_score: latest.and_then(|g| g.projected.as_ref().map(|p| p.qd_score)),
        accumulated_projected_coverage: latest
            .and_then(|g| g.projected.as_ref().map(|p| p.accumulated_coverage)),
        accumulated_projected_qd_score: latest
            .and_then(|g| g.projected.as_ref().map(|p| p.accumulated_qd_score)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_policy_failures_come_from_the_latest_generation() {
        let mut summary = RunSummary {
            run_id: "r".into(),
            state: RunState::Running,
            seed: 1,
            generations_total: 10,
            last_generation: None,
            latest: None,
            created_at_ms: 0,
            heartbeat_at_ms: 0,
            spec_hash: String::new(),
            archive_cells: 4,
            population: None,
            config_toml: String::new(),
            learner: None,
        };
        assert_eq!(report_from_summary(&summary, 0).policy_failures, 0);
        summary.last_generation = Some(3);
        summary.latest = Some(crate::storage::GenerationRecord {
            generation: 3,
            filled: 1,
            coverage: Some(0.25),
            qd_score: 1.0,
            max_fitness: Some(1.0),
            mean_fitness: Some(1.0),
            solved: None,
            evaluations: 40,
            archive_digest: EMPTY_DIGEST.into(),
            rng_state: Vec::new(),
            committed_at_ms: 0,
            duration_ms: 0,
            policy_failures: 9,
            learner: None,
            projected: Some(crate::storage::ProjectedRecord {
                coverage: 0.5,
                qd_score: 2.0,
                accumulated_coverage: 0.75,
                accumulated_qd_score: 3.0,
                raised: Vec::new(),
            }),
        });
        let report = report_from_summary(&summary, 0);
        assert_eq!(report.policy_failures, 9);
        assert_eq!(
            (
                report.projected_coverage,
                report.projected_qd_score,
                report.accumulated_projected_coverage,
                report.accumulated_projected_qd_score
            ),
            (Some(0.5), Some(2.0), Some(0.75), Some(3.0))
        );
    }
}
