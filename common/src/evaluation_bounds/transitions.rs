//! The packed transitions an honest evaluation can return, and their check.

use super::InvalidEvaluation;
use crate::rl::transition::TransitionLayout;

/// Bounds of every column of a transition row, and the episode structure of the rows.
#[derive(Debug, Clone)]
pub(super) struct TransitionBounds {
    layout: TransitionLayout,
    /// Lower bound per column (`[0, 1]` for the terminal flag).
    low: Vec<f32>,
    /// Upper bound per column.
    high: Vec<f32>,
    /// `low` and `high` clamped to `±f32::MAX`: a value between them is finite and inside
    /// the bounds, so one pair of comparisons per value checks both.
    finite_low: Vec<f32>,
    finite_high: Vec<f32>,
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
        let (low, high): (Vec<f32>, Vec<f32>) = obs
            .iter()
            .chain(actions)
            .chain(std::iter::once(&reward))
            .chain(obs)
            .chain(std::iter::once(&(0.0, 1.0)))
            .copied()
            .unzip();
        Self {
            layout,
            finite_low: low.iter().map(|l| l.max(-f32::MAX)).collect(),
            finite_high: high.iter().map(|h| h.min(f32::MAX)).collect(),
            low,
            high,
            episodes,
            episode_length,
        }
    }

    /// Checks the transitions `data` of an evaluation of `steps` steps and fitness
    /// `fitness`, reporting defects in this order: those of [`TransitionLayout::validate`]
    /// (length, a non-finite value, a terminal flag neither 0 nor 1); a value outside its
    /// column's bounds; the episode structure (the rows split into the spec's episodes,
    /// an episode ending at a terminal flag or after the episode length, and within an
    /// episode a row's next observation is the next row's observation); and `fitness`,
    /// which must be bit for bit the mean return of the rows' rewards, summed as an
    /// evaluation sums them. One pass over the rows.
    pub(super) fn check(
        &self,
        data: &[f32],
        steps: u32,
        fitness: f32,
    ) -> Result<(), InvalidEvaluation> {
        let layout = &self.layout;
        let width = layout.width();
        if (steps as usize).checked_mul(width) != Some(data.len()) {
            layout.validate(data, steps as usize)?;
        }
        let od = layout.obs_dim;
        let next_at = od + layout.action_dim + 1;
        let rows = layout.rows(data);
        let length = self.episode_length as usize;
        let mut structure: Option<InvalidEvaluation> = None;
        let (mut found, mut start) = (0usize, 0usize);
        let (mut returns, mut episode_return) = (0.0f64, 0.0f64);
        for (t, row) in data.chunks_exact(width).enumerate() {
            let mut valid = true;
            for ((&v, &l), &h) in row.iter().zip(&self.finite_low).zip(&self.finite_high) {
                valid &= (l <= v) & (v <= h);
            }
            let terminal = row[width - 1];
            if !(valid && (terminal == 0.0 || terminal == 1.0)) {
                return Err(self.value_error(data, steps, t, row));
            }
            // Summed in step order as `Episode::total_reward` sums; its start (0.0 here,
            // possibly -0.0 in `Iterator::sum`) can change only the sign of a zero
            // episode return, which adding it to `returns` (never -0.0) erases.
            episode_return += f64::from(layout.reward(row));
            if terminal == 1.0 || t + 1 - start == length {
                returns += episode_return;
                episode_return = 0.0;
                found += 1;
                start = t + 1;
            } else if t + 1 < rows && structure.is_none() {
                let next = &row[next_at..next_at + od];
                let obs = &data[(t + 1) * width..(t + 1) * width + od];
                let differ = next
                    .iter()
                    .zip(obs)
                    .fold(0u32, |d, (a, b)| d | (a.to_bits() ^ b.to_bits()));
                if differ != 0 {
                    let index = next
                        .iter()
                        .zip(obs)
                        .position(|(a, b)| a.to_bits() != b.to_bits())
                        .unwrap_or(0);
                    structure = Some(InvalidEvaluation::TransitionDiscontinuity {
                        row: t,
                        index,
                        next: next[index],
                        obs: obs[index],
                    });
                }
            }
        }
        if let Some(e) = structure {
            return Err(e);
        }
        if start < rows {
            return Err(InvalidEvaluation::TransitionTail {
                start,
                end: rows,
                episode_length: self.episode_length,
            });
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

    /// The error of row `t`, the first with a value that is not finite, outside its
    /// bounds or a terminal flag neither 0 nor 1: [`TransitionLayout::validate`]'s, if it
    /// finds one, else the first value of the row outside its bounds.
    fn value_error(&self, data: &[f32], steps: u32, t: usize, row: &[f32]) -> InvalidEvaluation {
        if let Err(e) = self.layout.validate(data, steps as usize) {
            return e.into();
        }
        let outside = |(v, (l, h)): (&f32, (&f32, &f32))| !(l <= v && v <= h);
        let column = row
            .iter()
            .zip(self.low.iter().zip(&self.high))
            .position(outside)
            .unwrap_or(0);
        InvalidEvaluation::TransitionRange {
            row: t,
            column,
            field: self.layout.column(column),
            value: row[column],
            low: self.low[column],
            high: self.high[column],
        }
    }
}
