//! The archive of elites: MAP-Elites over a centroidal Voronoi tessellation (Definition
//! 30), or the unstructured population of dominated novelty search (Section 6.4.1).

use crate::ids::CellIndex;
pub use crate::qd::cell_rule::CellRule;
use crate::qd::cvt::Centroids;
use crate::qd::dns::{self, DnsParams, Placement};
pub use crate::qd::elite::{ArchiveError, Elite, EliteField, InvalidElite};
use crate::qd::metrics::ArchiveMetrics;
use sha2::{Digest, Sha256};

/// What an insertion did, ordered `NotAdded < Improved < New`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum AddStatus {
    /// The cell kept an elite of higher fitness.
    NotAdded,
    /// The row replaced the cell's elite (its fitness was greater or equal).
    Improved,
    /// The cell was empty when the row was applied.
    New,
}

/// The cell of a dominated-novelty offspring that did not survive.
pub const NO_PLACE: CellIndex = CellIndex(u32::MAX);

/// Outcome of one row of [`Archive::insert_batch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Insertion {
    /// Cell of the nearest centroid; for a dominated-novelty population, the place the
    /// row took, or [`NO_PLACE`] when it did not survive.
    pub cell: CellIndex,
    /// What happened to the cell (for a population: `New` into an empty place,
    /// `Improved` in place of a member that did not survive).
    pub status: AddStatus,
}

/// How an archive decides which elites it keeps.
#[derive(Debug, Clone, PartialEq)]
pub enum Structure {
    /// At most one elite per centroid of a CVT, the fittest (MAP-Elites).
    Cvt(Centroids),
    /// A population of at most `params.population` elites chosen by dominated novelty
    /// search: its places are numbered like cells, but have no position.
    Dns(DnsParams),
}

/// An archive of elites in numbered places: the cells of a CVT, or the places of a
/// dominated-novelty population.
#[derive(Debug, Clone, PartialEq)]
pub struct Archive {
    structure: Structure,
    dim: usize,
    rule: CellRule,
    cells: Vec<Option<Elite>>,
    filled: usize,
}

impl Archive {
    /// An empty archive over `centroids`, finding cells with `rule` (a [`Metric`](crate::qd::cvt::Metric) or a
    /// [`CellRule`]).
    pub fn new(centroids: Centroids, rule: impl Into<CellRule>) -> Self {
        let cells = vec![None; centroids.len()];
        Self {
            dim: centroids.dim(),
            structure: Structure::Cvt(centroids),
            rule: rule.into(),
            cells,
            filled: 0,
        }
    }

    /// An empty dominated-novelty population of `params.population` places for
    /// descriptors of `dim` values, measuring descriptor distances with `rule`'s metric.
    pub fn dns(params: DnsParams, dim: usize, rule: impl Into<CellRule>) -> Self {
        Self {
            cells: vec![None; params.population],
            structure: Structure::Dns(params),
            dim,
            rule: rule.into(),
            filled: 0,
        }
    }

    /// Inserts a generation's batch; returns one [`Insertion`] per row, in batch order.
    ///
    /// A CVT archive inserts as [`Archive::insert_batch`] does (`tie_seed` unused). A
    /// dominated-novelty population lets its members and the batch compete
    /// ([`dns::compete`]), equal scores ordered by a stream seeded with `tie_seed`.
    pub fn insert_generation(
        &mut self,
        batch: Vec<Elite>,
        tie_seed: u64,
    ) -> Result<Vec<Insertion>, ArchiveError> {
        let Structure::Dns(params) = &self.structure else {
            return self.insert_batch(batch);
        };
        for (row, e) in batch.iter().enumerate() {
            validate(e, self.dim).map_err(|reason| ArchiveError::InvalidRow { row, reason })?;
        }
        let params = *params;
        let placements = dns::compete(&mut self.cells, batch, &params, &self.rule, tie_seed)?;
        self.filled = self.cells.iter().filter(|c| c.is_some()).count();
        Ok(placements
            .into_iter()
            .map(|p| match p {
                Placement::Placed { place, replaced } => Insertion {
                    cell: cell_index(place),
                    status: if replaced {
                        AddStatus::Improved
                    } else {
                        AddStatus::New
                    },
                },
                Placement::NotKept => Insertion {
                    cell: NO_PLACE,
                    status: AddStatus::NotAdded,
                },
            })
            .collect())
    }

