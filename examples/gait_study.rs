//! The paper's symmetry study from `evaluate --gait` results: the distribution of consecutive
//! diagonal-pair air-time ratios of each policy on one chart, and a table of the success rates,
//! the symmetry figures and the stepping frequency.
//!
//! ```text
//! cargo run --release --example evaluate -- --model models/teacher_warm --gait \
//!     --trajectories 1000 --json models/teacher_warm/eval_gait.json
//! cargo run --release --example evaluate -- --model models/teacher_gamma1 --gait \
//!     --trajectories 1000 --json models/teacher_gamma1/eval_gait.json
//! cargo run --release --example gait_study -- --out docs/figures/symmetry_study.png \
//!     --eval "f_sym=models/teacher_warm/eval_gait.json" \
//!     --eval "gamma = 1=models/teacher_gamma1/eval_gait.json"
//! ```
//!
//! A ratio is `t_k / t_(k-1)`: a pair's swing over the other pair's swing before it (1 for a
//! symmetric trot). The chart shows the T task (commands from the final ranges).

use std::path::PathBuf;

use clap::Parser;
use locotouch_gait::GaitSummary;
use serde_json::Value;

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "Gait symmetry of several policies from evaluate --gait")]
struct Args {
    /// `label=path` of an `evaluate --gait` JSON, repeated.
    #[arg(long = "eval", required = true)]
    evals: Vec<String>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

fn field<'a>(v: &'a Value, path: &[&str], file: &str) -> Result<&'a Value, Error> {
    path.iter()
        .try_fold(v, |v, k| v.get(k))
        .ok_or_else(|| format!("{file}: no `{}` (run evaluate with --gait)", path.join(".")).into())
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    let mut series = Vec::new();
    println!(
        "| policy | B-5s | B-10s | T-5s | T-10s | pair swings (T) | swing (FR, RL) / (FL, RR), s | \
         median ratio | within 20 % | mean abs ln ratio | alternation | stepping, Hz |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for e in &args.evals {
        // The last `=` splits: a label may hold one ("gamma = 1"), a path does not.
        let (label, path) = e
            .rsplit_once('=')
            .ok_or_else(|| format!("--eval `{e}`: expected label=path"))?;
        let text = std::fs::read_to_string(path).map_err(|err| format!("{path}: {err}"))?;
        let v: Value = serde_json::from_str(&text).map_err(|err| format!("{path}: {err}"))?;
        let t = field(&v, &["gait", "transport"], path)?;
        let s: GaitSummary = serde_json::from_value(field(t, &["summary"], path)?.clone())?;
        let bin = field(t, &["ratio_bin"], path)?
            .as_f64()
            .ok_or_else(|| format!("{path}: ratio_bin is not a number"))?;
        let counts: Vec<f64> = field(t, &["ratio_counts"], path)?
            .as_array()
            .ok_or_else(|| format!("{path}: ratio_counts is not a list"))?
            .iter()
            .map(|c| c.as_f64().unwrap_or(0.0))
            .collect();
        let total: f64 = counts.iter().sum::<f64>().max(1.0);
        // A step line: each bin's share of the ratios at both of its edges.
        let mut pts = Vec::new();
        for (k, c) in counts.iter().enumerate() {
            let share = 100.0 * c / total;
            pts.push((k as f64 * bin, share));
            pts.push(((k + 1) as f64 * bin, share));
        }
        series.push((label.to_string(), pts));
        let rates = [
            rate(&v, "balance", 0),
            rate(&v, "balance", 1),
            rate(&v, "transport", 0),
            rate(&v, "transport", 1),
        ];
        println!(
            "| {label} | {} | {} | {} | {} | {} | {:.3} / {:.3} | {:.3} | {:.1} % | {:.3} | {:.1} % | {:.2} |",
            rates[0],
            rates[1],
            rates[2],
            rates[3],
            s.swings,
            s.pair_mean_swing_s[0],
            s.pair_mean_swing_s[1],
            s.median_ratio,
            100.0 * s.within_20_percent,
            s.mean_abs_log_ratio,
            100.0 * s.alternation_share,
            s.stepping_hz
        );
    }
    locotouch_policy::plot::curves(
        &args.out,
        "consecutive diagonal-pair air-time ratio, T task",
        "t_k / t_(k-1)",
        "share of swings, % per 0.05",
        &series,
        (900, 500),
    )?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// `success_pct[k]` of a task, `%.2`.
fn rate(v: &Value, task: &str, k: usize) -> String {
    v.get(task)
        .and_then(|t| t.get("success_pct"))
        .and_then(|p| p.get(k))
        .and_then(Value::as_f64)
        .map_or_else(|| "-".into(), |x| format!("{x:.2}"))
}
