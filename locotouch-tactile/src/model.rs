//! The three taxel models: contacts in, per-taxel normal forces and a binary map out.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TactileError, non_negative, positive};
use crate::layout::{SensorLayout, TaxelForces, TaxelMap};

/// How a contact on the skin is turned into taxel forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaxelModel {
    /// A contact counts only on the physical 11.3 x 10.5 mm taxel (the electrode
    /// intersection) under it; contacts in the gaps between taxels are lost.
    Intersect,
    /// `Intersect` forces smoothed by a 3 x 3 Gaussian filter over the grid, then thresholded:
    /// the "convolutional filter" baseline of the paper.
    Filtered,
    /// The paper's model: every taxel collects contacts over the calibrated, enlarged
    /// 18.3 x 17.5 mm footprint, so a contact near an edge also reaches the neighbour.
    #[default]
    Expanded,
}

impl TaxelModel {
    /// All models, in the paper's order.
    pub const ALL: [TaxelModel; 3] = [
        TaxelModel::Intersect,
        TaxelModel::Filtered,
        TaxelModel::Expanded,
    ];

    /// The lowercase name used on command lines and in configs.
    pub fn name(self) -> &'static str {
        match self {
            TaxelModel::Intersect => "intersect",
            TaxelModel::Filtered => "filtered",
            TaxelModel::Expanded => "expanded",
        }
    }
}

impl std::fmt::Display for TaxelModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TaxelModel {
    type Err = TactileError;

    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "intersect" => Ok(TaxelModel::Intersect),
            "filtered" => Ok(TaxelModel::Filtered),
            "expanded" => Ok(TaxelModel::Expanded),
            _ => Err(TactileError::UnknownModel(s.to_string())),
        }
    }
}

/// Parameters of the taxel models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Which model. Default [`TaxelModel::Expanded`].
    pub model: TaxelModel,
    /// Expanded footprint along x, m. Default 0.0183 (the authors' calibrated collision box).
    pub expanded_size_x_m: f64,
    /// Expanded footprint along y, m. Default 0.0175.
    pub expanded_size_y_m: f64,
    /// Standard deviation of the `Filtered` model's 3 x 3 Gaussian kernel, in taxels.
    /// Default 0.8 (OpenCV's sigma formula for a 3-tap kernel, `0.3 * (0.5 * (3 - 1) - 1) + 0.8`;
    /// weights 0.239, 0.522, 0.239 per axis). The grid edge is
    /// zero-padded: no force comes from outside the skin.
    pub filter_sigma_taxels: f64,
    /// Noise-free contact threshold, N: a taxel is active when its force exceeds it.
    /// Default 0.05 (the paper's f_sim).
    pub threshold_n: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            model: TaxelModel::Expanded,
            expanded_size_x_m: 0.0183,
            expanded_size_y_m: 0.0175,
            filter_sigma_taxels: 0.8,
            threshold_n: 0.05,
        }
    }
}

impl ModelConfig {
    /// The default config with another model.
    pub fn with_model(model: TaxelModel) -> Self {
        Self {
            model,
            ..Self::default()
        }
    }
}

/// One contact on the skin: where it is in the base frame and how hard it presses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactPoint {
    /// Contact position along the base x axis, m.
    pub x_in_base_m: f64,
    /// Contact position along the base y axis, m.
    pub y_in_base_m: f64,
    /// Force along the skin's inward normal (-z of the base frame), N; >= 0.
    pub normal_force_n: f64,
}

/// A layout together with a taxel model: the pure core that both the physics-free replay
/// and the simulator's contact forces go through.
#[derive(Debug, Clone)]
pub struct TactileModel {
    layout: SensorLayout,
    config: ModelConfig,
    footprint_x_m: f64,
    footprint_y_m: f64,
    /// Footprint lookups along rows (x) and columns (y), shared with the [`Binner`].
    axes: (Axis, Axis),
    kernel: [f64; 3],
    scratch: Vec<f64>,
}

