//! `EvaluationSpec` <-> [`SpecBundle`].

use super::error::{WireError, floats};
use crate::v1 as pb;
use elites_common::codec::f32s_to_bytes;
use elites_common::cvt::Centroids;
use elites_common::task::SpecBundle;

impl From<&SpecBundle> for pb::EvaluationSpec {
    fn from(spec: &SpecBundle) -> Self {
        pb::EvaluationSpec {
            spec_hash: spec.hash.clone(),
            spec_json: spec.spec_json.clone(),
            occupancy_centroids: spec
                .occupancy
                .as_ref()
                .map_or_else(Vec::new, |c| f32s_to_bytes(c.as_slice())),
            occupancy_dim: spec.occupancy.as_ref().map_or(0, |c| c.dim() as u32),
        }
    }
}

/// Rebuilds a spec bundle from its wire form, checking its content against
/// `expected_hash` (the hash the task named, not the one the message claims).
pub fn spec_from_proto(
    expected_hash: &str,
    spec: pb::EvaluationSpec,
) -> Result<SpecBundle, WireError> {
    let occupancy = if spec.occupancy_centroids.is_empty() {
        None
    } else {
        let data = floats("occupancy centroids", &spec.occupancy_centroids)?;
        Some(Centroids::new(spec.occupancy_dim as usize, data)?)
    };
    Ok(SpecBundle::from_parts(
        expected_hash,
        &spec.spec_json,
        occupancy,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use elites_common::descriptor::{DescriptorConfig, DescriptorKind};
    use elites_common::evaluation::EvaluationSpec;

    fn bundle() -> SpecBundle {
        let spec = EvaluationSpec {
            descriptor: DescriptorConfig {
                kind: DescriptorKind::OccupancyL1,
                ..Default::default()
            },
            ..Default::default()
        };
        let centroids = Centroids::new(2, vec![0.0, 0.5, -0.25, 1.0, 0.75, -1.0]).unwrap();
        SpecBundle::new(spec, Some(centroids)).unwrap()
    }

    #[test]
    fn specs_round_trip_with_their_centroids() {
        let sent = bundle();
        let back = spec_from_proto(&sent.hash, pb::EvaluationSpec::from(&sent)).unwrap();
        assert_eq!(back.hash, sent.hash);
        assert_eq!(back.spec, sent.spec);
        assert_eq!(back.spec_json, sent.spec_json);
        let (a, b) = (back.occupancy.unwrap(), sent.occupancy.unwrap());
        assert_eq!((a.dim(), a.as_slice()), (b.dim(), b.as_slice()));
    }

    #[test]
    fn tampered_specs_are_refused() {
        let sent = bundle();
        let mut wire = pb::EvaluationSpec::from(&sent);
        wire.occupancy_centroids[0] ^= 1;
        assert!(matches!(
            spec_from_proto(&sent.hash, wire),
            Err(WireError::Spec(_))
        ));
        let mut wire = pb::EvaluationSpec::from(&sent);
        wire.occupancy_centroids.pop();
        assert!(matches!(
            spec_from_proto(&sent.hash, wire),
            Err(WireError::PartialFloats { .. })
        ));
        let mut wire = pb::EvaluationSpec::from(&sent);
        wire.occupancy_dim = 4;
        assert!(matches!(
            spec_from_proto(&sent.hash, wire),
            Err(WireError::Centroids(_))
        ));
    }
}
