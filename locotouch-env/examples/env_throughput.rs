//! Full environment throughput: control steps per second of the batched transport task
//! (physics, contacts, tactile map through the signal chain, observations, every reward term,
//! resets) with random actions.
//!
//! `cargo run --release -p locotouch-env --example env_throughput -- [envs] [steps] [threads]`
//! (defaults 64, 100, 2). The last line is `control_steps_per_s <N>`.

use std::time::Instant;

use locotouch_env::{BatchEnv, EnvConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let n = args.first().copied().unwrap_or(64);
    let steps = args.get(1).copied().unwrap_or(100);
    let threads = args.get(2).copied().unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| -> Result<(), locotouch_env::EnvError> {
        let mut batch = BatchEnv::new(EnvConfig::default(), n, 0)?;
        let mut out = batch.new_step();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let actions: Vec<f32> = (0..n * 12).map(|_| rng.random_range(-0.5..0.5)).collect();
        batch.step(&actions, &mut out)?; // warm-up
        let t0 = Instant::now();
        let mut resets = 0usize;
        for _ in 0..steps {
            batch.step(&actions, &mut out)?;
            resets += out.terminated.iter().chain(&out.truncated).filter(|d| **d).count();
        }
        let el = t0.elapsed().as_secs_f64();
        let cps = (n * steps) as f64 / el;
        println!(
            "{n} envs x {steps} steps on {threads} threads: {cps:.0} control steps/s ({:.0} physics steps/s), {resets} resets",
            cps * 4.0
        );
        println!("control_steps_per_s {cps:.0}");
        Ok(())
    })?;
    Ok(())
}