impl TactileModel {
    /// Checks `layout` and `config` and builds the model.
    pub fn new(layout: SensorLayout, config: ModelConfig) -> Result<Self> {
        let layout = layout.validated()?;
        positive("expanded_size_x_m", config.expanded_size_x_m)?;
        positive("expanded_size_y_m", config.expanded_size_y_m)?;
        positive("filter_sigma_taxels", config.filter_sigma_taxels)?;
        non_negative("threshold_n", config.threshold_n)?;
        Ok(Self::assemble(layout, config))
    }

    /// The default Go1 layout with the given model and default parameters.
    pub fn go1(model: TaxelModel) -> Self {
        // The defaults are valid by construction (checked in the tests), so no validation.
        Self::assemble(SensorLayout::go1_back(), ModelConfig::with_model(model))
    }

    fn assemble(layout: SensorLayout, config: ModelConfig) -> Self {
        let (footprint_x_m, footprint_y_m) = match config.model {
            TaxelModel::Intersect | TaxelModel::Filtered => {
                (layout.taxel_size_x_m, layout.taxel_size_y_m)
            }
            TaxelModel::Expanded => (config.expanded_size_x_m, config.expanded_size_y_m),
        };
        let e = (-1.0 / (2.0 * config.filter_sigma_taxels * config.filter_sigma_taxels)).exp();
        let sum = 1.0 + 2.0 * e;
        Self {
            scratch: vec![0.0; layout.len()],
            axes: Axis::pair(&layout, footprint_x_m, footprint_y_m),
            layout,
            config,
            footprint_x_m,
            footprint_y_m,
            kernel: [e / sum, 1.0 / sum, e / sum],
        }
    }

    /// The layout.
    pub fn layout(&self) -> &SensorLayout {
        &self.layout
    }

    /// The model parameters.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The footprint over which one taxel collects contacts, (x, y) in m.
    pub fn footprint_m(&self) -> (f64, f64) {
        (self.footprint_x_m, self.footprint_y_m)
    }

    /// Fresh zero forces of this layout's size.
    pub fn zero_forces(&self) -> TaxelForces {
        TaxelForces::for_layout(&self.layout)
    }

    /// Fresh zero map of this layout's size.
    pub fn zero_map(&self) -> TaxelMap {
        TaxelMap::for_layout(&self.layout)
    }

    /// A binner that gathers many contacts into a small histogram before spreading them over
    /// the taxels: one add per contact instead of one per covered taxel.
    pub(crate) fn binner(&self) -> Binner {
        Binner::new(self.axes)
    }

    /// Adds one contact's force to every taxel whose footprint contains it (no filtering).
    #[inline]
    pub fn accumulate(
        &self,
        x_in_base_m: f64,
        y_in_base_m: f64,
        force_n: f64,
        forces: &mut TaxelForces,
    ) {
        let (ax, ay) = self.axes;
        let Some((r0, nr)) = ax.covering(x_in_base_m) else {
            return;
        };
        let Some((c0, nc)) = ay.covering(y_in_base_m) else {
            return;
        };
        let n_cols = self.layout.cols;
        let f = forces.force_n_mut();
        for r in r0..r0 + nr {
            for c in c0..c0 + nc {
                f[r * n_cols + c] += force_n;
            }
        }
    }

    /// Applies the model's post-processing (the Gaussian filter for `Filtered`) to forces
    /// accumulated with [`TactileModel::accumulate`].
    pub fn finish(&mut self, forces: &mut TaxelForces) {
        if self.config.model != TaxelModel::Filtered {
            return;
        }
        let (rows, cols) = (self.layout.rows, self.layout.cols);
        let [a, b, _] = self.kernel;
        let f = forces.force_n_mut();
        let tmp = &mut self.scratch;
        // Along columns (within each row), zero-padded.
        for r in 0..rows {
            for c in 0..cols {
                let left = if c > 0 { f[r * cols + c - 1] } else { 0.0 };
                let right = if c + 1 < cols {
                    f[r * cols + c + 1]
                } else {
                    0.0
                };
                tmp[r * cols + c] = a * left + b * f[r * cols + c] + a * right;
            }
        }
        // Along rows.
        for r in 0..rows {
            for c in 0..cols {
                let up = if r > 0 { tmp[(r - 1) * cols + c] } else { 0.0 };
                let down = if r + 1 < rows {
                    tmp[(r + 1) * cols + c]
                } else {
                    0.0
                };
                f[r * cols + c] = a * up + b * tmp[r * cols + c] + a * down;
            }
        }
    }

