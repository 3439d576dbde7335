//! Seed derivation: every random stream of a run is derived from the run seed.
//!
//! A stream is identified by a [`Stream`] tag and a tuple of counters (generation,
//! task index, episode index, ...). Derivation is a pure hash, so a stream never
//! depends on how many draws other streams made, on thread timing or on restarts.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The purpose of a random stream. The discriminants are part of the derivation
/// and must never change, or old runs would no longer resume identically.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// k-means of the archive's CVT.
    ArchiveCvt = 1,
    /// k-means of the occupancy centroids.
    OccupancyCvt = 2,
    /// Initial population genomes.
    InitialPopulation = 3,
    /// Emitter draws of one generation (parents, noise).
    Emitter = 4,
    /// The seed handed to a task (rollout resets, random descriptor).
    Task = 5,
    /// One episode inside a task.
    Episode = 6,
    /// Learner (reserved for the policy-gradient emitter).
    Learner = 7,
    /// k-means of the reference tessellation of the projected metrics.
    ProjectedCvt = 8,
    /// Tie breaks of a dominated-novelty population's competition.
    Survival = 9,
    /// Draws of the population analyses (`elites analyze`): farthest-point-sampling
    /// starts, random subsets.
    Analysis = 10,
}

/// SplitMix64 finaliser: a bijective 64-bit mixer with good avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives the seed of `stream` at position `path` from `base`.
pub fn derive(base: u64, stream: Stream, path: &[u64]) -> u64 {
    let mut h = mix64(base ^ mix64(stream as u64));
    for &p in path {
        h = mix64(h ^ mix64(p.wrapping_add(0x632B_E59B_D9B4_E019)));
    }
    h
}

/// A fast, portable, reproducible generator seeded from a derived seed.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Seed of task `index` of `generation` in a run with seed `run_seed`.
pub fn task_seed(run_seed: u64, generation: u64, index: u32) -> u64 {
    derive(run_seed, Stream::Task, &[generation, u64::from(index)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn derivation_is_stable_and_distinct() {
        let a = derive(7, Stream::Task, &[1, 2]);
        assert_eq!(a, derive(7, Stream::Task, &[1, 2]));
        assert_ne!(a, derive(7, Stream::Task, &[2, 1]));
        assert_ne!(a, derive(7, Stream::Emitter, &[1, 2]));
        assert_ne!(a, derive(8, Stream::Task, &[1, 2]));
        assert_ne!(derive(7, Stream::Task, &[]), derive(7, Stream::Task, &[0]));
    }

    #[test]
    fn rng_is_reproducible() {
        let mut r1 = rng(42);
        let mut r2 = rng(42);
        for _ in 0..100 {
            assert_eq!(r1.random::<u64>(), r2.random::<u64>());
        }
    }
}
