//! Behavioural descriptors computed from recorded episodes.
//!
//! * [`DescriptorKind::OccupancyL1`]: the occupancy measure of the thesis (Definition 29).
//!   Every recorded state-action pair `(s_t, a_t)` is squashed coordinate-wise with `tanh`
//!   into `[-1, 1]^(ds + da)` and assigned to the nearest of `M_occ` occupancy centroids
//!   under the Euclidean distance, ties to the lowest index; the descriptor is the vector of
//!   counts divided by the number of pairs. With several episodes the pairs of all episodes
//!   are pooled. The archive compares these histograms with the L1 distance.
//! * [`DescriptorKind::OccupancySinkhorn`]: the same histogram, compared in the archive
//!   with the Sinkhorn distance (thesis Section 6.1.4): the transport cost of the
//!   entropic plan whose ground cost is the Euclidean distance between occupancy
//!   centroids ([`crate::distance::sinkhorn`]; `descriptor.sinkhorn_reg`, `sinkhorn_tol`,
//!   `sinkhorn_max_iter`: 0.05 (our choice; POT has no default `reg`), and POT's
//!   defaults 1e-9 and 1000).
//! * [`DescriptorKind::FinalXy`]: QDax's final-xy descriptor: the environment's position
//!   in the state the last action was taken in, `s_{|tau|-1}`
//!   ([`Episode::last_step_position`], the reset position for a one-step episode; not the
//!   position after the last step), clipped coordinate-wise to the nominal box
//!   [`Environment::position_bounds`]; averaged over episodes. This is QDax v0.1.0's
//!   timing and clipping: its transitions store the state descriptor of the state each
//!   action was taken from, `get_final_xy_position` picks the one of the last valid
//!   transition (the step that set `done`, at termination or at the length limit,
//!   included), and `XYPositionWrapper` clips the position to the task's descriptor
//!   bounds (QDax's PointMaze does not clip its descriptor, but its dynamics keep the
//!   point inside them, so clipping changes nothing there).
//! * [`DescriptorKind::LastStateAction`]: `(tanh(s_m), tanh(a_m))` of the last recorded step
//!   `m`. Following the last-state descriptor `phi_ls(tau) = s_|tau|` of the thesis
//!   (Definition 19, `tau = (s_i, a_i)`), `s_m` is the state in which the last action was
//!   taken, not the observation that followed it. Averaged over episodes.
//! * [`DescriptorKind::FeetContact`]: QDax's feet-contact descriptor: for each foot of the
//!   environment ([`Environment::feet`]), the fraction of the states `s_0, …, s_{|tau|-1}`
//!   an action was taken in where it touched the ground ([`Episode::feet_contact()`]), in
//!   `[0, 1]^feet`. As in QDax v0.1.0 (`get_feet_contact_proportion`, the mean of the
//!   state descriptors of the valid transitions, each the contacts of the state its
//!   action was taken from), the reset state `s_0` counts and the state after the last
//!   step does not. The reset state's contacts are what the environment reports after a
//!   reset: 0.0 for every foot of the Rapier robots (no solver step has run), as in
//!   QDax, whose reset reads brax's contact impulses at the reset pose, which its
//!   `default_qp` places with the lowest point at height 0 (no penetration, so no
//!   impulse, up to rounding). The fraction of an episode is its contact sum over those
//!   `|tau|` states divided by `|tau|`, in `f64`; averaged over episodes. Environments
//!   without feet cannot have it.
//! * [`DescriptorKind::Snapshots`]: `K` snapshots of the states (thesis Definition 19,
//!   `phi_snapK(tau) = (s_floor((j |tau| + 1) / (K - 1)))_{j = 0..K-1}`), each squashed
//!   with `tanh`, concatenated: `K · ds` values in `[-1, 1]`. The states are indexed
//!   `s_0, …, s_|tau|`: `s_t` for `t < |tau|` is the observation in which action `t` was
//!   taken and `s_|tau|` the observation after the last step, so for `K ≥ 3` the
//!   formula picks `s_0` first and `s_|tau|` last; only for `K = 2` would the last index be
//!   `|tau| + 1`, which is taken as `|tau|` ([`snapshot_index`]). Averaged over episodes.
//! * [`DescriptorKind::Signature`]: the signature of depth `k` (`descriptor.signature_depth`,
//!   thesis Section 4.1.4) of the piecewise-linear path through the `tanh`-squashed
//!   state-action pairs `(tanh(s_t), tanh(a_t))`, `t = 0..|tau|`, in iisignature's layout
//!   without the level-0 term ([`crate::distance::signature`]); the mean over episodes (thesis Table
//!   4.1, "Mean of Signatures"). Its nominal box, where the archive's CVT samples, is
//!   `[-2^j/j!, 2^j/j!]` for the entries of level `j`: the range of a path in `[-1, 1]^d`
//!   monotone in every coordinate. Other paths can leave it, which only puts them in the
//!   nearest cell.
//! * [`DescriptorKind::Random`]: `random_dim` values uniform in `[0, 1)`, drawn from
//!   `seed::rng(seed::derive(task_seed, Stream::Task, &[u64::MAX]))`; a baseline that
//!   ignores behaviour.
//!
//! Means over episodes are accumulated in `f64` in episode order and then rounded to `f32`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use std::sync::Arc;

