//! Where the taxels are: the grid, its pitch and the sensor plane, as data.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TactileError, finite, positive};

/// Geometry of a rectangular taxel grid in the robot base (trunk) frame.
///
/// Taxel (r, c), 1-based, has its centre at
/// `x = first_center_x_m - row_pitch_m * (r - 1)`,
/// `y = first_center_y_m - col_pitch_m * (c - 1)`, `z = plane_z_m`:
/// row 1 is the front (+x), column 1 the robot's left (+y). Taxels are indexed
/// row-major: index `(r - 1) * cols + (c - 1)`.
///
/// The default is the LocoTouch Go1 back skin ([`SensorLayout::go1_back`]). Any other
/// grid (the authors' 34-row variant, another robot's skin) is a different value of this
/// struct, not different code.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorLayout {
    /// Number of rows along the body x axis. Default 17.
    pub rows: usize,
    /// Number of columns along the body y axis. Default 13.
    pub cols: usize,
    /// x of the row-1 centres in the base frame, m. Default 0.1144.
    pub first_center_x_m: f64,
    /// y of the column-1 centres in the base frame, m. Default 0.0768.
    pub first_center_y_m: f64,
    /// Distance between neighbouring row centres (towards -x), m. Default 0.0143.
    pub row_pitch_m: f64,
    /// Distance between neighbouring column centres (towards -y), m. Default 0.0128.
    pub col_pitch_m: f64,
    /// Height of the sensing surface in the base frame, m. Default 0.093.
    pub plane_z_m: f64,
    /// Physical taxel size along x (the electrode intersection), m. Default 0.0113.
    pub taxel_size_x_m: f64,
    /// Physical taxel size along y, m. Default 0.0105.
    pub taxel_size_y_m: f64,
}

impl Default for SensorLayout {
    fn default() -> Self {
        Self::go1_back()
    }
}

impl SensorLayout {
    /// The LocoTouch back skin: 17 x 13 taxels, 14.3 x 12.8 mm pitch, 11.3 x 10.5 mm taxels,
    /// on the plane z = 0.093 m (250 x 180 mm coverage).
    pub fn go1_back() -> Self {
        Self {
            rows: 17,
            cols: 13,
            first_center_x_m: 0.1144,
            first_center_y_m: 0.0768,
            row_pitch_m: 0.0143,
            col_pitch_m: 0.0128,
            plane_z_m: 0.093,
            taxel_size_x_m: 0.0113,
            taxel_size_y_m: 0.0105,
        }
    }

    /// Checks every field; returns the layout unchanged when it is usable.
    pub fn validated(self) -> Result<Self> {
        if self.rows == 0 || self.cols == 0 {
            return Err(TactileError::InvalidParameter {
                name: "rows/cols",
                value: (self.rows.min(self.cols)) as f64,
                reason: "the grid needs at least one row and one column",
            });
        }
        finite("first_center_x_m", self.first_center_x_m)?;
        finite("first_center_y_m", self.first_center_y_m)?;
        finite("plane_z_m", self.plane_z_m)?;
        positive("row_pitch_m", self.row_pitch_m)?;
        positive("col_pitch_m", self.col_pitch_m)?;
        positive("taxel_size_x_m", self.taxel_size_x_m)?;
        positive("taxel_size_y_m", self.taxel_size_y_m)?;
        Ok(self)
    }

    /// Number of taxels, `rows * cols`.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// True for a layout without taxels (never for a validated one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// x of the centres of 0-based row `row0`, m.
    #[inline]
    pub fn row_center_x_m(&self, row0: usize) -> f64 {
        self.first_center_x_m - self.row_pitch_m * row0 as f64
    }

    /// y of the centres of 0-based column `col0`, m.
    #[inline]
    pub fn col_center_y_m(&self, col0: usize) -> f64 {
        self.first_center_y_m - self.col_pitch_m * col0 as f64
    }

    /// Centre of taxel (row, col), **1-based**, in the base frame, m.
    pub fn center_in_base(&self, row: usize, col: usize) -> Result<[f64; 3]> {
        let index = self.index(row, col)?;
        let (r0, c0) = (index / self.cols, index % self.cols);
        Ok([
            self.row_center_x_m(r0),
            self.col_center_y_m(c0),
            self.plane_z_m,
        ])
    }

    /// Row-major index of taxel (row, col), **1-based**.
    pub fn index(&self, row: usize, col: usize) -> Result<usize> {
        if row == 0 || col == 0 || row > self.rows || col > self.cols {
            return Err(TactileError::TaxelOutOfRange {
                row,
                col,
                rows: self.rows,
                cols: self.cols,
            });
        }
        Ok((row - 1) * self.cols + (col - 1))
    }
}

