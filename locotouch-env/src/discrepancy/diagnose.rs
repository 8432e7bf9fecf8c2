//! The sensor-tier diagnosis: which effects the measured maps call for.
//!
//! Model selection over the candidate library, after the design in the project's reference:
//! 1. the recording is split into alternating time blocks, one half to fit, one held out;
//! 2. every candidate of the library is rendered on top of the current model and scored by the
//!    likelihood ratio of a two-rate flip channel on the fit half (each kind at its best grid
//!    value, refined locally for continuous parameters);
//! 3. the critical value is calibrated by parametric bootstrap from the current model (fresh
//!    flips on its own noise-free maps, every candidate refitted, the family-wise maximum);
//! 4. the best candidate is accepted only if it beats that critical value, is not at a bound of
//!    its grid, and lowers the held-out gap by more than twice its paired standard error;
//! 5. when nothing passes, the residual is tested for structure (per-taxel dispersion and
//!    frame-to-frame persistence against independent flips). Unstructured excess is a flip
//!    rate (`random_flips`); structured excess is reported as unexplained, with where it is and
//!    the closest partial match. A wrong effect is never claimed.

use locotouch_tactile::TaxelMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::fit::Agreement;
use super::sensor::{SensorEffect, SensorModel, SensorRenderer, WorldTrace};
use crate::error::{EnvError, Result};

/// The kinds of sensor effect the library offers (each with its parameter grid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EffectKind {
    /// [`SensorEffect::Latency`].
    Latency,
    /// [`SensorEffect::ContactSpread`].
    ContactSpread,
    /// [`SensorEffect::DeadRow`].
    DeadRow,
    /// [`SensorEffect::DeadColumn`].
    DeadColumn,
    /// [`SensorEffect::RowScanSkew`].
    RowScanSkew,
    /// [`SensorEffect::ThresholdScale`].
    ThresholdScale,
    /// [`SensorEffect::Crosstalk`].
    Crosstalk,
    /// [`SensorEffect::Hysteresis`].
    Hysteresis,
    /// [`SensorEffect::RandomFlips`] (decided from the residual, not by a grid).
    RandomFlips,
}

impl EffectKind {
    /// Every kind.
    pub const ALL: [EffectKind; 9] = [
        Self::Latency,
        Self::ContactSpread,
        Self::DeadRow,
        Self::DeadColumn,
        Self::RowScanSkew,
        Self::ThresholdScale,
        Self::Crosstalk,
        Self::Hysteresis,
        Self::RandomFlips,
    ];

    fn of(e: &SensorEffect) -> Self {
        match e {
            SensorEffect::Latency { .. } => Self::Latency,
            SensorEffect::ContactSpread { .. } => Self::ContactSpread,
            SensorEffect::DeadRow { .. } => Self::DeadRow,
            SensorEffect::DeadColumn { .. } => Self::DeadColumn,
            SensorEffect::RowScanSkew { .. } => Self::RowScanSkew,
            SensorEffect::ThresholdScale { .. } => Self::ThresholdScale,
            SensorEffect::Crosstalk { .. } => Self::Crosstalk,
            SensorEffect::Hysteresis { .. } => Self::Hysteresis,
            SensorEffect::RandomFlips { .. } => Self::RandomFlips,
        }
    }

    /// Whether the kind has one continuous parameter (refined around its best grid value).
    fn continuous(self) -> bool {
        !matches!(self, Self::DeadRow | Self::DeadColumn | Self::RandomFlips)
    }

    /// The effect with continuous parameter `x` (grid units of [`EffectKind::grid`]).
    fn at(self, x: f64, base: &SensorModel) -> Option<SensorEffect> {
        Some(match self {
            Self::Latency => SensorEffect::Latency { seconds: x },
            Self::ContactSpread => SensorEffect::ContactSpread {
                footprint_x_m: base.footprint_x_m * x,
                footprint_y_m: base.footprint_y_m * x,
            },
            Self::RowScanSkew => SensorEffect::RowScanSkew { seconds_per_row: x },
            Self::ThresholdScale => SensorEffect::ThresholdScale { factor: x },
            Self::Crosstalk => SensorEffect::Crosstalk { fraction: x },
            Self::Hysteresis => SensorEffect::Hysteresis { fraction: x },
            Self::DeadRow | Self::DeadColumn | Self::RandomFlips => return None,
        })
    }

