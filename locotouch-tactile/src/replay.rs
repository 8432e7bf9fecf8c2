//! Replay without a physics engine: the taxel forces of an object resting on the skin.
//!
//! The skin (taxels, protective foam, back plate) is modelled as a Winkler bed: the pressure at
//! a point of the supporting surface is `k * penetration`, with `k` the bed stiffness. For an
//! object at a given position and orientation, the replay
//!
//! 1. samples the object's lower surface on a grid that moves with the object (so shifting or
//!    mirroring the pose shifts or mirrors the samples exactly),
//! 2. finds the sink depth at which the bed carries the object's weight
//!    ([`Placement::Resting`], the default) or takes the penetration from the pose's height
//!    ([`Placement::AsGiven`]),
//! 3. bins each sample's force into the taxel footprints of the chosen [`TaxelModel`](crate::TaxelModel)
//!    and thresholds.
//!
//! The contact patch, and with it the contact spread, grows with the load: the
//! "force-conditioned contact spread" that the paper's expanded footprint reproduces.
//! This is how the paper compares simulated and measured maps (poses from motion capture
//! replayed through the sensor model), and what the discrepancy workflow replays.

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TactileError, positive};
use crate::layout::{TaxelForces, TaxelMap};
use crate::model::TactileModel;

/// An object's shape, in its own frame (centred at the origin).
///
/// The serde form is the recording format's: `{"shape":"cylinder","radius":0.05,"length":0.3}`,
/// `{"shape":"box","size":[x,y,z]}`, `{"shape":"sphere","radius":r}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum ObjectShape {
    /// A solid cylinder whose axis is the object's local **y** axis: at identity orientation
    /// it lies across the robot's back.
    Cylinder {
        /// Radius, m.
        #[serde(rename = "radius")]
        radius_m: f64,
        /// Length along the axis, m.
        #[serde(rename = "length")]
        length_m: f64,
    },
    /// A box with full side lengths along the object's local x, y, z axes, m.
    Box {
        /// Full side lengths, m.
        #[serde(rename = "size")]
        size_m: [f64; 3],
    },
    /// A solid sphere.
    Sphere {
        /// Radius, m.
        #[serde(rename = "radius")]
        radius_m: f64,
    },
}

impl ObjectShape {
    /// Checks that every size is finite and positive.
    pub fn validated(self) -> Result<Self> {
        match self {
            ObjectShape::Cylinder { radius_m, length_m } => {
                positive("cylinder radius_m", radius_m)?;
                positive("cylinder length_m", length_m)?;
            }
            ObjectShape::Box { size_m } => {
                for s in size_m {
                    positive("box size_m", s)?;
                }
            }
            ObjectShape::Sphere { radius_m } => {
                positive("sphere radius_m", radius_m)?;
            }
        }
        Ok(self)
    }
}

/// How the object's height is decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// The object rests: its x, y and orientation are kept, its height is found so that the
    /// bed carries its weight (the pose's z is ignored). Robust to motion-capture height error.
    #[default]
    Resting,
    /// The pose is used as given: penetration is how far the object reaches below the
    /// sensing plane; the mass is ignored. An object above the skin gives no contact.
    AsGiven,
}

