//! The packed transitions an honest evaluation can return, and their check.

use super::InvalidEvaluation;
use crate::transition::TransitionLayout;

/// Bounds of every column of a transition row but the terminal flag, and the episode
/// structure of the rows.
#[derive(Debug, Clone)]
pub(super) struct TransitionBounds {
    layout: TransitionLayout,
    /// Lower bound per column (`width − 1` values: the flag is checked by
    /// [`TransitionLayout::validate`]).
    low: Vec<f32>,
    /// Upper bound per column.
    high: Vec<f32>,
    episodes: u32,
    episode_length: u32,
}

impl TransitionBounds {
    /// Rows of `layout` whose observations lie in `obs` (per coordinate `(low, high)`),
    /// actions in `actions` and rewards in `reward`, for `episodes` episodes of at most
    /// `episode_length` steps.
    pub(super) fn new(
        layout: TransitionLayout,
        obs: &[(f32, f32)],
        actions: &[(f32, f32)],
        reward: (f32, f32),
        episodes: u32,
        episode_length: u32,
    ) -> Self {
        let (low, high) = obs
            .iter()
            .chain(actions)
            .chain(std::iter::once(&reward))
            .chain(obs)
            .copied()
            .unzip();
        Self {
            layout,
            low,
            high,
            episodes,
            episode_length,
        }
    }

    /// Checks the transitions `data` of an evaluation of `steps` steps and fitness
    /// `fitness`: [`TransitionLayout::validate`]; every value within its column's
    /// bounds; the rows split into the spec's episodes (an episode ends at a terminal
    /// flag or after the episode length), within each of which a row's next observation
    /// is the next row's observation; and `fitness` is bit for bit the mean return of the
    /// rows' rewards, summed as an evaluation sums them.
    pub(super) fn check(
        &self,
        data: &[f32],
        steps: u32,
        fitness: f32,
    ) -> Result<(), InvalidEvaluation> {
        let layout = &self.layout;
        layout.validate(data, steps as usize)?;
        for (row, values) in layout.iter_rows(data).enumerate() {
            let mut inside = true;
            for ((&v, &l), &h) in values.iter().zip(&self.low).zip(&self.high) {
                inside &= (l <= v) & (v <= h);
            }
            if !inside {
                let bounds = self.low.iter().zip(&self.high);
                let column = values
                    .iter()
                    .zip(bounds)
                    .position(|(v, (l, h))| !(l <= v && v <= h))
                    .unwrap_or(0);
                return Err(InvalidEvaluation::TransitionRange {
                    row,
                    column,
                    field: layout.column(column),
                    value: values[column],
                    low: self.low[column],
                    high: self.high[column],
                });
            }
        }
        let rows = layout.rows(data);
        let length = self.episode_length as usize;
        let (mut start, mut found, mut returns) = (0usize, 0usize, 0.0f64);
        while start < rows {
            let limit = start.saturating_add(length).min(rows);
            let mut end = start + 1;
            while end < limit && !layout.terminal(layout.row(data, end - 1)) {
                end += 1;
            }
            if !layout.terminal(layout.row(data, end - 1)) && end - start != length {
                return Err(InvalidEvaluation::TransitionTail {
                    start,
                    end,
                    episode_length: self.episode_length,
                });
            }
            for t in start..end - 1 {
                let next = layout.next_obs(layout.row(data, t));
                let obs = layout.obs(layout.row(data, t + 1));
                if let Some(index) = next
                    .iter()
                    .zip(obs)
                    .position(|(a, b)| a.to_bits() != b.to_bits())
                {
                    return Err(InvalidEvaluation::TransitionDiscontinuity {
                        row: t,
                        index,
                        next: next[index],
                        obs: obs[index],
                    });
                }
            }
            // As `Episode::total_reward` and `Evaluator::evaluate` sum.
            returns += (start..end)
                .map(|t| f64::from(layout.reward(layout.row(data, t))))
                .sum::<f64>();
            found += 1;
            start = end;
        }
        if found != self.episodes as usize {
            return Err(InvalidEvaluation::TransitionEpisodes {
                found,
                expected: self.episodes,
                episode_length: self.episode_length,
            });
        }
        let recomputed = (returns / f64::from(self.episodes)) as f32;
        if recomputed.to_bits() != fitness.to_bits() {
            return Err(InvalidEvaluation::FitnessMismatch {
                fitness,
                recomputed,
            });
        }
        Ok(())
    }
}