use crate::distance::signature::{SignatureError, SignatureWorkspace, signature_len};
use crate::distance::sinkhorn::{CostMatrix, SinkhornConfig};
use crate::env::Environment;
use crate::qd::cell_rule::CellRule;
use crate::qd::cvt::{Centroids, Metric};
use crate::rollout::Episode;
use crate::seed::{self, Stream};

mod occupancy;
pub use occupancy::Occupancy;

/// Which behavioural descriptor to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DescriptorKind {
    /// Occupancy histogram over state-action centroids, compared with L1.
    #[default]
    OccupancyL1,
    /// Occupancy histogram, compared with the Sinkhorn distance.
    OccupancySinkhorn,
    /// Final planar position.
    FinalXy,
    /// `tanh`-squashed state and action of the last step.
    LastStateAction,
    /// Fraction of the steps each foot touched the ground.
    FeetContact,
    /// `tanh`-squashed states at `K` instants of the episode (thesis Definition 19).
    Snapshots,
    /// Truncated signature of the `tanh`-squashed state-action path.
    Signature,
    /// Uniform noise derived from the task seed.
    Random,
}

impl DescriptorKind {
    /// The kind's name in a configuration (`descriptor.kind`), such as `occupancy_l1`.
    pub fn name(self) -> &'static str {
        match self {
            Self::OccupancyL1 => "occupancy_l1",
            Self::OccupancySinkhorn => "occupancy_sinkhorn",
            Self::FinalXy => "final_xy",
            Self::LastStateAction => "last_state_action",
            Self::FeetContact => "feet_contact",
            Self::Snapshots => "snapshots",
            Self::Signature => "signature",
            Self::Random => "random",
        }
    }
}

/// Descriptor choice and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DescriptorConfig {
    /// The descriptor.
    pub kind: DescriptorKind,
    /// Number of occupancy centroids `M_occ` (the occupancy descriptor's dimension).
    pub occupancy_centroids: usize,
    /// Samples drawn uniformly in `[-1, 1]^(ds + da)` for the k-means of the occupancy
    /// centroids.
    pub occupancy_cvt_samples: usize,
    /// Dimension of the random descriptor.
    pub random_dim: usize,
    /// Number of snapshots `K` of the `snapshots` descriptor; `None` is
    /// [`DEFAULT_SNAPSHOTS`] (left out of the JSON, so configs that do not set it
    /// serialise as before it existed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshots: Option<usize>,
    /// Depth `k` of the `signature` descriptor; `None` is [`DEFAULT_SIGNATURE_DEPTH`] (left
    /// out of the JSON).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signature_depth: Option<usize>,
    /// Entropic regularisation of `occupancy_sinkhorn`; `None` is
    /// [`crate::distance::sinkhorn::DEFAULT_REG`] (left out of the JSON).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sinkhorn_reg: Option<f64>,
    /// Stopping threshold of `occupancy_sinkhorn` on the marginal violation; `None` is
    /// [`crate::distance::sinkhorn::DEFAULT_TOL`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sinkhorn_tol: Option<f64>,
    /// Iteration cap of `occupancy_sinkhorn`; `None` is
    /// [`crate::distance::sinkhorn::DEFAULT_MAX_ITER`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sinkhorn_max_iter: Option<usize>,
    /// Whether `occupancy_sinkhorn` over-relaxes its scaling updates; `None` is `true`
    /// (see [`crate::distance::sinkhorn`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sinkhorn_overrelaxation: Option<bool>,
}

