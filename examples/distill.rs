//! Distil the tactile student from a trained teacher with behaviour cloning and DAgger, on the
//! authors' distillation environment (10 s episodes, the final command ranges, 50
//! zero-command steps, 5 % standing worlds, the skin on with 20-40 ms latency).
//!
//! ```text
//! cargo run --release --example distill -- --teacher models/teacher_warm --out models/student \
//!     --budget-minutes 60
//! cargo run --release --example distill -- --out models/student --resume --budget-minutes 60
//! cargo run --release --example evaluate -- --model models/student
//! ```
//!
//! Iteration 0 lets the teacher act until `--bc-steps` steps of completed episodes are
//! recorded; each of the `--dagger-iterations` after it lets the student act for
//! `--steps-per-iteration` more; every step is labelled with the teacher's action and the
//! buffer is never cleared; behaviour cloning trains `--bc-epochs` passes over it, DAgger
//! iteration `i` `--epochs-base + --epochs-per-iteration * i` (whole episodes, the GRU
//! unrolled from each episode's start). The defaults are sized for this 2-core machine (the
//! authors' 400k + 7 x 200k steps and 2000 + 500 i epochs are a GPU's budget). The run writes
//! into `--out`: `config.json` (the recipe, `locotouch_env::distill::DistillRecipe`),
//! `dagger_last.safetensors` (the student and its optimiser, after every iteration),
//! `student.safetensors` (the student's weights alone, what a model directory ships and
//! `evaluate` / `deploy` load),
//! `training.csv` (losses, collection figures, buffer size and memory, seconds spent
//! collecting and training) and `training.png`. `--budget-minutes` starts no iteration once
//! the budget is spent; `--resume` continues from the checkpoint, or from the weights alone
//! with a fresh optimiser where the checkpoint is absent (a committed model directory); the
//! buffer is not stored: it refills from the resumed student's own rollouts. `--no-tactile` trains the paper's
//! "student without tactile input" ablation: the same network and recipe, its map all zeros.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use locotouch_env::distill::{DistillBatch, DistillRecipe, TactileInput, load_student};
use locotouch_env::training::{TrainRecipe, load_actor_critic};
use locotouch_policy::{
    Dagger, DaggerTrainer, DistillEnv, Runner, RunnerConfig, Student, Teacher, Threads, read_csv,
};

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "Distil the tactile student from a trained teacher (BC + DAgger)")]
struct Args {
    /// The teacher's model directory (ignored with --resume: the recipe's is used).
    #[arg(long, default_value = "models/teacher_warm")]
    teacher: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "runs/student")]
    out: PathBuf,
    /// Worlds stepped together [default: 256].
    #[arg(long)]
    envs: Option<usize>,
    /// Steps of completed teacher-driven episodes in iteration 0 [default: 200000].
    #[arg(long)]
    bc_steps: Option<usize>,
    /// DAgger iterations after behaviour cloning [default: 6].
    #[arg(long)]
    dagger_iterations: Option<usize>,
    /// Steps of completed student-driven episodes per DAgger iteration [default: 100000].
    #[arg(long)]
    steps_per_iteration: Option<usize>,
    /// Passes over the buffer in iteration 0 (behaviour cloning) [default: 8].
    #[arg(long)]
    bc_epochs: Option<usize>,
    /// Passes over the buffer in DAgger iteration `i`: `--epochs-base +
    /// --epochs-per-iteration * i` [default: 3].
    #[arg(long)]
    epochs_base: Option<usize>,
    /// See `--epochs-base` [default: 0].
    #[arg(long)]
    epochs_per_iteration: Option<usize>,
    /// Padded steps per training batch [default: 4000].
    #[arg(long)]
    batch_steps: Option<usize>,
    /// AdamW learning rate (the authors' 5e-4 with some 100 times more updates)
    /// [default: 0.001].
    #[arg(long)]
    learning_rate: Option<f32>,
    /// Train the ablation whose tactile input is all zeros.
    #[arg(long)]
    no_tactile: bool,
    /// Seed of the worlds, the student's initial weights and the batch order.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Threads for the physics and the matrix products.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Wall-clock budget, minutes: no iteration starts once it is spent.
    #[arg(long)]
    budget_minutes: Option<f64>,
    /// Continue from `--out`'s checkpoint and log.
    #[arg(long)]
    resume: bool,
}

/// The student's weights alone (no optimiser state), what a model directory ships and
/// `evaluate` and `deploy` load.
const STUDENT_FILE: &str = "student.safetensors";

fn export<E: DistillEnv, T: Teacher>(
    runner: &Runner<DaggerTrainer<E, T>>,
    path: &std::path::Path,
) -> Result<(), Error> {
    let student = &runner.algorithm.dagger.student;
    let mut meta = BTreeMap::new();
    meta.insert("kind".to_string(), "student".to_string());
    meta.insert(
        "config".to_string(),
        serde_json::to_string(&student.config)?,
    );
    meta.insert("algorithm".to_string(), "dagger".to_string());
    meta.insert("iteration".to_string(), runner.iteration.to_string());
    meta.insert("total_steps".to_string(), runner.total_steps.to_string());
    locotouch_policy::checkpoint::save(path, student, &[], &meta)?;
    Ok(())
}