/// Parameters of the physics-free replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// Winkler bed stiffness of the skin, N/m^3 (pressure per metre of penetration).
    /// Default 1.5e7: a foam layer of about 45 kPa modulus and 3 mm thickness. A 1 kg,
    /// 0.05 m radius cylinder across the back then sinks 0.37 mm over a 12 mm wide strip.
    pub bed_stiffness_n_per_m3: f64,
    /// Gravitational acceleration, m/s^2. Default 9.81.
    pub gravity_m_s2: f64,
    /// Half length of the supporting surface along base x, m. Default 0.125 (the 0.25 m back plate).
    pub support_half_x_m: f64,
    /// Half width of the supporting surface along base y, m. Default 0.097 (the side rails'
    /// outer edges at y = +-0.087 +- 0.01).
    pub support_half_y_m: f64,
    /// Spacing of the surface samples along a cylinder's axis and over a box, m. Default 0.003.
    /// Smaller is more exact and slower: with the defaults, maps of random cylinder poses
    /// differ from a 0.2 mm / 128-sample reference on about 0.2 % of taxels (see the
    /// `replay_matches_a_fine_reference` test).
    pub sample_spacing_m: f64,
    /// Samples across the contact band of a cylinder, and along each axis of a sphere's
    /// contact disc. Default 12: the resolution follows the patch, whatever the load.
    pub patch_samples: usize,
    /// How the height of the object is decided. Default [`Placement::Resting`].
    pub placement: Placement,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            bed_stiffness_n_per_m3: 1.5e7,
            gravity_m_s2: 9.81,
            support_half_x_m: 0.125,
            support_half_y_m: 0.097,
            sample_spacing_m: 0.003,
            patch_samples: 12,
            placement: Placement::Resting,
        }
    }
}

/// What one replay found besides the taxel forces.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReplayInfo {
    /// How far the object's lowest point reaches into the bed, m.
    pub sink_depth_m: f64,
    /// Area of the contact patch, m^2.
    pub contact_area_m2: f64,
    /// Total normal force the bed carries, N (the weight, for [`Placement::Resting`]).
    pub load_n: f64,
    /// Number of surface samples in contact.
    pub samples_in_contact: usize,
}

/// One surface sample: base-frame xy and height of the object's underside above its lowest point.
#[derive(Debug, Clone, Copy)]
struct Sample {
    x: f64,
    y: f64,
    gap: f64,
}

/// Replays object poses through a [`TactileModel`]; holds reusable scratch space, so repeated
/// replays do not allocate once the scratch has grown.
#[derive(Debug, Clone)]
pub struct Replayer {
    model: TactileModel,
    config: ReplayConfig,
    samples: Vec<Sample>,
    binner: crate::model::Binner,
}

impl Replayer {
    /// Checks `config` and builds a replayer around `model`.
    pub fn new(model: TactileModel, config: ReplayConfig) -> Result<Self> {
        positive("bed_stiffness_n_per_m3", config.bed_stiffness_n_per_m3)?;
        positive("gravity_m_s2", config.gravity_m_s2)?;
        positive("support_half_x_m", config.support_half_x_m)?;
        positive("support_half_y_m", config.support_half_y_m)?;
        positive("sample_spacing_m", config.sample_spacing_m)?;
        if config.patch_samples < 2 {
            return Err(TactileError::InvalidParameter {
                name: "patch_samples",
                value: config.patch_samples as f64,
                reason: "must be >= 2",
            });
        }
        Ok(Self {
            binner: model.binner(),
            model,
            config,
            samples: Vec::new(),
        })
    }

    /// The taxel model.
    pub fn model(&self) -> &TactileModel {
        &self.model
    }

    /// The replay parameters.
    pub fn config(&self) -> &ReplayConfig {
        &self.config
    }

