//! Trains PPO from scratch on Pendulum-v1 (Gymnasium dynamics and reward) and prints, as its
//! last line, `final_mean_return <R>`: the mean return of the trained policy's mean action
//! over 100 fresh evaluation episodes.
//!
//! ```text
//! cargo run --release -p locotouch-policy --example ppo_pendulum -- --iterations 300 --out-dir out/ppo_pendulum
//! ```

use std::error::Error;
use std::path::PathBuf;

use clap::Parser;
use locotouch_policy::{
    ActorCritic, ActorCriticConfig, LrSchedule, Pendulum, PpoConfig, Runner, RunnerConfig,
    StepBuffers, Threads, VecEnv,
};

/// PPO on Pendulum-v1.
#[derive(Parser, Debug)]
struct Args {
    /// Training iterations.
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Parallel environments.
    #[arg(long, default_value_t = 32)]
    envs: usize,
    /// Seed (weights, sampling, environments).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the CSV log, the training curve and the checkpoint go.
    #[arg(long, default_value = "out/ppo_pendulum")]
    out_dir: PathBuf,
    /// Print one line per iteration.
    #[arg(long, default_value_t = false)]
    verbose: bool,
    /// Discount.
    #[arg(long, default_value_t = 0.95)]
    gamma: f32,
    /// KL target of the adaptive learning rate (0: fixed learning rate).
    #[arg(long, default_value_t = 0.01)]
    kl_target: f32,
    /// Reward scale during training (evaluation is unscaled).
    #[arg(long, default_value_t = 0.1)]
    reward_scale: f32,
    /// Passes over each rollout.
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Mini-batches per pass.
    #[arg(long, default_value_t = 4)]
    minibatches: usize,
    /// Steps per environment per iteration.
    #[arg(long, default_value_t = 128)]
    steps_per_env: usize,
    /// (Initial) learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
}

/// Mean return of the deterministic policy over `episodes` fresh episodes.
fn evaluate(policy: &mut ActorCritic, episodes: usize, seed: u64) -> Result<f64, Box<dyn Error>> {
    let mut env = Pendulum::new(episodes, seed);
    let mut b = StepBuffers::for_env(&env);
    env.reset(&mut b)?;
    let mut actions = vec![0.0f32; episodes];
    let mut total = 0.0f64;
    for _ in 0..Pendulum::MAX_STEPS {
        policy.act_inference(
            &b.obs.clone(),
            episodes,
            &mut actions,
            Threads::Single.par(),
        )?;
        env.step(&actions, &mut b)?;
        total += b.rewards.iter().map(|&r| f64::from(r)).sum::<f64>();
    }
    Ok(total / episodes as f64)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    let policy = ActorCriticConfig::pendulum(args.seed);
    let mut ppo = PpoConfig::pendulum();
    ppo.gamma = args.gamma;
    ppo.epochs = args.epochs;
    ppo.minibatches = args.minibatches;
    ppo.steps_per_env = args.steps_per_env;
    ppo.learning_rate = args.lr;
    ppo.schedule = if args.kl_target > 0.0 {
        LrSchedule::Adaptive {
            kl_target: args.kl_target,
        }
    } else {
        LrSchedule::Fixed
    };
    let env = Pendulum::new(args.envs, args.seed).with_reward_scale(args.reward_scale);
    let config = RunnerConfig {
        seed: args.seed,
        log_dir: Some(args.out_dir.clone()),
        progress: args.verbose,
        save_every: 0,
        ..RunnerConfig::default()
    };
    let mut runner = Runner::ppo(env, policy, ppo, config)?;
    let t0 = std::time::Instant::now();
    runner.learn(args.iterations)?;
    let train_s = t0.elapsed().as_secs_f64();
    let last = runner
        .history
        .last()
        .and_then(|l| l.get("mean_return"))
        .unwrap_or(f64::NAN);
    eprintln!(
        "trained {} steps in {train_s:.1} s; training return (last 100 episodes, unscaled) {:.1}",
        runner.total_steps,
        last / f64::from(args.reward_scale)
    );
    eprintln!("wrote {}", args.out_dir.display());
    let final_return = evaluate(
        &mut runner.algorithm.ppo.policy,
        100,
        args.seed.wrapping_add(12345),
    )?;
    println!("final_mean_return {final_return:.2}");
    Ok(())
}
