//! Genome layout, initialisation and forward pass of the MLP policy.
//!
//! A policy is a genome (a flat `Vec<f32>`) read through an [`MlpLayout`]: fully connected
//! layers `input -> hidden[0] -> ... -> output`, ReLU after every hidden layer and `tanh`
//! after the output layer, scaled to the action bounds.
//!
//! # Genome layout
//!
//! Layers are stored one after the other. Each layer with `n_in` inputs and `n_out` outputs
//! takes `n_in * n_out + n_out` values: first its weights row-major as `[n_in][n_out]`
//! (the weight from input `i` to output `o` sits at `i * n_out + o`, the layout of a Flax
//! `Dense` kernel), then its `n_out` biases. Layer `l` computes
//! `y[o] = b[o] + sum_i x[i] * w[i][o]`, the sum taken in increasing `i`.
//!
//! Transcendental functions come from `libm`, so that forward passes are bit-identical on
//! every machine.

use crate::rl::normal::Gaussian;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// How the weights of a fresh genome are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Weights `U(-sqrt(3 / fan_in), sqrt(3 / fan_in))`, biases zero (Flax `lecun_uniform`,
    /// as in QDax).
    #[default]
    LecunUniform,
    /// Every weight and bias `N(0, init_std)`.
    Normal,
}

/// Architecture and initialisation of the policy network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Widths of the hidden layers.
    #[serde(default = "default_hidden")]
    pub hidden: Vec<usize>,
    /// Initialisation scheme.
    #[serde(default)]
    pub init: Init,
    /// Standard deviation of [`Init::Normal`].
    #[serde(default = "default_init_std")]
    pub init_std: f32,
}

fn default_hidden() -> Vec<usize> {
    vec![16, 16]
}

fn default_init_std() -> f32 {
    1.0
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            hidden: default_hidden(),
            init: Init::default(),
            init_std: default_init_std(),
        }
    }
}

impl PolicyConfig {
    /// Checks the parameters that do not depend on the environment.
    pub fn validate(&self) -> Result<(), PolicyError> {
        if let Some(layer) = self.hidden.iter().position(|&w| w == 0) {
            return Err(PolicyError::EmptyHiddenLayer { layer });
        }
        if !(self.init_std.is_finite() && self.init_std >= 0.0) {
            return Err(PolicyError::InitStd {
                value: self.init_std,
            });
        }
        Ok(())
    }
}

