//! Train a LocoTouch policy with PPO on the simulated transport environment.
//!
//! ```text
//! cargo run --release --example train -- --task teacher --out models/teacher \
//!     --envs 1024 --iterations 3000 --budget-minutes 120
//! cargo run --release --example train -- --out models/teacher --resume --budget-minutes 60
//! ```
//!
//! Tasks: `teacher` (object state, no tactile pipeline), `teacher-no-object` (the paper's
//! ablation: the actor sees proprioception only), `locomotion` (the authors' locomotion
//! configuration, no object). Networks: `paper` ([512, 256, 128]) or `cpu` ([256, 128, 64]).
//! The run writes into `--out`: `config.json` (the recipe), `ppo_last.safetensors` (networks,
//! optimiser and curriculum, saved every `--save-every` iterations and at the end),
//! `training.csv` (every reward term, episode length, curriculum level, termination causes,
//! samples per second) and `training.png`. `--budget-minutes` ends the run on a checkpoint
//! once the budget is spent; `--resume` continues from the directory's checkpoint and log.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use locotouch_env::training::{
    TaskPreset, TrainEnv, TrainEnvConfig, TrainRecipe, load_actor_critic, warm_start,
};
use locotouch_gait::Symmetry;
use locotouch_policy::{
    ActorCriticConfig, PpoConfig, Runner, RunnerConfig, SymmetryConfig, Threads, VecEnv, read_csv,
};

type Error = Box<dyn std::error::Error>;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum NetsArg {
    /// Actor and critic [512, 256, 128] (the paper's).
    Paper,
    /// Actor and critic [256, 128, 64] (cheaper on a CPU).
    Cpu,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SymmetryArg {
    /// gamma_sym = alpha_task f_sym (the paper's method).
    Adaptive,
    /// gamma_sym = 1 (the paper's symmetry baseline).
    Constant,
}

#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum MirrorArg {
    /// No left-right symmetry in the update.
    Off,
    /// Every mini-batch doubled with its mirror image (rsl_rl's data augmentation).
    Augment,
    /// A mirror loss on the actor's mean actions.
    Loss,
    /// Both.
    Both,
}

#[derive(Parser, Debug)]
#[command(about = "Train a LocoTouch policy with PPO")]
struct Args {
    /// Task preset: teacher, teacher-no-object or locomotion (ignored with --resume: the
    /// directory's recipe is used).
    #[arg(long, default_value = "teacher")]
    task: TaskPreset,
    /// Network preset (ignored with --resume).
    #[arg(long, value_enum, default_value = "cpu")]
    nets: NetsArg,
    /// Give the critic the privileged block (base velocity, base height, foot contacts and
    /// timers; `ObservationSet::critic_privileged`); the actor is unchanged (ignored with
    /// --resume).
    #[arg(long)]
    privileged_critic: bool,
    /// How the gait reward sets gamma_sym for a diagonal pair in swing: `adaptive` (f_sym, the
    /// paper's method) or `constant` (gamma_sym = 1, the paper's symmetry baseline); ignored
    /// with --resume.
    #[arg(long, value_enum, default_value = "adaptive")]
    symmetry: SymmetryArg,
    /// Left-right symmetry in the PPO update (the Go1's left and right are alike and no
    /// reward tells them apart): `augment` doubles every mini-batch with its mirror image,
    /// `loss` adds a mirror loss, `both` does both (`locotouch_env::training::mirror`); ignored
    /// with --resume.
    #[arg(long, value_enum, default_value = "off")]
    mirror: MirrorArg,
    /// Weight of the mirror loss with `--mirror loss|both` (ignored with --resume).
    #[arg(long, default_value_t = 1.0)]
    mirror_loss_coef: f32,
    /// Worlds stepped together (ignored with --resume).
    #[arg(long, default_value_t = 256)]
    envs: usize,
    /// Steps per world per iteration (ignored with --resume).
    #[arg(long, default_value_t = 24)]
    steps_per_env: usize,
    /// Iterations to run (at most; the budget may end the run first).
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Seed of the worlds, the initial weights and the action noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Threads for the physics and the matrix products.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Wall-clock budget, minutes: the run ends on a checkpoint once it is spent.
    #[arg(long)]
    budget_minutes: Option<f64>,
    /// Continue from `--out`'s checkpoint and log.
    #[arg(long)]
    resume: bool,
    /// Start a new run from another run's networks (its directory: `config.json` and
    /// `ppo_last.safetensors`), such as the transport teacher from a locomotion policy: the
    /// layers are copied, inputs the source lacks (the object state) start at zero weight, the
    /// action noise is the source's (`locotouch_env::training::warm_start`).
    #[arg(long, conflicts_with = "resume")]
    init_from: Option<PathBuf>,
    /// Save the checkpoint and the log every this many iterations.
    #[arg(long, default_value_t = 25)]
    save_every: usize,
    /// Output directory.
    #[arg(long, default_value = "runs/teacher")]
    out: PathBuf,
}

