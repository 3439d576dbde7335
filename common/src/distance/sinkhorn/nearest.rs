//! The nearest centroid of a histogram under the Sinkhorn distance: exact lower bounds
//! prune the candidates, the survivors run as one batch.

use super::*;

// ---------------------------------------------------------------------------------------
// Nearest centroid.

/// Result of a [`nearest`] search with its work counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestOutcome {
    /// Index of the nearest centroid (lowest index among equal costs).
    pub index: usize,
    /// Its Sinkhorn cost `<P, C>` (query as `a`, centroid as `b`).
    pub cost: f64,
    /// Centroids whose cost was computed (the rest were pruned by the lower bound).
    pub evaluations: usize,
    /// Whether every run done converged (the guarantee's condition, see [`nearest`]).
    pub all_converged: bool,
}

/// The centroids normalised to unit mass, validated once.
struct Prepared {
    n: usize,
    /// `M x n`, row-major.
    centroids: Vec<f64>,
}

impl Prepared {
    fn new<C: AsRef<[T]>, T: Copy + Into<f64>>(
        centroids: &[C],
        cost: &CostMatrix,
    ) -> Result<Self, SinkhornError> {
        if cost.rows != cost.cols {
            return Err(SinkhornError::NotSquare {
                rows: cost.rows,
                cols: cost.cols,
            });
        }
        if centroids.is_empty() {
            return Err(SinkhornError::NoCentroids);
        }
        let n = cost.rows;
        let mut out = Vec::with_capacity(centroids.len() * n);
        let mut row = Vec::with_capacity(n);
        for (k, c) in centroids.iter().enumerate() {
            dense_unit(c.as_ref(), n, Operand::Centroid(k), &mut row)?;
            out.extend_from_slice(&row);
        }
        Ok(Self { n, centroids: out })
    }

    fn search<T: Copy + Into<f64>>(
        &self,
        query: &[T],
        which: Operand,
        cost: &CostMatrix,
        ws: &mut Sinkhorn,
    ) -> Result<NearestOutcome, SinkhornError> {
        let mut p = Vec::with_capacity(self.n);
        dense_unit(query, self.n, which, &mut p)?;
        // A run that converged has ||q' - q||_1 <= sqrt(n) ||q' - q||_2 < sqrt(n) tol.
        let slack = (self.n as f64).sqrt() * ws.config.tol;
        let mut order: Vec<(f64, usize)> = self
            .centroids
            .chunks_exact(self.n)
            .map(|q| cost.lower_bound(&p, q, slack))
            .enumerate()
            .map(|(k, lb)| (lb, k))
            .collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        // The best-bound centroid's cost (one stabilised run) bounds the search: a
        // centroid whose lower bound exceeds it (plus what the tolerance and the
        // batch's other summation order can move a cost) cannot be the nearest.
        let first = order[0].1;
        let single = ws.transport_cost(&p, self.centroid(first), cost)?;
        let margin = 2.0 * slack * cost.max_abs + 1e-12 * cost.max_abs;
        // The best-bound centroid is always a candidate: a run that stopped at `max_iter`
        // can come out below its own bound, and the search must still name a centroid.
        let candidates: Vec<usize> = order
            .iter()
            .enumerate()
            .take_while(|(rank, (lb, _))| *rank == 0 || *lb <= single.cost + margin)
            .map(|(_, &(_, k))| k)
            .collect();
        let costs = self.costs_of(&p, &candidates, cost, ws)?;
        let mut best = NearestOutcome {
            index: usize::MAX,
            cost: f64::INFINITY,
            evaluations: candidates.len(),
            all_converged: single.converged,
        };
        for (&k, &(c, converged)) in candidates.iter().zip(&costs) {
            best.all_converged &= converged;
            if c < best.cost || (c == best.cost && k < best.index) {
                best.cost = c;
                best.index = k;
            }
        }
        Ok(best)
    }

    /// Centroid `k`, unit mass.
    fn centroid(&self, k: usize) -> &[f64] {
        &self.centroids[k * self.n..(k + 1) * self.n]
    }

    /// The Sinkhorn costs (query `p` as `a`) and convergence of the centroids
    /// `which`, batched ([`batch`]), with the stabilised single solver for any the
    /// batch hands back.
    fn costs_of(
        &self,
        p: &[f64],
        which: &[usize],
        cost: &CostMatrix,
        ws: &mut Sinkhorn,
    ) -> Result<Vec<(f64, bool)>, SinkhornError> {
        let support: Vec<usize> = (0..self.n).filter(|&i| p[i] > 0.0).collect();
        let a: Vec<f64> = support.iter().map(|&i| p[i]).collect();
        let targets: Vec<&[f64]> = which.iter().map(|&k| self.centroid(k)).collect();
        let config = ws.config;
        let isa = ws.isa;
        let batched = ws.batch.run(isa, &config, cost, &support, &a, &targets);
        batched
            .into_iter()
            .zip(&targets)
            .map(|(out, q)| match out {
                Some(o) => Ok((o.cost, o.converged)),
                None => ws.transport_cost(p, q, cost).map(|o| (o.cost, o.converged)),
            })
            .collect()
    }
}

