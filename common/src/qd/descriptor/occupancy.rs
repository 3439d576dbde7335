//! The occupancy index: the nearest occupancy centroid of every tanh-squashed
//! state-action pair (thesis Definition 29), by a blocked search over the centroids.

use super::*;

/// Lanes of the blocked nearest-centroid search: centroids per block, blocks per chunk.
const LANES: usize = 8;

/// Index stored in padding lanes; never returned.
const PAD: i32 = i32::MAX;

/// Occupancy centroids laid out for a fast exact nearest-centroid search.
///
/// The centroids are split recursively at the median of their widest coordinate into
/// leaves of at most `LANES` (8) centroids (a k-d tree). Each leaf is a block that stores,
/// for each coordinate `k`, the `k`-th coordinates of its centroids side by side, so its
/// squared distances are computed lane-wise; the bounding boxes of the blocks are stored
/// the same way, `LANES` blocks at a time. A query scans the block whose leaf contains
/// it, then every other block whose box is not farther than the best distance so far.
///
/// The result is exactly that of the definition, `Centroids::nearest(x, Metric::L2)`:
/// squared distances are summed over coordinates in increasing order from zero, like
/// [`crate::qd::cvt::distance`], and ties go to the lowest index. Skipping is exact too: the
/// box bound is the same sum over per-coordinate gaps that are, after rounding, no larger
/// than any member's own differences, and rounding is monotone, so the bound never exceeds
/// the computed distance of a centroid in the box; a block is skipped only when its bound
/// is strictly greater than the best distance.
#[derive(Clone, PartialEq)]
pub struct Occupancy {
    dim: usize,
    len: usize,
    /// `[block][dim]` coordinates of the block's centroids; padding lanes hold `+inf`.
    coords: Vec<[f32; LANES]>,
    /// `[block]` centroid indices; padding lanes hold [`PAD`].
    index: Vec<[i32; LANES]>,
    /// `[chunk][dim]` lower corners of the boxes of blocks `chunk * LANES + lane`.
    box_low: Vec<[f32; LANES]>,
    /// `[chunk][dim]` upper corners of the block boxes.
    box_high: Vec<[f32; LANES]>,
    /// k-d tree, root first, used to find the first block of a query.
    nodes: Vec<Node>,
}

/// A node of the k-d tree.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Node {
    /// Centroids with coordinate `dim` below `value` are under `left`, the others under
    /// `right` (ties at the median may go either way).
    Split {
        dim: usize,
        value: f32,
        left: usize,
        right: usize,
    },
    /// A block of centroids.
    Leaf { block: usize },
}

impl std::fmt::Debug for Occupancy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Occupancy")
            .field("dim", &self.dim)
            .field("len", &self.len)
            .field("blocks", &self.index.len())
            .finish_non_exhaustive()
    }
}

impl Occupancy {
    /// Lays out `centroids`.
    pub fn new(centroids: &Centroids) -> Self {
        let dim = centroids.dim();
        let len = centroids.len();
        let mut occ = Self {
            dim,
            len,
            coords: Vec::new(),
            index: Vec::new(),
            box_low: Vec::new(),
            box_high: Vec::new(),
            nodes: Vec::new(),
        };
        let mut ids: Vec<usize> = (0..len).collect();
        occ.build(centroids, &mut ids);
        occ
    }

