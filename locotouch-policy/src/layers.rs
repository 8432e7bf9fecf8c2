//! Layers with forward and hand-written backward passes.
//!
//! Every layer works on row-major batches. A backward pass **accumulates** parameter
//! gradients (call [`Module::zero_grad`](crate::Module::zero_grad) between steps) and writes
//! the input gradient when asked for it.

use rand::Rng;

use crate::param::{Module, Param};
use crate::tensor::{FEW_ROWS, Par, gemm};

/// Elementwise nonlinearities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// ELU with alpha = 1: `x` for x > 0, `exp(x) - 1` otherwise.
    Elu,
    /// ReLU: `max(x, 0)`.
    Relu,
    /// No nonlinearity.
    Identity,
}

/// `exp(x) = 2^n exp(r)` for `x` in [-87, 88] without a library call, so that loops over it
/// vectorise: Cody-Waite range reduction `x = n ln 2 + r` and a degree-7 polynomial for
/// `exp(r) - 1` on |r| <= ln2 / 2. Returns `(2^n, exp(r) - 1)`.
#[inline(always)]
fn exp_parts(x: f32) -> (f32, f32) {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting rounds to an integer
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    // The integer n sits in the low mantissa bits of t: integer arithmetic only, so the loop
    // vectorises (a float-to-int `as` conversion saturates and blocks that).
    let n_int = t.to_bits().wrapping_sub(ROUND.to_bits());
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = r
        * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    (f32::from_bits(n_int.wrapping_add(127) << 23), p)
}

/// `exp(x) - 1` for `x <= 0` on [`exp_parts`] (absolute error below 2e-7 on [-87, 0]; below
/// -87 the result is -1), so that the ELU loop vectorises.
#[inline(always)]
fn expm1_nonpositive(x: f32) -> f32 {
    let (scale, p) = exp_parts(x.clamp(-87.0, 0.0));
    // exp(x) - 1 = 2^n (exp(r) - 1) + (2^n - 1).
    scale * p + (scale - 1.0)
}

/// ELU with alpha = 1 on [`expm1_nonpositive`] (vectorises); NaN takes the `x` branch, so it
/// propagates.
#[inline(always)]
fn elu(x: f32) -> f32 {
    let e = expm1_nonpositive(x);
    if x <= 0.0 { e } else { x }
}

/// `exp(x)` on [`exp_parts`], the input clamped to [-87, 88] so that the result is never 0 or
/// infinite (relative error below 3e-7 there; NaN propagates).
#[inline(always)]
fn exp_clamped(x: f32) -> f32 {
    let (scale, p) = exp_parts(x.clamp(-87.0, 88.0));
    scale * p + scale
}

/// The logistic function `1 / (1 + exp(-x))` on [`exp_clamped`] (absolute error below 1e-7).
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_clamped(-x))
}

/// `tanh(x) = 1 - 2 / (1 + exp(2x))` on [`exp_clamped`] (absolute error below 2e-7).
#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (1.0 + exp_clamped(2.0 * x))
}

impl Activation {
    /// Applies the activation elementwise, `y = f(x)`.
    #[inline]
    pub fn forward(self, x: &[f32], y: &mut [f32]) {
        match self {
            // Compiled for the best instruction set the CPU has (AVX-512, AVX2...): the
            // polynomial vectorises, 16 lanes at a time where AVX-512 is available.
            Activation::Elu => pulp::Arch::new().dispatch(
                #[inline(always)]
                || y.iter_mut().zip(x).for_each(|(y, &x)| *y = elu(x)),
            ),
            Activation::Relu => y.iter_mut().zip(x).for_each(|(y, &x)| *y = x.max(0.0)),
            Activation::Identity => y.copy_from_slice(x),
        }
    }

    /// In place: `x <- f(x)`.
    #[inline]
    pub fn forward_inplace(self, x: &mut [f32]) {
        match self {
            Activation::Elu => pulp::Arch::new().dispatch(
                #[inline(always)]
                || x.iter_mut().for_each(|x| *x = elu(*x)),
            ),
            Activation::Relu => x.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Identity => {}
        }
    }

    /// In place on rows of `y` (`[rows, bias.len()]`): `y <- f(y + bias)`, the bias added to
    /// every row (one pass over `y` for a linear layer's bias and its activation).
    #[inline]
    pub fn forward_bias_inplace(self, bias: &[f32], y: &mut [f32]) {
        let rows = y.chunks_exact_mut(bias.len().max(1));
        match self {
            Activation::Elu => pulp::Arch::new().dispatch(
                #[inline(always)]
                || {
                    for row in rows {
                        row.iter_mut()
                            .zip(bias)
                            .for_each(|(x, &b)| *x = elu(*x + b))
                    }
                },
            ),
            Activation::Relu => {
                for row in rows {
                    row.iter_mut()
                        .zip(bias)
                        .for_each(|(x, &b)| *x = (*x + b).max(0.0));
                }
            }
            Activation::Identity => {
                for row in rows {
                    row.iter_mut().zip(bias).for_each(|(x, &b)| *x += b);
                }
            }
        }
    }

    /// `dx = dy * f'(x)`, given the output `y = f(x)` (enough for ELU and ReLU).
    #[inline]
    pub fn backward_from_output(self, y: &[f32], dy: &[f32], dx: &mut [f32]) {
        match self {
            Activation::Elu => {
                for ((dx, &dy), &y) in dx.iter_mut().zip(dy).zip(y) {
                    *dx = if y > 0.0 { dy } else { dy * (y + 1.0) };
                }
            }
            Activation::Relu => {
                for ((dx, &dy), &y) in dx.iter_mut().zip(dy).zip(y) {
                    *dx = if y > 0.0 { dy } else { 0.0 };
                }
            }
            Activation::Identity => dx.copy_from_slice(dy),
        }
    }
}