/// Default depth of the signature descriptor (the thesis's *Signature Depth 3*).
pub const DEFAULT_SIGNATURE_DEPTH: usize = 3;

/// Default `K` of the snapshots descriptor (the thesis's *20 Snapshots*).
pub const DEFAULT_SNAPSHOTS: usize = 20;

/// Index into `s_0, …, s_len` of snapshot `j` of `k` (thesis Definition 19):
/// `floor((j · len + 1) / (k − 1))`, at most `len`. `k` must be at least 2.
pub fn snapshot_index(j: usize, k: usize, len: usize) -> usize {
    ((j * len + 1) / (k - 1)).min(len)
}

impl Default for DescriptorConfig {
    fn default() -> Self {
        Self {
            kind: DescriptorKind::OccupancyL1,
            occupancy_centroids: 500,
            occupancy_cvt_samples: 50_000,
            random_dim: 1,
            snapshots: None,
            signature_depth: None,
            sinkhorn_reg: None,
            sinkhorn_tol: None,
            sinkhorn_max_iter: None,
            sinkhorn_overrelaxation: None,
        }
    }
}

/// The set descriptors live in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DescriptorSpace {
    /// The box `[low, high]`.
    Box {
        /// Lower corner.
        low: Vec<f32>,
        /// Upper corner.
        high: Vec<f32>,
    },
    /// The probability simplex of `dim` non-negative entries summing to one.
    Simplex {
        /// Number of entries.
        dim: usize,
    },
}

impl DescriptorSpace {
    /// Dimension of the space.
    pub fn dim(&self) -> usize {
        match self {
            DescriptorSpace::Box { low, .. } => low.len(),
            DescriptorSpace::Simplex { dim } => *dim,
        }
    }
}

/// Errors of descriptor configuration and computation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DescriptorError {
    /// The occupancy descriptor needs at least one centroid.
    #[error("occupancy_centroids must be at least 1")]
    ZeroCentroids,
    /// k-means cannot place more centroids than it has samples.
    #[error("occupancy_cvt_samples ({samples}) must be at least occupancy_centroids ({centroids})")]
    TooFewCvtSamples {
        /// Configured samples.
        samples: usize,
        /// Configured centroids.
        centroids: usize,
    },
    /// A Sinkhorn parameter or the ground cost is invalid.
    #[error("occupancy_sinkhorn: {0}")]
    Sinkhorn(#[from] crate::distance::sinkhorn::SinkhornError),
    /// The signature descriptor's shape is invalid.
    #[error("signature descriptor: {0}")]
    Signature(#[from] SignatureError),
    /// The snapshots descriptor needs at least two snapshots.
    #[error("snapshots must be at least 2, got {got}")]
    TooFewSnapshots {
        /// The configured `K`.
        got: usize,
    },
    /// The random descriptor needs at least one dimension.
    #[error("random_dim must be at least 1")]
    ZeroRandomDim,
    /// `final_xy` on an environment without a position.
    #[error("descriptor final_xy needs a planar position, which environment {env:?} does not have")]
    NoPosition {
        /// The environment name.
        env: &'static str,
    },
    /// `feet_contact` on an environment without feet.
    #[error(
        "descriptor feet_contact needs an environment that reports foot contacts, which environment {env:?} does not"
    )]
    NoFeet {
        /// The environment name.
        env: &'static str,
    },
    /// The occupancy descriptor was requested without its centroids.
    #[error("the occupancy descriptor needs occupancy centroids, none were given")]
    MissingOccupancy,
    /// The occupancy centroids do not match the configuration or the environment.
    #[error(
        "occupancy centroids must be {expected_len} points of dimension {expected_dim}, got {got_len} of dimension {got_dim}"
    )]
    OccupancyShape {
        /// `occupancy_centroids`.
        expected_len: usize,
        /// `obs_dim + action_dim`.
        expected_dim: usize,
        /// Given number of centroids.
        got_len: usize,
        /// Given dimension.
        got_dim: usize,
    },
    /// An episode with no step has no descriptor.
    #[error("cannot describe an episode with no steps")]
    EmptyEpisode,
    /// An episode's shapes differ from the environment the descriptor was built for.
    #[error(
        "episode has obs_dim {got_obs} and action_dim {got_action}, expected {obs} and {action}"
    )]
    EpisodeShape {
        /// Expected observation length.
        obs: usize,
        /// Expected action length.
        action: usize,
        /// Episode observation length.
        got_obs: usize,
        /// Episode action length.
        got_action: usize,
    },
    /// An episode's foot contacts differ from the environment the descriptor was built for.
    #[error("episode records the contacts of {got} feet, expected {feet}")]
    EpisodeFeet {
        /// Expected number of feet.
        feet: usize,
        /// Feet of the episode.
        got: usize,
    },
    /// An episode does not record one row of foot contacts per state, `len() + 1`.
    #[error("episode records {got} foot-contact values, expected {expected} rows of {feet} feet")]
    FeetContactRows {
        /// Expected rows, the episode's length plus one.
        expected: usize,
        /// Feet per row.
        feet: usize,
        /// Values recorded.
        got: usize,
    },
    /// No episode was added before finishing.
    #[error("no episode was added")]
    NoEpisodes,
}

