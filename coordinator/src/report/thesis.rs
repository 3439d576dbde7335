//! The thesis's numbers printed beside ours (`thesis_tables.json`, transcribed from
//! "Diversity in Reinforcement Learning"; data, never a target). Our plans' descriptor
//! labels are matched to the thesis's row keys by [`thesis_key`]; any other label has no
//! thesis value.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use serde::Deserialize;

/// The embedded JSON.
const JSON: &str = include_str!("thesis_tables.json");

/// The environment of Tables A.3, A.4 and Figure 6.6(a).
pub const POINT_MAZE: &str = "point_maze";

/// Table A.4: the best fitness per seed of two descriptors and their test.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TableA4 {
    /// Best fitness per seed, Random BD.
    pub random_bd: Vec<f64>,
    /// Best fitness per seed, Occupancy Sinkhorn.
    pub occupancy_sinkhorn: Vec<f64>,
    #[serde(rename = "R1")]
    pub r1: f64,
    #[serde(rename = "R2")]
    pub r2: f64,
    #[serde(rename = "U")]
    pub u: f64,
    pub mu: f64,
    pub sigma: f64,
    pub z: f64,
    pub p: f64,
}

/// Table A.3: pairwise p-values of the best fitness.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TableA3 {
    /// Row and column keys.
    pub order: Vec<String>,
    /// `p[i][j]`.
    pub p: Vec<Vec<f64>>,
}

/// Table 6.3: seconds per generation on the thesis's GPU.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Table63 {
    /// Environment of each column.
    pub columns: Vec<String>,
    /// Per descriptor key, one value per column.
    pub rows: BTreeMap<String, Vec<Option<f64>>>,
}

/// The tables a report uses.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ThesisTables {
    pub about: String,
    pub table_a_4_point_maze_best_fitness: TableA4,
    pub table_a_3_point_maze_mann_whitney_p: TableA3,
    pub table_6_3_seconds_per_generation_gpu: Table63,
    /// Figure 6.6(a): seeds of 10 that solved PointMaze, per descriptor key.
    pub figure_6_6a_point_maze_solved_of_10: BTreeMap<String, u32>,
}

/// The embedded tables; `None` only if the embedded file were malformed (a test checks
/// it is not).
pub fn tables() -> Option<&'static ThesisTables> {
    static TABLES: OnceLock<Option<ThesisTables>> = OnceLock::new();
    TABLES
        .get_or_init(|| serde_json::from_str(JSON).ok())
        .as_ref()
}

/// The thesis's row key of one of our shipped plans' descriptor labels.
pub fn thesis_key(label: &str) -> Option<&'static str> {
    Some(match label {
        "Occupancy L1" => "occupancy_l1",
        "Occupancy Sinkhorn" => "occupancy_sinkhorn",
        "Signature 3" => "signature_3",
        "Signature 2" => "signature_2",
        "Custom BD" => "custom_bd",
        "Last state-action" => "last_state_action",
        "20 snapshots" => "snapshots_20",
        "Random BD" => "random_bd",
        _ => return None,
    })
}

/// Table A.4's best fitness per seed of a descriptor, if it has a row there.
pub fn best_fitness(label: &str) -> Option<&'static [f64]> {
    let t = &tables()?.table_a_4_point_maze_best_fitness;
    match thesis_key(label)? {
        "random_bd" => Some(&t.random_bd),
        "occupancy_sinkhorn" => Some(&t.occupancy_sinkhorn),
        _ => None,
    }
}

/// Table A.3's p-value of a pair of descriptors.
pub fn p_value(a: &str, b: &str) -> Option<f64> {
    let t = &tables()?.table_a_3_point_maze_mann_whitney_p;
    let (ka, kb) = (thesis_key(a)?, thesis_key(b)?);
    let i = t.order.iter().position(|k| k == ka)?;
    let j = t.order.iter().position(|k| k == kb)?;
    t.p.get(i)?.get(j).copied()
}

/// Table 6.3's seconds per generation of a descriptor in an environment.
pub fn seconds_per_generation(env: &str, label: &str) -> Option<f64> {
    let t = &tables()?.table_6_3_seconds_per_generation_gpu;
    let column = t.columns.iter().position(|c| c == env)?;
    t.rows
        .get(thesis_key(label)?)?
        .get(column)
        .copied()
        .flatten()
}

/// Figure 6.6(a)'s seeds of 10 that solved PointMaze.
pub fn solved_of_10(label: &str) -> Option<u32> {
    tables()?
        .figure_6_6a_point_maze_solved_of_10
        .get(thesis_key(label)?)
        .copied()
}

/// Whether the pair is Table A.4's (Random BD against Occupancy Sinkhorn, either order).
pub fn is_table_a4_pair(a: &str, b: &str) -> bool {
    matches!(
        (thesis_key(a), thesis_key(b)),
        (Some("random_bd"), Some("occupancy_sinkhorn"))
            | (Some("occupancy_sinkhorn"), Some("random_bd"))
    )
}
