//! Calibrating the expanded footprint from a sliding-ball trace (the paper's appendix).
//!
//! A ball is pressed on the skin and slid along one row or one column while motion capture
//! tracks it. Where the footprints of two neighbouring taxels overlap, both read 1. With
//! footprint `F` and pitch `P`, neighbours overlap over `F - P`, so the mean width of the
//! regions in which two neighbours are both active gives `F = P + mean overlap`.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TactileError, positive};

/// One sample of a calibration slide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlideSample {
    /// The ball's tracked position along the slide, m (any origin, any direction).
    pub position_m: f64,
    /// Activation of the taxels of the target row or column, in grid order.
    pub active: Vec<bool>,
}

/// The result of [`estimate_footprint`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FootprintEstimate {
    /// Mean width of the regions where two neighbours are both active, m.
    pub mean_overlap_m: f64,
    /// The footprint it implies along the slide, `pitch + mean overlap`, m.
    pub footprint_m: f64,
    /// Number of complete overlap regions averaged.
    pub regions: usize,
}

/// Estimates the footprint along the slide direction from a trace; `pitch_m` is the taxel
/// pitch along that direction (0.0128 m along a row, 0.0143 m along a column of the Go1 skin).
///
/// Samples may come in any order; they are sorted by position. A region's width is the number
/// of samples in which both neighbours read 1 times the local sample spacing; regions that
/// touch either end of the trace are incomplete and left out.
pub fn estimate_footprint(samples: &[SlideSample], pitch_m: f64) -> Result<FootprintEstimate> {
    positive("pitch_m", pitch_m)?;
    if samples.len() < 3 {
        return Err(TactileError::Calibration(
            "a trace needs at least 3 samples",
        ));
    }
    let n = samples[0].active.len();
    if n < 2 {
        return Err(TactileError::Calibration(
            "the target line needs at least 2 taxels",
        ));
    }
    if samples.iter().any(|s| s.active.len() != n) {
        return Err(TactileError::Calibration(
            "samples disagree on the number of taxels",
        ));
    }
    if samples.iter().any(|s| !s.position_m.is_finite()) {
        return Err(TactileError::Calibration("a sample position is not finite"));
    }
    let mut order: Vec<usize> = (0..samples.len()).collect();
    order.sort_by(|&a, &b| samples[a].position_m.total_cmp(&samples[b].position_m));
    let pos = |i: usize| samples[order[i]].position_m;
    let both = |i: usize, j: usize| samples[order[i]].active[j] && samples[order[i]].active[j + 1];

    // Each neighbour pair overlaps over one interval. Its width is the number of samples in
    // which both read 1 times the local sample spacing: robust to tracking noise, which
    // reorders samples near the interval's edges and would split a run-based estimate.
    let (mut total, mut regions) = (0.0, 0usize);
    let last = order.len() - 1;
    for j in 0..n - 1 {
        let inside: Vec<usize> = (0..order.len()).filter(|&i| both(i, j)).collect();
        let (Some(&first), Some(&end)) = (inside.first(), inside.last()) else {
            continue;
        };
        if first == 0 || end == last {
            continue; // touches an end of the trace: incomplete
        }
        let w = (inside.len() / 2).max(3);
        let (lo, hi) = (first.saturating_sub(w), (end + w).min(last));
        let spacing = (pos(hi) - pos(lo)) / (hi - lo) as f64;
        total += inside.len() as f64 * spacing;
        regions += 1;
    }
    if regions == 0 {
        return Err(TactileError::Calibration(
            "no complete region where two neighbours are both active",
        ));
    }
    let mean_overlap_m = total / regions as f64;
    Ok(FootprintEstimate {
        mean_overlap_m,
        footprint_m: pitch_m + mean_overlap_m,
        regions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_trace_gives_the_exact_overlap() {
        // Two taxels at 0 and 10 mm with 14 mm footprints overlap over [3, 7] mm.
        let samples: Vec<SlideSample> = (0..=100)
            .map(|k| {
                let p = k as f64 * 0.0001; // 0 .. 10 mm in 0.1 mm steps
                SlideSample {
                    position_m: p,
                    active: vec![p <= 0.007, p >= 0.003],
                }
            })
            .collect();
        let est = estimate_footprint(&samples, 0.010).unwrap();
        assert_eq!(est.regions, 1);
        // Within one sample step (0.1 mm) of the truth.
        assert!(
            (est.mean_overlap_m - 0.004).abs() <= 1.01e-4,
            "{}",
            est.mean_overlap_m
        );
        assert!((est.footprint_m - 0.014).abs() <= 1.01e-4);
    }

    #[test]
    fn unusable_traces_are_errors() {
        assert!(estimate_footprint(&[], 0.01).is_err());
        let s = SlideSample {
            position_m: 0.0,
            active: vec![false, false],
        };
        assert!(estimate_footprint(&[s.clone(), s.clone(), s], 0.01).is_err());
    }
}
