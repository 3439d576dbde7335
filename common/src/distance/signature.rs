//! Truncated path signatures (thesis Section 4.1.4) of piecewise-linear paths.
//!
//! An episode is a sequence of points `x_0, ..., x_{n-1}` in `R^d` (states or
//! state-actions), read as the piecewise-linear path through them. Its signature of depth
//! `k` is the sequence of iterated integrals `S(X)^{i_1...i_j}` for `1 <= j <= k`
//! (eqs. 4.6 to 4.8). The signature of one linear segment with increment `D` is
//! `exp(D) = (1, D, D⊗D/2!, ..., D^{⊗k}/k!)`, and by Chen's identity the signature of a
//! concatenation is the truncated tensor product `S(X*Y) = S(X) ⊗ S(Y)`. The workspace
//! keeps the running signature and multiplies it in place by `exp(D)` of each new
//! segment, level by level from the top level down, with the Horner scheme
//!
//! `S_j <- S_j + (((D/j + S_1) ⊗ D/(j-1) + S_2) ⊗ D/(j-2) + ... + S_{j-1}) ⊗ D`,
//!
//! which reads only the lower levels, still old while level `j` is updated. One step
//! costs about `d^k + 2 d^(k-1) + ...` multiply-adds and no allocation.
//!
//! # Layout
//!
//! Exactly that of iisignature's `sig(path, depth)`: the level-0 term 1 is omitted, levels
//! `1..=k` are concatenated, level `j` holds `d^j` entries, and the entry of the word
//! `(i_1, ..., i_j)` (0-based letters) sits at offset `d + d^2 + ... + d^(j-1)` plus
//! `i_1 d^(j-1) + i_2 d^(j-2) + ... + i_j`: lexicographic order with the first letter most
//! significant (level 2 is the row-major `d x d` matrix `S[i_1][i_2]`).
//!
//! # Memory
//!
//! A descriptor has [`signature_len`]`(d, k) = d + d^2 + ... + d^k` entries, stored as
//! `f32` by the descriptor layer: [`signature_bytes_f32`] bytes, and an archive of `M`
//! descriptors needs [`archive_bytes_f32`]` = 4 M signature_len(d, k)` bytes for them (plus
//! as much again for a generation's offspring batch of the same size). With the thesis's
//! Table 6.2 dimensions (its counts include the level-0 term, one more than ours): depth 3
//! on PointMaze (d = 4) is 84 entries (336 B); on Walker2D (d = 23) 12,719 entries
//! (50.9 kB); on Ant-Trap (d = 103) 1,103,439 entries, 4.41 MB per descriptor and
//! 4.41 GB for an archive of 1000 (8.8 GB in the thesis's f64); on Ant-Maze (d = 109)
//! 1,307,019 entries, 5.23 MB per descriptor and 5.23 GB for 1000. Depth 2 on Ant-Trap is
//! 10,712 entries (42.8 kB). The workspace itself holds the running signature (f64) plus
//! two scratch levels of `d^(k-1)` entries.
//!
//! # Aggregation
//!
//! The thesis aggregates several episodes of a policy by the mean of their signatures
//! (Table 4.1, "Mean of Signatures"; an estimate of the expected signature):
//! [`SignatureMean`].

/// Errors of signature computation.
#[derive(Debug, Clone, thiserror::Error, PartialEq, Eq)]
pub enum SignatureError {
    /// The path dimension is zero.
    #[error("signature needs a path dimension of at least 1")]
    ZeroDimension,
    /// The depth is zero.
    #[error("signature needs a depth of at least 1")]
    ZeroDepth,
    /// `d + d^2 + ... + d^k` (or its size in bytes) does not fit in `usize`.
    #[error("signature of dimension {dim} and depth {depth} is too large to address")]
    TooLarge { dim: usize, depth: usize },
    /// The flat path buffer does not hold a whole number of points.
    #[error("path buffer of {len} values is not a multiple of dimension {dim}")]
    BadShape { len: usize, dim: usize },
    /// The path has no point at all.
    #[error("path has no points")]
    EmptyPath,
    /// A path coordinate is NaN or infinite (`index` counts values of the flat buffer, or
    /// the coordinate within a single pushed point).
    #[error("path value {index} is not finite")]
    NotFinite { index: usize },
    /// A pushed point has the wrong number of coordinates.
    #[error("point has {got} coordinates, expected {dim}")]
    PointDimension { got: usize, dim: usize },
    /// A signature slice has the wrong length for the shape.
    #[error("signature has {got} entries, expected {expected}")]
    SignatureLength { got: usize, expected: usize },
    /// The mean of zero signatures was asked for.
    #[error("no episode signature was added")]
    NoEpisodes,
}

