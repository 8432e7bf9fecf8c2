//! Every backward pass against central finite differences.

#![allow(clippy::unwrap_used)]

use locotouch_policy::{
    Activation, Conv2d, GaussianHead, Gru, GruScratch, GruStepCache, Linear, MaxPool2d, Memory,
    Mlp, MlpCache, Module, Par, Student, StudentCache, StudentConfig,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EPS: f32 = 1e-3;

fn rand_vec(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn assert_close(what: &str, numeric: f32, analytic: f32) {
    let tol = 2e-2 * analytic.abs().max(numeric.abs()).max(0.05);
    assert!(
        (numeric - analytic).abs() <= tol,
        "{what}: numeric {numeric} vs analytic {analytic}"
    );
}

/// Checks d(loss)/d(param) for up to `per_param` elements of every parameter of `m`.
fn check_params<M: Module>(m: &mut M, loss: &mut dyn FnMut(&M) -> f32, per_param: usize) {
    let mut grads = Vec::new();
    m.visit(&mut |p| grads.push((p.name.clone(), p.grad.clone())));
    for (k, (name, grad)) in grads.iter().enumerate() {
        let n = grad.len();
        let step = (n / per_param).max(1);
        for i in (0..n).step_by(step) {
            let mut kk = 0;
            let mut orig = 0.0;
            m.visit_mut(&mut |p| {
                if kk == k {
                    orig = p.value[i];
                    p.value[i] = orig + EPS;
                }
                kk += 1;
            });
            let lp = loss(m);
            kk = 0;
            m.visit_mut(&mut |p| {
                if kk == k {
                    p.value[i] = orig - EPS;
                }
                kk += 1;
            });
            let lm = loss(m);
            kk = 0;
            m.visit_mut(&mut |p| {
                if kk == k {
                    p.value[i] = orig;
                }
                kk += 1;
            });
            assert_close(&format!("{name}[{i}]"), (lp - lm) / (2.0 * EPS), grad[i]);
        }
    }
}

fn check_input(x: &mut [f32], dx: &[f32], loss: &mut dyn FnMut(&[f32]) -> f32, samples: usize) {
    let step = (x.len() / samples).max(1);
    for i in (0..x.len()).step_by(step) {
        let orig = x[i];
        x[i] = orig + EPS;
        let lp = loss(x);
        x[i] = orig - EPS;
        let lm = loss(x);
        x[i] = orig;
        assert_close(&format!("input[{i}]"), (lp - lm) / (2.0 * EPS), dx[i]);
    }
}

#[test]
fn linear_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (b, i, o) = (3, 5, 4);
    let mut layer = Linear::new("l", i, o, &mut rng);
    let mut x = rand_vec(b * i, &mut rng);
    let w = rand_vec(b * o, &mut rng);
    let mut y = vec![0.0; b * o];
    layer.forward(&x, b, &mut y, Par::Seq);
    let mut dx = vec![0.0; b * i];
    layer.backward(&x, &w, b, Some(&mut dx), Par::Seq);
    let xc = x.clone();
    check_params(
        &mut layer,
        &mut |l: &Linear| {
            let mut y = vec![0.0; b * o];
            l.forward(&xc, b, &mut y, Par::Seq);
            dot(&y, &w)
        },
        20,
    );
    let l2 = layer.clone();
    check_input(
        &mut x,
        &dx,
        &mut |x| {
            let mut y = vec![0.0; b * o];
            l2.forward(x, b, &mut y, Par::Seq);
            dot(&y, &w)
        },
        15,
    );
}

#[test]
fn activations_backward_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for act in [Activation::Elu, Activation::Relu, Activation::Identity] {
        // Stay away from the ReLU kink.
        let mut x: Vec<f32> = rand_vec(50, &mut rng)
            .into_iter()
            .map(|v| if v.abs() < 0.01 { 0.5 } else { v })
            .collect();
        let w = rand_vec(50, &mut rng);
        let mut y = vec![0.0; 50];
        act.forward(&x, &mut y);
        let mut dx = vec![0.0; 50];
        act.backward_from_output(&y, &w, &mut dx);
        check_input(
            &mut x,
            &dx,
            &mut |x| {
                let mut y = vec![0.0; 50];
                act.forward(x, &mut y);
                dot(&y, &w)
            },
            50,
        );
    }
}

#[test]
fn mlp_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut mlp = Mlp::new(
        "m",
        &[6, 8, 7, 3],
        Activation::Elu,
        Activation::Identity,
        &mut rng,
    );
    let b = 4;
    let mut x = rand_vec(b * 6, &mut rng);
    let w = rand_vec(b * 3, &mut rng);
    let mut cache = MlpCache::default();
    mlp.forward(&x, b, &mut cache, Par::Seq);
    let mut dx = vec![0.0; b * 6];
    mlp.backward(&mut cache, &w, Some(&mut dx), Par::Seq);
    let xc = x.clone();
    check_params(
        &mut mlp,
        &mut |m: &Mlp| dot(m.forward(&xc, b, &mut MlpCache::default(), Par::Seq), &w),
        10,
    );
    let m2 = mlp.clone();
    check_input(
        &mut x,
        &dx,
        &mut |x| dot(m2.forward(x, b, &mut MlpCache::default(), Par::Seq), &w),
        24,
    );
}

