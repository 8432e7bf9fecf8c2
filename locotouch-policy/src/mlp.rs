//! Multi-layer perceptrons with a cache for the backward pass.

use rand::Rng;

use crate::layers::{Activation, Linear, add_transposed};
use crate::param::{Module, Param};
use crate::tensor::{Par, ensure_at_least, ensure_len, row_chunks};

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
    /// Per block of rows in a split backward pass: its scratch and parameter gradients.
    blocks: Vec<BackwardBlock>,
}

/// One block of rows of a split forward pass: its row count, its input rows, and its rows of
/// every layer's output.
type RowBlock<'a> = (usize, &'a [f32], Vec<&'a mut [f32]>);

/// One block of rows of a split backward pass.
#[derive(Debug, Clone, Default)]
struct BackwardBlock {
    dz: Vec<f32>,
    da: Vec<f32>,
    /// Per layer: weight and bias gradients of this block's rows.
    grads: Vec<(Vec<f32>, Vec<f32>)>,
}

/// Rows per block of a split backward pass. Fixed, so that the blocks (and the order their
/// gradients are summed in) depend on the batch alone: the same bits on any thread count.
pub(crate) const BACKWARD_BLOCK_ROWS: usize = 1024;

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

    /// Floating-point operations of one training pass per row: the forward pass and the
    /// backward pass (every layer's weight gradient, and every layer's input gradient but the
    /// first's, which [`Mlp::backward`] does not compute), two per multiply-add. Bias,
    /// activation and optimizer work are left out: this is the matrix products' count, the
    /// one to set against a GEMM peak.
    pub fn training_flops_per_row(&self) -> f64 {
        let macs: usize = self.layers.iter().map(|l| l.inputs() * l.outputs()).sum();
        let first_input_grad = self.layers.first().map_or(0, |l| l.inputs() * l.outputs());
        2.0 * (3 * macs - first_input_grad) as f64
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

    /// Like [`Mlp::forward`], taking the input by swapping `x` into the cache instead of copying
    /// it: `x` comes back holding the cache's previous input buffer (contents unspecified).
    pub fn forward_swapping_input<'c>(
        &self,
        x: &mut Vec<f32>,
        batch: usize,
        cache: &'c mut MlpCache,
        par: Par,
    ) -> &'c [f32] {
        std::mem::swap(&mut cache.input, x);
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
        for (out, layer) in cache.outs.iter_mut().zip(&self.layers) {
            ensure_len(out, batch * layer.outputs());
        }
        let MlpCache { input, outs, .. } = cache;
        let x: &[f32] = x.unwrap_or(input);
        let chunks = row_chunks(batch, par);
        if chunks <= 1 {
            self.forward_rows(x, batch, outs, par);
        } else {
            // Rows are independent: each thread runs its block of rows through every layer
            // (products and activations), with the same arithmetic as one thread.
            let rows = batch.div_ceil(chunks);
            let mut blocks: Vec<RowBlock<'_>> = Vec::with_capacity(chunks);
            let mut rests: Vec<&mut [f32]> = outs.iter_mut().map(Vec::as_mut_slice).collect();
            let inputs = self.inputs();
            for c in 0..chunks {
                let (r0, r1) = (c * rows, ((c + 1) * rows).min(batch));
                let mut views = Vec::with_capacity(rests.len());
                for (rest, layer) in rests.iter_mut().zip(&self.layers) {
                    let (head, tail) =
                        std::mem::take(rest).split_at_mut((r1 - r0) * layer.outputs());
                    views.push(head);
                    *rest = tail;
                }
                blocks.push((r1 - r0, &x[r0 * inputs..r1 * inputs], views));
            }
            use rayon::prelude::*;
            blocks.par_iter_mut().for_each(|(rows, x, views)| {
                self.forward_rows(x, *rows, views, Par::Seq);
            });
        }
        cache.output()
    }

    /// Runs `rows` rows of `x` through every layer into `outs` (one buffer per layer).
    fn forward_rows<O: AsMut<[f32]> + AsRef<[f32]>>(
        &self,
        x: &[f32],
        rows: usize,
        outs: &mut [O],
        par: Par,
    ) {
        let n = self.layers.len();
        for (k, layer) in self.layers.iter().enumerate() {
            let (done, rest) = outs.split_at_mut(k);
            let out = rest[0].as_mut();
            let input: &[f32] = if k == 0 { x } else { done[k - 1].as_ref() };
            let act = if k + 1 == n {
                self.output_activation
            } else {
                self.activation
            };
            layer.forward_activated(input, rows, out, act, par);
        }
    }

    /// Backward from `dy` (gradient of the output) through the last forward pass in `cache`;
    /// accumulates parameter gradients and writes `dx` when given.
    ///
    /// Batches of at least two blocks of 1,024 rows are split into such blocks, each
    /// taken through every layer on one thread (products, activations and its own parameter
    /// gradients), the gradients then summed block by block in order.
    pub fn backward(&mut self, cache: &mut MlpCache, dy: &[f32], dx: Option<&mut [f32]>, par: Par) {
        if cache.batch >= 2 * BACKWARD_BLOCK_ROWS {
            self.backward_blocks(cache, dy, dx, par);
            return;
        }
        let (batch, n) = (cache.batch, self.layers.len());
        let MlpCache {
            input,
            outs,
            grad_a,
            grad_b,
            ..
        } = cache;
        let layers = &mut self.layers;
        backward_rows(
            (self.activation, self.output_activation),
            n,
            input,
            |k| outs[k].as_slice(),
            dy,
            (grad_a, grad_b),
            dx,
            |k, x, dz, dx| layers[k].backward(x, dz, batch, dx, par),
        );
    }

    fn backward_blocks(
        &mut self,
        cache: &mut MlpCache,
        dy: &[f32],
        dx: Option<&mut [f32]>,
        par: Par,
    ) {
        let batch = cache.batch;
        let n = self.layers.len();
        let count = batch.div_ceil(BACKWARD_BLOCK_ROWS);
        let MlpCache {
            input,
            outs,
            blocks,
            ..
        } = cache;
        blocks.resize_with(count, BackwardBlock::default);
        let inputs = self.inputs();
        let mut dx_blocks: Vec<Option<&mut [f32]>> = match dx {
            Some(dx) => dx
                .chunks_mut(BACKWARD_BLOCK_ROWS * inputs)
                .map(Some)
                .collect(),
            None => (0..count).map(|_| None).collect(),
        };
        let this = &*self;
        let run = |c: usize, block: &mut BackwardBlock, dx: &mut Option<&mut [f32]>| {
            let r0 = c * BACKWARD_BLOCK_ROWS;
            let rows = BACKWARD_BLOCK_ROWS.min(batch - r0);
            let span = |w: usize| r0 * w..(r0 + rows) * w;
            let BackwardBlock { dz, da, grads } = block;
            grads.resize_with(n, Default::default);
            backward_rows(
                (this.activation, this.output_activation),
                n,
                &input[span(inputs)],
                |k| &outs[k][span(this.layers[k].outputs())],
                &dy[span(this.outputs())],
                (dz, da),
                dx.as_deref_mut(),
                |k, x, dz, dx| {
                    let layer = &this.layers[k];
                    let (dw, db) = &mut grads[k];
                    ensure_len(dw, layer.outputs() * layer.inputs());
                    ensure_len(db, layer.outputs());
                    layer.backward_rows_into(x, dz, rows, dw, db, dx, Par::Seq);
                },
            );
        };
        if par.degree() > 1 {
            use rayon::prelude::*;
            blocks
                .par_iter_mut()
                .zip(dx_blocks.par_iter_mut())
                .enumerate()
                .for_each(|(c, (block, dx))| run(c, block, dx));
        } else {
            for (c, (block, dx)) in blocks.iter_mut().zip(dx_blocks.iter_mut()).enumerate() {
                run(c, block, dx);
            }
        }
        // The blocks' gradients, summed in block order.
        for (k, layer) in self.layers.iter_mut().enumerate() {
            let transposed = layer.block_grad_transposed();
            let (o, i) = (layer.outputs(), layer.inputs());
            for block in blocks.iter() {
                let (dw, db) = &block.grads[k];
                if transposed {
                    add_transposed(&mut layer.weight.grad, dw, o, i);
                } else {
                    layer
                        .weight
                        .grad
                        .iter_mut()
                        .zip(dw)
                        .for_each(|(g, d)| *g += d);
                }
                layer
                    .bias
                    .grad
                    .iter_mut()
                    .zip(db)
                    .for_each(|(g, d)| *g += d);
            }
        }
    }
}

