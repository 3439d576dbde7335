//! Behavioural distances between samples of episodes (thesis Section 4.2, Table 4.1):
//! which metric, how the episodes of one sample are aggregated, and the distance of two
//! aggregated samples.
//!
//! An episode is the time series of state-action pairs `(s_t, a_t)`, `t = 0 … T − 1`,
//! and its final state `s_T`, read raw (no squashing), as the thesis's Chapter 4 does;
//! only the occupancy metrics see the `tanh`-squashed pairs, since their histogram bins
//! are the run's occupancy centroids in `[-1, 1]^(ds + da)`.
//!
//! | metric | one episode | aggregation of `a` episodes | distance |
//! | --- | --- | --- | --- |
//! | `snapshots:K` | `K` states (Definition 19) | mean | Euclidean |
//! | `last` | the final state `s_T` | mean | Euclidean |
//! | `signature:k` | signature of the path `(s_t, a_t)` | mean of signatures | Euclidean |
//! | `ot` | the point cloud of pairs | concatenated clouds | exact OT, Euclidean cost, uniform weights (Definition 22) |
//! | `dtw`, `fastdtw:r` | the series of pairs | mean per time step | DTW with the L1 point cost |
//! | `occupancy_l1` | histogram of squashed pairs | pooled histogram | L1 |
//! | `occupancy_sinkhorn` | histogram of squashed pairs | pooled histogram | Sinkhorn |
//!
//! Episodes of different lengths (which the thesis leaves open for DTW) are averaged per
//! time step after each is extended to the longest by repeating its last pair, the
//! absorbing reading of a finished episode.

use super::AnalysisError;
use crate::cvt::{Centroids, Metric};
use crate::descriptor::{snapshot_index, squash_pair};
use crate::distance::dtw::{DtwWorkspace, PointMetric, Series};
use crate::distance::ot::{EmdWorkspace, Ground, emd_point_clouds};
use crate::distance::signature::{SignatureMean, SignatureWorkspace};
use crate::distance::sinkhorn::{CostMatrix, Sinkhorn, SinkhornConfig};
use crate::rollout::Episode;
use std::fmt;
use std::str::FromStr;

/// Default `K` of `snapshots` (the thesis's Chapter 4 *Snap. 100*).
pub const DEFAULT_SNAPSHOTS: usize = 100;

/// Default depth of `signature` (*Sgnt. 3*).
pub const DEFAULT_SIGNATURE_DEPTH: usize = 3;

/// Default radius of `fastdtw`.
pub const DEFAULT_FASTDTW_RADIUS: usize = 1;

/// A behavioural metric between samples of episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BehaviourMetric {
    /// `K` snapshots of the states, Euclidean.
    Snapshots(usize),
    /// The final state, Euclidean.
    Last,
    /// Signature of depth `k` of the state-action path, Euclidean.
    Signature(usize),
    /// Exact optimal transport between the state-action point clouds.
    Ot,
    /// Dynamic time warping of the state-action series (L1 point cost).
    Dtw,
    /// FastDTW of radius `r`.
    FastDtw(usize),
    /// L1 distance of occupancy histograms.
    OccupancyL1,
    /// Sinkhorn distance of occupancy histograms.
    OccupancySinkhorn,
}

impl BehaviourMetric {
    /// Every metric with its default parameter, in the table's order.
    pub const ALL: [BehaviourMetric; 8] = [
        BehaviourMetric::Snapshots(DEFAULT_SNAPSHOTS),
        BehaviourMetric::Last,
        BehaviourMetric::Signature(DEFAULT_SIGNATURE_DEPTH),
        BehaviourMetric::Ot,
        BehaviourMetric::Dtw,
        BehaviourMetric::FastDtw(DEFAULT_FASTDTW_RADIUS),
        BehaviourMetric::OccupancyL1,
        BehaviourMetric::OccupancySinkhorn,
    ];

    /// True for the metrics that need an [`OccupancySpace`].
    pub fn needs_occupancy(self) -> bool {
        matches!(self, Self::OccupancyL1 | Self::OccupancySinkhorn)
    }
}