impl DescriptorConfig {
    /// Dimension of the descriptor in `env`.
    pub fn dim(&self, env: &dyn Environment) -> usize {
        match self.kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => {
                self.occupancy_centroids
            }
            DescriptorKind::FinalXy => 2,
            DescriptorKind::LastStateAction => env.obs_dim() + env.action_dim(),
            DescriptorKind::FeetContact => env.feet(),
            DescriptorKind::Snapshots => self.snapshot_count() * env.obs_dim(),
            DescriptorKind::Signature => {
                signature_len(Self::occupancy_dim(env), self.signature_depth()).unwrap_or(0)
            }
            DescriptorKind::Random => self.random_dim,
        }
    }

    /// Depth of the signature descriptor.
    pub fn signature_depth(&self) -> usize {
        self.signature_depth.unwrap_or(DEFAULT_SIGNATURE_DEPTH)
    }

    /// `K` of the snapshots descriptor.
    pub fn snapshot_count(&self) -> usize {
        self.snapshots.unwrap_or(DEFAULT_SNAPSHOTS)
    }

    /// The set the descriptor takes values in.
    pub fn space(&self, env: &dyn Environment) -> Result<DescriptorSpace, DescriptorError> {
        self.validate()?;
        Ok(match self.kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => {
                DescriptorSpace::Simplex {
                    dim: self.occupancy_centroids,
                }
            }
            DescriptorKind::FinalXy => {
                let (low, high) = env
                    .position_bounds()
                    .ok_or(DescriptorError::NoPosition { env: env.name() })?;
                DescriptorSpace::Box {
                    low: low.to_vec(),
                    high: high.to_vec(),
                }
            }
            DescriptorKind::LastStateAction | DescriptorKind::Snapshots => {
                let d = self.dim(env);
                DescriptorSpace::Box {
                    low: vec![-1.0; d],
                    high: vec![1.0; d],
                }
            }
            DescriptorKind::Signature => {
                let d = Self::occupancy_dim(env);
                let depth = self.signature_depth();
                signature_len(d, depth)?;
                let mut low = Vec::new();
                let mut high = Vec::new();
                let mut bound = 1.0f64;
                for level in 1..=depth {
                    bound *= 2.0 / level as f64;
                    let entries = d.pow(u32::try_from(level).unwrap_or(u32::MAX));
                    low.extend(std::iter::repeat_n(-bound as f32, entries));
                    high.extend(std::iter::repeat_n(bound as f32, entries));
                }
                DescriptorSpace::Box { low, high }
            }
            DescriptorKind::FeetContact => {
                let feet = env.feet();
                if feet == 0 {
                    return Err(DescriptorError::NoFeet { env: env.name() });
                }
                DescriptorSpace::Box {
                    low: vec![0.0; feet],
                    high: vec![1.0; feet],
                }
            }
            DescriptorKind::Random => DescriptorSpace::Box {
                low: vec![0.0; self.random_dim],
                high: vec![1.0; self.random_dim],
            },
        })
    }

    /// Metric the archive uses between descriptors: L1 for occupancy, L2 otherwise
    /// (`occupancy_sinkhorn` finds cells with [`DescriptorConfig::cell_rule`] instead).
    pub fn archive_metric(&self) -> Metric {
        match self.kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => Metric::L1,
            _ => Metric::L2,
        }
    }

    /// The Sinkhorn iteration parameters of `occupancy_sinkhorn`.
    pub fn sinkhorn_config(&self) -> SinkhornConfig {
        let defaults = SinkhornConfig::default();
        SinkhornConfig {
            reg: self.sinkhorn_reg.unwrap_or(defaults.reg),
            tol: self.sinkhorn_tol.unwrap_or(defaults.tol),
            max_iter: self.sinkhorn_max_iter.unwrap_or(defaults.max_iter),
            overrelaxation: self
                .sinkhorn_overrelaxation
                .unwrap_or(defaults.overrelaxation),
        }
    }

    /// [`DescriptorConfig::sinkhorn_config`], checked.
    fn validated_sinkhorn_config(&self) -> Result<SinkhornConfig, DescriptorError> {
        let config = self.sinkhorn_config();
        config.validate()?;
        Ok(config)
    }

    /// How the archive finds cells: [`DescriptorConfig::archive_metric`], or for
    /// `occupancy_sinkhorn` the Sinkhorn distance with the Euclidean distances between
    /// the `occupancy` centroids as ground cost.
    pub fn cell_rule(&self, occupancy: Option<&Centroids>) -> Result<CellRule, DescriptorError> {
        if self.kind != DescriptorKind::OccupancySinkhorn {
            return Ok(CellRule::Metric(self.archive_metric()));
        }
        let centroids = occupancy.ok_or(DescriptorError::MissingOccupancy)?;
        let points: Vec<f64> = centroids.as_slice().iter().map(|&v| f64::from(v)).collect();
        let cost = CostMatrix::euclidean(&points, &points, centroids.dim())?;
        let config = self.validated_sinkhorn_config()?;
        Ok(CellRule::Sinkhorn {
            cost: Arc::new(cost),
            config,
        })
    }

    /// Dimension `ds + da` of the state-action space `[-1, 1]^(ds + da)` of the occupancy
    /// centroids.
    pub fn occupancy_dim(env: &dyn Environment) -> usize {
        env.obs_dim() + env.action_dim()
    }

    /// True when the descriptor needs occupancy centroids.
    pub fn needs_occupancy_centroids(&self) -> bool {
        matches!(
            self.kind,
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn
        )
    }

    /// Checks the parameters of the configured kind.
    pub fn validate(&self) -> Result<(), DescriptorError> {
        match self.kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => {
                if self.kind == DescriptorKind::OccupancySinkhorn {
                    self.validated_sinkhorn_config()?;
                }
                if self.occupancy_centroids == 0 {
                    return Err(DescriptorError::ZeroCentroids);
                }
                if self.occupancy_cvt_samples < self.occupancy_centroids {
                    return Err(DescriptorError::TooFewCvtSamples {
                        samples: self.occupancy_cvt_samples,
                        centroids: self.occupancy_centroids,
                    });
                }
            }
            DescriptorKind::Random if self.random_dim == 0 => {
                return Err(DescriptorError::ZeroRandomDim);
            }
            DescriptorKind::Signature if self.signature_depth() == 0 => {
                return Err(DescriptorError::Signature(SignatureError::ZeroDepth));
            }
            DescriptorKind::Snapshots if self.snapshot_count() < 2 => {
                return Err(DescriptorError::TooFewSnapshots {
                    got: self.snapshot_count(),
                });
            }
            _ => {}
        }
        Ok(())
    }
}