    /// Inserts a batch into a CVT archive; returns one [`Insertion`] per row, in batch
    /// order. On a dominated-novelty population, the same as
    /// [`Archive::insert_generation`] with tie seed 0.
    ///
    /// Every row is validated first (descriptor length, finite fitness, descriptor and
    /// genome); on error nothing changes. The cells (nearest centroid under the archive's
    /// metric, ties to the lowest index, exactly [`Centroids::nearest`]) are computed in
    /// parallel. Rows are then applied strictly in batch order, following Definition 30:
    /// a row replaces the cell's elite when its fitness is **greater than or equal to**
    /// the stored one. Hence among rows of equal fitness for one cell the **last** in batch
    /// order wins, and a cell holds the maximum fitness ever inserted into it. A row is
    /// [`AddStatus::New`] if its cell was empty at the moment the row was applied (a later
    /// row of the same batch for that cell is `Improved` or `NotAdded`).
    pub fn insert_batch(&mut self, batch: Vec<Elite>) -> Result<Vec<Insertion>, ArchiveError> {
        let Structure::Cvt(centroids) = &self.structure else {
            return self.insert_generation(batch, 0);
        };
        let dim = self.dim;
        for (row, e) in batch.iter().enumerate() {
            validate(e, dim).map_err(|reason| ArchiveError::InvalidRow { row, reason })?;
        }
        let mut flat = Vec::with_capacity(batch.len() * dim);
        for e in &batch {
            flat.extend_from_slice(&e.descriptor);
        }
        let cells = self.rule.nearest_batch(centroids, &flat)?;
        let mut out = Vec::with_capacity(batch.len());
        for (e, i) in batch.into_iter().zip(cells) {
            let slot = &mut self.cells[i];
            let status = match slot {
                None => {
                    self.filled += 1;
                    *slot = Some(e);
                    AddStatus::New
                }
                Some(old) if e.fitness >= old.fitness => {
                    *old = e;
                    AddStatus::Improved
                }
                Some(_) => AddStatus::NotAdded,
            };
            out.push(Insertion {
                cell: cell_index(i),
                status,
            });
        }
        Ok(out)
    }

    /// Puts a stored elite into `cell` (when resuming a run), replacing any elite there.
    ///
    /// The elite is validated like a batch row; its cell is taken as given, not recomputed.
    pub fn restore(&mut self, cell: CellIndex, elite: Elite) -> Result<(), ArchiveError> {
        let cells = self.cells.len();
        let slot = self
            .cells
            .get_mut(cell.0 as usize)
            .ok_or(ArchiveError::CellOutOfRange { cell, cells })?;
        validate(&elite, self.dim)
            .map_err(|reason| ArchiveError::InvalidRestore { cell, reason })?;
        if slot.is_none() {
            self.filled += 1;
        }
        *slot = Some(elite);
        Ok(())
    }

    /// The elite of `cell`, if any (`None` also for a cell out of range).
    pub fn get(&self, cell: CellIndex) -> Option<&Elite> {
        self.cells.get(cell.0 as usize).and_then(Option::as_ref)
    }

    /// Number of cells (centroids), or of places of a dominated-novelty population.
    pub fn num_cells(&self) -> usize {
        self.cells.len()
    }

    /// Number of filled cells.
    pub fn filled(&self) -> usize {
        self.filled
    }

    /// True if no cell is filled.
    pub fn is_empty(&self) -> bool {
        self.filled == 0
    }

