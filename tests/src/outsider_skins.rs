//! Two more independent "measured data" generators for the discrepancy workflow, written as an
//! outsider would write them: they share with the project only the recording format
//! (`locotouch_env::recording`), the taxel layout (`SensorLayout::go1_back`) and the description
//! of the hidden effects ([`Hidden`], with the carried [`Cylinder`]). Their contact mechanics,
//! object motion, clocks and noise are their own, and differ from each other and from
//! [`crate::skins`].
//!
//! - [`OutsiderSkin::Foam`], a piezoresistive foam skin read at 60 Hz on a regular clock. The
//!   lying cylinder sinks into an 8 mm foam layer; the local pressure follows a stiffening foam
//!   law, `p = K e^1.5` (K = 15 kPa) of the compression `e` under the circular profile of the
//!   cylinder, with the sinking depth solved by bisection for each row's own time so that the
//!   foam carries the weight, including the gait's vertical bounce (+-6-12 % at twice the
//!   stride frequency). Each taxel's electrode integrates the force; the foam's conductance
//!   grows as a power (1.4) of the mean pressure and is read through a voltage divider by a
//!   10-bit ADC with a per-taxel gain (+-20 %), a slow common gain drift (+-10 %, a sinusoid of
//!   25-50 s) and ADC noise (4 counts), binarized at 150 counts. The foam creeps: the divider's
//!   output follows the load with a first-order lag, faster when loaded (about 8 ms) than when
//!   it recovers (about 20 ms), each taxel's time constants scattered by up to 25 %. Noise:
//!   0.3 % flipped readings and 0.2 % of frames that repeat the previous map (a dropped USB
//!   frame).
//! - [`OutsiderSkin::Punch`], a membrane-switch skin at 125 Hz. A stiff membrane over a grid of
//!   snap domes spreads the cylinder's line load (with the trot's footfalls, -19 % to +11 %)
//!   across the axis with an exponential (Laplace) kernel of 3.5 mm, and softens its ends the
//!   same way; a dome of 6 mm square under each taxel centre closes when the force on it
//!   exceeds its own snap force (log-normal, median 10 mN, 25 % scatter of the log) and opens
//!   again below 70 % of it (snap hysteresis). Noise: contact bounce (for one or two frames
//!   after a dome changes its reading chatters, 30 % each frame) and 0.2 % flipped readings.
//!   The device scans on its own regular clock; the host stamps each frame when it arrives,
//!   `nominal + U(-1, 1) ms` (still increasing), and the pose is the world at that stamp.
//!
//! Both move the cylinder as a walking robot would: rolling back and forth across its axis
//! (mostly base x, up to about 4 cm), sliding along it, turning by up to 0.2 rad, with its roll
//! about its own axis following the motion across it (`roll = -across / radius`), and, for odd
//! seeds, short hops (a few mm for about 0.1 s, no contact while in the air) every 1.5-2.5 s.
//! The foam's motion is a 2 Hz gait sway on a noise-driven damped oscillator; the punch skin's
//! is a gait sway with a second harmonic on eased random-walk waypoints (the object rests, then
//! rolls).
//!
//! Every field of [`Hidden`] applies: the map shows the world `latency_s` late and row r
//! (0-based, front first) `r * skew_s_per_row` later still (the world is evaluated at
//! `t - latency - r * skew`); dead rows and columns (1-based) read 0; `extra_flips` adds to the
//! flip rate; `spread` scales the electrode (foam) or dome (punch); `neighbour_bleed` adds that
//! fraction of the four neighbours' forces; `stuck_on` taxels (1-based) read 1.

use crate::skins::{Cylinder, Hidden};
use locotouch_env::recording::{RecordedFrame, RecordingHeader};
use locotouch_tactile::{ObjectShape, SensorLayout, TaxelMap};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Gravity, m/s^2.
const G: f64 = 9.81;
/// The motion is tabulated (or its waypoints drawn) from this time on, s: delays up to this
/// much before the first frame see the motion itself, longer ones its first state.
const MOTION_START_S: f64 = -3.0;

/// One of the two outsider skins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutsiderSkin {
    /// Piezoresistive foam read by a 10-bit ADC at 60 Hz.
    Foam,
    /// Snap-dome membrane switches at 125 Hz with jittered host timestamps.
    Punch,
}

impl OutsiderSkin {
    /// Short name: `"foam"` or `"punch"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Foam => "foam",
            Self::Punch => "punch",
        }
    }

    /// Nominal frame rate, Hz.
    pub fn rate_hz(self) -> f64 {
        match self {
            Self::Foam => 60.0,
            Self::Punch => 125.0,
        }
    }
}