    /// Taxel forces of `shape` at `object_in_base` with `mass_kg`, written into `forces`.
    pub fn replay(
        &mut self,
        shape: &ObjectShape,
        object_in_base: &Isometry3<f64>,
        mass_kg: f64,
        forces: &mut TaxelForces,
    ) -> Result<ReplayInfo> {
        let shape = shape.validated()?;
        check_pose(object_in_base)?;
        if forces.force_n().len() != self.model.layout().len() {
            return Err(TactileError::SizeMismatch {
                what: "taxel forces",
                expected: self.model.layout().len(),
                got: forces.force_n().len(),
            });
        }
        forces.clear();
        let k = self.config.bed_stiffness_n_per_m3;
        let plane_z = self.model.layout().plane_z_m;
        let frame = SampleFrame::new(&shape, object_in_base);

        let (depth, cell_area) = match self.config.placement {
            Placement::Resting => {
                let weight_n = positive("mass_kg", mass_kg)? * self.config.gravity_m_s2;
                let mut depth_max = 1.3 * frame.depth_estimate(&shape, weight_n, &self.config);
                let mut solved = None;
                for _ in 0..40 {
                    let cell_area = self.sample(&shape, &frame, depth_max);
                    let capacity =
                        k * cell_area * self.samples.iter().map(|s| depth_max - s.gap).sum::<f64>();
                    if capacity >= weight_n {
                        solved = Some((
                            solve_depth(&self.samples, k * cell_area, weight_n, depth_max),
                            cell_area,
                        ));
                        break;
                    }
                    if self.samples.is_empty() && depth_max > frame.size_bound {
                        return Err(TactileError::NoSupport);
                    }
                    depth_max *= 2.0;
                }
                solved.ok_or(TactileError::NoSupport)?
            }
            Placement::AsGiven => {
                let depth = plane_z - frame.z_low;
                if depth <= 0.0 {
                    return Ok(ReplayInfo::default());
                }
                (depth, self.sample(&shape, &frame, depth))
            }
        };

        let mut info = ReplayInfo {
            sink_depth_m: depth,
            ..ReplayInfo::default()
        };
        self.binner.clear();
        // Neighbouring samples mostly fall into the same cell: sum runs in a register rather
        // than through memory (the histogram's store-to-load chain dominated the profile).
        let (mut run_key, mut run_sum) = (usize::MAX, 0.0);
        for s in &self.samples {
            let pen = depth - s.gap;
            if pen > 0.0 {
                let f = k * cell_area * pen;
                info.load_n += f;
                info.samples_in_contact += 1;
                if let Some(key) = self.binner.key(s.x, s.y) {
                    if key != run_key {
                        if run_key != usize::MAX {
                            self.binner.add_to(run_key, run_sum);
                        }
                        (run_key, run_sum) = (key, 0.0);
                    }
                    run_sum += f;
                }
            }
        }
        if run_key != usize::MAX {
            self.binner.add_to(run_key, run_sum);
        }
        self.binner.spread_into(forces);
        info.contact_area_m2 = info.samples_in_contact as f64 * cell_area;
        self.model.finish(forces);
        Ok(info)
    }

    /// Like [`Replayer::replay`], and thresholds the forces into `map` (noise-free).
    pub fn replay_map(
        &mut self,
        shape: &ObjectShape,
        object_in_base: &Isometry3<f64>,
        mass_kg: f64,
        forces: &mut TaxelForces,
        map: &mut TaxelMap,
    ) -> Result<ReplayInfo> {
        let info = self.replay(shape, object_in_base, mass_kg, forces)?;
        self.model.binarize(forces, map)?;
        Ok(info)
    }

    /// Fills `self.samples` with the supported surface samples whose gap is below
    /// `depth_max`; returns the area each sample stands for, m^2.
    fn sample(&mut self, shape: &ObjectShape, frame: &SampleFrame, depth_max: f64) -> f64 {
        let kernel = LineKernel::new(shape, &frame.local_up);
        match kernel {
            LineKernel::Sphere(k) => self.fill(frame, shape, depth_max, |o| k.t_in(o)),
            LineKernel::Box(k) => self.fill(frame, shape, depth_max, |o| k.t_in(o)),
            LineKernel::Cylinder(k) => self.fill(frame, shape, depth_max, |o| k.t_in(o)),
        }
    }

