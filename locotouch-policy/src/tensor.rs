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
    if k == 0 {
        if !accumulate {
            c.fill(0.0);
        }
        return;
    }
    let few = m <= FEW_ROWS;
    // A product of a few rows (a batch-1 control step) streams the whole weight for little
    // arithmetic. A large one is computed in two halves of its output columns, always: in a
    // team of two threads (`pair`, a runtime with two threads) each member computes one and
    // they trade; otherwise one after the other. Either way the bits are the same.
    let split = few && n >= 2 * COLUMN_ALIGN && m * n * k >= SPLIT_MIN_PRODUCT;
    let half = (n / 2).next_multiple_of(COLUMN_ALIGN);
    let rank = if split { crate::pair::rank() } else { None };
    // This member's column ranges: both halves, one after the other, without a team.
    let computes = |member: usize| rank.is_none_or(|r| r == member);
    if few && !trans_a && trans_b {
        // Rows of `b` stored contiguously (a layer's weight): dot products, every output
        // computed alike whatever the range it falls in.
        if split {
            for (member, cols) in [(0, 0..half), (1, half..n)] {
                if computes(member) {
                    few_rows_dot(c, m, n, k, a, b, accumulate, cols);
                }
            }
        } else {
            few_rows_dot(c, m, n, k, a, b, accumulate, 0..n);
        }
    } else {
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
        if split {
            let (dst_left, dst_right) = dst.split_at_col_mut(half);
            let (b_left, b_right) = b.split_at_col(half);
            if computes(0) {
                matmul(dst_left, beta, a, b_left, 1.0f32, Par::Seq);
            }
            if computes(1) {
                matmul(dst_right, beta, a, b_right, 1.0f32, Par::Seq);
            }
        } else {
            // Other small products lose more to thread hand-off than they gain.
            let par = if m * n * k < (1 << 20) { Par::Seq } else { par };
            matmul(dst, beta, a, b, 1.0f32, par);
        }
    }
    if rank.is_some() {
        crate::pair::trade(c, m, n, half);
    }
}

/// `c[r, j] (+)= sum_p a[r, p] b[j, p]` for the rows `r < m <= 4` of `a` (`m x k`, row-major)
/// and the output columns `j` in `cols`, `b` stored `n x k` (a layer's weight, `[out, in]`):
/// dot products of contiguous rows in the widest vectors the CPU has (pulp's dispatch, as
/// the activations). Four rows of `b` are read at a time and each is used for every row of
/// `a`, so the weight is streamed once. Every output is computed by the same sequence of
/// operations (lane-wise fused multiply-adds in order, the tail through a zero-padded load,
/// then one horizontal sum) wherever it falls in `cols`: a product split by columns has the
/// bits of the whole.
#[allow(clippy::too_many_arguments)]
fn few_rows_dot(
    c: &mut [f32],
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    accumulate: bool,
    cols: std::ops::Range<usize>,
) {
    struct Dot<'a> {
        c: &'a mut [f32],
        m: usize,
        n: usize,
        k: usize,
        a: &'a [f32],
        b: &'a [f32],
        accumulate: bool,
        cols: std::ops::Range<usize>,
    }
    impl pulp::WithSimd for Dot<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            match self.m {
                1 => dot_rows::<S, 1>(simd, self),
                2 => dot_rows::<S, 2>(simd, self),
                3 => dot_rows::<S, 3>(simd, self),
                _ => dot_rows::<S, 4>(simd, self),
            }
        }
    }
    #[inline(always)]
    fn dot_rows<S: pulp::Simd, const M: usize>(simd: S, d: Dot<'_>) {
        let Dot {
            c,
            m: _,
            n,
            k,
            a,
            b,
            accumulate,
            cols,
        } = d;
        let x: [(&[S::f32s], &[f32]); M] =
            std::array::from_fn(|r| S::as_simd_f32s(&a[r * k..(r + 1) * k]));
        let x_tail: [S::f32s; M] = std::array::from_fn(|r| simd.partial_load_f32s(x[r].1));
        let chunks = x[0].0.len();
        let mut store = |j: usize, sums: [f32; M]| {
            for (r, s) in sums.into_iter().enumerate() {
                let out = &mut c[r * n + j];
                *out = if accumulate { *out + s } else { s };
            }
        };
        let mut j = cols.start;
        while j + 4 <= cols.end {
            let w: [(&[S::f32s], &[f32]); 4] =
                std::array::from_fn(|q| S::as_simd_f32s(&b[(j + q) * k..(j + q + 1) * k]));
            let mut acc = [[simd.splat_f32s(0.0); 4]; M];
            for i in 0..chunks {
                for q in 0..4 {
                    let wv = w[q].0[i];
                    for r in 0..M {
                        acc[r][q] = simd.mul_add_f32s(x[r].0[i], wv, acc[r][q]);
                    }
                }
            }
            for q in 0..4 {
                let wt = simd.partial_load_f32s(w[q].1);
                let mut sums = [0.0; M];
                for r in 0..M {
                    sums[r] = simd.reduce_sum_f32s(simd.mul_add_f32s(x_tail[r], wt, acc[r][q]));
                }
                store(j + q, sums);
            }
            j += 4;
        }
        while j < cols.end {
            let (w, w_tail) = S::as_simd_f32s(&b[j * k..(j + 1) * k]);
            let mut acc = [simd.splat_f32s(0.0); M];
            for (i, &wv) in w.iter().enumerate() {
                for r in 0..M {
                    acc[r] = simd.mul_add_f32s(x[r].0[i], wv, acc[r]);
                }
            }
            let wt = simd.partial_load_f32s(w_tail);
            let mut sums = [0.0; M];
            for r in 0..M {
                sums[r] = simd.reduce_sum_f32s(simd.mul_add_f32s(x_tail[r], wt, acc[r]));
            }
            store(j, sums);
            j += 1;
        }
    }
    debug_assert!(m <= FEW_ROWS && cols.end <= n);
    if m == 0 || cols.is_empty() {
        return;
    }
    pulp::Arch::new().dispatch(Dot {
        c,
        m,
        n,
        k,
        a,
        b,
        accumulate,
        cols,
    });
}

