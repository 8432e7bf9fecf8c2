//! Helpers shared by the workspace examples (the end-to-end recipes): report figures.
//!
//! ```
//! let d = locotouch_examples::font_ready();
//! assert!(d);
//! ```

use std::path::Path;

use locotouch_env::discrepancy::{Diagnosis, Residual};
use plotters::prelude::*;
use plotters::style::FontStyle;

type Error = Box<dyn std::error::Error>;

/// Registers the embedded font for the figures (once); always true.
pub fn font_ready() -> bool {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
    true
}

/// Per-taxel disagreement rates, before and after the effects were added, as two heat maps
/// side by side (17 rows, row 1 at the top; column 1, the robot's left, on the left).
pub fn residual_maps(path: &Path, d: &Diagnosis, rows: usize, cols: usize) -> Result<(), Error> {
    font_ready();
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(450);
    let vmax = d
        .residual_before
        .per_taxel
        .iter()
        .chain(&d.residual_after.per_taxel)
        .copied()
        .fold(1e-6, f64::max);
    heat(
        &left,
        "disagreement per taxel, baseline",
        &d.residual_before,
        rows,
        cols,
        vmax,
    )?;
    heat(
        &right,
        "disagreement per taxel, final model",
        &d.residual_after,
        rows,
        cols,
        vmax,
    )?;
    root.present()?;
    Ok(())
}

fn heat(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    r: &Residual,
    rows: usize,
    cols: usize,
    vmax: f64,
) -> Result<(), Error> {
    let area = area.titled(title, ("sans-serif", 17))?;
    let (w, h) = area.dim_in_pixel();
    let px = ((w as i32 - 20) / cols as i32)
        .min((h as i32 - 40) / rows as i32)
        .max(1);
    let x0 = (w as i32 - px * cols as i32) / 2;
    for row in 0..rows {
        for col in 0..cols {
            let v = r.per_taxel.get(row * cols + col).copied().unwrap_or(0.0) / vmax;
            let c = (255.0 * (1.0 - v.clamp(0.0, 1.0))) as u8;
            let (x, y) = (x0 + col as i32 * px, 8 + row as i32 * px);
            area.draw(&Rectangle::new(
                [(x, y), (x + px - 1, y + px - 1)],
                RGBColor(255, c, c).filled(),
            ))?;
        }
    }
    area.draw(&Text::new(
        format!("white = 0, red = {:.1} %", 100.0 * vmax),
        (x0, 14 + rows as i32 * px),
        ("sans-serif", 13),
    ))?;
    Ok(())
}

/// The held-out gap after each step (baseline first), with the noise floor drawn in.
pub fn gap_shrink(path: &Path, d: &Diagnosis) -> Result<(), Error> {
    font_ready();
    let mut labels = vec!["baseline".to_string()];
    let mut gaps = vec![d.gap_before];
    for s in &d.steps {
        labels.push(format!("+ {}", s.effect.name()));
        gaps.push(s.holdout_gap_after);
    }
    if gaps.len() == 1
        || d.steps
            .last()
            .is_some_and(|s| (s.holdout_gap_after - d.gap_after).abs() > 1e-12)
    {
        labels.push("final".into());
        gaps.push(d.gap_after);
    }
    let top = gaps.iter().copied().fold(d.noise_floor, f64::max) * 1.15 * 100.0;
    let root = BitMapBackend::new(path, (760, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = gaps.len();
    let mut c = ChartBuilder::on(&root)
        .caption(
            "held-out gap (% of taxels disagreeing per frame)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((0..n - 1).into_segmented(), 0.0..top.max(1e-3))?;
    c.configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style(("sans-serif", 13))
        .draw()?;
    c.draw_series(gaps.iter().enumerate().map(|(i, g)| {
        Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), 100.0 * g),
            ],
            RGBColor(70, 110, 180).filled(),
        )
    }))?;
    c.draw_series(std::iter::once(PathElement::new(
        vec![
            (SegmentValue::Exact(0), 100.0 * d.noise_floor),
            (SegmentValue::Exact(n), 100.0 * d.noise_floor),
        ],
        RED.stroke_width(2),
    )))?
    .label("noise floor")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
    c.configure_series_labels()
        .label_font(("sans-serif", 13))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}
