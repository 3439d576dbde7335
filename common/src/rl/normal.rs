//! Portable standard normal draws: the Marsaglia polar method on `f64` uniforms with
//! `libm`'s logarithm and square root, so the same generator state gives the same
//! numbers on every machine (the platform's `ln`/`exp` may differ in the last bit).

use rand::Rng;

/// A standard normal sampler. Normals are produced in pairs; the second of a pair is
/// returned by the next call.
#[derive(Debug, Clone, Default)]
pub struct Gaussian {
    spare: Option<f64>,
}

impl Gaussian {
    /// A sampler with no pending draw.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next N(0, 1) draw.
    pub fn sample(&mut self, rng: &mut impl Rng) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = 2.0 * rng.random::<f64>() - 1.0;
            let v = 2.0 * rng.random::<f64>() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let f = libm::sqrt(-2.0 * libm::log(s) / s);
                self.spare = Some(v * f);
                return u * f;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_are_standard() {
        let mut rng = crate::seed::rng(5);
        let mut g = Gaussian::new();
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let z = g.sample(&mut rng);
            sum += z;
            sq += z * z;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }
}