/// Validates a histogram of length `n` and writes it normalised to unit mass.
fn dense_unit<T: Copy + Into<f64>>(
    h: &[T],
    n: usize,
    which: Operand,
    out: &mut Vec<f64>,
) -> Result<(), SinkhornError> {
    let mut idx = Vec::new();
    let mut w = Vec::new();
    gather(h, n, which, &mut idx, &mut w)?;
    out.clear();
    out.resize(n, 0.0);
    for (&i, &x) in idx.iter().zip(&w) {
        out[i] = x;
    }
    Ok(())
}

/// The centroid nearest to `query` under the Sinkhorn cost (`query` as `a`, each
/// centroid as `b`, all on the bins of the square `cost`), with `ws`'s config:
/// `(index, cost)`. See [`nearest_with_stats`] for the guarantee.
pub fn nearest<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<(usize, f64), SinkhornError> {
    let out = nearest_with_stats(query, centroids, cost, ws)?;
    Ok((out.index, out.cost))
}

/// [`nearest`], also reporting how many centroids' costs were computed.
///
/// # Search
///
/// For each centroid `k` an exact lower bound `LB_k` on `<P, C>` over **all**
/// couplings `P` of (query, centroid) is computed: the larger of the mass bound
/// (with `C_ii = 0` and `c = min_{i != j} C_ij`: `c * ||p - q||_1 / 2`, the mass
/// that must move at least `c`; in general `d + (c - d) ||p - q||_1 / 2` with
/// `d = min_i C_ii`) and the dual bounds `|sum_i (p_i - q_i) C_ik|` of a few
/// landmark bins `k` (valid for any metric cost, by the triangle inequality; for
/// other costs their measured violation is subtracted, so they stay valid). The
/// entropic plan has rows summing to `p` exactly but columns only within the
/// tolerance, so each bound is lowered by what a column-marginal error of
/// `||.||_1 <= sqrt(n) tol` (the most a converged run leaves) and rounding could
/// change.
///
/// The centroid of smallest bound is run once (stabilised single solver); every
/// centroid whose bound is at most that cost, plus `2 sqrt(n) tol max|C|` for the
/// tolerance, is a candidate, and the candidates' costs are computed together, as
/// one batch of matrix products (falling back to the single solver for any the
/// batch cannot run, see the `batch` module). The result is the candidate of
/// least batched cost, ties to the lowest index.
///
/// # Guarantee
///
/// A centroid's batched cost depends only on the query, the centroid and the
/// config (not on the other candidates, the search or the thread count), and agrees
/// with the single solver's to within the tolerance. The result is **exactly**
/// `argmin_k cost_k` over these costs ([`all_costs`]) whenever every pruned
/// centroid's run would have converged and the batched and single costs of the
/// best-bound centroid differ by less than the margin above; a pruned run that would
/// hit `max_iter` could in principle come out below its bound by
/// `(c - d) * ||P^T 1 - q||_1 / 2`. `all_converged` tells whether the runs done
/// converged.
pub fn nearest_with_stats<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<NearestOutcome, SinkhornError> {
    Prepared::new(centroids, cost)?.search(query, Operand::Query(0), cost, ws)
}

/// [`nearest_with_stats`] for every query, in parallel (rayon, one workspace per
/// worker). Each query's search is independent and deterministic, so the results
/// do not depend on the number of threads.
pub fn nearest_batch<Q, C, T>(
    queries: &[Q],
    centroids: &[C],
    cost: &CostMatrix,
    config: &SinkhornConfig,
) -> Result<Vec<NearestOutcome>, SinkhornError>
where
    Q: AsRef<[T]> + Sync,
    C: AsRef<[T]>,
    T: Copy + Into<f64> + Sync,
{
    config.validate()?;
    let prepared = Prepared::new(centroids, cost)?;
    queries
        .par_iter()
        .enumerate()
        .map_init(
            || Sinkhorn::new(*config),
            |ws, (k, q)| match ws {
                Ok(ws) => prepared.search(q.as_ref(), Operand::Query(k), cost, ws),
                Err(e) => Err(e.clone()),
            },
        )
        .collect()
}

/// Brute force: every centroid's Sinkhorn cost (query as `a`), in index order, as
/// [`nearest`] computes them (batched).
pub fn all_costs<C: AsRef<[T]>, T: Copy + Into<f64>>(
    query: &[T],
    centroids: &[C],
    cost: &CostMatrix,
    ws: &mut Sinkhorn,
) -> Result<Vec<f64>, SinkhornError> {
    let prepared = Prepared::new(centroids, cost)?;
    let mut p = Vec::with_capacity(prepared.n);
    dense_unit(query, prepared.n, Operand::Query(0), &mut p)?;
    let all: Vec<usize> = (0..centroids.len()).collect();
    Ok(prepared
        .costs_of(&p, &all, cost, ws)?
        .into_iter()
        .map(|(c, _)| c)
        .collect())
}
