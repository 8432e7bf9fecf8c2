//! Telling timing effects apart, and the block bootstrap of held-out gains.
//!
//! A latency and a row scan skew both delay the rows where the object lies, and on the
//! readings of a contact a few rows wide they fit almost equally well: a skew of `s` delays
//! row `r` by `(r - 1) s`, about a latency of `(r - 1) s` at the contact's mean row. What only
//! one of them predicts is how the delay varies with the row: flat for a latency, rising for
//! a skew. [`row_delay_profile`] measures it: every row's own best delay (each row's readings
//! scored alone at every delay of a grid), a weighted line through them, and the line's slope
//! with a block-bootstrap standard error (time blocks resampled: the readings of one frame and
//! of neighbouring frames are not independent).

use locotouch_tactile::TaxelMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::fit::Agreement;
use super::sensor::{ForceTimeline, SensorModel, SensorRenderer, WorldTrace};
use crate::error::Result;

/// The delay each row of the skin calls for, and the line through those delays: a row scan
/// skew's signature is a slope, a latency's a flat line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RowDelayProfile {
    /// Best delay of each row (1-based order: index 0 is row 1), s; `None` where the row saw
    /// too little contact to say (its likelihood varies by less than the chi^2(1) 0.1 % point
    /// over the delays tried).
    pub delay_s: Vec<Option<f64>>,
    /// Block-bootstrap standard error of each row's delay, s.
    pub delay_se_s: Vec<Option<f64>>,
    /// The weighted least-squares line through the rows' delays: the delay at row 1, s.
    pub intercept_s: f64,
    /// Its slope, s per row (0 for a latency; a row scan skew's `seconds_per_row`).
    pub slope_s_per_row: f64,
    /// Standard error of the slope, s per row: the larger of the block bootstrap's and the
    /// one the rows' scatter about the line gives (rows with biases of their own).
    pub slope_se_s_per_row: f64,
    /// The single delay that fits every row best together (a latency), s.
    pub common_delay_s: f64,
    /// Block-bootstrap standard error of that delay, s.
    pub common_delay_se_s: f64,
    /// Rows with information.
    pub rows_used: usize,
}

impl RowDelayProfile {
    /// The slope over its standard error (0 when it has none).
    pub fn slope_z(&self) -> f64 {
        if self.slope_se_s_per_row > 0.0 {
            self.slope_s_per_row / self.slope_se_s_per_row
        } else {
            0.0
        }
    }

    /// Whether the rows' delays rise with the row beyond what the bootstrap allows by chance
    /// (`z` standard errors), over at least three informative rows.
    pub fn rises(&self, z: f64) -> bool {
        self.rows_used >= 3 && self.slope_z() > z
    }
}

/// Index of the time block of each frame (`block_s` long, from the trace's first frame).
pub(crate) fn block_ids(t_s: &[f64], block_s: f64) -> Vec<usize> {
    let t0 = t_s.first().copied().unwrap_or(0.0);
    t_s.iter()
        .map(|t| ((t - t0) / block_s).floor().max(0.0) as usize)
        .collect()
}

/// The parabola's vertex through the three grid points around `i` (grid step `h`), clamped to
/// the neighbours.
pub(crate) fn vertex(values: &[f64], grid: &[f64], i: usize) -> f64 {
    if i == 0 || i + 1 >= values.len() {
        return grid[i];
    }
    let (a, b, c) = (values[i - 1], values[i], values[i + 1]);
    let den = a - 2.0 * b + c;
    if den >= 0.0 {
        return grid[i];
    }
    let h = grid[i + 1] - grid[i];
    grid[i] + (0.5 * (a - c) / den).clamp(-1.0, 1.0) * h
}

/// Index of the largest value (the first of equals).
pub(crate) fn argmax(values: &[f64]) -> usize {
    let mut best = 0;
    for (i, v) in values.iter().enumerate() {
        if *v > values[best] {
            best = i;
        }
    }
    best
}