    #[inline(always)]
    fn fill<F: Fn(&Vector3<f64>) -> Option<f64>>(
        &mut self,
        frame: &SampleFrame,
        shape: &ObjectShape,
        depth_max: f64,
        t_in: F,
    ) -> f64 {
        self.samples.clear();
        let h = self.config.sample_spacing_m;
        let (half_u, half_s, banded) = frame.half_extents(shape, depth_max);
        let count = |half: f64| ((2.0 * half / h).ceil() as usize).max(1);
        let (n_u, n_s) = match *shape {
            ObjectShape::Sphere { .. } if banded => {
                (self.config.patch_samples, self.config.patch_samples)
            }
            ObjectShape::Cylinder { .. } if banded => (self.config.patch_samples, count(half_s)),
            _ => (count(half_u), count(half_s)),
        };
        let du = 2.0 * half_u / n_u as f64;
        let ds = 2.0 * half_s / n_s as f64;
        let (sx, sy) = (self.config.support_half_x_m, self.config.support_half_y_m);
        let z_low = frame.z_low;
        for j in 0..n_s {
            let s = -half_s + (j as f64 + 0.5) * ds;
            let row_x = frame.origin_x + s * frame.e2[0];
            let row_y = frame.origin_y + s * frame.e2[1];
            // Skip lines that lie entirely off the support.
            let (ex, ey) = (half_u * frame.e1[0].abs(), half_u * frame.e1[1].abs());
            if row_x.abs() - ex > sx || row_y.abs() - ey > sy {
                continue;
            }
            let row_o = frame.local_origin + s * frame.local_e2;
            for i in 0..n_u {
                let u = -half_u + (i as f64 + 0.5) * du;
                let x = row_x + u * frame.e1[0];
                let y = row_y + u * frame.e1[1];
                if x.abs() > sx || y.abs() > sy {
                    continue;
                }
                // Vertical line through (x, y), in the object's frame.
                let o = row_o + u * frame.local_e1;
                if let Some(t) = t_in(&o) {
                    let gap = t - z_low;
                    if gap < depth_max {
                        self.samples.push(Sample {
                            x,
                            y,
                            gap: gap.max(0.0),
                        });
                    }
                }
            }
        }
        du * ds
    }
}

/// Per-shape constants for intersecting vertical lines (direction `d` fixed per pose) with the
/// shape; `t_in(o)` is the entry parameter of the line `o + t d`.
enum LineKernel {
    Sphere(SphereKernel),
    Box(BoxKernel),
    Cylinder(CylinderKernel),
}

impl LineKernel {
    fn new(shape: &ObjectShape, d: &Vector3<f64>) -> Self {
        match *shape {
            ObjectShape::Sphere { radius_m } => LineKernel::Sphere(SphereKernel {
                r2: radius_m * radius_m,
                d: *d,
            }),
            ObjectShape::Box { size_m } => LineKernel::Box(BoxKernel {
                slabs: [0, 1, 2].map(|i| Slab::new(d[i], 0.5 * size_m[i])),
            }),
            ObjectShape::Cylinder { radius_m, length_m } => {
                let a = d.x * d.x + d.z * d.z;
                LineKernel::Cylinder(CylinderKernel {
                    r2: radius_m * radius_m,
                    slab_y: Slab::new(d.y, 0.5 * length_m),
                    dx: d.x,
                    dz: d.z,
                    a,
                    inv_a: if a < 1e-18 { 0.0 } else { 1.0 / a },
                })
            }
        }
    }
}

/// An axis slab |o + t d| <= half with the division precomputed.
#[derive(Clone, Copy)]
struct Slab {
    inv_d: f64,
    half: f64,
    parallel: bool,
}

impl Slab {
    fn new(d: f64, half: f64) -> Self {
        let parallel = d.abs() < 1e-12;
        Self {
            inv_d: if parallel { 0.0 } else { 1.0 / d },
            half,
            parallel,
        }
    }

    #[inline(always)]
    fn interval(&self, o: f64) -> Option<(f64, f64)> {
        if self.parallel {
            return (o.abs() <= self.half).then_some((f64::NEG_INFINITY, f64::INFINITY));
        }
        let t1 = (-self.half - o) * self.inv_d;
        let t2 = (self.half - o) * self.inv_d;
        Some((t1.min(t2), t1.max(t2)))
    }
}

struct SphereKernel {
    r2: f64,
    d: Vector3<f64>,
}

impl SphereKernel {
    #[inline(always)]
    fn t_in(&self, o: &Vector3<f64>) -> Option<f64> {
        let b = o.dot(&self.d);
        let disc = b * b - (o.norm_squared() - self.r2);
        (disc >= 0.0).then(|| -b - disc.sqrt())
    }
}

