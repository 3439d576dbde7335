//! `elites analyze`: the population analyses of the thesis's Chapter 4 and Section 6.4.2
//! as commands over [`elites_common::analysis`]: load a population (`population.rs`,
//! recorded files in `recorded.rs`), play it from matched seeds, compute, and write CSV,
//! NPY, JSON and SVG (`io.rs`, `plots.rs`). One file per subcommand.

pub mod compare;
pub mod distances;
pub mod fps;
pub mod io;
pub mod mds;
pub mod plots;
pub mod population;
pub mod recorded;
pub mod robustness;
pub mod separation;

use anyhow::Context;
use elites_common::analysis::behaviour::{BehaviourMetric, OccupancySpace};
use elites_common::descriptor::DescriptorKind;
use population::Population;

/// The occupancy bins of `metric` for `population`: the first run's stored occupancy
/// centroids, or those a run of its configuration would compute. `None` when `metric`
/// needs none.
pub fn occupancy_space(
    metric: BehaviourMetric,
    population: &Population,
) -> anyhow::Result<Option<OccupancySpace>> {
    if !metric.needs_occupancy() {
        return Ok(None);
    }
    let config = population.config.as_ref().context(
        "the occupancy metrics need a run configuration for their bins: give --db or --config",
    )?;
    let centroids = match &population.stored_occupancy {
        Some(c) => c.clone(),
        None => {
            let mut occupancy_config = config.clone();
            if !occupancy_config.descriptor.needs_occupancy_centroids() {
                occupancy_config.descriptor.kind = DescriptorKind::OccupancyL1;
            }
            crate::setup::occupancy_centroids(&occupancy_config, &mut |_| {})?
                .context("no occupancy centroids for this configuration")?
        }
    };
    Ok(Some(OccupancySpace::new(
        centroids,
        config.descriptor.sinkhorn_config(),
    )?))
}