#[cfg(test)]
mod fast_math_tests {
    #[test]
    fn expm1_is_accurate_on_the_negative_axis() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = -100.0 * i as f64 / 200_000.0;
            let got = f64::from(super::expm1_nonpositive(x as f32));
            let want = (x as f32 as f64).exp_m1();
            worst = worst.max((got - want).abs());
        }
        assert!(worst < 3e-7, "worst absolute error {worst}");
        assert_eq!(super::expm1_nonpositive(0.0), 0.0);
        let mut v = [f32::NAN, -1.0, 2.0];
        super::Activation::Elu.forward_inplace(&mut v);
        assert!(v[0].is_nan(), "ELU must propagate NaN");
        assert!((v[1] - (-1.0f32).exp_m1()).abs() < 1e-6 && v[2] == 2.0);
    }

    #[test]
    fn exp_sigmoid_and_tanh_are_accurate_everywhere() {
        let (mut exp_rel, mut sig_abs, mut tanh_abs) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..=400_000 {
            let x = -100.0 + 200.0 * i as f64 / 400_000.0;
            let xf = x as f32;
            let xd = f64::from(xf);
            if (-87.0..=88.0).contains(&xd) {
                let e = f64::from(super::exp_clamped(xf));
                exp_rel = exp_rel.max((e - xd.exp()).abs() / xd.exp());
            }
            let s = f64::from(super::sigmoid(xf));
            sig_abs = sig_abs.max((s - 1.0 / (1.0 + (-xd).exp())).abs());
            let t = f64::from(super::tanh(xf));
            tanh_abs = tanh_abs.max((t - xd.tanh()).abs());
        }
        assert!(exp_rel < 3e-7, "exp relative error {exp_rel}");
        assert!(sig_abs < 1e-7, "sigmoid absolute error {sig_abs}");
        assert!(tanh_abs < 2.5e-7, "tanh absolute error {tanh_abs}");
        assert!(super::sigmoid(f32::NAN).is_nan() && super::tanh(f32::NAN).is_nan());
        assert_eq!((super::tanh(50.0), super::tanh(-50.0)), (1.0, -1.0));
    }
}

/// `y = x W^T + b`, W of shape `[out, in]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// Weight `[out, in]`.
    pub weight: Param,
    /// Bias `[out]`.
    pub bias: Param,
}

impl Linear {
    /// PyTorch's default initialisation: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias.
    pub fn new(name: &str, inputs: usize, outputs: usize, rng: &mut impl Rng) -> Self {
        let bound = 1.0 / (inputs as f32).sqrt();
        Self {
            weight: Param::uniform(format!("{name}.weight"), &[outputs, inputs], bound, rng),
            bias: Param::uniform(format!("{name}.bias"), &[outputs], bound, rng),
        }
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.weight.shape[1]
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.weight.shape[0]
    }

    /// `y [batch, out] = x [batch, in] W^T + b`.
    pub fn forward(&self, x: &[f32], batch: usize, y: &mut [f32], par: Par) {
        let (i, o) = (self.inputs(), self.outputs());
        for row in y.chunks_exact_mut(o) {
            row.copy_from_slice(&self.bias.value);
        }
        gemm(
            y,
            batch,
            o,
            i,
            x,
            false,
            &self.weight.value,
            true,
            true,
            par,
        );
    }

    /// `y [batch, out] = f(x [batch, in] W^T + b)`: the product, then the bias and the
    /// activation `f` in one pass over `y`.
    pub fn forward_activated(
        &self,
        x: &[f32],
        batch: usize,
        y: &mut [f32],
        activation: Activation,
        par: Par,
    ) {
        let (i, o) = (self.inputs(), self.outputs());
        gemm(
            y,
            batch,
            o,
            i,
            x,
            false,
            &self.weight.value,
            true,
            false,
            par,
        );
        activation.forward_bias_inplace(&self.bias.value, y);
    }

    /// Accumulates `dW += dy^T x`, `db += sum dy`; writes `dx = dy W` when given.
    pub fn backward(
        &mut self,
        x: &[f32],
        dy: &[f32],
        batch: usize,
        dx: Option<&mut [f32]>,
        par: Par,
    ) {
        let (i, o) = (self.inputs(), self.outputs());
        let grads = LinearGrads {
            weight: &mut self.weight.grad,
            weight_transposed: false,
            bias: &mut self.bias.grad,
            accumulate: true,
        };
        linear_backward(&self.weight.value, i, o, x, dy, batch, grads, dx, par);
    }

    /// Like [`Linear::backward`] for a block of rows, the parameter gradients written (not
    /// accumulated) into `dw` and `db` (`[out]`); `dw` is `[out, in]`, or `[in, out]` (the
    /// transpose) where [`Linear::block_grad_transposed`] says so.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward_rows_into(
        &self,
        x: &[f32],
        dy: &[f32],
        rows: usize,
        dw: &mut [f32],
        db: &mut [f32],
        dx: Option<&mut [f32]>,
        par: Par,
    ) {
        let (i, o) = (self.inputs(), self.outputs());
        let grads = LinearGrads {
            weight: dw,
            weight_transposed: self.block_grad_transposed(),
            bias: db,
            accumulate: false,
        };
        linear_backward(&self.weight.value, i, o, x, dy, rows, grads, dx, par);
    }

    /// Whether [`Linear::backward_rows_into`] writes the weight gradient transposed
    /// (`[in, out]`): when the input width is not a multiple of 8 floats and the output width
    /// is. faer's kernels run along the product's contiguous dimension in 8-float vectors, and
    /// `[out, in]` makes that the misaligned input width: on one Zen 2 core, over 1,024 rows,
    /// the transposed product runs at 86 GFLOP/s against 62 for the locomotion policy's first
    /// layer (270 -> 512) and 80 against 56 for 283 -> 512 (`bench_nets --only weight_grad`
    /// times the teacher's 348 -> 512). Both layouts sum each element over the rows in the same
    /// order (faer's kernels run the depth in the same 512-row panels): the same bits.
    pub(crate) fn block_grad_transposed(&self) -> bool {
        !self.inputs().is_multiple_of(8) && self.outputs().is_multiple_of(8)
    }
}