    /// The grid of parameter values tried, for a `rows x cols` sensor at `rate_hz`, as
    /// (value, effect) pairs; continuous kinds in increasing value.
    fn grid(
        self,
        base: &SensorModel,
        rows: usize,
        cols: usize,
        rate_hz: f64,
    ) -> Vec<(f64, SensorEffect)> {
        let frame = 1.0 / rate_hz;
        let values: Vec<f64> = match self {
            // Up to 8 frames, in quarter frames.
            Self::Latency => (1..=32).map(|k| 0.25 * frame * f64::from(k)).collect(),
            // Footprints from 0.6 to 1.8 times the model's.
            Self::ContactSpread => (0..=12)
                .map(|k| 0.6 + 0.1 * f64::from(k))
                .filter(|s| (s - 1.0).abs() > 1e-9)
                .collect(),
            // Up to 0.4 frames per row (6.8 frames over the 17 rows).
            Self::RowScanSkew => (1..=8).map(|k| 0.05 * frame * f64::from(k)).collect(),
            Self::ThresholdScale => {
                [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.25, 1.5, 2.0, 3.0, 5.0, 8.0].to_vec()
            }
            Self::Crosstalk => [0.01, 0.02, 0.04, 0.08, 0.15, 0.3].to_vec(),
            Self::Hysteresis => [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8].to_vec(),
            Self::DeadRow => {
                return (1..=rows)
                    .map(|row| (row as f64, SensorEffect::DeadRow { row }))
                    .collect();
            }
            Self::DeadColumn => {
                return (1..=cols)
                    .map(|column| (column as f64, SensorEffect::DeadColumn { column }))
                    .collect();
            }
            Self::RandomFlips => return Vec::new(),
        };
        values
            .into_iter()
            .filter_map(|x| self.at(x, base).map(|e| (x, e)))
            .collect()
    }
}

/// Settings of the diagnosis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiagnosisConfig {
    /// The candidate library. Default: every [`EffectKind`].
    pub library: Vec<EffectKind>,
    /// Most effects added. Default 4.
    pub max_effects: usize,
    /// Bootstrap replicates for the critical value. Default 60.
    pub bootstrap: usize,
    /// Length of the alternating fit / held-out blocks, s. Default 1.0.
    pub block_s: f64,
    /// A residual-structure z score above this is structure. Default 5.
    pub structure_z: f64,
    /// Seed of the bootstrap and the noise-floor estimate.
    pub seed: u64,
}

impl Default for DiagnosisConfig {
    fn default() -> Self {
        Self {
            library: EffectKind::ALL.to_vec(),
            max_effects: 4,
            bootstrap: 60,
            block_s: 1.0,
            structure_z: 5.0,
            seed: 0,
        }
    }
}

/// One accepted effect and what it bought.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The effect as added.
    pub effect: SensorEffect,
    /// Its likelihood-ratio statistic on the fit half.
    pub lr: f64,
    /// The bootstrap critical value it beat.
    pub critical_lr: f64,
    /// Held-out gap before and after adding it.
    pub holdout_gap_before: f64,
    /// Held-out gap after adding it.
    pub holdout_gap_after: f64,
}

/// A candidate that was tried and not accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// The effect at its best parameters.
    pub effect: SensorEffect,
    /// Its likelihood-ratio statistic.
    pub lr: f64,
    /// Share of the held-out excess gap (over the noise floor) it removes, 0..1 (negative: it
    /// makes things worse).
    pub explains: f64,
    /// Why it was not accepted.
    pub reason: String,
}

/// Where the remaining disagreement is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Residual {
    /// Disagreement rate per row (1..=rows).
    pub per_row: Vec<f64>,
    /// Disagreement rate per column.
    pub per_column: Vec<f64>,
    /// Disagreement rate per taxel, row-major.
    pub per_taxel: Vec<f64>,
    /// Share of disagreements that are "measured on, model off".
    pub measured_on_share: f64,
    /// Gap per time block (start time s, gap).
    pub per_block: Vec<(f64, f64)>,
    /// Gap per object-speed bin (upper edge m/s, gap, frames).
    pub per_speed: Vec<(f64, f64, usize)>,
    /// Dispersion of the per-taxel counts against independent flips, z score.
    pub taxel_dispersion_z: f64,
    /// Frame-to-frame persistence of residuals against independent flips, z score.
    pub persistence_z: f64,
}

