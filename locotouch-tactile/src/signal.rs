//! The signal chain between taxel forces and what the policy sees: per-taxel threshold
//! offsets, random flips, 40 Hz sample-and-hold and a latency drawn per episode.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TactileError, non_negative, positive, probability};
use crate::layout::{TaxelForces, TaxelMap};

/// Parameters of the sensor signal chain. Every random draw is seeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SignalChainConfig {
    /// Contact threshold, N: a taxel reads 1 when its force exceeds threshold + offset.
    /// Default 0.05.
    pub threshold_n: f64,
    /// Half width of the uniform per-taxel threshold offset, N, drawn once per sensor (at
    /// construction) and kept for its lifetime. Default 0.01.
    pub threshold_offset_n: f64,
    /// Probability per taxel per reading that a true contact reads 0. Default 0.005.
    pub flip_off_prob: f64,
    /// Probability per taxel per reading that a non-contact reads 1. Default 0.005.
    pub flip_on_prob: f64,
    /// Sampling rate of the sensor, Hz: between readings the output holds. Default 40.
    pub sample_rate_hz: f64,
    /// Smallest latency, s, drawn uniformly per episode. Default 0.025.
    pub latency_min_s: f64,
    /// Largest latency, s. Default 0.05 (the paper's distillation range 0.025-0.05 s; its
    /// measured sensor latency is 0.02-0.04 s).
    pub latency_max_s: f64,
}

impl Default for SignalChainConfig {
    fn default() -> Self {
        Self {
            threshold_n: 0.05,
            threshold_offset_n: 0.01,
            flip_off_prob: 0.005,
            flip_on_prob: 0.005,
            sample_rate_hz: 40.0,
            latency_min_s: 0.025,
            latency_max_s: 0.05,
        }
    }
}

impl SignalChainConfig {
    /// A noise-free chain: no offsets, no flips, no latency, sampled at `sample_rate_hz`.
    pub fn noise_free(sample_rate_hz: f64) -> Self {
        Self {
            threshold_offset_n: 0.0,
            flip_off_prob: 0.0,
            flip_on_prob: 0.0,
            sample_rate_hz,
            latency_min_s: 0.0,
            latency_max_s: 0.0,
            ..Self::default()
        }
    }

    /// Checks every field.
    pub fn validated(self) -> Result<Self> {
        non_negative("threshold_n", self.threshold_n)?;
        non_negative("threshold_offset_n", self.threshold_offset_n)?;
        probability("flip_off_prob", self.flip_off_prob)?;
        probability("flip_on_prob", self.flip_on_prob)?;
        positive("sample_rate_hz", self.sample_rate_hz)?;
        non_negative("latency_min_s", self.latency_min_s)?;
        non_negative("latency_max_s", self.latency_max_s)?;
        if self.latency_max_s < self.latency_min_s {
            return Err(TactileError::InvalidParameter {
                name: "latency_max_s",
                value: self.latency_max_s,
                reason: "must be >= latency_min_s",
            });
        }
        Ok(self)
    }
}

/// A simulated sensor read-out: feed it the taxel forces at every simulation step, read the
/// delayed, noisy binary map the policy would see.
///
/// Time is given by the caller (`time_s`, seconds since any origin, non-decreasing within an
/// episode). Readings are taken at `t0, t0 + 1/rate, ...` from the episode start `t0`; each
/// reading thresholds the forces with the per-taxel offsets and applies the flips. The output
/// at time `t` is the latest reading taken at or before `t - latency`; until the first reading
/// is that old, the output is the episode's first reading (as a real buffer filled at reset).
///
/// No allocation happens after construction.
#[derive(Debug, Clone)]
pub struct SignalChain {
    config: SignalChainConfig,
    rng: ChaCha8Rng,
    offsets_n: Vec<f64>,
    latency_s: f64,
    period_s: f64,
    episode_start_s: f64,
    next_reading: u64,
    /// Ring of (reading time, map); `len` valid entries ending at `head`.
    ring_time_s: Vec<f64>,
    ring_map: Vec<TaxelMap>,
    head: usize,
    len: usize,
    output: TaxelMap,
    scratch: TaxelMap,
}