/// One recording of `seconds` of `cylinder` on `skin` with `hidden` effects; seeded (same
/// seed => same bits). The motion depends on the seed only (not on `hidden`), so recordings with
/// and without an effect see the same world; odd seeds hop.
pub fn record_outsider(
    skin: OutsiderSkin,
    hidden: &Hidden,
    cylinder: Cylinder,
    seconds: f64,
    seed: u64,
) -> (RecordingHeader, Vec<RecordedFrame>) {
    let frames = match skin {
        OutsiderSkin::Foam => foam::record(hidden, cylinder, seconds, seed),
        OutsiderSkin::Punch => punch::record(hidden, cylinder, seconds, seed),
    };
    let header = RecordingHeader {
        sensor: "go1_back_17x13".into(),
        object: ObjectShape::Cylinder {
            radius_m: cylinder.radius_m,
            length_m: cylinder.length_m,
        },
        mass_kg: cylinder.mass_kg,
        rate_hz: skin.rate_hz(),
    };
    (header, frames)
}

/// Where the cylinder is at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose {
    /// Centre in the base frame, m.
    x: f64,
    y: f64,
    /// Turn of the axis from base y about base z, rad.
    heading: f64,
    /// Height above resting, m (positive: in the air, no contact).
    lift: f64,
}

impl Pose {
    /// Coordinates of the point (px, py) relative to the cylinder: across the axis, along it.
    fn local(&self, px: f64, py: f64) -> (f64, f64) {
        let (dx, dy) = (px - self.x, py - self.y);
        let (sn, cs) = self.heading.sin_cos();
        (dx * cs + dy * sn, -dx * sn + dy * cs)
    }

    /// `object_in_base` of this pose: the axis is the object's y turned by the heading, the
    /// roll about it follows the displacement across it.
    fn object_in_base(&self, cyl: Cylinder, plane_z_m: f64) -> [f64; 7] {
        let across = self.x * self.heading.cos() + self.y * self.heading.sin();
        let roll = -across / cyl.radius_m;
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.heading)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll);
        let z = plane_z_m + cyl.radius_m + self.lift.max(0.0);
        [self.x, self.y, z, q.w, q.i, q.j, q.k]
    }
}

/// A hop: start, duration (s), height (m).
type Hop = (f64, f64, f64);

/// Hop schedule: the first in 0.3-1.5 s, then one every 1.5-2.5 s, each 80-120 ms long and
/// of a height drawn from `height_m` (m).
fn draw_hops(rng: &mut ChaCha8Rng, seconds: f64, height_m: (f64, f64)) -> Vec<Hop> {
    let mut hops = Vec::new();
    let mut t = rng.random_range(0.3..1.5);
    while t < seconds + 3.0 {
        let dur = rng.random_range(0.08..0.12);
        let h = rng.random_range(height_m.0..height_m.1);
        hops.push((t, dur, h));
        t += rng.random_range(1.5..2.5);
    }
    hops
}

/// The hop in progress at `t`, as (phase in [0, 1), height).
fn hop_at(hops: &[Hop], t: f64) -> Option<(f64, f64)> {
    let i = hops.partition_point(|h| h.0 <= t);
    let &(start, dur, h) = hops.get(i.checked_sub(1)?)?;
    let phase = (t - start) / dur;
    (phase < 1.0).then_some((phase, h))
}

/// A standard normal deviate (Box-Muller on two uniforms).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// Adds `frac` of the four neighbours' values to each (row-major `rows` x `cols`).
fn add_neighbour_bleed(force: &mut [f64], rows: usize, cols: usize, frac: f64) {
    if frac == 0.0 {
        return;
    }
    let f0 = force.to_vec();
    let at = |r: usize, c: usize| f0.get(r * cols + c).copied().unwrap_or(0.0);
    for (i, f) in force.iter_mut().enumerate() {
        let (r, c) = (i / cols, i % cols);
        let mut s = 0.0;
        if r > 0 {
            s += at(r - 1, c);
        }
        if r + 1 < rows {
            s += at(r + 1, c);
        }
        if c > 0 {
            s += at(r, c - 1);
        }
        if c + 1 < cols {
            s += at(r, c + 1);
        }
        *f += frac * s;
    }
}

/// Dead (reads 0) and stuck (reads 1) taxels of `hidden`, row-major `rows` x `cols`: `None`
/// where the taxel reads normally.
fn fixed_readings(hidden: &Hidden, rows: usize, cols: usize) -> Vec<Option<bool>> {
    (0..rows * cols)
        .map(|i| {
            let (r1, c1) = (i / cols + 1, i % cols + 1);
            if hidden.stuck_on.contains(&(r1, c1)) {
                Some(true)
            } else if hidden.dead_rows.contains(&r1) || hidden.dead_columns.contains(&c1) {
                Some(false)
            } else {
                None
            }
        })
        .collect()
}

/// A frame with only the pose and the map.
fn frame(
    t_s: f64,
    object_in_base: [f64; 7],
    rows: usize,
    cols: usize,
    bits: Vec<bool>,
) -> RecordedFrame {
    RecordedFrame {
        t_s,
        object_in_base,
        // The layout's own size: from_bits cannot fail.
        taxels: TaxelMap::from_bits(rows, cols, bits)
            .unwrap_or_else(|_| TaxelMap::zeros(rows, cols)),
        q: None,
        dq: None,
        q_target: None,
        base_ang_vel: None,
        gravity: None,
        base_lin_vel: None,
        foot_contact: None,
        cmd: None,
    }
}