    /// Filled cells and their elites, in cell index order.
    pub fn iter(&self) -> impl Iterator<Item = (CellIndex, &Elite)> {
        self.cells
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.as_ref().map(|e| (cell_index(i), e)))
    }

    /// Indices of the filled cells, in increasing order.
    pub fn filled_cells(&self) -> Vec<CellIndex> {
        self.iter().map(|(c, _)| c).collect()
    }

    /// The tessellation; `None` for a dominated-novelty population.
    pub fn centroids(&self) -> Option<&Centroids> {
        match &self.structure {
            Structure::Cvt(centroids) => Some(centroids),
            Structure::Dns(_) => None,
        }
    }

    /// How the archive decides which elites it keeps.
    pub fn structure(&self) -> &Structure {
        &self.structure
    }

    /// Descriptor length.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// How cells are found.
    pub fn rule(&self) -> &CellRule {
        &self.rule
    }

    /// Lowercase hex SHA-256 of the archive's contents.
    ///
    /// The hashed bytes are, for each filled cell in increasing index order: the cell
    /// index as `u32` little-endian, the fitness as `f32` little-endian, the descriptor
    /// length as `u32` LE followed by each descriptor value as `f32` LE, then the genome
    /// length as `u32` LE followed by each genome value as `f32` LE. An empty archive
    /// hashes the empty string. `reached_goal` and `generation` are not hashed. Values
    /// are hashed bit for bit (so `0.0` and `-0.0` differ).
    pub fn digest(&self) -> String {
        let mut h = Sha256::new();
        for (cell, e) in self.iter() {
            h.update(cell.0.to_le_bytes());
            h.update(e.fitness.to_le_bytes());
            for values in [&e.descriptor, &e.genome] {
                h.update((values.len() as u32).to_le_bytes());
                for v in values.iter() {
                    h.update(v.to_le_bytes());
                }
            }
        }
        hex::encode(h.finalize())
    }

    /// Coverage, QD score and fitness statistics; see [`ArchiveMetrics`]. A
    /// dominated-novelty population has no coverage (`None`).
    pub fn metrics(&self, fitness_offset: f64) -> ArchiveMetrics {
        let mut m = ArchiveMetrics::compute(
            self.cells.len(),
            self.iter().map(|(_, e)| e),
            fitness_offset,
        );
        if matches!(self.structure, Structure::Dns(_)) {
            m.coverage = None;
        }
        m
    }
}

fn cell_index(i: usize) -> CellIndex {
    // A tessellation with more than u32::MAX cells cannot be allocated in practice.
    CellIndex(u32::try_from(i).unwrap_or(u32::MAX))
}

