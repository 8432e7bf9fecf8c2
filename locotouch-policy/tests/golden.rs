//! Every layer against golden values computed by JAX (scripts/make_golden.py, float64).

#![allow(clippy::unwrap_used)]

use locotouch_policy::{
    Activation, Conv2d, GaussianHead, Gru, GruScratch, GruStepCache, Linear, MaxPool2d, Par,
};
use rand::SeedableRng;
use serde_json::Value;

fn cases() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/golden/layers.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn data(v: &Value) -> Vec<f32> {
    v["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn shape(v: &Value) -> Vec<usize> {
    v["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect()
}

fn assert_all_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * w.abs().max(1.0),
            "{what}[{i}]: {g} vs {w}"
        );
    }
}

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(0)
}

#[test]
fn linear_matches_jax() {
    let c = &cases()["cases"]["linear"];
    let (x, probe) = (data(&c["x"]), data(&c["probe"]));
    let ws = shape(&c["weight"]);
    let mut l = Linear::new("l", ws[1], ws[0], &mut rng());
    l.weight.value = data(&c["weight"]);
    l.bias.value = data(&c["bias"]);
    let b = shape(&c["x"])[0];
    let mut y = vec![0.0; b * ws[0]];
    l.forward(&x, b, &mut y, Par::Seq);
    assert_all_close("y", &y, &data(&c["y"]));
    let mut dx = vec![0.0; x.len()];
    l.backward(&x, &probe, b, Some(&mut dx), Par::Seq);
    assert_all_close("grad_x", &dx, &data(&c["grad_x"]));
    assert_all_close("grad_weight", &l.weight.grad, &data(&c["grad_weight"]));
    assert_all_close("grad_bias", &l.bias.grad, &data(&c["grad_bias"]));
}

#[test]
fn activations_match_jax() {
    for (name, act) in [("elu", Activation::Elu), ("relu", Activation::Relu)] {
        let c = &cases()["cases"][name];
        let x = data(&c["x"]);
        let mut y = vec![0.0; x.len()];
        act.forward(&x, &mut y);
        assert_all_close(name, &y, &data(&c["y"]));
        let mut dx = vec![0.0; x.len()];
        act.backward_from_output(&y, &data(&c["probe"]), &mut dx);
        assert_all_close(name, &dx, &data(&c["grad_x"]));
    }
}

#[test]
fn conv2d_matches_jax() {
    let c = &cases()["cases"]["conv2d"];
    let xs = shape(&c["x"]);
    let ws = shape(&c["weight"]);
    let mut conv = Conv2d::new("c", ws[1], ws[0], ws[2], &mut rng());
    conv.weight.value = data(&c["weight"]);
    conv.bias.value = data(&c["bias"]);
    let x = data(&c["x"]);
    let want = data(&c["y"]);
    let (mut cols, mut tmp, mut dcols) = (Vec::new(), Vec::new(), Vec::new());
    let mut y = vec![0.0; want.len()];
    conv.forward(
        &x,
        xs[0],
        xs[2],
        xs[3],
        &mut y,
        &mut cols,
        &mut tmp,
        Par::Seq,
    );
    assert_all_close("y", &y, &want);
    let mut dx = vec![0.0; x.len()];
    conv.backward(
        &cols,
        &data(&c["probe"]),
        xs[0],
        xs[2],
        xs[3],
        Some(&mut dx),
        &mut tmp,
        &mut dcols,
        Par::Seq,
    );
    assert_all_close("grad_x", &dx, &data(&c["grad_x"]));
    assert_all_close("grad_weight", &conv.weight.grad, &data(&c["grad_weight"]));
    assert_all_close("grad_bias", &conv.bias.grad, &data(&c["grad_bias"]));
}