/// Per-kind state of a [`DescriptorAccumulator`].
#[derive(Debug, Clone)]
enum State {
    Occupancy {
        occupancy: Occupancy,
        counts: Vec<u32>,
        pairs: u64,
        point: Vec<f32>,
    },
    /// Sums of the per-episode descriptors.
    Mean {
        sums: Vec<f64>,
    },
    /// Sums of the per-episode signatures, and the running signature of the episode.
    Signature {
        sums: Vec<f64>,
        path: SignatureWorkspace,
        point: Vec<f32>,
    },
    Random {
        dim: usize,
    },
}

/// Computes the configured descriptor of a task from its episodes, without allocating once
/// built.
#[derive(Debug, Clone)]
pub struct DescriptorAccumulator {
    kind: DescriptorKind,
    env: &'static str,
    obs_dim: usize,
    action_dim: usize,
    /// Feet whose contacts episodes must record; 0 unless the kind is `FeetContact`.
    feet: usize,
    /// The box `final_xy` clips positions to, [`Environment::position_bounds`].
    position_bounds: Option<([f32; 2], [f32; 2])>,
    episodes: u32,
    state: State,
}

impl DescriptorAccumulator {
    /// An accumulator for `config` in `env`. The occupancy descriptor needs `occupancy`:
    /// `occupancy_centroids` points of dimension [`DescriptorConfig::occupancy_dim`]; other
    /// descriptors ignore it.
    pub fn new(
        config: &DescriptorConfig,
        env: &dyn Environment,
        occupancy: Option<&Centroids>,
    ) -> Result<Self, DescriptorError> {
        config.space(env)?;
        let (obs_dim, action_dim) = (env.obs_dim(), env.action_dim());
        let state = match config.kind {
            DescriptorKind::OccupancyL1 | DescriptorKind::OccupancySinkhorn => {
                let centroids = occupancy.ok_or(DescriptorError::MissingOccupancy)?;
                let expected_dim = DescriptorConfig::occupancy_dim(env);
                if centroids.dim() != expected_dim || centroids.len() != config.occupancy_centroids
                {
                    return Err(DescriptorError::OccupancyShape {
                        expected_len: config.occupancy_centroids,
                        expected_dim,
                        got_len: centroids.len(),
                        got_dim: centroids.dim(),
                    });
                }
                State::Occupancy {
                    occupancy: Occupancy::new(centroids),
                    counts: vec![0; centroids.len()],
                    pairs: 0,
                    point: vec![0.0; expected_dim],
                }
            }
            DescriptorKind::FinalXy
            | DescriptorKind::LastStateAction
            | DescriptorKind::FeetContact
            | DescriptorKind::Snapshots => State::Mean {
                sums: vec![0.0; config.dim(env)],
            },
            DescriptorKind::Signature => {
                let d = DescriptorConfig::occupancy_dim(env);
                let path = SignatureWorkspace::new(d, config.signature_depth())?;
                State::Signature {
                    sums: vec![0.0; path.len()],
                    path,
                    point: vec![0.0; d],
                }
            }
            DescriptorKind::Random => State::Random {
                dim: config.random_dim,
            },
        };
        Ok(Self {
            kind: config.kind,
            env: env.name(),
            obs_dim,
            action_dim,
            feet: if config.kind == DescriptorKind::FeetContact {
                env.feet()
            } else {
                0
            },
            position_bounds: env.position_bounds(),
            episodes: 0,
            state,
        })
    }

