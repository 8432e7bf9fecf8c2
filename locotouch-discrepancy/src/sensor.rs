//! Sensor tier: the model, its candidate effects, replay of a world trace and the generator.

use locotouch_tactile::{
    ModelConfig, ObjectShape, ReplayConfig, Replayer, SensorLayout, TactileError, TactileModel,
    TaxelForces, TaxelMap, TaxelModel,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DiscrepancyError, Result};
use locotouch_env::recording::{RecordedFrame, RecordingHeader};

fn invalid(name: &'static str, value: f64, reason: &'static str) -> DiscrepancyError {
    DiscrepancyError::InvalidConfig {
        name,
        value,
        reason,
    }
}

fn tactile(e: TactileError) -> DiscrepancyError {
    DiscrepancyError::Tactile(e)
}

/// The sensor model a replay renders with: the paper's sensor model plus whatever effects were
/// added. Defaults are the baseline of the discrepancy workflow: Expanded footprint
/// 18.3 x 17.5 mm, threshold 0.05 N, 0.5 % flips each way, no latency, no defects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorModel {
    /// Expanded taxel footprint along base x, m. Default 0.0183.
    pub footprint_x_m: f64,
    /// Expanded taxel footprint along base y, m. Default 0.0175.
    pub footprint_y_m: f64,
    /// Contact threshold, N. Default 0.05.
    pub threshold_n: f64,
    /// Probability that a reading flips, each way (0 to 1 and 1 to 0). Default 0.005.
    pub flip_rate: f64,
    /// Delay between the world and the map that shows it, s. Default 0.
    pub latency_s: f64,
    /// Extra delay per row in scan order (row 1 first), s/row. Default 0.
    pub row_scan_skew_s_per_row: f64,
    /// Rows (1-based) that always read 0. Default none.
    pub dead_rows: Vec<usize>,
    /// Columns (1-based) that always read 0. Default none.
    pub dead_columns: Vec<usize>,
    /// Fraction of the largest force in a taxel's row and in its column that leaks into it
    /// (matrix-wiring crosstalk). Default 0.
    pub crosstalk: f64,
    /// Schmitt band as a fraction of the threshold: a taxel turns on above
    /// `threshold (1 + h)` and off below `threshold (1 - h)`. Default 0.
    pub hysteresis: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            footprint_x_m: 0.0183,
            footprint_y_m: 0.0175,
            threshold_n: 0.05,
            flip_rate: 0.005,
            latency_s: 0.0,
            row_scan_skew_s_per_row: 0.0,
            dead_rows: Vec::new(),
            dead_columns: Vec::new(),
            crosstalk: 0.0,
            hysteresis: 0.0,
        }
    }
}

/// One candidate effect with its parameters. The serde form is the report's:
/// `{"name": "latency", "parameters": {"seconds": 0.015}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(
    tag = "name",
    content = "parameters",
    rename_all = "snake_case",
    deny_unknown_fields
)]
pub enum SensorEffect {
    /// The map shows the world `seconds` late.
    Latency {
        /// Delay, s.
        seconds: f64,
    },
    /// The taxel footprint (the contact spread) has another size.
    ContactSpread {
        /// Footprint along base x, m.
        footprint_x_m: f64,
        /// Footprint along base y, m.
        footprint_y_m: f64,
    },
    /// One row never reads contact.
    DeadRow {
        /// Row, 1-based (1 = front).
        row: usize,
    },
    /// One column never reads contact.
    DeadColumn {
        /// Column, 1-based (1 = robot's left).
        column: usize,
    },
    /// Rows are read one after the other: row r (1-based) shows the world
    /// `(r - 1) * seconds_per_row` later than row 1.
    RowScanSkew {
        /// Delay per row, s.
        seconds_per_row: f64,
    },
    /// Readings flip at another rate (each way).
    RandomFlips {
        /// Flip probability per reading.
        rate: f64,
    },
    /// The threshold (equivalently, the load the skin sees) is scaled: confounded with the
    /// object's mass in tactile data alone.
    ThresholdScale {
        /// Threshold factor.
        factor: f64,
    },
    /// Matrix-wiring crosstalk: ghosts along the rows and columns of pressed taxels.
    Crosstalk {
        /// Leaked fraction of the largest force in the taxel's row and column.
        fraction: f64,
    },
    /// A Schmitt band around the threshold.
    Hysteresis {
        /// Band half-width as a fraction of the threshold.
        fraction: f64,
    },
}

impl SensorEffect {
    /// The effect's name in reports (`latency`, `contact_spread`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Latency { .. } => "latency",
            Self::ContactSpread { .. } => "contact_spread",
            Self::DeadRow { .. } => "dead_row",
            Self::DeadColumn { .. } => "dead_column",
            Self::RowScanSkew { .. } => "row_scan_skew",
            Self::RandomFlips { .. } => "random_flips",
            Self::ThresholdScale { .. } => "threshold_scale",
            Self::Crosstalk { .. } => "crosstalk",
            Self::Hysteresis { .. } => "hysteresis",
        }
    }
}

