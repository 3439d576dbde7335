//! The Adam optimiser (Kingma & Ba), as optax and PyTorch implement it.

use crate::kernels::dispatch::{Isa, multiversion};
use serde::{Deserialize, Serialize};

/// First-moment decay.
const BETA1: f64 = 0.9;
/// Second-moment decay.
const BETA2: f64 = 0.999;
/// Denominator offset.
const EPS: f32 = 1e-8;
/// Gradient components below this magnitude, `2^-58`, count as zero (their square would
/// fall below the normal range).
const TINY_GRAD: f32 = f32::from_bits((127 - 58) << 23);
/// Moments below this magnitude, `2^-100`, are flushed to zero.
const TINY_MOMENT: f32 = f32::from_bits((127 - 100) << 23);

/// Adam's state for one parameter vector: the moment estimates and the bias-correction
/// powers `beta1^t`, `beta2^t` (kept as running products, so they are the same on every
/// machine).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// Steps taken.
    pub t: u64,
    /// `beta1^t`.
    pub beta1_pow: f64,
    /// `beta2^t`.
    pub beta2_pow: f64,
    /// First moments, one per parameter.
    pub m: Vec<f32>,
    /// Second moments, one per parameter.
    pub v: Vec<f32>,
}

/// Adam with learning rate `lr`, `beta1 = 0.9`, `beta2 = 0.999`, `eps = 1e-8`.
///
/// A step is `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
/// `p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`, in `f32` per element,
/// with the same separately rounded operations in the same order for every element
/// (bit-identical on every machine and SIMD width).
///
/// Values that would leave the normal `f32` range are flushed to zero, deterministically:
/// a gradient component below `2^-58` in magnitude counts as zero, and a moment that
/// falls below `2^-100` is reset to zero. Otherwise moments of parameters whose gradient
/// has vanished decay through the subnormal range over thousands of steps, and every
/// vector instruction touching a subnormal costs a microcode assist (~100 cycles on
/// x86). The flush moves a parameter by less than `lr * 2^-58 / eps` (`3.5e-13` for
/// `lr = 1e-3`) per step; in the normal range the update is exactly the formula above.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    lr: f32,
    state: AdamState,
}

impl Adam {
    /// A fresh optimiser for `n` parameters.
    pub fn new(n: usize, lr: f32) -> Self {
        Self {
            lr,
            state: AdamState::new(n),
        }
    }

    /// An optimiser continuing from `state`.
    pub fn from_state(state: AdamState, lr: f32) -> Self {
        Self { lr, state }
    }

    /// The state (for checkpoints).
    pub fn state(&self) -> &AdamState {
        &self.state
    }

    /// Forgets all moments: the next step is a first step again.
    pub fn reset(&mut self) {
        let s = &mut self.state;
        s.t = 0;
        s.beta1_pow = 1.0;
        s.beta2_pow = 1.0;
        s.m.fill(0.0);
        s.v.fill(0.0);
    }

    /// One step of `params` along `grad` (see [`AdamState::step`]).
    ///
    /// # Panics
    /// If `params` or `grad` do not have the optimiser's length.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        self.state.step(self.lr, params, grad);
    }
}