    /// Dimension of the descriptor.
    pub fn dim(&self) -> usize {
        match &self.state {
            State::Occupancy { counts, .. } => counts.len(),
            State::Mean { sums } | State::Signature { sums, .. } => sums.len(),
            State::Random { dim } => *dim,
        }
    }

    /// Forgets the episodes added so far.
    pub fn reset(&mut self) {
        self.episodes = 0;
        match &mut self.state {
            State::Occupancy { counts, pairs, .. } => {
                counts.fill(0);
                *pairs = 0;
            }
            State::Mean { sums } | State::Signature { sums, .. } => sums.fill(0.0),
            State::Random { .. } => {}
        }
    }

    /// Adds one episode of the task.
    pub fn add_episode(&mut self, episode: &Episode) -> Result<(), DescriptorError> {
        if episode.obs_dim != self.obs_dim || episode.action_dim != self.action_dim {
            return Err(DescriptorError::EpisodeShape {
                obs: self.obs_dim,
                action: self.action_dim,
                got_obs: episode.obs_dim,
                got_action: episode.action_dim,
            });
        }
        if self.kind == DescriptorKind::FeetContact && episode.feet != self.feet {
            return Err(DescriptorError::EpisodeFeet {
                feet: self.feet,
                got: episode.feet,
            });
        }
        if episode.is_empty() {
            return Err(DescriptorError::EmptyEpisode);
        }
        if self.kind == DescriptorKind::FeetContact
            && episode.feet_contact.len() != (episode.len() + 1) * self.feet
        {
            return Err(DescriptorError::FeetContactRows {
                expected: episode.len() + 1,
                feet: self.feet,
                got: episode.feet_contact.len(),
            });
        }
        let od = self.obs_dim;
        match &mut self.state {
            State::Occupancy {
                occupancy,
                counts,
                pairs,
                point,
            } => {
                for t in 0..episode.len() {
                    squash_pair(episode.observation(t), episode.action(t), point);
                    counts[occupancy.nearest(point)] += 1;
                }
                *pairs += episode.len() as u64;
            }
            State::Mean { sums } => match self.kind {
                DescriptorKind::FinalXy => {
                    let no_position = DescriptorError::NoPosition { env: self.env };
                    let xy = episode.last_step_position.ok_or(no_position.clone())?;
                    let (low, high) = self.position_bounds.ok_or(no_position)?;
                    for (k, s) in sums.iter_mut().enumerate() {
                        // Like `jnp.clip`, a NaN position stays NaN.
                        *s += f64::from(xy[k].clamp(low[k], high[k]));
                    }
                }
                DescriptorKind::FeetContact => {
                    // The states s_0..s_{len-1}: the row after the last step is left out.
                    let steps = episode.len();
                    let rows = &episode.feet_contact[..steps * self.feet];
                    for (foot, s) in sums.iter_mut().enumerate() {
                        let touched: f64 = rows
                            .iter()
                            .skip(foot)
                            .step_by(self.feet)
                            .map(|&c| f64::from(c))
                            .sum();
                        *s += touched / steps as f64;
                    }
                }
                DescriptorKind::Snapshots => {
                    let len = episode.len();
                    let k = sums.len() / od;
                    for (j, part) in sums.chunks_exact_mut(od).enumerate() {
                        let t = snapshot_index(j, k, len);
                        let state = if t == len {
                            &episode.final_observation[..]
                        } else {
                            episode.observation(t)
                        };
                        for (s, &v) in part.iter_mut().zip(state) {
                            *s += f64::from(libm::tanhf(v));
                        }
                    }
                }
                _ => {
                    let last = episode.len() - 1;
                    let (s_part, a_part) = sums.split_at_mut(od);
                    for (s, &v) in s_part.iter_mut().zip(episode.observation(last)) {
                        *s += f64::from(libm::tanhf(v));
                    }
                    for (s, &v) in a_part.iter_mut().zip(episode.action(last)) {
                        *s += f64::from(libm::tanhf(v));
                    }
                }
            },
            State::Signature { path, point, sums } => {
                path.reset();
                for t in 0..episode.len() {
                    squash_pair(episode.observation(t), episode.action(t), point);
                    path.push_point(point)?;
                }
                for (s, &v) in sums.iter_mut().zip(path.signature()) {
                    *s += v;
                }
            }
            State::Random { .. } => {}
        }
        self.episodes += 1;
        Ok(())
    }