/// The effect in a few words, its parameter in the units people read: `latency 35.0 ms`,
/// `row scan skew 1.50 ms/row`, `dead row 9`.
impl std::fmt::Display for SensorEffect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::Latency { seconds } => write!(f, "latency {:.1} ms", 1e3 * seconds),
            Self::RowScanSkew { seconds_per_row } => {
                write!(f, "row scan skew {:.2} ms/row", 1e3 * seconds_per_row)
            }
            Self::ContactSpread {
                footprint_x_m,
                footprint_y_m,
            } => write!(
                f,
                "contact spread {:.1} x {:.1} mm",
                1e3 * footprint_x_m,
                1e3 * footprint_y_m
            ),
            Self::DeadRow { row } => write!(f, "dead row {row}"),
            Self::DeadColumn { column } => write!(f, "dead column {column}"),
            Self::RandomFlips { rate } => write!(f, "random flips {:.2} %", 100.0 * rate),
            Self::ThresholdScale { factor } => write!(f, "threshold x {factor:.2}"),
            Self::Crosstalk { fraction } => write!(f, "crosstalk {fraction:.3}"),
            Self::Hysteresis { fraction } => write!(f, "hysteresis {fraction:.2}"),
        }
    }
}

impl SensorModel {
    /// The baseline (the paper's model).
    pub fn baseline() -> Self {
        Self::default()
    }

    /// Checks every parameter against the sensor's `rows x cols` grid.
    pub fn validated(self, rows: usize, cols: usize) -> Result<Self> {
        let pos = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(name, v, "must be finite and > 0"))
            }
        };
        pos("footprint_x_m", self.footprint_x_m)?;
        pos("footprint_y_m", self.footprint_y_m)?;
        if !(self.threshold_n.is_finite() && self.threshold_n >= 0.0) {
            return Err(invalid("threshold_n", self.threshold_n, "must be >= 0"));
        }
        if !(0.0..=0.5).contains(&self.flip_rate) {
            return Err(invalid("flip_rate", self.flip_rate, "must be in [0, 0.5]"));
        }
        if !(self.latency_s.is_finite() && self.latency_s >= 0.0) {
            return Err(invalid("latency_s", self.latency_s, "must be >= 0"));
        }
        if !self.row_scan_skew_s_per_row.is_finite() {
            return Err(invalid(
                "row_scan_skew_s_per_row",
                self.row_scan_skew_s_per_row,
                "must be finite",
            ));
        }
        if !(0.0..=1.0).contains(&self.crosstalk) {
            return Err(invalid("crosstalk", self.crosstalk, "must be in [0, 1]"));
        }
        if !(0.0..1.0).contains(&self.hysteresis) {
            return Err(invalid("hysteresis", self.hysteresis, "must be in [0, 1)"));
        }
        if let Some(r) = self.dead_rows.iter().find(|r| **r == 0 || **r > rows) {
            return Err(invalid(
                "dead_rows",
                *r as f64,
                "rows are 1-based, within the grid",
            ));
        }
        if let Some(c) = self.dead_columns.iter().find(|c| **c == 0 || **c > cols) {
            return Err(invalid(
                "dead_columns",
                *c as f64,
                "columns are 1-based, within the grid",
            ));
        }
        Ok(self)
    }

    /// This model with `effect` added: a latency or skew adds to the one present, a spread or
    /// a flip rate replaces it, a dead line joins the others.
    pub fn with(&self, effect: &SensorEffect) -> Self {
        let mut m = self.clone();
        match *effect {
            SensorEffect::Latency { seconds } => m.latency_s += seconds,
            SensorEffect::ContactSpread {
                footprint_x_m,
                footprint_y_m,
            } => {
                m.footprint_x_m = footprint_x_m;
                m.footprint_y_m = footprint_y_m;
            }
            SensorEffect::DeadRow { row } => {
                if !m.dead_rows.contains(&row) {
                    m.dead_rows.push(row);
                }
            }
            SensorEffect::DeadColumn { column } => {
                if !m.dead_columns.contains(&column) {
                    m.dead_columns.push(column);
                }
            }
            SensorEffect::RowScanSkew { seconds_per_row } => {
                m.row_scan_skew_s_per_row += seconds_per_row;
            }
            SensorEffect::RandomFlips { rate } => m.flip_rate = rate,
            SensorEffect::ThresholdScale { factor } => m.threshold_n *= factor,
            SensorEffect::Crosstalk { fraction } => m.crosstalk += fraction,
            SensorEffect::Hysteresis { fraction } => m.hysteresis = fraction,
        }
        m
    }

    /// Whether reading `index` (0-based, row-major, `cols` readings a row) is on one of the
    /// model's dead lines.
    pub fn is_dead(&self, index: usize, cols: usize) -> bool {
        self.dead_rows.contains(&(index / cols + 1))
            || self.dead_columns.contains(&(index % cols + 1))
    }

    /// This model with every effect of `effects` added, in order.
    pub fn with_all<'a>(&self, effects: impl IntoIterator<Item = &'a SensorEffect>) -> Self {
        effects.into_iter().fold(self.clone(), |m, e| m.with(e))
    }
}

