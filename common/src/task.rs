//! The task vocabulary shared by coordinator and worker, independent of the transport:
//! what a task is, what its evaluation gave, what the coordinator made of it, the
//! evaluation spec it refers to, and [`TaskEvaluator`], the one way a task is evaluated.

use crate::cvt::Centroids;
use crate::descriptor::DescriptorKind;
use crate::evaluation::{EvalError, Evaluation, EvaluationSpec, Evaluator};
use crate::evaluation_bounds::EvaluationBounds;
use crate::ids::{RunId, TaskId};
use sha2::{Digest, Sha256};
use std::sync::Arc;

/// One evaluation to perform.
#[derive(Debug, Clone)]
pub struct WorkTask {
    /// Run the task belongs to.
    pub run_id: RunId,
    /// Generation and index of the task.
    pub task: TaskId,
    /// Attempt whose result will be accepted.
    pub attempt: u32,
    /// Content hash of the evaluation spec.
    pub spec_hash: String,
    /// Policy weights to evaluate.
    pub genome: Arc<[f32]>,
    /// Seed of the task (episode resets, random descriptor).
    pub seed: u64,
}

/// The outcome of a task.
#[derive(Debug, Clone)]
pub struct WorkResult {
    /// Run the task belongs to.
    pub run_id: RunId,
    /// Generation and index of the task.
    pub task: TaskId,
    /// Attempt that produced the result.
    pub attempt: u32,
    /// What the evaluation gave.
    pub outcome: Outcome,
}

/// What evaluating a task gave.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// A valid evaluation.
    Evaluated(Evaluation),
    /// The policy made the evaluation invalid (a non-finite genome, or a rollout whose
    /// results are non-finite or out of the environment's bounds). A deterministic,
    /// legitimate result: the offspring is not inserted.
    PolicyFailed(String),
    /// The task failed on the worker for another reason; it is retried elsewhere.
    Failed(String),
}

/// Longest failure message a worker sends, in bytes; longer ones are cut.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// `message` cut to at most [`MAX_MESSAGE_BYTES`] bytes at a character boundary.
pub fn bounded_message(mut message: String) -> String {
    if message.len() > MAX_MESSAGE_BYTES {
        let mut end = MAX_MESSAGE_BYTES - 3;
        while !message.is_char_boundary(end) {
            end -= 1;
        }
        message.truncate(end);
        message.push_str("...");
    }
    message
}

/// What a reported result became at the coordinator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Accepted as its task's result.
    Accepted,
    /// Dropped: an older attempt, a duplicate or a finished generation.
    Stale,
    /// Refused as malformed or out of range; the reason says why.
    Rejected(String),
}

/// An evaluation spec with the occupancy centroids it needs, identified by content hash.
#[derive(Debug, Clone)]
pub struct SpecBundle {
    /// Content hash (see [`spec_hash`]).
    pub hash: String,
    /// The spec.
    pub spec: EvaluationSpec,
    /// The spec as canonical JSON (what the hash covers).
    pub spec_json: String,
    /// Occupancy centroids, if the descriptor needs them.
    pub occupancy: Option<Centroids>,
}

