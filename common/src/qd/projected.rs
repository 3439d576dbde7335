//! Projected and accumulated projected repertoires (thesis Definition 27, Sections 5.2.4
//! and 6.3.2).
//!
//! The coverage of an archive says little when its descriptor does not describe behaviour
//! (the `random` descriptor fills every cell whatever the policies do). Every archive is
//! therefore also *projected* onto a reference space `Φ′` fixed per environment
//! ([`reference_kind`]): the final position (`final_xy`, QDax's timing and clipping) for
//! the mazes, `ant_omni`, `ant_trap` and `ant_maze`; the feet-contact proportions
//! (`feet_contact`) for `ant_uni` (`ant`) and `walker2d_uni`; none for `cart_pole`. Every
//! evaluation reports its `φ′` beside its descriptor
//! ([`crate::evaluation::Evaluation::projected`]).
//!
//! `Φ′` is tessellated once per run by a CVT of `n′` reference cells. A
//! [`ReferenceRepertoire`] keeps, per reference cell (the nearest centroid under L2, ties to
//! the lowest index, exactly [`Centroids::nearest`]), the best fitness of the policies
//! projected into it:
//!
//! * the **projected repertoire** is that of the current elites `Π` ([`project`]);
//! * the **accumulated projected repertoire** is that of every policy ever inserted into
//!   the archive (status `New` or `Improved`), updated at every insertion; it can only
//!   rise, and it dominates the projected one cell by cell.
//!
//! Coverage is `100 · |filled| / n′`; the QD score is the sum over filled reference cells,
//! in cell index order in `f64`, of `fitness + offset`, the offset being the one of the
//! archive's QD score ([`crate::qd::metrics::ArchiveMetrics`]).

use crate::env::Environment;
use crate::qd::cvt::{Centroids, Metric};
use crate::qd::descriptor::{DescriptorConfig, DescriptorKind};
use serde::{Deserialize, Serialize};

/// The descriptor whose values span the reference space `Φ′` of `env`, `None` for
/// environments without one (`cart_pole`).
pub fn reference_kind(env: &dyn Environment) -> Option<DescriptorKind> {
    match env.name() {
        "ant" | "ant_uni" | "walker2d_uni" if env.feet() > 0 => Some(DescriptorKind::FeetContact),
        _ if env.position_bounds().is_some() => Some(DescriptorKind::FinalXy),
        _ => None,
    }
}

/// The descriptor configuration of `env`'s reference descriptor `φ′` (see
/// [`reference_kind`]).
pub fn reference_config(env: &dyn Environment) -> Option<DescriptorConfig> {
    reference_kind(env).map(|kind| DescriptorConfig {
        kind,
        ..Default::default()
    })
}

/// The box `(low, high)` of `env`'s reference space `Φ′`, where its tessellation samples.
pub fn reference_box(env: &dyn Environment) -> Option<(Vec<f32>, Vec<f32>)> {
    match reference_kind(env)? {
        DescriptorKind::FeetContact => Some((vec![0.0; env.feet()], vec![1.0; env.feet()])),
        _ => env
            .position_bounds()
            .map(|(low, high)| (low.to_vec(), high.to_vec())),
    }
}

/// Errors of a reference repertoire.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProjectedError {
    /// A projected descriptor does not have the reference space's dimension.
    #[error("projected descriptor has {got} values, the reference space has {expected}")]
    Dimension {
        /// The reference space's dimension.
        expected: usize,
        /// The given length.
        got: usize,
    },
    /// A projected descriptor value or a fitness is NaN or infinite.
    #[error("projected descriptor or fitness is not finite")]
    NotFinite,
    /// Restored per-cell bests do not match the reference tessellation.
    #[error("{got} restored reference cells, the reference tessellation has {expected}")]
    Cells {
        /// Reference cells.
        expected: usize,
        /// Restored values.
        got: usize,
    },
    /// A restored reference cell is out of range.
    #[error("reference cell {cell} is out of range: the tessellation has {cells} cells")]
    CellOutOfRange {
        /// The cell.
        cell: u32,
        /// Reference cells.
        cells: usize,
    },
}

/// Projected coverage and QD score of one repertoire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProjectedScores {
    /// `100 · filled / n′`, in percent.
    pub coverage: f64,
    /// Sum over filled reference cells of `fitness + offset`.
    pub qd_score: f64,
}

/// The projected and accumulated projected scores of one moment of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProjectedMetrics {
    /// Over the current elites.
    pub projected: ProjectedScores,
    /// Over every policy inserted so far.
    pub accumulated: ProjectedScores,
}

/// Best fitness per reference cell of a set of projected policies.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceRepertoire {
    centroids: Centroids,
    best: Vec<Option<f32>>,
    filled: usize,
}

