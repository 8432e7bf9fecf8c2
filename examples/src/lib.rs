//! Helpers shared by the workspace examples (the end-to-end recipes): report figures.
//!
//! ```
//! let d = locotouch_examples::font_ready();
//! assert!(d);
//! ```

use std::path::Path;

use locotouch_discrepancy::{Diagnosis, Residual};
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
    if let Some(c) = &d.calibration {
        labels.push("calibrated".into());
        gaps.push(c.gap_calibrated);
    }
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
    let both = 100.0 * (d.noise_floor + d.model_form_floor);
    let orange = RGBColor(230, 140, 20);
    c.draw_series(std::iter::once(PathElement::new(
        vec![
            (SegmentValue::Exact(0), both),
            (SegmentValue::Exact(n), both),
        ],
        orange.stroke_width(2),
    )))?
    .label("noise + model-form floor")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], orange.stroke_width(2)));
    c.configure_series_labels()
        .label_font(("sans-serif", 13))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}

/// A deployment run at a glance: the supervisor's mode over time, the foot contacts (FR, FL,
/// RR, RL), the number of taxels in contact, and the front-right thigh and calf (target and
/// measured) from the run's recording. `modes` are `(time s, name)` at each change.
pub fn deploy_run(
    path: &Path,
    frames: &[locotouch_env::recording::RecordedFrame],
    modes: &[(f64, String)],
    end_s: f64,
) -> Result<(), Error> {
    font_ready();
    let root = BitMapBackend::new(path, (960, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((4, 1));
    let t_max = end_s.max(1e-3);
    let palette = [
        RGBColor(200, 200, 200),
        RGBColor(120, 170, 220),
        RGBColor(90, 180, 120),
        RGBColor(240, 170, 60),
        RGBColor(200, 90, 90),
        RGBColor(150, 110, 190),
    ];
    let mut names: Vec<&str> = Vec::new();
    for (_, m) in modes {
        if !names.contains(&m.as_str()) {
            names.push(m);
        }
    }
    // 1. Modes.
    let mut c = ChartBuilder::on(&panels[0])
        .caption("deployment: supervisor mode", ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(20)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..t_max, 0.0..1.0)?;
    c.configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .label_style(("sans-serif", 12))
        .draw()?;
    for (k, (t0, m)) in modes.iter().enumerate() {
        let t1 = modes.get(k + 1).map_or(t_max, |n| n.0);
        let i = names.iter().position(|n| n == m).unwrap_or(0);
        let color = palette[i % palette.len()];
        c.draw_series(std::iter::once(Rectangle::new(
            [(*t0, 0.0), (t1, 1.0)],
            color.filled(),
        )))?
        .label(m.clone())
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 11))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    // 2. Foot contacts.
    let mut c = ChartBuilder::on(&panels[1])
        .caption("foot contacts (FR, FL, RR, RL)", ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(20)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..t_max, 0.0..4.0)?;
    c.configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .label_style(("sans-serif", 12))
        .draw()?;
    // Each frame's bar spans the typical frame interval (the median: stalls make outliers).
    let mut gaps: Vec<f64> = frames.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
    gaps.sort_by(f64::total_cmp);
    let dt = gaps
        .get(gaps.len() / 2)
        .copied()
        .unwrap_or(0.02)
        .clamp(1e-3, 0.1);
    for f in frames {
        if let Some(contact) = f.foot_contact {
            for (leg, on) in contact.iter().enumerate() {
                if *on {
                    let y = 3.0 - leg as f64;
                    c.draw_series(std::iter::once(Rectangle::new(
                        [(f.t_s, y + 0.15), (f.t_s + dt, y + 0.85)],
                        RGBColor(60, 60, 60).filled(),
                    )))?;
                }
            }
        }
    }
    // 3. Taxels in contact.
    let most = frames
        .iter()
        .map(|f| f.taxels.count_active())
        .max()
        .unwrap_or(0)
        .max(1) as f64;
    let mut c = ChartBuilder::on(&panels[2])
        .caption("taxels in contact", ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(20)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..t_max, 0.0..most * 1.1)?;
    c.configure_mesh().label_style(("sans-serif", 12)).draw()?;
    c.draw_series(frames.iter().map(|f| {
        Circle::new(
            (f.t_s, f.taxels.count_active() as f64),
            2,
            RGBColor(70, 110, 180).filled(),
        )
    }))?;
    // 4. Front-right thigh and calf.
    let mut c = ChartBuilder::on(&panels[3])
        .caption(
            "FR thigh and calf: target (thin) and measured, rad",
            ("sans-serif", 16),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..t_max, -3.0..2.0)?;
    c.configure_mesh()
        .x_desc("time since start, s")
        .label_style(("sans-serif", 12))
        .draw()?;
    for (joint, color) in [(1usize, RGBColor(200, 90, 90)), (2, RGBColor(70, 110, 180))] {
        let q: Vec<(f64, f64)> = frames
            .iter()
            .filter_map(|f| f.q.map(|q| (f.t_s, q[joint])))
            .collect();
        let target: Vec<(f64, f64)> = frames
            .iter()
            .filter_map(|f| f.q_target.map(|q| (f.t_s, q[joint])))
            .collect();
        c.draw_series(q.iter().map(|&p| Circle::new(p, 1, color.filled())))?;
        c.draw_series(
            target
                .iter()
                .map(|&p| Circle::new(p, 1, color.mix(0.35).filled())),
        )?;
    }
    root.present()?;
    Ok(())
}