/// Number of entries of the depth-`depth` signature of a path in `R^dim` without the
/// level-0 term: `dim + dim^2 + ... + dim^depth`.
pub fn signature_len(dim: usize, depth: usize) -> Result<usize, SignatureError> {
    if dim == 0 {
        return Err(SignatureError::ZeroDimension);
    }
    if depth == 0 {
        return Err(SignatureError::ZeroDepth);
    }
    let too_large = SignatureError::TooLarge { dim, depth };
    let mut total = 0usize;
    let mut level = 1usize;
    for _ in 0..depth {
        level = level.checked_mul(dim).ok_or_else(|| too_large.clone())?;
        total = total.checked_add(level).ok_or_else(|| too_large.clone())?;
    }
    Ok(total)
}

/// Bytes of one signature descriptor stored as `f32`: `4 * signature_len(dim, depth)`.
pub fn signature_bytes_f32(dim: usize, depth: usize) -> Result<usize, SignatureError> {
    signature_len(dim, depth)?
        .checked_mul(size_of::<f32>())
        .ok_or(SignatureError::TooLarge { dim, depth })
}

/// Bytes of `descriptors` signature descriptors stored as `f32` (an archive of that many
/// elites, or a batch of that many offspring): `4 * descriptors * signature_len(dim, depth)`.
/// For example depth 3 on Ant-Trap (`dim` 103, thesis Table 6.2) with 1000 descriptors is
/// 4,413,756,000 bytes.
pub fn archive_bytes_f32(
    dim: usize,
    depth: usize,
    descriptors: usize,
) -> Result<usize, SignatureError> {
    signature_bytes_f32(dim, depth)?
        .checked_mul(descriptors)
        .ok_or(SignatureError::TooLarge { dim, depth })
}

/// Offsets of levels `1..=depth` in the flat layout, plus the total length at the end.
fn level_offsets(dim: usize, depth: usize, offsets: &mut Vec<usize>) {
    offsets.clear();
    let mut offset = 0;
    let mut level = 1;
    for _ in 0..depth {
        offsets.push(offset);
        level *= dim;
        offset += level;
    }
    offsets.push(offset);
}

/// Running truncated signature of a path fed point by point, with all buffers it needs.
///
/// Create it once per shape and reuse it: [`SignatureWorkspace::compute`] and
/// [`SignatureWorkspace::push_point`] allocate nothing.
#[derive(Debug, Clone)]
pub struct SignatureWorkspace {
    dim: usize,
    depth: usize,
    /// Start of level `j` (1-based) at `offsets[j - 1]`; `offsets[depth]` is the length.
    offsets: Vec<usize>,
    /// Levels `1..=depth` of the running signature, in the iisignature layout.
    state: Vec<f64>,
    /// Last point pushed.
    last: Vec<f64>,
    /// `D / j` for `j = 1..=depth`, `depth x dim`, of the current segment.
    scaled: Vec<f64>,
    /// Horner scratch, `dim^(depth-1)` entries each.
    scratch_a: Vec<f64>,
    scratch_b: Vec<f64>,
    points: usize,
}

impl SignatureWorkspace {
    /// A workspace for paths in `R^dim` and signatures of depth `depth`.
    pub fn new(dim: usize, depth: usize) -> Result<Self, SignatureError> {
        let len = signature_len(dim, depth)?;
        let mut offsets = Vec::with_capacity(depth + 1);
        level_offsets(dim, depth, &mut offsets);
        // dim^(depth-1) <= len, so it cannot overflow.
        let scratch = dim.pow(u32::try_from(depth - 1).unwrap_or(u32::MAX));
        Ok(Self {
            dim,
            depth,
            offsets,
            state: vec![0.0; len],
            last: vec![0.0; dim],
            scaled: vec![0.0; depth * dim],
            scratch_a: vec![0.0; scratch],
            scratch_b: vec![0.0; scratch],
            points: 0,
        })
    }

