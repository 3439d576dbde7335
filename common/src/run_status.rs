//! The status of a run as users see it: one shape for `status --addr` (live, over gRPC)
//! and `status --db` (from the database, no server needed). Pure data and rendering; the
//! coordinator fills it in, `elites_proto::convert` puts it on the wire.

use serde::{Deserialize, Serialize};

/// One run's status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusReport {
    /// Run id.
    pub run_id: String,
    /// `running`, `interrupted` or `finished`.
    pub state: String,
    /// Last committed generation (null before generation 0 is committed).
    pub generation: Option<u64>,
    /// Generations the run is configured for.
    pub generations_total: u64,
    /// Percent of archive cells filled; null for a dominated-novelty population.
    pub coverage: Option<f64>,
    /// Sum over elites of fitness minus the environment's lowest fitness.
    pub qd_score: f64,
    /// Best fitness in the archive.
    pub max_fitness: Option<f64>,
    /// Mean fitness of the elites.
    pub mean_fitness: Option<f64>,
    /// Whether the best elite's episode reached the goal; null without a goal.
    pub solved: Option<bool>,
    /// Lowercase hex SHA-256 of the archive's canonical encoding.
    pub archive_digest: String,
    /// Evaluations done.
    pub evaluations: u64,
    /// Offspring of the run so far whose evaluation failed because of the policy (non-finite
    /// or out-of-range results); they are not inserted. 0 before the first commit.
    #[serde(default)]
    pub policy_failures: u64,
    /// Filled cells.
    pub filled: u64,
    /// Archive cells.
    pub cells: u64,
    /// Workers connected now (null when read from the database).
    pub connected_workers: Option<u64>,
    /// Environment name.
    pub environment: String,
    /// Descriptor kind.
    pub descriptor: String,
    /// Run seed.
    pub seed: u64,
    /// The policy-gradient learner's figures; null when the run has no learner.
    pub learner: Option<LearnerReport>,
    /// Percent of the reference cells filled by the current elites projected onto the
    /// reference space `Φ′` (thesis Definition 27); null when the environment has none.
    #[serde(default)]
    pub projected_coverage: Option<f64>,
    /// QD score of that projected repertoire.
    #[serde(default)]
    pub projected_qd_score: Option<f64>,
    /// Percent of the reference cells filled by every policy inserted so far.
    #[serde(default)]
    pub accumulated_projected_coverage: Option<f64>,
    /// QD score of that accumulated projected repertoire.
    #[serde(default)]
    pub accumulated_projected_qd_score: Option<f64>,
}

/// Figures of a run's policy-gradient (TD3) learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerReport {
    /// Mean TD3 critic loss over the last generation's critic steps.
    pub critic_loss: f64,
    /// Mean Q1 over the last generation's actor-step batches.
    pub mean_q: f64,
    /// Fitness of the greedy actor's evaluation in the last generation.
    pub greedy_fitness: Option<f64>,
    /// Rows (transitions) in the replay buffer.
    pub replay_size: u64,
    /// Rows the replay buffer holds at most.
    pub replay_capacity: u64,
    /// Critic steps taken so far in the run.
    pub critic_steps: u64,
}

impl LearnerReport {
    /// The one-line human rendering (without label).
    pub fn render(&self) -> String {
        let greedy = self
            .greedy_fitness
            .map_or_else(|| "-".to_string(), |x| format!("{x:.4}"));
        format!(
            "critic loss {:.4}, mean q {:.4}, greedy fitness {}, replay {} of {}, {} critic steps",
            self.critic_loss,
            self.mean_q,
            greedy,
            self.replay_size,
            self.replay_capacity,
            self.critic_steps
        )
    }
}

