//! Summary statistics of an archive.

use crate::qd::elite::Elite;
use serde::{Deserialize, Serialize};

/// Quality-diversity statistics of an archive at one moment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArchiveMetrics {
    /// Filled cells.
    pub filled: usize,
    /// All cells.
    pub cells: usize,
    /// `100 * filled / cells`, in percent; `None` for a dominated-novelty population,
    /// whose places are not regions of the descriptor space.
    pub coverage: Option<f64>,
    /// Sum over filled cells of `fitness + fitness_offset`, summed in `f64` in cell index
    /// order. The offset is minus the lowest possible fitness (e.g. `2.3431 * 200` for
    /// PointMaze), so that every filled cell adds a non-negative amount.
    pub qd_score: f64,
    /// Highest fitness; `None` when empty.
    pub max_fitness: Option<f64>,
    /// Mean fitness (without offset); `None` when empty.
    pub mean_fitness: Option<f64>,
    /// `reached_goal` of the best elite (highest fitness, lowest cell index on ties);
    /// `None` when empty or when the environment has no goal.
    pub solved: Option<bool>,
}

impl ArchiveMetrics {
    /// Metrics of an archive of `cells` cells whose filled cells hold `elites`, in cell
    /// index order.
    pub fn compute<'a>(
        cells: usize,
        elites: impl IntoIterator<Item = &'a Elite>,
        fitness_offset: f64,
    ) -> Self {
        let mut filled = 0usize;
        let mut qd_score = 0.0f64;
        let mut sum = 0.0f64;
        let mut best: Option<&Elite> = None;
        for e in elites {
            filled += 1;
            let f = f64::from(e.fitness);
            qd_score += f + fitness_offset;
            sum += f;
            if best.is_none_or(|b| e.fitness > b.fitness) {
                best = Some(e);
            }
        }
        let coverage = if cells == 0 {
            0.0
        } else {
            100.0 * filled as f64 / cells as f64
        };
        Self {
            filled,
            cells,
            coverage: Some(coverage),
            qd_score,
            max_fitness: best.map(|b| f64::from(b.fitness)),
            mean_fitness: (filled > 0).then(|| sum / filled as f64),
            solved: best.and_then(|b| b.reached_goal),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elite(fitness: f32, reached_goal: Option<bool>) -> Elite {
        Elite {
            genome: vec![0.0],
            fitness,
            descriptor: vec![0.0],
            projected: Vec::new(),
            reached_goal,
            generation: 0,
        }
    }

    #[test]
    fn hand_example() {
        let elites = [
            elite(-1.0, Some(false)),
            elite(3.0, Some(true)),
            elite(3.0, Some(false)),
            elite(0.5, None),
        ];
        let m = ArchiveMetrics::compute(10, &elites, 2.0);
        assert_eq!(m.filled, 4);
        assert_eq!(m.cells, 10);
        assert_eq!(m.coverage, Some(40.0));
        // (-1 + 2) + (3 + 2) + (3 + 2) + (0.5 + 2)
        assert_eq!(m.qd_score, 13.5);
        assert_eq!(m.max_fitness, Some(3.0));
        assert_eq!(m.mean_fitness, Some(5.5 / 4.0));
        // The first of the two best elites decides.
        assert_eq!(m.solved, Some(true));
    }

    #[test]
    fn empty_archive() {
        let m = ArchiveMetrics::compute(5, std::iter::empty(), 100.0);
        assert_eq!(
            m,
            ArchiveMetrics {
                filled: 0,
                cells: 5,
                coverage: Some(0.0),
                qd_score: 0.0,
                max_fitness: None,
                mean_fitness: None,
                solved: None
            }
        );
    }

    #[test]
    fn no_goal_means_unknown() {
        let m = ArchiveMetrics::compute(2, &[elite(1.0, None)], 0.0);
        assert_eq!(m.solved, None);
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(serde_json::from_str::<ArchiveMetrics>(&json).unwrap(), m);
    }
}