pub(crate) fn validate(e: &Elite, dim: usize) -> Result<(), InvalidElite> {
    if e.descriptor.len() != dim {
        return Err(InvalidElite::DescriptorLength {
            expected: dim,
            actual: e.descriptor.len(),
        });
    }
    if !e.fitness.is_finite() {
        return Err(InvalidElite::NotFinite {
            field: EliteField::Fitness,
            index: 0,
        });
    }
    for (field, values) in [
        (EliteField::Descriptor, &e.descriptor),
        (EliteField::Genome, &e.genome),
    ] {
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(InvalidElite::NotFinite { field, index });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distance::sinkhorn::{CostMatrix, SinkhornConfig};
    use crate::qd::cvt::Metric;
    use proptest::prelude::*;
    use std::sync::Arc;

    #[test]
    fn sinkhorn_cells_are_the_argmin_of_the_sinkhorn_costs() {
        use crate::distance::sinkhorn::{Sinkhorn, all_costs};
        use crate::qd::cvt::sample_dirichlet_ones;
        let mut rng = crate::seed::rng(5);
        let bins = 12;
        // Occupancy centroids on a circle; the ground cost is their distances.
        let points: Vec<f64> = (0..bins)
            .flat_map(|i| {
                let t = i as f64 / bins as f64 * std::f64::consts::TAU;
                [t.cos(), t.sin()]
            })
            .collect();
        let cost = Arc::new(CostMatrix::euclidean(&points, &points, 2).unwrap());
        let config = SinkhornConfig::default();
        let centroids = Centroids::new(bins, sample_dirichlet_ones(20, bins, &mut rng)).unwrap();
        let rule = CellRule::Sinkhorn {
            cost: cost.clone(),
            config,
        };
        let mut archive = Archive::new(centroids.clone(), rule.clone());
        let queries = sample_dirichlet_ones(16, bins, &mut rng);
        let batch: Vec<Elite> = queries
            .chunks_exact(bins)
            .enumerate()
            .map(|(i, q)| Elite {
                genome: vec![i as f32],
                fitness: i as f32,
                descriptor: q.to_vec(),
                projected: Vec::new(),
                reached_goal: None,
                generation: 1,
            })
            .collect();
        let inserted = archive.insert_batch(batch).unwrap();
        let rows: Vec<&[f32]> = (0..centroids.len()).map(|i| centroids.row(i)).collect();
        let mut ws = Sinkhorn::new(config).unwrap();
        for (q, ins) in queries.chunks_exact(bins).zip(&inserted) {
            let costs = all_costs(q, &rows, &cost, &mut ws).unwrap();
            let best = (0..costs.len()).fold(0, |b, i| if costs[i] < costs[b] { i } else { b });
            assert_eq!(ins.cell.0 as usize, best, "{costs:?}");
            assert_eq!(rule.nearest(&centroids, q).unwrap(), best);
        }
        // The metric rules are untouched.
        assert_eq!(CellRule::from(Metric::L1), CellRule::Metric(Metric::L1));
        assert_ne!(CellRule::from(Metric::L1), rule);
    }

    /// Cells at 0, 1, ..., k-1 on a line.
    fn line_archive(k: usize, metric: Metric) -> Archive {
        Archive::new(
            Centroids::new(1, (0..k).map(|i| i as f32).collect()).unwrap(),
            metric,
        )
    }

    fn elite(cell: f32, fitness: f32, tag: f32) -> Elite {
        Elite {
            genome: vec![tag],
            fitness,
            descriptor: vec![cell],
            projected: Vec::new(),
            reached_goal: None,
            generation: 0,
        }
    }

    #[test]
    fn status_semantics_and_ties_to_the_last_row() {
        let mut a = line_archive(3, Metric::L1);
        let out = a
            .insert_batch(vec![
                elite(0.0, 1.0, 1.0),
                elite(0.1, 1.0, 2.0),
                elite(-0.2, 0.5, 3.0),
                elite(2.2, -4.0, 4.0),
                elite(0.0, 2.0, 5.0),
            ])
            .unwrap();
        let st: Vec<_> = out.iter().map(|i| (i.cell.0, i.status)).collect();
        assert_eq!(
            st,
            vec![
                (0, AddStatus::New),
                (0, AddStatus::Improved),
                (0, AddStatus::NotAdded),
                (2, AddStatus::New),
                (0, AddStatus::Improved),
            ]
        );
        assert_eq!(a.get(CellIndex(0)).unwrap().genome, vec![5.0]);
        assert_eq!(a.get(CellIndex(1)), None);
        assert_eq!(a.filled(), 2);
        assert_eq!(a.filled_cells(), vec![CellIndex(0), CellIndex(2)]);
        // Equal fitness in a later batch also replaces.
        let out = a.insert_batch(vec![elite(2.0, -4.0, 6.0)]).unwrap();
        assert_eq!(out[0].status, AddStatus::Improved);
        assert_eq!(a.get(CellIndex(2)).unwrap().genome, vec![6.0]);
        assert!(AddStatus::NotAdded < AddStatus::Improved && AddStatus::Improved < AddStatus::New);
    }

    #[test]
    fn invalid_rows_change_nothing() {
        let mut a = line_archive(2, Metric::L2);
        a.insert_batch(vec![elite(0.0, 1.0, 1.0)]).unwrap();
        let before = a.clone();
        let bad = vec![elite(1.0, 5.0, 1.0), elite(1.0, f32::NAN, 1.0)];
        assert_eq!(
            a.insert_batch(bad),
            Err(ArchiveError::InvalidRow {
                row: 1,
                reason: InvalidElite::NotFinite {
                    field: EliteField::Fitness,
                    index: 0
                }
            })
        );
        let mut wrong = elite(1.0, 5.0, 1.0);
        wrong.descriptor = vec![1.0, 2.0];
        let err = a.insert_batch(vec![wrong]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "batch row 0: descriptor has 2 values, the archive's dimension is 1"
        );
        let mut inf = elite(1.0, 5.0, 1.0);
        inf.genome = vec![0.0, f32::INFINITY];
        assert_eq!(
            a.insert_batch(vec![inf]),
            Err(ArchiveError::InvalidRow {
                row: 0,
                reason: InvalidElite::NotFinite {
                    field: EliteField::Genome,
                    index: 1
                }
            })
        );
        assert_eq!(a, before);
    }

    #[test]
    fn restore_fills_and_checks_range() {
        let mut a = line_archive(2, Metric::L1);
        a.restore(CellIndex(1), elite(0.0, 3.0, 7.0)).unwrap();
        assert_eq!(a.filled(), 1);
        a.restore(CellIndex(1), elite(0.0, 2.0, 8.0)).unwrap();
        assert_eq!(a.filled(), 1);
        assert_eq!(a.get(CellIndex(1)).unwrap().genome, vec![8.0]);
        assert_eq!(
            a.restore(CellIndex(2), elite(0.0, 1.0, 1.0)),
            Err(ArchiveError::CellOutOfRange {
                cell: CellIndex(2),
                cells: 2
            })
        );
        assert!(matches!(
            a.restore(CellIndex(0), elite(f32::NAN, 1.0, 1.0)),
            Err(ArchiveError::InvalidRestore {
                cell: CellIndex(0),
                ..
            })
        ));
        assert_eq!(a.get(CellIndex(0)), None);
    }

    #[test]
    fn digest_of_known_archives() {
        let mut a = line_archive(4, Metric::L1);
        // SHA-256 of the empty string.
        assert_eq!(
            a.digest(),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        a.insert_batch(vec![Elite {
            genome: vec![1.0, -2.0],
            fitness: 0.5,
            descriptor: vec![3.0],
            projected: Vec::new(),
            reached_goal: Some(true),
            generation: 9,
        }])
        .unwrap();
        // Bytes: 03000000 (cell 3), 0000003f (0.5), 01000000 00004040 (len 1, 3.0),
        // 02000000 0000803f 000000c0 (len 2, 1.0, -2.0).
        let bytes =
            hex::decode("030000000000003f0100000000004040020000000000803f000000c0").unwrap();
        assert_eq!(a.digest(), hex::encode(Sha256::digest(&bytes)));
        assert_eq!(
            a.digest(),
            "fb71177d757186178d570b93265bdf8654efbede8592a14efa21d6b8f619eda6"
        );
    }

    #[test]
    fn metrics_of_a_hand_example() {
        let mut a = line_archive(4, Metric::L1);
        let mut goal = elite(1.0, 3.0, 0.0);
        goal.reached_goal = Some(true);
        let mut miss = elite(3.0, 3.0, 0.0);
        miss.reached_goal = Some(false);
        a.insert_batch(vec![miss, goal, elite(0.0, -1.0, 0.0)])
            .unwrap();
        let m = a.metrics(10.0);
        assert_eq!(m.filled, 3);
        assert_eq!(m.cells, 4);
        assert_eq!(m.coverage, Some(75.0));
        assert_eq!(m.qd_score, 13.0 + 13.0 + 9.0);
        assert_eq!(m.max_fitness, Some(3.0));
        assert_eq!(m.mean_fitness, Some(5.0 / 3.0));
        // Best fitness 3.0 in cells 1 and 3: the lowest index decides.
        assert_eq!(m.solved, Some(true));
    }

    /// One row of a generated batch: target cell (exact centroid or between two),
    /// fitness from a small set so that ties are frequent, and a tag.
    fn row() -> impl Strategy<Value = (u8, bool, i8)> {
        (0u8..6, any::<bool>(), -3i8..4)
    }

    fn build(batches: &[Vec<(u8, bool, i8)>], tags: &mut f32) -> (Archive, Vec<Vec<Insertion>>) {
        let mut a = line_archive(6, Metric::L1);
        let mut outs = Vec::new();
        for b in batches {
            let batch = b
                .iter()
                .map(|&(c, off, f)| {
                    *tags += 1.0;
                    // 0.25 past a centroid is still nearest to it.
                    let x = f32::from(c) + if off { 0.25 } else { 0.0 };
                    elite(x, f32::from(f), *tags)
                })
                .collect();
            outs.push(a.insert_batch(batch).unwrap());
        }
        (a, outs)
    }

    proptest! {
        #[test]
        fn each_cell_holds_the_max_with_ties_to_the_last(
            batches in prop::collection::vec(prop::collection::vec(row(), 0..12), 0..6)
        ) {
            let mut tags = 0.0;
            let (a, outs) = build(&batches, &mut tags);
            // Reference model: per cell, (fitness, tag) of the last maximal row.
            let mut model: Vec<Option<(f32, f32)>> = vec![None; 6];
            let mut tag = 0.0f32;
            for (b, out) in batches.iter().zip(&outs) {
                for (&(c, _, f), ins) in b.iter().zip(out) {
                    tag += 1.0;
                    let f = f32::from(f);
                    prop_assert_eq!(ins.cell, CellIndex(u32::from(c)));
                    let slot = &mut model[c as usize];
                    let expected = match slot {
                        None => { *slot = Some((f, tag)); AddStatus::New }
                        Some((g, _)) if f >= *g => { *slot = Some((f, tag)); AddStatus::Improved }
                        Some(_) => AddStatus::NotAdded,
                    };
                    prop_assert_eq!(ins.status, expected);
                }
            }
            for (c, m) in model.iter().enumerate() {
                let got = a.get(CellIndex(c as u32)).map(|e| (e.fitness, e.genome[0]));
                prop_assert_eq!(got, *m);
            }
            prop_assert_eq!(a.filled(), model.iter().filter(|m| m.is_some()).count());
            // Every fitness ever inserted into a cell is <= what it holds.
            for b in &batches {
                for &(c, _, f) in b {
                    prop_assert!(a.get(CellIndex(u32::from(c))).unwrap().fitness >= f32::from(f));
                }
            }
        }

        #[test]
        fn digest_changes_iff_contents_change(
            x in prop::collection::vec(prop::collection::vec(row(), 0..8), 0..4),
            y in prop::collection::vec(prop::collection::vec(row(), 0..8), 0..4),
            same_tags in any::<bool>(),
        ) {
            let mut t1 = 0.0;
            let mut t2 = if same_tags { 0.0 } else { 1000.0 };
            let (a, _) = build(&x, &mut t1);
            let (b, _) = build(&y, &mut t2);
            let contents = |a: &Archive| -> Vec<(u32, u32, Vec<u32>, Vec<u32>)> {
                a.iter()
                    .map(|(c, e)| (
                        c.0,
                        e.fitness.to_bits(),
                        e.descriptor.iter().map(|v| v.to_bits()).collect(),
                        e.genome.iter().map(|v| v.to_bits()).collect(),
                    ))
                    .collect()
            };
            prop_assert_eq!(a.digest() == b.digest(), contents(&a) == contents(&b));
            // Any single-bit change of a stored value changes the digest.
            if let Some((cell, e)) = a.iter().next() {
                let mut changed = a.clone();
                let mut e = e.clone();
                e.genome[0] = f32::from_bits(e.genome[0].to_bits() ^ 1);
                changed.restore(cell, e).unwrap();
                prop_assert_ne!(changed.digest(), a.digest());
            }
        }
    }
}