impl ReferenceRepertoire {
    /// An empty repertoire over the reference tessellation `centroids`.
    pub fn new(centroids: Centroids) -> Self {
        let best = vec![None; centroids.len()];
        Self {
            centroids,
            best,
            filled: 0,
        }
    }

    /// The reference cell of `phi`: the nearest centroid under L2, ties to the lowest index.
    pub fn cell(&self, phi: &[f32]) -> Result<usize, ProjectedError> {
        if phi.len() != self.centroids.dim() {
            return Err(ProjectedError::Dimension {
                expected: self.centroids.dim(),
                got: phi.len(),
            });
        }
        if !phi.iter().all(|v| v.is_finite()) {
            return Err(ProjectedError::NotFinite);
        }
        Ok(self.centroids.nearest(phi, Metric::L2))
    }

    /// Projects a policy of fitness `fitness` and reference descriptor `phi`: its cell keeps
    /// the higher of its best and `fitness`. Returns the cell when its best changed (it was
    /// empty or `fitness` is higher).
    pub fn insert(&mut self, phi: &[f32], fitness: f32) -> Result<Option<u32>, ProjectedError> {
        if !fitness.is_finite() {
            return Err(ProjectedError::NotFinite);
        }
        let cell = self.cell(phi)?;
        let slot = &mut self.best[cell];
        let changed = match *slot {
            None => {
                self.filled += 1;
                true
            }
            Some(best) => fitness > best,
        };
        if !changed {
            return Ok(None);
        }
        *slot = Some(fitness);
        Ok(Some(u32::try_from(cell).unwrap_or(u32::MAX)))
    }

    /// Sets reference cell `cell`'s best to `fitness` (when resuming a run).
    pub fn restore(&mut self, cell: u32, fitness: f32) -> Result<(), ProjectedError> {
        if !fitness.is_finite() {
            return Err(ProjectedError::NotFinite);
        }
        let cells = self.best.len();
        let slot = self
            .best
            .get_mut(cell as usize)
            .ok_or(ProjectedError::CellOutOfRange { cell, cells })?;
        if slot.is_none() {
            self.filled += 1;
        }
        *slot = Some(fitness);
        Ok(())
    }

    /// The best fitness of every reference cell, in cell order (`None` for empty cells).
    pub fn best(&self) -> &[Option<f32>] {
        &self.best
    }

    /// Filled reference cells.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// The reference tessellation.
    pub fn centroids(&self) -> &Centroids {
        &self.centroids
    }

    /// Coverage and QD score, `offset` added to every filled cell's best fitness.
    pub fn scores(&self, offset: f64) -> ProjectedScores {
        let cells = self.best.len();
        let qd_score = self
            .best
            .iter()
            .flatten()
            .map(|&f| f64::from(f) + offset)
            .sum();
        ProjectedScores {
            coverage: if cells == 0 {
                0.0
            } else {
                100.0 * self.filled as f64 / cells as f64
            },
            qd_score,
        }
    }
}