fn recipe(args: &Args) -> TrainRecipe {
    let hidden = match args.nets {
        NetsArg::Paper => vec![512, 256, 128],
        NetsArg::Cpu => vec![256, 128, 64],
    };
    let mut env = args.task.env();
    env.observations.critic_privileged = args.privileged_critic;
    env.gait.symmetry = match args.symmetry {
        SymmetryArg::Adaptive => Symmetry::Adaptive,
        SymmetryArg::Constant => Symmetry::Constant,
    };
    TrainRecipe {
        task: args.task,
        env,
        train_env: TrainEnvConfig {
            envs: args.envs,
            seed: args.seed,
            random_initial_lengths: true,
        },
        // Widths are filled in from the environment below.
        policy: ActorCriticConfig {
            actor_hidden: hidden.clone(),
            critic_hidden: hidden,
            seed: args.seed,
            ..ActorCriticConfig::default()
        },
        ppo: PpoConfig {
            steps_per_env: args.steps_per_env,
            symmetry: SymmetryConfig {
                augment: matches!(args.mirror, MirrorArg::Augment | MirrorArg::Both),
                mirror_loss_coef: if matches!(args.mirror, MirrorArg::Loss | MirrorArg::Both) {
                    args.mirror_loss_coef
                } else {
                    0.0
                },
            },
            ..PpoConfig::default()
        },
        warm_start_from: args.init_from.as_ref().map(|p| p.display().to_string()),
    }
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    let start = Instant::now();
    let deadline = args
        .budget_minutes
        .map(|m| start + Duration::from_secs_f64((m * 60.0).max(0.0)));
    rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.max(1))
        .build_global()?;
    let checkpoint = args.out.join("ppo_last.safetensors");
    let mut recipe = if args.resume {
        TrainRecipe::load(&args.out)?
    } else {
        recipe(&args)
    };
    let env = TrainEnv::new(recipe.env.clone(), recipe.train_env.clone())?;
    recipe.policy.obs_dim = env.obs_dim();
    recipe.policy.critic_obs_dim = env.critic_obs_dim();
    recipe.policy.actions = env.action_dim();
    if !args.resume {
        if checkpoint.exists() {
            return Err(format!(
                "{} exists: pass --resume to continue it, or choose another --out",
                checkpoint.display()
            )
            .into());
        }
        recipe.save(&args.out)?;
    }
    let config = RunnerConfig {
        seed: args.seed,
        threads: Threads::Count(args.threads),
        log_dir: Some(args.out.clone()),
        save_every: 0,
        episode_window: 200,
        progress: true,
    };
    let mut runner = Runner::ppo(env, recipe.policy.clone(), recipe.ppo.clone(), config)?;
    locotouch_env::training::set_mirror_if_used(&mut runner.algorithm.ppo, &recipe.env)?;
    if let Some(dir) = &args.init_from {
        let source = TrainRecipe::load(dir)?;
        let net = load_actor_critic(&source, &dir.join("ppo_last.safetensors"))?;
        let report = warm_start(
            &net,
            &source.env,
            &mut runner.algorithm.ppo.policy,
            &recipe.env,
            true,
        )?;
        eprintln!(
            "warm start from {} ({}): actor {:?} copied, {:?} at zero; critic {:?} copied, \
             {:?} at zero",
            dir.display(),
            source.task.name(),
            report.actor_copied,
            report.actor_zeroed,
            report.critic_copied,
            report.critic_zeroed
        );
    }
    if args.resume {
        runner.resume(&checkpoint)?;
        let csv = args.out.join("training.csv");
        if csv.exists() {
            runner.history = read_csv(&csv)?;
            runner.history.truncate(runner.iteration);
        }
        eprintln!(
            "resumed {} at iteration {} ({} samples)",
            args.out.display(),
            runner.iteration,
            runner.total_steps
        );
    }
    let first_this_run = runner.history.len();
    let mut left = args.iterations;
    while left > 0 && deadline.is_none_or(|d| Instant::now() < d) {
        let chunk = left.min(args.save_every.max(1));
        let done = runner.learn_until(chunk, deadline)?.len();
        left -= done.min(left);
        if done < chunk {
            break;
        }
    }
    let last = runner.history.last();
    println!(
        "{}: {} iterations, {} samples, {:.1} min this run; mean episode {:.2} s, curriculum {}/{}",
        args.out.display(),
        runner.iteration,
        runner.total_steps,
        start.elapsed().as_secs_f64() / 60.0,
        last.and_then(|l| l.get("episode/length_s"))
            .unwrap_or(f64::NAN),
        last.and_then(|l| l.get("curriculum/lin_bins"))
            .unwrap_or(f64::NAN),
        last.and_then(|l| l.get("curriculum/ang_bins"))
            .unwrap_or(f64::NAN),
    );
    // The loop's cost per training sample, this run's iterations but its first (warm-up).
    let logs = &runner.history[first_this_run..];
    let logs = if logs.len() > 1 { &logs[1..] } else { logs };
    let per_iteration =
        (runner.algorithm.ppo.config.steps_per_env * runner.algorithm.env.num_envs()) as f64;
    let samples = per_iteration * logs.len() as f64;
    let seconds = |k: &str| logs.iter().map(|l| l.get(k).unwrap_or(0.0)).sum::<f64>();
    let total_s: f64 = logs
        .iter()
        .map(|l| per_iteration / l.steps_per_s.max(1e-12))
        .sum();
    let (env_s, inference_s, update_s) = (
        seconds("time/env_s"),
        seconds("time/inference_s"),
        seconds("time/update_s"),
    );
    // What one stored training sample costs: the rollout's buffers over its samples.
    let rollout = runner.algorithm.rollout();
    let stored = rollout.steps * rollout.envs;
    if stored > 0 {
        println!(
            "memory: {:.0} bytes per stored sample ({stored} samples in {:.1} MB)",
            rollout.bytes() as f64 / stored as f64,
            rollout.bytes() as f64 / 1e6
        );
    }
    if samples > 0.0 {
        // The update's matrix products against the machine's GEMM peak (`bench_nets`'
        // `gemm_2048_gflops`): the physical limit of the update's share.
        let ppo = &runner.algorithm.ppo;
        let per_pass = ppo.policy.update_flops_per_sample();
        let epochs = ppo.config.epochs as f64;
        if update_s > 0.0 {
            println!(
                "update: {:.2} MFLOP per sample and epoch ({} epochs: {:.1} MFLOP per sample), {:.1} GFLOP/s",
                per_pass / 1e6,
                ppo.config.epochs,
                epochs * per_pass / 1e6,
                epochs * per_pass * samples / update_s / 1e9
            );
        }
        let ms = |s: f64| 1e3 * s / samples;
        println!(
            "ms per training sample ({} threads, {} iterations): {:.4} (environment {:.4}, inference {:.4}, update {:.4}, other {:.4})",
            args.threads,
            logs.len(),
            ms(total_s),
            ms(env_s),
            ms(inference_s),
            ms(update_s),
            ms(total_s - env_s - inference_s - update_s),
        );
    }
    Ok(())
}
