//! Exact optimal transport between discrete distributions (thesis Definitions 21 and 22).
//!
//! [`emd`] computes the optimal transport cost
//! `min_P Σ_ij P_ij C_ij` over couplings `P ≥ 0` with row sums `a` and column sums `b`
//! (the earth mover's distance, POT's `ot.emd2`), exactly up to floating-point rounding.
//! [`emd_point_clouds`] is Definition 22: uniform weights on two samples and the
//! Euclidean (`W1`) or squared Euclidean (`W2²`) ground cost.
//!
//! The solver is the primal network simplex on the complete bipartite transportation
//! network (as in LEMON and POT): a spanning-tree basis kept strongly feasible (so
//! degenerate pivots cannot cycle), an initial basis from the north-west corner rule,
//! block-search pricing for the entering arc and the last blocking arc of the cycle
//! (in the cycle's orientation from its apex) as the leaving arc. The tree is stored as
//! parent pointers, depths and child lists; flows and potentials are `f64`.
//!
//! Bins of zero weight are dropped before solving (their rows and columns of the plan
//! are zero in every coupling, so the value is unchanged), and every buffer lives in an
//! [`EmdWorkspace`]: repeated calls on problems no larger than earlier ones allocate
//! nothing.

use thiserror::Error;

/// Relative tolerance on the difference of the total masses `Σ a` and `Σ b`.
///
/// Inputs whose masses differ by more than `MASS_RELATIVE_TOLERANCE * max(Σ a, Σ b)` are
/// rejected with [`OtError::MassMismatch`]. Nothing is renormalised: within the
/// tolerance the problem is solved on `a` and `b` as given, and the plan's marginals
/// match them up to that mass difference.
pub const MASS_RELATIVE_TOLERANCE: f64 = 1e-9;

/// A non-tree arc enters the basis only if its reduced cost is below
/// `-PRICING_TOLERANCE * max(|cost|, |potentials|)`: rounding noise does not pivot.
const PRICING_TOLERANCE: f64 = 1e-14;

/// Pivot budget when [`EmdWorkspace::set_max_iterations`] was not called: at least this,
/// or ten pivots per arc for large problems.
const DEFAULT_MIN_ITERATIONS: usize = 100_000;

/// No node (the root's parent, the end of a child list).
const NONE: usize = usize::MAX;

/// Why an optimal transport problem could not be solved.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OtError {
    /// A histogram or point cloud has no entries.
    #[error("{which} is empty")]
    Empty {
        /// `"a"`, `"b"`, `"x"` or `"y"`.
        which: &'static str,
    },
    /// The cost matrix does not have `rows * cols` entries.
    #[error("cost has {got} entries, expected {rows} x {cols}")]
    CostShape {
        /// Length of `a`.
        rows: usize,
        /// Length of `b`.
        cols: usize,
        /// Length of the cost slice.
        got: usize,
    },
    /// A weight is negative, infinite or NaN.
    #[error("{which}[{index}] = {value} is not a finite non-negative weight")]
    InvalidWeight {
        /// `"a"` or `"b"`.
        which: &'static str,
        /// Position of the weight.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A cost entry is negative, infinite or NaN.
    #[error("cost[{index}] = {value} is not a finite non-negative cost")]
    InvalidCost {
        /// Row-major position of the entry.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A histogram has total mass zero.
    #[error("{which} has zero total mass")]
    ZeroMass {
        /// `"a"` or `"b"`.
        which: &'static str,
    },
    /// The total masses differ by more than [`MASS_RELATIVE_TOLERANCE`] (relative).
    #[error("total masses differ: sum(a) = {sum_a}, sum(b) = {sum_b}")]
    MassMismatch {
        /// `Σ a`.
        sum_a: f64,
        /// `Σ b`.
        sum_b: f64,
    },
    /// The point dimension is zero.
    #[error("point dimension must be positive")]
    ZeroDimension,
    /// A point cloud's length is not a multiple of the dimension.
    #[error("{which} has {len} coordinates, not a multiple of dimension {dim}")]
    PointShape {
        /// `"x"` or `"y"`.
        which: &'static str,
        /// Length of the coordinate slice.
        len: usize,
        /// The point dimension.
        dim: usize,
    },
    /// A coordinate is infinite or NaN.
    #[error("{which}[{index}] = {value} is not a finite coordinate")]
    InvalidPoint {
        /// `"x"` or `"y"`.
        which: &'static str,
        /// Position of the coordinate in the flat slice.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The pivot budget ran out before optimality (see
    /// [`EmdWorkspace::set_max_iterations`]).
    #[error("network simplex stopped after {iterations} pivots without reaching optimality")]
    IterationLimit {
        /// Pivots done.
        iterations: usize,
    },
}

/// Ground cost between points for [`emd_point_clouds`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ground {
    /// `‖x - y‖₂`: the optimal cost is the Wasserstein-1 distance.
    Euclidean,
    /// `‖x - y‖₂²`: the optimal cost is the squared Wasserstein-2 distance.
    SquaredEuclidean,
}

/// One non-zero entry of an optimal transport plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanEntry {
    /// Row: index into `a` (or into the points `x`).
    pub i: usize,
    /// Column: index into `b` (or into the points `y`).
    pub j: usize,
    /// Mass moved from `i` to `j`.
    pub mass: f64,
}

