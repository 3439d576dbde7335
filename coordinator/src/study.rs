//! Studies: a grid of ordinary runs (axes × seeds, see [`plan`]) run on one set of workers,
//! several at once, each reproducing exactly what it would give alone.

pub mod plan;
pub mod runner;