    /// Per-taxel normal forces from a set of contacts: clears `out`, bins every contact into
    /// the footprints and applies the model's filter.
    pub fn forces_from_contacts(
        &mut self,
        contacts: &[ContactPoint],
        out: &mut TaxelForces,
    ) -> Result<()> {
        self.check_forces(out)?;
        out.clear();
        for c in contacts {
            if !(c.x_in_base_m.is_finite()
                && c.y_in_base_m.is_finite()
                && c.normal_force_n.is_finite())
            {
                return Err(TactileError::InvalidParameter {
                    name: "contact",
                    value: f64::NAN,
                    reason: "contact position and force must be finite",
                });
            }
            if c.normal_force_n > 0.0 {
                self.accumulate(c.x_in_base_m, c.y_in_base_m, c.normal_force_n, out);
            }
        }
        self.finish(out);
        Ok(())
    }

    /// The noise-free binary map: active where the force exceeds the model's threshold.
    pub fn binarize(&self, forces: &TaxelForces, out: &mut TaxelMap) -> Result<()> {
        self.check_forces(forces)?;
        if out.bits().len() != self.layout.len() {
            return Err(TactileError::SizeMismatch {
                what: "taxel map",
                expected: self.layout.len(),
                got: out.bits().len(),
            });
        }
        forces.threshold_into(self.config.threshold_n, out);
        Ok(())
    }

    fn check_forces(&self, forces: &TaxelForces) -> Result<()> {
        if forces.force_n().len() != self.layout.len() {
            return Err(TactileError::SizeMismatch {
                what: "taxel forces",
                expected: self.layout.len(),
                got: forces.force_n().len(),
            });
        }
        Ok(())
    }
}

/// One axis of the grid, in pitch units, for fast footprint lookups.
#[derive(Debug, Clone, Copy)]
struct Axis {
    first_center_m: f64,
    inv_pitch: f64,
    half_in_pitches: f64,
    n: usize,
    /// Most cells one point can be covered by along this axis.
    slots: usize,
}

impl Axis {
    /// The row (x) and column (y) axes of `layout` for footprints of the given size, m.
    fn pair(layout: &SensorLayout, footprint_x_m: f64, footprint_y_m: f64) -> (Self, Self) {
        (
            Self::new(
                layout.first_center_x_m,
                layout.row_pitch_m,
                footprint_x_m,
                layout.rows,
            ),
            Self::new(
                layout.first_center_y_m,
                layout.col_pitch_m,
                footprint_y_m,
                layout.cols,
            ),
        )
    }

    fn new(first_center_m: f64, pitch_m: f64, footprint_m: f64, n: usize) -> Self {
        let half_in_pitches = 0.5 * footprint_m / pitch_m;
        Self {
            first_center_m,
            inv_pitch: 1.0 / pitch_m,
            half_in_pitches,
            n,
            slots: (2.0 * half_in_pitches).floor() as usize + 1,
        }
    }

    /// (first covering index, count) of the cells whose footprint contains `p`.
    ///
    /// Uses truncating casts instead of `floor`/`ceil`, which are library calls on baseline
    /// x86-64 and dominated the replay's profile.
    #[inline(always)]
    fn covering(&self, p: f64) -> Option<(usize, usize)> {
        let t = (self.first_center_m - p) * self.inv_pitch;
        let lo = t - self.half_in_pitches;
        let hi = t + self.half_in_pitches;
        if !(hi >= 0.0 && lo <= self.n as f64 - 1.0) {
            return None;
        }
        let lo_i = if lo <= 0.0 {
            0
        } else {
            let k = lo as usize;
            if (k as f64) < lo { k + 1 } else { k }
        };
        let hi_i = (hi as usize).min(self.n - 1);
        (lo_i <= hi_i).then(|| (lo_i, hi_i - lo_i + 1))
    }
}

