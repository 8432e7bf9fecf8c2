//! The paper's f_sym figure: f_sym(t) for t_prev / t'_prev in {0.8, 1.0, 1.1, 1.2, 1.4} at
//! t'_prev = 0.2 s, written as a PNG.
//!
//! ```text
//! cargo run --release -p locotouch-gait --example gait_figure -- --out out/f_sym.png
//! ```

use std::error::Error;
use std::path::PathBuf;

use clap::Parser;
use locotouch_gait::FsymParams;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// Draws the f_sym curves.
#[derive(Parser, Debug)]
struct Args {
    /// Output PNG.
    #[arg(long, default_value = "out/f_sym.png")]
    out: PathBuf,
    /// The reference air time t'_prev, s.
    #[arg(long, default_value_t = 0.2)]
    t_prev_other: f64,
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| "could not load the embedded font")?;
    let p = FsymParams::default();
    let t_ref = args.t_prev_other;
    p.f_sym_checked(0.0, t_ref, t_ref)?;
    let ratios = [0.8, 1.0, 1.1, 1.2, 1.4];
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
    ];
    let t_max = 2.0 * t_ref;
    {
        let root = BitMapBackend::new(&args.out, (1500, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!("f_sym(t | t_prev, t'_prev = {t_ref} s)"),
            ("sans-serif", 26),
        )?;
        let panels = root.split_evenly((2, 3));
        let y_range = (p.f_lb - 0.3)..(p.f_ub + 0.3);
        let curve = |t_prev: f64| -> Vec<(f64, f64)> {
            let n = 2000;
            (0..=n)
                .map(|i| {
                    let t = t_max * i as f64 / n as f64;
                    (t, p.f_sym(t, t_prev, t_ref))
                })
                .collect()
        };
        // One set of axes per panel: air time against f_sym.
        let axes = |area, title: &str| -> Result<_, Box<dyn Error>> {
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 20))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(45)
                .build_cartesian_2d(0.0..t_max, y_range.clone())?;
            chart
                .configure_mesh()
                .x_desc("current air time t (s)")
                .y_desc("f_sym")
                .label_style(("sans-serif", 14))
                .draw()?;
            Ok(chart)
        };
        // One panel per ratio, with t_ext and t_tol marked; the last panel overlays them all.
        for (k, (ratio, color)) in ratios.iter().zip(colors).enumerate() {
            let t_prev = ratio * t_ref;
            let b = p.breakpoints(t_prev, t_ref);
            let mut chart = axes(&panels[k], &format!("t_prev = {ratio} t'_prev"))?;
            chart.draw_series(LineSeries::new([(0.0, 0.0), (t_max, 0.0)], BLACK.mix(0.4)))?;
            if t_prev > t_ref {
                for (t, name) in [(b.t_ext_s, "t_ext"), (b.t_tol_s, "t_tol")] {
                    chart.draw_series(DashedLineSeries::new(
                        [(t, y_range.start), (t, y_range.end)],
                        6,
                        4,
                        BLACK.mix(0.5).into(),
                    ))?;
                    chart.draw_series(std::iter::once(Text::new(
                        name,
                        (t, y_range.end - 0.4),
                        ("sans-serif", 14),
                    )))?;
                }
                chart.draw_series(DashedLineSeries::new(
                    [(0.0, b.f_dlb), (t_max, b.f_dlb)],
                    6,
                    4,
                    color.mix(0.5).into(),
                ))?;
            }
            chart.draw_series(LineSeries::new(curve(t_prev), color.stroke_width(3)))?;
        }
        let mut chart = axes(&panels[5], "all ratios")?;
        for (ratio, color) in ratios.iter().zip(colors) {
            chart
                .draw_series(LineSeries::new(curve(ratio * t_ref), color.stroke_width(2)))?
                .label(format!("{ratio} t'_prev"))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::LowerLeft)
            .draw()?;
        root.present()?;
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