impl AdamState {
    /// The state of a fresh optimiser for `n` parameters.
    pub fn new(n: usize) -> Self {
        Self {
            t: 0,
            beta1_pow: 1.0,
            beta2_pow: 1.0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// One Adam step of `params` along `grad` with learning rate `lr`.
    ///
    /// # Panics
    /// If `params` or `grad` do not have the state's length.
    pub fn step(&mut self, lr: f32, params: &mut [f32], grad: &[f32]) {
        self.step_with(Isa::detect(), lr, params, grad);
    }

    /// [`AdamState::step`] with the kernel of `isa`.
    fn step_with(&mut self, isa: Isa, lr: f32, params: &mut [f32], grad: &[f32]) {
        let s = self;
        assert_eq!(params.len(), s.m.len(), "adam: parameter count changed");
        assert_eq!(grad.len(), s.m.len(), "adam: gradient of another shape");
        s.t += 1;
        s.beta1_pow *= BETA1;
        s.beta2_pow *= BETA2;
        let (c1, c2) = ((1.0 - s.beta1_pow) as f32, (1.0 - s.beta2_pow) as f32);
        adam_kernel(isa, lr, c1, c2, params, grad, &mut s.m, &mut s.v);
    }
}

multiversion! {
    /// The element-wise update; every element runs the same separately rounded `f32`
    /// operations in the same order, so SIMD width does not change the bits.
    fn adam_kernel(
        lr: f32,
        c1: f32,
        c2: f32,
        params: &mut [f32],
        grad: &[f32],
        m: &mut [f32],
        v: &mut [f32],
    ) {
        all => {
            let (b1, b2) = (BETA1 as f32, BETA2 as f32);
            let n = params.len();
            let (grad, m, v) = (&grad[..n], &mut m[..n], &mut v[..n]);
            for i in 0..n {
                let g = grad[i];
                let g = if g.abs() < TINY_GRAD { 0.0 } else { g };
                let mi = b1 * m[i] + (1.0 - b1) * g;
                let vi = b2 * v[i] + (1.0 - b2) * g * g;
                let mi = if mi.abs() < TINY_MOMENT { 0.0 } else { mi };
                let vi = if vi < TINY_MOMENT { 0.0 } else { vi };
                m[i] = mi;
                v[i] = vi;
                let m_hat = mi / c1;
                let v_hat = vi / c2;
                params[i] -= lr * m_hat / (v_hat.sqrt() + EPS);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// The update rule as documented, one element at a time, without any flushing.
    /// `want` holds the parameters and the two moments; `t` is the step number.
    fn plain_step(lr: f32, t: i32, g: &[f32], want: &mut (Vec<f32>, Vec<f32>, Vec<f32>)) {
        let (p, m, v) = want;
        let (c1, c2) = ((1.0 - BETA1.powi(t)) as f32, (1.0 - BETA2.powi(t)) as f32);
        let (b1, b2) = (BETA1 as f32, BETA2 as f32);
        for i in 0..p.len() {
            m[i] = b1 * m[i] + (1.0 - b1) * g[i];
            v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
            let m_hat = m[i] / c1;
            let v_hat = v[i] / c2;
            p[i] -= lr * m_hat / (v_hat.sqrt() + EPS);
        }
    }

    /// In the normal range: exactly the plain formula, on every SIMD level.
    #[test]
    fn normal_range_steps_are_the_plain_formula_on_every_level() {
        let mut rng = crate::seed::rng(21);
        let n = 1001;
        let p0: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut want = (p0.clone(), vec![0.0f32; n], vec![0.0f32; n]);
        let mut adams: Vec<(Isa, Vec<f32>, AdamState)> = Isa::available()
            .into_iter()
            .map(|isa| (isa, p0.clone(), AdamState::new(n)))
            .collect();
        for t in 1..=50 {
            let g: Vec<f32> = (0..n)
                .map(|_| {
                    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    sign * rng.random_range(0.5f32..1.0) * 10f32.powi(rng.random_range(-12..2))
                })
                .collect();
            plain_step(1e-3, t, &g, &mut want);
            for (isa, p, s) in &mut adams {
                s.step_with(*isa, 1e-3, p, &g);
            }
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (isa, p, s) in &adams {
            assert_eq!(bits(p), bits(&want.0), "{isa:?} parameters");
            assert_eq!(bits(&s.m), bits(&want.1), "{isa:?} first moments");
            assert_eq!(bits(&s.v), bits(&want.2), "{isa:?} second moments");
        }
    }

    /// Vanishing gradients leave no subnormal moments behind, and tiny ones do not move
    /// the parameters.
    #[test]
    fn tiny_values_are_flushed_to_zero() {
        let mut adam = Adam::new(3, 1e-3);
        let mut p = vec![0.5f32, -0.25, 1.0];
        adam.step(&mut p, &[1e-3, -1e-3, 1e-20]);
        assert_eq!(adam.state().m[2], 0.0);
        assert_eq!(adam.state().v[2], 0.0);
        assert_eq!(p[2], 1.0);
        for _ in 0..5000 {
            adam.step(&mut p, &[0.0, 0.0, f32::from_bits(1)]);
            for x in adam.state().m.iter().chain(&adam.state().v) {
                assert!(!x.is_subnormal(), "subnormal moment {x:e}");
            }
        }
        // The decayed moments reached zero.
        assert!(adam.state().m.iter().all(|&x| x == 0.0));
        assert!(adam.state().v.iter().all(|&x| x == 0.0 || x >= TINY_MOMENT));
    }

    /// Adam's first step moves every parameter by `lr` against the gradient's sign.
    #[test]
    fn first_step_is_lr_times_sign() {
        let mut adam = Adam::new(3, 0.01);
        let mut p = vec![1.0f32, 1.0, 1.0];
        adam.step(&mut p, &[2.0, -0.5, 0.0]);
        assert!((p[0] - 0.99).abs() < 1e-6);
        assert!((p[1] - 1.01).abs() < 1e-6);
        assert_eq!(p[2], 1.0);
    }

    /// Against a direct f64 transcription of the update rule.
    #[test]
    fn matches_reference_over_many_steps() {
        let lr = 1e-3f64;
        let mut adam = Adam::new(2, lr as f32);
        let mut p = vec![0.3f32, -0.7];
        let (mut pr, mut m, mut v) = ([0.3f64, -0.7], [0.0f64; 2], [0.0f64; 2]);
        for t in 1..=200 {
            let g: Vec<f32> = p.iter().map(|x| 2.0 * x - 0.1).collect();
            let gr: Vec<f64> = pr.iter().map(|x| 2.0 * x - 0.1).collect();
            adam.step(&mut p, &g);
            for i in 0..2 {
                m[i] = 0.9 * m[i] + 0.1 * gr[i];
                v[i] = 0.999 * v[i] + 0.001 * gr[i] * gr[i];
                let mh = m[i] / (1.0 - 0.9f64.powi(t));
                let vh = v[i] / (1.0 - 0.999f64.powi(t));
                pr[i] -= lr * mh / (vh.sqrt() + 1e-8);
            }
        }
        for i in 0..2 {
            assert!((f64::from(p[i]) - pr[i]).abs() < 1e-5, "{p:?} vs {pr:?}");
        }
        assert_eq!(adam.state().t, 200);
        adam.reset();
        assert_eq!(adam.state().t, 0);
        assert!(adam.state().m.iter().all(|&x| x == 0.0));
    }
}
