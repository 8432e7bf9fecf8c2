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
//! `--gait` adds the gait of every trajectory (the symmetry study's figures: diagonal-pair
//! swing durations, their consecutive ratios as a histogram, the stepping frequency).
//! `--record-episode run.mcap` (or `.jsonl`) records one whole transport trajectory of the
//! first world (from a reset to its end) with the simulator's base pose, for Foxglove or the
//! discrepancy workflow.

use std::path::PathBuf;
use std::time::Instant;

use clap::Parser;
use locotouch_env::distill::{DistillRecipe, StudentPolicy, TactileInput, load_student};
use locotouch_env::recording::{RecordedFrame, RecordingHeader, RecordingWriter};
use locotouch_env::training::{
    EvalConfig, EvalStep, EvalTask, MeanAction, TaskPreset, TrainRecipe, evaluate_observed,
    load_actor_critic,
};
use locotouch_foxglove::{McapConfig, McapRecorder, Sample};
use locotouch_gait::{GaitRecorder, GaitStatistics};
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
    /// Append the table's row to this Markdown file (its header written when the file is new).
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Also record the gait of every trajectory (diagonal-pair swing durations, their
    /// consecutive ratios, the stepping frequency) into the JSON's `gait` section.
    #[arg(long)]
    gait: bool,
    /// Record one whole transport trajectory of the first world here: MCAP for `.mcap` (with
    /// the base's pose in the world), the recording format (JSON Lines) otherwise.
    #[arg(long)]
    record_episode: Option<PathBuf>,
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
    let mut gait = GaitStudy::new(args.gait);
    let mut episode = EpisodeCapture::default();
    let capture = args.record_episode.is_some();
    let mut observe = |s: &EvalStep<'_>| {
        gait.observe(s);
        if capture {
            episode.observe(s);
        }
    };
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
            let table = evaluate_observed(&env, &mut policy, &eval, &mut observe)?;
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
            let table = evaluate_observed(&recipe.env, &mut policy, &eval, &mut observe)?;
            (name.to_string(), name.to_string(), table)
        }
    };
    let secs = t0.elapsed().as_secs_f64();
    if let Some(path) = &args.record_episode {
        episode.write(path)?;
    }
    let b = &table.balance;
    let t = &table.transport;
    println!(
        "policy {} ({}) on {task_name}, {} + {} trajectories, {secs:.0} s, rapier3d {:?}",
        args.model.display(),
        kind,
        b.trajectories,
        t.trajectories,
        locotouch_env::world::RAPIER_BUILD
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
        o.insert(
            "rapier".into(),
            format!("{:?}", locotouch_env::world::RAPIER_BUILD).into(),
        );
        if args.gait {
            o.insert("gait".into(), gait.to_json()?);
        }
    }
    if args.gait {
        for (name, stats) in [("B", &gait.balance), ("T", &gait.transport)] {
            let g = stats.summary();
            println!(
                "gait {name}: {} pair swings of {:.3} s ((FR, RL) {:.3}, (FL, RR) {:.3}), consecutive ratio median {:.3}, \
                 {:.1} % within 20 %, mean |ln ratio| {:.3}, alternation {:.1} %, stepping \
                 {:.2} Hz",
                g.swings,
                g.mean_swing_s,
                g.pair_mean_swing_s[0],
                g.pair_mean_swing_s[1],
                g.median_ratio,
                100.0 * g.within_20_percent,
                g.mean_abs_log_ratio,
                100.0 * g.alternation_share,
                g.stepping_hz
            );
        }
    }
    std::fs::write(&json, serde_json::to_string_pretty(&value)?)?;
    println!("wrote {}", json.display());
    if let Some(md) = &args.markdown {
        use std::io::Write;
        let new = !md.exists();
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(md)?;
        let rapier = locotouch_env::world::RAPIER_BUILD;
        if new {
            writeln!(
                f,
                "| policy | trajectories per task | B-5s | B-10s | T-5s | T-10s | T tracking \
                 error (standing still) | seconds |"
            )?;
            writeln!(f, "|---|---|---|---|---|---|---|---|")?;
        }
        writeln!(
            f,
            "| `{}` ({kind}, rapier3d {rapier:?}) | {} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:.3} m/s, {:.3} \
             rad/s ({:.3}, {:.3}) | {secs:.0} |",
            args.model.display(),
            t.trajectories,
            b.success_pct[0],
            b.success_pct[1],
            t.success_pct[0],
            t.success_pct[1],
            t.lin_vel_error_m_s,
            t.ang_vel_error_rad_s,
            t.standing_lin_vel_error_m_s,
            t.standing_ang_vel_error_rad_s
        )?;
        println!("appended the row to {}", md.display());
    }
    Ok(())
}