/// `g [rows, cols] += t^T` for `t` `[cols, rows]`, in tiles that keep both sides in cache.
pub(crate) fn add_transposed(g: &mut [f32], t: &[f32], rows: usize, cols: usize) {
    const TILE: usize = 16;
    debug_assert_eq!(g.len(), rows * cols);
    debug_assert_eq!(t.len(), rows * cols);
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            let c1 = (c0 + TILE).min(cols);
            for r in r0..(r0 + TILE).min(rows) {
                let row = &mut g[r * cols + c0..r * cols + c1];
                for (c, v) in (c0..c1).zip(row) {
                    *v += t[c * rows + r];
                }
            }
        }
    }
}

/// Where a linear layer's parameter gradients go.
struct LinearGrads<'a> {
    /// `[out, in]`, or `[in, out]` with `weight_transposed`.
    weight: &'a mut [f32],
    weight_transposed: bool,
    bias: &'a mut [f32],
    /// Add to them (`true`) or overwrite them.
    accumulate: bool,
}

/// `dW (+)= dy^T x` (or its transpose), `db (+)= sum dy`, and `dx = dy W` when given, for
/// `weight` `[o, i]`.
#[allow(clippy::too_many_arguments)]
fn linear_backward(
    weight: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    dy: &[f32],
    batch: usize,
    grads: LinearGrads<'_>,
    dx: Option<&mut [f32]>,
    par: Par,
) {
    // `dW = dy^T x` (`[o, i]`), or its transpose `x^T dy` (`[i, o]`).
    let (rows, cols, lhs, rhs) = if grads.weight_transposed {
        (i, o, x, dy)
    } else {
        (o, i, dy, x)
    };
    gemm(
        grads.weight,
        rows,
        cols,
        batch,
        lhs,
        true,
        rhs,
        false,
        grads.accumulate,
        par,
    );
    if !grads.accumulate {
        grads.bias.fill(0.0);
    }
    for row in dy.chunks_exact(o) {
        for (g, &d) in grads.bias.iter_mut().zip(row) {
            *g += d;
        }
    }
    if let Some(dx) = dx {
        gemm(dx, batch, i, o, dy, false, weight, false, false, par);
    }
}

impl Module for Linear {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        f(&self.weight);
        f(&self.bias);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        f(&mut self.weight);
        f(&mut self.bias);
    }
}

/// Batches up to this size run a convolution one sample at a time, each product written in
/// the output's `[channel, position]` layout; larger batches make one product over every
/// sample's positions and transpose it (fewer, larger products).
const PER_SAMPLE_CONV_BATCH: usize = 4;

/// Copies one kernel row of `k` values: the common widths with a fixed length (inline moves,
/// not a call to `memcpy` for 8-20 bytes).
#[inline(always)]
fn copy_kernel_row(dst: &mut [f32], src: &[f32], k: usize) {
    match k {
        2 => dst[..2].copy_from_slice(&src[..2]),
        3 => dst[..3].copy_from_slice(&src[..3]),
        4 => dst[..4].copy_from_slice(&src[..4]),
        5 => dst[..5].copy_from_slice(&src[..5]),
        _ => dst[..k].copy_from_slice(&src[..k]),
    }
}

/// 2-D convolution, stride 1, no padding: `[batch, c, h, w] -> [batch, o, h - k + 1, w - k + 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Conv2d {
    /// Weight `[out, in, k, k]`.
    pub weight: Param,
    /// Bias `[out]`.
    pub bias: Param,
    kernel: usize,
}

impl Conv2d {
    /// PyTorch's default initialisation: U(-1/sqrt(in k k), 1/sqrt(in k k)).
    pub fn new(
        name: &str,
        inputs: usize,
        outputs: usize,
        kernel: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let bound = 1.0 / ((inputs * kernel * kernel) as f32).sqrt();
        Self {
            weight: Param::uniform(
                format!("{name}.weight"),
                &[outputs, inputs, kernel, kernel],
                bound,
                rng,
            ),
            bias: Param::uniform(format!("{name}.bias"), &[outputs], bound, rng),
            kernel,
        }
    }

    /// Input channels.
    pub fn in_channels(&self) -> usize {
        self.weight.shape[1]
    }

    /// Output channels.
    pub fn out_channels(&self) -> usize {
        self.weight.shape[0]
    }

    /// Output spatial size for an `h x w` input.
    pub fn output_size(&self, h: usize, w: usize) -> (usize, usize) {
        (h + 1 - self.kernel, w + 1 - self.kernel)
    }

    /// im2col: `cols [batch * oh * ow, c * k * k]`.
    fn im2col(&self, x: &[f32], batch: usize, h: usize, w: usize, cols: &mut Vec<f32>) {
        let (c, k) = (self.in_channels(), self.kernel);
        let (oh, ow) = self.output_size(h, w);
        let ckk = c * k * k;
        cols.resize(batch * oh * ow * ckk, 0.0);
        for b in 0..batch {
            let xb = &x[b * c * h * w..(b + 1) * c * h * w];
            for oy in 0..oh {
                for ox in 0..ow {
                    let row = &mut cols[((b * oh + oy) * ow + ox) * ckk..][..ckk];
                    let mut idx = 0;
                    for ch in 0..c {
                        for ky in 0..k {
                            let src = &xb[ch * h * w + (oy + ky) * w + ox..];
                            copy_kernel_row(&mut row[idx..], src, k);
                            idx += k;
                        }
                    }
                }
            }
        }
    }

