//! Message-size limits of the worker service, sized from the run's evaluation spec.
//!
//! gRPC's default limit of 4 MiB per message is far too small for large genomes or for
//! the transitions of long episodes. The coordinator instead accepts requests of at least
//! [`MESSAGE_BUDGET`] and always of one task's largest possible result; it sends replies
//! of at least the budget and always of one genome, one spec or one elite, handing out no
//! more tasks per poll than fit in the budget. Workers learn both limits at registration,
//! split their reports to stay below the request limit and accept replies up to the reply
//! limit.

use elites_common::env;
use elites_common::evaluation::EvalError;
use elites_common::task::{MAX_MESSAGE_BYTES, SpecBundle};

/// Bytes a message may take whatever the spec (32 MiB).
pub const MESSAGE_BUDGET: usize = 32 << 20;

/// Framing and field overhead allowed on top of the payload of a message.
const SLACK: usize = 64 << 10;

/// Overhead of one task or result besides its float arrays: ids, hash, numbers, tags.
const PER_ITEM: usize = 512;

/// The limits of one served run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireLimits {
    /// Largest request accepted, in bytes.
    pub max_request_bytes: usize,
    /// Largest reply sent, in bytes.
    pub max_reply_bytes: usize,
    /// Most tasks handed out by one poll.
    pub max_tasks_per_reply: u32,
}

impl Default for WireLimits {
    /// Limits for specs with small genomes and results.
    fn default() -> Self {
        Self {
            max_request_bytes: MESSAGE_BUDGET + SLACK,
            max_reply_bytes: MESSAGE_BUDGET + SLACK,
            max_tasks_per_reply: u32::MAX,
        }
    }
}

/// Sizes of the largest messages a spec leads to, in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageSizes {
    /// One task: its genome and the fields around it.
    pub task: usize,
    /// One result: descriptor, transitions of every episode at full length, a message.
    pub result: usize,
    /// The evaluation spec with its occupancy centroids.
    pub spec: usize,
    /// One elite with its genome and descriptor.
    pub elite: usize,
}

impl MessageSizes {
    /// The larger of each size of `self` and `other`.
    pub fn max(self, other: Self) -> Self {
        Self {
            task: self.task.max(other.task),
            result: self.result.max(other.result),
            spec: self.spec.max(other.spec),
            elite: self.elite.max(other.elite),
        }
    }

    /// The sizes of `bundle`'s messages for a run id of `run_id_len` bytes.
    pub fn of(bundle: &SpecBundle, run_id_len: usize) -> Result<Self, EvalError> {
        let spec = &bundle.spec;
        let environment = env::make(&spec.env)?;
        let genome = 4 * spec.genome_len()?;
        let descriptor = 4 * (spec.descriptor_dim()? + spec.projected_dim()?);
        let transitions = if spec.transitions {
            let steps = spec.episodes as usize * environment.episode_length() as usize;
            4 * steps * spec.transition_layout()?.width()
        } else {
            0
        };
        let centroids = bundle
            .occupancy
            .as_ref()
            .map_or(0, |c| 4 * c.as_slice().len());
        let ids = run_id_len + bundle.hash.len();
        Ok(Self {
            task: genome + ids + PER_ITEM,
            result: descriptor + transitions + MAX_MESSAGE_BYTES + ids + PER_ITEM,
            spec: bundle.spec_json.len() + centroids + bundle.hash.len() + PER_ITEM,
            elite: genome + descriptor + PER_ITEM,
        })
    }
}

impl WireLimits {
    /// The limits for messages of `sizes`.
    pub fn for_sizes(sizes: MessageSizes) -> Self {
        let tasks = (MESSAGE_BUDGET / sizes.task).max(1);
        let reply = MESSAGE_BUDGET
            .max(tasks * sizes.task)
            .max(sizes.spec)
            .max(sizes.elite);
        Self {
            max_request_bytes: MESSAGE_BUDGET.max(sizes.result) + SLACK,
            max_reply_bytes: reply + SLACK,
            max_tasks_per_reply: u32::try_from(tasks).unwrap_or(u32::MAX),
        }
    }

    /// The limits of `bundle`'s run.
    pub fn for_spec(bundle: &SpecBundle, run_id_len: usize) -> Result<Self, EvalError> {
        Ok(Self::for_sizes(MessageSizes::of(bundle, run_id_len)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::evaluation::EvaluationSpec;

    #[test]
    fn small_specs_get_the_budget() {
        let bundle = SpecBundle::new(EvaluationSpec::default(), None).unwrap();
        let limits = WireLimits::for_spec(&bundle, 13).unwrap();
        assert_eq!(limits.max_request_bytes, MESSAGE_BUDGET + SLACK);
        assert_eq!(limits.max_reply_bytes, MESSAGE_BUDGET + SLACK);
        assert!(limits.max_tasks_per_reply > 1000);
    }

    #[test]
    fn one_result_and_one_task_always_fit() {
        for (task, result) in [(100, 100), (MESSAGE_BUDGET * 3, 7), (9, MESSAGE_BUDGET * 5)] {
            let sizes = MessageSizes {
                task,
                result,
                spec: 10,
                elite: task,
            };
            let l = WireLimits::for_sizes(sizes);
            assert!(l.max_request_bytes >= result + SLACK);
            assert!(l.max_reply_bytes >= task * l.max_tasks_per_reply as usize);
            assert!(l.max_tasks_per_reply >= 1);
        }
    }

    #[test]
    fn long_episodes_with_transitions_raise_the_request_limit() {
        let spec = EvaluationSpec {
            env: env::EnvConfig {
                name: "ant_maze".into(),
                ..Default::default()
            },
            episodes: 6,
            transitions: true,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let bundle = SpecBundle::new(spec, None).unwrap();
        let sizes = MessageSizes::of(&bundle, 13).unwrap();
        // 6 episodes of 3000 steps, rows of 2 * 29 + 8 + 2 floats.
        assert!(sizes.result > 6 * 3000 * 68 * 4, "{sizes:?}");
        let l = WireLimits::for_sizes(sizes);
        assert!(l.max_request_bytes >= sizes.result);
    }
}