/// Histogram of contacts keyed by which footprints cover them; see [`TactileModel::binner`].
#[derive(Debug, Clone)]
pub(crate) struct Binner {
    x: Axis,
    y: Axis,
    hist: Vec<f64>,
}

impl Binner {
    fn new((x, y): (Axis, Axis)) -> Self {
        let hist = vec![0.0; x.n * x.slots * y.n * y.slots];
        Self { x, y, hist }
    }

    /// Forgets everything added.
    pub(crate) fn clear(&mut self) {
        self.hist.fill(0.0);
    }

    /// The histogram cell of a contact at (x, y), or `None` when no footprint covers it.
    #[inline(always)]
    pub(crate) fn key(&self, x_m: f64, y_m: f64) -> Option<usize> {
        let (r, nr) = self.x.covering(x_m)?;
        let (c, nc) = self.y.covering(y_m)?;
        let row_key = r * self.x.slots + nr - 1;
        let col_key = c * self.y.slots + nc - 1;
        Some(row_key * self.y.n * self.y.slots + col_key)
    }

    /// Adds `force_n` to cell `key` (from [`Binner::key`]).
    #[inline(always)]
    pub(crate) fn add_to(&mut self, key: usize, force_n: f64) {
        self.hist[key] += force_n;
    }

    /// Adds a contact of `force_n` at (x, y).
    #[cfg(test)]
    pub(crate) fn add(&mut self, x_m: f64, y_m: f64, force_n: f64) {
        if let Some(key) = self.key(x_m, y_m) {
            self.add_to(key, force_n);
        }
    }