    /// Forward; `cols` is scratch that the backward pass needs again (keep it).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        x: &[f32],
        batch: usize,
        h: usize,
        w: usize,
        y: &mut [f32],
        cols: &mut Vec<f32>,
        tmp: &mut Vec<f32>,
        par: Par,
    ) {
        let (o, k) = (self.out_channels(), self.kernel);
        let (oh, ow) = self.output_size(h, w);
        let ckk = self.in_channels() * k * k;
        self.im2col(x, batch, h, w, cols);
        let rows = batch * oh * ow;
        let pos = oh * ow;
        if batch <= PER_SAMPLE_CONV_BATCH {
            // A control step's few samples: each sample's product is written in the output's
            // own layout, `[o, pos] = weight [o, ckk] x cols^T`, with no transpose after it
            // (that scatter was half of a batch-1 convolution's time).
            for b in 0..batch {
                let yb = &mut y[b * o * pos..(b + 1) * o * pos];
                gemm(
                    yb,
                    o,
                    pos,
                    ckk,
                    &self.weight.value,
                    false,
                    &cols[b * pos * ckk..(b + 1) * pos * ckk],
                    true,
                    false,
                    par,
                );
                for (row, &bias) in yb.chunks_exact_mut(pos).zip(&self.bias.value) {
                    row.iter_mut().for_each(|v| *v += bias);
                }
            }
            return;
        }
        tmp.resize(rows * o, 0.0);
        gemm(
            tmp,
            rows,
            o,
            ckk,
            cols,
            false,
            &self.weight.value,
            true,
            false,
            par,
        );
        // [b, pos, o] -> [b, o, pos] plus bias.
        for b in 0..batch {
            for p in 0..pos {
                let src = &tmp[(b * pos + p) * o..][..o];
                for (ch, &v) in src.iter().enumerate() {
                    y[(b * o + ch) * pos + p] = v + self.bias.value[ch];
                }
            }
        }
    }

    /// Backward from the `cols` of the forward pass; accumulates parameter gradients and writes
    /// `dx` when given.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &mut self,
        cols: &[f32],
        dy: &[f32],
        batch: usize,
        h: usize,
        w: usize,
        dx: Option<&mut [f32]>,
        tmp: &mut Vec<f32>,
        dcols: &mut Vec<f32>,
        par: Par,
    ) {
        let (c, o, k) = (self.in_channels(), self.out_channels(), self.kernel);
        let (oh, ow) = self.output_size(h, w);
        let (pos, ckk) = (oh * ow, c * k * k);
        let rows = batch * pos;
        tmp.resize(rows * o, 0.0);
        for b in 0..batch {
            for ch in 0..o {
                let src = &dy[(b * o + ch) * pos..][..pos];
                let mut sum = 0.0;
                for (p, &v) in src.iter().enumerate() {
                    tmp[(b * pos + p) * o + ch] = v;
                    sum += v;
                }
                self.bias.grad[ch] += sum;
            }
        }
        gemm(
            &mut self.weight.grad,
            o,
            ckk,
            rows,
            tmp,
            true,
            cols,
            false,
            true,
            par,
        );
        if let Some(dx) = dx {
            dcols.resize(rows * ckk, 0.0);
            gemm(
                dcols,
                rows,
                ckk,
                o,
                tmp,
                false,
                &self.weight.value,
                false,
                false,
                par,
            );
            dx.fill(0.0);
            for b in 0..batch {
                let dxb = &mut dx[b * c * h * w..(b + 1) * c * h * w];
                for oy in 0..oh {
                    for ox in 0..ow {
                        let row = &dcols[((b * oh + oy) * ow + ox) * ckk..][..ckk];
                        let mut idx = 0;
                        for ch in 0..c {
                            for ky in 0..k {
                                let dst = &mut dxb[ch * h * w + (oy + ky) * w + ox..][..k];
                                for (d, &v) in dst.iter_mut().zip(&row[idx..idx + k]) {
                                    *d += v;
                                }
                                idx += k;
                            }
                        }
                    }
                }
            }
        }
    }
}

impl Module for Conv2d {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        f(&self.weight);
        f(&self.bias);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        f(&mut self.weight);
        f(&mut self.bias);
    }
}

/// 2 x 2 max pooling with stride 2 (floor): `[batch, c, h, w] -> [batch, c, h / 2, w / 2]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MaxPool2d;

impl MaxPool2d {
    /// Output size for an `h x w` input.
    pub fn output_size(h: usize, w: usize) -> (usize, usize) {
        (h / 2, w / 2)
    }

    /// Forward; `argmax` (one index into `x` per output) is kept for the backward pass.
    pub fn forward(
        x: &[f32],
        batch_channels: usize,
        h: usize,
        w: usize,
        y: &mut [f32],
        argmax: &mut Vec<u32>,
    ) {
        let (oh, ow) = Self::output_size(h, w);
        argmax.resize(batch_channels * oh * ow, 0);
        for bc in 0..batch_channels {
            let base = bc * h * w;
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut best = base + 2 * oy * w + 2 * ox;
                    for (dy, dx) in [(0, 1), (1, 0), (1, 1)] {
                        let i = base + (2 * oy + dy) * w + 2 * ox + dx;
                        if x[i] > x[best] {
                            best = i;
                        }
                    }
                    let o = (bc * oh + oy) * ow + ox;
                    y[o] = x[best];
                    argmax[o] = best as u32;
                }
            }
        }
    }

    /// Backward: routes each output gradient to the input that won.
    pub fn backward(dy: &[f32], argmax: &[u32], dx: &mut [f32]) {
        dx.fill(0.0);
        for (&g, &i) in dy.iter().zip(argmax) {
            dx[i as usize] += g;
        }
    }
}

/// A GRU cell with PyTorch's equations and layout (gates r, z, n):
/// `r = s(W_ir x + b_ir + W_hr h + b_hr)`, `z = s(W_iz x + b_iz + W_hz h + b_hz)`,
/// `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`, `h' = (1 - z) n + z h`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gru {
    /// `[3 hidden, input]`.
    pub weight_ih: Param,
    /// `[3 hidden, hidden]`.
    pub weight_hh: Param,
    /// `[3 hidden]`.
    pub bias_ih: Param,
    /// `[3 hidden]`.
    pub bias_hh: Param,
}

