//! The shared replay buffer: a FIFO of packed transitions with a fixed capacity.
//!
//! Rows are stored in one preallocated `capacity x width` array. The `n`-th row ever
//! inserted (counting from 0) lives in slot `n mod capacity`, so the buffer's contents
//! *and* their slots are a function of the insertion history alone: a buffer rebuilt
//! from the last `capacity` rows (with their insertion numbers) samples exactly like the
//! original. Sampling draws slots uniformly from the filled ones.

use crate::kernels::linalg;
use crate::rl::transition::TransitionLayout;
use rand::Rng;

/// Errors of the replay buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// The capacity is zero.
    #[error("replay buffer capacity must be at least 1")]
    ZeroCapacity,
    /// The capacity times the row width does not fit in memory addressing.
    #[error("replay buffer of {capacity} rows of {width} values is too large")]
    TooLarge {
        /// Requested rows.
        capacity: usize,
        /// Values per row.
        width: usize,
    },
    /// Data is not a whole number of rows.
    #[error("{values} values are not whole transition rows of {width} values")]
    PartialRow {
        /// Values given.
        values: usize,
        /// Values per row.
        width: usize,
    },
    /// Restored rows do not continue the buffer's history.
    #[error("restored rows start at insertion {first_row}, but {total} rows were inserted")]
    OutOfOrder {
        /// Insertion number of the first restored row.
        first_row: u64,
        /// Rows inserted so far.
        total: u64,
    },
    /// The action bounds do not match the layout.
    #[error("action box has {got} dimensions, the transitions have {expected}")]
    ActionBox {
        /// Action dimension of the layout.
        expected: usize,
        /// Dimension of the bounds.
        got: usize,
    },
}

/// A sampled minibatch, row-major, actions rescaled to `[-1, 1]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Rows in the batch.
    pub size: usize,
    /// `s`, `size x obs_dim`.
    pub obs: Vec<f32>,
    /// `(s, a)` concatenated, `size x (obs_dim + action_dim)`: the critic input.
    pub obs_action: Vec<f32>,
    /// `r`, `size`.
    pub rewards: Vec<f32>,
    /// `s'`, `size x obs_dim`.
    pub next_obs: Vec<f32>,
    /// `1 - terminal`, `size`.
    pub not_terminal: Vec<f32>,
}