impl SignalChain {
    /// A chain for a `rows x cols` sensor. The per-taxel threshold offsets are drawn here, from
    /// `seed`; the first episode starts at time 0 with a latency drawn from the same stream.
    pub fn new(config: SignalChainConfig, rows: usize, cols: usize, seed: u64) -> Result<Self> {
        let config = config.validated()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = rows * cols;
        let w = config.threshold_offset_n;
        let offsets_n = (0..n)
            .map(|_| {
                if w > 0.0 {
                    rng.random_range(-w..=w)
                } else {
                    0.0
                }
            })
            .collect();
        let period_s = 1.0 / config.sample_rate_hz;
        // Enough slots for every reading younger than the largest latency, plus the current one.
        let slots = (config.latency_max_s / period_s).ceil() as usize + 2;
        let mut chain = Self {
            rng,
            offsets_n,
            latency_s: 0.0,
            period_s,
            episode_start_s: 0.0,
            next_reading: 0,
            ring_time_s: vec![0.0; slots],
            ring_map: vec![TaxelMap::zeros(rows, cols); slots],
            head: 0,
            len: 0,
            output: TaxelMap::zeros(rows, cols),
            scratch: TaxelMap::zeros(rows, cols),
            config,
        };
        chain.reset(0.0);
        Ok(chain)
    }

    /// Starts an episode at `time_s`: draws a new latency and forgets all readings.
    /// The threshold offsets stay (they belong to the sensor, not the episode).
    pub fn reset(&mut self, time_s: f64) {
        let (lo, hi) = (self.config.latency_min_s, self.config.latency_max_s);
        self.latency_s = if hi > lo {
            self.rng.random_range(lo..=hi)
        } else {
            lo
        };
        self.episode_start_s = time_s;
        self.next_reading = 0;
        self.head = 0;
        self.len = 0;
        self.output.bits_mut().fill(false);
    }

    /// This episode's latency, s.
    pub fn latency_s(&self) -> f64 {
        self.latency_s
    }

    /// The per-taxel threshold offsets, N.
    pub fn threshold_offsets_n(&self) -> &[f64] {
        &self.offsets_n
    }

    /// The configuration.
    pub fn config(&self) -> &SignalChainConfig {
        &self.config
    }

    /// Whether [`SignalChain::step`] at `time_s` takes a reading (so the caller computes the
    /// taxel forces only when they are read: 40 Hz, not at every physics step).
    pub fn reading_due(&self, time_s: f64) -> bool {
        const EPS: f64 = 1e-9;
        self.episode_start_s + self.next_reading as f64 * self.period_s <= time_s + EPS
    }

    /// Feeds the forces present at `time_s`, takes every reading that is due, and returns the
    /// map the policy sees at `time_s`.
    pub fn step(&mut self, time_s: f64, forces: &TaxelForces) -> Result<&TaxelMap> {
        if forces.force_n().len() != self.offsets_n.len() {
            return Err(TactileError::SizeMismatch {
                what: "taxel forces",
                expected: self.offsets_n.len(),
                got: forces.force_n().len(),
            });
        }
        if !time_s.is_finite() {
            return Err(TactileError::InvalidParameter {
                name: "time_s",
                value: time_s,
                reason: "must be finite",
            });
        }
        const EPS: f64 = 1e-9;
        let mut due = self.episode_start_s + self.next_reading as f64 * self.period_s;
        // Readings missed between two calls all see the current forces; only the latest matters.
        if due <= time_s + EPS {
            let missed = ((time_s + EPS - due) / self.period_s).floor() as u64;
            self.next_reading += missed;
            due = self.episode_start_s + self.next_reading as f64 * self.period_s;
            self.take_reading(due, forces);
            self.next_reading += 1;
        }
        // Output: the latest reading at or before time_s - latency; else the first one.
        let cutoff = time_s - self.latency_s + EPS;
        let slots = self.ring_time_s.len();
        let mut chosen = None;
        for back in 0..self.len {
            let i = (self.head + slots - back) % slots;
            if self.ring_time_s[i] <= cutoff {
                chosen = Some(i);
                break;
            }
        }
        let idx = chosen.unwrap_or((self.head + slots + 1 - self.len) % slots);
        if self.len > 0 {
            self.output.copy_from(&self.ring_map[idx]);
        }
        Ok(&self.output)
    }

