//! Quality diversity: centroidal Voronoi tessellations, the MAP-Elites archive and the
//! rule that finds a descriptor's cell, archive metrics, emitters, and behavioural
//! descriptors.
//!
//! Dependencies run one way: [`elite`] and [`cell_rule`] below [`metrics`] and
//! [`archive`]; [`descriptor`] uses [`cell_rule`], not the archive.

pub mod archive;
pub mod cell_rule;
pub mod cvt;
pub mod descriptor;
pub mod dns;
pub mod elite;
pub mod emitter;
pub mod metrics;
pub mod projected;