/// What the diagnosis found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// Held-out gap of the baseline: mean fraction of taxels that disagree per frame.
    pub gap_before: f64,
    /// Held-out gap of the final model.
    pub gap_after: f64,
    /// The same figure expected from the final model's sensor noise alone.
    pub noise_floor: f64,
    /// Standard deviation of that expectation over bootstrap replicates.
    pub noise_floor_sd: f64,
    /// The effects added, in order.
    pub effects: Vec<SensorEffect>,
    /// True when structured disagreement remains that no candidate explains.
    pub unexplained: bool,
    /// The accepted steps.
    pub steps: Vec<Step>,
    /// The best candidates that were not accepted at the last step, best first.
    pub rejected: Vec<Rejected>,
    /// Effects that passed the gates but, with the verdict unexplained, removed less than half
    /// of the excess present when they were added: partial matches, not named as found (and
    /// not in [`Diagnosis::model`]).
    pub partial: Vec<Step>,
    /// The residual of the final model (held-out half).
    pub residual_after: Residual,
    /// The residual of the baseline (held-out half).
    pub residual_before: Residual,
    /// The final model (what the simulator loads).
    pub model: SensorModel,
    /// One paragraph for people.
    pub verdict: String,
}

/// Flat reading-level data of one recording, split into halves.
struct Data<'a> {
    trace: &'a WorldTrace,
    measured: &'a [TaxelMap],
    fit_frames: Vec<usize>,
    holdout_frames: Vec<usize>,
    taxels: usize,
    cols: usize,
}

fn counts(sim: &[TaxelMap], measured: &[TaxelMap], frames: &[usize]) -> Agreement {
    let mut a = Agreement::default();
    for &k in frames {
        for (x, y) in sim[k].bits().iter().zip(measured[k].bits()) {
            a.count(*x, *y);
        }
    }
    a
}

/// Per-frame disagreement fractions over `frames`.
fn frame_gaps(sim: &[TaxelMap], measured: &[TaxelMap], frames: &[usize]) -> Vec<f64> {
    frames
        .iter()
        .map(|&k| {
            let bits = sim[k].bits();
            let d = bits
                .iter()
                .zip(measured[k].bits())
                .filter(|(a, b)| a != b)
                .count();
            d as f64 / bits.len().max(1) as f64
        })
        .collect()
}

/// Mean of `v` (0 when empty).
pub(super) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// A candidate rendered, with the readings where it differs from the current model.
struct Rendered {
    effect: SensorEffect,
    value: f64,
    maps: Vec<TaxelMap>,
    /// (frame, taxel, candidate bit) where the candidate differs from the current model on
    /// the fit half.
    diff: Vec<(usize, usize, bool)>,
    lr: f64,
}

fn render(model: &SensorModel, trace: &WorldTrace) -> Result<Vec<TaxelMap>> {
    SensorRenderer::new(model.clone())?.render_noise_free(trace)
}