    /// The map the policy currently sees (the result of the last [`SignalChain::step`]).
    pub fn output(&self) -> &TaxelMap {
        &self.output
    }

    fn take_reading(&mut self, time_s: f64, forces: &TaxelForces) {
        let (p_off, p_on) = (self.config.flip_off_prob, self.config.flip_on_prob);
        let thr = self.config.threshold_n;
        for ((bit, &f), &off) in self
            .scratch
            .bits_mut()
            .iter_mut()
            .zip(forces.force_n())
            .zip(&self.offsets_n)
        {
            let contact = f > thr + off;
            let u: f64 = if p_off > 0.0 || p_on > 0.0 {
                self.rng.random()
            } else {
                1.0
            };
            *bit = if contact { u >= p_off } else { u < p_on };
        }
        let slots = self.ring_time_s.len();
        self.head = if self.len == 0 {
            0
        } else {
            (self.head + 1) % slots
        };
        self.len = (self.len + 1).min(slots);
        self.ring_time_s[self.head] = time_s;
        self.ring_map[self.head].copy_from(&self.scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn forces_with(active: &[usize], n: usize) -> TaxelForces {
        let mut f = TaxelForces::zeros(1, n);
        for &i in active {
            f.force_n_mut()[i] = 1.0;
        }
        f
    }

    #[test]
    fn holds_at_40_hz_and_delays_by_the_latency() {
        let cfg = SignalChainConfig {
            latency_min_s: 0.03,
            latency_max_s: 0.03,
            ..SignalChainConfig::noise_free(40.0)
        };
        let mut chain = SignalChain::new(cfg, 1, 2, 7).unwrap();
        let off = forces_with(&[], 2);
        let on = forces_with(&[0], 2);
        // Physics at 200 Hz: contact appears at t = 0.01 s.
        let mut first_seen = None;
        for step in 0..40 {
            let t = step as f64 * 0.005;
            let f = if t >= 0.01 { &on } else { &off };
            let out = chain.step(t, f).unwrap().get0(0, 0);
            if out && first_seen.is_none() {
                first_seen = Some(t);
            }
        }
        // Readings at 0, 0.025, 0.05 s: the first that sees contact is at 0.025; it is
        // visible 0.03 s later, at 0.055 -> the first step at or after it, 0.055 s.
        let t = first_seen.unwrap();
        assert!((t - 0.055).abs() < 1e-9, "first seen at {t}");
    }

    #[test]
    fn same_seed_same_stream() {
        let run = |seed| {
            let mut chain = SignalChain::new(SignalChainConfig::default(), 17, 13, seed).unwrap();
            let f = TaxelForces::zeros(17, 13);
            let mut all = Vec::new();
            for k in 0..200 {
                all.push(chain.step(k as f64 * 0.02, &f).unwrap().to_bit_string());
            }
            (chain.latency_s(), all)
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    #[test]
    fn latency_is_drawn_in_range_per_episode() {
        let mut chain = SignalChain::new(SignalChainConfig::default(), 1, 1, 1).unwrap();
        let mut seen = Vec::new();
        for e in 0..200 {
            chain.reset(e as f64 * 10.0);
            let l = chain.latency_s();
            assert!((0.025..=0.05).contains(&l));
            seen.push(l);
        }
        let mean = seen.iter().sum::<f64>() / seen.len() as f64;
        assert!((mean - 0.0375).abs() < 0.002, "mean latency {mean}");
    }

    #[test]
    fn bad_configs_are_rejected() {
        let bad = SignalChainConfig {
            flip_on_prob: 1.5,
            ..Default::default()
        };
        assert!(SignalChain::new(bad, 1, 1, 0).is_err());
        let bad = SignalChainConfig {
            latency_min_s: 0.1,
            latency_max_s: 0.05,
            ..Default::default()
        };
        assert!(SignalChain::new(bad, 1, 1, 0).is_err());
        let bad = SignalChainConfig {
            sample_rate_hz: 0.0,
            ..Default::default()
        };
        assert!(SignalChain::new(bad, 1, 1, 0).is_err());
    }
}
