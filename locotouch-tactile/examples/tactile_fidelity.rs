//! The paper's fidelity figure: Intersect, Filtered and Expanded maps side by side for a
//! cylinder (r = 0.05 m, 0.30 m, 1 kg) at (x = 0.01 m, y = 0, yaw = 0) and (0, 0, 30 deg),
//! written as a PNG and as text.
//!
//! ```text
//! cargo run --release -p locotouch-tactile --example tactile_fidelity -- --out-dir out
//! ```

use std::error::Error;
use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Parser;
use locotouch_tactile::{
    ObjectShape, ReplayConfig, Replayer, SensorLayout, TactileModel, TaxelMap, TaxelModel,
    pose_xyz_yaw,
};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// Writes tactile_fidelity.png and tactile_fidelity.txt.
#[derive(Parser, Debug)]
struct Args {
    /// Output folder (created if missing).
    #[arg(long, default_value = "out")]
    out_dir: PathBuf,
    /// Cylinder mass, kg.
    #[arg(long, default_value_t = 1.0)]
    mass: f64,
}

struct Pose {
    label: &'static str,
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
}

const SCALE_PX_PER_M: f64 = 2000.0;
const PANEL_GAP_PX: i32 = 40;
const TOP_PX: i32 = 70;

fn main() -> Result<(), Box<dyn Error>> {
    let args = Args::parse();
    std::fs::create_dir_all(&args.out_dir)?;
    let layout = SensorLayout::go1_back();
    let (radius, length) = (0.05, 0.30);
    let shape = ObjectShape::Cylinder {
        radius_m: radius,
        length_m: length,
    };
    let poses = [
        Pose {
            label: "x = 0.01 m, y = 0, yaw = 0",
            x_m: 0.01,
            y_m: 0.0,
            yaw_rad: 0.0,
        },
        Pose {
            label: "x = 0, y = 0, yaw = 30 deg",
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 30f64.to_radians(),
        },
    ];

    let mut maps: Vec<Vec<TaxelMap>> = Vec::new();
    let mut text = String::new();
    for pose in &poses {
        let mut row = Vec::new();
        for model in TaxelModel::ALL {
            let mut r = Replayer::new(TactileModel::go1(model), ReplayConfig::default())?;
            let mut f = r.model().zero_forces();
            let mut m = r.model().zero_map();
            let p = pose_xyz_yaw(pose.x_m, pose.y_m, 0.093 + radius, pose.yaw_rad);
            r.replay_map(&shape, &p, args.mass, &mut f, &mut m)?;
            row.push(m);
        }
        writeln!(
            text,
            "cylinder r = {radius} m, L = {length} m, {} kg at {}",
            args.mass, pose.label
        )?;
        writeln!(
            text,
            "{:<16}{:<16}{:<16}",
            "intersect", "filtered", "expanded"
        )?;
        let lines: Vec<Vec<String>> = row
            .iter()
            .map(|m| m.to_string().lines().map(str::to_owned).collect())
            .collect();
        for ((a, b), c) in lines[0].iter().zip(&lines[1]).zip(&lines[2]) {
            writeln!(text, "{a:<16}{b:<16}{c:<16}")?;
        }
        let counts: Vec<usize> = row.iter().map(TaxelMap::count_active).collect();
        writeln!(
            text,
            "active: intersect {}, filtered {}, expanded {}\n",
            counts[0], counts[1], counts[2]
        )?;
        maps.push(row);
    }
    let txt_path = args.out_dir.join("tactile_fidelity.txt");
    std::fs::write(&txt_path, &text)?;
    print!("{text}");

    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| "could not load the embedded font")?;
    let panel_w = (layout.cols as f64 * layout.col_pitch_m * SCALE_PX_PER_M) as i32;
    let panel_h = (layout.rows as f64 * layout.row_pitch_m * SCALE_PX_PER_M) as i32;
    let width = 3 * panel_w + 4 * PANEL_GAP_PX;
    let height = 2 * (panel_h + TOP_PX) + PANEL_GAP_PX;
    let png_path = args.out_dir.join("tactile_fidelity.png");
    {
        let root = BitMapBackend::new(&png_path, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let title = ("sans-serif", 22).into_font();
        let label = ("sans-serif", 16).into_font();
        for (pi, pose) in poses.iter().enumerate() {
            let y0 = pi as i32 * (panel_h + TOP_PX) + TOP_PX;
            root.draw(&Text::new(
                pose.label.to_string(),
                (PANEL_GAP_PX, y0 - 58),
                title.clone(),
            ))?;
            for (mi, model) in TaxelModel::ALL.iter().enumerate() {
                let x0 = PANEL_GAP_PX + mi as i32 * (panel_w + PANEL_GAP_PX);
                let m = &maps[pi][mi];
                root.draw(&Text::new(
                    format!("{model} ({} active)", m.count_active()),
                    (x0, y0 - 24),
                    label.clone(),
                ))?;
                let panel = root
                    .clone()
                    .shrink((x0, y0), (panel_w as u32, panel_h as u32));
                draw_panel(&panel, &layout, m, pose, length)?;
            }
        }
        root.present()?;
    }
    eprintln!("wrote {} and {}", png_path.display(), txt_path.display());
    Ok(())
}

/// One map as a grid seen from above (front up, robot's left on the left), with the
/// cylinder's axis in red.
fn draw_panel(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    layout: &SensorLayout,
    map: &TaxelMap,
    pose: &Pose,
    length: f64,
) -> Result<(), Box<dyn Error>> {
    let to_px = |x: f64, y: f64| {
        let px = (layout.first_center_y_m + 0.5 * layout.col_pitch_m - y) * SCALE_PX_PER_M;
        let py = (layout.first_center_x_m + 0.5 * layout.row_pitch_m - x) * SCALE_PX_PER_M;
        (px as i32, py as i32)
    };
    for r in 0..layout.rows {
        for c in 0..layout.cols {
            let (x, y) = (layout.row_center_x_m(r), layout.col_center_y_m(c));
            let (hx, hy) = (0.5 * layout.taxel_size_x_m, 0.5 * layout.taxel_size_y_m);
            let a = to_px(x + hx, y + hy);
            let b = to_px(x - hx, y - hy);
            let style = if map.get0(r, c) {
                BLACK.filled()
            } else {
                RGBColor(225, 225, 225).filled()
            };
            root.draw(&Rectangle::new([a, b], style))?;
        }
    }
    // The cylinder's axis (along the rotated base y), clipped to the grid's extent.
    let (s, c) = pose.yaw_rad.sin_cos();
    let (ax, ay) = (-s, c);
    let half = 0.5 * length;
    let x_lim = layout.first_center_x_m + 0.5 * layout.row_pitch_m;
    let y_lim = layout.first_center_y_m + 0.5 * layout.col_pitch_m;
    let (mut t0, mut t1) = (-half, half);
    for (p, d, lim) in [(pose.x_m, ax, x_lim), (pose.y_m, ay, y_lim)] {
        if d.abs() > 1e-12 {
            let (a, b) = ((-lim - p) / d, (lim - p) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    if t0 < t1 {
        let a = to_px(pose.x_m + t0 * ax, pose.y_m + t0 * ay);
        let b = to_px(pose.x_m + t1 * ax, pose.y_m + t1 * ay);
        root.draw(&PathElement::new(vec![a, b], RED.stroke_width(2)))?;
    }
    Ok(())
}