/// What one GRU step keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct GruStepCache {
    /// Input `[batch, input]`.
    pub x: Vec<f32>,
    /// Previous hidden state `[batch, hidden]`.
    pub h: Vec<f32>,
    /// Gates r, z, n and the hidden part of n's pre-activation, each `[batch, hidden]`.
    pub r: Vec<f32>,
    /// Update gate.
    pub z: Vec<f32>,
    /// Candidate state.
    pub n: Vec<f32>,
    /// `W_hn h + b_hn`.
    pub hn: Vec<f32>,
}

/// Scratch buffers of a GRU step, reused across calls.
#[derive(Debug, Clone, Default)]
pub struct GruScratch {
    gi: Vec<f32>,
    gh: Vec<f32>,
    gates: GruStepCache,
    /// `weight_hh` transposed (`[hidden, 3 hidden]`) for a sequence's recurrent products.
    weight_hh_t: Vec<f32>,
}

/// Sequences at least this long get the recurrent weight transposed once for their steps.
const TRANSPOSE_FROM_STEPS: usize = 4;

/// `dst [cols, rows] = src [rows, cols]^T`, in tiles that stay in the L1 cache.
fn transpose_into(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
    const TILE: usize = 32;
    dst.resize(rows * cols, 0.0);
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for r in r0..(r0 + TILE).min(rows) {
                for c in c0..(c0 + TILE).min(cols) {
                    dst[c * rows + r] = src[r * cols + c];
                }
            }
        }
    }
}

/// The GRU cell's gates for `batch` rows of input and hidden projections `gi`, `gh`
/// (`[batch, 3 hidden]`, biases included) and previous memory `h`: `h_new`, and r, z, n and
/// the hidden part of n's pre-activation into `gates`.
fn apply_gates(
    hd: usize,
    gi_all: &[f32],
    gh_all: &[f32],
    h: &[f32],
    batch: usize,
    h_new: &mut [f32],
    gates: &mut GruStepCache,
) {
    let g = 3 * hd;
    for v in [&mut gates.r, &mut gates.z, &mut gates.n, &mut gates.hn] {
        v.resize(batch * hd, 0.0);
    }
    // Separate passes over contiguous rows, compiled for the CPU's widest vectors: the
    // gates vectorise (no library call in them).
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            for b in 0..batch {
                let gi = &gi_all[b * g..(b + 1) * g];
                let gh = &gh_all[b * g..(b + 1) * g];
                let rows = b * hd..(b + 1) * hd;
                let r = &mut gates.r[rows.clone()];
                for ((r, &a), &c) in r.iter_mut().zip(&gi[..hd]).zip(&gh[..hd]) {
                    *r = sigmoid(a + c);
                }
                let z = &mut gates.z[rows.clone()];
                for ((z, &a), &c) in z.iter_mut().zip(&gi[hd..2 * hd]).zip(&gh[hd..2 * hd]) {
                    *z = sigmoid(a + c);
                }
                let hn = &mut gates.hn[rows.clone()];
                hn.copy_from_slice(&gh[2 * hd..]);
                let n = &mut gates.n[rows.clone()];
                for (((n, &a), &hn), &r) in
                    n.iter_mut().zip(&gi[2 * hd..]).zip(hn.iter()).zip(r.iter())
                {
                    *n = tanh(a + r * hn);
                }
                let out = &mut h_new[rows.clone()];
                for (((o, &n), &z), &h) in out
                    .iter_mut()
                    .zip(n.iter())
                    .zip(z.iter())
                    .zip(&h[rows.clone()])
                {
                    *o = (1.0 - z) * n + z * h;
                }
            }
        },
    );
}

impl Gru {
    /// PyTorch's default initialisation: U(-1/sqrt(hidden), 1/sqrt(hidden)) everywhere.
    pub fn new(name: &str, inputs: usize, hidden: usize, rng: &mut impl Rng) -> Self {
        let bound = 1.0 / (hidden as f32).sqrt();
        Self {
            weight_ih: Param::uniform(
                format!("{name}.weight_ih_l0"),
                &[3 * hidden, inputs],
                bound,
                rng,
            ),
            weight_hh: Param::uniform(
                format!("{name}.weight_hh_l0"),
                &[3 * hidden, hidden],
                bound,
                rng,
            ),
            bias_ih: Param::uniform(format!("{name}.bias_ih_l0"), &[3 * hidden], bound, rng),
            bias_hh: Param::uniform(format!("{name}.bias_hh_l0"), &[3 * hidden], bound, rng),
        }
    }

    /// Hidden width.
    pub fn hidden(&self) -> usize {
        self.weight_hh.shape[1]
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.weight_ih.shape[1]
    }

