//! Rolls out one transport episode and draws it as a PNG: the base and object trajectories, the
//! object's position on the back, the tactile map over time and the foot-contact pattern (the
//! panels of the paper's tracking figure).
//!
//! `cargo run --release -p locotouch-env --example episode_figure -- --out episode.png`
//!
//! Actions are zero (the robot stands under PD and the object settles) or seeded Gaussian noise
//! (`--actions random --scale 0.5`, which makes the feet lift and land). A trained policy is rolled
//! out the same way by the workspace examples, which depend on locotouch-policy.

use std::path::PathBuf;

use clap::{Parser, ValueEnum};
use locotouch_env::{EnvConfig, TransportEnv};
use plotters::prelude::*;
use plotters::style::FontStyle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Actions {
    /// All-zero actions: the default pose under PD.
    Zero,
    /// Independent Gaussian actions with standard deviation `--scale`, new each control step.
    Random,
}

#[derive(Parser, Debug)]
#[command(about = "Draw one simulated transport episode as a PNG")]
struct Args {
    /// Output PNG.
    #[arg(long, default_value = "episode.png")]
    out: PathBuf,
    /// Episode length, s (the world is stepped on past a termination, which is marked).
    #[arg(long, default_value_t = 4.0)]
    seconds: f32,
    /// Environment and action seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Which actions to apply.
    #[arg(long, value_enum, default_value_t = Actions::Random)]
    actions: Actions,
    /// Standard deviation of the random actions (policy units: target = default + 0.25 a).
    #[arg(long, default_value_t = 0.5)]
    scale: f32,
    /// Number of tactile snapshots drawn.
    #[arg(long, default_value_t = 10)]
    snapshots: usize,
}

/// One control step of the episode.
struct Frame {
    t_s: f32,
    base_w: [f32; 3],
    object_w: Option<[f32; 3]>,
    object_in_base: Option<[f32; 3]>,
    taxels: Vec<bool>,
    feet_in_contact: [bool; 4],
}