struct BoxKernel {
    slabs: [Slab; 3],
}

impl BoxKernel {
    #[inline(always)]
    fn t_in(&self, o: &Vector3<f64>) -> Option<f64> {
        let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..3 {
            let (lo, hi) = self.slabs[i].interval(o[i])?;
            t_in = t_in.max(lo);
            t_out = t_out.min(hi);
        }
        (t_in <= t_out).then_some(t_in)
    }
}

struct CylinderKernel {
    r2: f64,
    slab_y: Slab,
    dx: f64,
    dz: f64,
    a: f64,
    inv_a: f64,
}

impl CylinderKernel {
    #[inline(always)]
    fn t_in(&self, o: &Vector3<f64>) -> Option<f64> {
        let (mut t_in, mut t_out) = self.slab_y.interval(o.y)?;
        let c = o.x * o.x + o.z * o.z - self.r2;
        if self.inv_a == 0.0 {
            if c > 0.0 {
                return None;
            }
        } else {
            let b = o.x * self.dx + o.z * self.dz;
            let disc = b * b - self.a * c;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            t_in = t_in.max((-b - sq) * self.inv_a);
            t_out = t_out.min((-b + sq) * self.inv_a);
        }
        (t_in <= t_out).then_some(t_in)
    }
}

/// The object's horizontal sampling frame and the quantities every sample needs.
struct SampleFrame {
    origin_x: f64,
    origin_y: f64,
    /// Horizontal unit vectors in the base frame (across and along the object).
    e1: [f64; 2],
    e2: [f64; 2],
    /// The same directions, and the base +z axis, in the object's frame.
    local_e1: Vector3<f64>,
    local_e2: Vector3<f64>,
    local_up: Vector3<f64>,
    /// The base point (origin_x, origin_y, 0) in the object's frame.
    local_origin: Vector3<f64>,
    /// Height of the object's lowest point in the base frame, m.
    z_low: f64,
    /// |cos| of the cylinder axis's elevation (1 for a level axis).
    axis_horizontal: f64,
    /// Unit axis of the cylinder (local y) in the base frame.
    axis: Vector3<f64>,
    /// A size that bounds any sensible sink depth (the object's largest dimension), m.
    size_bound: f64,
}

impl SampleFrame {
    fn new(shape: &ObjectShape, pose: &Isometry3<f64>) -> Self {
        let rot = pose.rotation;
        let t = pose.translation.vector;
        let axis = rot * Vector3::y();
        let local_x = rot * Vector3::x();
        // e2 along the horizontal projection of the cylinder axis (or the local y axis of any
        // shape); e1 = e2 rotated by -90 degrees about z.
        let mut e2 = [axis.x, axis.y];
        let mut n = (e2[0] * e2[0] + e2[1] * e2[1]).sqrt();
        if n < 1e-9 {
            e2 = [-local_x.y, local_x.x];
            n = (e2[0] * e2[0] + e2[1] * e2[1]).sqrt();
            if n < 1e-9 {
                e2 = [0.0, 1.0];
                n = 1.0;
            }
        }
        let e2 = [e2[0] / n, e2[1] / n];
        let e1 = [e2[1], -e2[0]];
        let inv = rot.inverse();
        let local_e1 = inv * Vector3::new(e1[0], e1[1], 0.0);
        let local_e2 = inv * Vector3::new(e2[0], e2[1], 0.0);
        let local_up = inv * Vector3::z();
        let local_origin = inv * Vector3::new(0.0, 0.0, -t.z);
        let (z_low, size_bound) = match *shape {
            ObjectShape::Sphere { radius_m } => (t.z - radius_m, 2.0 * radius_m),
            ObjectShape::Box { size_m } => {
                let m = rot.to_rotation_matrix();
                let reach: f64 = (0..3).map(|i| 0.5 * size_m[i] * m[(2, i)].abs()).sum();
                (t.z - reach, size_m.iter().cloned().fold(0.0, f64::max))
            }
            ObjectShape::Cylinder { radius_m, length_m } => {
                let reach = 0.5 * length_m * axis.z.abs()
                    + radius_m * (1.0 - axis.z * axis.z).max(0.0).sqrt();
                (t.z - reach, length_m.max(2.0 * radius_m))
            }
        };
        Self {
            origin_x: t.x,
            origin_y: t.y,
            e1,
            e2,
            local_e1,
            local_e2,
            local_up,
            local_origin,
            z_low,
            axis_horizontal: (axis.x * axis.x + axis.y * axis.y).sqrt(),
            axis,
            size_bound,
        }
    }

