//! `TaskResult` <-> [`WorkResult`].

use super::error::{MessageError, WireError, floats};
use crate::v1::{self as pb, task_result::Outcome as WireOutcome};
use elites_common::codec::f32s_to_bytes;
use elites_common::evaluation::Evaluation;
use elites_common::ids::{RunId, TaskId};
use elites_common::task::{Outcome, WorkResult, bounded_message};

/// The wire form of a result: float arrays (descriptor, transitions) as little-endian
/// bytes, messages cut to [`elites_common::task::MAX_MESSAGE_BYTES`].
impl From<WorkResult> for pb::TaskResult {
    fn from(r: WorkResult) -> Self {
        let outcome = match r.outcome {
            Outcome::Evaluated(e) => WireOutcome::Evaluation(pb::Evaluation {
                fitness: e.fitness,
                descriptor: f32s_to_bytes(&e.descriptor),
                projected: f32s_to_bytes(&e.projected),
                reached_goal: e.reached_goal,
                steps: e.steps,
                transitions: f32s_to_bytes(&e.transitions),
            }),
            Outcome::PolicyFailed(reason) => WireOutcome::PolicyFailure(bounded_message(reason)),
            Outcome::Failed(message) => WireOutcome::Error(bounded_message(message)),
        };
        pb::TaskResult {
            run_id: r.run_id.0,
            generation: r.task.generation,
            index: r.task.index,
            attempt: r.attempt,
            outcome: Some(outcome),
        }
    }
}

/// A reported result from its wire form; messages are cut to
/// [`elites_common::task::MAX_MESSAGE_BYTES`].
impl TryFrom<pb::TaskResult> for WorkResult {
    type Error = MessageError;

    fn try_from(r: pb::TaskResult) -> Result<Self, MessageError> {
        let task = TaskId {
            generation: r.generation,
            index: r.index,
        };
        let outcome = outcome(r.outcome).map_err(|fault| fault.about("result", task))?;
        Ok(WorkResult {
            run_id: RunId(r.run_id),
            task,
            attempt: r.attempt,
            outcome,
        })
    }
}