/// A binary contact map over a layout, row-major (row 1 first, column 1 first).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TaxelMap {
    rows: usize,
    cols: usize,
    bits: Vec<bool>,
}

impl TaxelMap {
    /// An all-zero map of `rows x cols`.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            bits: vec![false; rows * cols],
        }
    }

    /// An all-zero map of the layout's size.
    pub fn for_layout(layout: &SensorLayout) -> Self {
        Self::zeros(layout.rows, layout.cols)
    }

    /// The centre of the active taxels in the base frame (x, y), m: where a carried object
    /// rests on the skin. `None` without contact or when the map is not the layout's size.
    pub fn contact_centroid_in_base(&self, layout: &SensorLayout) -> Option<[f64; 2]> {
        if self.rows != layout.rows || self.cols != layout.cols {
            return None;
        }
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for (i, _) in self.bits.iter().enumerate().filter(|(_, b)| **b) {
            sx += layout.row_center_x_m(i / self.cols);
            sy += layout.col_center_y_m(i % self.cols);
            n += 1;
        }
        (n > 0).then(|| [sx / n as f64, sy / n as f64])
    }

    /// Builds a map from row-major bits.
    pub fn from_bits(rows: usize, cols: usize, bits: Vec<bool>) -> Result<Self> {
        if bits.len() != rows * cols {
            return Err(TactileError::SizeMismatch {
                what: "taxel map bits",
                expected: rows * cols,
                got: bits.len(),
            });
        }
        Ok(Self { rows, cols, bits })
    }

    /// Parses `rows * cols` characters `0`/`1`, row-major (the recording format's string).
    pub fn from_bit_string(rows: usize, cols: usize, text: &str) -> Result<Self> {
        let mut bits = Vec::with_capacity(rows * cols);
        for ch in text.chars() {
            match ch {
                '0' => bits.push(false),
                '1' => bits.push(true),
                _ => {
                    return Err(TactileError::InvalidParameter {
                        name: "taxel string character",
                        value: ch as u32 as f64,
                        reason: "only '0' and '1' are allowed",
                    });
                }
            }
        }
        Self::from_bits(rows, cols, bits)
    }

    /// The map as `rows * cols` characters `0`/`1`, row-major.
    pub fn to_bit_string(&self) -> String {
        self.bits
            .iter()
            .map(|&b| if b { '1' } else { '0' })
            .collect()
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row-major bits.
    pub fn bits(&self) -> &[bool] {
        &self.bits
    }

    /// Mutable row-major bits.
    pub fn bits_mut(&mut self) -> &mut [bool] {
        &mut self.bits
    }

    /// The bit of taxel (row0, col0), **0-based**; false outside the grid.
    pub fn get0(&self, row0: usize, col0: usize) -> bool {
        row0 < self.rows && col0 < self.cols && self.bits[row0 * self.cols + col0]
    }

    /// Number of active taxels.
    pub fn count_active(&self) -> usize {
        self.bits.iter().filter(|&&b| b).count()
    }

    /// Number of taxels where `self` and `other` differ (maps of the same size).
    pub fn hamming(&self, other: &TaxelMap) -> Result<usize> {
        if self.bits.len() != other.bits.len() {
            return Err(TactileError::SizeMismatch {
                what: "taxel maps compared",
                expected: self.bits.len(),
                got: other.bits.len(),
            });
        }
        Ok(self
            .bits
            .iter()
            .zip(&other.bits)
            .filter(|(a, b)| a != b)
            .count())
    }

    /// Writes the map into `out` as `f32` 0/1 values, `channels` times (the policy's
    /// `(2, 17, 13)` tactile input uses two identical channels).
    pub fn write_f32(&self, channels: usize, out: &mut [f32]) -> Result<()> {
        let n = self.bits.len();
        if out.len() != channels * n {
            return Err(TactileError::SizeMismatch {
                what: "tactile f32 output",
                expected: channels * n,
                got: out.len(),
            });
        }
        for chunk in out.chunks_exact_mut(n) {
            for (o, &b) in chunk.iter_mut().zip(&self.bits) {
                *o = if b { 1.0 } else { 0.0 };
            }
        }
        Ok(())
    }

    /// Copies `other` into `self` without allocating (same size).
    pub fn copy_from(&mut self, other: &TaxelMap) {
        self.bits.copy_from_slice(&other.bits);
    }
}