/// The projected repertoire of `elites` (each its reference descriptor `φ′` and fitness)
/// over the reference tessellation `centroids`.
pub fn project<'a>(
    centroids: &Centroids,
    elites: impl IntoIterator<Item = (&'a [f32], f32)>,
) -> Result<ReferenceRepertoire, ProjectedError> {
    let mut repertoire = ReferenceRepertoire::new(centroids.clone());
    for (phi, fitness) in elites {
        repertoire.insert(phi, fitness)?;
    }
    Ok(repertoire)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{self, EnvConfig};
    use proptest::prelude::*;

    /// Four reference cells at the corners of the unit square.
    fn corners() -> Centroids {
        Centroids::new(2, vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0]).unwrap()
    }

    #[test]
    fn projected_repertoire_by_hand() {
        // Elites of an archive (any descriptor) with their final positions.
        let elites: Vec<(Vec<f32>, f32)> = vec![
            (vec![0.1, 0.1], -3.0),  // cell 0
            (vec![0.2, 0.0], -1.0),  // cell 0, better
            (vec![0.9, 0.8], -5.0),  // cell 3
            (vec![0.5, 0.5], -2.0),  // equidistant from all four: the lowest index, cell 0
            (vec![0.5, 0.9], -4.0),  // equidistant from cells 2 and 3: cell 2
            (vec![0.05, 0.0], -1.5), // cell 0, worse than -1
        ];
        let r = project(&corners(), elites.iter().map(|(p, f)| (p.as_slice(), *f))).unwrap();
        assert_eq!(r.best(), &[Some(-1.0), None, Some(-4.0), Some(-5.0)]);
        assert_eq!(r.filled(), 3);
        let s = r.scores(10.0);
        assert_eq!(s.coverage, 75.0);
        // (-1 + 10) + (-4 + 10) + (-5 + 10)
        assert_eq!(s.qd_score, 20.0);
        let empty = ReferenceRepertoire::new(corners()).scores(10.0);
        assert_eq!((empty.coverage, empty.qd_score), (0.0, 0.0));
    }

    #[test]
    fn insertions_report_changed_cells_and_refuse_bad_input() {
        let mut r = ReferenceRepertoire::new(corners());
        assert_eq!(r.insert(&[1.0, 1.0], 2.0), Ok(Some(3)));
        assert_eq!(r.insert(&[1.0, 0.9], 2.0), Ok(None));
        assert_eq!(r.insert(&[1.0, 0.9], 1.0), Ok(None));
        assert_eq!(r.insert(&[0.9, 1.0], 2.5), Ok(Some(3)));
        assert_eq!(
            r.insert(&[1.0], 0.0),
            Err(ProjectedError::Dimension {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            r.insert(&[f32::NAN, 0.0], 0.0),
            Err(ProjectedError::NotFinite)
        );
        assert_eq!(
            r.insert(&[0.0, 0.0], f32::INFINITY),
            Err(ProjectedError::NotFinite)
        );
        let mut back = ReferenceRepertoire::new(corners());
        back.restore(3, 2.5).unwrap();
        assert_eq!(back, r);
        assert!(back.restore(4, 0.0).is_err());
    }

    #[test]
    fn reference_spaces_per_environment() {
        let kind = |name: &str| {
            let e = env::make(&EnvConfig {
                name: name.into(),
                ..Default::default()
            })
            .unwrap();
            (reference_kind(e.as_ref()), reference_box(e.as_ref()))
        };
        for name in [
            "point_maze",
            "square_maze",
            "ant_omni",
            "ant_trap",
            "ant_maze",
        ] {
            let (k, b) = kind(name);
            assert_eq!(k, Some(DescriptorKind::FinalXy), "{name}");
            assert_eq!(b.unwrap().0.len(), 2);
        }
        assert_eq!(kind("point_maze").1, Some((vec![-1.0; 2], vec![1.0; 2])));
        for (name, feet) in [("ant", 4), ("ant_uni", 4), ("walker2d_uni", 2)] {
            let (k, b) = kind(name);
            assert_eq!(k, Some(DescriptorKind::FeetContact), "{name}");
            assert_eq!(b, Some((vec![0.0; feet], vec![1.0; feet])));
        }
        assert_eq!(kind("cart_pole"), (None, None));
    }

    proptest! {
        /// Over any sequence of batches inserted into an archive (its own descriptor, here a
        /// 1-d one, unrelated to φ′), the accumulated repertoire fed with every inserted row
        /// never loses coverage or QD score, and dominates the projected repertoire of the
        /// current elites cell by cell.
        #[test]
        fn accumulated_never_decreases_and_dominates_the_current(
            batches in proptest::collection::vec(
                proptest::collection::vec(
                    (0.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -50.0f32..0.0), 1..8),
                1..12)
        ) {
            use crate::qd::archive::{AddStatus, Archive, Elite};
            let reference = Centroids::new(
                2,
                vec![-0.5, -0.5, 0.5, -0.5, -0.5, 0.5, 0.5, 0.5, 0.0, 0.0],
            )
            .unwrap();
            let offset = 50.0;
            let cells = Centroids::new(1, (0..6).map(|i| i as f32 / 5.0).collect()).unwrap();
            let mut archive = Archive::new(cells, Metric::L2);
            let mut accumulated = ReferenceRepertoire::new(reference.clone());
            let mut last = accumulated.scores(offset);
            for batch in batches {
                let rows: Vec<Elite> = batch
                    .iter()
                    .map(|&(d, x, y, fitness)| Elite {
                        genome: vec![0.0],
                        fitness,
                        descriptor: vec![d],
                        projected: vec![x, y],
                        reached_goal: None,
                        generation: 0,
                    })
                    .collect();
                let insertions = archive.insert_batch(rows.clone()).unwrap();
                for (row, insertion) in rows.iter().zip(&insertions) {
                    if insertion.status != AddStatus::NotAdded {
                        accumulated.insert(&row.projected, row.fitness).unwrap();
                    }
                }
                let now = accumulated.scores(offset);
                prop_assert!(now.coverage >= last.coverage);
                prop_assert!(now.qd_score >= last.qd_score);
                let current = project(
                    &reference,
                    archive.iter().map(|(_, e)| (e.projected.as_slice(), e.fitness)),
                )
                .unwrap();
                let c = current.scores(offset);
                prop_assert!(now.coverage >= c.coverage);
                prop_assert!(now.qd_score >= c.qd_score);
                for (a, b) in accumulated.best().iter().zip(current.best()) {
                    if let Some(b) = b {
                        prop_assert!(a.is_some_and(|a| a >= *b));
                    }
                }
                last = now;
            }
        }
    }
}