    /// Writes the descriptor of the episodes added since the last reset into `out`.
    pub fn finish(&self, task_seed: u64, out: &mut Vec<f32>) -> Result<(), DescriptorError> {
        if self.episodes == 0 {
            return Err(DescriptorError::NoEpisodes);
        }
        out.clear();
        match &self.state {
            State::Occupancy { counts, pairs, .. } => {
                let n = *pairs as f64;
                out.extend(counts.iter().map(|&c| (f64::from(c) / n) as f32));
            }
            State::Mean { sums } | State::Signature { sums, .. } => {
                let n = f64::from(self.episodes);
                out.extend(sums.iter().map(|&s| (s / n) as f32));
            }
            State::Random { dim } => {
                let mut rng = seed::rng(random_descriptor_seed(task_seed));
                out.extend((0..*dim).map(|_| rng.random::<f32>()));
            }
        }
        Ok(())
    }
}

/// Seed of the random descriptor of the task with seed `task_seed`.
pub fn random_descriptor_seed(task_seed: u64) -> u64 {
    seed::derive(task_seed, Stream::Task, &[u64::MAX])
}

/// Writes `(tanh(s), tanh(a))` into `out` (`s.len() + a.len()` values).
#[inline]
pub fn squash_pair(s: &[f32], a: &[f32], out: &mut [f32]) {
    let (os, oa) = out.split_at_mut(s.len());
    for (o, &v) in os.iter_mut().zip(s) {
        *o = libm::tanhf(v);
    }
    for (o, &v) in oa.iter_mut().zip(a) {
        *o = libm::tanhf(v);
    }
}

#[cfg(test)]
mod tests;