    /// Adds the subtree of `ids` and returns its node index.
    fn build(&mut self, centroids: &Centroids, ids: &mut [usize]) -> usize {
        let dim = self.dim;
        let node = self.nodes.len();
        if ids.len() <= LANES {
            let block = self.index.len();
            self.nodes.push(Node::Leaf { block });
            ids.sort_unstable();
            let mut index = [PAD; LANES];
            let mut coords = vec![[f32::INFINITY; LANES]; dim];
            for (j, &i) in ids.iter().enumerate() {
                // A tessellation in memory has far fewer than 2^31 centroids.
                index[j] = i32::try_from(i).unwrap_or(PAD - 1).min(PAD - 1);
                for (row, &c) in coords.iter_mut().zip(centroids.row(i)) {
                    row[j] = c;
                }
            }
            let (chunk, lane) = (block / LANES, block % LANES);
            if lane == 0 {
                self.box_low
                    .extend(std::iter::repeat_n([f32::INFINITY; LANES], dim));
                self.box_high
                    .extend(std::iter::repeat_n([f32::NEG_INFINITY; LANES], dim));
            }
            for (k, row) in coords.iter().enumerate() {
                let members = &row[..ids.len()];
                let low = members.iter().fold(f32::INFINITY, |m, &c| m.min(c));
                let high = members.iter().fold(f32::NEG_INFINITY, |m, &c| m.max(c));
                self.box_low[chunk * dim + k][lane] = low;
                self.box_high[chunk * dim + k][lane] = high;
            }
            self.index.push(index);
            self.coords.extend(coords);
            return node;
        }
        // Split the widest coordinate at the median (ties by index, so that the layout
        // depends on the centroids only).
        let spread = |k: usize| {
            let (low, high) = ids
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &i| {
                    let c = centroids.row(i)[k];
                    (l.min(c), h.max(c))
                });
            high - low
        };
        let split_dim = (1..dim).fold(0, |best, k| if spread(k) > spread(best) { k } else { best });
        ids.sort_unstable_by(|&a, &b| {
            centroids.row(a)[split_dim]
                .total_cmp(&centroids.row(b)[split_dim])
                .then(a.cmp(&b))
        });
        let mid = ids.len() / 2;
        let value = centroids.row(ids[mid])[split_dim];
        self.nodes.push(Node::Leaf { block: 0 });
        let (left_ids, right_ids) = ids.split_at_mut(mid);
        let left = self.build(centroids, left_ids);
        let right = self.build(centroids, right_ids);
        self.nodes[node] = Node::Split {
            dim: split_dim,
            value,
            left,
            right,
        };
        node
    }

    /// Number of centroids.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: there is at least one centroid.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Dimension of the centroids.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Index of the centroid nearest to `x` in Euclidean distance, ties to the lowest index;
    /// 0 when `x` has a NaN coordinate. `x.len()` must equal [`Occupancy::dim`].
    pub fn nearest(&self, x: &[f32]) -> usize {
        debug_assert_eq!(x.len(), self.dim);
        let mut node = 0;
        let first = loop {
            match self.nodes[node] {
                Node::Leaf { block } => break block,
                Node::Split {
                    dim,
                    value,
                    left,
                    right,
                } => {
                    node = if x[dim] < value { left } else { right };
                }
            }
        };
        let mut best = [f32::INFINITY; LANES];
        let mut best_index = [PAD; LANES];
        let mut bound = self.scan(x, first, f32::INFINITY, &mut best, &mut best_index);
        let blocks = self.index.len();
        let chunks = self
            .box_low
            .chunks_exact(self.dim)
            .zip(self.box_high.chunks_exact(self.dim));
        for (chunk, (lows, highs)) in chunks.enumerate() {
            let mut lb = [0.0f32; LANES];
            for ((&xk, low), high) in x.iter().zip(lows).zip(highs) {
                for j in 0..LANES {
                    // max(low - x, x - high, 0), with a NaN gap counted as 0.
                    let (below, above) = (low[j] - xk, xk - high[j]);
                    let gap = if below > above { below } else { above };
                    let gap = if gap > 0.0 { gap } else { 0.0 };
                    lb[j] += gap * gap;
                }
            }
            if lb.iter().all(|&l| l > bound) {
                continue;
            }
            for (j, &l) in lb.iter().enumerate() {
                let block = chunk * LANES + j;
                if l > bound || block == first || block >= blocks {
                    continue;
                }
                bound = bound.min(self.scan(x, block, bound, &mut best, &mut best_index));
            }
        }
        let mut min = f32::INFINITY;
        let mut index = PAD;
        for j in 0..LANES {
            if best[j] < min || (best[j] == min && best_index[j] < index) {
                min = best[j];
                index = best_index[j];
            }
        }
        if index == PAD { 0 } else { index as usize }
    }

    /// Squared distances to the centroids of `block`, folded lane-wise into the running
    /// lexicographic minimum of `(distance, index)` unless all exceed `bound`; returns the
    /// smallest distance of the block (`+inf` if all are NaN).
    #[inline]
    fn scan(
        &self,
        x: &[f32],
        block: usize,
        bound: f32,
        best: &mut [f32; LANES],
        best_index: &mut [i32; LANES],
    ) -> f32 {
        let rows = &self.coords[block * self.dim..(block + 1) * self.dim];
        let index = &self.index[block];
        let mut d = [0.0f32; LANES];
        for (&xk, row) in x.iter().zip(rows) {
            for j in 0..LANES {
                let diff = xk - row[j];
                d[j] += diff * diff;
            }
        }
        let min = d
            .iter()
            .fold(f32::INFINITY, |m, &v| if v < m { v } else { m });
        // A block whose nearest centroid is farther than the best so far cannot hold the
        // answer.
        if min > bound {
            return min;
        }
        for j in 0..LANES {
            if d[j] < best[j] || (d[j] == best[j] && index[j] < best_index[j]) {
                best[j] = d[j];
                best_index[j] = index[j];
            }
        }
        min
    }
}
