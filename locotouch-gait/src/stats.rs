//! Gait statistics of a rollout: how symmetric the trot is and how fast it steps.
//!
//! The paper's symmetry study compares the air times of consecutive diagonal-pair swings: in a
//! symmetric trot the swing of (FR, RL) lasts as long as the swing of (FL, RR) that follows
//! it. [`GaitRecorder`] watches one robot's [`FootTimers`] at any rate (each touchdown carries
//! its swing's duration at the timers' resolution) and pools, into [`GaitStatistics`]:
//! - the duration of every diagonal-pair swing (both feet of a pair touching down within
//!   [`PAIR_TOLERANCE_S`] of each other; the pair's duration is the mean of its two feet's air
//!   times),
//! - the ratio `t_k / t_(k-1)` of every swing to the swing before it when that one was the other
//!   pair's (1 for a symmetric trot),
//! - how often the next swing is the other pair's (alternation; 1 for a trot),
//! - the stepping frequency: one over the mean time between consecutive touchdowns of a foot.
//!
//! ```
//! use locotouch_gait::{FootTimers, GaitRecorder, GaitStatistics};
//!
//! // A trot: FR+RL swing 0.2 s, then FL+RR swing 0.25 s, at 200 Hz for 4 s.
//! let (mut timers, mut rec, mut stats) = (FootTimers::new(), GaitRecorder::new(), GaitStatistics::default());
//! let dt = 0.005;
//! for k in 0..800 {
//!     let t = (k as f64 * dt) % 0.45;
//!     let a_swing = t < 0.2;
//!     timers.advance([!a_swing, a_swing, a_swing, !a_swing], dt);
//!     rec.observe(&timers, dt, &mut stats);
//! }
//! let s = stats.summary();
//! assert!(s.alternation_share > 0.99);
//! // Each ratio is 0.25 / 0.2 or 0.2 / 0.25.
//! assert!((s.mean_abs_log_ratio - (1.25f64).ln()).abs() < 0.05);
//! assert!((s.stepping_hz - 1.0 / 0.45).abs() < 0.1);
//! ```

use serde::{Deserialize, Serialize};

use crate::legs::Leg;
use crate::reward::FootTimers;

/// Most time between the two touchdowns of one diagonal-pair swing, s.
pub const PAIR_TOLERANCE_S: f64 = 0.06;

/// Watches one robot's foot timers; [`GaitRecorder::reset`] at every episode start.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GaitRecorder {
    t_s: f64,
    was_in_contact: [bool; 4],
    /// The first observation after a reset only reads the state.
    primed: bool,
    /// Touchdowns per foot seen since the last reset (the first ends the drop-in).
    touchdowns: [u32; 4],
    /// Time of each foot's last touchdown.
    last_touchdown_s: [f64; 4],
    /// Per pair: the first foot's touchdown (time, air time) awaiting its partner.
    pending: [Option<(usize, f64, f64)>; 2],
    /// The last completed pair swing: (pair, duration).
    last_swing: Option<(usize, f64)>,
}

/// Pooled statistics of any number of robots and episodes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GaitStatistics {
    /// Duration of every diagonal-pair swing, s.
    pub pair_swing_s: Vec<f64>,
    /// Swings and their summed durations per pair ((FR, RL), (FL, RR)), s.
    pub per_pair: [(usize, f64); 2],
    /// `t_k / t_(k-1)` for each swing that followed the other pair's.
    pub consecutive_ratio: Vec<f64>,
    /// Swings that followed a swing of the same pair.
    pub repeats: usize,
    /// Touchdowns counted (all feet, the drop-in landing excluded).
    pub touchdowns: usize,
    /// Step periods counted (time between consecutive touchdowns of one foot).
    pub step_periods: usize,
    /// Their sum, s.
    pub step_period_sum_s: f64,
    /// Robot-seconds observed.
    pub observed_s: f64,
}

/// The figures of a [`GaitStatistics`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaitSummary {
    /// Diagonal-pair swings.
    pub swings: usize,
    /// Mean pair swing duration, s.
    pub mean_swing_s: f64,
    /// Mean swing duration of (FR, RL) and of (FL, RR), s.
    pub pair_mean_swing_s: [f64; 2],
    /// Share of consecutive swings that alternate between the pairs.
    pub alternation_share: f64,
    /// Median of the consecutive ratios.
    pub median_ratio: f64,
    /// Mean `|ln ratio|` (0 for a symmetric trot).
    pub mean_abs_log_ratio: f64,
    /// Share of the ratios within [1/1.2, 1.2].
    pub within_20_percent: f64,
    /// One over the mean time between consecutive touchdowns of a foot, Hz.
    pub stepping_hz: f64,
}

impl GaitRecorder {
    /// A recorder of a robot just reset.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the episode in progress (unfinished swings are dropped).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Reads the timers after `dt_s` more seconds and adds what finished to `stats`.
    pub fn observe(&mut self, timers: &FootTimers, dt_s: f64, stats: &mut GaitStatistics) {
        self.t_s += dt_s;
        let contact = timers.in_contact();
        if !self.primed {
            self.primed = true;
            self.was_in_contact = contact;
            return;
        }
        stats.observed_s += dt_s;
        let air = timers.last_air_s();
        for f in 0..4 {
            if contact[f] && !self.was_in_contact[f] {
                self.touchdowns[f] += 1;
                // The first touchdown after a reset ends the drop-in, not a swing.
                if self.touchdowns[f] > 2 {
                    stats.step_periods += 1;
                    stats.step_period_sum_s += self.t_s - self.last_touchdown_s[f];
                }
                self.last_touchdown_s[f] = self.t_s;
                if self.touchdowns[f] > 1 {
                    stats.touchdowns += 1;
                    self.touchdown(f, air[f], stats);
                }
            }
        }
        self.was_in_contact = contact;
    }

