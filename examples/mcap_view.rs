//! One instant of an MCAP recording drawn as Foxglove's panels show it: the scene from the side
//! and from above (the `/scene` primitives placed by the `/tf` transforms) and the taxel map
//! (`/tactile/image`), read with the `mcap` crate and decoded from the Foxglove schemas alone,
//! as any viewer would (not from our recording format's frames).
//!
//! ```sh
//! cargo run --release --example deploy -- --robot sim --record run.mcap
//! cargo run --release --example mcap_view -- --mcap run.mcap --at-s 5.5 --out frame.png
//! ```

use std::collections::HashMap;
use std::path::PathBuf;

use clap::Parser;
use foxglove::Decode;
use foxglove::messages::{FrameTransforms, Pose, RawImage, SceneUpdate};
use plotters::prelude::*;

type Error = Box<dyn std::error::Error>;

#[derive(Parser, Debug)]
#[command(about = "Draw one instant of an MCAP recording: the scene and the taxel map")]
struct Args {
    /// The recording (`deploy --record run.mcap`, `sim_go1 --record run.mcap`).
    #[arg(long)]
    mcap: PathBuf,
    /// Seconds after the first message (default: the middle of the recording).
    #[arg(long)]
    at_s: Option<f64>,
    /// The PNG to write.
    #[arg(long, default_value = "mcap_view.png")]
    out: PathBuf,
}

type Quat = [f64; 4];
type Vec3 = [f64; 3];

fn rotate(q: Quat, v: Vec3) -> Vec3 {
    locotouch_foxglove::scene::rotate(q, v)
}

fn mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// A rigid transform `x -> p + R(q) x`.
#[derive(Clone, Copy)]
struct Iso(Vec3, Quat);

impl Iso {
    const ID: Iso = Iso([0.0; 3], [1.0, 0.0, 0.0, 0.0]);
    fn then(self, child: Iso) -> Iso {
        let d = rotate(self.1, child.0);
        Iso(
            [self.0[0] + d[0], self.0[1] + d[1], self.0[2] + d[2]],
            mul(self.1, child.1),
        )
    }
    fn apply(self, v: Vec3) -> Vec3 {
        self.then(Iso(v, [1.0, 0.0, 0.0, 0.0])).0
    }
    fn of_pose(p: &Option<Pose>) -> Iso {
        let Some(p) = p else { return Iso::ID };
        let t = p.position.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
        let q = p
            .orientation
            .as_ref()
            .map_or([1.0, 0.0, 0.0, 0.0], |q| [q.w, q.x, q.y, q.z]);
        Iso(t, q)
    }
}

/// Each frame's pose in `world`, from the parent links of one `/tf` message.
fn world_poses(tf: &FrameTransforms) -> HashMap<String, Iso> {
    let parent: HashMap<&str, (&str, Iso)> = tf
        .transforms
        .iter()
        .map(|t| {
            let p = t.translation.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
            let q = t
                .rotation
                .as_ref()
                .map_or([1.0, 0.0, 0.0, 0.0], |q| [q.w, q.x, q.y, q.z]);
            (
                t.child_frame_id.as_str(),
                (t.parent_frame_id.as_str(), Iso(p, q)),
            )
        })
        .collect();
    let mut out = HashMap::from([("world".to_string(), Iso::ID)]);
    for &child in parent.keys() {
        let mut chain = Vec::new();
        let mut at = child;
        while let Some(&(p, iso)) = parent.get(at) {
            chain.push(iso);
            at = p;
            if chain.len() > 32 {
                break;
            }
        }
        let pose = chain.iter().rev().fold(Iso::ID, |acc, &i| acc.then(i));
        out.insert(child.to_string(), pose);
    }
    out
}