    /// Half extents (across, along) of a sample window that contains every surface point
    /// less than `depth` above the lowest point, and whether the window is a contact band
    /// narrower than the shape (so its resolution should follow the patch).
    fn half_extents(&self, shape: &ObjectShape, depth: f64) -> (f64, f64, bool) {
        let cap = |r: f64, d: f64| {
            if d >= r {
                (r, false)
            } else {
                ((2.0 * r * d - d * d).sqrt(), true)
            }
        };
        match *shape {
            ObjectShape::Sphere { radius_m } => {
                let (r, banded) = cap(radius_m, depth);
                (r, r, banded)
            }
            ObjectShape::Box { .. } => (
                self.box_reach(shape, self.e1),
                self.box_reach(shape, self.e2),
                false,
            ),
            ObjectShape::Cylinder { radius_m, length_m } => {
                let a2 = self.axis.x * self.e2[0] + self.axis.y * self.e2[1];
                let along = 0.5 * length_m * a2.abs() + radius_m * (1.0 - a2 * a2).max(0.0).sqrt();
                // A point at horizontal offset u from the axis's vertical plane sits at least
                // (R - sqrt(R^2 - u^2)) * cos(elevation) above the lowest point.
                let (across, banded) = if self.axis_horizontal < 1e-6 {
                    (radius_m, false)
                } else {
                    cap(radius_m, depth / self.axis_horizontal)
                };
                (across, along, banded)
            }
        }
    }

    fn box_reach(&self, shape: &ObjectShape, e: [f64; 2]) -> f64 {
        let ObjectShape::Box { size_m } = *shape else {
            return 0.0;
        };
        let dir = Vector3::new(e[0], e[1], 0.0);
        let local = self.to_local(dir);
        (0..3).map(|i| 0.5 * size_m[i] * local[i].abs()).sum()
    }

    fn to_local(&self, v: Vector3<f64>) -> Vector3<f64> {
        // local_e1/local_e2/local_up are the images of e1, e2, z: decompose v in (e1, e2, z).
        let c1 = v.x * self.e1[0] + v.y * self.e1[1];
        let c2 = v.x * self.e2[0] + v.y * self.e2[1];
        c1 * self.local_e1 + c2 * self.local_e2 + v.z * self.local_up
    }

    /// A first guess of the sink depth from the level-contact formulas, m.
    fn depth_estimate(&self, shape: &ObjectShape, weight_n: f64, cfg: &ReplayConfig) -> f64 {
        let k = cfg.bed_stiffness_n_per_m3;
        let est = match *shape {
            // Paraboloid on a Winkler bed: W = k * pi * R * d^2.
            ObjectShape::Sphere { radius_m } => {
                (weight_n / (k * std::f64::consts::PI * radius_m)).sqrt()
            }
            // Level cylinder: W = k * L * (4/3) * sqrt(2R) * d^1.5 over the supported length.
            ObjectShape::Cylinder { radius_m, length_m } => {
                let supported = length_m.min(2.0 * cfg.support_half_y_m.max(cfg.support_half_x_m));
                (weight_n / (k * supported * (4.0 / 3.0) * (2.0 * radius_m).sqrt())).powf(2.0 / 3.0)
            }
            // Flat face: W = k * A * d.
            ObjectShape::Box { size_m } => {
                let mut s = size_m;
                s.sort_by(f64::total_cmp);
                weight_n / (k * s[0] * s[1])
            }
        };
        est.max(1e-6)
    }
}