#[cfg(feature = "dynamics")]
impl SensorModel {
    /// Loads this model into a transport environment's configuration: footprint, threshold,
    /// flips (each way), a fixed latency, no threshold scatter, and the defects (dead lines,
    /// crosstalk). The environment's chain samples at its own rate. A row scan skew or a
    /// hysteresis has no place in the environment's signal chain and is an error, not dropped.
    pub fn apply_to(&self, config: &mut locotouch_env::EnvConfig) -> Result<()> {
        let layout = SensorLayout::go1_back();
        let m = self.clone().validated(layout.rows, layout.cols)?;
        if m.row_scan_skew_s_per_row != 0.0 {
            return Err(invalid(
                "row_scan_skew_s_per_row",
                m.row_scan_skew_s_per_row,
                "TransportEnv's signal chain reads all rows at once",
            ));
        }
        if m.hysteresis != 0.0 {
            return Err(invalid(
                "hysteresis",
                m.hysteresis,
                "TransportEnv's signal chain has a single threshold",
            ));
        }
        config.expanded_footprint_m = [m.footprint_x_m, m.footprint_y_m];
        let chain = &mut config.signal_chain;
        chain.threshold_n = m.threshold_n;
        chain.threshold_offset_n = 0.0;
        chain.flip_on_prob = m.flip_rate;
        chain.flip_off_prob = m.flip_rate;
        chain.latency_min_s = m.latency_s;
        chain.latency_max_s = m.latency_s;
        config.sensor_defects = locotouch_env::SensorDefects {
            dead_rows: m.dead_rows,
            dead_columns: m.dead_columns,
            crosstalk: m.crosstalk,
        };
        Ok(())
    }
}

/// The world a recording saw: the object's pose in the base frame at each frame time.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldTrace {
    /// The object.
    pub shape: ObjectShape,
    /// Its mass, kg.
    pub mass_kg: f64,
    /// Frame times, s, increasing.
    pub t_s: Vec<f64>,
    /// Object pose in the base frame at each time.
    pub object_in_base: Vec<Isometry3<f64>>,
}

impl WorldTrace {
    /// The trace of recorded frames.
    pub fn from_frames(header: &RecordingHeader, frames: &[RecordedFrame]) -> Result<Self> {
        let t_s: Vec<f64> = frames.iter().map(|f| f.t_s).collect();
        let object_in_base = frames.iter().map(|f| pose7(&f.object_in_base)).collect();
        Self::new(header.object, header.mass_kg, t_s, object_in_base)
    }

    /// Checks that times increase and the lengths match.
    pub fn new(
        shape: ObjectShape,
        mass_kg: f64,
        t_s: Vec<f64>,
        object_in_base: Vec<Isometry3<f64>>,
    ) -> Result<Self> {
        if t_s.len() != object_in_base.len() {
            return Err(DiscrepancyError::Size {
                what: "world trace poses",
                expected: t_s.len(),
                got: object_in_base.len(),
            });
        }
        if let Some(w) = t_s
            .windows(2)
            .find(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(invalid("t_s", w[1], "frame times must increase"));
        }
        if !(mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(invalid("mass_kg", mass_kg, "must be > 0"));
        }
        Ok(Self {
            shape: shape.validated().map_err(tactile)?,
            mass_kg,
            t_s,
            object_in_base,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Whether the trace has no frames.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The pose at time `t` (linear in position, spherical in rotation; held before the first
    /// and after the last frame).
    pub fn pose_at(&self, t: f64) -> Option<Isometry3<f64>> {
        let n = self.t_s.len();
        let first = *self.object_in_base.first()?;
        if t <= self.t_s[0] {
            return Some(first);
        }
        if t >= self.t_s[n - 1] {
            return self.object_in_base.last().copied();
        }
        let i = self.t_s.partition_point(|x| *x <= t).saturating_sub(1);
        let (t0, t1) = (self.t_s[i], self.t_s[i + 1]);
        let s = (t - t0) / (t1 - t0);
        let (a, b) = (self.object_in_base[i], self.object_in_base[i + 1]);
        let p = a.translation.vector.lerp(&b.translation.vector, s);
        let r = a
            .rotation
            .try_slerp(&b.rotation, s, 1e-9)
            .unwrap_or(a.rotation);
        Some(Isometry3::from_parts(Translation3::from(p), r))
    }
}

/// An `[x, y, z, qw, qx, qy, qz]` pose.
fn pose7(p: &[f64; 7]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(p[3], p[4], p[5], p[6])),
    )
}

/// Height of the object's lowest point in the base frame, m.
fn lowest_z(shape: &ObjectShape, pose: &Isometry3<f64>) -> f64 {
    let cz = pose.translation.z;
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    match *shape {
        ObjectShape::Sphere { radius_m } => cz - radius_m,
        ObjectShape::Cylinder { radius_m, length_m } => {
            // Axis = local y; its z component decides how the cap and the rim reach down.
            let az = m[(2, 1)].abs().min(1.0);
            cz - radius_m * (1.0 - az * az).sqrt() - 0.5 * length_m * az
        }
        ObjectShape::Box { size_m } => {
            cz - 0.5
                * (size_m[0] * m[(2, 0)].abs()
                    + size_m[1] * m[(2, 1)].abs()
                    + size_m[2] * m[(2, 2)].abs())
        }
    }
}

/// Gap between the skin and the object's lowest point above which the object is airborne, m.
const CONTACT_GAP_M: f64 = 0.001;

/// Taxel forces of one footprint (before crosstalk) on a uniform time grid. A search over
/// timing effects (latency, row scan skew) renders hundreds of models that differ only in when
/// each row is read; with a timeline each read is an interpolation instead of a replay (a skew
/// replays every frame once per row). Linear in time between nodes, exact at them.
#[derive(Debug, Clone)]
pub(crate) struct ForceTimeline {
    footprint: (u64, u64),
    t0_s: f64,
    dt_s: f64,
    n: usize,
    taxels: usize,
    forces_n: Vec<f64>,
}

impl ForceTimeline {
    /// Whether `model` has the footprint the timeline was rendered with.
    fn has_footprint_of(&self, model: &SensorModel) -> bool {
        self.footprint == (model.footprint_x_m.to_bits(), model.footprint_y_m.to_bits())
    }

    /// Writes the forces of taxels `range` at `t` into `out`; false when `t` is outside.
    fn interpolate(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) -> bool {
        let x = (t - self.t0_s) / self.dt_s;
        if x.is_nan() || x < 0.0 {
            return false;
        }
        let mut i = x.floor() as usize;
        let mut w = x - i as f64;
        // Within rounding of a node: the node itself.
        if w > 1.0 - 1e-6 {
            (i, w) = (i + 1, 0.0);
        } else if w < 1e-6 {
            w = 0.0;
        }
        if i >= self.n || (w > 0.0 && i + 1 >= self.n) {
            return false;
        }
        let a = &self.forces_n[i * self.taxels..(i + 1) * self.taxels][range.clone()];
        if w == 0.0 {
            out.copy_from_slice(a);
        } else {
            let b = &self.forces_n[(i + 1) * self.taxels..(i + 2) * self.taxels][range];
            for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
                *o = x + w * (y - x);
            }
        }
        true
    }
}

/// Renders maps of a world trace under a [`SensorModel`], in a fixed stage order: geometry
/// (pose at the row's read time, footprint), forces (Winkler-bed replay), crosstalk, threshold
/// with hysteresis, dead lines, then (for [`SensorRenderer::render`]) flips.
#[derive(Debug, Clone)]
pub struct SensorRenderer {
    model: SensorModel,
    replayer: Replayer,
    layout: SensorLayout,
    scratch: TaxelForces,
}

impl SensorRenderer {
    /// A renderer for `model` on the Go1 back skin.
    pub fn new(model: SensorModel) -> Result<Self> {
        let layout = SensorLayout::go1_back();
        let model = model.validated(layout.rows, layout.cols)?;
        let config = ModelConfig {
            model: TaxelModel::Expanded,
            expanded_size_x_m: model.footprint_x_m,
            expanded_size_y_m: model.footprint_y_m,
            threshold_n: model.threshold_n,
            ..ModelConfig::default()
        };
        let tactile_model = TactileModel::new(layout.clone(), config).map_err(tactile)?;
        let scratch = tactile_model.zero_forces();
        let replayer = Replayer::new(tactile_model, ReplayConfig::default()).map_err(tactile)?;
        Ok(Self {
            model,
            replayer,
            layout,
            scratch,
        })
    }