/// Errors of policy construction and evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The network has no input.
    #[error("policy input dimension must be at least 1")]
    ZeroInput,
    /// The network has no output.
    #[error("policy output dimension must be at least 1")]
    ZeroOutput,
    /// A hidden layer has width zero.
    #[error("hidden layer {layer} has width 0")]
    EmptyHiddenLayer {
        /// Index of the layer among the hidden layers.
        layer: usize,
    },
    /// The number of parameters does not fit in memory.
    #[error("policy has too many parameters")]
    TooLarge,
    /// `init_std` is negative or not finite.
    #[error("init_std must be finite and non-negative, got {value}")]
    InitStd {
        /// The configured value.
        value: f32,
    },
    /// The action bounds do not match the output or are not ordered.
    #[error(
        "action bounds must have {output} finite entries each with low <= high (got {low} and {high} entries)"
    )]
    Bounds {
        /// Output dimension of the network.
        output: usize,
        /// Entries of the lower bound.
        low: usize,
        /// Entries of the upper bound.
        high: usize,
    },
    /// [`Policy::act`] was called before [`Policy::set_genome`].
    #[error("no genome was loaded into the policy")]
    NoGenome,
    /// The genome does not have [`MlpLayout::num_params`] values.
    #[error("genome has {got} values, the policy layout needs {expected}")]
    GenomeLength {
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The observation does not have [`MlpLayout::input`] values.
    #[error("observation has {got} values, the policy takes {expected}")]
    ObservationLength {
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The action buffer does not have [`MlpLayout::output`] values.
    #[error("action buffer has {got} values, the policy produces {expected}")]
    ActionLength {
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

/// Shape of a fully connected network; see the module documentation for the genome layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MlpLayout {
    /// Layer widths, input first, output last.
    widths: Vec<usize>,
    num_params: usize,
}

impl MlpLayout {
    /// A network `input -> hidden... -> output`.
    pub fn new(input: usize, hidden: &[usize], output: usize) -> Result<Self, PolicyError> {
        if input == 0 {
            return Err(PolicyError::ZeroInput);
        }
        if output == 0 {
            return Err(PolicyError::ZeroOutput);
        }
        if let Some(layer) = hidden.iter().position(|&w| w == 0) {
            return Err(PolicyError::EmptyHiddenLayer { layer });
        }
        let mut widths = Vec::with_capacity(hidden.len() + 2);
        widths.push(input);
        widths.extend_from_slice(hidden);
        widths.push(output);
        let mut num_params = 0usize;
        for pair in widths.windows(2) {
            let layer = pair[0]
                .checked_mul(pair[1])
                .and_then(|w| w.checked_add(pair[1]))
                .ok_or(PolicyError::TooLarge)?;
            num_params = num_params.checked_add(layer).ok_or(PolicyError::TooLarge)?;
        }
        // A genome is a Vec<f32>; keep its size in bytes representable.
        if num_params > isize::MAX as usize / std::mem::size_of::<f32>() {
            return Err(PolicyError::TooLarge);
        }
        Ok(Self { widths, num_params })
    }

    /// Length of a genome.
    pub fn num_params(&self) -> usize {
        self.num_params
    }

    /// Observation length.
    pub fn input(&self) -> usize {
        self.widths[0]
    }

    /// Action length.
    pub fn output(&self) -> usize {
        self.widths[self.widths.len() - 1]
    }

    /// Hidden layer widths.
    pub fn hidden(&self) -> &[usize] {
        &self.widths[1..self.widths.len() - 1]
    }

    /// `(n_in, n_out)` of every layer, input layer first.
    pub fn layers(&self) -> impl ExactSizeIterator<Item = (usize, usize)> + '_ {
        self.widths.windows(2).map(|p| (p[0], p[1]))
    }

    /// Largest width of any layer.
    fn max_width(&self) -> usize {
        self.widths.iter().copied().max().unwrap_or(0)
    }
}

/// Draws a fresh genome for `layout` according to `config.init`, in genome order.
pub fn init_genome(layout: &MlpLayout, config: &PolicyConfig, rng: &mut impl Rng) -> Vec<f32> {
    let mut genome = Vec::with_capacity(layout.num_params());
    match config.init {
        Init::LecunUniform => {
            for (n_in, n_out) in layout.layers() {
                let limit = (3.0f32 / n_in as f32).sqrt();
                genome.extend((0..n_in * n_out).map(|_| rng.random_range(-limit..limit)));
                genome.extend(std::iter::repeat_n(0.0f32, n_out));
            }
        }
        Init::Normal => {
            let std = config.init_std;
            let mut normal = Gaussian::new();
            genome.extend((0..layout.num_params()).map(|_| normal.sample(rng) as f32 * std));
        }
    }
    genome
}

/// Outputs computed together in the forward pass.
const TILE: usize = 8;

/// A layout bound to action bounds and to one genome at a time, with reusable buffers:
/// after [`Policy::set_genome`], [`Policy::act`] does not allocate.
///
/// `set_genome` repacks the weights so that every group of `TILE` outputs of a layer
/// reads its bias and weights as contiguous `[TILE]` rows (outputs past `n_out` padded
/// with zeros); the forward pass then accumulates `TILE` outputs at once in a fixed-size
/// array. Each output is still `b[o] + sum_i x[i] * w[i][o]` summed in increasing `i`.
#[derive(Debug, Clone)]
pub struct Policy {
    layout: MlpLayout,
    /// Centre of the action box, `(low + high) / 2`.
    mid: Vec<f32>,
    /// Half width of the action box, `(high - low) / 2`.
    half: Vec<f32>,
    /// Offset of each layer in `packed`.
    offsets: Vec<usize>,
    /// The loaded genome in tile order: per layer, per tile, the bias row then `n_in`
    /// weight rows of `TILE` values.
    packed: Vec<[f32; TILE]>,
    loaded: bool,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Policy {
    /// A policy whose outputs are mapped onto `[low, high]`.
    pub fn new(layout: MlpLayout, low: &[f32], high: &[f32]) -> Result<Self, PolicyError> {
        let output = layout.output();
        let bad = low.len() != output
            || high.len() != output
            || low
                .iter()
                .zip(high)
                .any(|(l, h)| !(l.is_finite() && h.is_finite() && l <= h));
        if bad {
            return Err(PolicyError::Bounds {
                output,
                low: low.len(),
                high: high.len(),
            });
        }
        let mid = low.iter().zip(high).map(|(l, h)| (l + h) / 2.0).collect();
        let half = low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect();
        let mut offsets = Vec::with_capacity(layout.widths.len() - 1);
        let mut rows = 0usize;
        for (n_in, n_out) in layout.layers() {
            offsets.push(rows);
            rows += n_out.div_ceil(TILE) * (n_in + 1);
        }
        let width = layout.max_width();
        Ok(Self {
            layout,
            mid,
            half,
            offsets,
            packed: vec![[0.0; TILE]; rows],
            loaded: false,
            a: vec![0.0; width],
            b: vec![0.0; width],
        })
    }

    /// The network shape.
    pub fn layout(&self) -> &MlpLayout {
        &self.layout
    }

    /// Per action coordinate, the range `(low, high)` of every action [`Policy::act`] can
    /// produce: `mid + half · t` for `t = −1` and `t = 1` in f32 (`half · ±1` is exact),
    /// as `act` computes it. `tanh` stays in `[−1, 1]` and f32 rounding is monotone, so
    /// non-NaN actions lie in this range, which for the box `[−1, 1]` (or any box
    /// symmetric about 0) is the box itself.
    pub fn action_range(&self) -> impl ExactSizeIterator<Item = (f32, f32)> + '_ {
        self.mid
            .iter()
            .zip(&self.half)
            .map(|(&m, &h)| (m - h, m + h))
    }

    /// Loads `genome` (laid out as in the module documentation) for the following
    /// [`Policy::act`] calls.
    pub fn set_genome(&mut self, genome: &[f32]) -> Result<(), PolicyError> {
        let expected = self.layout.num_params;
        if genome.len() != expected {
            return Err(PolicyError::GenomeLength {
                expected,
                got: genome.len(),
            });
        }
        let mut offset = 0;
        for ((n_in, n_out), &start) in self.layout.layers().zip(&self.offsets) {
            let weights = &genome[offset..offset + n_in * n_out];
            let biases = &genome[offset + n_in * n_out..offset + n_in * n_out + n_out];
            offset += n_in * n_out + n_out;
            for tile in 0..n_out.div_ceil(TILE) {
                let c0 = tile * TILE;
                let cols = TILE.min(n_out - c0);
                let rows = &mut self.packed[start + tile * (n_in + 1)..][..n_in + 1];
                rows[0] = [0.0; TILE];
                rows[0][..cols].copy_from_slice(&biases[c0..c0 + cols]);
                for (i, row) in rows[1..].iter_mut().enumerate() {
                    *row = [0.0; TILE];
                    row[..cols].copy_from_slice(&weights[i * n_out + c0..i * n_out + c0 + cols]);
                }
            }
        }
        self.loaded = true;
        Ok(())
    }

    /// Computes the action of the loaded genome at `obs` into `action`.
    ///
    /// The output layer's `tanh` value `t` is mapped to `mid + half * t` with
    /// `mid = (low + high) / 2` and `half = (high - low) / 2`, which equals
    /// `low + (t + 1) / 2 * (high - low)` and is exactly `t` for the box `[-1, 1]`.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), PolicyError> {
        if !self.loaded {
            return Err(PolicyError::NoGenome);
        }
        let layout = &self.layout;
        if obs.len() != layout.input() {
            return Err(PolicyError::ObservationLength {
                expected: layout.input(),
                got: obs.len(),
            });
        }
        if action.len() != layout.output() {
            return Err(PolicyError::ActionLength {
                expected: layout.output(),
                got: action.len(),
            });
        }
        let last = layout.widths.len() - 2;
        // `a` holds the input of the current layer (after the first), `b` receives its output.
        for (l, ((n_in, n_out), &start)) in layout.layers().zip(&self.offsets).enumerate() {
            let input: &[f32] = if l == 0 { obs } else { &self.a[..n_in] };
            let out = &mut self.b[..n_out];
            for (tile, out) in out.chunks_mut(TILE).enumerate() {
                let rows = &self.packed[start + tile * (n_in + 1)..][..n_in + 1];
                let mut acc = rows[0];
                for (&xi, w) in input.iter().zip(&rows[1..]) {
                    for j in 0..TILE {
                        acc[j] += xi * w[j];
                    }
                }
                out.copy_from_slice(&acc[..out.len()]);
            }
            if l == last {
                let outputs = action
                    .iter_mut()
                    .zip(out.iter())
                    .zip(&self.mid)
                    .zip(&self.half);
                for (((y, &z), &m), &h) in outputs {
                    *y = m + h * libm::tanhf(z);
                }
            } else {
                for z in out.iter_mut() {
                    *z = relu(*z);
                }
                std::mem::swap(&mut self.a, &mut self.b);
            }
        }
        Ok(())
    }
}

