//! Scoring and fitting sensor-tier candidates: the two-rate flip likelihood and a profile fit
//! of each effect over its parameter grid, ranked on the fit split and checked on held-out data.

use locotouch_tactile::TaxelMap;

use super::sensor::{SensorEffect, SensorModel, SensorRenderer, WorldTrace, gap};
use crate::error::{EnvError, Result};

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
    /// Counts the pairs of two equally long series of equally sized maps.
    pub fn of(sim: &[TaxelMap], measured: &[TaxelMap]) -> Result<Self> {
        if sim.len() != measured.len() {
            return Err(EnvError::Size {
                what: "map series",
                expected: sim.len(),
                got: measured.len(),
            });
        }
        let mut a = Self::default();
        for (s, m) in sim.iter().zip(measured) {
            if s.bits().len() != m.bits().len() {
                return Err(EnvError::Size {
                    what: "map",
                    expected: s.bits().len(),
                    got: m.bits().len(),
                });
            }
            for (x, y) in s.bits().iter().zip(m.bits()) {
                match (x, y) {
                    (false, false) => a.n00 += 1,
                    (false, true) => a.n01 += 1,
                    (true, false) => a.n10 += 1,
                    (true, true) => a.n11 += 1,
                }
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

/// The parameter grid of every sensor candidate the fit tries, for a `rows x cols` sensor
/// recorded at `rate_hz`: latency up to 8 frames in quarter frames, footprints from 0.6 to 1.8
/// times the baseline's, every row and column dead, scan skews up to 0.4 frames per row.
pub fn sensor_candidates(
    base: &SensorModel,
    rows: usize,
    cols: usize,
    rate_hz: f64,
) -> Vec<SensorEffect> {
    let frame = 1.0 / rate_hz;
    let mut c = Vec::new();
    for k in 1..=32 {
        c.push(SensorEffect::Latency {
            seconds: 0.25 * frame * k as f64,
        });
    }
    for k in 0..=12 {
        let s = 0.6 + 0.1 * k as f64;
        if (s - 1.0).abs() > 1e-9 {
            c.push(SensorEffect::ContactSpread {
                footprint_x_m: base.footprint_x_m * s,
                footprint_y_m: base.footprint_y_m * s,
            });
        }
    }
    c.extend((1..=rows).map(|row| SensorEffect::DeadRow { row }));
    c.extend((1..=cols).map(|column| SensorEffect::DeadColumn { column }));
    for k in 1..=8 {
        c.push(SensorEffect::RowScanSkew {
            seconds_per_row: 0.05 * frame * k as f64,
        });
    }
    c
}

/// One candidate's fit: its best parameters and what it buys.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateFit {
    /// The effect at its best parameters on the fit split.
    pub effect: SensorEffect,
    /// Likelihood ratio statistic against the current model on the fit split, 2 (l_k - l_0).
    pub lr: f64,
    /// Gap on the fit split with the effect added.
    pub fit_gap: f64,
    /// Gap on the held-out split with the effect added.
    pub holdout_gap: f64,
}

/// Noise-free maps of `trace` under `model`.
pub fn render(model: &SensorModel, trace: &WorldTrace) -> Result<Vec<TaxelMap>> {
    SensorRenderer::new(model.clone())?.render_noise_free(trace)
}

/// Fits every candidate effect of `candidates` on top of `model`: for each effect kind the
/// parameter value with the highest likelihood on the fit split, then its gaps on both
/// splits. Sorted by likelihood ratio, best first.
pub fn fit_candidates(
    model: &SensorModel,
    candidates: &[SensorEffect],
    fit: (&WorldTrace, &[TaxelMap]),
    holdout: (&WorldTrace, &[TaxelMap]),
) -> Result<Vec<CandidateFit>> {
    let l0 = Agreement::of(&render(model, fit.0)?, fit.1)?.log_likelihood();
    let mut best: Vec<(SensorEffect, f64, f64)> = Vec::new();
    for e in candidates {
        let sim = render(&model.with(e), fit.0)?;
        let a = Agreement::of(&sim, fit.1)?;
        let l = a.log_likelihood();
        match best.iter_mut().find(|(b, _, _)| b.name() == e.name()) {
            Some(slot) if slot.1 >= l => {}
            Some(slot) => *slot = (*e, l, gap(&sim, fit.1)?),
            None => best.push((*e, l, gap(&sim, fit.1)?)),
        }
    }
    let mut out = Vec::with_capacity(best.len());
    for (effect, l, fit_gap) in best {
        let holdout_gap = gap(&render(&model.with(&effect), holdout.0)?, holdout.1)?;
        out.push(CandidateFit {
            effect,
            lr: 2.0 * (l - l0),
            fit_gap,
            holdout_gap,
        });
    }
    out.sort_by(|a, b| b.lr.total_cmp(&a.lr));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::sensor::{generate_measured, scripted_trace};
    use super::*;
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
        let l_truth = Agreement::of(&render(&truth, &trace).unwrap(), &data)
            .unwrap()
            .log_likelihood();
        let l_base = Agreement::of(&render(&SensorModel::baseline(), &trace).unwrap(), &data)
            .unwrap()
            .log_likelihood();
        assert!(l_truth > l_base + 10.0, "{l_truth} vs {l_base}");
    }

    #[test]
    fn a_hidden_latency_and_a_hidden_dead_row_come_out_on_top_with_their_parameters() {
        let base = SensorModel::baseline();
        let candidates = sensor_candidates(&base, 17, 13, 100.0);
        for (hidden, check) in [
            (
                SensorEffect::Latency { seconds: 0.03 },
                Box::new(
                    |e: &SensorEffect| matches!(e, SensorEffect::Latency { seconds } if (seconds - 0.03).abs() <= 0.0026),
                ) as Box<dyn Fn(&SensorEffect) -> bool>,
            ),
            (
                SensorEffect::DeadRow { row: 7 },
                Box::new(|e: &SensorEffect| matches!(e, SensorEffect::DeadRow { row: 7 })),
            ),
        ] {
            let truth = base.with(&hidden);
            let fit = measured(&truth, 2);
            let hold = measured(&truth, 3);
            let fits =
                fit_candidates(&base, &candidates, (&fit.0, &fit.1), (&hold.0, &hold.1)).unwrap();
            assert!(
                check(&fits[0].effect),
                "hidden {hidden:?}, ranked {:?}",
                fits[0]
            );
            let before = gap(&render(&base, &hold.0).unwrap(), &hold.1).unwrap();
            assert!(
                fits[0].holdout_gap < before,
                "held-out gap {} not below {before}",
                fits[0].holdout_gap
            );
        }
    }
}