/// The piezoresistive foam skin.
mod foam {
    use super::*;

    /// Foam modulus of the law `p = K e^1.5`, Pa.
    const FOAM_K_PA: f64 = 15e3;
    /// Foam thickness, m.
    const FOAM_THICKNESS_M: f64 = 0.008;
    /// Exponent of the foam law.
    const FOAM_EXPONENT: f64 = 1.5;
    /// Conductance `(p / P_REF)^N_COND` in units of the divider's reference conductance.
    const P_REF_PA: f64 = 1.3e3;
    /// Exponent of the conductance law.
    const N_COND: f64 = 1.4;
    /// Full scale of the 10-bit ADC.
    const ADC_FULL: f64 = 1023.0;
    /// ADC noise, counts (standard deviation).
    const ADC_NOISE: f64 = 4.0;
    /// Contact threshold, counts.
    const THRESHOLD_COUNTS: f64 = 150.0;
    /// Creep time constants, s: loading, recovering.
    const TAU_LOAD_S: f64 = 0.008;
    const TAU_RECOVER_S: f64 = 0.020;
    /// Flipped readings, each way.
    const FLIP_RATE: f64 = 0.003;
    /// Frames that repeat the previous map.
    const DROPOUT_RATE: f64 = 0.002;
    /// Samples per side of the electrode integration.
    const SAMPLES: usize = 7;
    /// Motion table step, s.
    const STEP_S: f64 = 0.002;

    /// Seeded motion: a noise-driven damped oscillator (tabulated) plus a gait sway.
    struct Motion {
        slow: Vec<[f64; 3]>,
        gait_hz: f64,
        gait_phase: f64,
        sway: [f64; 3],
        bounce: (f64, f64),
        hops: Vec<Hop>,
    }

    impl Motion {
        fn new(seed: u64, seconds: f64) -> Self {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xf0a3_0071_0bb5_e3d1);
            let gait_hz = rng.random_range(1.8..2.2);
            let gait_phase = rng.random_range(0.0..TAU);
            let sway = [
                rng.random_range(0.004..0.009),
                rng.random_range(0.001..0.003),
                rng.random_range(0.01..0.03),
            ];
            let bounce = (rng.random_range(0.06..0.12), rng.random_range(0.0..TAU));
            // (omega, damping ratio, stationary std) per coordinate: x, y, heading.
            let osc = [
                (TAU * rng.random_range(0.3..0.5), 0.3, 0.018),
                (TAU * rng.random_range(0.1..0.2), 0.5, 0.010),
                (TAU * rng.random_range(0.08..0.15), 0.6, 0.08),
            ];
            let n = ((seconds + 1.0 - MOTION_START_S) / STEP_S).ceil().max(2.0) as usize;
            let mut state: [(f64, f64); 3] = std::array::from_fn(|i| {
                (
                    osc[i].2 * normal(&mut rng),
                    osc[i].2 * osc[i].0 * normal(&mut rng),
                )
            });
            let mut slow = Vec::with_capacity(n);
            for _ in 0..n {
                slow.push([state[0].0, state[1].0, state[2].0]);
                for (s, &(w, z, sd)) in state.iter_mut().zip(&osc) {
                    // x'' = -w^2 x - 2 z w x' + sigma xi, sigma = sd sqrt(4 z w^3).
                    let sigma = sd * (4.0 * z * w * w * w).sqrt();
                    s.1 += (-w * w * s.0 - 2.0 * z * w * s.1) * STEP_S
                        + sigma * STEP_S.sqrt() * normal(&mut rng);
                    s.0 += s.1 * STEP_S;
                }
            }
            let hops = if seed % 2 == 1 {
                draw_hops(&mut rng, seconds, (0.003, 0.006))
            } else {
                Vec::new()
            };
            Self {
                slow,
                gait_hz,
                gait_phase,
                sway,
                bounce,
                hops,
            }
        }

        fn at(&self, t: f64) -> Pose {
            let pos = ((t - MOTION_START_S) / STEP_S).max(0.0);
            let i = (pos.floor() as usize).min(self.slow.len().saturating_sub(2));
            let f = (pos - i as f64).clamp(0.0, 1.0);
            let a = self.slow.get(i).copied().unwrap_or([0.0; 3]);
            let b = self.slow.get(i + 1).copied().unwrap_or(a);
            let s: [f64; 3] = std::array::from_fn(|k| a[k] + f * (b[k] - a[k]));
            let th = TAU * self.gait_hz * t + self.gait_phase;
            let x = 0.045 * (s[0] / 0.045).tanh() + self.sway[0] * th.sin();
            let y = 0.025 * (s[1] / 0.025).tanh() + self.sway[1] * (0.5 * th).sin();
            let heading = 0.18 * (s[2] / 0.18).tanh() + self.sway[2] * (th + 0.7).sin();
            let lift =
                hop_at(&self.hops, t).map_or(0.0, |(ph, h)| h * (PI * ph).sin().powi(2).max(1e-6));
            Pose {
                x: x.clamp(-0.05, 0.05),
                y: y.clamp(-0.03, 0.03),
                heading: heading.clamp(-0.2, 0.2),
                lift,
            }
        }