impl fmt::Display for BehaviourMetric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Snapshots(k) => write!(f, "snapshots:{k}"),
            Self::Last => f.write_str("last"),
            Self::Signature(k) => write!(f, "signature:{k}"),
            Self::Ot => f.write_str("ot"),
            Self::Dtw => f.write_str("dtw"),
            Self::FastDtw(r) => write!(f, "fastdtw:{r}"),
            Self::OccupancyL1 => f.write_str("occupancy_l1"),
            Self::OccupancySinkhorn => f.write_str("occupancy_sinkhorn"),
        }
    }
}

impl FromStr for BehaviourMetric {
    type Err = AnalysisError;

    /// `snapshots[:K]`, `last`, `signature[:k]`, `ot`, `dtw`, `fastdtw[:r]`,
    /// `occupancy_l1`, `occupancy_sinkhorn`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (name, parameter) = match s.split_once(':') {
            Some((name, p)) => (name, Some(p)),
            None => (s, None),
        };
        let bad = |problem: String| AnalysisError::Parameter {
            name: "metric",
            problem,
        };
        let number = |default: usize, least: usize| -> Result<usize, AnalysisError> {
            let Some(p) = parameter else {
                return Ok(default);
            };
            match p.parse::<usize>() {
                Ok(v) if v >= least => Ok(v),
                _ => Err(bad(format!(
                    "`{s}`: the parameter of `{name}` must be an integer of at least {least}"
                ))),
            }
        };
        let plain = |m: BehaviourMetric| match parameter {
            None => Ok(m),
            Some(_) => Err(bad(format!("`{s}`: `{name}` takes no parameter"))),
        };
        match name {
            "snapshots" => Ok(Self::Snapshots(number(DEFAULT_SNAPSHOTS, 2)?)),
            "last" => plain(Self::Last),
            "signature" => Ok(Self::Signature(number(DEFAULT_SIGNATURE_DEPTH, 1)?)),
            "ot" => plain(Self::Ot),
            "dtw" => plain(Self::Dtw),
            "fastdtw" => Ok(Self::FastDtw(number(DEFAULT_FASTDTW_RADIUS, 0)?)),
            "occupancy_l1" => plain(Self::OccupancyL1),
            "occupancy_sinkhorn" => plain(Self::OccupancySinkhorn),
            _ => Err(bad(format!(
                "unknown metric `{s}`; expected snapshots[:K], last, signature[:k], ot, dtw, \
                 fastdtw[:r], occupancy_l1 or occupancy_sinkhorn"
            ))),
        }
    }
}

/// The histogram bins of the occupancy metrics: centroids in the squashed state-action
/// space, their Euclidean ground cost and the Sinkhorn settings.
#[derive(Debug, Clone)]
pub struct OccupancySpace {
    centroids: Centroids,
    cost: CostMatrix,
    sinkhorn: SinkhornConfig,
}

impl OccupancySpace {
    /// The space of `centroids` (dimension `ds + da`), with `sinkhorn` for
    /// `occupancy_sinkhorn`.
    pub fn new(centroids: Centroids, sinkhorn: SinkhornConfig) -> Result<Self, AnalysisError> {
        sinkhorn
            .validate()
            .map_err(|e| AnalysisError::Distance(e.to_string()))?;
        let points: Vec<f64> = centroids.as_slice().iter().map(|&v| f64::from(v)).collect();
        let cost = CostMatrix::euclidean(&points, &points, centroids.dim())
            .map_err(|e| AnalysisError::Distance(e.to_string()))?;
        Ok(Self {
            centroids,
            cost,
            sinkhorn,
        })
    }

    /// The centroids.
    pub fn centroids(&self) -> &Centroids {
        &self.centroids
    }
}

/// One sample of a policy's behaviour: its episodes aggregated for one metric.
#[derive(Debug, Clone, PartialEq)]
pub enum Sample {
    /// A descriptor vector (snapshots, last state, signature).
    Vector(Vec<f64>),
    /// A multivariate time series, row-major with `dim` values per step (DTW).
    Series {
        /// The steps.
        data: Vec<f64>,
        /// Values per step.
        dim: usize,
    },
    /// A point cloud, row-major with `dim` coordinates per point (OT).
    Cloud {
        /// The points.
        data: Vec<f64>,
        /// Coordinates per point.
        dim: usize,
    },
    /// A histogram over the occupancy centroids, summing to one.
    Histogram(Vec<f64>),
}