#[test]
fn conv2d_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (b, c, o, h, wd, k) = (2, 3, 4, 6, 5, 3);
    let mut conv = Conv2d::new("c", c, o, k, &mut rng);
    let (oh, ow) = conv.output_size(h, wd);
    let mut x = rand_vec(b * c * h * wd, &mut rng);
    let w = rand_vec(b * o * oh * ow, &mut rng);
    let (mut cols, mut tmp, mut dcols) = (Vec::new(), Vec::new(), Vec::new());
    let mut y = vec![0.0; w.len()];
    conv.forward(&x, b, h, wd, &mut y, &mut cols, &mut tmp, Par::Seq);
    let mut dx = vec![0.0; x.len()];
    conv.backward(
        &cols,
        &w,
        b,
        h,
        wd,
        Some(&mut dx),
        &mut tmp,
        &mut dcols,
        Par::Seq,
    );
    let xc = x.clone();
    let run = |cv: &Conv2d, x: &[f32]| {
        let mut y = vec![0.0; w.len()];
        cv.forward(
            x,
            b,
            h,
            wd,
            &mut y,
            &mut Vec::new(),
            &mut Vec::new(),
            Par::Seq,
        );
        dot(&y, &w)
    };
    check_params(&mut conv, &mut |cv: &Conv2d| run(cv, &xc), 30);
    let c2 = conv.clone();
    check_input(&mut x, &dx, &mut |x| run(&c2, x), 40);
}

#[test]
fn conv2d_over_a_large_batch_gives_each_sample_what_it_gives_alone() {
    // A few samples run one product each in the output's layout, a larger batch one product
    // over every sample and a transpose: both must give each sample the same output.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (b, c, o, h, wd, k) = (9, 2, 24, 17, 13, 4);
    let conv = Conv2d::new("c", c, o, k, &mut rng);
    let (oh, ow) = conv.output_size(h, wd);
    let x = rand_vec(b * c * h * wd, &mut rng);
    let (mut cols, mut tmp) = (Vec::new(), Vec::new());
    let mut batched = vec![0.0; b * o * oh * ow];
    conv.forward(&x, b, h, wd, &mut batched, &mut cols, &mut tmp, Par::Seq);
    for s in 0..b {
        let mut alone = vec![0.0; o * oh * ow];
        let xs = &x[s * c * h * wd..(s + 1) * c * h * wd];
        conv.forward(xs, 1, h, wd, &mut alone, &mut cols, &mut tmp, Par::Seq);
        let ys = &batched[s * o * oh * ow..(s + 1) * o * oh * ow];
        for (a, z) in alone.iter().zip(ys) {
            assert!(
                (a - z).abs() <= 1e-5 * (1.0 + z.abs()),
                "sample {s}: {a} vs {z}"
            );
        }
        assert!(alone.iter().any(|v| *v != 0.0));
    }
}

#[test]
fn maxpool_backward_routes_to_the_maximum() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (bc, h, w) = (3, 5, 4);
    let mut x = rand_vec(bc * h * w, &mut rng);
    let (oh, ow) = MaxPool2d::output_size(h, w);
    let g = rand_vec(bc * oh * ow, &mut rng);
    let mut y = vec![0.0; g.len()];
    let mut arg = Vec::new();
    MaxPool2d::forward(&x, bc, h, w, &mut y, &mut arg);
    let mut dx = vec![0.0; x.len()];
    MaxPool2d::backward(&g, &arg, &mut dx);
    check_input(
        &mut x,
        &dx,
        &mut |x| {
            let mut y = vec![0.0; g.len()];
            MaxPool2d::forward(x, bc, h, w, &mut y, &mut Vec::new());
            dot(&y, &g)
        },
        60,
    );
}