impl Data<'_> {
    fn rendered(
        &self,
        model: &SensorModel,
        current: &[TaxelMap],
        l0: f64,
        effect: SensorEffect,
        value: f64,
    ) -> Result<Rendered> {
        let maps = render(&model.with(&effect), self.trace)?;
        let lr = 2.0 * (counts(&maps, self.measured, &self.fit_frames).log_likelihood() - l0);
        let mut diff = Vec::new();
        for &k in &self.fit_frames {
            for (t, (a, b)) in maps[k].bits().iter().zip(current[k].bits()).enumerate() {
                if a != b {
                    diff.push((k, t, *a));
                }
            }
        }
        Ok(Rendered {
            effect,
            value,
            maps,
            diff,
            lr,
        })
    }

    fn residual(&self, sim: &[TaxelMap], frames: &[usize], rate_hz: f64) -> Residual {
        let rows = self.taxels / self.cols;
        let mut per_taxel = vec![0.0; self.taxels];
        let mut measured_on = 0usize;
        let mut total = 0usize;
        let mut persist = 0usize;
        for (i, &k) in frames.iter().enumerate() {
            let prev = i.checked_sub(1).map(|j| frames[j]).filter(|&p| p + 1 == k);
            for (t, count) in per_taxel.iter_mut().enumerate() {
                let (s, m) = (sim[k].bits()[t], self.measured[k].bits()[t]);
                if s != m {
                    *count += 1.0;
                    total += 1;
                    if m {
                        measured_on += 1;
                    }
                    if let Some(p) = prev
                        && sim[p].bits()[t] != self.measured[p].bits()[t]
                    {
                        persist += 1;
                    }
                }
            }
        }
        let n = frames.len().max(1) as f64;
        let q = total as f64 / (n * self.taxels as f64);
        // Dispersion of per-taxel counts: under independent flips ~ chi^2 with taxels - 1 dof.
        let m = total as f64 / self.taxels as f64;
        let dispersion_z = if m > 0.0 {
            let x2: f64 = per_taxel.iter().map(|c| (c - m) * (c - m) / m).sum();
            let dof = (self.taxels - 1) as f64;
            (x2 - dof) / (2.0 * dof).sqrt()
        } else {
            0.0
        };
        // Persistence: a residual at the same taxel in consecutive frames, expected q^2 per
        // (pair of consecutive frames, taxel) under independence.
        let pairs = frames.windows(2).filter(|w| w[0] + 1 == w[1]).count() as f64;
        let expected = pairs * self.taxels as f64 * q * q;
        let persistence_z = if expected > 0.0 {
            (persist as f64 - expected) / expected.sqrt().max(1.0)
        } else {
            0.0
        };
        let per_row = (0..rows)
            .map(|r| {
                per_taxel[r * self.cols..(r + 1) * self.cols]
                    .iter()
                    .sum::<f64>()
                    / (n * self.cols as f64)
            })
            .collect();
        let per_column = (0..self.cols)
            .map(|c| {
                (0..rows).map(|r| per_taxel[r * self.cols + c]).sum::<f64>() / (n * rows as f64)
            })
            .collect();
        // Per time block and per object speed.
        let gaps = frame_gaps(sim, self.measured, frames);
        let mut blocks: Vec<(f64, Vec<f64>)> = Vec::new();
        for (g, &k) in gaps.iter().zip(frames) {
            let t0 = self.trace.t_s[k].floor();
            match blocks.last_mut() {
                Some((t, v)) if (*t - t0).abs() < 1e-9 => v.push(*g),
                _ => blocks.push((t0, vec![*g])),
            }
        }
        let edges = [0.02, 0.05, 0.1, 0.2, f64::INFINITY];
        let mut speed: Vec<(f64, Vec<f64>)> = edges.iter().map(|e| (*e, Vec::new())).collect();
        for (g, &k) in gaps.iter().zip(frames) {
            let v = if k > 0 {
                let a = self.trace.object_in_base[k - 1].translation.vector;
                let b = self.trace.object_in_base[k].translation.vector;
                (b - a).norm() * rate_hz
            } else {
                0.0
            };
            if let Some(bin) = speed.iter_mut().find(|(e, _)| v <= *e) {
                bin.1.push(*g);
            }
        }
        Residual {
            per_row,
            per_column,
            per_taxel: per_taxel.iter().map(|c| c / n).collect(),
            measured_on_share: if total > 0 {
                measured_on as f64 / total as f64
            } else {
                0.0
            },
            per_block: blocks.into_iter().map(|(t, v)| (t, mean(&v))).collect(),
            per_speed: speed
                .into_iter()
                .filter(|(_, v)| !v.is_empty())
                .map(|(e, v)| (e, mean(&v), v.len()))
                .collect(),
            taxel_dispersion_z: dispersion_z,
            persistence_z,
        }
    }
}

