//! Training-curve figures (feature `plot`).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::error::{PolicyError, Result};
use crate::runner::IterationLog;

fn plot_err(path: &Path, e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

/// Registers the embedded font once.
pub(crate) fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Two panels against environment steps: the mean return (PPO) or the training loss (DAgger),
/// and the value loss (PPO) or the collection MSE (DAgger), as a PNG.
pub fn training_curve(path: &Path, logs: &[IterationLog]) -> Result<()> {
    ensure_font();
    let has = |name: &str| logs.iter().any(|l| l.get(name).is_some());
    let (left_name, right_name) = if has("mean_return") {
        ("mean_return", "value_loss")
    } else {
        ("train_loss", "collection_mse")
    };
    let series = |name: &str| -> Vec<(f64, f64)> {
        logs.iter()
            .filter_map(|l| {
                l.get(name)
                    .filter(|v| v.is_finite())
                    .map(|v| (l.total_steps as f64, v))
            })
            .collect()
    };
    let pts = series(left_name);
    let vloss = series(right_name);
    let x_max = logs.last().map_or(1.0, |l| l.total_steps as f64).max(1.0);
    let (lo, hi) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let (lo, hi) = if lo.is_finite() {
        (
            lo - 0.05 * (hi - lo).abs().max(1.0),
            hi + 0.05 * (hi - lo).abs().max(1.0),
        )
    } else {
        (-1.0, 1.0)
    };
    let v_hi = vloss.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-6) * 1.05;
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let (left, right) = root.split_horizontally(600);
    panel(&left, left_name, pts, x_max, lo..hi, BLUE).map_err(|e| plot_err(path, e))?;
    panel(&right, right_name, vloss, x_max, 0.0..v_hi, RED).map_err(|e| plot_err(path, e))?;
    root.present().map_err(|e| plot_err(path, e))?;
    Ok(())
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type PlotResult<'a> =
    std::result::Result<(), DrawingAreaErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>>;

/// One titled line chart against environment steps.
fn panel<'a>(
    area: &Area<'a>,
    title: &str,
    pts: Vec<(f64, f64)>,
    x_max: f64,
    y: std::ops::Range<f64>,
    color: RGBColor,
) -> PlotResult<'a> {
    let mut c = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, y)?;
    c.configure_mesh()
        .x_desc("environment steps")
        .label_style(("sans-serif", 13))
        .draw()?;
    c.draw_series(LineSeries::new(pts, color.stroke_width(2)))?;
    Ok(())
}