#[test]
fn gru_backpropagation_through_time_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (b, i, hd, steps) = (2, 3, 4, 5);
    let mut gru = Gru::new("g", i, hd, &mut rng);
    let mut xs = rand_vec(steps * b * i, &mut rng);
    let w = rand_vec(steps * b * hd, &mut rng);
    // Loss = sum_t <h_t, w_t>.
    let run = |g: &Gru, xs: &[f32], caches: Option<&mut Vec<GruStepCache>>| -> f32 {
        let mut h = vec![0.0; b * hd];
        let mut loss = 0.0;
        let mut scratch = GruScratch::default();
        let mut caches = caches;
        for t in 0..steps {
            let mut hn = vec![0.0; b * hd];
            let cache = caches.as_deref_mut().map(|c| &mut c[t]);
            g.step(
                &xs[t * b * i..(t + 1) * b * i],
                &h,
                b,
                &mut hn,
                &mut scratch,
                cache,
                Par::Seq,
            );
            loss += dot(&hn, &w[t * b * hd..(t + 1) * b * hd]);
            h = hn;
        }
        loss
    };
    let mut caches = vec![GruStepCache::default(); steps];
    run(&gru, &xs, Some(&mut caches));
    let mut dxs = vec![0.0; xs.len()];
    let mut dh_next = vec![0.0; b * hd];
    let mut scratch = GruScratch::default();
    for t in (0..steps).rev() {
        let dh: Vec<f32> = w[t * b * hd..(t + 1) * b * hd]
            .iter()
            .zip(&dh_next)
            .map(|(a, c)| a + c)
            .collect();
        let mut dprev = vec![0.0; b * hd];
        gru.step_backward(
            &caches[t],
            &dh,
            b,
            Some(&mut dxs[t * b * i..(t + 1) * b * i]),
            &mut dprev,
            &mut scratch,
            Par::Seq,
        );
        dh_next = dprev;
    }
    let xc = xs.clone();
    check_params(&mut gru, &mut |g: &Gru| run(g, &xc, None), 12);
    let g2 = gru.clone();
    check_input(&mut xs, &dxs, &mut |x| run(&g2, x, None), 30);
}

#[test]
fn gaussian_log_prob_backward_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (b, a) = (4, 3);
    let mut head = GaussianHead::new(a, 0.7);
    head.log_std.value = vec![-0.3, 0.1, 0.4];
    let mut mean = rand_vec(b * a, &mut rng);
    let actions = rand_vec(b * a, &mut rng);
    let weights = rand_vec(b, &mut rng);
    let mut dmean = vec![0.0; b * a];
    head.backward_log_prob(&mean, &actions, &weights, &mut dmean);
    head.backward_entropy(0.5);
    let loss = |h: &GaussianHead, m: &[f32]| {
        let mut lp = vec![0.0; b];
        h.log_prob(m, &actions, &mut lp);
        dot(&lp, &weights) + 0.5 * h.entropy()
    };
    let mc = mean.clone();
    check_params(&mut head, &mut |h: &GaussianHead| loss(h, &mc), 3);
    let h2 = head.clone();
    check_input(&mut mean, &dmean, &mut |m| loss(&h2, m), 12);
}

fn small_student(memory: Memory) -> StudentConfig {
    StudentConfig {
        proprio_dim: 5,
        tactile_channels: 2,
        tactile_rows: 17,
        tactile_cols: 13,
        conv_channels: 3,
        tactile_embedding: 6,
        memory,
        memory_hidden: 7,
        encoder_hidden: vec![5],
        encoder_out: 4,
        backbone_hidden: vec![8],
        actions: 2,
        seed: 9,
    }
}

#[test]
fn the_whole_student_backward_matches_finite_differences() {
    for memory in [Memory::Gru, Memory::None] {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let cfg = small_student(memory);
        let mut s = Student::new(cfg.clone()).unwrap();
        let (steps, b) = (3, 2);
        let proprio = rand_vec(steps * b * cfg.proprio_dim, &mut rng);
        // Binary-ish maps with some structure.
        let tactile: Vec<f32> = (0..steps * b * cfg.tactile_dim())
            .map(|_| if rng.random::<f32>() < 0.3 { 1.0 } else { 0.0 })
            .collect();
        let w = rand_vec(steps * b * cfg.actions, &mut rng);
        let mut cache = StudentCache::default();
        s.zero_grad();
        s.forward(&proprio, &tactile, steps, b, None, &mut cache, Par::Seq)
            .unwrap();
        s.backward(&mut cache, &w, Par::Seq).unwrap();
        check_params(
            &mut s,
            &mut |st: &Student| {
                let mut c = StudentCache::default();
                st.forward(&proprio, &tactile, steps, b, None, &mut c, Par::Seq)
                    .unwrap();
                dot(c.actions(), &w)
            },
            6,
        );
    }
}