/// Aggregates `episodes` (at least one, all of one shape) into the sample `metric`
/// compares; `occupancy` is required by the occupancy metrics.
pub fn sample(
    metric: BehaviourMetric,
    episodes: &[&Episode],
    occupancy: Option<&OccupancySpace>,
) -> Result<Sample, AnalysisError> {
    let Some(first) = episodes.first() else {
        return Err(AnalysisError::Empty {
            what: "sample (no episodes)",
        });
    };
    let (ds, da) = (first.obs_dim, first.action_dim);
    for (i, e) in episodes.iter().enumerate() {
        if e.obs_dim != ds || e.action_dim != da {
            return Err(AnalysisError::Episode(format!(
                "episode {i} of a sample has {} state and {} action values per step, episode 0 \
                 {ds} and {da}",
                e.obs_dim, e.action_dim
            )));
        }
        if e.is_empty() || e.final_observation.len() != ds {
            return Err(AnalysisError::Episode(format!(
                "episode {i} of a sample has no steps or no final state"
            )));
        }
    }
    let n = episodes.len() as f64;
    let mean_of = |len: usize, each: &dyn Fn(&Episode, &mut [f64])| {
        let mut sum = vec![0.0; len];
        let mut one = vec![0.0; len];
        for e in episodes {
            each(e, &mut one);
            for (s, &v) in sum.iter_mut().zip(&one) {
                *s += v;
            }
        }
        sum.iter_mut().for_each(|s| *s /= n);
        sum
    };
    Ok(match metric {
        BehaviourMetric::Snapshots(k) => {
            if k < 2 {
                return Err(AnalysisError::Parameter {
                    name: "metric",
                    problem: format!("snapshots:{k} needs at least 2 snapshots"),
                });
            }
            Sample::Vector(mean_of(k * ds, &|e, out| {
                for (j, part) in out.chunks_exact_mut(ds).enumerate() {
                    let state = state(e, snapshot_index(j, k, e.len()));
                    for (o, &v) in part.iter_mut().zip(state) {
                        *o = f64::from(v);
                    }
                }
            }))
        }
        BehaviourMetric::Last => Sample::Vector(mean_of(ds, &|e, out| {
            for (o, &v) in out.iter_mut().zip(&e.final_observation) {
                *o = f64::from(v);
            }
        })),
        BehaviourMetric::Signature(depth) => {
            let mut workspace = SignatureWorkspace::new(ds + da, depth)
                .map_err(|e| AnalysisError::Distance(e.to_string()))?;
            let mut mean = SignatureMean::new(workspace.len());
            let mut path = Vec::new();
            for e in episodes {
                pairs_into(e, &mut path);
                mean.add_path(&mut workspace, &path)
                    .map_err(|e| AnalysisError::Distance(e.to_string()))?;
            }
            Sample::Vector(
                mean.mean()
                    .map_err(|e| AnalysisError::Distance(e.to_string()))?,
            )
        }
        BehaviourMetric::Ot => {
            let mut data = Vec::new();
            for e in episodes {
                let mut cloud = Vec::new();
                pairs_into(e, &mut cloud);
                data.extend(cloud);
            }
            Sample::Cloud { data, dim: ds + da }
        }
        BehaviourMetric::Dtw | BehaviourMetric::FastDtw(_) => {
            let dim = ds + da;
            let longest = episodes.iter().map(|e| e.len()).max().unwrap_or(0);
            let mut data = vec![0.0; longest * dim];
            let mut pairs = Vec::new();
            for e in episodes {
                pairs_into(e, &mut pairs);
                let last = &pairs[(e.len() - 1) * dim..];
                for (t, row) in data.chunks_exact_mut(dim).enumerate() {
                    let point = if t < e.len() {
                        &pairs[t * dim..(t + 1) * dim]
                    } else {
                        last
                    };
                    for (o, &v) in row.iter_mut().zip(point) {
                        *o += v;
                    }
                }
            }
            data.iter_mut().for_each(|v| *v /= n);
            Sample::Series { data, dim }
        }
        BehaviourMetric::OccupancyL1 | BehaviourMetric::OccupancySinkhorn => {
            let space = occupancy.ok_or(AnalysisError::Parameter {
                name: "metric",
                problem: format!("{metric} needs occupancy centroids"),
            })?;
            if space.centroids.dim() != ds + da {
                return Err(AnalysisError::Episode(format!(
                    "the occupancy centroids have {} coordinates; the episodes' state-action \
                     pairs {}",
                    space.centroids.dim(),
                    ds + da
                )));
            }
            let mut counts = vec![0u64; space.centroids.len()];
            let mut point = vec![0.0f32; ds + da];
            let mut pairs = 0u64;
            for e in episodes {
                for t in 0..e.len() {
                    squash_pair(e.observation(t), e.action(t), &mut point);
                    counts[space.centroids.nearest(&point, Metric::L2)] += 1;
                }
                pairs += e.len() as u64;
            }
            let total = pairs as f64;
            Sample::Histogram(counts.iter().map(|&c| c as f64 / total).collect())
        }
    })
}