    /// The model.
    pub fn model(&self) -> &SensorModel {
        &self.model
    }

    /// The taxel forces of the world at time `t` into `self.scratch` (zero when airborne).
    fn forces_at(&mut self, trace: &WorldTrace, t: f64) -> Result<()> {
        self.scratch.clear();
        let Some(pose) = trace.pose_at(t) else {
            return Ok(());
        };
        if lowest_z(&trace.shape, &pose) > self.layout.plane_z_m + CONTACT_GAP_M {
            return Ok(());
        }
        match self
            .replayer
            .replay(&trace.shape, &pose, trace.mass_kg, &mut self.scratch)
        {
            Ok(_) => Ok(()),
            Err(TactileError::NoSupport) => {
                self.scratch.clear();
                Ok(())
            }
            Err(e) => Err(tactile(e)),
        }
    }

    /// Taxel forces of every frame (after the timing stages and crosstalk), N, row-major.
    ///
    /// Frames render in parallel chunks (rayon), each on its own copy of the replayer's
    /// scratch; a frame's forces depend on its time alone, so the thread count changes no bit.
    pub fn render_forces(&mut self, trace: &WorldTrace) -> Result<Vec<Vec<f64>>> {
        self.render_forces_with(trace, None)
    }

    /// [`SensorRenderer::render_forces`] of the frames `frames` alone (indices into the
    /// trace, in that order): the same forces, bit for bit, where a fit reads only some frames.
    pub fn render_forces_of(&self, trace: &WorldTrace, frames: &[usize]) -> Result<Vec<Vec<f64>>> {
        if let Some(&k) = frames.iter().find(|&&k| k >= trace.t_s.len()) {
            return Err(invalid(
                "frames",
                k as f64,
                "a frame index must be below the trace's frame count",
            ));
        }
        let times: Vec<f64> = frames.iter().map(|&k| trace.t_s[k]).collect();
        self.forces_at_times(trace, &times, None)
    }

    fn render_forces_with(
        &self,
        trace: &WorldTrace,
        timeline: Option<&ForceTimeline>,
    ) -> Result<Vec<Vec<f64>>> {
        let timeline = timeline.filter(|tl| tl.has_footprint_of(&self.model));
        self.forces_at_times(trace, &trace.t_s, timeline)
    }

