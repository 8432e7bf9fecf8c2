//! Independent "measured data" generators for the discrepancy workflow.
//!
//! These programs stand in for real skins. They share only the recording format
//! (`locotouch_env::recording`) and the taxel layout (`locotouch_tactile::SensorLayout`) with
//! the project; their contact mechanics, object motion, noise and effects are their own code,
//! written apart from the diagnosis and its renderer (the Winkler bed and the expanded
//! footprint), so that a diagnosis tested on them is tested on data it did not make.
//!
//! Two skins ([`Mechanics`]):
//! - [`Mechanics::HertzStrip`]: a lying cylinder on an elastic layer presses a Hertzian strip
//!   (half-width `b = sqrt(4 w R / (pi E*))`, elliptical pressure across it) and every taxel
//!   integrates the pressure over its electrode rectangle; each taxel's threshold is scattered
//!   around the nominal (a real skin's taxels differ).
//! - [`Mechanics::GaussDot`]: a stiffer skin whose line load spreads as a narrow Gaussian
//!   across the axis, read by a small circular electrode at each taxel's centre: a narrower
//!   effective contact than the project's model.
//!
//! Hidden effects ([`Hidden`]): latency, row scan skew, dead rows and columns, extra flips, a
//! wider electrode (contact spread), and two that the project's library does not have: a
//! nearest-neighbour bleed (a crosstalk of another form) and taxels stuck on.

use locotouch_env::recording::{RecordedFrame, RecordingHeader};
use locotouch_tactile::{ObjectShape, SensorLayout, TaxelMap};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How a skin turns the cylinder's contact into taxel forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mechanics {
    /// Hertzian strip on an elastic layer, integrated over each electrode rectangle.
    HertzStrip {
        /// Effective modulus E* of the layer, Pa.
        modulus_pa: f64,
        /// Nominal threshold, N.
        threshold_n: f64,
        /// Relative scatter (standard deviation) of the per-taxel thresholds.
        threshold_scatter: f64,
    },
    /// Gaussian line load read by a circular electrode at each taxel's centre.
    GaussDot {
        /// Standard deviation of the load across the axis, m.
        sigma_m: f64,
        /// Electrode radius, m.
        electrode_radius_m: f64,
        /// Threshold, N.
        threshold_n: f64,
    },
}

/// A skin: its mechanics and its own noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skin {
    /// Contact mechanics.
    pub mechanics: Mechanics,
    /// Probability of a flipped reading, each way.
    pub flip_rate: f64,
}

impl Skin {
    /// The first skin: Hertzian strip, E* 120 kPa, threshold 0.06 N with 15 % scatter,
    /// 0.4 % flips.
    pub fn hertz() -> Self {
        Self {
            mechanics: Mechanics::HertzStrip {
                modulus_pa: 1.2e5,
                threshold_n: 0.06,
                threshold_scatter: 0.15,
            },
            flip_rate: 0.004,
        }
    }

    /// The second skin: Gaussian load of 2.5 mm, 4 mm electrode dots, threshold 0.03 N,
    /// 0.3 % flips.
    pub fn gauss() -> Self {
        Self {
            mechanics: Mechanics::GaussDot {
                sigma_m: 0.0025,
                electrode_radius_m: 0.004,
                threshold_n: 0.03,
            },
            flip_rate: 0.003,
        }
    }
}

/// Effects hidden in a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Hidden {
    /// The map shows the world this late, s.
    pub latency_s: f64,
    /// Row r (0-based, front first) is read r times this much later, s.
    pub skew_s_per_row: f64,
    /// Rows (1-based) that read nothing.
    pub dead_rows: Vec<usize>,
    /// Columns (1-based) that read nothing.
    pub dead_columns: Vec<usize>,
    /// Extra flip probability each way (added to the skin's own).
    pub extra_flips: f64,
    /// Electrodes (and so the contact they see) this much larger (1 = none).
    pub spread: f64,
    /// Each taxel gains this fraction of the sum of its four neighbours' forces.
    pub neighbour_bleed: f64,
    /// Taxels (1-based row, column) that always read contact.
    pub stuck_on: Vec<(usize, usize)>,
}

impl Hidden {
    /// Nothing hidden (a negative control).
    pub fn none() -> Self {
        Self {
            spread: 1.0,
            ..Self::default()
        }
    }
}

/// The carried cylinder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    /// Radius, m.
    pub radius_m: f64,
    /// Length, m.
    pub length_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
}

