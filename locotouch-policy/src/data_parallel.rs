//! Data-parallel backpropagation through time for the [`Student`]: a batch of sequences split
//! into fixed blocks of sequences, each block's forward and backward pass run whole on one
//! thread (on a replica of the student that holds its gradients), the blocks' gradients then
//! summed in block order.
//!
//! A training step's sequences are independent until their gradients are summed, so this is
//! the parallelism a recurrent student has: its recurrence runs step by step over a small
//! batch, where splitting each step's products over threads costs more than it gains. The
//! blocks depend on the batch alone ([`SEQUENCES_PER_BLOCK`]), never on the thread count, so
//! the result is the same to the bit on any number of threads.

use crate::error::{Result, check_len};
use crate::param::Module;
use crate::student::{Student, StudentCache};
use crate::tensor::Par;

/// Sequences per block of [`SequenceBlocks::accumulate_masked_mse`].
pub const SEQUENCES_PER_BLOCK: usize = 4;

/// The replicas and buffers of [`SequenceBlocks::accumulate_masked_mse`], kept between calls
/// so that a steady batch shape allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct SequenceBlocks {
    blocks: Vec<Block>,
    /// One student per block (past the first call), holding that block's gradients.
    replicas: Vec<Student>,
    /// The student's parameter values flattened (copied into every replica), then each
    /// replica's gradients in turn.
    values: Vec<f32>,
}

/// One block: its cache and its rows of the batch (time-major, like the batch).
#[derive(Debug, Clone, Default)]
struct Block {
    cache: StudentCache,
    proprio: Vec<f32>,
    tactile: Vec<f32>,
    labels: Vec<f32>,
    mask: Vec<f32>,
    grad: Vec<f32>,
    /// The block's sum of squared errors over its unmasked elements.
    squared_error: f64,
}

impl SequenceBlocks {
    /// Adds to `student`'s gradients those of the masked mean squared error between its
    /// actions and `labels` over a batch of `batch` sequences of `steps` steps (all arrays
    /// time-major, `[steps, batch, width]`: row `s * batch + j` is step `s` of sequence `j`;
    /// `mask` is 1 on the valid rows, 0 on padding), and returns the loss: the mean over the
    /// valid rows' action elements, as [`masked_mse`](crate::masked_mse) gives it.
    ///
    /// The sequences are taken in blocks of [`SEQUENCES_PER_BLOCK`], one thread a block where
    /// `par` has several; every sequence starts from a zero memory.
    #[allow(clippy::too_many_arguments)]
    pub fn accumulate_masked_mse(
        &mut self,
        student: &mut Student,
        proprio: &[f32],
        tactile: &[f32],
        labels: &[f32],
        mask: &[f32],
        steps: usize,
        batch: usize,
        par: Par,
    ) -> Result<f32> {
        let cfg = &student.config;
        let (p, t, a) = (cfg.proprio_dim, cfg.tactile_dim(), cfg.actions);
        let rows = steps * batch;
        check_len("student proprioception", rows * p, proprio.len())?;
        check_len("student tactile", rows * t, tactile.len())?;
        check_len("student labels", rows * a, labels.len())?;
        check_len("student mask", rows, mask.len())?;
        let valid = mask.iter().sum::<f32>() * a as f32;
        let count = batch.div_ceil(SEQUENCES_PER_BLOCK).max(1);
        self.blocks.resize_with(count, Block::default);
        // Each block's rows, its forward and backward pass, on `student` (a replica, or with
        // one block the student itself, whose gradients it then adds to directly).
        let run = |c: usize, block: &mut Block, student: &mut Student, par: Par| {
            let j0 = c * SEQUENCES_PER_BLOCK;
            let b = SEQUENCES_PER_BLOCK.min(batch - j0);
            let gather = |src: &[f32], width: usize, dst: &mut Vec<f32>| {
                dst.clear();
                for s in 0..steps {
                    let r = s * batch + j0;
                    dst.extend_from_slice(&src[r * width..(r + b) * width]);
                }
            };
            gather(proprio, p, &mut block.proprio);
            gather(tactile, t, &mut block.tactile);
            gather(labels, a, &mut block.labels);
            gather(mask, 1, &mut block.mask);
            student.forward(
                &block.proprio,
                &block.tactile,
                steps,
                b,
                None,
                &mut block.cache,
                par,
            )?;
            block.squared_error = masked_squared_error(
                block.cache.actions(),
                &block.labels,
                &block.mask,
                a,
                valid,
                &mut block.grad,
            );
            student.backward(&mut block.cache, &block.grad, par)
        };
        if count == 1 {
            run(0, &mut self.blocks[0], student, par)?;
            return Ok(mean_squared_error(self.blocks[0].squared_error, valid));
        }
        // Replicas take the student's configuration and values, and start from zero gradients.
        self.replicas.retain(|r| r.config == student.config);
        self.replicas.truncate(count);
        while self.replicas.len() < count {
            self.replicas.push(student.clone());
        }
        self.values.clear();
        student.visit(&mut |x| self.values.extend_from_slice(&x.value));
        for replica in &mut self.replicas {
            let mut k = 0;
            replica.visit_mut(&mut |x| {
                let n = x.value.len();
                x.value.copy_from_slice(&self.values[k..k + n]);
                x.grad.fill(0.0);
                k += n;
            });
        }
        let threads = par.degree();
        if threads > 1 {
            use rayon::prelude::*;
            let inner = if threads >= 2 * count {
                Par::rayon(threads / count)
            } else {
                Par::Seq
            };
            self.blocks
                .par_iter_mut()
                .zip(self.replicas.par_iter_mut())
                .enumerate()
                .map(|(c, (block, replica))| run(c, block, replica, inner))
                .collect::<Result<Vec<()>>>()?;
        } else {
            for (c, (block, replica)) in self.blocks.iter_mut().zip(&mut self.replicas).enumerate()
            {
                run(c, block, replica, Par::Seq)?;
            }
        }
        // The blocks' gradients, summed in block order.
        let mut squared_error = 0.0f64;
        for (block, replica) in self.blocks.iter().zip(&self.replicas) {
            squared_error += block.squared_error;
            let flat = &mut self.values;
            flat.clear();
            replica.visit(&mut |x| flat.extend_from_slice(&x.grad));
            let mut k = 0;
            student.visit_mut(&mut |x| {
                let n = x.grad.len();
                x.grad
                    .iter_mut()
                    .zip(&flat[k..k + n])
                    .for_each(|(g, d)| *g += d);
                k += n;
            });
        }
        Ok(mean_squared_error(squared_error, valid))
    }
}

/// The mean of a sum of squared errors over `valid` elements (0 when there are none).
pub(crate) fn mean_squared_error(squared_error: f64, valid: f32) -> f32 {
    if valid == 0.0 {
        0.0
    } else {
        (squared_error / f64::from(valid)) as f32
    }
}

/// The sum of squared errors over the unmasked rows of `[rows, width]` predictions, and its
/// gradient divided by `denominator` (the batch's count of valid elements) into `grad`.
pub(crate) fn masked_squared_error(
    pred: &[f32],
    target: &[f32],
    mask: &[f32],
    width: usize,
    denominator: f32,
    grad: &mut Vec<f32>,
) -> f64 {
    grad.clear();
    grad.resize(pred.len(), 0.0);
    if denominator == 0.0 {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for (r, &m) in mask.iter().enumerate() {
        if m == 0.0 {
            continue;
        }
        for k in r * width..(r + 1) * width {
            let d = pred[k] - target[k];
            sum += f64::from(d * d);
            grad[k] = 2.0 * d / denominator;
        }
    }
    sum
}