fn check_pose(pose: &Isometry3<f64>) -> Result<()> {
    if !pose.translation.vector.iter().all(|v| v.is_finite()) {
        return Err(TactileError::NonFinitePose {
            what: "translation",
        });
    }
    let q = pose.rotation.quaternion();
    if !q.coords.iter().all(|v| v.is_finite()) {
        return Err(TactileError::NonFinitePose { what: "rotation" });
    }
    Ok(())
}

/// The depth d with `stiffness_area * sum(max(0, d - gap)) = weight`, by Newton's method from
/// above (the load is convex and piecewise linear in d, so the iteration is monotone).
fn solve_depth(samples: &[Sample], stiffness_area: f64, weight_n: f64, mut depth: f64) -> f64 {
    for _ in 0..100 {
        let (mut load, mut slope) = (0.0, 0.0);
        // Branch-free: the sign of the penetration is unpredictable near the patch edge.
        for s in samples {
            let pen = depth - s.gap;
            load += pen.max(0.0);
            slope += f64::from(u8::from(pen > 0.0));
        }
        let excess = stiffness_area * load - weight_n;
        if slope == 0.0 || excess <= 1e-12 * weight_n {
            break;
        }
        let step = excess / (stiffness_area * slope);
        depth -= step;
        if step <= 1e-15 {
            break;
        }
    }
    depth
}