    /// [`SensorRenderer::frame_forces`] of frames read at `times`, in parallel chunks, each
    /// chunk on its own copy of the renderer (a frame's forces depend on its time alone).
    fn forces_at_times(
        &self,
        trace: &WorldTrace,
        times: &[f64],
        timeline: Option<&ForceTimeline>,
    ) -> Result<Vec<Vec<f64>>> {
        const FRAMES_PER_TASK: usize = 32;
        let chunks = times
            .par_chunks(FRAMES_PER_TASK)
            .map(|times| {
                let mut renderer = self.clone();
                times
                    .iter()
                    .map(|&t| renderer.frame_forces(trace, t, timeline))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(chunks.into_iter().flatten().collect())
    }

    /// The taxel forces of the frame read at `t` (after the timing stages and crosstalk);
    /// read times inside `timeline` interpolate it, the others replay.
    fn frame_forces(
        &mut self,
        trace: &WorldTrace,
        t: f64,
        timeline: Option<&ForceTimeline>,
    ) -> Result<Vec<f64>> {
        let (rows, cols) = (self.layout.rows, self.layout.cols);
        let t0 = t - self.model.latency_s;
        let mut f = vec![0.0; rows * cols];
        let skew = self.model.row_scan_skew_s_per_row;
        // Rows read at one time go together (all of them without a skew).
        let groups = if skew == 0.0 { 1 } else { rows };
        let per_group = rows / groups * cols;
        for g in 0..groups {
            let tg = t0 - g as f64 * skew;
            let range = g * per_group..(g + 1) * per_group;
            if timeline.is_some_and(|tl| tl.interpolate(tg, range.clone(), &mut f[range.clone()])) {
                continue;
            }
            self.forces_at(trace, tg)?;
            f[range.clone()].copy_from_slice(&self.scratch.force_n()[range]);
        }
        locotouch_tactile::add_crosstalk(&mut f, rows, cols, self.model.crosstalk);
        Ok(f)
    }

    /// The forces of this renderer's footprint (before crosstalk) at every `dt_s` from
    /// `lead_s` before the trace's first frame to its last, for renders at many timings
    /// ([`SensorRenderer::render_noise_free_with`]).
    pub(crate) fn timeline(
        &self,
        trace: &WorldTrace,
        lead_s: f64,
        dt_s: f64,
    ) -> Result<ForceTimeline> {
        let (Some(&first), Some(&last)) = (trace.t_s.first(), trace.t_s.last()) else {
            return Err(invalid("t_s", 0.0, "a timeline needs frames"));
        };
        if !(dt_s.is_finite() && dt_s > 0.0 && lead_s.is_finite() && lead_s >= 0.0) {
            return Err(invalid("dt_s", dt_s, "must be > 0 with a finite lead >= 0"));
        }
        let t0_s = first - lead_s;
        let n = ((last - t0_s) / dt_s).ceil() as usize + 1;
        let taxels = self.layout.rows * self.layout.cols;
        let nodes: Vec<usize> = (0..n).collect();
        let chunks = nodes
            .par_chunks(64)
            .map(|idx| {
                let mut renderer = self.clone();
                let mut out = Vec::with_capacity(idx.len() * taxels);
                for &i in idx {
                    renderer.forces_at(trace, t0_s + i as f64 * dt_s)?;
                    out.extend_from_slice(renderer.scratch.force_n());
                }
                Ok(out)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(ForceTimeline {
            footprint: (
                self.model.footprint_x_m.to_bits(),
                self.model.footprint_y_m.to_bits(),
            ),
            t0_s,
            dt_s,
            n,
            taxels,
            forces_n: chunks.concat(),
        })
    }

    /// [`SensorRenderer::render_noise_free`] reading `timeline` where it has this model's
    /// footprint and the read time (linear in time between its nodes; exact at them), and
    /// replaying elsewhere.
    pub(crate) fn render_noise_free_with(
        &self,
        trace: &WorldTrace,
        timeline: &ForceTimeline,
    ) -> Result<Vec<TaxelMap>> {
        let forces = self.render_forces_with(trace, Some(timeline))?;
        self.maps_from_forces(&forces, self.model.threshold_n)
    }

    /// The noise-free maps of every frame of `trace` (every stage but the flips).
    pub fn render_noise_free(&mut self, trace: &WorldTrace) -> Result<Vec<TaxelMap>> {
        let forces = self.render_forces(trace)?;
        self.maps_from_forces(&forces, self.model.threshold_n)
    }

    /// The threshold stage and the dead lines on forces from [`SensorRenderer::render_forces`],
    /// at `threshold_n` instead of the model's (with the model's hysteresis band): a threshold
    /// scan re-uses one force replay.
    pub fn maps_from_forces(&self, forces: &[Vec<f64>], threshold_n: f64) -> Result<Vec<TaxelMap>> {
        let (rows, cols) = (self.layout.rows, self.layout.cols);
        let (on, off) = (
            threshold_n * (1.0 + self.model.hysteresis),
            threshold_n * (1.0 - self.model.hysteresis),
        );
        let mut state = vec![false; rows * cols];
        let mut out = Vec::with_capacity(forces.len());
        for f in forces {
            if f.len() != rows * cols {
                return Err(DiscrepancyError::Size {
                    what: "taxel forces",
                    expected: rows * cols,
                    got: f.len(),
                });
            }
            for (s, x) in state.iter_mut().zip(f) {
                *s = if *s { *x > off } else { *x > on };
            }
            let mut map = TaxelMap::from_bits(rows, cols, state.clone()).map_err(tactile)?;
            self.kill_dead_lines(&mut map);
            out.push(map);
        }
        Ok(out)
    }

    fn kill_dead_lines(&self, map: &mut TaxelMap) {
        let cols = self.layout.cols;
        let bits = map.bits_mut();
        for &r in &self.model.dead_rows {
            bits[(r - 1) * cols..r * cols].fill(false);
        }
        for &c in &self.model.dead_columns {
            for row in bits.chunks_mut(cols) {
                row[c - 1] = false;
            }
        }
    }

    /// Whether a reading (0-based row-major index) is on a dead line.
    pub fn is_dead(&self, index: usize) -> bool {
        self.model.is_dead(index, self.layout.cols)
    }

    /// Adds the model's seeded flips to noise-free maps (each reading flips with `flip_rate`,
    /// each way; dead lines stay dead).
    pub fn add_flips(&self, maps: &mut [TaxelMap], seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let p = self.model.flip_rate;
        for map in maps.iter_mut() {
            for b in map.bits_mut() {
                if rng.random::<f64>() < p {
                    *b = !*b;
                }
            }
            self.kill_dead_lines(map);
        }
    }

    /// The maps of every frame with the model's seeded flips.
    pub fn render(&mut self, trace: &WorldTrace, seed: u64) -> Result<Vec<TaxelMap>> {
        let mut maps = self.render_noise_free(trace)?;
        self.add_flips(&mut maps, seed);
        Ok(maps)
    }
}

/// Mean fraction of the taxels that disagree per frame between two equally long map series.
pub fn gap(a: &[TaxelMap], b: &[TaxelMap]) -> Result<f64> {
    if a.len() != b.len() {
        return Err(DiscrepancyError::Size {
            what: "map series",
            expected: a.len(),
            got: b.len(),
        });
    }
    if a.is_empty() {
        return Ok(0.0);
    }
    let mut sum = 0.0;
    for (x, y) in a.iter().zip(b) {
        if x.bits().len() != y.bits().len() {
            return Err(DiscrepancyError::Size {
                what: "map",
                expected: x.bits().len(),
                got: y.bits().len(),
            });
        }
        let differ = x
            .bits()
            .iter()
            .zip(y.bits())
            .filter(|(p, q)| p != q)
            .count();
        sum += differ as f64 / x.bits().len().max(1) as f64;
    }
    Ok(sum / a.len() as f64)
}

/// "Measured" frames of `trace` rendered by a `truth` model (which hides its effects from
/// whoever diagnoses the result), with seeded flips.
pub fn generate_measured(
    truth: &SensorModel,
    trace: &WorldTrace,
    seed: u64,
) -> Result<Vec<RecordedFrame>> {
    let mut renderer = SensorRenderer::new(truth.clone())?;
    let maps = renderer.render(trace, seed)?;
    Ok(trace
        .t_s
        .iter()
        .zip(&trace.object_in_base)
        .zip(maps)
        .map(|((t, pose), taxels)| {
            let q = pose.rotation.quaternion();
            let p = pose.translation.vector;
            RecordedFrame {
                t_s: *t,
                object_in_base: [p.x, p.y, p.z, q.w, q.i, q.j, q.k],
                taxels,
                q: None,
                dq: None,
                q_target: None,
                base_ang_vel: None,
                gravity: None,
                base_lin_vel: None,
                foot_contact: None,
                cmd: None,
            }
        })
        .collect())
}

/// A seeded world trace that exercises the sensor: the object rests on the back, slides in x
/// and y at varying speed, yaws, and is lifted off and set down again about once a second (so
/// onsets and offsets, the edges that reveal timing effects, occur throughout).
pub fn scripted_trace(
    shape: ObjectShape,
    mass_kg: f64,
    seconds: f64,
    rate_hz: f64,
    seed: u64,
) -> Result<WorldTrace> {
    if !(seconds > 0.0 && rate_hz > 0.0 && seconds.is_finite() && rate_hz.is_finite()) {
        return Err(invalid(
            "seconds/rate_hz",
            seconds,
            "must be finite and > 0",
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = (seconds * rate_hz).round() as usize;
    let rest = match shape {
        ObjectShape::Cylinder { radius_m, .. } | ObjectShape::Sphere { radius_m } => radius_m,
        ObjectShape::Box { size_m } => 0.5 * size_m[2],
    };
    let plane_z = SensorLayout::go1_back().plane_z_m;
    // A few sinusoids of random phase and frequency per coordinate.
    let mut wave = |amp: f64, f_lo: f64, f_hi: f64| -> [(f64, f64, f64); 3] {
        std::array::from_fn(|_| {
            (
                amp * rng.random_range(0.3..1.0),
                rng.random_range(f_lo..f_hi),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        })
    };
    let (wx, wy, wyaw) = (
        wave(0.02, 0.2, 1.5),
        wave(0.012, 0.2, 1.5),
        wave(0.12, 0.1, 0.8),
    );
    let lift_period_s = 1.0 + rng.random_range(0.0..0.3);
    let lift_len_s = 0.15;
    let eval = |w: &[(f64, f64, f64); 3], t: f64| {
        w.iter()
            .map(|(a, f, p)| a * (std::f64::consts::TAU * f * t + p).sin())
            .sum::<f64>()
    };
    let mut t_s = Vec::with_capacity(n);
    let mut poses = Vec::with_capacity(n);
    for k in 0..n {
        let t = (k + 1) as f64 / rate_hz;
        let phase = (t % lift_period_s) / lift_len_s;
        let lift = if phase < 1.0 {
            0.006 * (std::f64::consts::PI * phase).sin()
        } else {
            0.0
        };
        let yaw = eval(&wyaw, t);
        poses.push(Isometry3::new(
            Vector3::new(eval(&wx, t), eval(&wy, t), plane_z + rest + lift),
            Vector3::z() * yaw,
        ));
        t_s.push(t);
    }
    WorldTrace::new(shape, mass_kg, t_s, poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace() -> WorldTrace {
        scripted_trace(
            ObjectShape::Cylinder {
                radius_m: 0.05,
                length_m: 0.3,
            },
            1.0,
            2.0,
            100.0,
            1,
        )
        .unwrap()
    }

    #[test]
    fn forces_of_some_frames_are_those_frames_of_the_whole_render() {
        let trace = trace();
        let model = SensorModel {
            latency_s: 0.013,
            row_scan_skew_s_per_row: 0.0017,
            crosstalk: 0.05,
            ..SensorModel::baseline()
        };
        let mut renderer = SensorRenderer::new(model).unwrap();
        let all = renderer.render_forces(&trace).unwrap();
        let frames: Vec<usize> = (0..trace.len()).filter(|k| (k / 37) % 2 == 1).collect();
        let some = renderer.render_forces_of(&trace, &frames).unwrap();
        assert_eq!(some.len(), frames.len());
        for (&k, f) in frames.iter().zip(&some) {
            assert_eq!(f, &all[k], "frame {k}");
        }
        assert!(some.iter().flatten().any(|f| *f > 0.0));
        assert!(renderer.render_forces_of(&trace, &[trace.len()]).is_err());
    }

    #[test]
    fn a_force_timeline_renders_timing_effects_as_the_replay_does() {
        let trace = trace();
        let rate_hz = 100.0;
        let base = SensorModel::baseline();
        let timeline = SensorRenderer::new(base.clone())
            .unwrap()
            .timeline(&trace, 0.12, 0.05 / rate_hz)
            .unwrap();
        let mut disagree = Vec::new();
        for (latency_s, skew_s) in [(0.0, 0.0), (0.02, 0.0), (0.0, 0.002), (0.0123, 0.0017)] {
            let model = SensorModel {
                latency_s,
                row_scan_skew_s_per_row: skew_s,
                ..base.clone()
            };
            let exact = SensorRenderer::new(model.clone())
                .unwrap()
                .render_noise_free(&trace)
                .unwrap();
            let fast = SensorRenderer::new(model.clone())
                .unwrap()
                .render_noise_free_with(&trace, &timeline)
                .unwrap();
            disagree.push(gap(&exact, &fast).unwrap());
            let on = exact.iter().map(|m| m.count_active()).sum::<usize>();
            assert!(on > 1000, "{on} readings on");
        }
        println!("disagreeing readings, timeline vs replay: {disagree:?}");
        // Read times on the timeline's nodes (the frames themselves, a whole number of node
        // steps of latency or skew) are the replay's to the bit; between nodes, linear in time.
        assert_eq!(disagree[0], 0.0, "{disagree:?}");
        assert!(disagree.iter().all(|&g| g < 2e-4), "{disagree:?}");
        // Another footprint is not the timeline's: it replays, to the bit.
        let wide = base.with(&SensorEffect::ContactSpread {
            footprint_x_m: 0.02,
            footprint_y_m: 0.02,
        });
        assert_eq!(
            SensorRenderer::new(wide.clone())
                .unwrap()
                .render_noise_free_with(&trace, &timeline)
                .unwrap(),
            SensorRenderer::new(wide)
                .unwrap()
                .render_noise_free(&trace)
                .unwrap()
        );
    }

    #[test]
    fn the_noise_free_baseline_reproduces_itself_and_the_flips_give_the_floor() {
        let tr = trace();
        let mut r = SensorRenderer::new(SensorModel::baseline()).unwrap();
        let clean = r.render_noise_free(&tr).unwrap();
        assert_eq!(
            gap(&clean, &r.render_noise_free(&tr).unwrap()).unwrap(),
            0.0
        );
        assert!(
            clean.iter().any(|m| m.count_active() > 5),
            "the object presses the skin"
        );
        assert!(
            clean.iter().any(|m| m.count_active() == 0),
            "the lifts leave the skin"
        );
        let noisy = r.render(&tr, 3).unwrap();
        let g = gap(&clean, &noisy).unwrap();
        assert!((g - 0.005).abs() < 0.0015, "flip gap {g}");
    }

    #[test]
    fn each_effect_changes_the_maps_where_it_should() {
        let tr = trace();
        let base = SensorRenderer::new(SensorModel::baseline())
            .unwrap()
            .render_noise_free(&tr)
            .unwrap();
        let with = |e: SensorEffect| {
            SensorRenderer::new(SensorModel::baseline().with(&e))
                .unwrap()
                .render_noise_free(&tr)
                .unwrap()
        };
        // A dead row reads 0 and the rest is untouched.
        let dead = with(SensorEffect::DeadRow { row: 9 });
        for (a, b) in base.iter().zip(&dead) {
            for c in 0..13 {
                assert!(!b.get0(8, c));
            }
            for r in (0..17).filter(|r| *r != 8) {
                for c in 0..13 {
                    assert_eq!(a.get0(r, c), b.get0(r, c));
                }
            }
        }
        // A latency of exactly two frames shifts the series by two frames.
        let late = with(SensorEffect::Latency { seconds: 0.02 });
        assert_eq!(gap(&base[..base.len() - 2], &late[2..]).unwrap(), 0.0);
        assert!(gap(&base, &late).unwrap() > 0.0);
        // A wider footprint lights more taxels.
        let wide = with(SensorEffect::ContactSpread {
            footprint_x_m: 0.025,
            footprint_y_m: 0.024,
        });
        let count = |m: &[TaxelMap]| m.iter().map(TaxelMap::count_active).sum::<usize>();
        assert!(count(&wide) > count(&base));
        // A scan skew leaves row 1 as it is and delays the last row.
        let skew = with(SensorEffect::RowScanSkew {
            seconds_per_row: 0.002,
        });
        for (a, b) in base.iter().zip(&skew) {
            for c in 0..13 {
                assert_eq!(a.get0(0, c), b.get0(0, c));
            }
        }
        assert!(gap(&base, &skew).unwrap() > 0.0);
    }

    #[test]
    fn effects_serialize_in_the_report_form_and_models_reject_bad_values() {
        let e = SensorEffect::Latency { seconds: 0.015 };
        let json = serde_json::to_string(&e).unwrap();
        assert_eq!(json, r#"{"name":"latency","parameters":{"seconds":0.015}}"#);
        // And in words for people.
        assert_eq!(e.to_string(), "latency 15.0 ms");
        assert_eq!(
            SensorEffect::RowScanSkew {
                seconds_per_row: 0.0015
            }
            .to_string(),
            "row scan skew 1.50 ms/row"
        );
        let back: SensorEffect = serde_json::from_str(&json).unwrap();
        assert_eq!(back, e);
        assert!(
            serde_json::from_str::<SensorEffect>(r#"{"name":"latency","parameters":{"s":1}}"#)
                .is_err()
        );
        let bad = SensorModel::baseline().with(&SensorEffect::DeadRow { row: 18 });
        assert!(SensorRenderer::new(bad).is_err());
        let bad = SensorModel::baseline().with(&SensorEffect::RandomFlips { rate: 0.7 });
        assert!(SensorRenderer::new(bad).is_err());
    }

    #[test]
    fn traces_reject_times_that_do_not_increase_and_interpolate_between_frames() {
        let shape = ObjectShape::Sphere { radius_m: 0.05 };
        let p = |x: f64| Isometry3::translation(x, 0.0, 0.14);
        assert!(WorldTrace::new(shape, 1.0, vec![0.0, 0.0], vec![p(0.0), p(0.1)]).is_err());
        assert!(WorldTrace::new(shape, 1.0, vec![0.0, f64::NAN], vec![p(0.0), p(0.1)]).is_err());
        assert!(WorldTrace::new(shape, 1.0, vec![0.0], vec![]).is_err());
        let tr = WorldTrace::new(shape, 1.0, vec![0.0, 0.1], vec![p(0.0), p(0.1)]).unwrap();
        let mid = tr.pose_at(0.025).unwrap().translation.x;
        assert!((mid - 0.025).abs() < 1e-12);
        assert_eq!(tr.pose_at(-1.0).unwrap().translation.x, 0.0);
        assert_eq!(tr.pose_at(9.0).unwrap().translation.x, 0.1);
    }

    #[test]
    fn generated_recordings_round_trip_through_the_format() {
        use locotouch_env::recording::{RecordingReader, RecordingWriter};
        let tr = trace();
        let truth = SensorModel::baseline().with(&SensorEffect::DeadColumn { column: 4 });
        let frames = generate_measured(&truth, &tr, 5).unwrap();
        let header = RecordingHeader {
            sensor: "go1_back_17x13".into(),
            object: tr.shape,
            mass_kg: tr.mass_kg,
            rate_hz: 100.0,
        };
        let mut w = RecordingWriter::new(Vec::new(), &header).unwrap();
        for f in &frames {
            w.write(f).unwrap();
        }
        let bytes = w.finish().unwrap();
        let reader = RecordingReader::new(std::io::Cursor::new(bytes)).unwrap();
        let back: Vec<RecordedFrame> = reader.map(|f| f.unwrap()).collect();
        assert_eq!(back.len(), frames.len());
        for (a, b) in frames.iter().zip(&back) {
            assert_eq!(a.taxels, b.taxels);
        }
        let tr2 = WorldTrace::from_frames(&header, &back).unwrap();
        assert_eq!(tr2.len(), tr.len());
        // Column 4 never reads contact.
        assert!(back.iter().all(|f| (0..17).all(|r| !f.taxels.get0(r, 3))));
    }
}