    /// One step for a batch: `h_new = cell(x, h)`. With `cache`, keeps what the backward needs.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        x: &[f32],
        h: &[f32],
        batch: usize,
        h_new: &mut [f32],
        scratch: &mut GruScratch,
        cache: Option<&mut GruStepCache>,
        par: Par,
    ) {
        let (i, hd) = (self.inputs(), self.hidden());
        let g = 3 * hd;
        scratch.gi.resize(batch * g, 0.0);
        scratch.gh.resize(batch * g, 0.0);
        for row in scratch.gi.chunks_exact_mut(g) {
            row.copy_from_slice(&self.bias_ih.value);
        }
        for row in scratch.gh.chunks_exact_mut(g) {
            row.copy_from_slice(&self.bias_hh.value);
        }
        gemm(
            &mut scratch.gi,
            batch,
            g,
            i,
            x,
            false,
            &self.weight_ih.value,
            true,
            true,
            par,
        );
        gemm(
            &mut scratch.gh,
            batch,
            g,
            hd,
            h,
            false,
            &self.weight_hh.value,
            true,
            true,
            par,
        );
        let gates = match cache {
            Some(c) => {
                c.x.clear();
                c.x.extend_from_slice(x);
                c.h.clear();
                c.h.extend_from_slice(h);
                c
            }
            None => &mut scratch.gates,
        };
        apply_gates(hd, &scratch.gi, &scratch.gh, h, batch, h_new, gates);
    }

    /// Forward over a whole time-major sequence: `x_all [steps * batch, inputs]` from memory
    /// `h0 [batch, hidden]`, every step's output into `hidden_all [steps * batch, hidden]`,
    /// and what [`Gru::sequence_backward`] needs into `caches` (one per step; their `x` is left
    /// empty: the backward takes `x_all`). The same result as [`Gru::step`] step by step, with
    /// the input projection one matrix product over every step.
    #[allow(clippy::too_many_arguments)]
    pub fn sequence_forward(
        &self,
        x_all: &[f32],
        h0: &[f32],
        steps: usize,
        batch: usize,
        hidden_all: &mut [f32],
        caches: &mut [GruStepCache],
        scratch: &mut GruScratch,
        par: Par,
    ) {
        let (i, hd) = (self.inputs(), self.hidden());
        let g = 3 * hd;
        let rows = steps * batch;
        scratch.gi.resize(rows * g, 0.0);
        for row in scratch.gi.chunks_exact_mut(g) {
            row.copy_from_slice(&self.bias_ih.value);
        }
        // A batch of a few rows has its products made by the few-row kernel (`gemm`), as
        // `Gru::step` makes them: the input projection one step at a time and the recurrent
        // weight as stored, so that the sequence is the steps to the bit at every batch.
        let few = batch <= FEW_ROWS;
        let (per_step, block) = if few { (steps, batch) } else { (1, rows) };
        for t in 0..per_step {
            gemm(
                &mut scratch.gi[t * block * g..(t + 1) * block * g],
                block,
                g,
                i,
                &x_all[t * block * i..(t + 1) * block * i],
                false,
                &self.weight_ih.value,
                true,
                true,
                par,
            );
        }
        scratch.gh.resize(batch * g, 0.0);
        // The recurrent product of more rows streams the whole weight each step; stored
        // `[hidden, 3 hidden]` it needs no repacking (same products, same bits: 2-3x faster at
        // batch 4 on AVX-512 through faer, before the few-row kernel).
        let mut weight_hh_t = std::mem::take(&mut scratch.weight_hh_t);
        let (weight_hh, trans_b): (&[f32], bool) = if steps >= TRANSPOSE_FROM_STEPS && !few {
            transpose_into(&self.weight_hh.value, g, hd, &mut weight_hh_t);
            (&weight_hh_t, false)
        } else {
            (&self.weight_hh.value, true)
        };
        for (t, cache) in caches.iter_mut().enumerate().take(steps) {
            let (before, after) = hidden_all.split_at_mut(t * batch * hd);
            let prev: &[f32] = if t == 0 {
                h0
            } else {
                &before[(t - 1) * batch * hd..]
            };
            for row in scratch.gh.chunks_exact_mut(g) {
                row.copy_from_slice(&self.bias_hh.value);
            }
            gemm(
                &mut scratch.gh,
                batch,
                g,
                hd,
                prev,
                false,
                weight_hh,
                trans_b,
                true,
                par,
            );
            cache.x.clear();
            cache.h.clear();
            cache.h.extend_from_slice(prev);
            apply_gates(
                hd,
                &scratch.gi[t * batch * g..(t + 1) * batch * g],
                &scratch.gh,
                prev,
                batch,
                &mut after[..batch * hd],
                cache,
            );
        }
        scratch.weight_hh_t = weight_hh_t;
    }

    /// Backward of one step: given `dh_new`, accumulates parameter gradients, writes `dx`
    /// (when given) and `dh` (the gradient for the previous hidden state).
    #[allow(clippy::too_many_arguments)]
    pub fn step_backward(
        &mut self,
        cache: &GruStepCache,
        dh_new: &[f32],
        batch: usize,
        dx: Option<&mut [f32]>,
        dh: &mut [f32],
        scratch: &mut GruScratch,
        par: Par,
    ) {
        let (i, hd) = (self.inputs(), self.hidden());
        let g = 3 * hd;
        scratch.gi.resize(batch * g, 0.0);
        scratch.gh.resize(batch * g, 0.0);
        gate_gradients(
            cache,
            dh_new,
            batch,
            hd,
            &mut scratch.gi,
            &mut scratch.gh,
            dh,
        );
        gemm(
            &mut self.weight_ih.grad,
            g,
            i,
            batch,
            &scratch.gi,
            true,
            &cache.x,
            false,
            true,
            par,
        );
        gemm(
            &mut self.weight_hh.grad,
            g,
            hd,
            batch,
            &scratch.gh,
            true,
            &cache.h,
            false,
            true,
            par,
        );
        for b in 0..batch {
            for k in 0..g {
                self.bias_ih.grad[k] += scratch.gi[b * g + k];
                self.bias_hh.grad[k] += scratch.gh[b * g + k];
            }
        }
        if let Some(dx) = dx {
            gemm(
                dx,
                batch,
                i,
                g,
                &scratch.gi,
                false,
                &self.weight_ih.value,
                false,
                false,
                par,
            );
        }
        gemm(
            dh,
            batch,
            hd,
            g,
            &scratch.gh,
            false,
            &self.weight_hh.value,
            false,
            true,
            par,
        );
    }
}