/// Weighted least-squares line `y = a + b x`: (a, b); `None` with fewer than two distinct x.
fn wls(points: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    let sw: f64 = points.iter().map(|p| p.2).sum();
    if points.len() < 2 || sw <= 0.0 {
        return None;
    }
    let mx = points.iter().map(|p| p.2 * p.0).sum::<f64>() / sw;
    let my = points.iter().map(|p| p.2 * p.1).sum::<f64>() / sw;
    let sxx: f64 = points.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
    if sxx <= 1e-12 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| p.2 * (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// The per-row delay profile of `measured` under `model` (its own latency and skew ignored;
/// every other stage kept), from `timeline` (this model's footprint, reaching `max_delay_s`
/// before the first frame). Delays `0, step_s, ..` up to `max_delay_s` are rendered as pure
/// latencies and each row's readings on `frames` scored alone; `replicates` block-bootstrap
/// resamplings of the blocks in `block_of` give the standard errors.
#[allow(clippy::too_many_arguments)] // one call site; each is a part of the measurement
pub(crate) fn row_delay_profile(
    model: &SensorModel,
    timeline: &ForceTimeline,
    trace: &WorldTrace,
    measured: &[TaxelMap],
    frames: &[usize],
    block_of: &[usize],
    max_delay_s: f64,
    step_s: f64,
    replicates: usize,
    seed: u64,
) -> Result<RowDelayProfile> {
    let rows = measured.first().map_or(0, TaxelMap::rows);
    let cols = measured.first().map_or(0, TaxelMap::cols);
    let n_delays = (max_delay_s / step_s).floor() as usize + 1;
    let grid: Vec<f64> = (0..n_delays).map(|j| j as f64 * step_s).collect();
    // Blocks of the frames scored, renumbered 0..
    let mut ids: Vec<usize> = frames.iter().map(|&k| block_of[k]).collect();
    ids.sort_unstable();
    ids.dedup();
    let n_blocks = ids.len();
    let block_index = |k: usize| ids.binary_search(&block_of[k]).unwrap_or(0);
    // counts[delay][row][block]
    let counts = grid
        .par_iter()
        .map(|&d| {
            let mut m = model.clone();
            m.latency_s = d;
            m.row_scan_skew_s_per_row = 0.0;
            let maps = SensorRenderer::new(m)?.render_noise_free_with(trace, timeline)?;
            let mut c = vec![vec![Agreement::default(); n_blocks]; rows];
            for &k in frames {
                let b = block_index(k);
                let (s, y) = (maps[k].bits(), measured[k].bits());
                for (r, row) in c.iter_mut().enumerate() {
                    for t in r * cols..(r + 1) * cols {
                        row[b].count(s[t], y[t]);
                    }
                }
            }
            Ok(c)
        })
        .collect::<Result<Vec<_>>>()?;
    // Per-row likelihood at each delay for a set of block weights (counts per block).
    let profile = |weights: &[u64]| -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut per_row = vec![vec![0.0; n_delays]; rows];
        let mut all = vec![0.0; n_delays];
        for (j, cd) in counts.iter().enumerate() {
            let mut total = Agreement::default();
            for (r, row) in cd.iter().enumerate() {
                let mut a = Agreement::default();
                for (b, w) in weights.iter().enumerate() {
                    for _ in 0..*w {
                        a.add(&row[b]);
                    }
                }
                total.add(&a);
                per_row[r][j] = a.log_likelihood();
            }
            all[j] = total.log_likelihood();
        }
        (per_row, all)
    };
    let ones = vec![1u64; n_blocks];
    let (ll, ll_all) = profile(&ones);
    let informative: Vec<bool> = ll
        .iter()
        .map(|v| {
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            2.0 * (hi - lo) > super::diagnose::CHI2_1_P001
        })
        .collect();
    let best = |v: &[f64]| vertex(v, &grid, argmax(v));
    let delays: Vec<Option<f64>> = ll
        .iter()
        .zip(&informative)
        .map(|(v, &inf)| inf.then(|| best(v)))
        .collect();
    // Bootstrap: blocks resampled with replacement.
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0de1_a7ed);
    let draws: Vec<Vec<u64>> = (0..replicates)
        .map(|_| {
            let mut w = vec![0u64; n_blocks];
            for _ in 0..n_blocks {
                w[rng.random_range(0..n_blocks.max(1))] += 1;
            }
            w
        })
        .collect();
    let replicates_out: Vec<(Vec<Option<f64>>, f64)> = draws
        .par_iter()
        .map(|w| {
            let (ll, all) = profile(w);
            let per_row = ll
                .iter()
                .zip(&informative)
                .map(|(v, &inf)| inf.then(|| best(v)))
                .collect();
            (per_row, best(&all))
        })
        .collect();
    let (replicate_delays, common): (Vec<Vec<Option<f64>>>, Vec<f64>) =
        replicates_out.into_iter().unzip();
    let sd = |xs: &[f64]| -> f64 {
        if xs.len() < 2 {
            return 0.0;
        }
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
    };
    let delay_se: Vec<Option<f64>> = (0..rows)
        .map(|r| {
            delays[r].map(|_| {
                let xs: Vec<f64> = replicate_delays.iter().filter_map(|d| d[r]).collect();
                sd(&xs)
            })
        })
        .collect();
    // Weights: the inverse variance, floored at a quarter of the grid step (a row whose
    // delay never moved in the bootstrap is not infinitely sure).
    let floor = (0.25 * step_s).powi(2);
    let weight: Vec<f64> = delay_se
        .iter()
        .map(|se| se.map_or(0.0, |s| 1.0 / (s * s).max(floor)))
        .collect();
    let line = |d: &[Option<f64>]| -> Option<(f64, f64)> {
        let pts: Vec<(f64, f64, f64)> = d
            .iter()
            .enumerate()
            .filter_map(|(r, x)| x.map(|x| (r as f64, x, weight[r])))
            .collect();
        wls(&pts)
    };
    let rows_used = delays.iter().filter(|d| d.is_some()).count();
    let (intercept, slope) = line(&delays).unwrap_or((best(&ll_all), 0.0));
    let slopes: Vec<f64> = replicate_delays
        .iter()
        .filter_map(|d| line(d).map(|l| l.1))
        .collect();
    // The rows scatter about the line by more than their sampling error where each row has a
    // bias of its own (taxels with thresholds of their own, a contact edge of another form):
    // the slope's error from that scatter (the weighted residuals' reduced chi^2, where the
    // chi^2 is beyond its 99 % point), and the larger of it and the bootstrap's is the
    // slope's error.
    let pts: Vec<(f64, f64, f64)> = delays
        .iter()
        .enumerate()
        .filter_map(|(r, x)| x.map(|x| (r as f64, x, weight[r])))
        .collect();
    let scatter_se = if pts.len() >= 3 {
        let sw: f64 = pts.iter().map(|p| p.2).sum();
        let mx = pts.iter().map(|p| p.2 * p.0).sum::<f64>() / sw.max(1e-300);
        let sxx: f64 = pts.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
        let chi2: f64 = pts
            .iter()
            .map(|p| p.2 * (p.1 - intercept - slope * p.0).powi(2))
            .sum();
        let dof = (pts.len() - 2) as f64;
        // Only scatter beyond chance (the chi^2 99 % point, Wilson-Hilferty) counts: with a
        // handful of rows the reduced chi^2 of sampling noise alone often reaches 2.
        let h = 2.0 / (9.0 * dof);
        let chi2_99 = dof * (1.0 - h + 2.326 * h.sqrt()).powi(3);
        if sxx > 0.0 && chi2 > chi2_99 {
            (chi2 / dof / sxx).sqrt()
        } else {
            0.0
        }
    } else {
        0.0
    };
    Ok(RowDelayProfile {
        delay_s: delays,
        delay_se_s: delay_se,
        intercept_s: intercept,
        slope_s_per_row: slope,
        slope_se_s_per_row: sd(&slopes).max(scatter_se),
        common_delay_s: best(&ll_all),
        common_delay_se_s: sd(&common),
        rows_used,
    })
}