/// `DistillRecipe::for_teacher` with the arguments given over it.
fn recipe(args: &Args, teacher: &TrainRecipe) -> DistillRecipe {
    let mut r = DistillRecipe::for_teacher(&args.teacher.display().to_string(), teacher, args.seed);
    let d = &mut r.dagger;
    let set = |field: &mut usize, arg: Option<usize>| *field = arg.unwrap_or(*field);
    set(&mut r.distill_env.envs, args.envs);
    set(&mut d.bc_steps, args.bc_steps);
    set(&mut d.dagger_iterations, args.dagger_iterations);
    set(&mut d.steps_per_iteration, args.steps_per_iteration);
    set(&mut d.epochs_base, args.epochs_base);
    set(&mut d.epochs_per_iteration, args.epochs_per_iteration);
    set(&mut d.batch_steps, args.batch_steps);
    if let Some(e) = args.bc_epochs {
        d.bc_epochs = Some(e);
    }
    if let Some(lr) = args.learning_rate {
        d.learning_rate = lr;
    }
    if args.no_tactile {
        r.distill_env.tactile = TactileInput::Zeros;
    }
    r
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
    let checkpoint = args.out.join("dagger_last.safetensors");
    let recipe = if args.resume {
        DistillRecipe::load(&args.out)?
    } else {
        if checkpoint.exists() {
            return Err(format!(
                "{} exists: pass --resume to continue it, or choose another --out",
                checkpoint.display()
            )
            .into());
        }
        recipe(&args, &TrainRecipe::load(&args.teacher)?)
    };
    let teacher_dir = PathBuf::from(&recipe.teacher);
    let teacher_recipe = TrainRecipe::load(&teacher_dir)?;
    let teacher = load_actor_critic(&teacher_recipe, &teacher_dir.join("ppo_last.safetensors"))?;
    let env = DistillBatch::new(recipe.env.clone(), &recipe.distill_env)?;
    if env.teacher_obs_dim() != teacher.config.obs_dim {
        return Err(format!(
            "the teacher {} reads {} values; the distillation environment gives {}",
            teacher_dir.display(),
            teacher.config.obs_dim,
            env.teacher_obs_dim()
        )
        .into());
    }
    if !args.resume {
        recipe.save(&args.out)?;
    }
    let threads = Threads::Count(args.threads);
    let dagger = Dagger::new(
        recipe.dagger.clone(),
        Student::new(recipe.student.clone())?,
        threads.par(),
    )?;
    let trainer = DaggerTrainer {
        dagger,
        env,
        teacher,
    };
    let config = RunnerConfig {
        seed: recipe.dagger.seed,
        threads,
        log_dir: Some(args.out.clone()),
        save_every: 0,
        episode_window: 200,
        progress: true,
    };
    let mut runner = Runner::new(trainer, config);
    let weights = args.out.join(STUDENT_FILE);
    if args.resume {
        if checkpoint.exists() {
            runner.resume(&checkpoint)?;
        } else {
            // A committed model directory holds the weights only (the optimiser state would
            // triple its size): continue from them with a fresh optimiser.
            let ck = locotouch_policy::checkpoint::read(&weights)?;
            let student = load_student(&recipe, &weights)?;
            runner.algorithm.dagger.student = student;
            let get = |k: &str| -> Result<u64, Error> {
                Ok(ck
                    .metadata
                    .get(k)
                    .ok_or_else(|| format!("{}: no `{k}` in the metadata", weights.display()))?
                    .parse()?)
            };
            runner.iteration = usize::try_from(get("iteration")?)?;
            runner.total_steps = get("total_steps")?;
            eprintln!(
                "{} has no optimiser state: continuing from {} with a fresh AdamW",
                args.out.display(),
                weights.display()
            );
        }
        let csv = args.out.join("training.csv");
        if csv.exists() {
            runner.history = read_csv(&csv)?;
            runner.history.truncate(runner.iteration);
        }
        eprintln!(
            "resumed {} at iteration {} ({} steps)",
            args.out.display(),
            runner.iteration,
            runner.total_steps
        );
    }
    let total = recipe.dagger.dagger_iterations + 1;
    let first_this_run = runner.history.len();
    let steps_before = runner.total_steps;
    // One iteration at a time: the checkpoint and the weights are written after each.
    while runner.iteration < total && deadline.is_none_or(|d| Instant::now() < d) {
        runner.learn_until(1, deadline)?;
        export(&runner, &weights)?;
    }
    let last = runner.history.last();
    println!(
        "{}: {} of {total} iterations, {} environment steps, {:.1} min this run; buffer {} \
         steps, last train loss {:.4}, collection MSE {:.4}",
        args.out.display(),
        runner.iteration,
        runner.total_steps,
        start.elapsed().as_secs_f64() / 60.0,
        runner.algorithm.dagger.buffer_steps(),
        last.and_then(|l| l.get("train_loss")).unwrap_or(f64::NAN),
        last.and_then(|l| l.get("collection_mse"))
            .unwrap_or(f64::NAN),
    );
    // The distillation's cost per collected sample (an environment step with the teacher's
    // label), this run's iterations: collecting it, and its share of the training epochs.
    let logs = &runner.history[first_this_run.min(runner.history.len())..];
    let samples = runner.total_steps.saturating_sub(steps_before) as f64;
    if samples > 0.0 {
        let seconds = |k: &str| logs.iter().map(|l| l.get(k).unwrap_or(0.0)).sum::<f64>();
        let (collect_s, train_s) = (seconds("collect_s"), seconds("train_s"));
        let trained: f64 = logs
            .iter()
            .map(|l| l.get("epochs").unwrap_or(0.0) * l.get("buffer_steps").unwrap_or(0.0))
            .sum();
        let ms = |s: f64| 1e3 * s / samples;
        println!(
            "ms per distillation sample ({} threads, {} iterations): {:.4} (collection {:.4}, \
             training {:.4}; {:.1} us per trained step)",
            args.threads,
            logs.len(),
            ms(collect_s + train_s),
            ms(collect_s),
            ms(train_s),
            1e6 * train_s / trained.max(1.0),
        );
    }
    Ok(())
}