/// The gradients of one GRU step's gate pre-activations, given the gradient `dh_new` of its
/// output: into `dgi` (the input projection's, `[batch, 3 hidden]`) and `dgh` (the hidden
/// projection's), and the direct part `dh_new * z` of the previous memory's gradient into
/// `dh_prev` (the part through `W_hh` is the caller's product).
fn gate_gradients(
    cache: &GruStepCache,
    dh_new: &[f32],
    batch: usize,
    hd: usize,
    dgi: &mut [f32],
    dgh: &mut [f32],
    dh_prev: &mut [f32],
) {
    let g = 3 * hd;
    for b in 0..batch {
        let (gi, gh) = (&mut dgi[b * g..(b + 1) * g], &mut dgh[b * g..(b + 1) * g]);
        for j in 0..hd {
            let idx = b * hd + j;
            let (r, z, n, hn) = (cache.r[idx], cache.z[idx], cache.n[idx], cache.hn[idx]);
            let d = dh_new[idx];
            let dn = d * (1.0 - z);
            let dz = d * (cache.h[idx] - n);
            dh_prev[idx] = d * z;
            let dn_pre = dn * (1.0 - n * n);
            let dr = dn_pre * hn;
            let dz_pre = dz * z * (1.0 - z);
            let dr_pre = dr * r * (1.0 - r);
            gi[j] = dr_pre;
            gi[hd + j] = dz_pre;
            gi[2 * hd + j] = dn_pre;
            gh[j] = dr_pre;
            gh[hd + j] = dz_pre;
            gh[2 * hd + j] = dn_pre * r;
        }
    }
}

/// Scratch buffers of [`Gru::sequence_backward`], reused across calls.
#[derive(Debug, Clone, Default)]
pub struct GruSequenceScratch {
    dgi: Vec<f32>,
    dgh: Vec<f32>,
    h_prev: Vec<f32>,
    dh: Vec<f32>,
    carry: Vec<f32>,
}

impl Gru {
    /// Backward through a whole time-major sequence of [`Gru::step`]s (`caches[t]` from step
    /// `t`, inputs `x_all [steps * batch, inputs]`), given the gradient of every step's output
    /// `d_out [steps * batch, hidden]`: accumulates the parameter gradients and writes
    /// `dx_all`. The same result as [`Gru::step_backward`] step by step from the last, but the
    /// weight gradients and the input gradient are one matrix product each over every step
    /// (the recurrence keeps one small product per step).
    #[allow(clippy::too_many_arguments)]
    pub fn sequence_backward(
        &mut self,
        caches: &[GruStepCache],
        x_all: &[f32],
        d_out: &[f32],
        batch: usize,
        dx_all: &mut [f32],
        scratch: &mut GruSequenceScratch,
        par: Par,
    ) {
        let (i, hd) = (self.inputs(), self.hidden());
        let g = 3 * hd;
        let steps = caches.len();
        let rows = steps * batch;
        scratch.dgi.resize(rows * g, 0.0);
        scratch.dgh.resize(rows * g, 0.0);
        scratch.h_prev.resize(rows * hd, 0.0);
        scratch.dh.resize(batch * hd, 0.0);
        scratch.carry.clear();
        scratch.carry.resize(batch * hd, 0.0);
        let GruSequenceScratch {
            dgi,
            dgh,
            h_prev,
            dh,
            carry,
        } = scratch;
        for t in (0..steps).rev() {
            let c = &caches[t];
            let span = t * batch * hd..(t + 1) * batch * hd;
            h_prev[span.clone()].copy_from_slice(&c.h);
            for ((d, &a), &b) in dh.iter_mut().zip(&d_out[span]).zip(carry.iter()) {
                *d = a + b;
            }
            let (gi_t, gh_t) = (
                &mut dgi[t * batch * g..(t + 1) * batch * g],
                &mut dgh[t * batch * g..(t + 1) * batch * g],
            );
            gate_gradients(c, dh, batch, hd, gi_t, gh_t, carry);
            gemm(
                carry,
                batch,
                hd,
                g,
                gh_t,
                false,
                &self.weight_hh.value,
                false,
                true,
                par,
            );
        }
        gemm(
            &mut self.weight_ih.grad,
            g,
            i,
            rows,
            dgi,
            true,
            x_all,
            false,
            true,
            par,
        );
        gemm(
            &mut self.weight_hh.grad,
            g,
            hd,
            rows,
            dgh,
            true,
            h_prev,
            false,
            true,
            par,
        );
        for (row_i, row_h) in dgi.chunks_exact(g).zip(dgh.chunks_exact(g)) {
            for ((bi, bh), (&a, &b)) in self
                .bias_ih
                .grad
                .iter_mut()
                .zip(self.bias_hh.grad.iter_mut())
                .zip(row_i.iter().zip(row_h))
            {
                *bi += a;
                *bh += b;
            }
        }
        gemm(
            dx_all,
            rows,
            i,
            g,
            dgi,
            false,
            &self.weight_ih.value,
            false,
            false,
            par,
        );
    }
}

impl Module for Gru {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        f(&self.weight_ih);
        f(&self.weight_hh);
        f(&self.bias_ih);
        f(&self.bias_hh);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        f(&mut self.weight_ih);
        f(&mut self.weight_hh);
        f(&mut self.bias_ih);
        f(&mut self.bias_hh);
    }
}

#[cfg(test)]
mod gru_tests {
    use super::*;
    use crate::param::Module;
    use rand::SeedableRng;