#[test]
fn maxpool_matches_jax() {
    let c = &cases()["cases"]["maxpool2d"];
    let xs = shape(&c["x"]);
    let x = data(&c["x"]);
    let want = data(&c["y"]);
    let mut y = vec![0.0; want.len()];
    let mut arg = Vec::new();
    MaxPool2d::forward(&x, xs[0] * xs[1], xs[2], xs[3], &mut y, &mut arg);
    assert_all_close("y", &y, &want);
    let mut dx = vec![0.0; x.len()];
    MaxPool2d::backward(&data(&c["probe"]), &arg, &mut dx);
    assert_all_close("grad_x", &dx, &data(&c["grad_x"]));
}

#[test]
fn gru_sequence_matches_jax() {
    let c = &cases()["cases"]["gru"];
    let xs_shape = shape(&c["x"]);
    let (t_len, b, i) = (xs_shape[0], xs_shape[1], xs_shape[2]);
    let h = shape(&c["weight_hh"])[1];
    let mut gru = Gru::new("g", i, h, &mut rng());
    gru.weight_ih.value = data(&c["weight_ih"]);
    gru.weight_hh.value = data(&c["weight_hh"]);
    gru.bias_ih.value = data(&c["bias_ih"]);
    gru.bias_hh.value = data(&c["bias_hh"]);
    let xs = data(&c["x"]);
    let probe = data(&c["probe"]);
    let mut caches = vec![GruStepCache::default(); t_len];
    let mut scratch = GruScratch::default();
    let mut hs = Vec::new();
    let mut prev = vec![0.0; b * h];
    for t in 0..t_len {
        let mut hn = vec![0.0; b * h];
        gru.step(
            &xs[t * b * i..(t + 1) * b * i],
            &prev,
            b,
            &mut hn,
            &mut scratch,
            Some(&mut caches[t]),
            Par::Seq,
        );
        hs.extend_from_slice(&hn);
        prev = hn;
    }
    assert_all_close("h", &hs, &data(&c["y"]));
    let mut dx = vec![0.0; xs.len()];
    let mut carry = vec![0.0; b * h];
    for t in (0..t_len).rev() {
        let dh: Vec<f32> = probe[t * b * h..(t + 1) * b * h]
            .iter()
            .zip(&carry)
            .map(|(a, c)| a + c)
            .collect();
        let mut dprev = vec![0.0; b * h];
        gru.step_backward(
            &caches[t],
            &dh,
            b,
            Some(&mut dx[t * b * i..(t + 1) * b * i]),
            &mut dprev,
            &mut scratch,
            Par::Seq,
        );
        carry = dprev;
    }
    assert_all_close("grad_x", &dx, &data(&c["grad_x"]));
    assert_all_close(
        "grad_weight_ih",
        &gru.weight_ih.grad,
        &data(&c["grad_weight_ih"]),
    );
    assert_all_close(
        "grad_weight_hh",
        &gru.weight_hh.grad,
        &data(&c["grad_weight_hh"]),
    );
    assert_all_close("grad_bias_ih", &gru.bias_ih.grad, &data(&c["grad_bias_ih"]));
    assert_all_close("grad_bias_hh", &gru.bias_hh.grad, &data(&c["grad_bias_hh"]));
}

#[test]
fn gaussian_head_matches_jax() {
    let c = &cases()["cases"]["gaussian_log_prob"];
    let mean = data(&c["mean"]);
    let ls = data(&c["log_std"]);
    let mut head = GaussianHead::new(ls.len(), 1.0);
    head.log_std.value = ls;
    let actions = data(&c["actions"]);
    let rows = mean.len() / head.actions();
    let mut lp = vec![0.0; rows];
    head.log_prob(&mean, &actions, &mut lp);
    assert_all_close("log_prob", &lp, &data(&c["y"]));
    assert!((head.entropy() - c["entropy"].as_f64().unwrap() as f32).abs() < 1e-5);
    let mut dm = vec![0.0; mean.len()];
    head.backward_log_prob(&mean, &actions, &data(&c["probe"]), &mut dm);
    assert_all_close("grad_mean", &dm, &data(&c["grad_mean"]));
    assert_all_close(
        "grad_log_std",
        &head.log_std.grad,
        &data(&c["grad_log_std"]),
    );
}
