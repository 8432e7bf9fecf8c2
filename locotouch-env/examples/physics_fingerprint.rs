//! A fingerprint of the physics: a hash of the exact bits of every world's state after every
//! control step of a batch of transport environments driven by random actions (uniform in
//! +-`amplitude` rad around the default pose), so that the robots fall, hit themselves and the
//! ground, and reset. Two builds that print the same fingerprint simulated the same thing to
//! the bit; a change meant to leave the physics as it was (a faster path that skips work whose
//! result is known) is checked with it.
//!
//! `cargo run --release -p locotouch-env --example physics_fingerprint -- [envs] [steps]
//! [threads] [config] [amplitude] [joint rows]` (defaults 8, 1000, 1, `teacher`, 0.5, `once`;
//! configurations as in `env_throughput`; joint rows `once` or `every`, the world's
//! [`JointRowUpdate`](locotouch_env::world::JointRowUpdate)). Prints how many episodes ended,
//! then `fingerprint <16 hex digits>` as its last line.

use locotouch_env::BatchEnv;
use locotouch_env::world::JointRowUpdate;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

/// FNV-1a over 32-bit words.
struct Fnv(u64);

impl Fnv {
    fn words(&mut self, words: impl IntoIterator<Item = u32>) {
        for w in words {
            for b in w.to_le_bytes() {
                self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }

    fn floats(&mut self, xs: &[f32]) {
        self.words(xs.iter().map(|x| x.to_bits()));
    }
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, default: usize| common::count(&args, i, default);
    let (n, steps, threads) = (num(0, 8)?, num(1, 1000)?, num(2, 1)?);
    let mut config = common::config(&args, 3)?;
    config.physics.joint_rows = match args.get(5).map_or("once", String::as_str) {
        "once" => JointRowUpdate::OncePerStep,
        "every" => JointRowUpdate::EverySubstep,
        other => return Err(format!("joint rows {other:?}: `once` or `every`").into()),
    };
    let amplitude: f32 = match args.get(4) {
        Some(a) => a
            .parse()
            .map_err(|_| format!("amplitude {a:?} is not a number"))?,
        None => 0.5,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    pool.install(|| -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
        let mut batch = BatchEnv::new(config, n, 0)?;
        let mut out = batch.new_step();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut actions = vec![0.0f32; n * 12];
        let mut hash = Fnv(0xcbf2_9ce4_8422_2325);
        let mut ended = 0usize;
        for _ in 0..steps {
            actions
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-amplitude..=amplitude));
            batch.step(&actions, &mut out)?;
            ended += out
                .terminated
                .iter()
                .chain(&out.truncated)
                .filter(|&&d| d)
                .count();
            for env in batch.envs() {
                let s = env.world().robot_state();
                hash.floats(&s.base_pos_w);
                hash.floats(&s.base_quat_wxyz);
                hash.floats(&s.base_lin_vel_w);
                hash.floats(&s.base_ang_vel_w);
                hash.floats(&s.q);
                hash.floats(&s.dq);
                if let Some(o) = env.world().object_state() {
                    hash.floats(&o.pos_w);
                    hash.floats(&o.lin_vel_w);
                }
            }
            hash.floats(&out.actor);
            hash.floats(&out.reward);
        }
        println!("{n} worlds, {steps} control steps, {ended} episodes ended");
        println!("fingerprint {:016x}", hash.0);
        Ok(())
    })?;
    Ok(())
}