/// A held-out gain with its block-bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct GainInterval {
    /// Mean per-frame gap difference (positive: the second model disagrees less).
    pub mean: f64,
    /// 5th percentile over block-bootstrap replicates.
    pub low: f64,
    /// 95th percentile.
    pub high: f64,
}

/// The held-out gain of `with` over `without` (per-frame gaps on the same frames) with a
/// block bootstrap over the frames' time blocks (`blocks`, one per frame): the interval that
/// the recording's own variation allows, correlated frames and all.
pub(crate) fn bootstrap_gain(
    without: &[f64],
    with: &[f64],
    blocks: &[usize],
    replicates: usize,
    seed: u64,
) -> GainInterval {
    // Sum and count of the differences per block.
    let mut per: Vec<(usize, f64, f64)> = Vec::new();
    for ((a, b), &blk) in without.iter().zip(with).zip(blocks) {
        match per.last_mut() {
            Some(p) if p.0 == blk => {
                p.1 += a - b;
                p.2 += 1.0;
            }
            _ => per.push((blk, a - b, 1.0)),
        }
    }
    let total: f64 = per.iter().map(|p| p.2).sum();
    if per.is_empty() || total <= 0.0 {
        return GainInterval::default();
    }
    let mean = per.iter().map(|p| p.1).sum::<f64>() / total;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0b00_7570);
    let mut reps: Vec<f64> = (0..replicates.max(1))
        .map(|_| {
            let (mut s, mut n) = (0.0, 0.0);
            for _ in 0..per.len() {
                let p = &per[rng.random_range(0..per.len())];
                s += p.1;
                n += p.2;
            }
            if n > 0.0 { s / n } else { 0.0 }
        })
        .collect();
    reps.sort_by(f64::total_cmp);
    let at = |q: f64| reps[((reps.len() - 1) as f64 * q).round() as usize];
    GainInterval {
        mean,
        low: at(0.05),
        high: at(0.95),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weighted_line_recovers_a_slope_and_the_vertex_a_peak() {
        let pts: Vec<(f64, f64, f64)> = (0..6)
            .map(|r| (r as f64, 0.01 + 0.002 * r as f64, 1.0))
            .collect();
        let (a, b) = wls(&pts).unwrap();
        assert!((a - 0.01).abs() < 1e-12 && (b - 0.002).abs() < 1e-12);
        let grid: Vec<f64> = (0..5).map(|j| j as f64 * 0.1).collect();
        let v: Vec<f64> = grid.iter().map(|x| -(x - 0.23f64).powi(2)).collect();
        assert!((vertex(&v, &grid, argmax(&v)) - 0.23).abs() < 1e-9);
    }

    #[test]
    fn a_block_bootstrap_interval_covers_the_mean_and_widens_with_block_noise() {
        let blocks: Vec<usize> = (0..400).map(|k| k / 20).collect();
        let a = vec![0.02; 400];
        // Block-level noise: the gain differs by block.
        let b: Vec<f64> = (0..400)
            .map(|k| 0.019 - 0.002 * (((k / 20) % 3) as f64 - 1.0))
            .collect();
        let g = bootstrap_gain(&a, &b, &blocks, 400, 1);
        assert!(g.low <= g.mean && g.mean <= g.high, "{g:?}");
        assert!(g.high - g.low > 1e-4, "{g:?}");
        let flat = bootstrap_gain(&a, &vec![0.019; 400], &blocks, 400, 1);
        assert!((flat.high - flat.low).abs() < 1e-12 && (flat.mean - 0.001).abs() < 1e-12);
    }
}