fn outcome(wire: Option<WireOutcome>) -> Result<Outcome, WireError> {
    Ok(match wire {
        Some(WireOutcome::Evaluation(e)) => Outcome::Evaluated(Evaluation {
            fitness: e.fitness,
            descriptor: floats("descriptor", &e.descriptor)?,
            projected: floats("projected", &e.projected)?,
            reached_goal: e.reached_goal,
            steps: e.steps,
            transitions: floats("transitions", &e.transitions)?,
        }),
        Some(WireOutcome::Error(message)) => Outcome::Failed(bounded_message(message)),
        Some(WireOutcome::PolicyFailure(reason)) => Outcome::PolicyFailed(bounded_message(reason)),
        None => return Err(WireError::NoOutcome),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::evaluation::{EvaluationSpec, Evaluator};
    use elites_common::policy::init_genome;
    use elites_common::rollout::Episode;
    use elites_common::seed::{self, mix64};
    use elites_common::task::MAX_MESSAGE_BYTES;
    use elites_common::transition::TransitionLayout;
    use prost::Message;

    /// Uniform in `[-scale, scale)`, from a SplitMix64 stream.
    fn uniform(state: &mut u64, scale: f32) -> f32 {
        *state = mix64(*state);
        ((*state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
    }

    /// Uniform in `0..n`, from a SplitMix64 stream.
    fn below(state: &mut u64, n: u64) -> usize {
        *state = mix64(*state);
        (*state % n) as usize
    }

    /// A random episode of the given shapes: random length and values, its last step
    /// terminal or not at random.
    fn random_episode(state: &mut u64, obs_dim: usize, action_dim: usize) -> Episode {
        let len = below(state, 40);
        let done = below(state, 2) == 1;
        let mut v = |n: usize, scale: f32| (0..n).map(|_| uniform(state, scale)).collect();
        Episode {
            obs_dim,
            action_dim,
            feet: 0,
            observations: v(len * obs_dim, 1e3),
            actions: v(len * action_dim, 1.0),
            rewards: v(len, 10.0),
            dones: (0..len).map(|t| done && t + 1 == len).collect(),
            feet_contact: Vec::new(),
            final_observation: v(obs_dim, 1e3),
            final_position: None,
            last_step_position: None,
            reached_goal: None,
        }
    }

    /// The result of task g3/t7, attempt 1, with `outcome`.
    fn work_result(outcome: Outcome) -> WorkResult {
        WorkResult {
            run_id: RunId("r".into()),
            task: TaskId {
                generation: 3,
                index: 7,
            },
            attempt: 1,
            outcome,
        }
    }

    fn result(evaluation: Evaluation) -> WorkResult {
        work_result(Outcome::Evaluated(evaluation))
    }

    /// Worker encoding -> protobuf bytes -> coordinator decoding.
    fn over_the_wire(r: WorkResult) -> Result<WorkResult, MessageError> {
        let bytes = pb::TaskResult::from(r).encode_to_vec();
        WorkResult::try_from(pb::TaskResult::decode(bytes.as_slice()).unwrap())
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn random_episodes_round_trip_through_the_wire() {
        let mut state = 0x5eed;
        for case in 0..200 {
            let (obs_dim, action_dim) = (1 + below(&mut state, 6), 1 + below(&mut state, 4));
            let n = 1 + below(&mut state, 3);
            let episodes: Vec<Episode> = (0..n)
                .map(|_| random_episode(&mut state, obs_dim, action_dim))
                .collect();
            let layout = TransitionLayout::new(obs_dim, action_dim);
            let mut data = Vec::new();
            for ep in &episodes {
                layout.pack_episode(ep, &mut data);
            }
            let steps: usize = episodes.iter().map(Episode::len).sum();
            let sent = Evaluation {
                fitness: uniform(&mut state, 100.0),
                descriptor: vec![0.25, -0.5],
                projected: Vec::new(),
                reached_goal: Some(case % 2 == 0),
                steps: steps as u32,
                transitions: data,
            };
            let back = over_the_wire(result(sent.clone())).unwrap();
            let Outcome::Evaluated(got) = back.outcome else {
                panic!("expected an evaluation");
            };
            assert_eq!(
                bits(&got.transitions),
                bits(&sent.transitions),
                "case {case}"
            );
            assert_eq!(got, sent);
            layout
                .validate(&got.transitions, got.steps as usize)
                .unwrap();
            let mut rows = layout.iter_rows(&got.transitions);
            for ep in &episodes {
                for t in 0..ep.len() {
                    let row = rows.next().unwrap();
                    assert_eq!(layout.obs(row), ep.observation(t));
                    assert_eq!(layout.action(row), ep.action(t));
                    assert_eq!(layout.reward(row), ep.rewards[t]);
                    assert_eq!(layout.next_obs(row), ep.next_observation(t));
                    assert_eq!(layout.terminal(row), ep.dones[t]);
                }
            }
            assert!(rows.next().is_none());
        }
    }

    #[test]
    fn real_evaluations_round_trip_through_the_wire() {
        let spec = EvaluationSpec {
            episodes: 2,
            transitions: true,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let layout = spec.transition_layout().unwrap();
        let mut evaluator = Evaluator::new(&spec, None).unwrap();
        for s in 0..4 {
            let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(s));
            let sent = evaluator.evaluate(&genome, s).unwrap();
            let Outcome::Evaluated(got) = over_the_wire(result(sent.clone())).unwrap().outcome
            else {
                panic!("expected an evaluation");
            };
            assert_eq!(got, sent);
            layout
                .validate(&got.transitions, got.steps as usize)
                .unwrap();
        }
    }

    #[test]
    fn evaluations_without_transitions_send_none() {
        let sent = Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5],
            projected: Vec::new(),
            reached_goal: None,
            steps: 10,
            transitions: Vec::new(),
        };
        let proto = pb::TaskResult::from(result(sent.clone()));
        let Some(WireOutcome::Evaluation(e)) = &proto.outcome else {
            panic!("expected an evaluation");
        };
        assert!(e.transitions.is_empty());
        assert_eq!(
            over_the_wire(result(sent.clone())).unwrap().outcome,
            Outcome::Evaluated(sent)
        );
    }

    #[test]
    fn transitions_of_partial_floats_are_refused() {
        let mut proto = pb::TaskResult::from(result(Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5],
            projected: Vec::new(),
            reached_goal: None,
            steps: 1,
            transitions: vec![0.0; 8],
        }));
        if let Some(WireOutcome::Evaluation(e)) = proto.outcome.as_mut() {
            e.transitions.pop();
        }
        let err = WorkResult::try_from(proto).unwrap_err();
        assert_eq!(
            err.to_string(),
            "invalid result of task g3/t7: transitions has 31 bytes, not a whole number of f32"
        );
    }

    #[test]
    fn results_carry_transitions_as_little_endian_f32() {
        let spec = EvaluationSpec {
            transitions: true,
            episodes: 2,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let layout = spec.transition_layout().unwrap();
        let genome = init_genome(&spec.layout().unwrap(), &spec.policy, &mut seed::rng(1));
        let evaluation = Evaluator::new(&spec, None)
            .unwrap()
            .evaluate(&genome, 9)
            .unwrap();
        let p = pb::TaskResult::from(work_result(Outcome::Evaluated(evaluation.clone())));
        assert_eq!((p.generation, p.index, p.attempt), (3, 7, 1));
        let Some(WireOutcome::Evaluation(e)) = p.outcome else {
            panic!("expected an evaluation");
        };
        assert_eq!(e.steps, evaluation.steps);
        assert_eq!(e.transitions.len(), 4 * evaluation.transitions.len());
        assert_eq!(
            &e.transitions[..4],
            &evaluation.transitions[0].to_le_bytes()
        );
        let back = elites_common::codec::bytes_to_f32s(&e.transitions).unwrap();
        layout.validate(&back, e.steps as usize).unwrap();
        assert_eq!(back, evaluation.transitions);
        assert_eq!(
            elites_common::codec::bytes_to_f32s(&e.descriptor).unwrap(),
            evaluation.descriptor
        );
    }

    #[test]
    fn results_without_transitions_send_empty_bytes() {
        let p = pb::TaskResult::from(work_result(Outcome::Evaluated(Evaluation {
            fitness: 1.0,
            descriptor: vec![0.5, 0.25],
            projected: Vec::new(),
            reached_goal: Some(true),
            steps: 4,
            transitions: Vec::new(),
        })));
        let Some(WireOutcome::Evaluation(e)) = p.outcome else {
            panic!("expected an evaluation");
        };
        assert!(e.transitions.is_empty());
        let p = pb::TaskResult::from(work_result(Outcome::Failed("boom".into())));
        assert_eq!(p.outcome, Some(WireOutcome::Error("boom".into())));
        let p = pb::TaskResult::from(work_result(Outcome::PolicyFailed("nan".into())));
        assert_eq!(p.outcome, Some(WireOutcome::PolicyFailure("nan".into())));
        // Messages are bounded on the wire.
        let p = pb::TaskResult::from(work_result(Outcome::Failed("x".repeat(1 << 20))));
        let Some(WireOutcome::Error(m)) = p.outcome else {
            panic!("expected an error");
        };
        assert!(m.len() <= MAX_MESSAGE_BYTES);
    }
}
