//! Evaluate a trained policy with the paper's protocol: balancing (B, zero commands) and
//! transport (T, non-zero commands from the final ranges); success = no termination (object
//! kept, robot up) for 5 s and for 10 s, in the training environment.
//!
//! ```text
//! cargo run --release --example evaluate -- --model models/teacher
//! cargo run --release --example evaluate -- --model models/locomotion --task teacher
//! cargo run --release --example evaluate -- --model models/student
//! ```
//!
//! A PPO model directory (`train`'s) is run by its actor's mean action; a student directory
//! (`distill`'s: `config.json` a `DistillRecipe`, weights in `student.safetensors`) by the
//! student with its memory, on its distillation environment (the skin on).
//!
//! Prints the table B-5s, B-10s, T-5s, T-10s with counts and writes it as JSON
//! (`--json`, default `<model>/eval.json`). `--task` evaluates the policy on another task's
//! environment with the same observation width (the locomotion baseline on transport).

use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use locotouch_env::distill::{DistillRecipe, StudentPolicy, TactileInput, load_student};
use locotouch_env::training::{
    EvalConfig, MeanAction, TaskPreset, TrainRecipe, evaluate, load_actor_critic,
};
use locotouch_policy::Threads;

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "The paper's success table for a trained policy")]
struct Args {
    /// Model directory (config.json and the checkpoint).
    #[arg(long)]
    model: PathBuf,
    /// Checkpoint file in the model directory (default `ppo_last.safetensors` for a PPO
    /// policy, `student.safetensors` for a student).
    #[arg(long)]
    checkpoint: Option<String>,
    /// Evaluate on this task's environment instead of the model's own (teacher,
    /// teacher-no-object, locomotion).
    #[arg(long)]
    task: Option<TaskPreset>,
    /// Trajectories per task.
    #[arg(long, default_value_t = 8000)]
    trajectories: usize,
    /// Worlds stepped together.
    #[arg(long, default_value_t = 1000)]
    worlds: usize,
    /// Seed of the evaluation worlds.
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Where the table goes as JSON (default `<model>/eval.json`).
    #[arg(long)]
    json: Option<PathBuf>,
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.max(1))
        .build_global()?;
    let eval = EvalConfig {
        trajectories: args.trajectories,
        worlds: args.worlds,
        seed: args.seed,
        ..EvalConfig::default()
    };
    let threads = Threads::Count(args.threads);
    let t0 = Instant::now();
    let (kind, task_name, table) = match TrainRecipe::load(&args.model) {
        Ok(recipe) => {
            let file = args.checkpoint.as_deref().unwrap_or("ppo_last.safetensors");
            let mut net = load_actor_critic(&recipe, &args.model.join(file))?;
            let (task_name, env) = match args.task {
                None => (recipe.task.name().to_string(), recipe.env.clone()),
                Some(t) => (t.name().to_string(), t.env()),
            };
            let mut policy = MeanAction {
                net: &mut net,
                threads,
            };
            let table = evaluate(&env, &mut policy, &eval)?;
            (recipe.task.name().to_string(), task_name, table)
        }
        Err(ppo_err) => {
            let recipe = DistillRecipe::load(&args.model).map_err(|e| {
                format!(
                    "{} is neither a PPO model ({ppo_err}) nor a student ({e})",
                    args.model.display()
                )
            })?;
            if args.task.is_some() {
                return Err("--task applies to PPO policies; a student runs on its own \
                            distillation environment"
                    .into());
            }
            let file = args.checkpoint.as_deref().unwrap_or("student.safetensors");
            let student = load_student(&recipe, &args.model.join(file))?;
            let name = match recipe.distill_env.tactile {
                TactileInput::Skin => "student",
                TactileInput::Zeros => "student_no_tactile",
            };
            let mut policy = StudentPolicy::new(student, recipe.distill_env.tactile, threads);
            let table = evaluate(&recipe.env, &mut policy, &eval)?;
            (name.to_string(), name.to_string(), table)
        }
    };
    let secs = t0.elapsed().as_secs_f64();
    let b = &table.balance;
    let t = &table.transport;
    println!(
        "policy {} ({}) on {task_name}, {} + {} trajectories, {secs:.0} s",
        args.model.display(),
        kind,
        b.trajectories,
        t.trajectories
    );
    println!("| B-5s | B-10s | T-5s | T-10s |");
    println!("|---|---|---|---|");
    println!(
        "| {:.2} % ({}/{}) | {:.2} % ({}/{}) | {:.2} % ({}/{}) | {:.2} % ({}/{}) |",
        b.success_pct[0],
        b.successes[0],
        b.trajectories,
        b.success_pct[1],
        b.successes[1],
        b.trajectories,
        t.success_pct[0],
        t.successes[0],
        t.trajectories,
        t.success_pct[1],
        t.successes[1],
        t.trajectories
    );
    println!(
        "failures B {:?}, T {:?}; T tracking error {:.3} m/s, {:.3} rad/s (standing still: \
         {:.3} m/s, {:.3} rad/s)",
        b.failures,
        t.failures,
        t.lin_vel_error_m_s,
        t.ang_vel_error_rad_s,
        t.standing_lin_vel_error_m_s,
        t.standing_ang_vel_error_rad_s
    );
    let json = args
        .json
        .unwrap_or_else(|| args.model.join(format!("eval_{task_name}.json")));
    let mut value = serde_json::to_value(&table)?;
    if let Some(o) = value.as_object_mut() {
        o.insert("policy".into(), args.model.display().to_string().into());
        o.insert("task".into(), task_name.into());
        o.insert("seconds".into(), secs.into());
    }
    std::fs::write(&json, serde_json::to_string_pretty(&value)?)?;
    println!("wrote {}", json.display());
    Ok(())
}
