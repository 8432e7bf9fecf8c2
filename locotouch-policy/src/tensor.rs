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
    if m <= FEW_ROWS && n >= 2 * COLUMN_ALIGN && m * n * k >= SPLIT_MIN_PRODUCT {
        // A product of a few rows (a batch-1 control step) streams the whole weight for little
        // arithmetic. It is computed in two halves of its output columns, always: in a team
        // of two threads (`pair`, a runtime with two threads) each member computes one and
        // they trade; otherwise one after the other. Either way the bits are the same.
        let half = (n / 2).next_multiple_of(COLUMN_ALIGN);
        let rank = crate::pair::rank();
        {
            let (dst_left, dst_right) = dst.split_at_col_mut(half);
            let (b_left, b_right) = b.split_at_col(half);
            if rank != Some(1) {
                matmul(dst_left, beta, a, b_left, 1.0f32, Par::Seq);
            }
            if rank != Some(0) {
                matmul(dst_right, beta, a, b_right, 1.0f32, Par::Seq);
            }
        }
        if rank.is_some() {
            crate::pair::trade(c, m, n, half);
        }
        return;
    }
    // Other small products lose more to thread hand-off than they gain.
    let par = if m * n * k < (1 << 20) { Par::Seq } else { par };
    matmul(dst, beta, a, b, 1.0f32, par);
}

/// Products of at most this many rows are split by output columns (see [`gemm`]).
pub(crate) const FEW_ROWS: usize = 4;
/// The smallest such product (`m n k`) that is split: below it a thread hand-off costs more
/// than half the product.
const SPLIT_MIN_PRODUCT: usize = 1 << 16;
/// Column halves start on a multiple of this (whole SIMD registers of f32 on AVX-512).
const COLUMN_ALIGN: usize = 16;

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

    #[test]
    fn a_few_rows_split_by_columns_are_the_product_with_the_same_bits_in_a_team_of_two() {
        // The batch-1 GRU's recurrent product (1 x 512 by 512 x 1536, the weight stored
        // transposed) and an odd shape whose halves do not fall on the alignment.
        for (m, n, k) in [(1, 1536, 512), (3, 301, 257)] {
            let a: Vec<f32> = (0..m * k)
                .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
                .collect();
            let bt: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let bt_copy = bt.clone();
            let naive: Vec<f64> = (0..m * n)
                .map(|idx| {
                    let (i, j) = (idx / n, idx % n);
                    (0..k)
                        .map(|p| f64::from(a[i * k + p]) * f64::from(bt[j * k + p]))
                        .sum()
                })
                .collect();
            let mut one = vec![0.5f32; m * n];
            gemm(&mut one, m, n, k, &a, false, &bt, true, false, Par::Seq);
            for (x, y) in one.iter().zip(&naive) {
                assert!((f64::from(*x) - y).abs() < 1e-3, "{x} against {y}");
            }
            // The same product in a team of two: each half computed by one member.
            let mut team = crate::pair::Team::spawn("test-helper", move |input: &mut Vec<f32>| {
                let mut c = vec![0.5f32; m * n];
                gemm(
                    &mut c,
                    m,
                    n,
                    k,
                    input,
                    false,
                    &bt_copy,
                    true,
                    false,
                    Par::Seq,
                );
            })
            .unwrap();
            let mut two = vec![0.5f32; m * n];
            team.run(
                |input| input.clone_from(&a),
                || gemm(&mut two, m, n, k, &a, false, &bt, true, false, Par::Seq),
            );
            assert_eq!(one, two, "{m} x {n} x {k}");
            // Accumulating adds the product once more.
            gemm(&mut one, m, n, k, &a, false, &bt, true, true, Par::Seq);
            for (x, y) in one.iter().zip(&naive) {
                assert!((f64::from(*x) - 2.0 * y).abs() < 2e-3);
            }
        }
    }
}