impl StatusReport {
    /// A human-readable multi-line rendering; the `learner:` line only for runs with a
    /// learner.
    pub fn render(&self) -> String {
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |x| format!("{x:.4}"));
        let generation = self
            .generation
            .map_or_else(|| "none".to_string(), |g| g.to_string());
        let solved = match self.solved {
            Some(true) => "yes",
            Some(false) => "no",
            None => "n/a",
        };
        let workers = self
            .connected_workers
            .map_or_else(|| "-".to_string(), |w| w.to_string());
        let learner = self
            .learner
            .as_ref()
            .map_or_else(String::new, |l| format!("learner:     {}\n", l.render()));
        let projected = match (
            self.projected_coverage,
            self.projected_qd_score,
            self.accumulated_projected_coverage,
            self.accumulated_projected_qd_score,
        ) {
            (Some(c), Some(q), Some(ac), Some(aq)) => {
                format!("{c:.2}% (qd score {q:.4}), accumulated {ac:.2}% (qd score {aq:.4})")
            }
            _ => "n/a".to_string(),
        };
        let coverage = match self.coverage {
            Some(c) => format!("{c:.2}% ({} of {} cells)", self.filled, self.cells),
            None => format!(
                "n/a (a population: {} of {} places)",
                self.filled, self.cells
            ),
        };
        format!(
            "run          {}\nstate        {}\nenvironment  {} (descriptor {}, seed {})\n\
             generations  {} of {} committed (last: {})\ncoverage     {}\nqd score     {:.4}\n\
             projected    {}\nmax fitness  {}\nmean fitness {}\nsolved       {}\nevaluations  {}\n\
             not inserted {} (their policy failed)\nworkers      {}\n{}digest       {}",
            self.run_id,
            self.state,
            self.environment,
            self.descriptor,
            self.seed,
            self.generation.map_or(0, |g| g + 1),
            self.generations_total,
            generation,
            coverage,
            self.qd_score,
            projected,
            opt(self.max_fitness),
            opt(self.mean_fitness),
            solved,
            self.evaluations,
            self.policy_failures,
            workers,
            learner,
            self.archive_digest
        )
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
            projected_coverage: None,
            projected_qd_score: None,
            accumulated_projected_coverage: None,
            accumulated_projected_qd_score: None,
        }
    }

    #[test]
    fn projected_metrics_in_json_and_rendering() {
        let none = report(None);
        let json = serde_json::to_value(&none).unwrap();
        for key in [
            "projected_coverage",
            "projected_qd_score",
            "accumulated_projected_coverage",
            "accumulated_projected_qd_score",
        ] {
            assert!(json[key].is_null(), "{key}");
        }
        assert!(none.render().contains("\nprojected    n/a\n"));
        let some = StatusReport {
            projected_coverage: Some(1.5),
            projected_qd_score: Some(20.0),
            accumulated_projected_coverage: Some(2.25),
            accumulated_projected_qd_score: Some(30.5),
            ..report(None)
        };
        let json = serde_json::to_value(&some).unwrap();
        assert_eq!(json["projected_coverage"], 1.5);
        assert_eq!(json["projected_qd_score"], 20.0);
        assert_eq!(json["accumulated_projected_coverage"], 2.25);
        assert_eq!(json["accumulated_projected_qd_score"], 30.5);
        let rendered = some.render();
        assert!(
            rendered.contains(
                "\nprojected    1.50% (qd score 20.0000), accumulated 2.25% (qd score 30.5000)\n"
            ),
            "{rendered}"
        );
        // Reports written before the fields existed read as null.
        let mut old = json;
        for key in [
            "projected_coverage",
            "projected_qd_score",
            "accumulated_projected_coverage",
            "accumulated_projected_qd_score",
        ] {
            old.as_object_mut().unwrap().remove(key);
        }
        assert_eq!(serde_json::from_value::<StatusReport>(old).unwrap(), none);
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
    fn learner_line_only_when_present() {
        let without = report(None).render();
        assert!(!without.contains("learner"), "{without}");
        let with = report(Some(learner())).render();
        assert!(
            with.contains(
                "learner:     critic loss 0.1250, mean q -4.5000, greedy fitness -12.2500, \
                 replay 4000 of 1000000, 300 critic steps\n"
            ),
            "{with}"
        );
        assert_eq!(with.lines().count(), without.lines().count() + 1);
        assert!(with.lines().last().unwrap().starts_with("digest"));
        let no_greedy = LearnerReport {
            greedy_fitness: None,
            ..learner()
        };
        assert!(
            report(Some(no_greedy))
                .render()
                .contains("greedy fitness -,")
        );
    }

    #[test]
    fn learner_in_json() {
        let json = serde_json::to_value(report(Some(learner()))).unwrap();
        assert_eq!(json["learner"]["critic_loss"], 0.125);
        assert_eq!(json["learner"]["mean_q"], -4.5);
        assert_eq!(json["learner"]["greedy_fitness"], -12.25);
        assert_eq!(json["learner"]["replay_size"], 4000);
        assert_eq!(json["learner"]["replay_capacity"], 1_000_000);
        assert_eq!(json["learner"]["critic_steps"], 300);
        let json = serde_json::to_value(report(None)).unwrap();
        assert!(json["learner"].is_null());
        // Reports written before the field existed still read.
        let mut old = json.clone();
        old.as_object_mut().unwrap().remove("learner");
        assert_eq!(
            serde_json::from_value::<StatusReport>(old).unwrap(),
            report(None)
        );
    }

    #[test]
    fn policy_failures_in_json_and_rendering() {
        let json = serde_json::to_value(report(None)).unwrap();
        assert_eq!(json["policy_failures"], 6);
        let rendered = report(None).render();
        assert!(
            rendered.contains("\nevaluations  500\nnot inserted 6 (their policy failed)\nworkers "),
            "{rendered}"
        );
        // Reports written before the field existed read as 0.
        let mut old = json;
        old.as_object_mut().unwrap().remove("policy_failures");
        let read = serde_json::from_value::<StatusReport>(old).unwrap();
        assert_eq!(read.policy_failures, 0);
    }
}
