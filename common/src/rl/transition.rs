//! Packed transitions: the steps of recorded episodes as flat `f32` rows, the form in
//! which workers hand episodes back to the coordinator (for the replay buffer of
//! policy-gradient emitters).
//!
//! A [`TransitionLayout`] fixes the row shape for an environment. Row `t` of an episode is
//!
//! ```text
//! [ obs_t (obs_dim) | a_t (action_dim) | r_t | obs_{t+1} (obs_dim) | terminal_t ]
//! ```
//!
//! * `a_t` is the action exactly as the policy produced it (inside the environment's
//!   action box);
//! * `obs_{t+1}` is [`Episode::next_observation`]`(t)`;
//! * `terminal_t` is `1.0` when step `t` ended the episode by a true termination
//!   (`episode.dones[t]`), else `0.0`. Reaching the time limit is not a termination.
//!
//! Rows of several episodes are simply concatenated in episode order.

use crate::rollout::Episode;
use std::fmt;

/// Row shape of packed transitions for an environment with the given dimensions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TransitionLayout {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub action_dim: usize,
}

/// One column of a transition row, for error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    /// Component `i` of `obs_t`.
    Obs(usize),
    /// Component `i` of `a_t`.
    Action(usize),
    /// `r_t`.
    Reward,
    /// Component `i` of `obs_{t+1}`.
    NextObs(usize),
    /// `terminal_t`.
    Terminal,
}

impl fmt::Display for Column {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Column::Obs(i) => write!(f, "obs[{i}]"),
            Column::Action(i) => write!(f, "action[{i}]"),
            Column::Reward => f.write_str("reward"),
            Column::NextObs(i) => write!(f, "next_obs[{i}]"),
            Column::Terminal => f.write_str("terminal"),
        }
    }
}

/// Defects of packed transitions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransitionError {
    /// The data is not `expected_rows` rows of `width` values.
    #[error("transitions have {got} values, expected {expected_rows} rows of {width} values")]
    Length {
        /// Rows the data should hold.
        expected_rows: usize,
        /// Values per row.
        width: usize,
        /// Values the data holds.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("transition row {row}, column {column} ({field}) is not finite")]
    NonFinite {
        /// Row of the first such value.
        row: usize,
        /// Its column within the row.
        column: usize,
        /// What the column holds.
        field: Column,
    },
    /// A terminal flag is neither `0.0` nor `1.0`.
    #[error("transition row {row}, column {column} (terminal) is {value}, not 0 or 1")]
    Terminal {
        /// Row of the first such flag.
        row: usize,
        /// Its column within the row (always `width - 1`).
        column: usize,
        /// The value found.
        value: f32,
    },
}

impl TransitionLayout {
    /// The layout for observations of `obs_dim` and actions of `action_dim` values.
    pub const fn new(obs_dim: usize, action_dim: usize) -> Self {
        Self {
            obs_dim,
            action_dim,
        }
    }

    /// Values per row: `2 * obs_dim + action_dim + 2`.
    pub const fn width(&self) -> usize {
        2 * self.obs_dim + self.action_dim + 2
    }

    const fn action_at(&self) -> usize {
        self.obs_dim
    }

    const fn reward_at(&self) -> usize {
        self.obs_dim + self.action_dim
    }

    const fn next_obs_at(&self) -> usize {
        self.obs_dim + self.action_dim + 1
    }

    const fn terminal_at(&self) -> usize {
        2 * self.obs_dim + self.action_dim + 1
    }

    /// What column `column` of a row holds (`column < width()`).
    pub fn column(&self, column: usize) -> Column {
        if column < self.action_at() {
            Column::Obs(column)
        } else if column < self.reward_at() {
            Column::Action(column - self.action_at())
        } else if column == self.reward_at() {
            Column::Reward
        } else if column < self.terminal_at() {
            Column::NextObs(column - self.next_obs_at())
        } else {
            Column::Terminal
        }
    }

    /// Appends the `episode.len()` rows of `episode` to `out`. Allocates nothing beyond
    /// growing `out` (once, by exactly the rows added, if it lacks the capacity).
    ///
    /// # Panics
    ///
    /// If the episode's dimensions are not this layout's.
    pub fn pack_episode(&self, episode: &Episode, out: &mut Vec<f32>) {
        assert!(
            episode.obs_dim == self.obs_dim && episode.action_dim == self.action_dim,
            "episode of obs_dim {} and action_dim {} packed with layout {self:?}",
            episode.obs_dim,
            episode.action_dim
        );
        out.reserve(episode.len() * self.width());
        for t in 0..episode.len() {
            out.extend_from_slice(episode.observation(t));
            out.extend_from_slice(episode.action(t));
            out.push(episode.rewards[t]);
            out.extend_from_slice(episode.next_observation(t));
            out.push(if episode.dones[t] { 1.0 } else { 0.0 });
        }
    }

    /// Number of whole rows in `data`.
    pub fn rows(&self, data: &[f32]) -> usize {
        data.len() / self.width()
    }

