//! A batched multi-layer perceptron: ReLU hidden layers, `tanh` or linear output.
//!
//! Every product runs on [`crate::kernels::linalg::product`] (machine-independent results):
//!
//! - forward, per layer: `Y = X W + b` (bias as the initial value, ReLU fused into the
//!   stores);
//! - backward, per layer: `dW = X^T D` with `db` as the same product's column sums (or,
//!   for narrow outputs, `dW^T = D^T X` and separate column sums), and `dX = D W^T` with
//!   `W^T` packed once per call and the ReLU gradient of the layer below fused in as a
//!   mask.
//!
//! Activations and back-propagated gradients are kept with their rows padded to a
//! multiple of [`NR`] columns, so that every product is computed over whole tiles and
//! read without repacking; the padding columns of hidden activations are zero, those of
//! gradients may hold anything (the kernels never let one lane reach another). Only the
//! weights of layers whose width is not a multiple of `NR` (and the transposed weights)
//! are copied into zero-padded scratch, and the outputs, input gradients and narrow
//! weight gradients are compacted at the end.

use crate::kernels::elementwise;
use crate::kernels::gemm::Op;
use crate::kernels::linalg::{self, NR, Product, padded};
use crate::rl::policy::MlpLayout;

/// The output layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `tanh`, for actors (actions in `[-1, 1]`).
    Tanh,
    /// The identity, for critics.
    Linear,
}

/// Shapes of an MLP and where each layer's weights and biases sit in the flat
/// parameter vector (the genome layout of [`crate::rl::policy`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    layout: MlpLayout,
    output: Output,
    /// Per layer: `(n_in, n_out, offset of the weights)`; the biases follow the weights.
    layers: Vec<(usize, usize, usize)>,
}

/// Activations and gradient scratch of one network for batches of up to
/// `capacity` rows; reused across calls.
#[derive(Debug, Clone, Default)]
pub struct Cache {
    batch: usize,
    capacity: usize,
    /// The widths (input, hidden.., output) the buffers are sized for.
    widths: Vec<usize>,
    /// The last input, `batch x input_dim` (read transposed by the weight gradient of
    /// the first layer).
    input: Vec<f32>,
    /// `acts[l]`: the activated output of layer `l`, rows padded to `padded(n_out)`
    /// (the padding columns are zero for hidden layers).
    acts: Vec<Vec<f32>>,
    /// The outputs, `batch x output_dim` (when that is not a multiple of `NR`; otherwise
    /// the last `acts` is the output).
    out: Vec<f32>,
    /// dL/dz of the current layer, rows padded.
    delta: Vec<f32>,
    /// dL/dx of the current layer (the next `delta`), rows padded.
    back: Vec<f32>,
    /// Zero-padded (or transposed) weights of one layer.
    pack: Vec<f32>,
    /// Zero-padded biases of one layer.
    bias: Vec<f32>,
    /// A padded weight gradient before it is copied into the genome layout.
    grad: Vec<f32>,
    /// `Some(h)` after [`Mlp::forward_split`] with a head of `h` inputs.
    split: Option<usize>,
}

/// The input of the first layer: the whole input, or its pre-activation from a head of
/// the inputs (computed once by [`Mlp::head`]) and the remaining inputs.
#[derive(Clone, Copy)]
enum First<'a> {
    Whole(&'a [f32]),
    Split {
        pre: &'a [f32],
        tail: &'a [f32],
        head: usize,
    },
}

impl Mlp {
    /// The network of `layout` with the given output activation.
    pub fn new(layout: MlpLayout, output: Output) -> Self {
        let mut layers = Vec::new();
        let mut offset = 0;
        for (n_in, n_out) in layout.layers() {
            layers.push((n_in, n_out, offset));
            offset += n_in * n_out + n_out;
        }
        Self {
            layout,
            output,
            layers,
        }
    }

    /// The shape.
    pub fn layout(&self) -> &MlpLayout {
        &self.layout
    }

    /// Length of the parameter vector.
    pub fn num_params(&self) -> usize {
        self.layout.num_params()
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.layout.input()
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layout.output()
    }

    /// A cache for batches of up to `capacity` rows.
    pub fn cache(&self, capacity: usize) -> Cache {
        let mut cache = Cache::default();
        self.reserve(&mut cache, capacity);
        cache
    }