/// Products of at most this many rows are split by output columns (see [`gemm`]).
pub(crate) const FEW_ROWS: usize = 4;
/// The smallest such product (`m n k`) that is split: below it a thread hand-off costs more
/// than half the product.
const SPLIT_MIN_PRODUCT: usize = 1 << 16;
/// Column halves start on a multiple of this (whole SIMD registers of f32 on AVX-512).
const COLUMN_ALIGN: usize = 16;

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
    fn the_few_rows_dot_products_match_the_library_product_and_any_column_range_its_bits() {
        for (m, n, k) in [
            (1, 1, 1),
            (1, 7, 15),
            (2, 9, 16),
            (3, 13, 17),
            (4, 70, 348),
            (1, 37, 64),
        ] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.61).cos()).collect();
            let bt: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.37).sin()).collect();
            // faer's product of the same operands.
            let mut reference = vec![0.25f32; m * n];
            matmul(
                MatMut::from_row_major_slice_mut(&mut reference, m, n),
                Accum::Add,
                MatRef::from_row_major_slice(&a, m, k),
                MatRef::from_row_major_slice(&bt, n, k).transpose(),
                1.0f32,
                Par::Seq,
            );
            let mut whole = vec![0.25f32; m * n];
            few_rows_dot(&mut whole, m, n, k, &a, &bt, true, 0..n);
            for (x, y) in whole.iter().zip(&reference) {
                assert!(
                    (x - y).abs() <= 1e-5 * (1.0 + y.abs() * k as f32),
                    "{m}x{n}x{k}: {x} against {y}"
                );
            }
            // Computed in pieces that cut the groups of four anywhere: the same bits.
            let mut pieces = vec![0.25f32; m * n];
            let cuts = [0, n / 3, n / 3 + 1, n];
            for w in cuts.windows(2) {
                few_rows_dot(&mut pieces, m, n, k, &a, &bt, true, w[0]..w[1]);
            }
            assert_eq!(whole, pieces, "{m}x{n}x{k}");
            // Replacing instead of accumulating.
            let mut replaced = vec![f32::NAN; m * n];
            few_rows_dot(&mut replaced, m, n, k, &a, &bt, false, 0..n);
            for (x, y) in replaced.iter().zip(&reference) {
                assert!((x + 0.25 - y).abs() <= 1e-5 * (1.0 + y.abs() * k as f32));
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
