//! Conversions between record fields and SQLite values, checked in both directions.
//!
//! Encoding failures are [`StoreError::Invalid`] (nothing is written); decoding failures are
//! reported as a [`Corruption`] that the store turns into [`StoreError::Corrupt`] with its path.

use super::error::StoreError;
use super::records::Blob2d;

/// Description of malformed data read from the database.
#[derive(Debug)]
pub(crate) struct Corruption(pub String);

fn invalid(what: String) -> StoreError {
    StoreError::Invalid { what }
}

/// A `u64` that must fit in SQLite's signed 64-bit INTEGER.
pub(crate) fn u64_to_i64(value: u64, what: &str) -> Result<i64, StoreError> {
    i64::try_from(value)
        .map_err(|_| invalid(format!("{what} {value} does not fit in a SQLite INTEGER")))
}

/// Reads back a value written by [`u64_to_i64`].
pub(crate) fn i64_to_u64(value: i64, what: &str) -> Result<u64, Corruption> {
    u64::try_from(value).map_err(|_| Corruption(format!("{what} is negative ({value})")))
}

/// Seeds use the full `u64` range: stored as the `i64` with the same bits.
pub(crate) fn seed_to_i64(seed: u64) -> i64 {
    seed.cast_signed()
}

/// Inverse of [`seed_to_i64`].
pub(crate) fn seed_from_i64(stored: i64) -> u64 {
    stored.cast_unsigned()
}

/// SQLite turns NaN into NULL, so NaN is refused rather than silently lost.
pub(crate) fn check_not_nan(value: f64, what: &str) -> Result<f64, StoreError> {
    if value.is_nan() {
        Err(invalid(format!("{what} is NaN, which SQLite cannot store")))
    } else {
        Ok(value)
    }
}

/// An `f64` column that was written from an `f32`.
pub(crate) fn f64_to_f32(value: f64, what: &str) -> Result<f32, Corruption> {
    #[allow(clippy::cast_possible_truncation)]
    let narrow = value as f32;
    if f64::from(narrow).to_bits() == value.to_bits() {
        Ok(narrow)
    } else {
        Err(Corruption(format!("{what} {value} is not an f32 value")))
    }
}

pub(crate) fn bool_to_i64(value: bool) -> i64 {
    i64::from(value)
}

pub(crate) fn i64_to_bool(value: i64, what: &str) -> Result<bool, Corruption> {
    match value {
        0 => Ok(false),
        1 => Ok(true),
        other => Err(Corruption(format!("{what} is {other}, expected 0 or 1"))),
    }
}

pub(crate) use elites_common::codec::f32s_to_bytes;

/// Stored little-endian `f32` bytes; the length must be a multiple of 4.
pub(crate) fn bytes_to_f32s(bytes: &[u8], what: &str) -> Result<Vec<f32>, Corruption> {
    elites_common::codec::bytes_to_f32s(bytes).ok_or_else(|| {
        Corruption(format!(
            "{what} has {} bytes, not a multiple of 4",
            bytes.len()
        ))
    })
}

/// Validates a matrix before it is written; returns its row count.
pub(crate) fn check_blob2d(blob: &Blob2d, what: &str) -> Result<usize, StoreError> {
    if blob.dim == 0 {
        return Err(invalid(format!("{what} has dimension 0")));
    }
    if !blob.data.len().is_multiple_of(blob.dim) {
        return Err(invalid(format!(
            "{what} has {} values, not a multiple of its dimension {}",
            blob.data.len(),
            blob.dim
        )));
    }
    Ok(blob.data.len() / blob.dim)
}

/// Reads a matrix back; `dim` must be positive and divide the number of values.
pub(crate) fn decode_blob2d(dim: i64, bytes: &[u8], what: &str) -> Result<Blob2d, Corruption> {
    let dim = usize::try_from(dim)
        .ok()
        .filter(|d| *d > 0)
        .ok_or_else(|| Corruption(format!("{what} has dimension {dim}")))?;
    let data = bytes_to_f32s(bytes, what)?;
    if !data.len().is_multiple_of(dim) {
        return Err(Corruption(format!(
            "{what} has {} values, not a multiple of its dimension {dim}",
            data.len()
        )));
    }
    Ok(Blob2d { dim, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_round_trip_over_the_full_range() {
        for seed in [0, 1, i64::MAX as u64, i64::MAX as u64 + 1, u64::MAX] {
            assert_eq!(seed_from_i64(seed_to_i64(seed)), seed);
        }
    }

    #[test]
    fn f32_bytes_round_trip_bitwise() {
        let values = [0.0, -0.0, 1.5, f32::MIN_POSITIVE, f32::INFINITY, f32::NAN];
        let back = bytes_to_f32s(&f32s_to_bytes(&values), "x").unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&values));
        assert!(bytes_to_f32s(&[0, 0, 0], "x").is_err());
    }

    #[test]
    fn out_of_range_values_are_refused() {
        assert!(u64_to_i64(u64::MAX, "generation").is_err());
        assert!(i64_to_u64(-1, "generation").is_err());
        assert!(check_not_nan(f64::NAN, "coverage").is_err());
        assert!(f64_to_f32(0.1, "fitness").is_err());
        assert_eq!(
            f64_to_f32(-0.0, "fitness").unwrap().to_bits(),
            (-0.0f32).to_bits()
        );
    }
}
