//! Neural-network kernels for the learner: batched MLP forward and backward passes,
//! Adam, and soft target updates.
//!
//! Parameters are one flat `f32` vector in the genome layout of [`crate::rl::policy`]: per
//! layer, the weights `[n_in][n_out]` row-major, then the `n_out` biases. A policy genome
//! is therefore directly the parameter vector of the actor network, and an improved actor
//! is directly an offspring genome.
//!
//! The passes are written on [`crate::kernels::linalg::product`]: a batch of `b` rows through a
//! layer is one `b x n_in x n_out` product, its backward pass two more. Buffers live in a
//! [`Cache`] that is sized once, so steady-state passes do not allocate. Every kernel
//! (products, `tanh`, Adam, soft updates) computes each element with the same sequence
//! of separately rounded `f32`/`f64` operations whatever SIMD level the CPU has, so the
//! learner's results are bit-identical across machines.

mod adam;
mod mlp;

use crate::kernels::dispatch::{Isa, multiversion};

pub use adam::{Adam, AdamState};
pub use mlp::{Cache, Mlp, Output};

/// Soft target update `target <- (1 - tau) * target + tau * source`, element-wise.
///
/// # Panics
/// If the slices differ in length.
pub fn soft_update(target: &mut [f32], source: &[f32], tau: f32) {
    assert_eq!(
        target.len(),
        source.len(),
        "soft update of different shapes"
    );
    soft_update_kernel(Isa::detect(), target, source, tau);
}

multiversion! {
    fn soft_update_kernel(target: &mut [f32], source: &[f32], tau: f32) {
        all => {
            let keep = 1.0 - tau;
            for (t, &s) in target.iter_mut().zip(source) {
                *t = keep * *t + tau * s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_update_interpolates() {
        let mut t = vec![1.0f32, -2.0, 0.0];
        soft_update(&mut t, &[3.0, 2.0, 1.0], 0.25);
        assert_eq!(t, vec![0.75 + 0.75, -1.5 + 0.5, 0.25]);
        let mut same = vec![0.5f32; 3];
        soft_update(&mut same, &[9.0; 3], 0.0);
        assert_eq!(same, vec![0.5; 3]);
    }

    #[test]
    fn soft_update_agrees_on_every_level() {
        use rand::Rng;
        let mut rng = crate::seed::rng(5);
        let t0: Vec<f32> = (0..777).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s: Vec<f32> = (0..777).map(|_| rng.random_range(-1.0..1.0)).collect();
        let want: Vec<u32> = t0
            .iter()
            .zip(&s)
            .map(|(&t, &s)| ((1.0 - 0.005f32) * t + 0.005 * s).to_bits())
            .collect();
        for isa in Isa::available() {
            let mut t = t0.clone();
            soft_update_kernel(isa, &mut t, &s, 0.005);
            assert_eq!(
                t.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                want,
                "{isa:?}"
            );
        }
    }
}