    /// Path dimension `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Truncation depth `k`.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Length of the signature, [`signature_len`]`(d, k)`.
    pub fn len(&self) -> usize {
        self.state.len()
    }

    /// Always false: a signature has at least one entry.
    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }

    /// Number of points pushed since the last reset.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Starts a new path (the signature of the empty path: all entries zero).
    pub fn reset(&mut self) {
        self.state.fill(0.0);
        self.points = 0;
    }

    /// Appends one point of dimension `d` to the path; from the second point on, the
    /// running signature is multiplied by `exp` of the new segment's increment.
    pub fn push_point<T: Copy + Into<f64>>(&mut self, point: &[T]) -> Result<(), SignatureError> {
        if point.len() != self.dim {
            return Err(SignatureError::PointDimension {
                got: point.len(),
                dim: self.dim,
            });
        }
        if let Some(index) = point.iter().position(|&v| !v.into().is_finite()) {
            return Err(SignatureError::NotFinite { index });
        }
        self.push_valid(point);
        Ok(())
    }

    /// The signature of the path pushed so far: levels `1..=depth` in the iisignature
    /// layout (all zeros for fewer than two points).
    pub fn signature(&self) -> &[f64] {
        &self.state
    }

    /// Signature of the whole path `path` (row-major, `points x d`), replacing whatever
    /// was pushed before. A single point gives all zeros.
    pub fn compute<T: Copy + Into<f64>>(&mut self, path: &[T]) -> Result<&[f64], SignatureError> {
        if !path.len().is_multiple_of(self.dim) {
            return Err(SignatureError::BadShape {
                len: path.len(),
                dim: self.dim,
            });
        }
        if path.is_empty() {
            return Err(SignatureError::EmptyPath);
        }
        if let Some(index) = path.iter().position(|&v| !v.into().is_finite()) {
            return Err(SignatureError::NotFinite { index });
        }
        self.reset();
        for point in path.chunks_exact(self.dim) {
            self.push_valid(point);
        }
        Ok(&self.state)
    }

    /// [`SignatureWorkspace::compute`] into `out`, which must have [`Self::len`] entries.
    pub fn compute_into<T: Copy + Into<f64>>(
        &mut self,
        path: &[T],
        out: &mut [f64],
    ) -> Result<(), SignatureError> {
        if out.len() != self.len() {
            return Err(SignatureError::SignatureLength {
                got: out.len(),
                expected: self.len(),
            });
        }
        out.copy_from_slice(self.compute(path)?);
        Ok(())
    }

    fn push_valid<T: Copy + Into<f64>>(&mut self, point: &[T]) {
        if self.points > 0 {
            for (j, s) in self.scaled.chunks_exact_mut(self.dim).enumerate() {
                let divisor = (j + 1) as f64;
                for ((s, &p), &l) in s.iter_mut().zip(point).zip(&self.last) {
                    *s = (p.into() - l) / divisor;
                }
            }
            self.apply_segment();
        }
        for (l, &p) in self.last.iter_mut().zip(point) {
            *l = p.into();
        }
        self.points += 1;
    }

    /// `state <- state ⊗ exp(D)` with `D = scaled[0..dim]`, top level first.
    fn apply_segment(&mut self) {
        let d = self.dim;
        let delta = &self.scaled[..d];
        for k in (2..=self.depth).rev() {
            let (lower, upper) = self.state.split_at_mut(self.offsets[k - 1]);
            let target = &mut upper[..self.offsets[k] - self.offsets[k - 1]];
            // B_1 = D/k + S_1, then B_{i+1} = B_i ⊗ D/(k-i) + S_{i+1} for i < k-1, and
            // finally S_k += B_{k-1} ⊗ D. B lives in the scratch buffers.
            let first = &self.scaled[(k - 1) * d..k * d];
            let s1 = &lower[..d];
            let (mut cur, mut next) = (&mut self.scratch_a, &mut self.scratch_b);
            for ((c, &f), &s) in cur.iter_mut().zip(first).zip(s1) {
                *c = f + s;
            }
            let mut cur_len = d;
            for i in 1..k - 1 {
                let factor = &self.scaled[(k - i - 1) * d..(k - i) * d];
                let s_next = &lower[self.offsets[i]..self.offsets[i + 1]];
                let next_len = cur_len * d;
                for ((&b, out), s) in cur[..cur_len]
                    .iter()
                    .zip(next[..next_len].chunks_exact_mut(d))
                    .zip(s_next.chunks_exact(d))
                {
                    for ((o, &f), &s) in out.iter_mut().zip(factor).zip(s) {
                        *o = b * f + s;
                    }
                }
                std::mem::swap(&mut cur, &mut next);
                cur_len = next_len;
            }
            for (&b, out) in cur[..cur_len].iter().zip(target.chunks_exact_mut(d)) {
                for (o, &f) in out.iter_mut().zip(delta) {
                    *o += b * f;
                }
            }
        }
        for (s, &f) in self.state[..d].iter_mut().zip(delta) {
            *s += f;
        }
    }
}

