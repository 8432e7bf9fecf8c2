//! Full environment throughput: control steps per second of the batched transport task
//! (physics, contacts, observations, every reward term, resets, and the tactile map through
//! the signal chain where the configuration has it).
//!
//! `cargo run --release -p locotouch-env --example env_throughput -- [envs] [steps] [threads]
//! [config] [actions]` (defaults 256, 100, 2, `teacher`, `standing`). Configurations: `teacher`
//! (the transport teacher's: tactile pipeline off), `student` (the distillation's: tactile on,
//! the teacher's task), `locomotion` (no object). Actions: `standing` (zero actions, the default
//! pose: the robots stand and episodes run their length, as a trained policy's do) or `random`
//! (uniform in +-0.5: the robots fall and reset about every second). The last line is
//! `control_steps_per_s <N>`.

use std::time::Instant;

use locotouch_env::BatchEnv;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, default: usize| common::count(&args, i, default);
    let (n, steps, threads) = (num(0, 256)?, num(1, 100)?, num(2, 2)?);
    let config_name = args.get(3).map_or("teacher", String::as_str);
    let config = common::config(&args, 3)?;
    let random = match args.get(4).map_or("standing", String::as_str) {
        "standing" => false,
        "random" => true,
        other => return Err(format!("unknown actions {other:?} (standing or random)").into()),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| -> Result<(), locotouch_env::EnvError> {
        let before = resident_bytes();
        let mut batch = BatchEnv::new(config, n, 0)?;
        let mut out = batch.new_step();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let actions: Vec<f32> = (0..n * 12)
            .map(|_| if random { rng.random_range(-0.5..0.5) } else { 0.0 })
            .collect();
        batch.step(&actions, &mut out)?; // warm-up
        // The worlds' memory once they have stepped (contact pairs and solver buffers exist).
        if let (Some(a), Some(b)) = (before, resident_bytes()) {
            println!(
                "memory: {:.0} kB resident per world ({n} worlds, after one step)",
                b.saturating_sub(a) as f64 / n as f64 / 1e3
            );
        }
        let t0 = Instant::now();
        let mut resets = 0usize;
        for _ in 0..steps {
            batch.step(&actions, &mut out)?;
            resets += out
                .terminated
                .iter()
                .chain(&out.truncated)
                .filter(|d| **d)
                .count();
        }
        let el = t0.elapsed().as_secs_f64();
        let cps = (n * steps) as f64 / el;
        println!(
            "{config_name}, {} actions: {n} envs x {steps} steps on {threads} threads: {cps:.0} control steps/s, {resets} resets",
            if random { "random" } else { "standing" }
        );
        println!("control_steps_per_s {cps:.0}");
        Ok(())
    })?;
    Ok(())
}

/// This process's resident memory, bytes (Linux's `/proc/self/statm`; `None` elsewhere).
fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}
