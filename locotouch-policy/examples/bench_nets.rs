//! Times the network rows of the policy benchmark and prints one line per row,
//! `<name> <microseconds>` (median over repetitions). The same shapes are timed for the CPU
//! peers by `scripts/peer_bench.py` (ONNX Runtime for inference, JAX for the PPO update).
//!
//! ```text
//! cargo run --release -p locotouch-policy --example bench_nets -- --threads 1
//! ```

use std::time::Instant;

use clap::Parser;
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, Module, Par, Ppo, PpoConfig, Rollout, SequenceBlocks, Student,
    StudentConfig, StudentRuntime, Threads,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Network benchmark.
#[derive(Parser, Debug)]
struct Args {
    /// Threads for the matrix products.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Scale the repetition counts.
    #[arg(long, default_value_t = 1.0)]
    reps: f64,
    /// Time only the rows whose name starts with this (for a profiler).
    #[arg(long)]
    only: Option<String>,
}

fn median_us(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let mut t: Vec<f64> = (0..reps.max(3))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let par: Par = if args.threads <= 1 {
        Threads::Single.par()
    } else {
        Threads::Count(args.threads).par()
    };
    let reps = |n: f64| (n * args.reps).ceil() as usize;
    let want = |row: &str| args.only.as_deref().is_none_or(|o| row.starts_with(o));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    // The machine's GEMM peak at this thread count: a 2048-cube product, GFLOP/s.
    let n = 2048;
    let (a, b): (Vec<f32>, Vec<f32>) = (
        (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect(),
        (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect(),
    );
    let mut c = vec![0.0f32; n * n];
    let mut peak_gflops = None;
    if want("gemm") {
        let us = median_us(reps(5.0), || {
            locotouch_policy::gemm(&mut c, n, n, n, &a, false, &b, false, false, par)
        });
        let gflops = 2.0 * (n as f64).powi(3) / us / 1e3;
        println!("gemm_2048_gflops {gflops:.1}");
        peak_gflops = Some(gflops);
    }
    // The weight gradient of the teacher's first layer (348 -> 512) over one backward block
    // of 1,024 rows, in the two layouts the product can write (`[out, in]`, the weight's, and
    // its transpose `[in, out]`, which the backward pass uses when the input width is not a
    // multiple of 8: see `Linear::block_grad_transposed`).
    if want("weight_grad") {
        let (i, o, k) = (348, 512, 1024);
        let x: Vec<f32> = (0..k * i).map(|_| rng.random_range(-1.0..1.0)).collect();
        let dy: Vec<f32> = (0..k * o).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut dw = vec![0.0f32; o * i];
        let us = median_us(reps(50.0), || {
            locotouch_policy::gemm(&mut dw, o, i, k, &dy, true, &x, false, false, par)
        });
        println!("weight_grad_348x512_k1024_out_in {us:.1}");
        let us = median_us(reps(50.0), || {
            locotouch_policy::gemm(&mut dw, i, o, k, &x, true, &dy, false, false, par)
        });
        println!("weight_grad_348x512_k1024_in_out {us:.1}");
    }
    let mut teacher = ActorCritic::new(ActorCriticConfig::default())?;
    let obs1: Vec<f32> = (0..348).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut out1 = vec![0.0f32; 12];
    if want("teacher_forward_b1") {
        let us = median_us(reps(2000.0), || {
            teacher
                .act_inference(&obs1, 1, &mut out1, par)
                .expect("shapes")
        });
        println!("teacher_forward_b1 {us:.1}");
    }
    let big: Vec<f32> = (0..4096 * 348)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut out = vec![0.0f32; 4096 * 12];
    if want("teacher_forward_b4096") {
        let us = median_us(reps(20.0), || {
            teacher
                .act_inference(&big, 4096, &mut out, par)
                .expect("shapes")
        });
        println!("teacher_forward_b4096 {us:.1}");
    }

    // One PPO mini-batch of 4096 samples: actor and critic forward, losses, backward, Adam.
    let cfg = PpoConfig {
        epochs: 1,
        minibatches: 1,
        steps_per_env: 1,
        ..PpoConfig::default()
    };
    let mut ppo = Ppo::new(cfg, ActorCritic::new(ActorCriticConfig::default())?)?;
    let n = 4096;
    let mut r = Rollout {
        steps: 1,
        envs: n,
        ..Rollout::default()
    };
    r.obs = big.clone();
    r.critic_obs = big.clone();
    r.actions = (0..n * 12).map(|_| rng.random_range(-1.0..1.0)).collect();
    r.means = vec![0.0; n * 12];
    ppo.policy.act_inference(&r.obs, n, &mut r.means, par)?;
    r.log_std = ppo.policy.head.log_std.value.clone();
    r.log_probs = vec![0.0; n];
    ppo.policy
        .head
        .log_prob(&r.means, &r.actions, &mut r.log_probs);
    r.values = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    r.returns = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    r.advantages = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    r.rewards = vec![0.0; n];
    r.dones = vec![false; n];
    r.time_outs = vec![false; n];
    let mut shuffle = ChaCha8Rng::seed_from_u64(1);
    if want("ppo") {
        let us = median_us(reps(10.0), || {
            ppo.update(&r, &mut shuffle, par).expect("update");
        });
        println!("ppo_update_b4096 {us:.1}");
        // The products' operations: actor and critic forward, and backward (weights, and inputs
        // but the first layer's).
        let update_flops = ppo.policy.update_flops_per_sample() * n as f64;
        let gflops = update_flops / us / 1e3;
        match peak_gflops {
            Some(peak) => println!(
                "ppo_update_b4096_gflops {gflops:.1} ({:.0} % of the GEMM peak)",
                100.0 * gflops / peak
            ),
            None => println!("ppo_update_b4096_gflops {gflops:.1}"),
        }
    }

    // Student: one control step at batch 1, and one training step on 16 sequences of 50 steps.
    let student = Student::new(StudentConfig::default())?;
    let mut rt = StudentRuntime::new(student.clone(), 1, par)?;
    let prop: Vec<f32> = (0..270).map(|_| rng.random_range(-1.0..1.0)).collect();
    let tac: Vec<f32> = (0..442)
        .map(|_| if rng.random::<f32>() < 0.1 { 1.0 } else { 0.0 })
        .collect();
    let mut act = vec![0.0f32; 12];
    if want("student_step_b1") {
        let us = median_us(reps(1000.0), || {
            rt.step(&prop, &tac, &mut act).expect("shapes")
        });
        println!("student_step_b1 {us:.1}");
    }
    // Random proprioception, 10 % of the taxels on, random labels, every step valid.
    let sequences = |rng: &mut ChaCha8Rng, rows: usize| {
        let props: Vec<f32> = (0..rows * 270)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let tacs: Vec<f32> = (0..rows * 442)
            .map(|_| if rng.random::<f32>() < 0.1 { 1.0 } else { 0.0 })
            .collect();
        let labels: Vec<f32> = (0..rows * 12)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        (props, tacs, labels, vec![1.0f32; rows])
    };
    let (t, b) = (50, 16);
    let mut s = student;
    let (props, tacs, labels, mask) = sequences(&mut rng, t * b);
    let mut opt = locotouch_policy::Adam::new(locotouch_policy::AdamConfig::adamw(5e-4), &s);
    let mut blocks = SequenceBlocks::default();
    // One training step as the distillation takes it: forward, masked MSE and backward through
    // time (blocks of sequences, one thread a block), AdamW.
    let mut train_step = |props: &[f32], tacs: &[f32], labels: &[f32], mask: &[f32], t, b| {
        s.zero_grad();
        blocks
            .accumulate_masked_mse(&mut s, props, tacs, labels, mask, t, b, par)
            .expect("shapes");
        opt.step(&mut s);
    };
    if want("student_train_t50_b16") {
        let us = median_us(reps(3.0), || {
            train_step(&props, &tacs, &labels, &mask, t, b)
        });
        println!("student_train_t50_b16 {us:.1}");
    }
    // The distillation's batch: 8 whole 10 s episodes (500 steps), per training step.
    let (t, b) = (500, 8);
    let (props, tacs, labels, mask) = sequences(&mut rng, t * b);
    if want("student_train_t500_b8_per_step") {
        let us = median_us(reps(1.0), || {
            train_step(&props, &tacs, &labels, &mask, t, b)
        });
        println!("student_train_t500_b8_per_step {:.1}", us / (t * b) as f64);
    }
    Ok(())
}
