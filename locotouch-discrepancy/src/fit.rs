//! The two-rate flip likelihood of binary maps.

use locotouch_tactile::TaxelMap;

use crate::error::{DiscrepancyError, Result};

/// Counts of (simulated, measured) reading pairs over a series of maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Agreement {
    /// Simulated 0, measured 0.
    pub n00: u64,
    /// Simulated 0, measured 1.
    pub n01: u64,
    /// Simulated 1, measured 0.
    pub n10: u64,
    /// Simulated 1, measured 1.
    pub n11: u64,
}

impl Agreement {
    /// Adds the counts of `other`.
    pub fn add(&mut self, other: &Self) {
        self.n00 += other.n00;
        self.n01 += other.n01;
        self.n10 += other.n10;
        self.n11 += other.n11;
    }

    /// Counts the pair (`sim`, `measured`) once.
    pub fn count(&mut self, sim: bool, measured: bool) {
        match (sim, measured) {
            (false, false) => self.n00 += 1,
            (false, true) => self.n01 += 1,
            (true, false) => self.n10 += 1,
            (true, true) => self.n11 += 1,
        }
    }

    /// Removes one count of the pair (`sim`, `measured`).
    pub fn uncount(&mut self, sim: bool, measured: bool) {
        let n = match (sim, measured) {
            (false, false) => &mut self.n00,
            (false, true) => &mut self.n01,
            (true, false) => &mut self.n10,
            (true, true) => &mut self.n11,
        };
        *n = n.saturating_sub(1);
    }

    /// Counts the pairs of two equally long series of equally sized maps.
    pub fn of(sim: &[TaxelMap], measured: &[TaxelMap]) -> Result<Self> {
        if sim.len() != measured.len() {
            return Err(DiscrepancyError::Size {
                what: "map series",
                expected: sim.len(),
                got: measured.len(),
            });
        }
        let mut a = Self::default();
        for (s, m) in sim.iter().zip(measured) {
            if s.bits().len() != m.bits().len() {
                return Err(DiscrepancyError::Size {
                    what: "map",
                    expected: s.bits().len(),
                    got: m.bits().len(),
                });
            }
            for (x, y) in s.bits().iter().zip(m.bits()) {
                a.count(*x, *y);
            }
        }
        Ok(a)
    }

    /// The maximised log-likelihood of the measured readings given the simulated ones under a
    /// two-rate flip channel: P(1 | sim 0) = a, P(0 | sim 1) = b, both at their maximum
    /// likelihood estimates.
    pub fn log_likelihood(&self) -> f64 {
        fn part(k: u64, n: u64) -> f64 {
            // k ln(k/n) + (n-k) ln(1-k/n), with 0 ln 0 = 0.
            let (k, n) = (k as f64, n as f64);
            let t = |x: f64| if x > 0.0 { x * (x / n).ln() } else { 0.0 };
            if n == 0.0 { 0.0 } else { t(k) + t(n - k) }
        }
        part(self.n01, self.n00 + self.n01) + part(self.n10, self.n10 + self.n11)
    }

    /// Fraction of readings that disagree.
    pub fn disagreement(&self) -> f64 {
        let n = self.n00 + self.n01 + self.n10 + self.n11;
        if n == 0 {
            0.0
        } else {
            (self.n01 + self.n10) as f64 / n as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::sensor::{
        SensorEffect, SensorModel, SensorRenderer, WorldTrace, generate_measured, scripted_trace,
    };
    use super::*;

    fn render(model: &SensorModel, trace: &WorldTrace) -> Vec<TaxelMap> {
        SensorRenderer::new(model.clone())
            .unwrap()
            .render_noise_free(trace)
            .unwrap()
    }
    use locotouch_tactile::ObjectShape;

    fn measured(truth: &SensorModel, seed: u64) -> (WorldTrace, Vec<TaxelMap>) {
        let shape = ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        let trace = scripted_trace(shape, 1.0, 3.0, 100.0, seed).unwrap();
        let frames = generate_measured(truth, &trace, seed + 100).unwrap();
        (trace, frames.into_iter().map(|f| f.taxels).collect())
    }

    #[test]
    fn the_likelihood_prefers_the_model_that_made_the_data() {
        let truth = SensorModel::baseline().with(&SensorEffect::Latency { seconds: 0.03 });
        let (trace, data) = measured(&truth, 1);
        let l_truth = Agreement::of(&render(&truth, &trace), &data)
            .unwrap()
            .log_likelihood();
        let l_base = Agreement::of(&render(&SensorModel::baseline(), &trace), &data)
            .unwrap()
            .log_likelihood();
        assert!(l_truth > l_base + 10.0, "{l_truth} vs {l_base}");
    }
}
