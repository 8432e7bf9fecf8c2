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

/// Named curves on one chart (several runs' figure against their samples, say), with a
/// legend, as a PNG of `size` pixels.
pub fn curves(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    size: (u32, u32),
) -> Result<()> {
    ensure_font();
    let finite = series
        .iter()
        .flat_map(|s| s.1.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (x_lo, x_hi, y_lo, y_hi) = finite.fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), p| (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1)),
    );
    if !x_lo.is_finite() {
        return Err(plot_err(path, "no finite point to draw"));
    }
    let pad = 0.05 * (y_hi - y_lo).abs().max(1e-9);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let draw = || -> PlotResult<'_> {
        root.fill(&WHITE)?;
        let mut c = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                x_lo.min(0.0)..x_hi.max(x_lo + 1e-9),
                (y_lo - pad)..(y_hi + pad),
            )?;
        c.configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(("sans-serif", 13))
            .draw()?;
        for (k, (name, pts)) in series.iter().enumerate() {
            const COLORS: [RGBColor; 6] = [
                RGBColor(31, 119, 180),
                RGBColor(214, 39, 40),
                RGBColor(44, 160, 44),
                RGBColor(0, 0, 0),
                RGBColor(255, 127, 14),
                RGBColor(148, 103, 189),
            ];
            let color = COLORS[k % COLORS.len()].to_rgba();
            c.draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| plot_err(path, e))
}