    #[test]
    fn the_sequence_forward_is_the_step_by_step_forward_to_the_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // Wide enough for the products' SIMD kernels; long enough for the transposed weight
        // (and one sequence too short for it).
        // A batch of a few rows (the few-row kernel's products) and a larger one (faer's).
        let (inputs, hidden) = (24, 80);
        let gru = Gru::new("g", inputs, hidden, &mut rng);
        for (batch, steps) in [4, FEW_ROWS + 2]
            .into_iter()
            .flat_map(|b| [(b, TRANSPOSE_FROM_STEPS - 1), (b, 9)])
        {
            let x: Vec<f32> = (0..steps * batch * inputs)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let h0: Vec<f32> = (0..batch * hidden)
                .map(|_| rng.random_range(-0.5..0.5))
                .collect();
            let mut scratch = GruScratch::default();
            let mut stepped = Vec::new();
            let mut h = h0.clone();
            for t in 0..steps {
                let mut next = vec![0.0; batch * hidden];
                let xt = &x[t * batch * inputs..(t + 1) * batch * inputs];
                gru.step(xt, &h, batch, &mut next, &mut scratch, None, Par::Seq);
                stepped.extend_from_slice(&next);
                h = next;
            }
            let mut whole = vec![0.0f32; steps * batch * hidden];
            let mut caches = vec![GruStepCache::default(); steps];
            gru.sequence_forward(
                &x,
                &h0,
                steps,
                batch,
                &mut whole,
                &mut caches,
                &mut GruScratch::default(),
                Par::Seq,
            );
            assert_eq!(whole, stepped, "batch {batch}, {steps} steps");
        }
    }

    #[test]
    fn transposing_in_tiles_is_a_transpose() {
        let (rows, cols) = (37, 70);
        let src: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
        let mut dst = Vec::new();
        transpose_into(&src, rows, cols, &mut dst);
        for r in 0..rows {
            for c in 0..cols {
                assert_eq!(dst[c * rows + r], src[r * cols + c]);
            }
        }
    }

    #[test]
    fn the_sequence_backward_is_the_step_by_step_backward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (inputs, hidden, steps, batch) = (5, 7, 6, 3);
        let gru = Gru::new("g", inputs, hidden, &mut rng);
        let x: Vec<f32> = (0..steps * batch * inputs)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let d_out: Vec<f32> = (0..steps * batch * hidden)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut caches = vec![GruStepCache::default(); steps];
        let mut scratch = GruScratch::default();
        let mut h = vec![0.0f32; batch * hidden];
        for (t, cache) in caches.iter_mut().enumerate() {
            let mut next = vec![0.0; batch * hidden];
            let xt = &x[t * batch * inputs..(t + 1) * batch * inputs];
            gru.step(
                xt,
                &h,
                batch,
                &mut next,
                &mut scratch,
                Some(cache),
                Par::Seq,
            );
            h = next;
        }
        // Step by step, from the last step.
        let mut a = gru.clone();
        a.zero_grad();
        let mut dx_a = vec![0.0f32; steps * batch * inputs];
        let mut carry = vec![0.0f32; batch * hidden];
        for t in (0..steps).rev() {
            let dh: Vec<f32> = d_out[t * batch * hidden..(t + 1) * batch * hidden]
                .iter()
                .zip(&carry)
                .map(|(a, b)| a + b)
                .collect();
            let mut prev = vec![0.0f32; batch * hidden];
            let dx = &mut dx_a[t * batch * inputs..(t + 1) * batch * inputs];
            a.step_backward(
                &caches[t],
                &dh,
                batch,
                Some(dx),
                &mut prev,
                &mut scratch,
                Par::Seq,
            );
            carry = prev;
        }
        let mut b = gru.clone();
        b.zero_grad();
        let mut dx_b = vec![0.0f32; steps * batch * inputs];
        let mut seq = GruSequenceScratch::default();
        b.sequence_backward(&caches, &x, &d_out, batch, &mut dx_b, &mut seq, Par::Seq);
        let close = |p: &[f32], q: &[f32]| {
            p.iter()
                .zip(q)
                .all(|(p, q)| (p - q).abs() <= 1e-5 * p.abs().max(1.0))
        };
        assert!(close(&dx_a, &dx_b));
        let (mut ga, mut gb) = (Vec::new(), Vec::new());
        a.visit(&mut |p| ga.extend_from_slice(&p.grad));
        b.visit(&mut |p| gb.extend_from_slice(&p.grad));
        assert!(close(&ga, &gb));
        assert!(ga.iter().any(|g| *g != 0.0));
    }
}

#[cfg(test)]
mod linear_grad_layout_tests {
    use super::*;
    use rand::SeedableRng;

    /// A layer's block weight gradient in the transposed layout is the `[out, in]` one to the
    /// bit, over depths that cross the products' 512-row panels and widths that cross their
    /// row chunks, and `add_transposed` puts it back where it belongs.
    #[test]
    fn the_transposed_block_gradient_is_the_plain_one_to_the_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for (i, o, rows) in [
            (270, 512, 1024),
            (20, 16, 452),
            (348, 128, 1300),
            (45, 64, 7),
        ] {
            let layer = Linear::new("l", i, o, &mut rng);
            assert!(layer.block_grad_transposed(), "{i} -> {o}");
            let x: Vec<f32> = (0..rows * i).map(|_| rng.random_range(-1.0..1.0)).collect();
            let dy: Vec<f32> = (0..rows * o).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut dw_t = vec![0.0; o * i];
            let mut db = vec![0.0; o];
            layer.backward_rows_into(&x, &dy, rows, &mut dw_t, &mut db, None, Par::Seq);
            let mut plain = vec![0.0; o * i];
            gemm(
                &mut plain,
                o,
                i,
                rows,
                &dy,
                true,
                &x,
                false,
                false,
                Par::Seq,
            );
            let mut back = vec![0.0; o * i];
            add_transposed(&mut back, &dw_t, o, i);
            assert!(
                back.iter()
                    .zip(&plain)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{i} -> {o} over {rows} rows"
            );
            let want_db: Vec<f32> = (0..o)
                .map(|c| (0..rows).fold(0.0, |s, r| s + dy[r * o + c]))
                .collect();
            assert_eq!(db, want_db);
        }
        // Aligned input widths keep the weight's own layout.
        assert!(!Linear::new("l", 512, 256, &mut rng).block_grad_transposed());
        assert!(!Linear::new("l", 128, 12, &mut rng).block_grad_transposed());
    }
}