/// Errors of building a spec bundle.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The JSON does not describe an evaluation spec.
    #[error("evaluation spec is not valid: {0}")]
    Json(#[from] serde_json::Error),
    /// The centroids are malformed.
    #[error("occupancy centroids are malformed: {0}")]
    Centroids(#[from] crate::cvt::CvtError),
    /// The content does not match the announced hash.
    #[error("evaluation spec content hashes to {actual}, not to the announced {expected}")]
    HashMismatch { expected: String, actual: String },
}

impl SpecBundle {
    /// Bundles a spec with its centroids and computes the content hash.
    pub fn new(spec: EvaluationSpec, occupancy: Option<Centroids>) -> Result<Self, SpecError> {
        let spec_json = serde_json::to_string(&spec)?;
        let hash = spec_hash(&spec, &spec_json, occupancy.as_ref());
        Ok(Self {
            hash,
            spec,
            spec_json,
            occupancy,
        })
    }

    /// Rebuilds a bundle received over the wire and checks it against `expected_hash`.
    pub fn from_parts(
        expected_hash: &str,
        spec_json: &str,
        occupancy: Option<Centroids>,
    ) -> Result<Self, SpecError> {
        let spec: EvaluationSpec = serde_json::from_str(spec_json)?;
        let actual = spec_hash(&spec, spec_json, occupancy.as_ref());
        if actual != expected_hash {
            return Err(SpecError::HashMismatch {
                expected: expected_hash.to_string(),
                actual,
            });
        }
        Ok(Self {
            hash: actual,
            spec,
            spec_json: spec_json.to_string(),
            occupancy,
        })
    }
}

/// Lowercase hex SHA-256 of the spec JSON `spec_json` of `spec`, a zero byte, the
/// occupancy dimension (u32 LE, 0 when absent) and the occupancy centroids (f32 LE,
/// row-major), then, when the spec's [`evaluation_revision`] is not 0, the bytes
/// `revision` and the revision (u32 LE).
pub fn spec_hash(spec: &EvaluationSpec, spec_json: &str, occupancy: Option<&Centroids>) -> String {
    let mut h = Sha256::new();
    h.update(spec_json.as_bytes());
    h.update([0u8]);
    match occupancy {
        Some(c) => {
            h.update((c.dim() as u32).to_le_bytes());
            for v in c.as_slice() {
                h.update(v.to_le_bytes());
            }
        }
        None => h.update(0u32.to_le_bytes()),
    }
    let revision = evaluation_revision(spec);
    if revision != 0 {
        h.update(b"revision");
        h.update(revision.to_le_bytes());
    }
    hex::encode(h.finalize())
}

/// How many times the evaluation of specs like `spec` changed since spec hashes exist,
/// so that a run created by a build that evaluated differently hashes differently and
/// is not resumed (nor served to workers of another build) as if nothing had changed.
/// Specs whose evaluation never changed keep revision 0 and their hashes.
///
/// Revision 1: `final_xy` and `feet_contact` follow QDax's timing and clipping, a foot
/// touches when a contact impulse pushed it in the step; the ant tasks' contact cost
/// sums the velocity changes of brax's bodies, the trap's and maze's included.
pub fn evaluation_revision(spec: &EvaluationSpec) -> u32 {
    let descriptor_changed = matches!(
        spec.descriptor.kind,
        DescriptorKind::FinalXy | DescriptorKind::FeetContact
    );
    let ant = crate::env::ant::NAMES.contains(&spec.env.name.as_str());
    u32::from(descriptor_changed || ant)
}

/// Evaluates tasks, keeping the evaluators of the last few specs it met (building one
/// tessellates nothing, but allocates the environment and the descriptor buffers).
///
/// Every worker, remote or embedded, evaluates through this type, so the same task gives
/// the same outcome everywhere.
#[derive(Default)]
pub struct TaskEvaluator {
    /// (spec hash, its evaluator and bounds), at most [`Self::CACHED_SPECS`].
    cached: Vec<(String, (Evaluator, EvaluationBounds))>,
}

impl TaskEvaluator {
    /// Evaluators kept at once; past it the cache starts afresh.
    const CACHED_SPECS: usize = 4;

    /// An evaluator with an empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Evaluates `task` under `spec` (the bundle its `spec_hash` names).
    pub fn evaluate(&mut self, task: &WorkTask, spec: &SpecBundle) -> WorkResult {
        let outcome = match self.evaluator(spec) {
            Ok((evaluator, bounds)) => {
                classify(evaluator.evaluate(&task.genome, task.seed), bounds)
            }
            Err(e) => Outcome::Failed(bounded_message(format!("cannot build evaluator: {e}"))),
        };
        WorkResult {
            run_id: task.run_id.clone(),
            task: task.task,
            attempt: task.attempt,
            outcome,
        }
    }

    fn evaluator(
        &mut self,
        spec: &SpecBundle,
    ) -> Result<&mut (Evaluator, EvaluationBounds), EvalError> {
        let index = match self.cached.iter().position(|(hash, _)| *hash == spec.hash) {
            Some(i) => i,
            None => {
                if self.cached.len() >= Self::CACHED_SPECS {
                    self.cached.clear();
                }
                let evaluator = Evaluator::new(&spec.spec, spec.occupancy.clone())?;
                let bounds = EvaluationBounds::new(&spec.spec)?;
                self.cached.push((spec.hash.clone(), (evaluator, bounds)));
                self.cached.len() - 1
            }
        };
        Ok(&mut self.cached[index].1)
    }
}

impl std::fmt::Debug for TaskEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskEvaluator")
            .field("cached_specs", &self.cached.len())
            .finish()
    }
}