#[test]
fn a_large_batch_backward_split_in_row_blocks_matches_the_whole_and_any_thread_count() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mlp = Mlp::new(
        "m",
        &[20, 16, 8, 3],
        Activation::Elu,
        Activation::Identity,
        &mut rng,
    );
    // 2500 rows: split into blocks (1024, 1024, 452); each reference part of 625 rows is not.
    let b = 2500;
    let x = rand_vec(b * 20, &mut rng);
    let w = rand_vec(b * 3, &mut rng);
    let grads = |m: &Mlp| {
        let mut g = Vec::new();
        m.visit(&mut |p| g.extend_from_slice(&p.grad));
        g
    };
    let split = |par: Par| {
        let mut m = mlp.clone();
        let mut cache = MlpCache::default();
        m.forward(&x, b, &mut cache, par);
        let mut dx = vec![0.0; b * 20];
        m.backward(&mut cache, &w, Some(&mut dx), par);
        (grads(&m), dx)
    };
    let (g1, dx1) = split(Par::Seq);
    let (g2, dx2) = split(Par::rayon(2));
    assert_eq!(
        g1, g2,
        "parameter gradients differ between one and two threads"
    );
    assert_eq!(
        dx1, dx2,
        "input gradients differ between one and two threads"
    );
    // The same sums over four smaller batches, each backward on its own.
    let mut m = mlp.clone();
    let mut dx_ref = vec![0.0; b * 20];
    for part in 0..4 {
        let (r0, r1) = (part * 625, (part + 1) * 625);
        let mut cache = MlpCache::default();
        m.forward(&x[r0 * 20..r1 * 20], 625, &mut cache, Par::Seq);
        m.backward(
            &mut cache,
            &w[r0 * 3..r1 * 3],
            Some(&mut dx_ref[r0 * 20..r1 * 20]),
            Par::Seq,
        );
    }
    for (k, (a, r)) in g1.iter().zip(grads(&m)).enumerate() {
        assert!(
            (a - r).abs() <= 1e-4 * r.abs().max(1.0),
            "gradient {k}: {a} vs {r}"
        );
    }
    assert_eq!(
        dx1, dx_ref,
        "rows do not interact: the input gradients are the same bits"
    );
}

#[test]
fn blocks_of_sequences_give_the_whole_batch_gradient_on_any_thread_count() {
    use locotouch_policy::{SEQUENCES_PER_BLOCK, SequenceBlocks, Threads, masked_mse};
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let cfg = small_student(Memory::Gru);
    // Three blocks, the last one short; ragged sequences (padding masked out).
    let (steps, b) = (6, 2 * SEQUENCES_PER_BLOCK + 1);
    let rows = steps * b;
    let proprio = rand_vec(rows * cfg.proprio_dim, &mut rng);
    let tactile: Vec<f32> = (0..rows * cfg.tactile_dim())
        .map(|_| if rng.random::<f32>() < 0.3 { 1.0 } else { 0.0 })
        .collect();
    let labels = rand_vec(rows * cfg.actions, &mut rng);
    let mask: Vec<f32> = (0..rows)
        .map(|r| if r / b < steps - r % b % 3 { 1.0 } else { 0.0 })
        .collect();
    assert!(mask.contains(&0.0));
    // The whole batch at once.
    let mut whole = Student::new(cfg.clone()).unwrap();
    let mut cache = StudentCache::default();
    whole.zero_grad();
    whole
        .forward(&proprio, &tactile, steps, b, None, &mut cache, Par::Seq)
        .unwrap();
    let (loss, g) = masked_mse(cache.actions(), &labels, &mask, cfg.actions);
    whole.backward(&mut cache, &g, Par::Seq).unwrap();
    let grads = |s: &Student| {
        let mut v = Vec::new();
        s.visit(&mut |p| v.extend_from_slice(&p.grad));
        v
    };
    let expected = grads(&whole);
    let run = |threads: Threads| {
        let mut s = Student::new(cfg.clone()).unwrap();
        let mut blocks = SequenceBlocks::default();
        let mut out = None;
        // Twice: the second call reuses the replicas (and starts them from zero gradients).
        for _ in 0..2 {
            s.zero_grad();
            let l = blocks
                .accumulate_masked_mse(
                    &mut s,
                    &proprio,
                    &tactile,
                    &labels,
                    &mask,
                    steps,
                    b,
                    threads.par(),
                )
                .unwrap();
            out = Some((l, grads(&s)));
        }
        out.unwrap()
    };
    let (l1, g1) = run(Threads::Single);
    assert!((l1 - loss).abs() <= 1e-6 * loss.abs(), "{l1} vs {loss}");
    let scale = expected.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    assert!(scale > 0.0);
    for (i, (a, e)) in g1.iter().zip(&expected).enumerate() {
        assert!((a - e).abs() <= 1e-5 * scale, "gradient {i}: {a} vs {e}");
    }
    for threads in [Threads::Count(2), Threads::Count(4), Threads::Count(8)] {
        assert_eq!(run(threads), (l1, g1.clone()), "{threads:?}");
    }
    // A wrong length is refused.
    let mut s = Student::new(cfg.clone()).unwrap();
    let err = SequenceBlocks::default().accumulate_masked_mse(
        &mut s,
        &proprio[1..],
        &tactile,
        &labels,
        &mask,
        steps,
        b,
        Par::Seq,
    );
    assert!(err.is_err());
}