/// Diagnoses `measured` maps (one per frame of `trace`) against the `baseline` model.
pub fn diagnose(
    trace: &WorldTrace,
    measured: &[TaxelMap],
    rate_hz: f64,
    baseline: &SensorModel,
    config: &DiagnosisConfig,
) -> Result<Diagnosis> {
    if measured.len() != trace.len() {
        return Err(EnvError::Size {
            what: "measured maps",
            expected: trace.len(),
            got: measured.len(),
        });
    }
    if !(config.block_s > 0.0 && config.block_s.is_finite()) {
        return Err(EnvError::InvalidConfig {
            name: "block_s",
            value: config.block_s,
            reason: "must be > 0",
        });
    }
    let layout = locotouch_tactile::SensorLayout::go1_back();
    let (rows, cols) = (layout.rows, layout.cols);
    if let Some(m) = measured.iter().find(|m| m.bits().len() != rows * cols) {
        return Err(EnvError::Size {
            what: "measured map",
            expected: rows * cols,
            got: m.bits().len(),
        });
    }
    let t_start = trace.t_s.first().copied().unwrap_or(0.0);
    let (mut fit_frames, mut holdout_frames) = (Vec::new(), Vec::new());
    for (k, t) in trace.t_s.iter().enumerate() {
        if (((t - t_start) / config.block_s).floor() as i64) % 2 == 0 {
            fit_frames.push(k);
        } else {
            holdout_frames.push(k);
        }
    }
    if fit_frames.is_empty() || holdout_frames.is_empty() {
        return Err(EnvError::InvalidConfig {
            name: "recording length",
            value: trace.t_s.last().copied().unwrap_or(0.0) - t_start,
            reason: "needs at least two blocks (fit and held out)",
        });
    }
    let data = Data {
        trace,
        measured,
        fit_frames,
        holdout_frames,
        taxels: rows * cols,
        cols,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut model = baseline.clone().validated(rows, cols)?;
    let mut current = render(&model, trace)?;
    let base_maps = current.clone();
    let mut effects: Vec<SensorEffect> = Vec::new();
    let mut steps = Vec::new();
    let mut rejected = Vec::new();
    let mut unexplained = false;
    let library: Vec<EffectKind> = config.library.clone();

    for _ in 0..config.max_effects {
        let l0 = counts(&current, measured, &data.fit_frames).log_likelihood();
        let floor = noise_floor(&model, &current, &data, config.bootstrap.min(20), &mut rng);
        let gap_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        // Every candidate kind at its best grid value, refined.
        let mut best: Vec<Rendered> = Vec::new();
        let mut all: Vec<(EffectKind, Vec<Rendered>)> = Vec::new();
        for &kind in &library {
            if kind == EffectKind::RandomFlips
                || (kind.continuous() && effects.iter().any(|e| EffectKind::of(e) == kind))
            {
                continue;
            }
            // Candidates render in parallel; each is deterministic, so the thread count
            // changes nothing.
            let grid: Vec<(f64, SensorEffect)> = kind
                .grid(&model, rows, cols, rate_hz)
                .into_iter()
                .filter(|(_, e)| !effects.contains(e))
                .collect();
            let tried = grid
                .par_iter()
                .map(|(value, effect)| data.rendered(&model, &current, l0, *effect, *value))
                .collect::<Result<Vec<_>>>()?;
            all.push((kind, tried));
        }
        // The bootstrap critical value: the family-wise maximum LR over replicates drawn from
        // the current model (grid values only; refinement adds little).
        let critical =
            bootstrap_critical(&model, &current, &data, &all, config.bootstrap, &mut rng);
        for (kind, mut tried) in all {
            let Some(i) = (0..tried.len()).max_by(|&a, &b| tried[a].lr.total_cmp(&tried[b].lr))
            else {
                continue;
            };
            // The top of a grid is a bound; so is its bottom where the grid spans both sides
            // of the nominal value (a latency at the smallest step is just a small latency).
            let two_sided = matches!(kind, EffectKind::ContactSpread | EffectKind::ThresholdScale);
            let at_bound = kind.continuous() && (i + 1 == tried.len() || (two_sided && i == 0));
            let mut top = tried.swap_remove(i);
            if kind.continuous() && !at_bound {
                top = refine(kind, &model, &current, l0, &data, top, &tried)?;
            }
            if at_bound {
                top.value = f64::NAN; // marks "at a bound of its grid"
            }
            best.push(top);
        }
        best.sort_by(|a, b| b.lr.total_cmp(&a.lr));
        rejected.clear();
        let mut accepted = None;
        for cand in best {
            let gaps_new = frame_gaps(&cand.maps, measured, &data.holdout_frames);
            let gaps_old = frame_gaps(&current, measured, &data.holdout_frames);
            let diffs: Vec<f64> = gaps_old.iter().zip(&gaps_new).map(|(a, b)| a - b).collect();
            let gain = mean(&diffs);
            let se = sd(&diffs) / (diffs.len() as f64).sqrt();
            let excess = (gap_now - floor.0).max(1e-12);
            let explains = gain / excess;
            let reason = if cand.lr <= critical {
                Some(format!(
                    "likelihood ratio {:.1} below the bootstrap critical value {critical:.1}",
                    cand.lr
                ))
            } else if cand.value.is_nan() {
                Some("best value at a bound of the searched range".to_string())
            } else if gain <= (2.0 * se).max(0.05 * excess) {
                Some(format!(
                    "held-out gain {:.5} not above max(2 SE = {:.5}, 5 % of the excess)",
                    gain,
                    2.0 * se
                ))
            } else {
                None
            };
            match reason {
                None if accepted.is_none() => {
                    accepted = Some((cand, gain));
                }
                None => rejected.push(Rejected {
                    effect: cand.effect,
                    lr: cand.lr,
                    explains,
                    reason: "passed, but a stronger candidate was added first".into(),
                }),
                Some(reason) => rejected.push(Rejected {
                    effect: cand.effect,
                    lr: cand.lr,
                    explains,
                    reason,
                }),
            }
        }
        rejected.truncate(5);
        let Some((cand, _)) = accepted else {
            break;
        };
        let after = mean(&frame_gaps(&cand.maps, measured, &data.holdout_frames));
        steps.push(Step {
            effect: cand.effect,
            lr: cand.lr,
            critical_lr: critical,
            holdout_gap_before: gap_now,
            holdout_gap_after: after,
        });
        effects.push(cand.effect);
        // Joint refinement: every accepted continuous parameter again, with the others in
        // place, so that a parameter error of one effect is not absorbed by the next.
        let base_model = baseline.clone().validated(rows, cols)?;
        for i in 0..effects.len() {
            refine_accepted(&base_model, &mut effects, i, &data)?;
        }
        model = base_model.with_all(&effects);
        current = render(&model, trace)?;
        if let Some(last) = steps.last_mut() {
            last.effect = effects[effects.len() - 1];
            last.holdout_gap_after = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        }
    }

    // What is left: a flip rate, structure, or nothing.
    let mut residual_after = data.residual(&current, &data.holdout_frames, rate_hz);
    let mut floor = noise_floor(&model, &current, &data, config.bootstrap.min(30), &mut rng);
    let gap_after_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
    let se_gap = sd(&frame_gaps(&current, measured, &data.holdout_frames))
        / (data.holdout_frames.len() as f64).sqrt();
    let structured = residual_after.taxel_dispersion_z > config.structure_z
        || residual_after.persistence_z > config.structure_z;
    let excess = gap_after_now - floor.0;
    let significant = excess > 4.0 * se_gap.max(floor.1) && excess > 0.1 * floor.0;
    if significant && !structured {
        if library.contains(&EffectKind::RandomFlips) {
            // Unstructured excess: the flip rate. Estimate it on the fit half, over live taxels.
            let renderer = SensorRenderer::new(model.clone())?;
            let (mut flips, mut live) = (0usize, 0usize);
            for &k in &data.fit_frames {
                for (t, (a, b)) in current[k].bits().iter().zip(measured[k].bits()).enumerate() {
                    if !renderer.is_dead(t) {
                        live += 1;
                        flips += usize::from(a != b);
                    }
                }
            }
            let rate = flips as f64 / live.max(1) as f64;
            let effect = SensorEffect::RandomFlips { rate };
            let before = gap_after_now;
            model = model.with(&effect);
            effects.push(effect);
            floor = noise_floor(&model, &current, &data, config.bootstrap.min(30), &mut rng);
            steps.push(Step {
                effect,
                lr: f64::NAN,
                critical_lr: f64::NAN,
                holdout_gap_before: before,
                holdout_gap_after: before,
            });
        } else {
            unexplained = true;
        }
    } else if significant && structured {
        unexplained = true;
    }
    // With structure left unexplained, an accepted effect is named only if it removed at least
    // half of the excess present when it was added; the others are partial matches.
    let mut partial = Vec::new();
    let mut gap_after_now = gap_after_now;
    if unexplained {
        let keep: Vec<bool> = steps
            .iter()
            .map(|st| {
                let excess = st.holdout_gap_before - floor.0;
                st.lr.is_nan()
                    || (excess > 0.0
                        && (st.holdout_gap_before - st.holdout_gap_after) >= 0.5 * excess)
            })
            .collect();
        if keep.iter().any(|k| !k) {
            let (kept, dropped): (Vec<_>, Vec<_>) =
                steps.into_iter().zip(keep).partition(|(_, k)| *k);
            steps = kept.into_iter().map(|(st, _)| st).collect();
            partial = dropped.into_iter().map(|(st, _)| st).collect();
            effects = steps.iter().map(|st| st.effect).collect();
            model = baseline.clone().validated(rows, cols)?.with_all(&effects);
            current = render(&model, trace)?;
            floor = noise_floor(&model, &current, &data, config.bootstrap.min(30), &mut rng);
            gap_after_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        }
    }
    residual_after = data.residual(&current, &data.holdout_frames, rate_hz);
    let gap_before = mean(&frame_gaps(&base_maps, measured, &data.holdout_frames));
    let residual_before = data.residual(&base_maps, &data.holdout_frames, rate_hz);
    let verdict = verdict_text(
        &effects,
        gap_before,
        gap_after_now,
        floor,
        unexplained,
        &rejected,
        &partial,
        &residual_after,
    );
    Ok(Diagnosis {
        gap_before,
        gap_after: gap_after_now,
        noise_floor: floor.0,
        noise_floor_sd: floor.1,
        effects,
        unexplained,
        steps,
        rejected,
        partial,
        residual_after,
        residual_before,
        model,
        verdict,
    })
}

/// Mean and standard deviation of the held-out gap that `model`'s flips alone give.
fn noise_floor(
    model: &SensorModel,
    current: &[TaxelMap],
    data: &Data,
    replicates: usize,
    rng: &mut ChaCha8Rng,
) -> (f64, f64) {
    let Ok(renderer) = SensorRenderer::new(model.clone()) else {
        return (model.flip_rate, 0.0);
    };
    let p = model.flip_rate;
    let n_frames = data.holdout_frames.len().max(1) as f64;
    let gaps: Vec<f64> = (0..replicates.max(2))
        .map(|_| {
            let mut flips = 0usize;
            for _ in &data.holdout_frames {
                for t in 0..data.taxels {
                    if rng.random::<f64>() < p && !renderer.is_dead(t) {
                        flips += 1;
                    }
                }
            }
            flips as f64 / (n_frames * data.taxels as f64)
        })
        .collect();
    let _ = current;
    (mean(&gaps), sd(&gaps))
}

/// The family-wise maximum likelihood ratio over replicates of the current model.
fn bootstrap_critical(
    model: &SensorModel,
    current: &[TaxelMap],
    data: &Data,
    candidates: &[(EffectKind, Vec<Rendered>)],
    replicates: usize,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let Ok(renderer) = SensorRenderer::new(model.clone()) else {
        return f64::INFINITY;
    };
    let p = model.flip_rate;
    let frames = &data.fit_frames;
    let mut flipped = vec![vec![false; data.taxels]; current.len()];
    let mut worst = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        // Replicate: the current model's noise-free maps with fresh flips.
        let mut base = Agreement::default();
        for &k in frames {
            for (t, slot) in flipped[k].iter_mut().enumerate() {
                let f = rng.random::<f64>() < p && !renderer.is_dead(t);
                *slot = f;
                let s = current[k].bits()[t];
                base.count(s, s != f);
            }
        }
        let l0 = base.log_likelihood();
        let mut max_lr: f64 = 0.0;
        for (_, tried) in candidates {
            for r in tried {
                let mut a = base;
                for &(k, t, bit) in &r.diff {
                    let s = current[k].bits()[t];
                    let m = s != flipped[k][t];
                    a.uncount(s, m);
                    a.count(bit, m);
                }
                max_lr = max_lr.max(2.0 * (a.log_likelihood() - l0));
            }
        }
        worst.push(max_lr);
    }
    worst.sort_by(f64::total_cmp);
    // The 99th percentile (the maximum for fewer than 100 replicates), plus a margin for the
    // local refinement, which searches between grid values; never below the chi^2(1) 0.1 %
    // point. Every grid value changes thousands of readings, so under the null a candidate is
    // almost always worse than the current model and the bootstrap maximum is often 0: the
    // held-out gate is then the binding one.
    let q = ((worst.len() as f64) * 0.99).ceil() as usize;
    let quantile = worst
        .get(q.saturating_sub(1).min(worst.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::INFINITY);
    (quantile * 1.2 + 2.0).max(CHI2_1_P001)
}

/// The 0.1 % upper point of chi^2 with one degree of freedom.
const CHI2_1_P001: f64 = 10.83;

/// The effect with its continuous parameter multiplied by `s` (`None` for discrete effects).
fn scaled(e: &SensorEffect, s: f64) -> Option<SensorEffect> {
    Some(match *e {
        SensorEffect::Latency { seconds } => SensorEffect::Latency {
            seconds: seconds * s,
        },
        SensorEffect::ContactSpread {
            footprint_x_m,
            footprint_y_m,
        } => SensorEffect::ContactSpread {
            footprint_x_m: footprint_x_m * s,
            footprint_y_m: footprint_y_m * s,
        },
        SensorEffect::RowScanSkew { seconds_per_row } => SensorEffect::RowScanSkew {
            seconds_per_row: seconds_per_row * s,
        },
        SensorEffect::ThresholdScale { factor } => {
            SensorEffect::ThresholdScale { factor: factor * s }
        }
        SensorEffect::Crosstalk { fraction } => SensorEffect::Crosstalk {
            fraction: fraction * s,
        },
        SensorEffect::Hysteresis { fraction } => SensorEffect::Hysteresis {
            fraction: (fraction * s).min(0.95),
        },
        SensorEffect::DeadRow { .. }
        | SensorEffect::DeadColumn { .. }
        | SensorEffect::RandomFlips { .. } => return None,
    })
}

/// Golden-section search of accepted effect `i`'s parameter within +-20 % of its value, the
/// other effects held, on the fit half's likelihood.
fn refine_accepted(
    base: &SensorModel,
    effects: &mut [SensorEffect],
    i: usize,
    data: &Data,
) -> Result<()> {
    let original = effects[i];
    if scaled(&original, 1.0).is_none() {
        return Ok(());
    }
    let score = |s: f64, effects: &mut [SensorEffect]| -> Result<f64> {
        let Some(e) = scaled(&original, s) else {
            return Ok(f64::NEG_INFINITY);
        };
        effects[i] = e;
        let maps = render(&base.with_all(effects.iter()), data.trace)?;
        Ok(counts(&maps, data.measured, &data.fit_frames).log_likelihood())
    };
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (0.8, 1.25);
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let (mut fc, mut fd) = (score(c, effects)?, score(d, effects)?);
    for _ in 0..10 {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = score(c, effects)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = score(d, effects)?;
        }
    }
    let f1 = score(1.0, effects)?;
    let (s_best, f_best) = if fc >= fd { (c, fc) } else { (d, fd) };
    effects[i] = if f_best > f1 {
        scaled(&original, s_best).unwrap_or(original)
    } else {
        original
    };
    Ok(())
}