/// Truncated tensor product of two signatures (Chen's identity): `out = a ⊗ b` up to
/// `depth`, all three in the iisignature layout without the level-0 term 1. If `a` is
/// the signature of a path `X` and `b` that of `Y`, `out` is the signature of `X`
/// followed by `Y` (translated to start at `X`'s end).
pub fn chen_product(
    dim: usize,
    depth: usize,
    a: &[f64],
    b: &[f64],
    out: &mut [f64],
) -> Result<(), SignatureError> {
    let len = signature_len(dim, depth)?;
    for got in [a.len(), b.len(), out.len()] {
        if got != len {
            return Err(SignatureError::SignatureLength { got, expected: len });
        }
    }
    let mut offsets = Vec::with_capacity(depth + 1);
    level_offsets(dim, depth, &mut offsets);
    for k in 1..=depth {
        let (start, end) = (offsets[k - 1], offsets[k]);
        let target = &mut out[start..end];
        for ((o, &x), &y) in target.iter_mut().zip(&a[start..end]).zip(&b[start..end]) {
            *o = x + y;
        }
        for i in 1..k {
            let left = &a[offsets[i - 1]..offsets[i]];
            let right = &b[offsets[k - i - 1]..offsets[k - i]];
            for (&x, row) in left.iter().zip(target.chunks_exact_mut(right.len())) {
                for (o, &y) in row.iter_mut().zip(right) {
                    *o += x * y;
                }
            }
        }
    }
    Ok(())
}

/// Mean of the signatures of several episodes (thesis Table 4.1, "Mean of Signatures").
///
/// Add each episode's signature with [`SignatureMean::add`] (or let the accumulator
/// compute it with [`SignatureMean::add_path`]) and read the mean with
/// [`SignatureMean::mean_into`]. Sums in f64.
#[derive(Debug, Clone)]
pub struct SignatureMean {
    sum: Vec<f64>,
    count: usize,
}

impl SignatureMean {
    /// An empty accumulator for signatures of `len` entries.
    pub fn new(len: usize) -> Self {
        Self {
            sum: vec![0.0; len],
            count: 0,
        }
    }

    /// An empty accumulator for signatures of the given shape.
    pub fn for_shape(dim: usize, depth: usize) -> Result<Self, SignatureError> {
        Ok(Self::new(signature_len(dim, depth)?))
    }

    /// Number of signatures added.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Forgets all added signatures.
    pub fn reset(&mut self) {
        self.sum.fill(0.0);
        self.count = 0;
    }

    /// Adds one episode's signature.
    pub fn add(&mut self, signature: &[f64]) -> Result<(), SignatureError> {
        if signature.len() != self.sum.len() {
            return Err(SignatureError::SignatureLength {
                got: signature.len(),
                expected: self.sum.len(),
            });
        }
        for (s, &v) in self.sum.iter_mut().zip(signature) {
            *s += v;
        }
        self.count += 1;
        Ok(())
    }

    /// Computes the signature of `path` with `workspace` and adds it.
    pub fn add_path<T: Copy + Into<f64>>(
        &mut self,
        workspace: &mut SignatureWorkspace,
        path: &[T],
    ) -> Result<(), SignatureError> {
        if workspace.len() != self.sum.len() {
            return Err(SignatureError::SignatureLength {
                got: workspace.len(),
                expected: self.sum.len(),
            });
        }
        let signature = workspace.compute(path)?;
        for (s, &v) in self.sum.iter_mut().zip(signature) {
            *s += v;
        }
        self.count += 1;
        Ok(())
    }