    /// The widths input, hidden.., output.
    fn widths(&self) -> impl Iterator<Item = usize> + '_ {
        std::iter::once(self.input_dim()).chain(self.layers.iter().map(|&(_, o, _)| o))
    }

    fn reserve(&self, cache: &mut Cache, capacity: usize) {
        if cache.capacity >= capacity && cache.widths.iter().copied().eq(self.widths()) {
            return;
        }
        let capacity = capacity.max(cache.capacity);
        let widest = self.widths().map(padded).max().unwrap_or(0);
        let per_layer = self
            .layers
            .iter()
            .map(|&(i, o, _)| ((i + 1) * padded(o)).max(o * padded(i)))
            .max()
            .unwrap_or(0);
        cache.capacity = capacity;
        cache.widths = self.widths().collect();
        cache.input = vec![0.0; self.input_dim() * capacity];
        cache.acts = self
            .layers
            .iter()
            .map(|&(_, o, _)| vec![0.0; padded(o) * capacity])
            .collect();
        cache.out = vec![0.0; self.output_dim() * capacity];
        cache.delta = vec![0.0; widest * capacity];
        cache.back = vec![0.0; widest * capacity];
        cache.pack = vec![0.0; per_layer];
        cache.bias = vec![0.0; widest];
        cache.grad = vec![0.0; per_layer];
    }

    /// Forward pass of `batch` rows of `input` (`batch x input_dim`, row-major) through
    /// the network with parameters `params`; returns the `batch x output_dim` outputs
    /// and keeps the activations in `cache` for [`Mlp::backward`].
    ///
    /// # Panics
    /// If `params` or `input` do not have the network's shape.
    pub fn forward<'c>(
        &self,
        params: &[f32],
        input: &[f32],
        batch: usize,
        cache: &'c mut Cache,
    ) -> &'c [f32] {
        assert_eq!(input.len(), batch * self.input_dim(), "mlp: input shape");
        self.forward_impl(params, First::Whole(input), batch, cache)
    }

    /// The first layer's pre-activation `b + head W[..h]` of `batch` rows of the first
    /// `h` inputs (`head`: `batch x h`), into `pre` (`batch x padded(width)` of the first
    /// layer, resized; `cache` lends its scratch): the shared part of
    /// [`Mlp::forward_split`] for inputs whose head repeats (the states of a minibatch,
    /// paired with many actors' actions).
    ///
    /// # Panics
    /// If the shapes do not fit the network, or `h` exceeds its input.
    pub fn head(
        &self,
        params: &[f32],
        head: &[f32],
        h: usize,
        batch: usize,
        cache: &mut Cache,
        pre: &mut Vec<f32>,
    ) {
        assert_eq!(params.len(), self.num_params(), "mlp: parameter count");
        let (n_in, n_out, w) = self.layers[0];
        assert!(h <= n_in, "mlp: head wider than the input");
        assert_eq!(head.len(), batch * h, "mlp: head shape");
        self.reserve(cache, batch);
        let ldy = padded(n_out);
        let (weights, bias) = (&mut cache.pack[..h * ldy], &mut cache.bias[..ldy]);
        pad_rows(&params[w..w + h * n_out], n_out, weights, ldy, h);
        let b_raw = &params[w + n_in * n_out..w + n_in * n_out + n_out];
        pad_rows(b_raw, n_out, bias, ldy, 1);
        pre.clear();
        pre.resize(batch * ldy, 0.0);
        linalg::product(
            &Product {
                m: batch,
                k: h,
                n: ldy,
                a: head,
                lda: h,
                op_a: Op::N,
                b: weights,
                ldb: ldy,
                bias: Some(bias),
                init: None,
                relu: false,
                mask: None,
                sums: false,
            },
            pre,
            ldy,
        );
    }

    /// [`Mlp::forward`] of inputs `[head, tail]` given the first layer's pre-activation
    /// from the head ([`Mlp::head`]) and the `batch x (input_dim - h)` tail: the same
    /// bits as the whole forward pass. [`Mlp::backward`] after it gives the gradient of
    /// the tail only and no parameter gradient.
    ///
    /// # Panics
    /// If the shapes do not fit the network.
    pub fn forward_split<'c>(
        &self,
        params: &[f32],
        pre: &[f32],
        tail: &[f32],
        h: usize,
        batch: usize,
        cache: &'c mut Cache,
    ) -> &'c [f32] {
        let n_in = self.input_dim();
        assert!(h <= n_in, "mlp: head wider than the input");
        assert_eq!(tail.len(), batch * (n_in - h), "mlp: tail shape");
        assert_eq!(
            pre.len(),
            batch * padded(self.layers[0].1),
            "mlp: head shape"
        );
        let first = First::Split { pre, tail, head: h };
        self.forward_impl(params, first, batch, cache)
    }

    fn forward_impl<'c>(
        &self,
        params: &[f32],
        first: First<'_>,
        batch: usize,
        cache: &'c mut Cache,
    ) -> &'c [f32] {
        assert_eq!(params.len(), self.num_params(), "mlp: parameter count");
        self.reserve(cache, batch);
        cache.batch = batch;
        cache.split = match first {
            First::Whole(input) => {
                cache.input[..input.len()].copy_from_slice(input);
                None
            }
            First::Split { head, .. } => Some(head),
        };
        let last = self.layers.len() - 1;
        let Cache {
            acts,
            out,
            pack,
            bias,
            ..
        } = cache;
        for (l, &(n_in, n_out, w)) in self.layers.iter().enumerate() {
            let (done, rest) = acts.split_at_mut(l);
            // The layer's input, its stride, and the first weight row it meets: after a
            // split, the first layer runs over the tail's rows only, from the head's
            // pre-activation.
            let (x, lda, q0, init) = match (l, first) {
                (0, First::Whole(input)) => (input, n_in, 0, None),
                (0, First::Split { pre, tail, head }) => (tail, n_in - head, head, Some(pre)),
                _ => (&done[l - 1][..batch * padded(n_in)], padded(n_in), 0, None),
            };
            let k = n_in - q0;
            // Every output is computed over its padded width: zero weights and biases give
            // zero padding columns (ReLU keeps them), and every tile is stored whole.
            let ldy = padded(n_out);
            let weights = &params[w + q0 * n_out..w + n_in * n_out];
            let b_raw = &params[w + n_in * n_out..w + n_in * n_out + n_out];
            let (b, bias) = if n_out == ldy {
                (weights, b_raw)
            } else {
                pad_rows(weights, n_out, pack, ldy, k);
                pad_rows(b_raw, n_out, bias, ldy, 1);
                (&pack[..k * ldy], &bias[..ldy])
            };
            // The output layer writes its own columns compactly (into `out` when padded
            // rows would be wider); hidden layers compute their zero padding too.
            let compact = l == last && n_out != ldy;
            let (y, ldc) = if compact {
                (&mut out[..batch * n_out], n_out)
            } else {
                (&mut rest[0][..batch * ldy], ldy)
            };
            linalg::product(
                &Product {
                    m: batch,
                    k,
                    n: if l == last { n_out } else { ldy },
                    a: x,
                    lda,
                    op_a: Op::N,
                    b,
                    ldb: ldy,
                    bias: if init.is_some() { None } else { Some(bias) },
                    init,
                    relu: l < last,
                    mask: None,
                    sums: false,
                },
                y,
                ldc,
            );
        }
        let n_out = self.output_dim();
        let y = if n_out == padded(n_out) {
            &mut acts[last][..batch * n_out]
        } else {
            &mut out[..batch * n_out]
        };
        if self.output == Output::Tanh {
            elementwise::tanh_in_place(y);
        }
        y
    }

    /// Backward pass of the last [`Mlp::forward`] in `cache`, given `d_output`, the
    /// gradient of the loss with respect to the outputs (`batch x output_dim`).
    ///
    /// Writes the parameter gradient into `grad` (overwritten, genome layout) and the
    /// input gradient into `d_input` (`batch x input_dim`), each only when given. After
    /// [`Mlp::forward_split`] with a head of `h` inputs, `d_input` is the gradient of the
    /// tail (`batch x (input_dim - h)`) and `grad` must be `None`.
    ///
    /// # Panics
    /// If a slice does not have the network's shape, or on a parameter gradient after a
    /// split forward pass.
    pub fn backward(
        &self,
        params: &[f32],
        cache: &mut Cache,
        d_output: &[f32],
        mut grad: Option<&mut [f32]>,
        d_input: Option<&mut [f32]>,
    ) {
        let batch = cache.batch;
        assert_eq!(params.len(), self.num_params(), "mlp: parameter count");
        assert_eq!(
            d_output.len(),
            batch * self.output_dim(),
            "mlp: output shape"
        );
        if let Some(g) = grad.as_deref() {
            assert_eq!(g.len(), self.num_params(), "mlp: gradient length");
            assert!(
                cache.split.is_none(),
                "mlp: no parameter gradient after a split forward pass"
            );
        }
        // The first input row whose gradient is asked for.
        let q0 = cache.split.unwrap_or(0);
        if let Some(di) = d_input.as_deref() {
            assert_eq!(
                di.len(),
                batch * (self.input_dim() - q0),
                "mlp: input gradient shape"
            );
        }
        let last = self.layers.len() - 1;
        let n_out = self.output_dim();
        let Cache {
            input,
            acts,
            out,
            delta,
            back,
            pack,
            grad: grad_pad,
            ..
        } = cache;
        // `delta` holds dL/dz of the current layer (before its activation), rows padded.
        let ldd = padded(n_out);
        match self.output {
            Output::Tanh => {
                let y: &[f32] = if n_out == ldd { &acts[last] } else { out };
                let rows = delta
                    .chunks_exact_mut(ldd)
                    .zip(d_output.chunks_exact(n_out));
                for ((d, g), y) in rows.zip(y.chunks_exact(n_out)) {
                    for ((d, &g), &y) in d.iter_mut().zip(g).zip(y) {
                        *d = g * (1.0 - y * y);
                    }
                }
            }
            Output::Linear => linalg::copy_rows(d_output, n_out, delta, ldd, n_out, batch),
        }
        let mut d_input = d_input;
        for l in (0..self.layers.len()).rev() {
            let (n_in, n_out, w) = self.layers[l];
            let (ldx, ldd) = (padded(n_in), padded(n_out));
            // The input of the layer: the network's input as given (unpadded), or the
            // padded activations of the previous layer.
            let (x, x_ld) = if l == 0 {
                (&input[..batch * n_in], n_in)
            } else {
                (&acts[l - 1][..batch * ldx], ldx)
            };
            let d = &delta[..batch * ldd];
            if let Some(g) = grad.as_deref_mut() {
                let g = &mut g[w..w + n_in * n_out + n_out];
                layer_gradient(x, x_ld, n_in, d, n_out, batch, g, grad_pad);
            }
            let di = if l == 0 { d_input.take() } else { None };
            if l == 0 && di.is_none() {
                continue;
            }
            // The input rows of the weights whose gradient is asked for: all, or the
            // tail after a split forward pass.
            let q0 = if l == 0 { q0 } else { 0 };
            let (n_in, ldx) = (n_in - q0, padded(n_in - q0));
            // dX = delta W^T, with W^T packed as `n_out x padded(n_in)`, zero-padded.
            let weights = &params[w + q0 * n_out..w + (q0 + n_in) * n_out];
            let wt = &mut pack[..n_out * ldx];
            for (j, row) in wt.chunks_exact_mut(ldx).enumerate() {
                for (dst, src) in row.iter_mut().zip(weights.chunks_exact(n_out)) {
                    *dst = src[j];
                }
                row[n_in..].fill(0.0);
            }
            // The network's input gradient goes straight to `d_input`, compactly.
            let input_gradient = di.is_some();
            let (dx, ldc) = match di {
                Some(di) => (di, n_in),
                None => (&mut back[..batch * ldx], ldx),
            };
            linalg::product(
                &Product {
                    m: batch,
                    k: n_out,
                    // The input gradient only needs its own columns.
                    n: if input_gradient { n_in } else { ldx },
                    a: d,
                    lda: ldd,
                    op_a: Op::N,
                    b: &pack[..n_out * ldx],
                    ldb: ldx,
                    bias: None,
                    init: None,
                    relu: false,
                    // Through the ReLU of layer l - 1, whose output is this layer's input.
                    mask: (l > 0).then_some(x),
                    sums: false,
                },
                dx,
                ldc,
            );
            if !input_gradient {
                std::mem::swap(delta, back);
            }
        }
    }
}