        /// Weight factor of the gait's vertical bounce (twice the stride frequency).
        fn load(&self, t: f64) -> f64 {
            1.0 + self.bounce.0 * (2.0 * TAU * self.gait_hz * t + self.bounce.1).sin()
        }
    }

    /// Pressure at distance `u` across the axis of a cylinder of radius `r` sunk `depth`.
    fn pressure(u: f64, r: f64, depth: f64) -> f64 {
        if u.abs() >= r {
            return 0.0;
        }
        let gap = r - (r * r - u * u).sqrt();
        let e = ((depth - gap) / FOAM_THICKNESS_M).clamp(0.0, 1.0);
        FOAM_K_PA * e.powf(FOAM_EXPONENT)
    }

    /// Half-width of the contact of a cylinder of radius `r` sunk `depth`, m.
    fn half_width(r: f64, depth: f64) -> f64 {
        (r * r - (r - depth).powi(2)).max(0.0).sqrt()
    }

    /// Load per unit length the foam carries at `depth`, N/m.
    fn line_force(r: f64, depth: f64) -> f64 {
        let a = half_width(r, depth);
        let n = 48;
        let du = a / n as f64;
        2.0 * (0..n)
            .map(|i| pressure((i as f64 + 0.5) * du, r, depth) * du)
            .sum::<f64>()
    }

    /// The depth at which the foam carries `w` N/m (bisection), m.
    fn sink(r: f64, w: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, FOAM_THICKNESS_M.min(0.9 * r));
        if line_force(r, hi) <= w {
            return hi; // bottomed out
        }
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if line_force(r, mid) < w {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    pub(super) fn record(
        hidden: &Hidden,
        cyl: Cylinder,
        seconds: f64,
        seed: u64,
    ) -> Vec<RecordedFrame> {
        let layout = SensorLayout::go1_back();
        let (rows, cols) = (layout.rows, layout.cols);
        let n_taxels = rows * cols;
        let rate = OutsiderSkin::Foam.rate_hz();
        let dt = 1.0 / rate;
        let motion = Motion::new(seed, seconds);
        let mut parts = ChaCha8Rng::seed_from_u64(seed ^ 0x0f0a_3a7c_9d1e_2b44);
        let gain: Vec<f64> = (0..n_taxels)
            .map(|_| parts.random_range(0.8..1.2))
            .collect();
        let creep: Vec<(f64, f64)> = (0..n_taxels)
            .map(|_| {
                let k = parts.random_range(0.8..1.25);
                (
                    1.0 - (-dt / (TAU_LOAD_S * k)).exp(),
                    1.0 - (-dt / (TAU_RECOVER_S * k)).exp(),
                )
            })
            .collect();
        let drift_period = parts.random_range(25.0..50.0);
        let drift_phase = parts.random_range(0.0..TAU);
        let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f0a3_1234_0001);
        let fixed = fixed_readings(hidden, rows, cols);
        let spread = if hidden.spread > 0.0 {
            hidden.spread
        } else {
            1.0
        };
        let (hx, hy) = (
            0.5 * layout.taxel_size_x_m * spread,
            0.5 * layout.taxel_size_y_m * spread,
        );
        let area = layout.taxel_size_x_m * layout.taxel_size_y_m;
        let cell = (2.0 * hx / SAMPLES as f64) * (2.0 * hy / SAMPLES as f64);
        let reach = hx.hypot(hy);
        let flip = FLIP_RATE + hidden.extra_flips;
        let w0 = cyl.mass_kg * G / cyl.length_m;

        let n = (seconds * rate).round() as usize;
        let mut frames = Vec::with_capacity(n);
        let mut reading = vec![0.0; n_taxels];
        let mut force = vec![0.0; n_taxels];
        let mut prev = vec![false; n_taxels];
        for k in 0..n {
            let t = (k + 1) as f64 * dt;
            for r in 0..rows {
                let t_row = t - hidden.latency_s - r as f64 * hidden.skew_s_per_row;
                let pose = motion.at(t_row);
                let row = &mut force[r * cols..(r + 1) * cols];
                if pose.lift > 0.0 {
                    row.fill(0.0);
                    continue;
                }
                let depth = sink(cyl.radius_m, w0 * motion.load(t_row));
                let a = half_width(cyl.radius_m, depth);
                let tx = layout.row_center_x_m(r);
                for (c, f) in row.iter_mut().enumerate() {
                    let ty = layout.col_center_y_m(c);
                    let (u0, _) = pose.local(tx, ty);
                    *f = 0.0;
                    if u0.abs() > a + reach {
                        continue;
                    }
                    for i in 0..SAMPLES {
                        let px = tx - hx + (i as f64 + 0.5) * 2.0 * hx / SAMPLES as f64;
                        for j in 0..SAMPLES {
                            let py = ty - hy + (j as f64 + 0.5) * 2.0 * hy / SAMPLES as f64;
                            let (u, s) = pose.local(px, py);
                            if s.abs() <= 0.5 * cyl.length_m {
                                *f += pressure(u, cyl.radius_m, depth) * cell;
                            }
                        }
                    }
                }
            }
            add_neighbour_bleed(&mut force, rows, cols, hidden.neighbour_bleed);
            let drift = 1.0 + 0.1 * (TAU * t / drift_period + drift_phase).sin();
            let mut bits = vec![false; n_taxels];
            for (i, b) in bits.iter_mut().enumerate() {
                // Conductance of the foam under the electrode, in units of the divider's
                // reference; the divider's output relaxes towards it (creep).
                let g = (force[i].max(0.0) / area / P_REF_PA).powf(N_COND);
                let target = g / (1.0 + g);
                let v = &mut reading[i];
                let (up, down) = creep[i];
                *v += (target - *v) * if target > *v { up } else { down };
                let volts = *v;
                let counts = (ADC_FULL * gain[i] * drift * volts + ADC_NOISE * normal(&mut noise))
                    .round()
                    .clamp(0.0, ADC_FULL);
                let on = counts >= THRESHOLD_COUNTS;
                *b = if noise.random::<f64>() < flip {
                    !on
                } else {
                    on
                };
            }
            if noise.random::<f64>() < DROPOUT_RATE {
                bits.clone_from(&prev);
            }
            for (b, fx) in bits.iter_mut().zip(&fixed) {
                if let Some(v) = fx {
                    *b = *v;
                }
            }
            prev.clone_from(&bits);
            let pose = motion.at(t);
            frames.push(frame(
                t,
                pose.object_in_base(cyl, layout.plane_z_m),
                rows,
                cols,
                bits,
            ));
        }
        frames
    }
}

