//! `Elite` <-> an archive cell's index and [`Elite`].

use super::error::{WireError, floats};
use crate::v1 as pb;
use elites_common::archive::Elite;
use elites_common::codec::f32s_to_bytes;
use elites_common::ids::CellIndex;

/// The wire form of the elite of `cell`; its genome only when `include_genome` (it is
/// otherwise left empty, and not encoded).
pub fn elite_to_proto(cell: CellIndex, elite: Elite, include_genome: bool) -> pb::Elite {
    pb::Elite {
        cell: cell.0,
        fitness: elite.fitness,
        descriptor: f32s_to_bytes(&elite.descriptor),
        projected: f32s_to_bytes(&elite.projected),
        genome: if include_genome {
            f32s_to_bytes(&elite.genome)
        } else {
            Vec::new()
        },
        reached_goal: elite.reached_goal,
        generation: elite.generation,
    }
}

/// The cell and elite of a wire elite; the genome is empty when it was not requested.
pub fn elite_from_proto(e: pb::Elite) -> Result<(CellIndex, Elite), WireError> {
    Ok((
        CellIndex(e.cell),
        Elite {
            genome: floats("genome", &e.genome)?,
            fitness: e.fitness,
            descriptor: floats("descriptor", &e.descriptor)?,
            projected: floats("projected", &e.projected)?,
            reached_goal: e.reached_goal,
            generation: e.generation,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elite() -> Elite {
        Elite {
            genome: vec![0.5, -0.0, 3e-9],
            fitness: -0.0,
            descriptor: vec![0.25, f32::MIN_POSITIVE],
            projected: vec![-0.0, 0.75],
            reached_goal: Some(true),
            generation: 12,
        }
    }

    #[test]
    fn elites_round_trip_bit_for_bit() {
        let (cell, back) = elite_from_proto(elite_to_proto(CellIndex(7), elite(), true)).unwrap();
        assert_eq!(cell, CellIndex(7));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.genome), bits(&elite().genome));
        assert_eq!(bits(&back.descriptor), bits(&elite().descriptor));
        assert_eq!(bits(&back.projected), bits(&elite().projected));
        assert_eq!(back.fitness.to_bits(), (-0.0f32).to_bits());
        assert_eq!((back.reached_goal, back.generation), (Some(true), 12));
    }

    #[test]
    fn the_genome_travels_only_when_asked_for() {
        let wire = elite_to_proto(CellIndex(3), elite(), false);
        assert!(wire.genome.is_empty());
        assert_eq!(wire.descriptor.len(), 8);
        let (_, back) = elite_from_proto(wire.clone()).unwrap();
        assert!(back.genome.is_empty());
        let mut broken = wire;
        broken.descriptor.pop();
        assert_eq!(
            elite_from_proto(broken).unwrap_err().to_string(),
            "descriptor has 7 bytes, not a whole number of f32"
        );
    }
}