/// `rows` rows of `n` values from `src` (stride `n`) into `dst` (stride `ld >= n`),
/// zeroing the padding columns.
fn pad_rows(src: &[f32], n: usize, dst: &mut [f32], ld: usize, rows: usize) {
    if n == 0 {
        return;
    }
    for (d, s) in dst.chunks_exact_mut(ld).zip(src.chunks_exact(n)).take(rows) {
        d[..n].copy_from_slice(s);
        d[n..].fill(0.0);
    }
}

/// The gradient of one layer, `g = [x^T d; 1^T d]` (`(n_in + 1) x n_out`: the weights
/// then the biases, as in the genome), over `batch` rows of `x` (stride `x_ld`, `n_in` or
/// `padded(n_in)`) and `d` (stride `padded(n_out)`).
///
/// The weights are `x^T d` with the bias row as the product's column sums, or, when that
/// needs fewer tiles (narrow outputs, padded `x`), `(d^T x)^T` and separate column sums;
/// each element is the same sum in the same order either way.
#[allow(clippy::too_many_arguments)]
fn layer_gradient(
    x: &[f32],
    x_ld: usize,
    n_in: usize,
    d: &[f32],
    n_out: usize,
    batch: usize,
    g: &mut [f32],
    scratch: &mut [f32],
) {
    let (ldx, ldd) = (padded(n_in), padded(n_out));
    let product = |a: &[f32],
                   lda: usize,
                   m: usize,
                   b: &[f32],
                   ldb: usize,
                   sums: bool,
                   c: &mut [f32],
                   ldc: usize| {
        linalg::product(
            &Product {
                m,
                k: batch,
                n: ldb,
                a,
                lda,
                op_a: Op::T,
                b,
                ldb,
                bias: None,
                init: None,
                relu: false,
                mask: None,
                sums,
            },
            c,
            ldc,
        );
    };
    if x_ld == ldx && n_out * (ldx / NR) < n_in * (ldd / NR) {
        let gt = &mut scratch[..n_out * ldx];
        product(d, ldd, n_out, x, ldx, false, gt, ldx);
        let (gw, gb) = g.split_at_mut(n_in * n_out);
        for (q, row) in gw.chunks_exact_mut(n_out).enumerate() {
            for (j, g) in row.iter_mut().enumerate() {
                *g = gt[j * ldx + q];
            }
        }
        linalg::column_sums(d, ldd, batch, gb);
    } else if n_out == ldd {
        product(x, x_ld, n_in, d, ldd, true, g, ldd);
    } else {
        let gp = &mut scratch[..(n_in + 1) * ldd];
        product(x, x_ld, n_in, d, ldd, true, gp, ldd);
        linalg::copy_rows(gp, ldd, g, n_out, n_out, n_in + 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::policy::{Policy, PolicyConfig, init_genome};
    use crate::seed;
    use rand::Rng;

    fn random(n: usize, rng: &mut impl Rng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// `sum(out * w)` for fixed weights `w`: a scalar loss whose output gradient is `w`.
    fn loss(mlp: &Mlp, params: &[f32], input: &[f32], batch: usize, w: &[f32]) -> f64 {
        let mut cache = mlp.cache(batch);
        let out = mlp.forward(params, input, batch, &mut cache);
        out.iter()
            .zip(w)
            .map(|(&o, &w)| f64::from(o) * f64::from(w))
            .sum()
    }

    fn check_gradients(hidden: &[usize], input: usize, output: usize, head: Output, seed: u64) {
        let mut rng = seed::rng(seed);
        let layout = MlpLayout::new(input, hidden, output).unwrap();
        let mlp = Mlp::new(layout.clone(), head);
        let params = init_genome(&layout, &PolicyConfig::default(), &mut rng);
        // Non-zero biases so every ReLU sees both signs.
        let params: Vec<f32> = params
            .iter()
            .map(|p| p + rng.random_range(-0.2..0.2))
            .collect();
        let batch = 7;
        let x = random(batch * input, &mut rng);
        let w = random(batch * output, &mut rng);
        let mut cache = mlp.cache(batch);
        mlp.forward(&params, &x, batch, &mut cache);
        let mut grad = vec![0.0f32; params.len()];
        let mut dx = vec![0.0f32; x.len()];
        mlp.backward(&params, &mut cache, &w, Some(&mut grad), Some(&mut dx));
        let h = 1e-3f32;
        // Relative error below 1e-3, with a small absolute floor for near-zero gradients.
        let close = |analytic: f32, numeric: f64| {
            let a = f64::from(analytic);
            (a - numeric).abs() <= 1e-3 * a.abs().max(numeric.abs()) + 2e-5
        };
        for i in 0..params.len() {
            let (mut p, mut m) = (params.clone(), params.clone());
            p[i] += h;
            m[i] -= h;
            let numeric = (loss(&mlp, &p, &x, batch, &w) - loss(&mlp, &m, &x, batch, &w))
                / (f64::from(p[i]) - f64::from(m[i]));
            assert!(
                close(grad[i], numeric),
                "param {i}: {} vs {numeric}",
                grad[i]
            );
        }
        for i in 0..x.len() {
            let (mut p, mut m) = (x.clone(), x.clone());
            p[i] += h;
            m[i] -= h;
            let numeric = (loss(&mlp, &params, &p, batch, &w) - loss(&mlp, &params, &m, batch, &w))
                / (f64::from(p[i]) - f64::from(m[i]));
            assert!(close(dx[i], numeric), "input {i}: {} vs {numeric}", dx[i]);
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        check_gradients(&[5, 4], 3, 2, Output::Tanh, 1);
        check_gradients(&[6, 6], 4, 1, Output::Linear, 2);
        check_gradients(&[], 3, 2, Output::Linear, 3);
        check_gradients(&[9], 2, 3, Output::Tanh, 4);
    }

    /// The actor network computes the same actions as the rollout policy (unit box).
    #[test]
    fn tanh_network_agrees_with_the_policy() {
        let mut rng = seed::rng(8);
        let layout = MlpLayout::new(2, &[16, 16], 2).unwrap();
        let genome = init_genome(&layout, &PolicyConfig::default(), &mut rng);
        let mlp = Mlp::new(layout.clone(), Output::Tanh);
        let mut policy = Policy::new(layout, &[-1.0, -1.0], &[1.0, 1.0]).unwrap();
        policy.set_genome(&genome).unwrap();
        let batch = 33;
        let x = random(batch * 2, &mut rng);
        let mut cache = mlp.cache(4);
        let out = mlp.forward(&genome, &x, batch, &mut cache).to_vec();
        for b in 0..batch {
            let mut a = [0.0f32; 2];
            policy.act(&x[b * 2..b * 2 + 2], &mut a).unwrap();
            for j in 0..2 {
                assert!((a[j] - out[b * 2 + j]).abs() < 1e-5);
            }
        }
    }

    /// Forward and backward passes give the same bits on every SIMD level of this CPU
    /// (ragged widths, a batch that is not a multiple of any tile).
    #[test]
    fn passes_are_bit_identical_on_every_level() {
        let mut rng = seed::rng(10);
        for (input, hidden, output, head) in [
            (3, vec![5, 17], 2, Output::Tanh),
            (37, vec![64, 64], 1, Output::Linear),
            (29, vec![64, 64], 8, Output::Tanh),
            (2, vec![16, 16], 2, Output::Tanh),
        ] {
            let layout = MlpLayout::new(input, &hidden, output).unwrap();
            let mlp = Mlp::new(layout.clone(), head);
            let params = init_genome(&layout, &PolicyConfig::default(), &mut rng);
            let batch = 37;
            let x = random(batch * input, &mut rng);
            let w = random(batch * output, &mut rng);
            let run = || {
                let mut cache = mlp.cache(batch);
                let out = mlp.forward(&params, &x, batch, &mut cache).to_vec();
                let mut grad = vec![0.0f32; params.len()];
                let mut dx = vec![0.0f32; x.len()];
                mlp.backward(&params, &mut cache, &w, Some(&mut grad), Some(&mut dx));
                [out, grad, dx].map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            };
            let want =
                crate::kernels::dispatch::with_isa_cap(crate::kernels::dispatch::Isa::Base, run);
            for isa in crate::kernels::dispatch::Isa::available() {
                assert!(
                    crate::kernels::dispatch::with_isa_cap(isa, run) == want,
                    "{isa:?} {input} {hidden:?} {output}"
                );
            }
        }
    }

    #[test]
    fn batches_are_row_independent() {
        let mut rng = seed::rng(9);
        let layout = MlpLayout::new(4, &[8, 8], 1).unwrap();
        let params = init_genome(&layout, &PolicyConfig::default(), &mut rng);
        let mlp = Mlp::new(layout, Output::Linear);
        let x = random(10 * 4, &mut rng);
        let mut cache = mlp.cache(10);
        let all = mlp.forward(&params, &x, 10, &mut cache).to_vec();
        for b in 0..10 {
            let one = mlp.forward(&params, &x[b * 4..b * 4 + 4], 1, &mut cache)[0];
            assert!((one - all[b]).abs() < 1e-6);
        }
    }
}
