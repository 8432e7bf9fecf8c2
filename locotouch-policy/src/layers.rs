//! Layers with forward and hand-written backward passes.
//!
//! Every layer works on row-major batches. A backward pass **accumulates** parameter
//! gradients (call [`Module::zero_grad`](crate::Module::zero_grad) between steps) and writes
//! the input gradient when asked for it.

use rand::Rng;

use crate::param::{Module, Param};
use crate::tensor::{Par, gemm};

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

/// `exp(x) - 1` for `x <= 0` without a library call, so that the ELU loop vectorises:
/// Cody-Waite range reduction `x = n ln 2 + r` and a degree-7 polynomial for `exp(r) - 1`
/// (absolute error below 2e-7 on [-87, 0]; below -87 the result is -1).
#[inline(always)]
fn expm1_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting rounds to an integer
    let x = x.clamp(-87.0, 0.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    // The integer n sits in the low mantissa bits of t: integer arithmetic only, so the loop
    // vectorises (a float-to-int `as` conversion saturates and blocks that).
    let n_int = t.to_bits().wrapping_sub(ROUND.to_bits());
    let r = x - n * LN2_HI - n * LN2_LO;
    // exp(r) - 1 = r + r^2/2 + ... + r^7/5040 on |r| <= ln2 / 2.
    let p = r
        * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let scale = f32::from_bits(n_int.wrapping_add(127) << 23);
    // exp(x) - 1 = 2^n (exp(r) - 1) + (2^n - 1).
    scale * p + (scale - 1.0)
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
                || {
                    y.iter_mut().zip(x).for_each(|(y, &x)| {
                        let e = expm1_nonpositive(x);
                        // NaN takes the `x` branch, so it propagates.
                        *y = if x <= 0.0 { e } else { x };
                    })
                },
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
                || {
                    x.iter_mut().for_each(|x| {
                        let e = expm1_nonpositive(*x);
                        *x = if *x <= 0.0 { e } else { *x };
                    })
                },
            ),
            Activation::Relu => x.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Identity => {}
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
        gemm(
            &mut self.weight.grad,
            o,
            i,
            batch,
            dy,
            true,
            x,
            false,
            true,
            par,
        );
        for row in dy.chunks_exact(o) {
            for (g, &d) in self.bias.grad.iter_mut().zip(row) {
                *g += d;
            }
        }
        if let Some(dx) = dx {
            gemm(
                dx,
                batch,
                i,
                o,
                dy,
                false,
                &self.weight.value,
                false,
                false,
                par,
            );
        }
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
                            let src = &xb[ch * h * w + (oy + ky) * w + ox..][..k];
                            row[idx..idx + k].copy_from_slice(src);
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
        let pos = oh * ow;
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
}

#[inline]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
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
        let mut store = cache;
        if let Some(c) = store.as_deref_mut() {
            c.x.clear();
            c.x.extend_from_slice(x);
            c.h.clear();
            c.h.extend_from_slice(h);
            for v in [&mut c.r, &mut c.z, &mut c.n, &mut c.hn] {
                v.resize(batch * hd, 0.0);
            }
        }
        for b in 0..batch {
            let gi = &scratch.gi[b * g..(b + 1) * g];
            let gh = &scratch.gh[b * g..(b + 1) * g];
            for j in 0..hd {
                let r = sigmoid(gi[j] + gh[j]);
                let z = sigmoid(gi[hd + j] + gh[hd + j]);
                let hn = gh[2 * hd + j];
                let n = (gi[2 * hd + j] + r * hn).tanh();
                let idx = b * hd + j;
                h_new[idx] = (1.0 - z) * n + z * h[idx];
                if let Some(c) = store.as_deref_mut() {
                    c.r[idx] = r;
                    c.z[idx] = z;
                    c.n[idx] = n;
                    c.hn[idx] = hn;
                }
            }
        }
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
        for b in 0..batch {
            for j in 0..hd {
                let idx = b * hd + j;
                let (r, z, n, hn) = (cache.r[idx], cache.z[idx], cache.n[idx], cache.hn[idx]);
                let d = dh_new[idx];
                let dn = d * (1.0 - z);
                let dz = d * (cache.h[idx] - n);
                dh[idx] = d * z;
                let dn_pre = dn * (1.0 - n * n);
                let dr = dn_pre * hn;
                let dz_pre = dz * z * (1.0 - z);
                let dr_pre = dr * r * (1.0 - r);
                let (gi, gh) = (
                    &mut scratch.gi[b * g..(b + 1) * g],
                    &mut scratch.gh[b * g..(b + 1) * g],
                );
                gi[j] = dr_pre;
                gi[hd + j] = dz_pre;
                gi[2 * hd + j] = dn_pre;
                gh[j] = dr_pre;
                gh[hd + j] = dz_pre;
                gh[2 * hd + j] = dn_pre * r;
            }
        }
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
