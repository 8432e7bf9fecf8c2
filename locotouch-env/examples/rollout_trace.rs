//! A rollout's every output, as JSON lines: the reference an outside binding (the Python
//! package's tests) checks its own rollout against, bit for bit.
//!
//! `cargo run -p locotouch-env --example rollout_trace -- <config.json> <envs> <seed> <steps>`:
//! builds `BatchEnv::new(config, envs, seed)` (no further reset), writes its first
//! observation, then steps it `steps` times with the scripted actions
//! `a[i][j] = 0.1 ((7 k + 3 i + 5 j) mod 11 - 5)` at step `k` (world `i`, joint `j`;
//! one f32 product, the same bits in any language), and prints one
//! line per observation: `{"step", "actor", "critic", "tactile", "reward", "terminated",
//! "truncated"}` (the step's outputs; step 0 is the first observation, with zero rewards).
//! f32 values print in their shortest exact form.

use locotouch_env::{BatchEnv, EnvConfig, NUM_JOINTS};
use serde_json::json;

/// The scripted action of world `i`, joint `j`, at step `k`.
fn action(k: usize, i: usize, j: usize) -> f32 {
    (((7 * k + 3 * i + 5 * j) % 11) as f32 - 5.0) * 0.1
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 4 {
        return Err("usage: rollout_trace <config.json> <envs> <seed> <steps>".into());
    }
    let config: EnvConfig = serde_json::from_str(&std::fs::read_to_string(&args[0])?)?;
    let (n, seed, steps): (usize, u64, usize) =
        (args[1].parse()?, args[2].parse()?, args[3].parse()?);
    let mut batch = BatchEnv::new(config, n, seed)?;
    let mut out = batch.new_step();
    batch.observe(&mut out)?;
    let line = |k: usize, o: &locotouch_env::BatchStep| {
        json!({
            "step": k, "actor": o.actor, "critic": o.critic, "tactile": o.tactile,
            "reward": o.reward, "terminated": o.terminated, "truncated": o.truncated,
        })
    };
    println!("{}", line(0, &out));
    let mut actions = vec![0.0f32; n * NUM_JOINTS];
    for k in 1..=steps {
        for (idx, a) in actions.iter_mut().enumerate() {
            *a = action(k, idx / NUM_JOINTS, idx % NUM_JOINTS);
        }
        batch.step(&actions, &mut out)?;
        println!("{}", line(k, &out));
    }
    Ok(())
}