/// The cylinder's motion: a smooth random walk of its centre and heading on the back, with
/// its roll about its own axis following the centre (it rolls as it moves).
#[derive(Debug, Clone)]
pub struct Motion {
    terms: Vec<[(f64, f64, f64); 4]>,
    hop_period_s: Option<f64>,
}

impl Motion {
    /// A seeded motion; `hops` adds a short hop of the object every 1.5-2 s.
    pub fn new(seed: u64, hops: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0f_5c1e);
        let terms = (0..3)
            .map(|_| {
                std::array::from_fn(|_| {
                    (
                        rng.random_range(0.4..1.0),
                        rng.random_range(0.15..1.2),
                        rng.random_range(0.0..std::f64::consts::TAU),
                    )
                })
            })
            .collect();
        Self {
            terms,
            hop_period_s: hops.then(|| rng.random_range(1.5..2.0)),
        }
    }

    fn wave(&self, coord: usize, t: f64) -> f64 {
        let s: f64 = self
            .terms
            .iter()
            .map(|w| {
                let (a, f, p) = w[coord];
                a * (std::f64::consts::TAU * f * t + p).sin()
            })
            .sum();
        s / 3.0
    }

    /// Centre (x, y) in the base frame, heading of the axis from base y (rad), lift (m).
    pub fn at(&self, t: f64) -> (f64, f64, f64, f64) {
        let lift = self.hop_period_s.map_or(0.0, |p| {
            let phase = (t % p) / 0.12;
            if phase < 1.0 {
                0.004 * (std::f64::consts::PI * phase).sin()
            } else {
                0.0
            }
        });
        (
            0.035 * self.wave(0, t),
            0.02 * self.wave(1, t),
            0.2 * self.wave(2, t),
            lift,
        )
    }
}

/// One recording of `seconds` at `rate_hz` of `cylinder` moving on `skin`, with `hidden`.
pub fn record(
    skin: &Skin,
    hidden: &Hidden,
    cylinder: Cylinder,
    motion: &Motion,
    seconds: f64,
    rate_hz: f64,
    seed: u64,
) -> (RecordingHeader, Vec<RecordedFrame>) {
    let layout = SensorLayout::go1_back();
    let (rows, cols) = (layout.rows, layout.cols);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Per-taxel threshold deviations of unit standard deviation (a mean of four uniforms,
    // rescaled: about normal, bounded by +-3.5).
    let scatter: Vec<f64> = (0..rows * cols)
        .map(|_| {
            let u: f64 = (0..4).map(|_| rng.random_range(-1.0..1.0)).sum::<f64>() / 4.0;
            u * 12f64.sqrt()
        })
        .collect();
    let n = (seconds * rate_hz).round() as usize;
    let mut frames = Vec::with_capacity(n);
    let mut force = vec![0.0; rows * cols];
    for k in 0..n {
        let t = (k + 1) as f64 / rate_hz;
        for r in 0..rows {
            let t_row = t - hidden.latency_s - r as f64 * hidden.skew_s_per_row;
            for c in 0..cols {
                force[r * cols + c] =
                    taxel_force(skin, hidden, cylinder, motion, &layout, r, c, t_row);
            }
        }
        if hidden.neighbour_bleed > 0.0 {
            let f0 = force.clone();
            for r in 0..rows {
                for c in 0..cols {
                    let mut s = 0.0;
                    if r > 0 {
                        s += f0[(r - 1) * cols + c];
                    }
                    if r + 1 < rows {
                        s += f0[(r + 1) * cols + c];
                    }
                    if c > 0 {
                        s += f0[r * cols + c - 1];
                    }
                    if c + 1 < cols {
                        s += f0[r * cols + c + 1];
                    }
                    force[r * cols + c] += hidden.neighbour_bleed * s;
                }
            }
        }
        let p = skin.flip_rate + hidden.extra_flips;
        let mut bits = vec![false; rows * cols];
        for (i, b) in bits.iter_mut().enumerate() {
            let threshold = match skin.mechanics {
                Mechanics::HertzStrip {
                    threshold_n,
                    threshold_scatter,
                    ..
                } => threshold_n * (1.0 + threshold_scatter * scatter[i]).max(0.2),
                Mechanics::GaussDot { threshold_n, .. } => threshold_n,
            };
            let (r, c) = (i / cols + 1, i % cols + 1);
            let dead = hidden.dead_rows.contains(&r) || hidden.dead_columns.contains(&c);
            let on = !dead && force[i] > threshold;
            *b = if rng.random::<f64>() < p { !on } else { on };
            if dead {
                *b = false;
            }
            if hidden.stuck_on.contains(&(r, c)) {
                *b = true;
            }
        }
        let (x, y, heading, lift) = motion.at(t);
        // The axis lies along base y turned by the heading; the roll about the axis follows
        // the motion across it (rolling without slip).
        let roll = -(x * heading.cos() + y * heading.sin()) / cylinder.radius_m;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll);
        let q = rot.quaternion();
        let z = layout.plane_z_m + cylinder.radius_m + lift;
        frames.push(RecordedFrame {
            t_s: t,
            object_in_base: [x, y, z, q.w, q.i, q.j, q.k],
            taxels: TaxelMap::from_bits(rows, cols, bits).unwrap_or_else(|_| {
                TaxelMap::zeros(rows, cols) // the layout's own size: cannot fail
            }),
            q: None,
            dq: None,
            q_target: None,
            base_ang_vel: None,
            gravity: None,
            base_lin_vel: None,
            foot_contact: None,
            cmd: None,
        });
    }
    let header = RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: ObjectShape::Cylinder {
            radius_m: cylinder.radius_m,
            length_m: cylinder.length_m,
        },
        mass_kg: cylinder.mass_kg,
        rate_hz,
    };
    (header, frames)
}