impl std::fmt::Display for TaxelMap {
    /// `rows` lines of `cols` characters `0`/`1`, row 1 first, each ending in a newline.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for row in self.bits.chunks(self.cols.max(1)) {
            for &b in row {
                f.write_str(if b { "1" } else { "0" })?;
            }
            f.write_str("\n")?;
        }
        Ok(())
    }
}

/// Normal force on every taxel, N, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaxelForces {
    rows: usize,
    cols: usize,
    force_n: Vec<f64>,
}

impl TaxelForces {
    /// All-zero forces over `rows x cols`.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            force_n: vec![0.0; rows * cols],
        }
    }

    /// All-zero forces of the layout's size.
    pub fn for_layout(layout: &SensorLayout) -> Self {
        Self::zeros(layout.rows, layout.cols)
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row-major normal forces, N.
    pub fn force_n(&self) -> &[f64] {
        &self.force_n
    }

    /// Mutable row-major normal forces, N.
    pub fn force_n_mut(&mut self) -> &mut [f64] {
        &mut self.force_n
    }

    /// Sets every force to zero.
    pub fn clear(&mut self) {
        self.force_n.fill(0.0);
    }

    /// Leaks `fraction` of each row's and column's largest force into its taxels (a
    /// row-column readout's crosstalk; see [`add_crosstalk`]).
    pub fn add_crosstalk(&mut self, fraction: f64) {
        add_crosstalk(&mut self.force_n, self.rows, self.cols, fraction);
    }

    /// Sum of all taxel forces, N.
    pub fn total_n(&self) -> f64 {
        self.force_n.iter().sum()
    }

    /// Thresholds the forces: a taxel is active when its force exceeds `threshold_n`.
    pub fn threshold_into(&self, threshold_n: f64, out: &mut TaxelMap) {
        for (b, &f) in out.bits.iter_mut().zip(&self.force_n) {
            *b = f > threshold_n;
        }
    }
}

/// Matrix-wiring crosstalk on row-major forces: each taxel gains `fraction` of the largest force
/// in its row or column (the larger of the two). Shared by the replay and `TransportEnv`.
pub fn add_crosstalk(f: &mut [f64], rows: usize, cols: usize, fraction: f64) {
    if fraction == 0.0 || f.len() != rows * cols {
        return;
    }
    let row_max: Vec<f64> = f
        .chunks(cols)
        .map(|row| row.iter().copied().fold(0.0, f64::max))
        .collect();
    let col_max: Vec<f64> = (0..cols)
        .map(|c| (0..rows).map(|r| f[r * cols + c]).fold(0.0, f64::max))
        .collect();
    for r in 0..rows {
        for c in 0..cols {
            f[r * cols + c] += fraction * row_max[r].max(col_max[c]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn go1_corners_match_the_authors_urdf() {
        let l = SensorLayout::go1_back();
        let c = l.center_in_base(1, 1).unwrap();
        assert_eq!(c, [0.1144, 0.0768, 0.093]);
        let c = l.center_in_base(17, 13).unwrap();
        assert!((c[0] + 0.1144).abs() < 1e-12 && (c[1] + 0.0768).abs() < 1e-12);
        assert_eq!(l.index(2, 1).unwrap(), 13);
        assert!(l.index(0, 1).is_err());
        assert!(l.index(18, 1).is_err());
    }

    #[test]
    fn the_contact_centroid_is_where_the_active_taxels_are() {
        let l = SensorLayout::go1_back();
        let mut m = TaxelMap::for_layout(&l);
        assert_eq!(m.contact_centroid_in_base(&l), None);
        // A line across the back on row 3 (x = 0.1144 - 2 pitches), columns 2..=12.
        for c in 1..12 {
            m.bits_mut()[2 * l.cols + c] = true;
        }
        let [x, y] = m.contact_centroid_in_base(&l).unwrap();
        assert!((x - (0.1144 - 2.0 * 0.0143)).abs() < 1e-12, "{x}");
        assert!(y.abs() < 1e-12, "{y}");
        assert_eq!(TaxelMap::zeros(2, 3).contact_centroid_in_base(&l), None);
    }

    #[test]
    fn bit_strings_round_trip() {
        let mut m = TaxelMap::zeros(2, 3);
        m.bits_mut()[4] = true;
        let s = m.to_bit_string();
        assert_eq!(s, "000010");
        assert_eq!(TaxelMap::from_bit_string(2, 3, &s).unwrap(), m);
        assert!(TaxelMap::from_bit_string(2, 3, "00001").is_err());
        assert!(TaxelMap::from_bit_string(2, 3, "00001x").is_err());
        assert_eq!(m.to_string(), "000\n010\n");
    }
}
