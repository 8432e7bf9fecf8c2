//! Several training runs' figure against their samples, on one chart: how many samples each
//! recipe needs (the sample efficiency of issue 13's recipes).
//!
//! ```text
//! cargo run --release --example curves -- --out docs/figures/sample_efficiency.png \
//!     --run "teacher from scratch=models/teacher" \
//!     --run "locomotion=models/locomotion" \
//!     --run "teacher from locomotion=models/teacher_warm@models/locomotion"
//! ```
//!
//! Each `--run` is `label=dir`, or `label=dir@first` for a run that continued another: its
//! samples are counted after all of `first`'s (a warm start). `--column` is any column of the
//! runs' `training.csv` (default `episode/timeout_share`: the share of finished episodes that
//! lasted their whole length, a training-time success rate); `--smooth` averages that many
//! iterations.

use std::path::{Path, PathBuf};

use clap::Parser;
use locotouch_policy::{IterationLog, read_csv};

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "Training runs' figure against their samples, on one chart")]
struct Args {
    /// `label=dir` or `label=dir@first-stage-dir`, repeated.
    #[arg(long = "run", required = true)]
    runs: Vec<String>,
    /// The `training.csv` column to draw.
    #[arg(long, default_value = "episode/timeout_share")]
    column: String,
    /// Iterations averaged per point.
    #[arg(long, default_value_t = 10)]
    smooth: usize,
    /// Chart title (default: the column).
    #[arg(long)]
    title: Option<String>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

fn log(dir: &Path) -> Result<Vec<IterationLog>, Error> {
    let path = dir.join("training.csv");
    read_csv(&path).map_err(|e| format!("{}: {e}", path.display()).into())
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    let mut series = Vec::new();
    for run in &args.runs {
        let (label, rest) = run
            .split_once('=')
            .ok_or_else(|| format!("--run `{run}`: expected label=dir or label=dir@first"))?;
        let (dir, first) = match rest.split_once('@') {
            Some((d, f)) => (d, Some(f)),
            None => (rest, None),
        };
        let offset = match first {
            Some(f) => log(Path::new(f))?.last().map_or(0, |l| l.total_steps),
            None => 0,
        };
        let rows = log(Path::new(dir))?;
        let values: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|l| {
                l.get(&args.column)
                    .filter(|v| v.is_finite())
                    .map(|v| ((l.total_steps + offset) as f64 / 1e6, v))
            })
            .collect();
        if values.is_empty() {
            return Err(format!("{dir}: no column `{}` in its training.csv", args.column).into());
        }
        let k = args.smooth.max(1);
        let pts: Vec<(f64, f64)> = values
            .chunks(k)
            .map(|c| {
                let n = c.len() as f64;
                (c[c.len() - 1].0, c.iter().map(|p| p.1).sum::<f64>() / n)
            })
            .collect();
        println!(
            "{label}: {} iterations, {:.2} M samples (from {:.2} M), last {} {:.3}",
            rows.len(),
            pts.last().map_or(0.0, |p| p.0),
            offset as f64 / 1e6,
            args.column,
            pts.last().map_or(f64::NAN, |p| p.1)
        );
        series.push((label.to_string(), pts));
    }
    let title = args.title.clone().unwrap_or_else(|| args.column.clone());
    locotouch_policy::plot::curves(
        &args.out,
        &title,
        "training samples (millions)",
        &args.column,
        &series,
        (1000, 560),
    )?;
    println!("wrote {}", args.out.display());
    Ok(())
}