/// Wireframe edges (pairs of points in the entity's frame) of the scene's primitives.
fn wireframes(scene: &SceneUpdate, poses: &HashMap<String, Iso>) -> Vec<(Vec<Vec3>, RGBColor)> {
    let mut out = Vec::new();
    let ring = |iso: Iso, r: [f64; 2], z: f64, axes: (usize, usize, usize)| -> Vec<Vec3> {
        (0..=24)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 24.0;
                let mut v = [0.0; 3];
                (v[axes.0], v[axes.1], v[axes.2]) = (r[0] * a.cos(), r[1] * a.sin(), z);
                iso.apply(v)
            })
            .collect()
    };
    for e in &scene.entities {
        let Some(&frame) = poses.get(&e.frame_id) else {
            continue;
        };
        let col = |c: &Option<foxglove::messages::Color>| {
            c.as_ref().map_or(RGBColor(90, 90, 90), |c| {
                RGBColor(
                    (c.r * 255.0) as u8,
                    (c.g * 255.0) as u8,
                    (c.b * 255.0) as u8,
                )
            })
        };
        for c in &e.cubes {
            let iso = frame.then(Iso::of_pose(&c.pose));
            let s = c
                .size
                .as_ref()
                .map_or([0.0; 3], |v| [v.x / 2.0, v.y / 2.0, v.z / 2.0]);
            let corner = |i: usize| {
                iso.apply([
                    if i & 1 == 0 { -s[0] } else { s[0] },
                    if i & 2 == 0 { -s[1] } else { s[1] },
                    if i & 4 == 0 { -s[2] } else { s[2] },
                ])
            };
            for i in 0..8 {
                for bit in [1, 2, 4] {
                    if i & bit == 0 {
                        out.push((vec![corner(i), corner(i | bit)], col(&c.color)));
                    }
                }
            }
        }
        for c in &e.cylinders {
            let iso = frame.then(Iso::of_pose(&c.pose));
            let s = c
                .size
                .as_ref()
                .map_or([0.0; 3], |v| [v.x / 2.0, v.y / 2.0, v.z / 2.0]);
            for z in [-s[2], s[2]] {
                out.push((ring(iso, [s[0], s[1]], z, (0, 1, 2)), col(&c.color)));
            }
            for k in 0..4 {
                let a = std::f64::consts::FRAC_PI_2 * k as f64;
                let (x, y) = (s[0] * a.cos(), s[1] * a.sin());
                out.push((
                    vec![iso.apply([x, y, -s[2]]), iso.apply([x, y, s[2]])],
                    col(&c.color),
                ));
            }
        }
        for sp in &e.spheres {
            let iso = frame.then(Iso::of_pose(&sp.pose));
            let r = sp.size.as_ref().map_or(0.0, |v| v.x / 2.0);
            for axes in [(0, 1, 2), (1, 2, 0), (2, 0, 1)] {
                out.push((ring(iso, [r, r], 0.0, axes), col(&sp.color)));
            }
        }
    }
    out
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    let bytes = std::fs::read(&args.mcap).map_err(|e| format!("{}: {e}", args.mcap.display()))?;
    // (log time, topic, payload) of the three channels, in the file's order.
    let mut messages: Vec<(u64, String, Vec<u8>)> = Vec::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
        if ["/tf", "/scene", "/tactile/image"].contains(&m.channel.topic.as_str()) {
            messages.push((m.log_time, m.channel.topic.clone(), m.data.into_owned()));
        }
    }
    let times: Vec<u64> = messages
        .iter()
        .filter(|m| m.1 == "/tf")
        .map(|m| m.0)
        .collect();
    let (first, last) = match (times.first(), times.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => return Err("no /tf messages: not a locotouch MCAP recording".into()),
    };
    let at = match args.at_s {
        Some(s) => first + (s.max(0.0) * 1e9) as u64,
        None => first + (last - first) / 2,
    };
    // The newest of each channel at or before `at` (the scene: the newest sent).
    let newest = |topic: &str| {
        messages
            .iter()
            .rfind(|m| m.1 == topic && m.0 <= at.max(first))
            .or_else(|| messages.iter().find(|m| m.1 == topic))
    };
    let tf = FrameTransforms::decode(newest("/tf").ok_or("no /tf")?.2.as_slice())?;
    let scene = SceneUpdate::decode(newest("/scene").ok_or("no /scene")?.2.as_slice())?;
    let image = match newest("/tactile/image") {
        Some(m) => Some(RawImage::decode(m.2.as_slice())?),
        None => None,
    };
    let poses = world_poses(&tf);
    let lines = wireframes(&scene, &poses);
    let base = poses.get("base").copied().unwrap_or(Iso::ID);
    // Views in the base's heading: world points turned by minus the base's yaw about its
    // position, so the side view looks at the robot's right side and the top view has it
    // facing +x.
    let q = base.1;
    let yaw = (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
    let (s, c) = (-yaw).sin_cos();
    let heading = |p: &Vec3| {
        let (dx, dy) = (p[0] - base.0[0], p[1] - base.0[1]);
        [c * dx - s * dy, s * dx + c * dy, p[2]]
    };
    let lines: Vec<(Vec<Vec3>, RGBColor)> = lines
        .into_iter()
        .map(|(pts, col)| (pts.iter().map(heading).collect(), col))
        .collect();
    locotouch_examples::font_ready();
    let root = BitMapBackend::new(&args.out, (1200, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let t_s = (at.max(first) - first) as f64 * 1e-9;
    let (left, right) = root.split_horizontally(860);
    let views = left.split_evenly((1, 2));
    let views_named = [
        ("from the right (forward, up)", (0, 2)),
        ("from above (forward, left)", (0, 1)),
    ];
    for (view, (name, (i, j))) in views.iter().zip(views_named) {
        let (cx, cy) = (0.0, if j == 2 { 0.25 } else { 0.0 });
        let mut c = ChartBuilder::on(view)
            .caption(format!("{name} at {t_s:.2} s, m"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(24)
            .y_label_area_size(36)
            .build_cartesian_2d(cx - 0.45..cx + 0.45, cy - 0.45..cy + 0.45)?;
        c.configure_mesh().label_style(("sans-serif", 11)).draw()?;
        if j == 2 {
            c.draw_series(LineSeries::new(
                [(cx - 0.45, 0.0), (cx + 0.45, 0.0)],
                RGBColor(150, 120, 90).stroke_width(2),
            ))?;
        }
        for (pts, color) in &lines {
            c.draw_series(LineSeries::new(
                pts.iter().map(|p| (p[i], p[j])),
                color.stroke_width(2),
            ))?;
        }
    }
    if let Some(img) = image {
        let (w, h) = (img.width as usize, img.height as usize);
        let mut c = ChartBuilder::on(&right)
            .caption("/tactile/image (front at the top)", ("sans-serif", 16))
            .margin(20)
            .build_cartesian_2d(0..w, 0..h)?;
        c.draw_series(
            (0..h)
                .flat_map(|r| (0..w).map(move |col| (r, col)))
                .map(|(r, col)| {
                    let v = img
                        .data
                        .get(r * img.step as usize + col)
                        .copied()
                        .unwrap_or(0);
                    let shade = 235 - (f64::from(v) / 255.0 * 200.0) as u8;
                    Rectangle::new(
                        [(col, h - 1 - r), (col + 1, h - r)],
                        RGBColor(shade, shade, if v > 0 { 120 } else { shade }).filled(),
                    )
                }),
        )?;
    }
    root.present()?;
    println!(
        "{}: the scene at {t_s:.2} s ({} primitives' edges)",
        args.out.display(),
        lines.len()
    );
    Ok(())
}