/// A pose in the base frame from position (m) and yaw about base z (rad): the convenient
/// form for objects lying on the back.
pub fn pose_xyz_yaw(x_m: f64, y_m: f64, z_m: f64, yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(x_m, y_m, z_m), Vector3::z() * yaw_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TaxelModel;

    fn replayer(model: TaxelModel) -> Replayer {
        Replayer::new(TactileModel::go1(model), ReplayConfig::default()).unwrap()
    }

    #[test]
    fn resting_load_equals_weight_and_matches_the_level_cylinder_formula() {
        let mut r = replayer(TaxelModel::Expanded);
        let mut f = r.model().zero_forces();
        let shape = ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.15,
        };
        let info = r
            .replay(&shape, &pose_xyz_yaw(0.0, 0.0, 0.2, 0.0), 1.0, &mut f)
            .unwrap();
        assert!((info.load_n - 9.81).abs() < 1e-6, "load {}", info.load_n);
        let expected = (9.81 / (1.5e7 * 0.15 * (4.0 / 3.0) * 0.1_f64.sqrt())).powf(2.0 / 3.0);
        assert!(
            (info.sink_depth_m - expected).abs() / expected < 0.02,
            "{} vs {expected}",
            info.sink_depth_m
        );
    }

    #[test]
    fn a_heavier_object_spreads_wider() {
        let mut r = replayer(TaxelModel::Expanded);
        let mut f = r.model().zero_forces();
        let mut m = r.model().zero_map();
        let shape = ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        let pose = pose_xyz_yaw(0.004, 0.0, 0.2, 0.0);
        r.replay_map(&shape, &pose, 0.5, &mut f, &mut m).unwrap();
        let light = m.count_active();
        let a_light = r
            .replay(&shape, &pose, 0.5, &mut f)
            .unwrap()
            .contact_area_m2;
        r.replay_map(&shape, &pose, 5.0, &mut f, &mut m).unwrap();
        let a_heavy = r
            .replay(&shape, &pose, 5.0, &mut f)
            .unwrap()
            .contact_area_m2;
        assert!(a_heavy > 1.5 * a_light);
        assert!(m.count_active() >= light);
    }

    #[test]
    fn a_flat_box_presses_uniformly() {
        let mut r = replayer(TaxelModel::Intersect);
        let mut f = r.model().zero_forces();
        let shape = ObjectShape::Box {
            size_m: [0.05, 0.05, 0.02],
        };
        let info = r
            .replay(&shape, &pose_xyz_yaw(0.0, 0.0, 0.2, 0.0), 1.0, &mut f)
            .unwrap();
        assert!((info.contact_area_m2 - 0.0025).abs() < 1e-9);
        assert!((info.sink_depth_m - 9.81 / (1.5e7 * 0.0025)).abs() < 1e-9);
    }

    #[test]
    fn as_given_above_the_skin_gives_nothing_and_below_gives_contact() {
        let cfg = ReplayConfig {
            placement: Placement::AsGiven,
            ..ReplayConfig::default()
        };
        let mut r = Replayer::new(TactileModel::go1(TaxelModel::Expanded), cfg).unwrap();
        let mut f = r.model().zero_forces();
        let shape = ObjectShape::Sphere { radius_m: 0.03 };
        let info = r
            .replay(
                &shape,
                &pose_xyz_yaw(0.0, 0.0, 0.093 + 0.031, 0.0),
                1.0,
                &mut f,
            )
            .unwrap();
        assert_eq!(info.load_n, 0.0);
        assert_eq!(f.total_n(), 0.0);
        let info = r
            .replay(
                &shape,
                &pose_xyz_yaw(0.0, 0.0, 0.093 + 0.0295, 0.0),
                1.0,
                &mut f,
            )
            .unwrap();
        assert!((info.sink_depth_m - 0.0005).abs() < 1e-12);
        // k * pi * R * d^2 for a shallow paraboloid.
        let expected = 1.5e7 * std::f64::consts::PI * 0.03 * 0.0005_f64.powi(2);
        assert!(
            (info.load_n - expected).abs() / expected < 0.05,
            "{} vs {expected}",
            info.load_n
        );
    }

    #[test]
    fn bad_inputs_get_typed_errors() {
        let mut r = replayer(TaxelModel::Expanded);
        let mut f = r.model().zero_forces();
        let pose = pose_xyz_yaw(0.0, 0.0, 0.2, 0.0);
        let bad = ObjectShape::Cylinder {
            radius_m: -0.05,
            length_m: 0.3,
        };
        assert!(matches!(
            r.replay(&bad, &pose, 1.0, &mut f),
            Err(TactileError::InvalidParameter { .. })
        ));
        let nan = ObjectShape::Sphere { radius_m: f64::NAN };
        assert!(r.replay(&nan, &pose, 1.0, &mut f).is_err());
        let ok = ObjectShape::Sphere { radius_m: 0.03 };
        assert!(r.replay(&ok, &pose, -1.0, &mut f).is_err());
        let nan_pose = pose_xyz_yaw(f64::NAN, 0.0, 0.2, 0.0);
        assert!(matches!(
            r.replay(&ok, &nan_pose, 1.0, &mut f),
            Err(TactileError::NonFinitePose { .. })
        ));
        let off = pose_xyz_yaw(1.0, 0.0, 0.2, 0.0);
        assert!(matches!(
            r.replay(&ok, &off, 1.0, &mut f),
            Err(TactileError::NoSupport)
        ));
        assert!(
            Replayer::new(
                TactileModel::go1(TaxelModel::Expanded),
                ReplayConfig {
                    sample_spacing_m: 0.0,
                    ..Default::default()
                }
            )
            .is_err()
        );
    }

    #[test]
    fn shapes_parse_from_the_recording_format() {
        let s: ObjectShape =
            serde_json::from_str(r#"{"shape":"cylinder","radius":0.05,"length":0.30}"#).unwrap();
        assert_eq!(
            s,
            ObjectShape::Cylinder {
                radius_m: 0.05,
                length_m: 0.3
            }
        );
        let b: ObjectShape =
            serde_json::from_str(r#"{"shape":"box","size":[0.1,0.2,0.3]}"#).unwrap();
        assert_eq!(
            b,
            ObjectShape::Box {
                size_m: [0.1, 0.2, 0.3]
            }
        );
        assert!(serde_json::from_str::<ObjectShape>(r#"{"shape":"cone","radius":0.1}"#).is_err());
    }
}