    /// Adds the histogram to the per-taxel forces.
    pub(crate) fn spread_into(&self, forces: &mut TaxelForces) {
        let f = forces.force_n_mut();
        let (cols_keys, cols) = (self.y.n * self.y.slots, self.y.n);
        for (key, &v) in self.hist.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            let (row_key, col_key) = (key / cols_keys, key % cols_keys);
            let (r0, nr) = (row_key / self.x.slots, row_key % self.x.slots + 1);
            let (c0, nc) = (col_key / self.y.slots, col_key % self.y.slots + 1);
            for r in r0..r0 + nr {
                for c in c0..c0 + nc {
                    f[r * cols + c] += v;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(x: f64, y: f64, f: f64) -> ContactPoint {
        ContactPoint {
            x_in_base_m: x,
            y_in_base_m: y,
            normal_force_n: f,
        }
    }

    #[test]
    fn intersect_loses_contacts_in_the_gap_and_expanded_shares_them() {
        let l = SensorLayout::go1_back();
        // Between rows 8 and 9 (x = 0.00715), on the centre of column 7 (y = 0).
        let contacts = [point(0.00715, 0.0, 1.0)];
        let mut f = TaxelForces::for_layout(&l);
        TactileModel::go1(TaxelModel::Intersect)
            .forces_from_contacts(&contacts, &mut f)
            .unwrap();
        assert_eq!(f.total_n(), 0.0);
        TactileModel::go1(TaxelModel::Expanded)
            .forces_from_contacts(&contacts, &mut f)
            .unwrap();
        let i8 = l.index(8, 7).unwrap();
        let i9 = l.index(9, 7).unwrap();
        assert_eq!(f.force_n()[i8], 1.0);
        assert_eq!(f.force_n()[i9], 1.0);
        assert_eq!(f.total_n(), 2.0);
    }

    #[test]
    fn filtered_spreads_and_conserves_force_away_from_the_edge() {
        let l = SensorLayout::go1_back();
        let [x, y, _] = l.center_in_base(9, 7).unwrap();
        let mut m = TactileModel::go1(TaxelModel::Filtered);
        let mut f = m.zero_forces();
        m.forces_from_contacts(&[point(x, y, 1.0)], &mut f).unwrap();
        assert!((f.total_n() - 1.0).abs() < 1e-12);
        let centre = f.force_n()[l.index(9, 7).unwrap()];
        let side = f.force_n()[l.index(9, 8).unwrap()];
        let corner = f.force_n()[l.index(10, 8).unwrap()];
        assert!(centre > side && side > corner && corner > 0.0);
        // sigma 0.8: per-axis weights [a, b, a] with b = 1 / (1 + 2 exp(-1 / (2 * 0.64))).
        let b = 1.0 / (1.0 + 2.0 * (-1.0_f64 / 1.28).exp());
        assert!((centre - b * b).abs() < 1e-12);
        assert!((b - 0.522).abs() < 1e-3);
    }

    #[test]
    fn model_names_parse_and_unknown_names_are_errors() {
        assert_eq!(
            "Expanded".parse::<TaxelModel>().unwrap(),
            TaxelModel::Expanded
        );
        assert_eq!(
            "intersect".parse::<TaxelModel>().unwrap(),
            TaxelModel::Intersect
        );
        assert!(matches!(
            "gauss".parse::<TaxelModel>(),
            Err(TactileError::UnknownModel(_))
        ));
    }

    #[test]
    fn covering_finds_the_overlapping_footprints() {
        let l = SensorLayout::go1_back();
        let rows = |size: f64| Axis::pair(&l, size, size).0;
        // Row 9 (0-based 8) is centred at x = 0; a point at x = 0 lies only in it for the
        // physical size, and still only in it for the expanded size (4 mm overlap each side).
        assert_eq!(rows(0.0113).covering(0.0), Some((8, 1)));
        assert_eq!(rows(0.0183).covering(0.0), Some((8, 1)));
        // Half a pitch from the centre: in the gap for the physical size, in both for expanded.
        assert_eq!(rows(0.0113).covering(0.00715), None);
        assert_eq!(rows(0.0183).covering(0.00715), Some((7, 2)));
        assert_eq!(rows(0.0183).covering(1.0), None);
    }

    #[test]
    fn the_binner_agrees_with_direct_accumulation() {
        for model in TaxelModel::ALL {
            let m = TactileModel::go1(model);
            let mut direct = m.zero_forces();
            let mut binned = m.zero_forces();
            let mut b = m.binner();
            for k in 0..5000 {
                let x = -0.14 + 0.28 * ((k * 7919) % 5000) as f64 / 5000.0;
                let y = -0.1 + 0.2 * ((k * 104729) % 4999) as f64 / 4999.0;
                m.accumulate(x, y, 0.01 * (k % 13) as f64, &mut direct);
                b.add(x, y, 0.01 * (k % 13) as f64);
            }
            b.spread_into(&mut binned);
            for (a, c) in direct.force_n().iter().zip(binned.force_n()) {
                assert!((a - c).abs() < 1e-9, "{model}: {a} vs {c}");
            }
        }
    }

    #[test]
    fn the_go1_defaults_are_valid() {
        for model in TaxelModel::ALL {
            let checked =
                TactileModel::new(SensorLayout::go1_back(), ModelConfig::with_model(model))
                    .unwrap();
            assert_eq!(
                checked.footprint_m(),
                TactileModel::go1(model).footprint_m()
            );
        }
    }

    #[test]
    fn bad_configs_are_rejected() {
        let l = SensorLayout::go1_back();
        let cfg = ModelConfig {
            expanded_size_x_m: -1.0,
            ..ModelConfig::default()
        };
        assert!(TactileModel::new(l.clone(), cfg).is_err());
        let cfg = ModelConfig {
            threshold_n: f64::NAN,
            ..ModelConfig::default()
        };
        assert!(TactileModel::new(l, cfg).is_err());
        let mut m = TactileModel::go1(TaxelModel::Expanded);
        let mut f = m.zero_forces();
        assert!(
            m.forces_from_contacts(&[point(f64::NAN, 0.0, 1.0)], &mut f)
                .is_err()
        );
        let mut wrong = TaxelForces::zeros(2, 2);
        assert!(m.forces_from_contacts(&[], &mut wrong).is_err());
    }
}