/// What an honest evaluation is to report: a valid evaluation; a policy failure when
/// the genome is not finite or the result it gave fails the spec's bounds (the check
/// the coordinator applies: an honest evaluation only fails it when the policy made it
/// degenerate, with NaN or infinite values); a failure otherwise.
///
/// The decision is a pure function of the evaluation, which is a pure function of the
/// task, so every worker reports the same outcome for the same task.
fn classify(evaluation: Result<Evaluation, EvalError>, bounds: &EvaluationBounds) -> Outcome {
    match evaluation {
        Ok(e) => match bounds.check(&e) {
            Ok(()) => Outcome::Evaluated(e),
            Err(why) => Outcome::PolicyFailed(bounded_message(why.to_string())),
        },
        Err(e @ EvalError::NonFiniteGenome { .. }) => Outcome::PolicyFailed(e.to_string()),
        Err(e) => Outcome::Failed(bounded_message(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transitions_flag_changes_the_hash_only_when_set() {
        let plain = SpecBundle::new(EvaluationSpec::default(), None).unwrap();
        // Specs of runs without transitions serialise (and hash) as before the flag existed.
        assert!(
            !plain.spec_json.contains("transitions"),
            "{}",
            plain.spec_json
        );
        let on = SpecBundle::new(
            EvaluationSpec {
                transitions: true,
                ..Default::default()
            },
            None,
        )
        .unwrap();
        assert_ne!(on.hash, plain.hash);
        let back = SpecBundle::from_parts(&on.hash, &on.spec_json, None).unwrap();
        assert!(back.spec.transitions);
        assert_eq!(back.hash, on.hash);
    }

    /// The hash of a spec as builds before evaluation revisions computed it.
    fn unrevised_hash(bundle: &SpecBundle) -> String {
        let mut h = Sha256::new();
        h.update(bundle.spec_json.as_bytes());
        h.update([0u8]);
        h.update(0u32.to_le_bytes());
        hex::encode(h.finalize())
    }

    #[test]
    fn specs_whose_evaluation_changed_hash_differently_and_the_others_as_before() {
        let spec = |env: &str, kind| {
            let mut spec = EvaluationSpec::default();
            spec.env.name = env.to_owned();
            spec.descriptor.kind = kind;
            SpecBundle::new(spec, None).unwrap()
        };
        for (env, kind, revision) in [
            ("point_maze", DescriptorKind::LastStateAction, 0),
            ("walker2d_uni", DescriptorKind::Signature, 0),
            ("point_maze", DescriptorKind::FinalXy, 1),
            ("walker2d_uni", DescriptorKind::FeetContact, 1),
            ("ant_uni", DescriptorKind::Signature, 1),
            ("ant_trap", DescriptorKind::FinalXy, 1),
        ] {
            let bundle = spec(env, kind);
            assert_eq!(
                evaluation_revision(&bundle.spec),
                revision,
                "{env} {kind:?}"
            );
            assert_eq!(
                bundle.hash == unrevised_hash(&bundle),
                revision == 0,
                "{env} {kind:?}"
            );
            // Workers recompute the same hash from the wire form.
            let back = SpecBundle::from_parts(&bundle.hash, &bundle.spec_json, None).unwrap();
            assert_eq!(back.hash, bundle.hash);
        }
    }
}