/// State `s_t` of `e`, `t` in `0..=len` (`s_len` is the final observation).
fn state(e: &Episode, t: usize) -> &[f32] {
    if t == e.len() {
        &e.final_observation
    } else {
        e.observation(t)
    }
}

/// The pairs `(s_t, a_t)` of `e`, row-major, into `out` (cleared first).
fn pairs_into(e: &Episode, out: &mut Vec<f64>) {
    out.clear();
    for t in 0..e.len() {
        out.extend(e.observation(t).iter().map(|&v| f64::from(v)));
        out.extend(e.action(t).iter().map(|&v| f64::from(v)));
    }
}

/// Scratch of [`distance`], reused across calls (one per thread).
#[derive(Debug, Default)]
pub struct DistanceWorkspace {
    emd: EmdWorkspace,
    dtw: DtwWorkspace,
    sinkhorn: Option<Sinkhorn>,
}

/// The distance under `metric` of two samples aggregated for it by [`sample`].
pub fn distance(
    metric: BehaviourMetric,
    a: &Sample,
    b: &Sample,
    occupancy: Option<&OccupancySpace>,
    workspace: &mut DistanceWorkspace,
) -> Result<f64, AnalysisError> {
    let kernel = |e: &dyn fmt::Display| AnalysisError::Distance(format!("{metric}: {e}"));
    match (metric, a, b) {
        (
            BehaviourMetric::Snapshots(_) | BehaviourMetric::Last | BehaviourMetric::Signature(_),
            Sample::Vector(x),
            Sample::Vector(y),
        ) if x.len() == y.len() => Ok(super::fps::euclidean(x, y)),
        (
            BehaviourMetric::Ot,
            Sample::Cloud { data: x, dim },
            Sample::Cloud { data: y, dim: e },
        ) if dim == e => emd_point_clouds(x, y, *dim, Ground::Euclidean, &mut workspace.emd)
            .map_err(|e| kernel(&e)),
        (
            BehaviourMetric::Dtw | BehaviourMetric::FastDtw(_),
            Sample::Series { data: x, dim },
            Sample::Series { data: y, dim: e },
        ) if dim == e => {
            let x = Series::new(x, *dim).map_err(|e| kernel(&e))?;
            let y = Series::new(y, *dim).map_err(|e| kernel(&e))?;
            match metric {
                BehaviourMetric::FastDtw(r) => workspace.dtw.fastdtw(x, y, PointMetric::L1, r),
                _ => workspace.dtw.dtw(x, y, PointMetric::L1),
            }
            .map_err(|e| kernel(&e))
        }
        (BehaviourMetric::OccupancyL1, Sample::Histogram(x), Sample::Histogram(y))
            if x.len() == y.len() =>
        {
            Ok(x.iter().zip(y).map(|(p, q)| (p - q).abs()).sum())
        }
        (BehaviourMetric::OccupancySinkhorn, Sample::Histogram(x), Sample::Histogram(y))
            if x.len() == y.len() =>
        {
            let space = occupancy.ok_or(AnalysisError::Parameter {
                name: "metric",
                problem: format!("{metric} needs occupancy centroids"),
            })?;
            if workspace.sinkhorn.is_none() {
                workspace.sinkhorn = Some(Sinkhorn::new(space.sinkhorn).map_err(|e| kernel(&e))?);
            }
            let solver = workspace
                .sinkhorn
                .as_mut()
                .ok_or_else(|| kernel(&"no solver"))?;
            solver
                .transport_cost(x, y, &space.cost)
                .map(|outcome| outcome.cost)
                .map_err(|e| kernel(&e))
        }
        _ => Err(AnalysisError::Distance(format!(
            "{metric}: the two samples are not of the shape this metric compares"
        ))),
    }
}

#[cfg(test)]
mod tests;