/// Buffers for [`emd`] and friends, reused across calls.
///
/// A workspace only grows: after it has solved a problem with `n` rows and `m` columns
/// (after dropping zero bins), problems no larger solve without allocating.
#[derive(Debug, Clone, Default)]
pub struct EmdWorkspace {
    /// Non-zero weights of `a` (or the uniform row weights).
    supply: Vec<f64>,
    /// Non-zero weights of `b` (or the uniform column weights).
    demand: Vec<f64>,
    /// Original index of each kept row.
    rows: Vec<usize>,
    /// Original index of each kept column.
    cols: Vec<usize>,
    /// Cost restricted to the kept rows and columns, row-major.
    cost: Vec<f64>,
    tree: Tree,
    max_iterations: Option<usize>,
    iterations: usize,
}

impl EmdWorkspace {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Caps the number of simplex pivots per call (`None`: the default, the larger of
    /// 100,000 and ten per arc). Reaching the cap returns [`OtError::IterationLimit`].
    pub fn set_max_iterations(&mut self, max_iterations: Option<usize>) {
        self.max_iterations = max_iterations;
    }

    /// Simplex pivots done by the last successful call.
    pub fn last_iterations(&self) -> usize {
        self.iterations
    }
}

/// The spanning-tree basis. Nodes `0..n` are the rows (supplies), `n..n + m` the columns
/// (demands); node 0 is the root. The tree arc of node `u` joins it to `parent[u]` (in
/// the bipartite network it is the arc row → column, whichever of the two is the
/// row) and carries `flow[u]`; `pi` are the node potentials, zero reduced cost
/// `c_ij + pi_i - pi_(n+j)` on tree arcs.
///
/// The nodes are also threaded in a preorder of the tree (`thread` and `rev_thread`,
/// circular through the root): the subtree of `u` is the run of the thread from `u`
/// to `last[u]`.
#[derive(Debug, Clone, Default)]
struct Tree {
    parent: Vec<usize>,
    thread: Vec<usize>,
    rev_thread: Vec<usize>,
    last: Vec<usize>,
    depth: Vec<usize>,
    flow: Vec<f64>,
    pi: Vec<f64>,
    /// The stem of a pivot: `u_in` up to `u_out`.
    stem: Vec<usize>,
    /// Runs of the thread `(first, last)` that make up the re-rooted subtree.
    runs: Vec<(usize, usize)>,
}

impl Tree {
    fn reset(&mut self, nodes: usize) {
        for v in [
            &mut self.parent,
            &mut self.thread,
            &mut self.rev_thread,
            &mut self.last,
        ] {
            v.clear();
            v.resize(nodes, NONE);
        }
        self.depth.clear();
        self.depth.resize(nodes, 0);
        self.flow.clear();
        self.flow.resize(nodes, 0.0);
        self.pi.clear();
        self.pi.resize(nodes, 0.0);
    }