fn gaussian(rng: &mut impl Rng) -> f32 {
    let (u1, u2): (f32, f32) = (rng.random::<f32>().max(1e-12), rng.random());
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

type Rollout = (Vec<Frame>, EnvConfig, Option<f32>);

fn rollout(args: &Args) -> Result<Rollout, Box<dyn std::error::Error>> {
    let config = EnvConfig::default();
    let mut env = TransportEnv::new(config.clone(), args.seed)?;
    env.reset(None)?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed);
    let control_dt = config.decimation as f32 * env.world().config().dt_s;
    let steps = (args.seconds / control_dt).round() as usize;
    let mut frames = Vec::with_capacity(steps);
    // The world keeps going after a termination, so the figure shows what the termination meant.
    let mut terminated_at_s = None;
    for k in 0..steps {
        let action: Vec<f32> = match args.actions {
            Actions::Zero => vec![0.0; 12],
            Actions::Random => (0..12).map(|_| args.scale * gaussian(&mut rng)).collect(),
        };
        let info = env.step(&action)?;
        let robot = env.world().robot_state();
        let object = env.world().object_state();
        let object_in_base = env.object_in_base().map(|p| {
            let t = p.translation.vector;
            [t.x as f32, t.y as f32, t.z as f32]
        });
        let contacts = env.contacts();
        frames.push(Frame {
            t_s: (k + 1) as f32 * control_dt,
            base_w: robot.base_pos_w,
            object_w: object.map(|o| o.pos_w),
            object_in_base,
            taxels: env.tactile_map().bits().to_vec(),
            feet_in_contact: std::array::from_fn(|f| {
                contacts.foot_force_n[f] > config.foot_contact_n
            }),
        });
        if info.terminated && terminated_at_s.is_none() {
            terminated_at_s = Some((k + 1) as f32 * control_dt);
        }
    }
    Ok((frames, config, terminated_at_s))
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

fn range_of(values: impl Iterator<Item = f32>, pad: f32) -> std::ops::Range<f32> {
    let (lo, hi) = values.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if lo.is_finite() {
        let p = ((hi - lo) * 0.1).max(pad);
        (lo - p)..(hi + p)
    } else {
        -1.0..1.0
    }
}

fn trajectories(area: &Area, frames: &[Frame]) -> DrawResult<()> {
    let xs = frames
        .iter()
        .flat_map(|f| [Some(f.base_w[0]), f.object_w.map(|o| o[0])])
        .flatten();
    let ys = frames
        .iter()
        .flat_map(|f| [Some(f.base_w[1]), f.object_w.map(|o| o[1])])
        .flatten();
    let mut c = ChartBuilder::on(area)
        .caption("base and object, world x-y (m)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(range_of(xs, 0.05), range_of(ys, 0.05))?;
    c.configure_mesh().label_style(("sans-serif", 12)).draw()?;
    c.draw_series(LineSeries::new(
        frames.iter().map(|f| (f.base_w[0], f.base_w[1])),
        BLUE.stroke_width(2),
    ))?
    .label("base")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    c.draw_series(LineSeries::new(
        frames
            .iter()
            .filter_map(|f| f.object_w.map(|o| (o[0], o[1]))),
        RED.stroke_width(2),
    ))?
    .label("object")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
    c.configure_series_labels()
        .label_font(("sans-serif", 12))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    Ok(())
}

fn object_on_back(area: &Area, frames: &[Frame], t_end: f32, end: Option<f32>) -> DrawResult<()> {
    let vals = frames
        .iter()
        .filter_map(|f| f.object_in_base)
        .flat_map(|p| p.into_iter());
    let mut c = ChartBuilder::on(area)
        .caption("object in the base frame (m)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, range_of(vals, 0.02))?;
    c.configure_mesh()
        .x_desc("t (s)")
        .label_style(("sans-serif", 12))
        .draw()?;
    for (axis, name, color) in [(0, "x", RED), (1, "y", GREEN), (2, "z", BLUE)] {
        c.draw_series(LineSeries::new(
            frames
                .iter()
                .filter_map(|f| f.object_in_base.map(|p| (f.t_s, p[axis]))),
            color.stroke_width(2),
        ))?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    if let Some(t) = end {
        let y = c.y_range();
        c.draw_series(std::iter::once(PathElement::new(
            vec![(t, y.start), (t, y.end)],
            BLACK.stroke_width(1),
        )))?
        .label("terminated")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(1)));
    }
    c.configure_series_labels()
        .label_font(("sans-serif", 12))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    Ok(())
}

fn tactile_strip(
    area: &Area,
    frames: &[Frame],
    snapshots: usize,
    t_strip: f32,
    rows: usize,
    cols: usize,
) -> DrawResult<()> {
    let area = area.titled(
        "tactile map over time, up to the termination (top = front, left = robot's left; black = on)",
        ("sans-serif", 18),
    )?;
    // Snapshots spread over [0, t_strip]: up to the termination, where the story is.
    let shown: Vec<&Frame> = frames.iter().filter(|f| f.t_s <= t_strip + 1e-6).collect();
    let n = snapshots.clamp(1, shown.len().max(1));
    let cells = area.split_evenly((1, n));
    for (i, cell) in cells.iter().enumerate() {
        let k = ((i + 1) * shown.len()) / n;
        let Some(frame) = k.checked_sub(1).and_then(|k| shown.get(k)) else {
            continue;
        };
        let (w, h) = cell.dim_in_pixel();
        let label_h: i32 = 22;
        let px = ((w as i32 - 8) / cols as i32)
            .min((h as i32 - label_h - 4) / rows as i32)
            .max(1);
        let x0 = (w as i32 - px * cols as i32) / 2;
        cell.draw(&Text::new(
            format!("t = {:.2} s", frame.t_s),
            (x0, 2),
            ("sans-serif", 14),
        ))?;
        for r in 0..rows {
            for col in 0..cols {
                let on = frame.taxels.get(r * cols + col).copied().unwrap_or(false);
                let (x, y) = (x0 + col as i32 * px, label_h + r as i32 * px);
                let style = if on {
                    BLACK.filled()
                } else {
                    RGBColor(235, 235, 235).filled()
                };
                cell.draw(&Rectangle::new([(x, y), (x + px - 1, y + px - 1)], style))?;
            }
        }
    }
    Ok(())
}

fn contact_pattern(
    area: &Area,
    frames: &[Frame],
    t_end: f32,
    dt: f32,
    end: Option<f32>,
) -> DrawResult<()> {
    let names = ["FR", "FL", "RR", "RL"];
    let mut c = ChartBuilder::on(area)
        .caption(
            "foot contacts (dark = in contact, red line = terminated)",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0f32..4.0)?;
    c.configure_mesh()
        .x_desc("t (s)")
        .y_labels(9)
        .y_label_formatter(&|y| {
            // Labels at 0.5, 1.5, 2.5, 3.5: the middle of each leg's band.
            let k = (*y - 0.5).round();
            if ((*y - 0.5) - k).abs() < 1e-3 && (0.0..4.0).contains(&k) {
                names[3 - k as usize].to_string()
            } else {
                String::new()
            }
        })
        .disable_y_mesh()
        .label_style(("sans-serif", 12))
        .draw()?;
    for (leg, _) in names.iter().enumerate() {
        let y0 = 3.0 - leg as f32;
        c.draw_series(frames.iter().filter(|f| f.feet_in_contact[leg]).map(|f| {
            Rectangle::new(
                [(f.t_s - dt, y0 + 0.1), (f.t_s, y0 + 0.9)],
                RGBColor(40, 40, 90).filled(),
            )
        }))?;
    }
    if let Some(t) = end {
        c.draw_series(std::iter::once(PathElement::new(
            vec![(t, 0.0), (t, 4.0)],
            RED.stroke_width(2),
        )))?;
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if !(args.seconds > 0.0 && args.scale >= 0.0) {
        return Err("--seconds must be > 0 and --scale >= 0".into());
    }
    let (frames, config, terminated_at_s) = rollout(&args)?;
    let dt = config.decimation as f32 * 0.005;
    let t_end = frames.last().map_or(1.0, |f| f.t_s).max(dt);
    let _ =
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    let root = BitMapBackend::new(&args.out, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(430);
    let (strip, bottom) = rest.split_vertically(300);
    let (left, right) = top.split_horizontally(700);
    trajectories(&left, &frames)?;
    object_on_back(&right, &frames, t_end, terminated_at_s)?;
    let layout = locotouch_tactile::SensorLayout::go1_back();
    // Up to a little past the termination (or the whole episode).
    let t_strip = terminated_at_s.map_or(t_end, |t| (t + 0.1).min(t_end));
    tactile_strip(
        &strip,
        &frames,
        args.snapshots,
        t_strip,
        layout.rows,
        layout.cols,
    )?;
    contact_pattern(&bottom, &frames, t_end, dt, terminated_at_s)?;
    root.present()?;
    let lit: usize = frames
        .iter()
        .map(|f| f.taxels.iter().filter(|b| **b).count())
        .sum();
    let stance: usize = frames
        .iter()
        .map(|f| f.feet_in_contact.iter().filter(|b| **b).count())
        .sum();
    println!(
        "{} control steps ({t_end:.2} s): mean {:.1} taxels on, mean {:.2} feet in contact; wrote {}",
        frames.len(),
        lit as f32 / frames.len().max(1) as f32,
        stance as f32 / frames.len().max(1) as f32,
        args.out.display()
    );
    match terminated_at_s {
        Some(t) => println!("the episode terminated at t = {t:.2} s (marked; stepped on past it)"),
        None => println!("the episode ran to the end without terminating"),
    }
    Ok(())
}
