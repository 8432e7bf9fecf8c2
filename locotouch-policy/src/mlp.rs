//! Multi-layer perceptrons with a cache for the backward pass.

use rand::Rng;

use crate::layers::{Activation, Linear};
use crate::param::{Module, Param};
use crate::tensor::{Par, ensure_len};

/// A stack of [`Linear`] layers with an activation after every hidden layer.
///
/// Layer `k` is named `{name}.{2k}` (the index it has in a PyTorch `Sequential` that
/// alternates Linear and activation modules, as rsl_rl builds its actor and critic).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
    /// Activation after each hidden layer.
    pub activation: Activation,
    /// Activation after the last layer.
    pub output_activation: Activation,
}

/// Activations of one forward pass, kept for the backward pass; reused across calls so that a
/// steady batch size allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct MlpCache {
    batch: usize,
    input: Vec<f32>,
    /// Post-activation output of each layer.
    outs: Vec<Vec<f32>>,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
}

impl MlpCache {
    /// The output of the last forward pass, `[batch, out]`.
    pub fn output(&self) -> &[f32] {
        self.outs.last().map(Vec::as_slice).unwrap_or(&[])
    }

    /// The batch size of the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

impl Mlp {
    /// An MLP with widths `dims = [in, hidden..., out]`, PyTorch-initialised from `rng`.
    pub fn new(
        name: &str,
        dims: &[usize],
        activation: Activation,
        output_activation: Activation,
        rng: &mut impl Rng,
    ) -> Self {
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(k, w)| Linear::new(&format!("{name}.{}", 2 * k), w[0], w[1], rng))
            .collect();
        Self {
            layers,
            activation,
            output_activation,
        }
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, Linear::inputs)
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, Linear::outputs)
    }

    /// Forward for `batch` rows of `x`, keeping what [`Mlp::backward`] needs; the output is
    /// `cache.output()`.
    pub fn forward<'c>(
        &self,
        x: &[f32],
        batch: usize,
        cache: &'c mut MlpCache,
        par: Par,
    ) -> &'c [f32] {
        ensure_len(&mut cache.input, x.len());
        cache.input.copy_from_slice(x);
        self.forward_from(None, batch, cache, par)
    }

    /// Forward for inference only: like [`Mlp::forward`] without keeping a copy of the input
    /// (so `backward` must not follow).
    pub fn forward_inference<'c>(
        &self,
        x: &[f32],
        batch: usize,
        cache: &'c mut MlpCache,
        par: Par,
    ) -> &'c [f32] {
        self.forward_from(Some(x), batch, cache, par)
    }

    fn forward_from<'c>(
        &self,
        x: Option<&[f32]>,
        batch: usize,
        cache: &'c mut MlpCache,
        par: Par,
    ) -> &'c [f32] {
        cache.batch = batch;
        cache.outs.resize_with(self.layers.len(), Vec::new);
        let n = self.layers.len();
        for (k, layer) in self.layers.iter().enumerate() {
            let (done, rest) = cache.outs.split_at_mut(k);
            let out = &mut rest[0];
            ensure_len(out, batch * layer.outputs());
            let input = match (k, x) {
                (0, Some(x)) => x,
                (0, None) => &cache.input,
                _ => &done[k - 1],
            };
            layer.forward(input, batch, out, par);
            let act = if k + 1 == n {
                self.output_activation
            } else {
                self.activation
            };
            act.forward_inplace(out);
        }
        cache.output()
    }

    /// Backward from `dy` (gradient of the output) through the last forward pass in `cache`;
    /// accumulates parameter gradients and writes `dx` when given.
    pub fn backward(&mut self, cache: &mut MlpCache, dy: &[f32], dx: Option<&mut [f32]>, par: Par) {
        let batch = cache.batch;
        let n = self.layers.len();
        let mut dz = std::mem::take(&mut cache.grad_a);
        let mut da = std::mem::take(&mut cache.grad_b);
        ensure_len(&mut dz, dy.len());
        self.output_activation
            .backward_from_output(&cache.outs[n - 1], dy, &mut dz);
        let mut dx = dx;
        for k in (0..n).rev() {
            let input = if k == 0 {
                &cache.input
            } else {
                &cache.outs[k - 1]
            };
            let layer = &mut self.layers[k];
            if k == 0 {
                layer.backward(input, &dz, batch, dx.as_deref_mut(), par);
            } else {
                ensure_len(&mut da, batch * layer.inputs());
                layer.backward(input, &dz, batch, Some(&mut da), par);
                ensure_len(&mut dz, da.len());
                self.activation
                    .backward_from_output(&cache.outs[k - 1], &da, &mut dz);
            }
        }
        cache.grad_a = dz;
        cache.grad_b = da;
    }
}

impl Module for Mlp {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        self.layers.iter().for_each(|l| l.visit(f));
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.layers.iter_mut().for_each(|l| l.visit_mut(f));
    }
}