    /// Checks every invariant of the basis (test builds only).
    #[cfg(test)]
    fn validate(&self, n: usize, m: usize, cost: &[f64]) {
        let nodes = n + m;
        let mut order = std::vec![NONE; nodes];
        let mut u = 0;
        for k in 0..nodes {
            assert_eq!(order[u], NONE, "thread revisits {u}");
            order[u] = k;
            assert_eq!(self.rev_thread[self.thread[u]], u);
            u = self.thread[u];
        }
        assert_eq!(u, 0, "thread is not one cycle through every node");
        for u in 1..nodes {
            let p = self.parent[u];
            assert!((u < n) != (p < n), "arc {u}-{p} is not row-column");
            assert_eq!(self.depth[u], self.depth[p] + 1);
            let (i, j) = arc_of(u, p, n);
            let rc = cost[i * m + j] + self.pi[i] - self.pi[n + j];
            assert!(
                rc.abs() <= 1e-9 * (1.0 + cost[i * m + j]),
                "tree arc {i}-{j} reduced cost {rc}"
            );
            assert!(self.flow[u] >= -1e-12, "negative flow {}", self.flow[u]);
        }
        // The run u ..= last[u] is exactly the subtree of u: it holds every child's
        // position (so every descendant's) and has as many places as descendants.
        let mut size = std::vec![1usize; nodes];
        let mut by_order = std::vec![0; nodes];
        for u in 0..nodes {
            by_order[order[u]] = u;
        }
        for &x in by_order.iter().skip(1).rev() {
            size[self.parent[x]] += size[x];
        }
        for x in 1..nodes {
            let p = self.parent[x];
            assert!(
                order[p] < order[x] && order[x] <= order[self.last[p]],
                "{x} outside the run of {p}"
            );
        }
        for u in 0..nodes {
            assert_eq!(order[self.last[u]] + 1 - order[u], size[u], "run of {u}");
        }
    }
}

/// Exact optimal transport cost between histograms `a` (length `n`) and `b` (length
/// `m`) for the row-major `n × m` ground cost `cost`.
///
/// Weights must be finite and non-negative with equal totals up to
/// [`MASS_RELATIVE_TOLERANCE`] (they need not sum to one; nothing is renormalised, so
/// the value scales with the mass). Costs must be finite and non-negative.
pub fn emd(
    a: &[f64],
    b: &[f64],
    cost: &[f64],
    workspace: &mut EmdWorkspace,
) -> Result<f64, OtError> {
    solve_histograms(a, b, cost, workspace, None)
}

/// [`emd`], also writing an optimal plan into `plan` (cleared first): its non-zero
/// entries with indices into the original `a` and `b`. The plan is a basic solution, so
/// it has at most `n + m - 1` entries.
pub fn emd_with_plan(
    a: &[f64],
    b: &[f64],
    cost: &[f64],
    workspace: &mut EmdWorkspace,
    plan: &mut Vec<PlanEntry>,
) -> Result<f64, OtError> {
    solve_histograms(a, b, cost, workspace, Some(plan))
}

/// Optimal transport cost between the point clouds `x` (`n` points) and `y` (`m`
/// points), flat row-major with `dim` coordinates per point, each point weighted `1/n`
/// (resp. `1/m`): Definition 22 with `ground` as transport cost.
pub fn emd_point_clouds(
    x: &[f64],
    y: &[f64],
    dim: usize,
    ground: Ground,
    workspace: &mut EmdWorkspace,
) -> Result<f64, OtError> {
    solve_point_clouds(x, y, dim, ground, workspace, None)
}

/// [`emd_point_clouds`], also writing an optimal plan into `plan` (cleared first), with
/// masses summing to one.
pub fn emd_point_clouds_with_plan(
    x: &[f64],
    y: &[f64],
    dim: usize,
    ground: Ground,
    workspace: &mut EmdWorkspace,
    plan: &mut Vec<PlanEntry>,
) -> Result<f64, OtError> {
    solve_point_clouds(x, y, dim, ground, workspace, Some(plan))
}

fn check_weights(w: &[f64], which: &'static str) -> Result<f64, OtError> {
    if w.is_empty() {
        return Err(OtError::Empty { which });
    }
    let mut sum = 0.0;
    for (index, &value) in w.iter().enumerate() {
        if !(value.is_finite() && value >= 0.0) {
            return Err(OtError::InvalidWeight {
                which,
                index,
                value,
            });
        }
        sum += value;
    }
    if sum <= 0.0 {
        return Err(OtError::ZeroMass { which });
    }
    Ok(sum)
}

fn solve_histograms(
    a: &[f64],
    b: &[f64],
    cost: &[f64],
    ws: &mut EmdWorkspace,
    plan: Option<&mut Vec<PlanEntry>>,
) -> Result<f64, OtError> {
    let sum_a = check_weights(a, "a")?;
    let sum_b = check_weights(b, "b")?;
    let (rows, cols) = (a.len(), b.len());
    if rows.checked_mul(cols) != Some(cost.len()) {
        return Err(OtError::CostShape {
            rows,
            cols,
            got: cost.len(),
        });
    }
    if let Some(index) = cost.iter().position(|c| !(c.is_finite() && *c >= 0.0)) {
        return Err(OtError::InvalidCost {
            index,
            value: cost[index],
        });
    }
    if (sum_a - sum_b).abs() > MASS_RELATIVE_TOLERANCE * sum_a.max(sum_b) {
        return Err(OtError::MassMismatch { sum_a, sum_b });
    }

    ws.rows.clear();
    ws.supply.clear();
    for (i, &w) in a.iter().enumerate() {
        if w > 0.0 {
            ws.rows.push(i);
            ws.supply.push(w);
        }
    }
    ws.cols.clear();
    ws.demand.clear();
    for (j, &w) in b.iter().enumerate() {
        if w > 0.0 {
            ws.cols.push(j);
            ws.demand.push(w);
        }
    }
    ws.cost.clear();
    if ws.cols.len() == cols {
        for &i in &ws.rows {
            ws.cost.extend_from_slice(&cost[i * cols..(i + 1) * cols]);
        }
    } else {
        for &i in &ws.rows {
            let row = &cost[i * cols..(i + 1) * cols];
            ws.cost.extend(ws.cols.iter().map(|&j| row[j]));
        }
    }
    let value = solve(ws)?;
    if let Some(plan) = plan {
        write_plan(ws, 1.0, plan);
    }
    Ok(value)
}

fn check_points(p: &[f64], dim: usize, which: &'static str) -> Result<usize, OtError> {
    if p.is_empty() {
        return Err(OtError::Empty { which });
    }
    if !p.len().is_multiple_of(dim) {
        return Err(OtError::PointShape {
            which,
            len: p.len(),
            dim,
        });
    }
    if let Some(index) = p.iter().position(|v| !v.is_finite()) {
        return Err(OtError::InvalidPoint {
            which,
            index,
            value: p[index],
        });
    }
    Ok(p.len() / dim)
}

fn solve_point_clouds(
    x: &[f64],
    y: &[f64],
    dim: usize,
    ground: Ground,
    ws: &mut EmdWorkspace,
    plan: Option<&mut Vec<PlanEntry>>,
) -> Result<f64, OtError> {
    if dim == 0 {
        return Err(OtError::ZeroDimension);
    }
    let n = check_points(x, dim, "x")?;
    let m = check_points(y, dim, "y")?;
    // Weights m per row and n per column (total n·m) instead of 1/n and 1/m: the same
    // optimal plan scaled by n·m, with flows that are integers, exact in f64.
    ws.supply.clear();
    ws.supply.resize(n, m as f64);
    ws.demand.clear();
    ws.demand.resize(m, n as f64);
    ws.rows.clear();
    ws.rows.extend(0..n);
    ws.cols.clear();
    ws.cols.extend(0..m);
    ws.cost.clear();
    for p in x.chunks_exact(dim) {
        ws.cost.extend(y.chunks_exact(dim).map(|q| {
            let d2: f64 = p.iter().zip(q).map(|(s, t)| (s - t) * (s - t)).sum();
            match ground {
                Ground::Euclidean => d2.sqrt(),
                Ground::SquaredEuclidean => d2,
            }
        }));
    }
    let scale = 1.0 / (n as f64 * m as f64);
    let value = solve(ws)? * scale;
    if let Some(plan) = plan {
        write_plan(ws, scale, plan);
    }
    Ok(value)
}

/// The non-zero tree flows, times `scale`, with original indices.
fn write_plan(ws: &EmdWorkspace, scale: f64, plan: &mut Vec<PlanEntry>) {
    plan.clear();
    let n = ws.supply.len();
    let t = &ws.tree;
    for u in 1..t.parent.len() {
        let f = t.flow[u];
        if f > 0.0 {
            let (i, j) = arc_of(u, t.parent[u], n);
            plan.push(PlanEntry {
                i: ws.rows[i],
                j: ws.cols[j],
                mass: f * scale,
            });
        }
    }
}

/// (row, column) of the tree arc between node `u` and its parent `p`.
#[inline]
fn arc_of(u: usize, p: usize, n: usize) -> (usize, usize) {
    if u < n { (u, p - n) } else { (p, u - n) }
}

/// Runs the network simplex on `ws.supply`, `ws.demand`, `ws.cost` (all weights
/// positive, equal totals up to rounding) and returns the optimal cost.
fn solve(ws: &mut EmdWorkspace) -> Result<f64, OtError> {
    let n = ws.supply.len();
    let m = ws.demand.len();
    let arcs = n * m;
    let max_iterations = ws
        .max_iterations
        .unwrap_or_else(|| DEFAULT_MIN_ITERATIONS.max(arcs.saturating_mul(10)));
    let cost = &ws.cost[..];
    let t = &mut ws.tree;
    north_west_corner(&ws.supply, &ws.demand, cost, t);
    #[cfg(test)]
    t.validate(n, m, cost);

    let block = ((arcs as f64).sqrt() as usize).max(10).min(arcs);
    let mut next_arc = 0;
    let mut iterations = 0;
    while let Some(e) = find_entering(cost, n, m, block, &mut next_arc, t) {
        if iterations == max_iterations {
            return Err(OtError::IterationLimit { iterations });
        }
        iterations += 1;
        pivot(cost, n, m, e, t);
        #[cfg(test)]
        t.validate(n, m, cost);
    }
    ws.iterations = iterations;

    let mut value = 0.0;
    for u in 1..n + m {
        let f = t.flow[u];
        if f != 0.0 {
            let (i, j) = arc_of(u, t.parent[u], n);
            value += f * cost[i * m + j];
        }
    }
    Ok(value)
}

/// Initial basis by the north-west corner rule, rooted at row 0. Its tree is the
/// staircase of the allocated cells; when a row and a column run out together the rule
/// steps right first, so every zero-flow tree arc points away from the root (row →
/// column with the row as parent): the basis is strongly feasible. A node left behind
/// by the staircase gets no more children, so the order of allocation is a preorder.
fn north_west_corner(supply: &[f64], demand: &[f64], cost: &[f64], t: &mut Tree) {
    let (n, m) = (supply.len(), demand.len());
    t.reset(n + m);
    let (mut i, mut j) = (0, 0);
    let (mut ra, mut rb) = (supply[0], demand[0]);
    let (mut node, mut par) = (n, 0);
    let mut prev = 0;
    loop {
        let x = ra.min(rb);
        ra -= x;
        rb -= x;
        t.parent[node] = par;
        t.thread[prev] = node;
        t.rev_thread[node] = prev;
        prev = node;
        t.flow[node] = x;
        t.depth[node] = t.depth[par] + 1;
        let c = cost[i * m + j];
        t.pi[node] = if node >= n {
            t.pi[par] + c
        } else {
            t.pi[par] - c
        };
        let right = if i + 1 == n {
            if j + 1 == m {
                break;
            }
            true
        } else {
            j + 1 < m && rb == 0.0
        };
        if right {
            j += 1;
            rb = demand[j];
            node = n + j;
            par = i;
        } else {
            i += 1;
            ra = supply[i];
            node = i;
            par = n + j;
        }
    }
    t.thread[prev] = 0;
    t.rev_thread[0] = prev;
    // Subtrees end where the last node of the thread below them does: walking the
    // thread backwards, every node extends its parent's run.
    let mut u = prev;
    loop {
        if t.last[u] == NONE {
            t.last[u] = u;
        }
        if u == 0 {
            break;
        }
        let p = t.parent[u];
        if t.last[p] == NONE {
            t.last[p] = t.last[u];
        }
        u = t.rev_thread[u];
    }
}

/// Block-search pricing: scans the arcs cyclically from `next_arc` in blocks of `block`
/// and returns the most negative reduced cost of the first block that has one below
/// the tolerance, or `None` at optimality.
fn find_entering(
    cost: &[f64],
    n: usize,
    m: usize,
    block: usize,
    next_arc: &mut usize,
    t: &Tree,
) -> Option<usize> {
    let arcs = n * m;
    let (pi_s, pi_d) = t.pi.split_at(n);
    let mut e = *next_arc;
    let mut remaining = arcs;
    let mut count = block;
    let mut best = 0.0;
    let mut best_e = NONE;
    while remaining > 0 {
        let i = e / m;
        let j0 = e - i * m;
        let len = (m - j0).min(count).min(remaining);
        let ui = pi_s[i];
        let row = &cost[e..e + len];
        let v = &pi_d[j0..j0 + len];
        for (k, (&c, &vj)) in row.iter().zip(v).enumerate() {
            let rc = c + ui - vj;
            if rc < best {
                let j = j0 + k;
                // Tree arcs have zero reduced cost up to rounding: never enter them.
                if t.parent[i] != n + j && t.parent[n + j] != i {
                    best = rc;
                    best_e = e + k;
                }
            }
        }
        e += len;
        if e == arcs {
            e = 0;
        }
        remaining -= len;
        count -= len;
        if count == 0 || remaining == 0 {
            if best_e != NONE {
                let (bi, bj) = (best_e / m, best_e % m);
                let scale = cost[best_e].abs().max(pi_s[bi].abs()).max(pi_d[bj].abs());
                if best < -PRICING_TOLERANCE * scale {
                    *next_arc = e;
                    return Some(best_e);
                }
            }
            count = block;
        }
    }
    None
}

/// Brings arc `e` (row `i` → column `j`) into the basis: pushes the largest possible
/// flow around its cycle, removes the leaving arc and re-hangs the cut-off subtree.
fn pivot(cost: &[f64], n: usize, m: usize, e: usize, t: &mut Tree) {
    let p = e / m;
    let q = n + e % m;
    // Apex of the cycle.
    let (mut u, mut v) = (p, q);
    while u != v {
        let (du, dv) = (t.depth[u], t.depth[v]);
        if du >= dv {
            u = t.parent[u];
        }
        if dv >= du {
            v = t.parent[v];
        }
    }
    let join = u;

    // The cycle, oriented along the entering arc p → q: down from the apex to p, then
    // p → q, then up from q to the apex. Flow decreases on the row nodes' arcs of the
    // p side (their arc points to the parent, against the orientation) and on the
    // column nodes' arcs of the q side. Leaving arc: the last minimum in orientation
    // order (strict on the p side walked upwards, non-strict on the q side).
    let mut delta = f64::INFINITY;
    let mut u_out = NONE;
    let mut out_on_q_side = false;
    let mut u = p;
    while u != join {
        if u < n && t.flow[u] < delta {
            delta = t.flow[u];
            u_out = u;
        }
        u = t.parent[u];
    }
    let mut u = q;
    while u != join {
        if u >= n && t.flow[u] <= delta {
            delta = t.flow[u];
            u_out = u;
            out_on_q_side = true;
        }
        u = t.parent[u];
    }
    if delta > 0.0 {
        let mut u = p;
        while u != join {
            t.flow[u] += if u < n { -delta } else { delta };
            u = t.parent[u];
        }
        let mut u = q;
        while u != join {
            t.flow[u] += if u >= n { -delta } else { delta };
            u = t.parent[u];
        }
    }

    // The subtree below the leaving arc contains u_in; re-root it there and hang it
    // from v_in by the entering arc. The stem u_in = s0, s1, …, sk = u_out reverses:
    // each stem node's arc to its old parent becomes that parent's arc to it.
    let (u_in, v_in) = if out_on_q_side { (q, p) } else { (p, q) };
    t.stem.clear();
    let mut s = u_in;
    t.stem.push(s);
    while s != u_out {
        s = t.parent[s];
        t.stem.push(s);
    }

    // The new preorder of the moved subtree: the old run of s0, then for each later
    // stem node its old run without the run of the previous stem node (two pieces,
    // the second possibly empty).
    t.runs.clear();
    t.runs.push((u_in, t.last[u_in]));
    for k in 1..t.stem.len() {
        let (s, below) = (t.stem[k], t.stem[k - 1]);
        t.runs.push((s, t.rev_thread[below]));
        if t.last[s] != t.last[below] {
            t.runs.push((t.thread[t.last[below]], t.last[s]));
        }
    }

    // Unthread the old subtree of u_out; runs of its ancestors that ended with it now
    // end just before it.
    let (before, old_last) = (t.rev_thread[u_out], t.last[u_out]);
    let after = t.thread[old_last];
    t.thread[before] = after;
    t.rev_thread[after] = before;
    let mut w = t.parent[u_out];
    while t.last[w] == old_last {
        t.last[w] = before;
        if w == 0 {
            break;
        }
        w = t.parent[w];
    }

    // Chain the runs and thread them right after v_in (the subtree becomes v_in's
    // first child); runs of v_in and its ancestors that ended at v_in now end with it.
    let mut end = u_in;
    for &(first, last) in &t.runs {
        if first != u_in {
            t.thread[end] = first;
            t.rev_thread[first] = end;
        }
        end = last;
    }
    let next = t.thread[v_in];
    t.thread[v_in] = u_in;
    t.rev_thread[u_in] = v_in;
    t.thread[end] = next;
    t.rev_thread[next] = end;
    let mut w = v_in;
    while t.last[w] == v_in {
        t.last[w] = end;
        if w == 0 {
            break;
        }
        w = t.parent[w];
    }

    // Reverse the stem: parents, flows (the arc below each stem node moves with it).
    let mut carried = delta;
    let mut new_parent = v_in;
    for k in 0..t.stem.len() {
        let s = t.stem[k];
        let old_flow = t.flow[s];
        t.parent[s] = new_parent;
        t.flow[s] = carried;
        t.last[s] = end;
        new_parent = s;
        carried = old_flow;
    }

    // Potentials shift by one constant on the moved subtree (zero reduced cost on the
    // entering arc); depths follow the new parents, which the preorder visits first.
    let c = cost[e];
    let target = if u_in < n {
        t.pi[v_in] - c
    } else {
        t.pi[v_in] + c
    };
    let sigma = target - t.pi[u_in];
    t.pi[u_in] = target;
    t.depth[u_in] = t.depth[v_in] + 1;
    let mut x = u_in;
    while x != end {
        x = t.thread[x];
        t.pi[x] += sigma;
        t.depth[x] = t.depth[t.parent[x]] + 1;
    }
}

#[cfg(test)]
mod tests;