/// The snap-dome membrane-switch skin.
mod punch {
    use super::*;

    /// Length of the membrane's exponential kernel, m.
    const LAMBDA_M: f64 = 0.0035;
    /// Side of a dome, m.
    const DOME_M: f64 = 0.006;
    /// Median snap force, N.
    const SNAP_N: f64 = 0.010;
    /// Log-normal scatter (standard deviation of the log) of the snap forces.
    const SNAP_LOG_SD: f64 = 0.25;
    /// Release force as a fraction of the snap force.
    const RELEASE: f64 = 0.7;
    /// Probability that a bouncing contact reads the other way, each frame.
    const CHATTER: f64 = 0.3;
    /// Flipped readings, each way.
    const FLIP_RATE: f64 = 0.002;
    /// Host timestamp jitter, +- s.
    const JITTER_S: f64 = 0.001;
    /// Samples per side of the dome integration.
    const SAMPLES: usize = 8;

    /// Seeded motion: eased random-walk waypoints plus a gait sway with a second harmonic.
    struct Motion {
        knots: Vec<(f64, [f64; 3])>,
        gait_hz: f64,
        gait_phase: f64,
        harmonic_phase: f64,
        sway: [f64; 3],
        impact_phase: f64,
        hops: Vec<Hop>,
    }