    /// Writes the mean of the added signatures to `out`.
    pub fn mean_into(&self, out: &mut [f64]) -> Result<(), SignatureError> {
        if self.count == 0 {
            return Err(SignatureError::NoEpisodes);
        }
        if out.len() != self.sum.len() {
            return Err(SignatureError::SignatureLength {
                got: out.len(),
                expected: self.sum.len(),
            });
        }
        let n = self.count as f64;
        for (o, &s) in out.iter_mut().zip(&self.sum) {
            *o = s / n;
        }
        Ok(())
    }

    /// The mean of the added signatures as a new vector.
    pub fn mean(&self) -> Result<Vec<f64>, SignatureError> {
        let mut out = vec![0.0; self.sum.len()];
        self.mean_into(&mut out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sig(dim: usize, depth: usize, path: &[f64]) -> Vec<f64> {
        let mut ws = SignatureWorkspace::new(dim, depth).unwrap();
        ws.compute(path).unwrap().to_vec()
    }

    /// `|a - b| <= 1e-9 * max(|b|, 1)` entrywise: the paths here have O(1) increments.
    fn close(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| (x - y).abs() <= 1e-9 * y.abs().max(1.0))
    }

    /// Strategy: (dim, depth, path of `points` points).
    fn path(points: std::ops::Range<usize>) -> impl Strategy<Value = (usize, usize, Vec<f64>)> {
        (1usize..4, 1usize..5, points).prop_flat_map(|(dim, depth, n)| {
            (
                Just(dim),
                Just(depth),
                proptest::collection::vec(-2.0f64..2.0, n * dim),
            )
        })
    }

    /// `D^{⊗j}/j!` for `j = 1..=depth`, word by word.
    fn exp_increment(dim: usize, depth: usize, delta: &[f64]) -> Vec<f64> {
        let mut out = Vec::new();
        let mut factorial = 1.0;
        for j in 1..=depth {
            factorial *= j as f64;
            for word in 0..dim.pow(j as u32) {
                let mut rest = word;
                let mut product = 1.0;
                for _ in 0..j {
                    product *= delta[rest % dim];
                    rest /= dim;
                }
                out.push(product / factorial);
            }
        }
        out
    }

    #[test]
    fn lengths_and_bytes() {
        assert_eq!(signature_len(2, 3), Ok(14));
        assert_eq!(signature_len(4, 3), Ok(84));
        assert_eq!(signature_len(23, 3), Ok(12_719));
        // Thesis Table 6.2 counts the level-0 term too.
        assert_eq!(signature_len(103, 3).map(|n| n + 1), Ok(1_103_440));
        assert_eq!(signature_len(109, 3).map(|n| n + 1), Ok(1_307_020));
        assert_eq!(signature_len(103, 2).map(|n| n + 1), Ok(10_713));
        assert_eq!(signature_len(109, 2).map(|n| n + 1), Ok(11_991));
        assert_eq!(signature_len(23, 2).map(|n| n + 1), Ok(553));
        assert_eq!(signature_len(4, 2).map(|n| n + 1), Ok(21));
        assert_eq!(signature_bytes_f32(4, 3), Ok(336));
        assert_eq!(archive_bytes_f32(103, 3, 1000), Ok(4_413_756_000));
        assert_eq!(signature_len(0, 3), Err(SignatureError::ZeroDimension));
        assert_eq!(signature_len(3, 0), Err(SignatureError::ZeroDepth));
        assert_eq!(
            signature_len(1 << 20, 4),
            Err(SignatureError::TooLarge {
                dim: 1 << 20,
                depth: 4
            })
        );
    }

    #[test]
    fn input_errors() {
        let mut ws = SignatureWorkspace::new(2, 2).unwrap();
        assert_eq!(
            ws.compute(&[1.0, 2.0, 3.0]).unwrap_err(),
            SignatureError::BadShape { len: 3, dim: 2 }
        );
        assert_eq!(
            ws.compute::<f64>(&[]).unwrap_err(),
            SignatureError::EmptyPath
        );
        assert_eq!(
            ws.compute(&[1.0, 2.0, f64::NAN, 0.0]).unwrap_err(),
            SignatureError::NotFinite { index: 2 }
        );
        assert_eq!(
            ws.push_point(&[1.0]).unwrap_err(),
            SignatureError::PointDimension { got: 1, dim: 2 }
        );
        assert_eq!(ws.compute(&[1.0f32, 2.0]).unwrap(), &[0.0; 6]);
        let mut mean = SignatureMean::new(6);
        assert_eq!(mean.mean().unwrap_err(), SignatureError::NoEpisodes);
        assert_eq!(
            mean.add(&[0.0; 5]).unwrap_err(),
            SignatureError::SignatureLength {
                got: 5,
                expected: 6
            }
        );
    }

    #[test]
    fn streaming_equals_batch() {
        let path = [0.0, 1.0, 0.5, -0.25, 2.0, 3.0, -1.0, 0.125];
        let mut ws = SignatureWorkspace::new(2, 3).unwrap();
        for point in path.chunks_exact(2) {
            ws.push_point(point).unwrap();
        }
        assert_eq!(ws.points(), 4);
        assert_eq!(ws.signature(), sig(2, 3, &path).as_slice());
    }

    #[test]
    fn mean_of_signatures() {
        let (a, b) = ([0.0, 0.0, 1.0, 2.0], [1.0, 1.0, 0.0, -1.0, 3.0, 0.5]);
        let mut ws = SignatureWorkspace::new(2, 3).unwrap();
        let mut mean = SignatureMean::for_shape(2, 3).unwrap();
        mean.add_path(&mut ws, &a).unwrap();
        mean.add(&sig(2, 3, &b)).unwrap();
        assert_eq!(mean.count(), 2);
        let expected: Vec<f64> = sig(2, 3, &a)
            .iter()
            .zip(sig(2, 3, &b))
            .map(|(x, y)| (x + y) / 2.0)
            .collect();
        assert_eq!(mean.mean().unwrap(), expected);
        mean.reset();
        assert_eq!(mean.count(), 0);
    }

    proptest! {
        #[test]
        fn chen_identity((dim, depth, first) in path(1..7), tail in proptest::collection::vec(-2.0f64..2.0, 1..18)) {
            let points = tail.len() / dim;
            prop_assume!(points >= 1);
            let second = &tail[..points * dim];
            // Y starts at the origin; the concatenation continues X from its end.
            let mut y = vec![0.0; dim];
            y.extend_from_slice(second);
            let end = &first[first.len() - dim..];
            let mut joined = first.clone();
            for point in second.chunks_exact(dim) {
                joined.extend(point.iter().zip(end).map(|(p, e)| p + e));
            }
            let mut product = vec![0.0; signature_len(dim, depth).unwrap()];
            chen_product(dim, depth, &sig(dim, depth, &first), &sig(dim, depth, &y), &mut product).unwrap();
            prop_assert!(close(&sig(dim, depth, &joined), &product));
        }

        #[test]
        fn translation_invariance((dim, depth, path) in path(1..10), shift in -5.0f64..5.0) {
            let moved: Vec<f64> = path.iter().enumerate().map(|(i, v)| v + shift * (i % dim + 1) as f64).collect();
            prop_assert!(close(&sig(dim, depth, &moved), &sig(dim, depth, &path)));
        }

        #[test]
        fn single_segment_is_exp((dim, depth, path) in path(2..3)) {
            let delta: Vec<f64> = (0..dim).map(|i| path[dim + i] - path[i]).collect();
            prop_assert!(close(&sig(dim, depth, &path), &exp_increment(dim, depth, &delta)));
        }

        #[test]
        fn level_one_is_total_increment((dim, depth, path) in path(1..10)) {
            let s = sig(dim, depth, &path);
            let n = path.len() / dim;
            for i in 0..dim {
                let increment = path[(n - 1) * dim + i] - path[i];
                prop_assert!((s[i] - increment).abs() <= 1e-12 * increment.abs().max(1.0));
            }
        }

        #[test]
        fn reversal_is_inverse((dim, depth, path) in path(1..10)) {
            let reversed: Vec<f64> = path.chunks_exact(dim).rev().flatten().copied().collect();
            let mut product = vec![0.0; signature_len(dim, depth).unwrap()];
            chen_product(dim, depth, &sig(dim, depth, &path), &sig(dim, depth, &reversed), &mut product).unwrap();
            prop_assert!(close(&product, &vec![0.0; product.len()]));
        }
    }
}