/// One whole transport trajectory of world 0: from its first reset to its next end.
#[derive(Default)]
struct EpisodeCapture {
    started: bool,
    done: bool,
    header: Option<RecordingHeader>,
    frames: Vec<(RecordedFrame, [f64; 7])>,
}

impl EpisodeCapture {
    fn observe(&mut self, step: &EvalStep<'_>) {
        if self.done || step.task != EvalTask::Transport {
            return;
        }
        let ended = step.out.terminated[0] || step.out.truncated[0];
        if self.started && (ended || !step.counted[0]) {
            self.done = true;
            return;
        }
        if ended {
            // World 0 was just reset: its trajectory starts now.
            self.started = true;
        }
        if self.started
            && let Some(env) = step.batch.envs().first()
        {
            let s = env.world().robot_state();
            let (p, q) = (s.base_pos_w.map(f64::from), s.base_quat_wxyz.map(f64::from));
            self.header = self.header.take().or_else(|| env.recording_header());
            self.frames.push((
                env.recorded_frame(),
                [p[0], p[1], p[2], q[0], q[1], q[2], q[3]],
            ));
        }
    }

    fn write(&self, path: &std::path::Path) -> Result<(), Error> {
        let header = self
            .header
            .clone()
            .ok_or("--record-episode: no whole transport trajectory of world 0 was seen (more --trajectories)")?;
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
        {
            let mut rec = McapRecorder::create(path, &header, &McapConfig::default())?;
            for (frame, base) in &self.frames {
                rec.write(&Sample {
                    base_in_world: Some(*base),
                    ..Sample::frame(frame)
                });
            }
            rec.finish()?;
        } else {
            let file =
                std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut w = RecordingWriter::new(std::io::BufWriter::new(file), &header)?;
            for (frame, _) in &self.frames {
                w.write(frame)?;
            }
            w.finish()?;
        }
        println!(
            "recorded a transport trajectory of {} frames ({:.1} s{}) to {}",
            self.frames.len(),
            self.frames.last().map_or(0.0, |f| f.0.t_s),
            if self.done {
                ""
            } else {
                ", cut at the evaluation's end"
            },
            path.display()
        );
        Ok(())
    }
}

/// The gait of every counted trajectory, per task.
struct GaitStudy {
    enabled: bool,
    recorders: Vec<GaitRecorder>,
    task: Option<EvalTask>,
    balance: GaitStatistics,
    transport: GaitStatistics,
}

/// Histogram edges of the consecutive ratios in the JSON: 0 to 3 in steps of 0.05.
const RATIO_BIN: f64 = 0.05;
const RATIO_BINS: usize = 60;

impl GaitStudy {
    fn new(enabled: bool) -> Self {
        Self {
            enabled,
            recorders: Vec::new(),
            task: None,
            balance: GaitStatistics::default(),
            transport: GaitStatistics::default(),
        }
    }

    fn observe(&mut self, step: &EvalStep<'_>) {
        if !self.enabled {
            return;
        }
        if self.task != Some(step.task) {
            self.task = Some(step.task);
            self.recorders = vec![GaitRecorder::new(); step.batch.len()];
        }
        let stats = match step.task {
            EvalTask::Balance => &mut self.balance,
            EvalTask::Transport => &mut self.transport,
        };
        for (w, (rec, env)) in self.recorders.iter_mut().zip(step.batch.envs()).enumerate() {
            if step.out.terminated[w] || step.out.truncated[w] {
                rec.reset();
            } else if step.counted[w] {
                rec.observe(
                    env.gait_state().timers(),
                    f64::from(env.policy_dt_s()),
                    stats,
                );
            }
        }
    }

    fn to_json(&self) -> Result<serde_json::Value, Error> {
        let task = |s: &GaitStatistics| -> Result<serde_json::Value, Error> {
            let mut counts = vec![0usize; RATIO_BINS + 1];
            for r in &s.consecutive_ratio {
                counts[((r / RATIO_BIN) as usize).min(RATIO_BINS)] += 1;
            }
            Ok(serde_json::json!({
                "summary": serde_json::to_value(s.summary())?,
                "ratio_bin": RATIO_BIN,
                "ratio_counts": counts,
            }))
        };
        Ok(serde_json::json!({
            "balance": task(&self.balance)?,
            "transport": task(&self.transport)?,
        }))
    }
}