    /// Row `i` of `data`.
    ///
    /// # Panics
    ///
    /// If `data` has fewer than `i + 1` rows.
    pub fn row<'a>(&self, data: &'a [f32], i: usize) -> &'a [f32] {
        let w = self.width();
        &data[i * w..(i + 1) * w]
    }

    /// The rows of `data` in order (a trailing partial row is skipped).
    pub fn iter_rows<'a>(&self, data: &'a [f32]) -> std::slice::ChunksExact<'a, f32> {
        data.chunks_exact(self.width())
    }

    /// `obs_t` of a row.
    pub fn obs<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[..self.action_at()]
    }

    /// `a_t` of a row.
    pub fn action<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[self.action_at()..self.reward_at()]
    }

    /// `r_t` of a row.
    pub fn reward(&self, row: &[f32]) -> f32 {
        row[self.reward_at()]
    }

    /// `obs_{t+1}` of a row.
    pub fn next_obs<'a>(&self, row: &'a [f32]) -> &'a [f32] {
        &row[self.next_obs_at()..self.terminal_at()]
    }

    /// Whether the step of a row ended the episode by a true termination.
    pub fn terminal(&self, row: &[f32]) -> bool {
        row[self.terminal_at()] != 0.0
    }

    /// Checks that `data` is exactly `expected_rows` rows, every value finite and every
    /// terminal flag exactly `0.0` or `1.0`. Errors name the first defective row and column.
    pub fn validate(&self, data: &[f32], expected_rows: usize) -> Result<(), TransitionError> {
        let width = self.width();
        if expected_rows.checked_mul(width) != Some(data.len()) {
            return Err(TransitionError::Length {
                expected_rows,
                width,
                got: data.len(),
            });
        }
        // The common case, all finite, in one branch-light pass.
        if !data.iter().all(|v| v.is_finite()) {
            let i = data.iter().position(|v| !v.is_finite()).unwrap_or(0);
            let column = i % width;
            return Err(TransitionError::NonFinite {
                row: i / width,
                column,
                field: self.column(column),
            });
        }
        let column = self.terminal_at();
        for (row, r) in self.iter_rows(data).enumerate() {
            let value = r[column];
            if value != 0.0 && value != 1.0 {
                return Err(TransitionError::Terminal { row, column, value });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvConfig, make};
    use crate::rl::policy::{MlpLayout, Policy, PolicyConfig, init_genome};
    use crate::rollout::rollout;
    use crate::seed;
    use proptest::prelude::*;

    fn recorded(seed: u64) -> Episode {
        let mut env = make(&EnvConfig::default()).unwrap();
        let layout = MlpLayout::new(env.obs_dim(), &[8], env.action_dim()).unwrap();
        let genome = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(seed));
        let mut policy = Policy::new(layout, env.action_low(), env.action_high()).unwrap();
        let mut ep = Episode::default();
        rollout(env.as_mut(), &mut policy, &genome, seed, &mut ep).unwrap();
        ep
    }

    /// A hand-made episode of `len` steps, done at the last step if `done`.
    fn synthetic(obs_dim: usize, action_dim: usize, len: usize, done: bool) -> Episode {
        let v = |i: usize| i as f32 * 0.5 - 3.0;
        Episode {
            obs_dim,
            action_dim,
            feet: 0,
            observations: (0..len * obs_dim).map(v).collect(),
            actions: (0..len * action_dim).map(|i| -v(i)).collect(),
            rewards: (0..len).map(|t| t as f32 + 0.25).collect(),
            dones: (0..len).map(|t| done && t + 1 == len).collect(),
            feet_contact: Vec::new(),
            final_observation: (0..obs_dim).map(|i| 100.0 + i as f32).collect(),
            final_position: None,
            last_step_position: None,
            reached_goal: None,
        }
    }

    fn assert_rows_match(layout: &TransitionLayout, ep: &Episode, data: &[f32]) {
        assert_eq!(layout.rows(data), ep.len());
        assert_eq!(data.len(), ep.len() * layout.width());
        for (t, row) in layout.iter_rows(data).enumerate() {
            assert_eq!(row, layout.row(data, t));
            assert_eq!(layout.obs(row), ep.observation(t));
            assert_eq!(layout.action(row), ep.action(t));
            assert_eq!(layout.reward(row).to_bits(), ep.rewards[t].to_bits());
            assert_eq!(layout.next_obs(row), ep.next_observation(t));
            assert_eq!(layout.terminal(row), ep.dones[t]);
        }
    }

    #[test]
    fn width_and_columns() {
        let l = TransitionLayout::new(3, 2);
        assert_eq!(l.width(), 10);
        let cols: Vec<Column> = (0..l.width()).map(|c| l.column(c)).collect();
        assert_eq!(
            cols,
            [
                Column::Obs(0),
                Column::Obs(1),
                Column::Obs(2),
                Column::Action(0),
                Column::Action(1),
                Column::Reward,
                Column::NextObs(0),
                Column::NextObs(1),
                Column::NextObs(2),
                Column::Terminal,
            ]
        );
    }

    #[test]
    fn packing_matches_the_episode() {
        let ep = recorded(3);
        let layout = TransitionLayout::new(ep.obs_dim, ep.action_dim);
        let mut data = Vec::new();
        layout.pack_episode(&ep, &mut data);
        assert_rows_match(&layout, &ep, &data);
        layout.validate(&data, ep.len()).unwrap();
        // A time-limited PointMaze episode has no terminal step.
        assert!(layout.iter_rows(&data).all(|r| !layout.terminal(r)));

        let done = synthetic(3, 2, 4, true);
        let layout = TransitionLayout::new(3, 2);
        let mut data = vec![7.0; 0];
        layout.pack_episode(&done, &mut data);
        assert_rows_match(&layout, &done, &data);
        assert_eq!(
            layout.next_obs(layout.row(&data, 3)),
            done.final_observation
        );
        assert!(layout.terminal(layout.row(&data, 3)));
        layout.validate(&data, 4).unwrap();
    }

    #[test]
    fn packing_appends_in_episode_order() {
        let layout = TransitionLayout::new(2, 1);
        let a = synthetic(2, 1, 3, false);
        let b = synthetic(2, 1, 2, true);
        let mut data = Vec::new();
        layout.pack_episode(&a, &mut data);
        let split = data.len();
        layout.pack_episode(&b, &mut data);
        assert_rows_match(&layout, &a, &data[..split]);
        assert_rows_match(&layout, &b, &data[split..]);
        layout.validate(&data, 5).unwrap();
        // An empty episode adds nothing.
        layout.pack_episode(&synthetic(2, 1, 0, false), &mut data);
        assert_eq!(layout.rows(&data), 5);
    }

    #[test]
    fn packing_does_not_reallocate_with_capacity() {
        let layout = TransitionLayout::new(2, 2);
        let ep = synthetic(2, 2, 50, false);
        let mut data = Vec::with_capacity(50 * layout.width());
        let ptr = data.as_ptr();
        layout.pack_episode(&ep, &mut data);
        assert_eq!(data.as_ptr(), ptr);
        assert_eq!(data.len(), data.capacity());
    }

    #[test]
    #[should_panic(expected = "packed with layout")]
    fn packing_checks_dimensions() {
        TransitionLayout::new(2, 2).pack_episode(&synthetic(3, 2, 1, false), &mut Vec::new());
    }

    #[test]
    fn validation_catches_each_defect() {
        let layout = TransitionLayout::new(2, 1);
        let mut data = Vec::new();
        layout.pack_episode(&synthetic(2, 1, 3, true), &mut data);
        assert_eq!(layout.validate(&data, 3), Ok(()));
        assert_eq!(layout.validate(&[], 0), Ok(()));

        let length = |expected_rows, got| TransitionError::Length {
            expected_rows,
            width: 7,
            got,
        };
        assert_eq!(layout.validate(&data, 2), Err(length(2, 21)));
        assert_eq!(layout.validate(&data, 4), Err(length(4, 21)));
        assert_eq!(layout.validate(&data[..20], 3), Err(length(3, 20)));
        assert_eq!(
            layout.validate(&data, usize::MAX),
            Err(length(usize::MAX, 21))
        );

        for (column, field) in [
            (0, Column::Obs(0)),
            (2, Column::Action(0)),
            (3, Column::Reward),
            (5, Column::NextObs(1)),
            (6, Column::Terminal),
        ] {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut d = data.clone();
                d[7 + column] = bad;
                // A later defect does not hide the first one.
                d[14] = f32::NAN;
                assert_eq!(
                    layout.validate(&d, 3),
                    Err(TransitionError::NonFinite {
                        row: 1,
                        column,
                        field
                    })
                );
            }
        }

        for bad in [0.5f32, -1.0, 2.0, 1e-30] {
            let mut d = data.clone();
            d[2 * 7 + 6] = bad;
            assert_eq!(
                layout.validate(&d, 3),
                Err(TransitionError::Terminal {
                    row: 2,
                    column: 6,
                    value: bad
                })
            );
        }
        // Negative zero is zero.
        let mut d = data.clone();
        d[6] = -0.0;
        assert_eq!(layout.validate(&d, 3), Ok(()));

        let message = TransitionError::NonFinite {
            row: 1,
            column: 5,
            field: Column::NextObs(1),
        }
        .to_string();
        assert_eq!(
            message,
            "transition row 1, column 5 (next_obs[1]) is not finite"
        );
    }

    proptest! {
        #[test]
        fn random_episodes_pack_and_validate(
            obs_dim in 1usize..6,
            action_dim in 1usize..4,
            len in 0usize..20,
            done in any::<bool>(),
            values in prop::collection::vec(-1e6f32..1e6, 200),
        ) {
            let mut ep = synthetic(obs_dim, action_dim, len, done);
            let mut next = values.iter().copied().cycle();
            for v in ep.observations.iter_mut().chain(&mut ep.actions).chain(&mut ep.rewards)
                .chain(&mut ep.final_observation)
            {
                *v = next.next().unwrap();
            }
            let layout = TransitionLayout::new(obs_dim, action_dim);
            let mut data = Vec::new();
            layout.pack_episode(&ep, &mut data);
            assert_rows_match(&layout, &ep, &data);
            prop_assert_eq!(layout.validate(&data, len), Ok(()));
        }
    }
}