/// The FIFO replay buffer.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    layout: TransitionLayout,
    capacity: usize,
    rows: Vec<f32>,
    total: u64,
    action_mid: Vec<f32>,
    action_inv_half: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` rows (allocated now) for transitions of `layout`
    /// whose actions lie in the box `[low, high]`; sampled actions are mapped onto
    /// `[-1, 1]` as `(a - mid) / half` (the identity for the unit box).
    pub fn new(
        layout: TransitionLayout,
        capacity: usize,
        low: &[f32],
        high: &[f32],
    ) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::ZeroCapacity);
        }
        let width = layout.width();
        let values = capacity
            .checked_mul(width)
            .filter(|v| v.checked_mul(4).is_some_and(|b| b <= isize::MAX as usize))
            .ok_or(ReplayError::TooLarge { capacity, width })?;
        for got in [low.len(), high.len()] {
            if got != layout.action_dim {
                return Err(ReplayError::ActionBox {
                    expected: layout.action_dim,
                    got,
                });
            }
        }
        let action_mid = low.iter().zip(high).map(|(l, h)| (l + h) / 2.0).collect();
        let action_inv_half = low
            .iter()
            .zip(high)
            .map(|(l, h)| {
                let half = (h - l) / 2.0;
                if half > 0.0 { 1.0 / half } else { 0.0 }
            })
            .collect();
        Ok(Self {
            layout,
            capacity,
            rows: vec![0.0; values],
            total: 0,
            action_mid,
            action_inv_half,
        })
    }

    /// Row shape.
    pub fn layout(&self) -> TransitionLayout {
        self.layout
    }

    /// Most rows held.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Rows held.
    pub fn len(&self) -> usize {
        self.total.min(self.capacity as u64) as usize
    }

    /// True before the first insertion.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Rows inserted since the buffer was created (the insertion number of the next row).
    pub fn total_inserted(&self) -> u64 {
        self.total
    }

    /// Insertion number of the oldest row still held.
    pub fn oldest(&self) -> u64 {
        self.total - self.len() as u64
    }

    /// Appends whole rows in order, overwriting the oldest rows once full.
    pub fn push(&mut self, data: &[f32]) -> Result<(), ReplayError> {
        let first = self.total;
        self.restore(first, data)
    }

    /// Writes rows whose first has insertion number `first_row >= total_inserted()`,
    /// as if the rows in between had been inserted and overwritten: rebuilding a buffer
    /// from its persisted tail.
    pub fn restore(&mut self, first_row: u64, data: &[f32]) -> Result<(), ReplayError> {
        let width = self.layout.width();
        if !data.len().is_multiple_of(width) {
            return Err(ReplayError::PartialRow {
                values: data.len(),
                width,
            });
        }
        if first_row < self.total {
            return Err(ReplayError::OutOfOrder {
                first_row,
                total: self.total,
            });
        }
        let n = data.len() / width;
        // Only the last `capacity` rows can survive.
        let skip = n.saturating_sub(self.capacity);
        let cap = self.capacity as u64;
        let mut slot = ((first_row + skip as u64) % cap) as usize;
        let mut rest = &data[skip * width..];
        while !rest.is_empty() {
            let take = (self.capacity - slot).min(rest.len() / width);
            let (now, later) = rest.split_at(take * width);
            self.rows[slot * width..(slot + take) * width].copy_from_slice(now);
            rest = later;
            slot = (slot + take) % self.capacity;
        }
        self.total = first_row + n as u64;
        Ok(())
    }

    /// The row with insertion number `n`, if still held.
    pub fn row_by_insertion(&self, n: u64) -> Option<&[f32]> {
        if n < self.oldest() || n >= self.total {
            return None;
        }
        let slot = (n % self.capacity as u64) as usize;
        let width = self.layout.width();
        Some(&self.rows[slot * width..(slot + 1) * width])
    }

    /// Fills `batch` with `size` rows drawn uniformly with replacement (one
    /// `random_range(0..len)` per row, in row order).
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&self, size: usize, rng: &mut impl Rng, batch: &mut Batch) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        let (od, ad, width) = (
            self.layout.obs_dim,
            self.layout.action_dim,
            self.layout.width(),
        );
        batch.size = size;
        batch.obs.resize(size * od, 0.0);
        batch.obs_action.resize(size * (od + ad), 0.0);
        batch.rewards.resize(size, 0.0);
        batch.next_obs.resize(size * od, 0.0);
        batch.not_terminal.resize(size, 0.0);
        let len = self.len();
        for_slots(size, len, &self.rows, width, rng, |b, slot| {
            let row = &self.rows[slot * width..(slot + 1) * width];
            let (obs, rest) = row.split_at(od);
            let (action, rest) = rest.split_at(ad);
            let (reward, rest) = rest.split_at(1);
            let (next, terminal) = rest.split_at(od);
            linalg::copy_rows_exact(obs, od, &mut batch.obs[b * od..], od, od, 1);
            let sa = &mut batch.obs_action[b * (od + ad)..(b + 1) * (od + ad)];
            linalg::copy_rows_exact(obs, od, sa, od, od, 1);
            for (((dst, &a), &m), &ih) in sa[od..]
                .iter_mut()
                .zip(action)
                .zip(&self.action_mid)
                .zip(&self.action_inv_half)
            {
                *dst = (a - m) * ih;
            }
            batch.rewards[b] = reward[0];
            linalg::copy_rows_exact(next, od, &mut batch.next_obs[b * od..], od, od, 1);
            batch.not_terminal[b] = 1.0 - terminal[0];
        });
    }

    /// Fills `obs` with the observations of `size` rows drawn like [`ReplayBuffer::sample`]
    /// (the same draws give the same rows).
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample_obs(&self, size: usize, rng: &mut impl Rng, obs: &mut Vec<f32>) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        let (od, width) = (self.layout.obs_dim, self.layout.width());
        obs.resize(size * od, 0.0);
        let len = self.len();
        for_slots(size, len, &self.rows, width, rng, |b, slot| {
            let row = &self.rows[slot * width..][..od];
            linalg::copy_rows_exact(row, od, &mut obs[b * od..], od, od, 1);
        });
    }
}

/// Calls `f(b, slot)` for `b = 0..size` with `slot = rng.random_range(0..len)` drawn in
/// that order. Slots are drawn a chunk at a time and their rows (of `width` values in
/// `rows`, mostly not in cache) touched first at both ends: those loads are independent
/// and overlap, where the copies would wait for one row after the other.
fn for_slots(
    size: usize,
    len: usize,
    rows: &[f32],
    width: usize,
    rng: &mut impl Rng,
    mut f: impl FnMut(usize, usize),
) {
    const CHUNK: usize = 64;
    let mut slots = [0usize; CHUNK];
    let mut b0 = 0;
    while b0 < size {
        let n = CHUNK.min(size - b0);
        for slot in &mut slots[..n] {
            *slot = rng.random_range(0..len);
        }
        let mut touched = 0.0f32;
        for &slot in &slots[..n] {
            touched += rows[slot * width] + rows[slot * width + width - 1];
        }
        std::hint::black_box(touched);
        for (i, &slot) in slots[..n].iter().enumerate() {
            f(b0 + i, slot);
        }
        b0 += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LAYOUT: TransitionLayout = TransitionLayout::new(1, 1);

    /// Row `n` of a synthetic history: every value encodes `n`.
    fn row(n: u64) -> [f32; 5] {
        let v = n as f32;
        [v, 0.5, v + 0.25, v + 1.0, 0.0]
    }

    fn rows(from: u64, to: u64) -> Vec<f32> {
        (from..to).flat_map(row).collect()
    }

    fn buffer(capacity: usize) -> ReplayBuffer {
        ReplayBuffer::new(LAYOUT, capacity, &[-1.0], &[1.0]).unwrap()
    }

    #[test]
    fn keeps_the_last_capacity_rows() {
        let mut b = buffer(4);
        b.push(&rows(0, 3)).unwrap();
        assert_eq!((b.len(), b.oldest()), (3, 0));
        b.push(&rows(3, 6)).unwrap();
        assert_eq!((b.len(), b.oldest(), b.total_inserted()), (4, 2, 6));
        assert!(b.row_by_insertion(1).is_none());
        for n in 2..6 {
            assert_eq!(b.row_by_insertion(n).unwrap(), row(n));
        }
        // A push larger than the capacity keeps its own tail.
        b.push(&rows(6, 15)).unwrap();
        for n in 11..15 {
            assert_eq!(b.row_by_insertion(n).unwrap(), row(n));
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert_eq!(
            ReplayBuffer::new(LAYOUT, 0, &[-1.0], &[1.0]).unwrap_err(),
            ReplayError::ZeroCapacity
        );
        assert!(ReplayBuffer::new(LAYOUT, 2, &[-1.0, 0.0], &[1.0]).is_err());
        let mut b = buffer(2);
        assert!(matches!(
            b.push(&[1.0, 2.0]),
            Err(ReplayError::PartialRow { .. })
        ));
        b.push(&rows(0, 3)).unwrap();
        assert!(matches!(
            b.restore(1, &rows(1, 2)),
            Err(ReplayError::OutOfOrder { .. })
        ));
    }

    #[test]
    fn sampling_rescales_actions_and_flags_terminals() {
        let mut b = ReplayBuffer::new(LAYOUT, 8, &[0.0], &[2.0]).unwrap();
        b.push(&[0.3, 1.5, -1.0, 0.4, 1.0]).unwrap();
        let mut batch = Batch::default();
        b.sample(3, &mut crate::seed::rng(1), &mut batch);
        assert_eq!(batch.obs, vec![0.3; 3]);
        assert_eq!(batch.obs_action, vec![0.3, 0.5, 0.3, 0.5, 0.3, 0.5]);
        assert_eq!(batch.rewards, vec![-1.0; 3]);
        assert_eq!(batch.next_obs, vec![0.4; 3]);
        assert_eq!(batch.not_terminal, vec![0.0; 3]);
        let mut obs = Vec::new();
        b.sample_obs(2, &mut crate::seed::rng(1), &mut obs);
        assert_eq!(obs, vec![0.3; 2]);
    }

    proptest! {
        /// Rebuilding from any contiguous tail covering the held rows samples identically.
        #[test]
        fn restored_tail_samples_identically(
            capacity in 1usize..20,
            chunks in proptest::collection::vec(0u64..9, 1..12),
            seed in any::<u64>(),
        ) {
            let mut original = buffer(capacity);
            let mut bounds = Vec::new();
            let mut n = 0;
            for c in &chunks {
                original.push(&rows(n, n + c)).unwrap();
                bounds.push((n, n + c));
                n += c;
            }
            prop_assume!(!original.is_empty());
            // Keep only the chunks that still hold a live row, as storage does.
            let keep_from = original.oldest();
            let mut rebuilt = buffer(capacity);
            for &(a, b) in bounds.iter().filter(|(_, b)| *b > keep_from) {
                rebuilt.restore(a, &rows(a, b)).unwrap();
            }
            prop_assert_eq!(rebuilt.len(), original.len());
            prop_assert_eq!(rebuilt.total_inserted(), original.total_inserted());
            let (mut x, mut y) = (Batch::default(), Batch::default());
            original.sample(16, &mut crate::seed::rng(seed), &mut x);
            rebuilt.sample(16, &mut crate::seed::rng(seed), &mut y);
            prop_assert_eq!(x, y);
        }
    }
}