/// Force on taxel (r, c) (0-based) at time `t`, N.
#[allow(clippy::too_many_arguments)] // one call site
fn taxel_force(
    skin: &Skin,
    hidden: &Hidden,
    cyl: Cylinder,
    motion: &Motion,
    layout: &SensorLayout,
    r: usize,
    c: usize,
    t: f64,
) -> f64 {
    let (x, y, heading, lift) = motion.at(t);
    if lift > 0.0005 {
        return 0.0;
    }
    let w = cyl.mass_kg * 9.81 / cyl.length_m; // line load, N/m
    // Axis direction in the plane and the normal across it.
    let (d, nrm) = (
        (-heading.sin(), heading.cos()),
        (heading.cos(), heading.sin()),
    );
    let (tx, ty) = (layout.row_center_x_m(r), layout.col_center_y_m(c));
    // Across-axis profile (N/m^2 per unit line load) and the electrode shape.
    let (half_x, half_y) = (
        0.5 * layout.taxel_size_x_m * hidden.spread,
        0.5 * layout.taxel_size_y_m * hidden.spread,
    );
    let samples = 9;
    let mut total = 0.0;
    match skin.mechanics {
        Mechanics::HertzStrip { modulus_pa, .. } => {
            let b = (4.0 * w * cyl.radius_m / (std::f64::consts::PI * modulus_pa)).sqrt();
            let p0 = 2.0 * w / (std::f64::consts::PI * b);
            let cell = (2.0 * half_x / samples as f64) * (2.0 * half_y / samples as f64);
            for i in 0..samples {
                for j in 0..samples {
                    let px = tx - half_x + (i as f64 + 0.5) * 2.0 * half_x / samples as f64;
                    let py = ty - half_y + (j as f64 + 0.5) * 2.0 * half_y / samples as f64;
                    let (dx, dy) = (px - x, py - y);
                    let s = dx * d.0 + dy * d.1;
                    let u = dx * nrm.0 + dy * nrm.1;
                    if s.abs() <= 0.5 * cyl.length_m && u.abs() < b {
                        total += p0 * (1.0 - (u / b).powi(2)).sqrt() * cell;
                    }
                }
            }
        }
        Mechanics::GaussDot {
            sigma_m,
            electrode_radius_m,
            ..
        } => {
            let rad = electrode_radius_m * hidden.spread;
            let cell = (2.0 * rad / samples as f64).powi(2);
            let norm = 1.0 / ((2.0 * std::f64::consts::PI).sqrt() * sigma_m);
            for i in 0..samples {
                for j in 0..samples {
                    let ox = -rad + (i as f64 + 0.5) * 2.0 * rad / samples as f64;
                    let oy = -rad + (j as f64 + 0.5) * 2.0 * rad / samples as f64;
                    if ox * ox + oy * oy > rad * rad {
                        continue;
                    }
                    let (dx, dy) = (tx + ox - x, ty + oy - y);
                    let s = dx * d.0 + dy * d.1;
                    let u = dx * nrm.0 + dy * nrm.1;
                    if s.abs() <= 0.5 * cyl.length_m {
                        total += w * norm * (-0.5 * (u / sigma_m).powi(2)).exp() * cell;
                    }
                }
            }
        }
    }
    total
}