    fn touchdown(&mut self, foot: usize, air_s: f64, stats: &mut GaitStatistics) {
        let Some(pair) = Leg::DIAGONAL_PAIRS
            .iter()
            .position(|(a, b)| a.index() == foot || b.index() == foot)
        else {
            return;
        };
        match self.pending[pair] {
            Some((other, t0, air0))
                if other != foot && self.t_s - t0 <= PAIR_TOLERANCE_S + 1e-9 =>
            {
                self.pending[pair] = None;
                let duration = 0.5 * (air0 + air_s);
                stats.pair_swing_s.push(duration);
                stats.per_pair[pair].0 += 1;
                stats.per_pair[pair].1 += duration;
                match self.last_swing {
                    Some((p, prev)) if p != pair && prev > 0.0 => {
                        stats.consecutive_ratio.push(duration / prev);
                    }
                    Some((p, _)) if p == pair => stats.repeats += 1,
                    _ => {}
                }
                self.last_swing = Some((pair, duration));
            }
            // The partner never came in time (or the same foot landed again): start over.
            _ => self.pending[pair] = Some((foot, self.t_s, air_s)),
        }
    }
}

impl GaitStatistics {
    /// Adds another pool.
    pub fn merge(&mut self, other: &Self) {
        self.pair_swing_s.extend_from_slice(&other.pair_swing_s);
        self.consecutive_ratio
            .extend_from_slice(&other.consecutive_ratio);
        for (a, b) in self.per_pair.iter_mut().zip(&other.per_pair) {
            a.0 += b.0;
            a.1 += b.1;
        }
        self.repeats += other.repeats;
        self.touchdowns += other.touchdowns;
        self.step_periods += other.step_periods;
        self.step_period_sum_s += other.step_period_sum_s;
        self.observed_s += other.observed_s;
    }

    /// The summary figures (NaN where nothing was seen).
    pub fn summary(&self) -> GaitSummary {
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let mut sorted = self.consecutive_ratio.clone();
        sorted.sort_by(f64::total_cmp);
        let median = if sorted.is_empty() {
            f64::NAN
        } else {
            sorted[sorted.len() / 2]
        };
        let logs: Vec<f64> = self
            .consecutive_ratio
            .iter()
            .map(|r| r.ln().abs())
            .collect();
        let within = if logs.is_empty() {
            f64::NAN
        } else {
            logs.iter().filter(|l| **l <= 1.2f64.ln() + 1e-12).count() as f64 / logs.len() as f64
        };
        let pairs = self.consecutive_ratio.len() + self.repeats;
        GaitSummary {
            swings: self.pair_swing_s.len(),
            mean_swing_s: mean(&self.pair_swing_s),
            pair_mean_swing_s: self.per_pair.map(
                |(n, sum)| {
                    if n == 0 { f64::NAN } else { sum / n as f64 }
                },
            ),
            alternation_share: if pairs == 0 {
                f64::NAN
            } else {
                self.consecutive_ratio.len() as f64 / pairs as f64
            },
            median_ratio: median,
            mean_abs_log_ratio: mean(&logs),
            within_20_percent: within,
            stepping_hz: if self.step_periods > 0 {
                self.step_periods as f64 / self.step_period_sum_s
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(pattern: impl Fn(f64) -> [bool; 4], seconds: f64) -> GaitStatistics {
        let (mut timers, mut rec, mut stats) = (
            FootTimers::new(),
            GaitRecorder::new(),
            GaitStatistics::default(),
        );
        let dt = 0.005;
        for k in 0..(seconds / dt) as usize {
            timers.advance(pattern(k as f64 * dt), dt);
            // Observed at the policy rate (every 4th physics step), as in an evaluation.
            if k % 4 == 3 {
                rec.observe(&timers, 4.0 * dt, &mut stats);
            }
        }
        stats
    }

    #[test]
    fn a_symmetric_trot_has_ratios_of_one_and_its_frequency() {
        let s = run(
            |t| {
                let a = (t % 0.4) < 0.2;
                [!a, a, a, !a]
            },
            6.0,
        )
        .summary();
        assert!(s.swings > 20);
        assert!((s.median_ratio - 1.0).abs() < 0.03, "{s:?}");
        assert!(s.within_20_percent > 0.99);
        assert!((s.mean_swing_s - 0.2).abs() < 0.01);
        assert!((s.stepping_hz - 2.5).abs() < 0.1, "{s:?}");
        assert!(s.alternation_share > 0.99);
    }

    #[test]
    fn a_limping_trot_shows_in_the_ratios_and_standing_shows_nothing() {
        // (FR, RL) swing 0.1 s, (FL, RR) 0.3 s.
        let s = run(
            |t| {
                let p = t % 0.4;
                let a = p < 0.1;
                let b = (0.1..0.4).contains(&p);
                [!a, !b, !b, !a]
            },
            6.0,
        )
        .summary();
        assert!(s.within_20_percent < 0.01, "{s:?}");
        assert!((s.mean_abs_log_ratio - 3f64.ln()).abs() < 0.1, "{s:?}");
        let still = run(|_| [true; 4], 3.0).summary();
        assert_eq!(still.swings, 0);
        assert!(still.median_ratio.is_nan());
        assert_eq!(still.stepping_hz, 0.0);
    }

    #[test]
    fn pacing_legs_are_not_counted_as_pair_swings() {
        // Lateral pairs swing together (a pace): FR+RR, then FL+RL.
        let s = run(
            |t| {
                let a = (t % 0.4) < 0.2;
                [!a, a, !a, a]
            },
            4.0,
        )
        .summary();
        assert_eq!(s.swings, 0, "{s:?}");
        assert!(s.stepping_hz > 2.0);
    }
}
