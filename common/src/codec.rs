//! The one little-endian `f32` codec: the wire form of every float array (genomes,
//! descriptors, transitions, centroids), their stored form in SQLite, and the float
//! vectors of learner checkpoints.

/// Encodes floats as little-endian bytes.
///
/// One allocation of exactly `4 * values.len()` bytes, filled through exact 4-byte chunks
/// (about twice as fast as pushing each value's bytes).
pub fn f32s_to_bytes(values: &[f32]) -> Vec<u8> {
    let mut out = vec![0u8; values.len() * 4];
    for (chunk, v) in out.chunks_exact_mut(4).zip(values) {
        chunk.copy_from_slice(&v.to_le_bytes());
    }
    out
}

/// Appends the little-endian bytes of `values` to `out`.
pub fn extend_with_f32s(out: &mut Vec<u8>, values: &[f32]) {
    let start = out.len();
    out.resize(start + values.len() * 4, 0);
    for (chunk, v) in out[start..].chunks_exact_mut(4).zip(values) {
        chunk.copy_from_slice(&v.to_le_bytes());
    }
}

/// Decodes little-endian float bytes; `None` if the length is not a multiple of 4.
///
/// One allocation of exactly `bytes.len() / 4` floats (the exact-size chunk iterator lets
/// `collect` write in place, which measures faster than filling a zeroed buffer).
pub fn bytes_to_f32s(bytes: &[u8]) -> Option<Vec<f32>> {
    let (chunks, rest) = bytes.as_chunks::<4>();
    if !rest.is_empty() {
        return None;
    }
    Some(chunks.iter().map(|c| f32::from_le_bytes(*c)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_bit_exact() {
        let v = [0.0f32, -0.0, 1.5, f32::MIN_POSITIVE, f32::MAX, -3.25e-7];
        let back = bytes_to_f32s(&f32s_to_bytes(&v)).unwrap();
        assert_eq!(
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(bytes_to_f32s(&[0, 1, 2]).is_none());
        assert_eq!(bytes_to_f32s(&[]), Some(Vec::new()));
        assert!(f32s_to_bytes(&[]).is_empty());
        assert_eq!(f32s_to_bytes(&[1.0]), [0, 0, 0x80, 0x3f]);
        let nan = f32::from_bits(0x7fc0_1234);
        assert_eq!(
            bytes_to_f32s(&f32s_to_bytes(&[nan])).unwrap()[0].to_bits(),
            nan.to_bits()
        );
    }

    #[test]
    fn long_arrays_round_trip() {
        let v: Vec<f32> = (0..10_007).map(|i| (i as f32).sin() * 1e3).collect();
        let bytes = f32s_to_bytes(&v);
        assert_eq!(bytes.len(), v.len() * 4);
        assert_eq!(&bytes[4..8], &v[1].to_le_bytes());
        assert_eq!(bytes_to_f32s(&bytes).unwrap(), v);
    }

    #[test]
    fn appending_matches_encoding() {
        let v = [3.5f32, -1.0, 7e-3];
        let mut out = vec![9u8];
        extend_with_f32s(&mut out, &v);
        assert_eq!(out[0], 9);
        assert_eq!(&out[1..], &f32s_to_bytes(&v)[..]);
    }
}