    impl Motion {
        fn new(seed: u64, seconds: f64) -> Self {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9b0c_4d2e_77aa_0155);
            let gait_hz = rng.random_range(1.9..2.3);
            let gait_phase = rng.random_range(0.0..TAU);
            let harmonic_phase = rng.random_range(0.0..TAU);
            let sway = [
                rng.random_range(0.003..0.008),
                rng.random_range(0.001..0.004),
                rng.random_range(0.01..0.04),
            ];
            let impact_phase = rng.random_range(0.0..TAU);
            let mut knots = Vec::new();
            let mut t = MOTION_START_S;
            let mut p: [f64; 3] = [
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.1..0.1),
            ];
            while t < seconds + 3.0 {
                knots.push((t, p));
                t += rng.random_range(0.35..0.9);
                p = [
                    (0.75 * p[0] + rng.random_range(-0.025..0.025)).clamp(-0.04, 0.04),
                    (0.85 * p[1] + rng.random_range(-0.01..0.01)).clamp(-0.025, 0.025),
                    (0.8 * p[2] + rng.random_range(-0.08..0.08)).clamp(-0.18, 0.18),
                ];
            }
            let hops = if seed % 2 == 1 {
                draw_hops(&mut rng, seconds, (0.002, 0.005))
            } else {
                Vec::new()
            };
            Self {
                knots,
                gait_hz,
                gait_phase,
                harmonic_phase,
                sway,
                impact_phase,
                hops,
            }
        }

        fn at(&self, t: f64) -> Pose {
            let i = self.knots.partition_point(|k| k.0 <= t).max(1);
            let (ta, a) = self.knots.get(i - 1).copied().unwrap_or((t, [0.0; 3]));
            let (tb, b) = self.knots.get(i).copied().unwrap_or((ta + 1.0, a));
            let s = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
            let ease = 0.5 * (1.0 - (PI * s).cos());
            let slow: [f64; 3] = std::array::from_fn(|k| a[k] + ease * (b[k] - a[k]));
            let th = TAU * self.gait_hz * t + self.gait_phase;
            let wave = (th.sin() + 0.35 * (2.0 * th + self.harmonic_phase).sin()) / 1.2;
            let lift =
                hop_at(&self.hops, t).map_or(0.0, |(ph, h)| (4.0 * h * ph * (1.0 - ph)).max(1e-6));
            Pose {
                x: (slow[0] + self.sway[0] * wave).clamp(-0.05, 0.05),
                y: (slow[1] + self.sway[1] * th.cos()).clamp(-0.03, 0.03),
                heading: (slow[2] + self.sway[2] * wave).clamp(-0.2, 0.2),
                lift,
            }
        }

        /// Weight factor of the trot's footfalls (mean 1).
        fn load(&self, t: f64) -> f64 {
            1.0 + 0.3 * ((TAU * self.gait_hz * t + self.impact_phase).sin().abs() - 2.0 / PI)
        }
    }

    /// Load per unit area at (u across, s along) the axis, per unit line load, 1/m.
    fn kernel(u: f64, s: f64, half_len: f64) -> f64 {
        let across = (-u.abs() / LAMBDA_M).exp() / (2.0 * LAMBDA_M);
        let past = s.abs() - half_len;
        let along = if past <= 0.0 {
            1.0 - 0.5 * (past / LAMBDA_M).exp()
        } else {
            0.5 * (-past / LAMBDA_M).exp()
        };
        across * along
    }

    pub(super) fn record(
        hidden: &Hidden,
        cyl: Cylinder,
        seconds: f64,
        seed: u64,
    ) -> Vec<RecordedFrame> {
        let layout = SensorLayout::go1_back();
        let (rows, cols) = (layout.rows, layout.cols);
        let n_taxels = rows * cols;
        let rate = OutsiderSkin::Punch.rate_hz();
        let motion = Motion::new(seed, seconds);
        let mut parts = ChaCha8Rng::seed_from_u64(seed ^ 0x00d0_3e5a_a11c_7e21);
        let snap: Vec<f64> = (0..n_taxels)
            .map(|_| SNAP_N * (SNAP_LOG_SD * normal(&mut parts)).exp())
            .collect();
        let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0x0b0b_cafe_f00d_0002);
        let fixed = fixed_readings(hidden, rows, cols);
        let spread = if hidden.spread > 0.0 {
            hidden.spread
        } else {
            1.0
        };
        let half = 0.5 * DOME_M * spread;
        let cell = (2.0 * half / SAMPLES as f64).powi(2);
        let reach = 12.0 * LAMBDA_M + half * std::f64::consts::SQRT_2;
        let flip = FLIP_RATE + hidden.extra_flips;
        let w0 = cyl.mass_kg * G / cyl.length_m;
        let half_len = 0.5 * cyl.length_m;

        let n = (seconds * rate).round() as usize;
        let mut frames = Vec::with_capacity(n);
        let mut closed = vec![false; n_taxels];
        let mut bounce = vec![0u8; n_taxels];
        let mut force = vec![0.0; n_taxels];
        let mut last_stamp = f64::NEG_INFINITY;
        for k in 0..n {
            let t_scan = (k + 1) as f64 / rate;
            let stamp = (t_scan + noise.random_range(-JITTER_S..JITTER_S)).max(last_stamp + 1e-4);
            last_stamp = stamp;
            for r in 0..rows {
                let t_row = t_scan - hidden.latency_s - r as f64 * hidden.skew_s_per_row;
                let pose = motion.at(t_row);
                let row = &mut force[r * cols..(r + 1) * cols];
                if pose.lift > 0.0 {
                    row.fill(0.0);
                    continue;
                }
                let w = w0 * motion.load(t_row);
                let tx = layout.row_center_x_m(r);
                for (c, f) in row.iter_mut().enumerate() {
                    let ty = layout.col_center_y_m(c);
                    *f = 0.0;
                    if pose.local(tx, ty).0.abs() > reach {
                        continue;
                    }
                    for i in 0..SAMPLES {
                        let px = tx - half + (i as f64 + 0.5) * 2.0 * half / SAMPLES as f64;
                        for j in 0..SAMPLES {
                            let py = ty - half + (j as f64 + 0.5) * 2.0 * half / SAMPLES as f64;
                            let (u, s) = pose.local(px, py);
                            *f += w * kernel(u, s, half_len) * cell;
                        }
                    }
                }
            }
            add_neighbour_bleed(&mut force, rows, cols, hidden.neighbour_bleed);
            let mut bits = vec![false; n_taxels];
            for (i, b) in bits.iter_mut().enumerate() {
                let (u_chatter, u_len, u_flip): (f64, f64, f64) =
                    (noise.random(), noise.random(), noise.random());
                let was = closed[i];
                if !was && force[i] >= snap[i] {
                    closed[i] = true;
                } else if was && force[i] < RELEASE * snap[i] {
                    closed[i] = false;
                }
                if closed[i] != was {
                    bounce[i] = if u_len < 0.5 { 1 } else { 2 };
                }
                let mut on = closed[i];
                if bounce[i] > 0 {
                    bounce[i] -= 1;
                    if u_chatter < CHATTER {
                        on = !on;
                    }
                }
                *b = if u_flip < flip { !on } else { on };
            }
            for (b, fx) in bits.iter_mut().zip(&fixed) {
                if let Some(v) = fx {
                    *b = *v;
                }
            }
            let pose = motion.at(stamp);
            frames.push(frame(
                stamp,
                pose.object_in_base(cyl, layout.plane_z_m),
                rows,
                cols,
                bits,
            ));
        }
        frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SKINS: [OutsiderSkin; 2] = [OutsiderSkin::Foam, OutsiderSkin::Punch];

    fn cylinder() -> Cylinder {
        Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
            mass_kg: 1.2,
        }
    }

    fn mean_fraction(frames: &[RecordedFrame]) -> f64 {
        let on: usize = frames.iter().map(|f| f.taxels.count_active()).sum();
        on as f64 / (frames.len() * 17 * 13) as f64
    }

    /// Mean number of active taxels per column in columns that have any, over frames.
    fn band_width(frames: &[RecordedFrame]) -> f64 {
        let (mut sum, mut n) = (0usize, 0usize);
        for f in frames {
            for c in 0..13 {
                let k = (0..17).filter(|&r| f.taxels.get0(r, c)).count();
                if k > 0 {
                    sum += k;
                    n += 1;
                }
            }
        }
        sum as f64 / n.max(1) as f64
    }

    fn show(frames: &[RecordedFrame], k: usize) -> String {
        let f = &frames[k];
        let mut s = format!("t = {:.3} s, pose {:?}\n", f.t_s, &f.object_in_base[..3]);
        for r in 0..17 {
            for c in 0..13 {
                s.push(if f.taxels.get0(r, c) { '#' } else { '.' });
            }
            s.push('\n');
        }
        s
    }

    #[test]
    fn outsider_same_seed_same_bits() {
        for skin in SKINS {
            let hidden = Hidden {
                latency_s: 0.03,
                extra_flips: 0.01,
                ..Hidden::none()
            };
            let (ha, a) = record_outsider(skin, &hidden, cylinder(), 3.0, 7);
            let (hb, b) = record_outsider(skin, &hidden, cylinder(), 3.0, 7);
            assert_eq!(ha, hb);
            assert_eq!(a, b, "{}", skin.name());
            let (_, c) = record_outsider(skin, &hidden, cylinder(), 3.0, 9);
            assert_ne!(a, c, "{}: another seed, other frames", skin.name());
        }
    }

    #[test]
    fn outsider_times_strictly_increase_and_header() {
        for skin in SKINS {
            let (h, frames) = record_outsider(skin, &Hidden::none(), cylinder(), 4.0, 3);
            assert_eq!(h.sensor, "go1_back_17x13");
            assert_eq!(h.rate_hz, skin.rate_hz());
            assert_eq!(h.mass_kg, 1.2);
            assert_eq!(frames.len(), (4.0 * skin.rate_hz()) as usize);
            assert!(
                frames.windows(2).all(|w| w[1].t_s > w[0].t_s),
                "{}",
                skin.name()
            );
            let z = SensorLayout::go1_back().plane_z_m + 0.05;
            for f in &frames {
                let p = f.object_in_base;
                assert!(p[0].abs() <= 0.05 && p[1].abs() <= 0.03 && p[2] >= z - 1e-12);
                let norm = p[3..].iter().map(|q| q * q).sum::<f64>();
                assert!((norm - 1.0).abs() < 1e-9);
                assert!(f.q.is_none() && f.cmd.is_none() && f.foot_contact.is_none());
            }
        }
    }

    #[test]
    fn outsider_negative_control_shows_a_band() {
        let cylinders = [
            Cylinder {
                radius_m: 0.035,
                length_m: 0.3,
                mass_kg: 0.8,
            },
            cylinder(),
            Cylinder {
                radius_m: 0.063,
                length_m: 0.3,
                mass_kg: 1.6,
            },
        ];
        for skin in SKINS {
            for cyl in cylinders {
                for seed in [2, 5] {
                    let (_, frames) = record_outsider(skin, &Hidden::none(), cyl, 6.0, seed);
                    let frac = mean_fraction(&frames);
                    let band = band_width(&frames);
                    let empty = frames
                        .iter()
                        .filter(|f| f.taxels.count_active() <= 2)
                        .count();
                    println!(
                        "{} r {} m {} seed {seed}: contact {:.1} %, band {band:.2}, \
                         {empty} near-empty frames",
                        skin.name(),
                        cyl.radius_m,
                        cyl.mass_kg,
                        100.0 * frac
                    );
                    assert!((0.03..0.40).contains(&frac), "{}: {frac}", skin.name());
                    assert!((1.0..4.5).contains(&band), "{}: band {band}", skin.name());
                }
            }
            let (_, frames) = record_outsider(skin, &Hidden::none(), cylinder(), 2.0, 2);
            println!("{}\n{}", skin.name(), show(&frames, frames.len() / 2));
        }
    }

    #[test]
    fn outsider_dead_row_reads_zero_and_stuck_reads_one() {
        for skin in SKINS {
            let hidden = Hidden {
                dead_rows: vec![9],
                dead_columns: vec![2],
                stuck_on: vec![(1, 1)],
                extra_flips: 0.02,
                ..Hidden::none()
            };
            let (_, frames) = record_outsider(skin, &hidden, cylinder(), 3.0, 4);
            for f in &frames {
                assert!((0..13).all(|c| !f.taxels.get0(8, c)), "{}", skin.name());
                assert!((0..17).all(|r| !f.taxels.get0(r, 1)), "{}", skin.name());
                assert!(f.taxels.get0(0, 0));
            }
            // The row is live without the effect.
            let (_, live) = record_outsider(skin, &Hidden::none(), cylinder(), 3.0, 4);
            assert!(live.iter().any(|f| (0..13).any(|c| f.taxels.get0(8, c))));
        }
    }

    #[test]
    fn outsider_latency_and_skew_shift_the_maps() {
        for skin in SKINS {
            let (_, base) = record_outsider(skin, &Hidden::none(), cylinder(), 4.0, 6);
            let late = Hidden {
                latency_s: 0.04,
                ..Hidden::none()
            };
            let (_, shifted) = record_outsider(skin, &late, cylinder(), 4.0, 6);
            let differ = base
                .iter()
                .zip(&shifted)
                .filter(|(a, b)| a.taxels != b.taxels)
                .count();
            assert!(
                differ > base.len() / 10,
                "{}: {differ} of {}",
                skin.name(),
                base.len()
            );
            // Same world: the poses agree.
            assert!(
                base.iter()
                    .zip(&shifted)
                    .all(|(a, b)| a.object_in_base == b.object_in_base)
            );
            let skew = Hidden {
                skew_s_per_row: 0.002,
                ..Hidden::none()
            };
            let (_, skewed) = record_outsider(skin, &skew, cylinder(), 4.0, 6);
            assert!(base.iter().zip(&skewed).any(|(a, b)| a.taxels != b.taxels));
        }
    }

    #[test]
    fn outsider_spread_widens_the_band_and_bleed_adds_contact() {
        for skin in SKINS {
            let (_, base) = record_outsider(skin, &Hidden::none(), cylinder(), 6.0, 8);
            let wide = Hidden {
                spread: 1.6,
                ..Hidden::none()
            };
            let (_, spread) = record_outsider(skin, &wide, cylinder(), 6.0, 8);
            let bleed = Hidden {
                neighbour_bleed: 0.15,
                ..Hidden::none()
            };
            let (_, bled) = record_outsider(skin, &bleed, cylinder(), 6.0, 8);
            let (b0, b1, b2) = (band_width(&base), band_width(&spread), band_width(&bled));
            println!(
                "{}: band {b0:.2}, spread 1.6 {b1:.2}, bleed 0.15 {b2:.2}",
                skin.name()
            );
            assert!(b1 > b0 + 0.2, "{}: {b0} -> {b1}", skin.name());
            assert!(
                mean_fraction(&bled) > mean_fraction(&base),
                "{}",
                skin.name()
            );
        }
    }

    #[test]
    fn outsider_hops_give_empty_frames() {
        let resting_z = SensorLayout::go1_back().plane_z_m + cylinder().radius_m;
        for skin in SKINS {
            // (near-empty frames, of them with the object in the air)
            let near_empty = |seed: u64| {
                let (_, frames) = record_outsider(skin, &Hidden::none(), cylinder(), 8.0, seed);
                let empty: Vec<_> = frames
                    .iter()
                    .filter(|f| f.taxels.count_active() <= 2)
                    .collect();
                let lifted = empty
                    .iter()
                    .filter(|f| f.object_in_base[2] > resting_z + 1e-4)
                    .count();
                (empty.len(), lifted)
            };
            let (even, odd) = (near_empty(10), near_empty(11));
            println!(
                "{}: near-empty frames even {even:?}, odd {odd:?}",
                skin.name()
            );
            // At least two hops' worth of 50 ms in 8 s, in the air.
            assert!(
                odd.1 as f64 >= 2.0 * 0.05 * skin.rate_hz(),
                "{}: {odd:?}",
                skin.name()
            );
            assert!(even.0 <= 2, "{}: {even:?}", skin.name());
        }
    }
}
