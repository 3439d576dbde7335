//! Statistics for comparing runs across seeds, as the thesis does (Section 6.3,
//! Figure 6.6, Appendix A.3): the two-sided Mann–Whitney U test, the data of a
//! critical-difference diagram, and bootstrap confidence bands of a mean.
//!
//! [`mann_whitney_u`] reproduces scipy 1.17 `scipy.stats.mannwhitneyu(x, y,
//! alternative='two-sided', method='asymptotic')`; [`critical_difference`] orders groups
//! by mean and finds the bars of the diagram; [`bootstrap_band`] resamples seeds with a
//! seeded ChaCha8 stream and takes numpy's linear [`percentile`].

mod bootstrap;
mod critical_difference;
mod error;
mod mann_whitney;
mod percentile;

pub use bootstrap::{Band, BootstrapParams, Interval, bootstrap_band, bootstrap_interval};
pub use critical_difference::{
    CriticalDifference, CriticalDifferenceParams, contiguous_cliques, critical_difference,
    order_by_mean,
};
pub use error::StatsError;
pub use mann_whitney::{MannWhitneyOptions, MannWhitneyU, mann_whitney_u};
pub use percentile::percentile_sorted;