/// ReLU; maps NaN to 0.
#[inline]
fn relu(z: f32) -> f32 {
    if z > 0.0 { z } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed;

    #[test]
    fn layout_counts_parameters() {
        let l = MlpLayout::new(2, &[16, 16], 2).unwrap();
        assert_eq!(l.num_params(), 2 * 16 + 16 + 16 * 16 + 16 + 16 * 2 + 2);
        assert_eq!(
            (l.input(), l.output(), l.hidden()),
            (2, 2, &[16usize, 16][..])
        );
        assert_eq!(MlpLayout::new(3, &[], 1).unwrap().num_params(), 4);
        assert_eq!(MlpLayout::new(0, &[4], 1), Err(PolicyError::ZeroInput));
        assert_eq!(MlpLayout::new(1, &[4], 0), Err(PolicyError::ZeroOutput));
        assert_eq!(
            MlpLayout::new(1, &[4, 0], 1),
            Err(PolicyError::EmptyHiddenLayer { layer: 1 })
        );
        assert_eq!(
            MlpLayout::new(usize::MAX, &[2], 1),
            Err(PolicyError::TooLarge)
        );
    }

    #[test]
    fn forward_matches_hand_computation() {
        // 2 -> 2 (ReLU) -> 1 (tanh), output box [0, 4].
        let layout = MlpLayout::new(2, &[2], 1).unwrap();
        #[rustfmt::skip]
        let genome = vec![
            // w1 [in][out]: from x0 to (h0, h1), from x1 to (h0, h1)
            1.0, -1.0,
            0.5, 2.0,
            // b1
            0.1, -0.2,
            // w2 [in][out]
            0.3,
            -0.7,
            // b2
            0.05,
        ];
        let mut p = Policy::new(layout, &[0.0], &[4.0]).unwrap();
        let obs = [0.4f32, -0.6];
        let mut a = [0.0f32];
        assert_eq!(p.act(&obs, &mut a), Err(PolicyError::NoGenome));
        p.set_genome(&genome).unwrap();
        p.act(&obs, &mut a).unwrap();
        let h0 = (0.1f32 + 0.4 * 1.0 + -0.6 * 0.5).max(0.0);
        let h1 = (-0.2f32 - 0.4 + -0.6 * 2.0).max(0.0);
        assert_eq!(h1, 0.0);
        let z = 0.05f32 + h0 * 0.3 + h1 * -0.7;
        let expected = 2.0 + 2.0 * libm::tanhf(z);
        assert!((a[0] - expected).abs() < 1e-6, "{} vs {}", a[0], expected);
        let alt = 0.0 + (libm::tanhf(z) + 1.0) / 2.0 * 4.0;
        assert!((a[0] - alt).abs() < 1e-6);
    }

    #[test]
    fn unit_box_output_is_exactly_tanh() {
        let layout = MlpLayout::new(1, &[], 1).unwrap();
        let mut p = Policy::new(layout, &[-1.0], &[1.0]).unwrap();
        let mut a = [0.0f32];
        p.set_genome(&[0.7, 0.1]).unwrap();
        p.act(&[0.3], &mut a).unwrap();
        assert_eq!(a[0], libm::tanhf(0.1 + 0.3 * 0.7));
    }

    #[test]
    fn act_rejects_wrong_lengths() {
        let layout = MlpLayout::new(2, &[3], 2).unwrap();
        let n = layout.num_params();
        let mut p = Policy::new(layout, &[-1.0; 2], &[1.0; 2]).unwrap();
        let mut a = [0.0f32; 2];
        assert_eq!(
            p.set_genome(&vec![0.0; n + 1]),
            Err(PolicyError::GenomeLength {
                expected: n,
                got: n + 1
            })
        );
        p.set_genome(&vec![0.0; n]).unwrap();
        assert!(matches!(
            p.act(&[0.0; 3], &mut a),
            Err(PolicyError::ObservationLength { .. })
        ));
        assert!(matches!(
            p.act(&[0.0; 2], &mut [0.0; 1]),
            Err(PolicyError::ActionLength { .. })
        ));
        let layout = MlpLayout::new(2, &[3], 2).unwrap();
        assert!(Policy::new(layout.clone(), &[-1.0], &[1.0; 2]).is_err());
        assert!(Policy::new(layout, &[1.0, -1.0], &[-1.0, 1.0]).is_err());
    }

    /// The forward pass written out from the documented genome layout.
    fn reference_forward(layout: &MlpLayout, genome: &[f32], obs: &[f32]) -> Vec<f32> {
        let mut x = obs.to_vec();
        let mut offset = 0;
        let layers = layout.layers().len();
        for (l, (n_in, n_out)) in layout.layers().enumerate() {
            let mut y = vec![0.0f32; n_out];
            for (o, y) in y.iter_mut().enumerate() {
                let mut acc = genome[offset + n_in * n_out + o];
                for (i, &xi) in x.iter().enumerate() {
                    acc += xi * genome[offset + i * n_out + o];
                }
                *y = if l + 1 == layers {
                    libm::tanhf(acc)
                } else {
                    acc.max(0.0)
                };
            }
            offset += n_in * n_out + n_out;
            x = y;
        }
        x
    }

    #[test]
    fn tiled_forward_equals_reference_bit_for_bit() {
        for hidden in [vec![], vec![16, 16], vec![19, 8, 17], vec![1], vec![33]] {
            let layout = MlpLayout::new(5, &hidden, 3).unwrap();
            let config = PolicyConfig {
                init: Init::Normal,
                init_std: 0.7,
                ..Default::default()
            };
            let mut p = Policy::new(layout.clone(), &[-1.0; 3], &[1.0; 3]).unwrap();
            let mut rng = seed::rng(hidden.len() as u64);
            let mut a = [0.0f32; 3];
            for g in 0..3 {
                let genome = init_genome(&layout, &config, &mut seed::rng(g));
                p.set_genome(&genome).unwrap();
                for _ in 0..10 {
                    let obs: Vec<f32> = (0..5).map(|_| rng.random_range(-2.0f32..2.0)).collect();
                    p.act(&obs, &mut a).unwrap();
                    let want = reference_forward(&layout, &genome, &obs);
                    assert_eq!(
                        a.map(f32::to_bits).to_vec(),
                        want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                    );
                }
            }
        }
    }

    #[test]
    fn lecun_uniform_ranges_and_zero_biases() {
        let layout = MlpLayout::new(4, &[16, 8], 2).unwrap();
        let mut rng = seed::rng(1);
        let g = init_genome(&layout, &PolicyConfig::default(), &mut rng);
        assert_eq!(g.len(), layout.num_params());
        let mut offset = 0;
        for (n_in, n_out) in layout.layers() {
            let limit = (3.0f32 / n_in as f32).sqrt();
            let w = &g[offset..offset + n_in * n_out];
            assert!(w.iter().all(|v| v.abs() <= limit));
            // The draws fill the range, not just a corner of it.
            let max = w.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(
                max > 0.6 * limit,
                "layer ({n_in},{n_out}) max {max} limit {limit}"
            );
            assert!(
                g[offset + n_in * n_out..offset + n_in * n_out + n_out]
                    .iter()
                    .all(|&b| b == 0.0)
            );
            offset += n_in * n_out + n_out;
        }
        let again = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(1));
        assert_eq!(g, again);
    }

    #[test]
    fn normal_init_has_the_configured_spread() {
        let layout = MlpLayout::new(8, &[64, 64], 8).unwrap();
        let config = PolicyConfig {
            init: Init::Normal,
            init_std: 0.5,
            ..Default::default()
        };
        let g = init_genome(&layout, &config, &mut seed::rng(3));
        let n = g.len() as f64;
        let mean = g.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = g
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var.sqrt() - 0.5).abs() < 0.02, "std {}", var.sqrt());
        assert!(g.iter().all(|&v| v != 0.0));
    }

    #[test]
    fn config_serde_and_validation() {
        let c: PolicyConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c, PolicyConfig::default());
        let c: PolicyConfig =
            serde_json::from_str(r#"{"hidden":[8],"init":"normal","init_std":0.1}"#).unwrap();
        assert_eq!(c.init, Init::Normal);
        assert!(serde_json::from_str::<PolicyConfig>(r#"{"hiden":[8]}"#).is_err());
        assert!(
            PolicyConfig {
                init_std: -1.0,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            PolicyConfig {
                hidden: vec![0],
                ..Default::default()
            }
            .validate()
            .is_err()
        );
        assert!(PolicyConfig::default().validate().is_ok());
    }
}