/// The backward recursion over some rows of one forward pass: the output activation's
/// gradient, then for each layer, last first, `linear(k, x, dz, dx)` (layer `k`'s parameter
/// gradients from its input rows `x` and output gradient `dz`, and its input gradient into `dx`:
/// the caller's `dx` for the first layer, the scratch for the others) and the activation before
/// it. `input` and `outs(k)` are those rows of the pass's input and of layer `k`'s output;
/// `(dz, da)` are the two gradient buffers the recursion alternates between.
#[allow(clippy::too_many_arguments)]
fn backward_rows<'a>(
    (activation, output_activation): (Activation, Activation),
    layers: usize,
    input: &'a [f32],
    outs: impl Fn(usize) -> &'a [f32],
    dy: &[f32],
    (dz, da): (&mut Vec<f32>, &mut Vec<f32>),
    mut dx: Option<&mut [f32]>,
    mut linear: impl FnMut(usize, &[f32], &[f32], Option<&mut [f32]>),
) {
    // Both buffers sized once for the widest layer, then sliced: resizing them layer by layer
    // would zero-fill every time one grows.
    let widest = (0..layers)
        .map(|k| outs(k).len())
        .chain([input.len()])
        .max()
        .unwrap_or(0);
    ensure_at_least(dz, widest);
    ensure_at_least(da, widest);
    let mut dz_len = dy.len();
    output_activation.backward_from_output(outs(layers - 1), dy, &mut dz[..dz_len]);
    for k in (0..layers).rev() {
        let x = if k == 0 { input } else { outs(k - 1) };
        if k == 0 {
            linear(k, x, &dz[..dz_len], dx.as_deref_mut());
        } else {
            let da = &mut da[..x.len()];
            linear(k, x, &dz[..dz_len], Some(&mut *da));
            dz_len = x.len();
            activation.backward_from_output(x, da, &mut dz[..dz_len]);
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn a_training_pass_counts_three_products_a_layer_but_the_first_layers_input_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mlp = Mlp::new(
            "m",
            &[3, 4, 2],
            Activation::Elu,
            Activation::Identity,
            &mut rng,
        );
        // Multiply-adds 3*4 + 4*2 = 20: forward 20, weight gradients 20, input gradients 8.
        assert_eq!(mlp.training_flops_per_row(), 2.0 * 48.0);
    }
}