/// Local refinement of a continuous parameter between its grid neighbours (golden section on
/// the likelihood ratio).
fn refine(
    kind: EffectKind,
    model: &SensorModel,
    current: &[TaxelMap],
    l0: f64,
    data: &Data,
    top: Rendered,
    others: &[Rendered],
) -> Result<Rendered> {
    let below = others
        .iter()
        .filter(|r| r.value < top.value)
        .map(|r| r.value)
        .fold(f64::NEG_INFINITY, f64::max);
    let above = others
        .iter()
        .filter(|r| r.value > top.value)
        .map(|r| r.value)
        .fold(f64::INFINITY, f64::min);
    if !(below.is_finite() && above.is_finite()) {
        return Ok(top);
    }
    let mut best = top;
    let (mut lo, mut hi) = (below, above);
    for _ in 0..4 {
        for x in [0.5 * (lo + best.value), 0.5 * (best.value + hi)] {
            if let Some(effect) = kind.at(x, model) {
                let r = data.rendered(model, current, l0, effect, x)?;
                if r.lr > best.lr {
                    best = r;
                }
            }
        }
        let w = 0.25 * (hi - lo);
        lo = (best.value - w).max(lo);
        hi = (best.value + w).min(hi);
    }
    Ok(best)
}

#[allow(clippy::too_many_arguments)] // one call site; every argument is a part of the verdict
fn verdict_text(
    effects: &[SensorEffect],
    gap_before: f64,
    gap_after: f64,
    floor: (f64, f64),
    unexplained: bool,
    rejected: &[Rejected],
    partial: &[Step],
    residual: &Residual,
) -> String {
    let pct = |x: f64| format!("{:.2} %", 100.0 * x);
    let mut s = if effects.is_empty() && unexplained {
        format!(
            "No effect of the library explains the disagreement: held-out {} against {} expected from sensor noise.",
            pct(gap_before),
            pct(floor.0)
        )
    } else if effects.is_empty() {
        format!(
            "No missing effect detected: held-out disagreement {} against {} expected from sensor noise.",
            pct(gap_before),
            pct(floor.0)
        )
    } else {
        let names: Vec<String> = effects
            .iter()
            .map(|e| serde_json::to_string(e).unwrap_or_else(|_| e.name().to_string()))
            .collect();
        format!(
            "Missing effect(s), in the order added: {}. Held-out disagreement {} -> {} (noise floor {} +- {}).",
            names.join(", "),
            pct(gap_before),
            pct(gap_after),
            pct(floor.0),
            pct(floor.1)
        )
    };
    if unexplained {
        let (row, rate) = residual
            .per_row
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or((0, 0.0), |(i, r)| (i + 1, *r));
        let (col, crate_) = residual
            .per_column
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or((0, 0.0), |(i, r)| (i + 1, *r));
        s.push_str(&format!(
            " A structured disagreement remains that no candidate explains (per-taxel dispersion z = {:.1}, persistence z = {:.1}; worst row {row} at {}, worst column {col} at {}; {:.0} % of it is measured-on/model-off).",
            residual.taxel_dispersion_z,
            residual.persistence_z,
            pct(rate),
            pct(crate_),
            100.0 * residual.measured_on_share
        ));
        if let Some(p) = partial.first() {
            s.push_str(&format!(
                " Closest partial match: {} (held-out {} -> {}; not named as the cause).",
                serde_json::to_string(&p.effect).unwrap_or_default(),
                pct(p.holdout_gap_before),
                pct(p.holdout_gap_after)
            ));
        } else if let Some(r) = rejected.first() {
            s.push_str(&format!(
                " Closest partial match: {} (explains {:.0} % of the excess; {}).",
                serde_json::to_string(&r.effect).unwrap_or_default(),
                100.0 * r.explains,
                r.reason
            ));
        }
    }
    s
}
