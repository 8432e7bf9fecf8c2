//! Row-major buffers and the GEMM that every layer uses (faer underneath).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef};

pub use faer::Par;

/// How many threads the matrix products may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Threads {
    /// One thread (no thread pool).
    Single,
    /// `n` threads on rayon's global pool.
    Count(usize),
}

impl Threads {
    /// The faer parallelism for this setting.
    pub fn par(self) -> Par {
        match self {
            Threads::Single | Threads::Count(0 | 1) => Par::Seq,
            Threads::Count(n) => Par::rayon(n),
        }
    }
}

/// `c (m x n) = op(a) op(b) [+ c]`, all row-major. `op(a)` is `a` (`m x k`) or, with
/// `trans_a`, the transpose of `a` stored as `k x m`; likewise `b` (`k x n`, or `n x k`).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn gemm(
    c: &mut [f32],
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    trans_a: bool,
    b: &[f32],
    trans_b: bool,
    accumulate: bool,
    par: Par,
) {
    debug_assert_eq!(c.len(), m * n);
    debug_assert_eq!(a.len(), m * k);
    debug_assert_eq!(b.len(), k * n);
    // Small products (batch-1 control steps) lose more to thread hand-off than they gain.
    let par = if m * n * k < (1 << 20) { Par::Seq } else { par };
    let beta = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    let dst = MatMut::from_row_major_slice_mut(c, m, n);
    let a = if trans_a {
        MatRef::from_row_major_slice(a, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(a, m, k)
    };
    let b = if trans_b {
        MatRef::from_row_major_slice(b, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(b, k, n)
    };
    if k == 0 {
        if !accumulate {
            c_fill_zero(dst);
        }
        return;
    }
    matmul(dst, beta, a, b, 1.0f32, par);
}

fn c_fill_zero(mut m: MatMut<'_, f32>) {
    m.fill(0.0);
}

/// How many blocks of rows a batch is split into for `par`: one per thread, each of at least
/// [`MIN_ROWS_PER_THREAD`] rows (one block: run on the calling thread, the products left to
/// `par`). Row blocks give every thread whole rows through a whole network (products and
/// activations), which the GEMM's own threading does not; results are the same whatever the
/// split, since rows do not interact.
pub(crate) fn row_chunks(batch: usize, par: Par) -> usize {
    par.degree().min(batch / MIN_ROWS_PER_THREAD).max(1)
}

/// Fewest rows a thread gets in a row-split forward pass.
pub(crate) const MIN_ROWS_PER_THREAD: usize = 256;

/// Resizes `v` to `len` (growing only when needed; contents unspecified).
#[inline]
pub(crate) fn ensure_len(v: &mut Vec<f32>, len: usize) {
    if v.len() != len {
        v.resize(len, 0.0);
    }
}

/// Grows `v` to at least `len` (never shrinks it; contents unspecified), for scratch that is
/// used as slices of varying length.
#[inline]
pub(crate) fn ensure_at_least(v: &mut Vec<f32>, len: usize) {
    if v.len() < len {
        v.resize(len, 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_matches_a_naive_product_in_every_transpose_mode() {
        let (m, n, k) = (3, 4, 5);
        let a: Vec<f32> = (0..m * k).map(|i| i as f32 * 0.1 - 0.7).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut naive = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                naive[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        let at: Vec<f32> = (0..k * m)
            .map(|idx| {
                let (p, i) = (idx / m, idx % m);
                a[i * k + p]
            })
            .collect();
        let bt: Vec<f32> = (0..n * k)
            .map(|idx| {
                let (j, p) = (idx / k, idx % k);
                b[p * n + j]
            })
            .collect();
        for (aa, ta) in [(&a, false), (&at, true)] {
            for (bb, tb) in [(&b, false), (&bt, true)] {
                let mut c = vec![1.0f32; m * n];
                gemm(&mut c, m, n, k, aa, ta, bb, tb, false, Par::Seq);
                for (x, y) in c.iter().zip(&naive) {
                    assert!((x - y).abs() < 1e-5);
                }
                gemm(&mut c, m, n, k, aa, ta, bb, tb, true, Par::Seq);
                for (x, y) in c.iter().zip(&naive) {
                    assert!((x - 2.0 * y).abs() < 1e-4);
                }
            }
        }
    }
}
